//! Pose refinement: a few gradient steps on the consistency loss with respect to the pose,
//! using the analytic pose gradient of [`crate::consistency::loss_and_gradient`].
//!
//! The rotation moves in its tangent space: with `G = dL/dR` and `M = R^T G`, the gradient
//! for `R' = R exp([w]_x)` is `dL/dw = (M_21 - M_12, M_02 - M_20, M_10 - M_01)`; a step turns
//! by `-alpha` radians along it (`q' = q q(w)`), and the translation (optionally) moves by
//! `-beta` along its normalised gradient. A step is kept only if the loss drops; otherwise
//! the step sizes halve (backtracking, at most [`MAX_HALVINGS`] times), and after a kept step
//! they grow by half again. So the loss never increases.
//!
//! ```
//! use mvc_infer::consistency::{DepthSamples, Observation, RaySettings, View};
//! use mvc_infer::geometry::{Intrinsics, Pose};
//! use mvc_infer::grid::Grid;
//! use mvc_infer::refine::{self, RefineSettings};
//! let g = 8;
//! let occ = vec![0.5f32; g * g * g];
//! let grid = Grid::new(&occ, g)?;
//! let mut buf = [0.0f32; 20];
//! let settings = RaySettings::with_defaults(DepthSamples::linspace(2.0, 6.0, &mut buf)?);
//! let mask = vec![1.0f32; 32 * 32];
//! let view = View { intrinsics: Intrinsics::DEFAULT, pose: Pose::look_at(0.3, 0.1, 4.0),
//!                   observation: Observation::Mask(&mask) };
//! let mut scratch = vec![0.0f32; g * g * g];
//! let r = refine::refine(&grid, &view, &settings, &RefineSettings::default(), &mut scratch)?;
//! assert!(r.loss <= r.initial_loss);
//! # Ok::<(), mvc_infer::Error>(())
//! ```

use crate::consistency::{self, RaySettings, View};
use crate::error::{Error, Input, check_len};
use crate::geometry::{Pose, Quat, Vec3};
use crate::grid::Grid;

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

/// Refines `view.pose` against `view.observation`. `scratch` holds the occupancy gradient
/// (`G^3` values, overwritten), or is empty: only the pose gradient is used, so an empty
/// `scratch` gives the same result without the `G^3` buffer
/// ([`consistency::loss_and_pose_gradient`]; what a device with little RAM passes).
///
/// # Errors
/// As [`consistency::loss_and_gradient`]; [`Error::NonFinite`] or
/// [`Error::InvalidSetting`] for non-finite or negative step sizes.
pub fn refine(
    grid: &Grid<'_>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    opts: &RefineSettings,
    scratch: &mut [f32],
) -> Result<Refined, Error> {
    if !opts.rotation_step.is_finite() || !opts.translation_step.is_finite() {
        return Err(Error::NonFinite {
            input: Input::Setting,
        });
    }
    if opts.rotation_step < 0.0 || opts.translation_step < 0.0 {
        return Err(Error::InvalidSetting);
    }
    if !scratch.is_empty() {
        check_len(scratch.len(), grid.values().len(), Input::GridGradient)?;
    }
    let mut pose = view.pose;
    let mut current = View { pose, ..*view };
    let initial_loss = consistency::loss(grid, &current, settings)?;
    let mut loss = initial_loss;
    let (mut alpha, mut beta) = (opts.rotation_step, opts.translation_step);
    let mut accepted = 0;
    for _ in 0..opts.steps {
        current.pose = pose;
        let (_, grad) = if scratch.is_empty() {
            consistency::loss_and_pose_gradient(grid, &current, settings)?
        } else {
            scratch.iter_mut().for_each(|g| *g = 0.0);
            consistency::loss_and_gradient(grid, &current, settings, scratch)?
        };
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
    use crate::consistency::{DepthSamples, Observation};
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
        let mut buf = [0.0f32; 80];
        let settings =
            RaySettings::with_defaults(DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap());
        let k = Intrinsics::DEFAULT;
        let mut scratch = std::vec![0.0f32; g * g * g];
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
            let r = refine(&grid, &view, &settings, &opts, &mut scratch).unwrap();
            // Without the occupancy gradient buffer: the same refinement, bit for bit.
            assert_eq!(refine(&grid, &view, &settings, &opts, &mut []).unwrap(), r);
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
}
