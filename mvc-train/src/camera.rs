//! The camera JSON file: intrinsics, and optionally a pose. This is the format of the
//! `--camera` argument of `mvc consistency` and of the dataset's `camera_k.json` (which holds
//! intrinsics only; true poses are kept apart for evaluation). See `docs/CONVENTIONS.md`.
//!
//! ```json
//! {
//!   "intrinsics": { "fu": 40.0, "fv": 40.0, "u0": 16.0, "v0": 16.0, "width": 32, "height": 32 },
//!   "pose": { "azimuth_deg": 30.0, "elevation_deg": 10.0, "translation": [0.0, 0.0, 4.0] }
//! }
//! ```
//! A pose gives its rotation either as `azimuth_deg` and `elevation_deg` (the camera looking at
//! the origin, [`mvc_infer::geometry::Pose::look_at`]) or as `quaternion` `[w, x, y, z]`;
//! `translation` defaults to `[0, 0, 4]`.

use std::path::Path;

use anyhow::{Result, anyhow, bail};
use mvc_infer::geometry::{DEFAULT_DISTANCE, Intrinsics, Pose, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics as stored in JSON: [`Intrinsics`]' own fields (`fu`, `fv`, `u0`,
/// `v0`, `width`, `height`, its `serde` feature), checked by [`IntrinsicsJson::to_intrinsics`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct IntrinsicsJson(pub Intrinsics);

impl From<Intrinsics> for IntrinsicsJson {
    fn from(k: Intrinsics) -> Self {
        IntrinsicsJson(k)
    }
}

impl IntrinsicsJson {
    /// The validated intrinsics (finite, positive focal lengths, a non-empty image);
    /// `source` names the file for errors.
    pub fn to_intrinsics(&self, source: &Path) -> Result<Intrinsics> {
        self.0
            .validate()
            .map_err(|e| anyhow!("{}: intrinsics: {e}", source.display()))?;
        let Intrinsics { fu, fv, .. } = self.0;
        if !(fu > 0.0 && fv > 0.0) {
            bail!(
                "{}: intrinsics: the focal lengths fu {fu} and fv {fv} must be positive",
                source.display()
            );
        }
        Ok(self.0)
    }
}

/// A pose as stored in JSON: the rotation as azimuth and elevation or as a quaternion.
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseJson {
    /// Camera azimuth, degrees (with `elevation_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub azimuth_deg: Option<f32>,
    /// Camera elevation, degrees (with `azimuth_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_deg: Option<f32>,
    /// Rotation as a quaternion `[w, x, y, z]` (instead of azimuth and elevation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion: Option<[f32; 4]>,
    /// The translation `t` (the shape-frame origin in camera coordinates), default `[0, 0, 4]`.
    #[serde(default = "default_translation")]
    pub translation: [f32; 3],
}

fn default_translation() -> [f32; 3] {
    [0.0, 0.0, DEFAULT_DISTANCE]
}

impl PoseJson {
    /// A pose written as azimuth and elevation (radians given, degrees stored).
    pub fn from_azimuth_elevation(azimuth: f32, elevation: f32, translation: Vec3) -> PoseJson {
        PoseJson {
            azimuth_deg: Some(azimuth.to_degrees()),
            elevation_deg: Some(elevation.to_degrees()),
            quaternion: None,
            translation: translation.to_array(),
        }
    }

    /// The azimuth and elevation in radians, when the rotation is given that way.
    pub fn azimuth_elevation(&self) -> Option<(f32, f32)> {
        Some((
            self.azimuth_deg?.to_radians(),
            self.elevation_deg?.to_radians(),
        ))
    }

    /// The validated pose; `source` names the file for errors.
    pub fn to_pose(&self, source: &Path) -> Result<Pose> {
        let rotation = match (self.quaternion, self.azimuth_elevation()) {
            (Some(_), Some(_)) => bail!(
                "{}: pose gives both a quaternion and azimuth/elevation; give one",
                source.display()
            ),
            (Some([w, x, y, z]), None) => Quat::new(w, x, y, z)
                .map_err(|e| anyhow!("{}: pose quaternion: {e}", source.display()))?,
            (None, Some((a, e))) => {
                if !(a.is_finite() && e.is_finite()) {
                    bail!("{}: pose azimuth/elevation is not finite", source.display());
                }
                Quat::from_azimuth_elevation(a, e)
            }
            (None, None) => bail!(
                "{}: pose needs \"quaternion\" or both \"azimuth_deg\" and \"elevation_deg\"",
                source.display()
            ),
        };
        let pose = Pose {
            rotation,
            translation: Vec3::from_array(self.translation),
        };
        pose.validate()
            .map_err(|e| anyhow!("{}: pose: {e}", source.display()))?;
        Ok(pose)
    }
}

/// The camera file: intrinsics and an optional pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraJson {
    /// The camera intrinsics of the image the file describes.
    pub intrinsics: IntrinsicsJson,
    /// The camera pose, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<PoseJson>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j_intrinsics() -> serde_json::Value {
        serde_json::json!({"fu": 40.0, "fv": 40.0, "u0": 16.0, "v0": 16.0, "width": 32, "height": 32})
    }

    #[test]
    fn poses_parse_both_ways_and_reject_ambiguity() {
        let p = Path::new("c.json");
        let j: CameraJson = serde_json::from_str(
            r#"{"intrinsics":{"fu":40,"fv":40,"u0":16,"v0":16,"width":32,"height":32},
                "pose":{"azimuth_deg":90,"elevation_deg":0}}"#,
        )
        .unwrap();
        let pose = j.pose.unwrap().to_pose(p).unwrap();
        assert!((pose.camera_centre() - Vec3::new(4.0, 0.0, 0.0)).norm() < 1e-4);
        let q = PoseJson {
            quaternion: Some([0.0, 1.0, 0.0, 0.0]),
            ..PoseJson::default()
        };
        assert!(q.to_pose(p).is_ok());
        let both = PoseJson {
            azimuth_deg: Some(1.0),
            elevation_deg: Some(1.0),
            ..q
        };
        let e = both.to_pose(p).unwrap_err().to_string();
        assert!(e.contains("c.json") && e.contains("both"), "{e}");
        let zero = PoseJson {
            quaternion: Some([0.0; 4]),
            ..PoseJson::default()
        };
        assert!(zero.to_pose(p).unwrap_err().to_string().contains("zero"));
        let bad = IntrinsicsJson(Intrinsics {
            fu: 0.0,
            ..Intrinsics::DEFAULT
        });
        assert!(bad.to_intrinsics(p).is_err());
        // The JSON keeps the six field names.
        let k = serde_json::to_value(IntrinsicsJson(Intrinsics::DEFAULT)).unwrap();
        assert_eq!(k, j_intrinsics());
        let back: IntrinsicsJson = serde_json::from_value(k).unwrap();
        assert_eq!(back.to_intrinsics(p).unwrap(), Intrinsics::DEFAULT);
    }
}
