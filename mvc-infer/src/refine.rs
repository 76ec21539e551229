//! Pose refinement: a few gradient steps on the consistency loss with respect to the pose,
//! using the analytic pose gradient of [`crate::consistency::loss_and_pose_gradient`].
//!
//! The rotation moves in its tangent space: with `G = dL/dR` and `M = R^T G`, the gradient
//! for `R' = R exp([w]_x)` is `dL/dw = (M_21 - M_12, M_02 - M_20, M_10 - M_01)`; a step turns
//! by `-alpha` radians along it (`q' = q q(w)`), and the translation (optionally) moves by
//! `-beta` along its normalised gradient. A step is kept only if the loss drops; otherwise
//! the step sizes halve (backtracking, at most [`MAX_HALVINGS`] times), and after a kept step
//! they grow by half again. So the loss never increases.
//!
//! [`refine_model`] is the one call for a model's output (the occupancy bytes of the int8
//! shape network, or the f32 one's floats) through the model's camera and depth samples;
//! [`refine`] takes a grid, a view and settings of one's own. Neither needs a buffer: the
//! loss reads occupancy bytes directly (`Grid<u8>`) and the pose gradient needs no `G^3`
//! occupancy gradient.
//!
//! ```
//! use mvc_infer::arch::NetConfig;
//! use mvc_infer::consistency_fixed::FixedObservation;
//! use mvc_infer::geometry::Pose;
//! use mvc_infer::model::ModelConfig;
//! use mvc_infer::refine::{self, RefineSettings};
//! let config = ModelConfig::new(NetConfig::TINY); // a blob's: `*model.config()`
//! let occupancy = vec![128u8; 32 * 32 * 32]; // shape::predict_int8's output
//! let mask = vec![255u8; 32 * 32]; // the object fills the view
//! let start = Pose::look_at(0.3, 0.1, 4.0); // pose::predict_int8(..)?.pose(&config)
//! let opts = RefineSettings { steps: 3, ..RefineSettings::default() };
//! let r = refine::refine_model(&config, &occupancy, start, FixedObservation::Mask(&mask), &opts)?;
//! assert!(r.loss <= r.initial_loss);
//! # Ok::<(), mvc_infer::Error>(())
//! ```

use crate::consistency::{self, Observation, RaySettings, View};
use crate::error::{Error, Input};
use crate::geometry::{Pose, Quat, Vec3};
use crate::grid::{Grid, Voxel};
use crate::model::ModelConfig;

/// Most halvings of the step sizes in one step.
pub const MAX_HALVINGS: usize = 8;

/// How to refine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineSettings {
    /// Gradient steps (each evaluates the loss and gradient once, plus once per halving).
    pub steps: usize,
    /// First rotation step, radians.
    pub rotation_step: f32,
    /// First translation step, grid units (0 keeps the translation).
    pub translation_step: f32,
}

impl Default for RefineSettings {
    /// 10 steps of 3 degrees and 0.05 grid units.
    fn default() -> RefineSettings {
        RefineSettings {
            steps: 10,
            rotation_step: 3.0f32.to_radians(),
            translation_step: 0.05,
        }
    }
}

/// The result of a refinement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refined {
    /// The refined pose.
    pub pose: Pose,
    /// The loss at the initial pose.
    pub initial_loss: f32,
    /// The loss at the refined pose.
    pub loss: f32,
    /// Steps that lowered the loss.
    pub accepted: usize,
}

/// Refines `pose` against an observation through a model's camera: the occupancy grid is the
/// model's shape output (`G^3` bytes from [`crate::shape::predict_int8`] or floats from
/// [`crate::shape::predict_f32`]), the observation a depth or mask image of the model's
/// intrinsics (floats, or the integers of a
/// [`crate::consistency_fixed::FixedObservation`]), the depth samples and background settings
/// the model's ([`ModelConfig::ray_settings`]).
///
/// # Errors
/// As [`Grid::new`] for the occupancy, and as [`refine`].
pub fn refine_model<'o, V: Voxel>(
    config: &ModelConfig,
    occupancy: &[V],
    pose: Pose,
    observation: impl Into<Observation<'o>>,
    opts: &RefineSettings,
) -> Result<Refined, Error> {
    let grid = Grid::new(occupancy, config.net.grid_size())?;
    let view = View {
        intrinsics: config.intrinsics,
        pose,
        observation: observation.into(),
    };
    refine(&grid, &view, &config.ray_settings()?, opts)
}

/// Refines `view.pose` against `view.observation`.
///
/// # Errors
/// As [`consistency::loss_and_pose_gradient`]; [`Error::NonFinite`] or
/// [`Error::InvalidSetting`] for non-finite or negative step sizes.
pub fn refine<V: Voxel>(
    grid: &Grid<'_, V>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    opts: &RefineSettings,
) -> Result<Refined, Error> {
    if !opts.rotation_step.is_finite() || !opts.translation_step.is_finite() {
        return Err(Error::NonFinite {
            input: Input::Setting,
        });
    }
    if opts.rotation_step < 0.0 || opts.translation_step < 0.0 {
        return Err(Error::InvalidSetting);
    }
    let mut pose = view.pose;
    let mut current = View { pose, ..*view };
    let initial_loss = consistency::loss(grid, &current, settings)?;
    let mut loss = initial_loss;
    let (mut alpha, mut beta) = (opts.rotation_step, opts.translation_step);
    let mut accepted = 0;
    for _ in 0..opts.steps {
        current.pose = pose;
        let (_, grad) = consistency::loss_and_pose_gradient(grid, &current, settings)?;
        let m = pose
            .rotation
            .to_matrix()
            .transpose()
            .mul_mat(&grad.rotation)
            .0;
        let w = Vec3::new(m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]);
        let (wn, tn) = (w.norm(), grad.translation.norm());
        if !(wn > 0.0 || tn > 0.0) || !wn.is_finite() || !tn.is_finite() {
            break;
        }
        let mut improved = false;
        for _ in 0..=MAX_HALVINGS {
            let rotation = if wn > 0.0 {
                pose.rotation * Quat::from_axis_angle(w * (-1.0 / wn), alpha)
            } else {
                pose.rotation
            };
            let rotation = Quat::new(
                rotation.to_array()[0],
                rotation.to_array()[1],
                rotation.to_array()[2],
                rotation.to_array()[3],
            )?;
            let translation = if tn > 0.0 && beta > 0.0 {
                pose.translation + grad.translation * (-beta / tn)
            } else {
                pose.translation
            };
            let trial = Pose {
                rotation,
                translation,
            };
            current.pose = trial;
            let l = consistency::loss(grid, &current, settings)?;
            if l < loss {
                (pose, loss, improved) = (trial, l, true);
                break;
            }
            alpha *= 0.5;
            beta *= 0.5;
        }
        if !improved {
            break;
        }
        accepted += 1;
        alpha *= 1.5;
        beta *= 1.5;
    }
    Ok(Refined {
        pose,
        initial_loss,
        loss,
        accepted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Intrinsics;

    /// An asymmetric object: a box seat, a back on one side, a leg block (a chair-like shape).
    fn chair(g: usize) -> std::vec::Vec<f32> {
        let mut v = std::vec![0.0f32; g * g * g];
        for (n, o) in v.iter_mut().enumerate() {
            let c = |i: usize| -1.0 + 2.0 * i as f32 / (g - 1) as f32;
            let (x, y, z) = (c(n % g), c((n / g) % g), c(n / (g * g)));
            let seat = x.abs() < 0.5 && (y + 0.1).abs() < 0.1 && z.abs() < 0.5;
            let back = x.abs() < 0.5 && y > -0.1 && y < 0.7 && (z + 0.45).abs() < 0.08;
            let leg = (x - 0.4).abs() < 0.08 && y < -0.1 && y > -0.7 && (z - 0.4).abs() < 0.08;
            if seat || back || leg {
                *o = 1.0;
            }
        }
        v
    }

    #[test]
    fn refinement_lowers_loss_and_rotation_error() {
        let g = 32;
        let occ = chair(g);
        let grid = Grid::new(&occ, g).unwrap();
        let settings = RaySettings::default();
        let k = Intrinsics::DEFAULT;
        let mut improved = 0;
        let cases = [
            (0.5f32, 0.3f32, (0.1f32, 0.05f32)),
            (2.0, 0.1, (-0.12, 0.08)),
            (4.0, 0.5, (0.08, -0.1)),
            (1.2, -0.2, (-0.1, -0.1)),
        ];
        for (az, el, (daz, del)) in cases {
            let truth = Pose::look_at(az, el, 4.0);
            let mut depth = std::vec![0.0f32; k.pixels()];
            consistency::expected_images(&grid, &k, &truth, &settings, &mut depth, &mut [])
                .unwrap();
            let start = Pose::look_at(az + daz, el + del, 4.0);
            let view = View {
                intrinsics: k,
                pose: start,
                observation: Observation::Depth(&depth),
            };
            let opts = RefineSettings {
                steps: 30,
                ..RefineSettings::default()
            };
            let r = refine(&grid, &view, &settings, &opts).unwrap();
            let (e0, e1) = (
                start.rotation.angle_to(truth.rotation),
                r.pose.rotation.angle_to(truth.rotation),
            );
            std::eprintln!(
                "loss {:.5} -> {:.5}, rotation error {:.2} -> {:.2} deg, {} steps",
                r.initial_loss,
                r.loss,
                e0.to_degrees(),
                e1.to_degrees(),
                r.accepted
            );
            assert!(r.loss < r.initial_loss);
            if e1 < 0.5 * e0 {
                improved += 1;
            }
        }
        assert!(
            improved >= 3,
            "rotation error halved in {improved} of 4 cases"
        );
    }

    /// `refine_model` on occupancy bytes and an integer observation is `refine` on their float
    /// copies, bit for bit.
    #[test]
    fn model_call_on_bytes_equals_the_float_copy() {
        let config = ModelConfig::new(crate::arch::NetConfig::TINY);
        let g = config.net.grid_size();
        let bytes: std::vec::Vec<u8> = chair(g)
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                if v > 0.0 {
                    200 + (i % 50) as u8
                } else {
                    (i % 7) as u8
                }
            })
            .collect();
        let mut floats = std::vec![0.0f32; bytes.len()];
        crate::shape::occupancy_to_f32(&bytes, &mut floats);
        let k = config.intrinsics;
        let grid = Grid::new(&floats, g).unwrap();
        let settings = config.ray_settings().unwrap();
        let truth = Pose::look_at(1.0, 0.2, 4.0);
        let mut depth = std::vec![0.0f32; k.pixels()];
        consistency::expected_images(&grid, &k, &truth, &settings, &mut depth, &mut []).unwrap();
        let depth_q: std::vec::Vec<u16> = depth
            .iter()
            .map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16)
            .collect();
        let depth_f: std::vec::Vec<f32> = depth_q.iter().map(|&d| f32::from(d) / 1000.0).collect();
        let start = Pose::look_at(1.1, 0.25, 4.0);
        let opts = RefineSettings {
            steps: 4,
            ..RefineSettings::default()
        };
        let view = View {
            intrinsics: k,
            pose: start,
            observation: Observation::Depth(&depth_f),
        };
        let by_hand = refine(&grid, &view, &settings, &opts).unwrap();
        assert!(by_hand.accepted > 0);
        let fixed = crate::consistency_fixed::FixedObservation::Depth(&depth_q);
        let one_call = refine_model(&config, &bytes, start, fixed, &opts).unwrap();
        assert_eq!(one_call, by_hand);
        assert_eq!(
            refine_model(&config, &floats, start, Observation::Depth(&depth_f), &opts).unwrap(),
            by_hand
        );
        // Wrong sizes are errors, not panics.
        assert!(refine_model(&config, &bytes[1..], start, fixed, &opts).is_err());
        let short = crate::consistency_fixed::FixedObservation::Depth(&depth_q[1..]);
        assert!(refine_model(&config, &bytes, start, short, &opts).is_err());
        let bad = RefineSettings {
            rotation_step: -1.0,
            ..opts
        };
        assert_eq!(
            refine_model(&config, &bytes, start, fixed, &bad),
            Err(Error::InvalidSetting)
        );
    }
}
