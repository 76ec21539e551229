//! Exact scoring of every pose hypothesis: the consistency loss of each of a pose image's K
//! hypotheses against its observation, so that the hypothesis probabilities get the exact
//! gradient of the expected cost `sum_k p_k c_k` (`dE/dp_k = c_k`) instead of REINFORCE's
//! one-sample estimate `(c_chosen - b) / p_chosen` (SPEC section 5).
//!
//! Why: REINFORCE learns about one hypothesis per image per step, and its global baseline
//! mixes the difficulty of the image into the advantage; the hypotheses collapsed onto a few
//! modes long before the shape could tell them apart (docs/RESULTS.md, "What we learned").
//! Scoring all K costs K loss evaluations per image, so they run on a quarter of the rays:
//! every other pixel in each direction (the rays of pixels `(2u + 1, 2v + 1)`), through a
//! pinhole camera with half the focal lengths whose pixel centres fall exactly on those rays.
//! It is the same loss on a fixed subset of the pixels: unbiased across hypotheses of one
//! image, at a quarter of the cost.

use anyhow::{Result, anyhow};
use mvc_infer::consistency::{Observation, RaySettings, View};
use mvc_infer::consistency_fixed::DEPTH_SCALE;
use mvc_infer::consistency_lanes::{self, PaddedGrid};
use mvc_infer::geometry::{Intrinsics, Pose};
use rayon::prelude::*;

/// One pose image to score: its shape, camera, observation and the K candidate poses.
pub struct Candidates<'a> {
    /// The predicted occupancy of the image's instance, padded (`views::pad_shapes`).
    pub grid: PaddedGrid<'a>,
    /// The camera of the observation.
    pub intrinsics: Intrinsics,
    /// The full-resolution observation.
    pub observation: Observation<'a>,
    /// The hypotheses' poses.
    pub poses: Vec<Pose>,
}

/// The camera that sees the rays of pixels `(2u + 1, 2v + 1)` of `k` as its pixels `(u, v)`:
/// half the size and focal lengths, the principal point moved so that the new pixel centre
/// `u + 0.5` maps to the old `2u + 1.5`.
pub fn quarter_camera(k: &Intrinsics) -> Intrinsics {
    Intrinsics {
        fu: k.fu * 0.5,
        fv: k.fv * 0.5,
        u0: k.u0 * 0.5 - 0.25,
        v0: k.v0 * 0.5 - 0.25,
        width: k.width / 2,
        height: k.height / 2,
    }
}

/// The pixels `(2u + 1, 2v + 1)` of a row-major `width x height` image.
pub fn quarter_image(image: &[f32], width: usize, height: usize) -> Vec<f32> {
    (0..height / 2)
        .flat_map(|v| (0..width / 2).map(move |u| image[(2 * v + 1) * width + 2 * u + 1]))
        .collect()
}

/// The loss of every hypothesis of every image, `(images, K)` row-major, in parallel over
/// (image, hypothesis) pairs; each value depends only on its inputs, so the result does not
/// depend on the thread count.
///
/// # Errors
/// If a camera or observation is invalid.
pub fn score(images: &[Candidates<'_>], settings: &RaySettings<'_>) -> Result<Vec<f32>> {
    // The quarter-resolution observations, once per image.
    let small: Vec<(Intrinsics, Vec<f32>, bool)> = images
        .iter()
        .map(|c| {
            let k = &c.intrinsics;
            // Floats as the loss reads them (the integer forms are the fixed-point images).
            let (img, depth): (Vec<f32>, bool) = match c.observation {
                Observation::Depth(d) => (d.to_vec(), true),
                Observation::Mask(m) => (m.to_vec(), false),
                Observation::DepthU16(d) => (
                    d.iter()
                        .map(|&v| f32::from(v) / f32::from(DEPTH_SCALE))
                        .collect(),
                    true,
                ),
                Observation::MaskU8(m) => {
                    (m.iter().map(|&v| f32::from(v) / 255.0).collect(), false)
                }
            };
            if img.len() != k.width * k.height {
                return Err(anyhow!(
                    "observation of {} values for a {}x{} camera",
                    img.len(),
                    k.width,
                    k.height
                ));
            }
            Ok((
                quarter_camera(k),
                quarter_image(&img, k.width, k.height),
                depth,
            ))
        })
        .collect::<Result<_>>()?;
    let pairs: Vec<(usize, usize)> = images
        .iter()
        .enumerate()
        .flat_map(|(i, c)| (0..c.poses.len()).map(move |h| (i, h)))
        .collect();
    pairs
        .par_iter()
        .map(|&(i, h)| {
            let c = &images[i];
            let (k, obs, depth) = &small[i];
            let view = View {
                intrinsics: *k,
                pose: c.poses[h],
                observation: if *depth {
                    Observation::Depth(obs)
                } else {
                    Observation::Mask(obs)
                },
            };
            consistency_lanes::loss(&c.grid, &view, settings)
                .map_err(|e| anyhow!("image {i}, hypothesis {h}: {e}"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mvc_infer::consistency::{self, DepthSamples};
    use mvc_infer::grid::Grid;

    #[test]
    fn the_quarter_camera_sees_the_odd_pixels_rays() {
        let k = Intrinsics {
            fu: 40.0,
            fv: 36.0,
            u0: 16.0,
            v0: 15.0,
            width: 32,
            height: 32,
        };
        let q = quarter_camera(&k);
        for (u, v) in [(0usize, 0usize), (3, 7), (15, 15)] {
            // Ray direction (x/z, y/z) of the new pixel centre and of old pixel (2u+1, 2v+1).
            let new = (
                (u as f32 + 0.5 - q.u0) / q.fu,
                (v as f32 + 0.5 - q.v0) / q.fv,
            );
            let old = (
                ((2 * u + 1) as f32 + 0.5 - k.u0) / k.fu,
                ((2 * v + 1) as f32 + 0.5 - k.v0) / k.fv,
            );
            assert!((new.0 - old.0).abs() < 1e-6 && (new.1 - old.1).abs() < 1e-6);
        }
        let img: Vec<f32> = (0..32 * 32).map(|i| i as f32).collect();
        let s = quarter_image(&img, 32, 32);
        assert_eq!(
            (s.len(), s[0], s[1], s[16]),
            (256, 33.0, 35.0, 3.0 * 32.0 + 1.0)
        );
    }

    /// The quarter-ray loss ranks poses as the full loss does: for a blob seen from a true
    /// pose, the true pose scores lowest and a turned one higher, at both resolutions.
    #[test]
    fn scores_rank_the_true_pose_first() {
        let g = 32;
        let c = |i: usize| -1.0 + 2.0 * i as f32 / (g - 1) as f32;
        let occ: Vec<f32> = (0..g * g * g)
            .map(|n| {
                let (x, y, z) = (c(n % g), c((n / g) % g), c(n / (g * g)));
                let r = (x * x / 0.6 + y * y / 0.15 + z * z / 0.8 + 0.3 * x * z).sqrt();
                1.0 / (1.0 + (12.0 * (r - 0.8)).exp())
            })
            .collect();
        let grid = Grid::new(&occ, g).unwrap();
        let mut buf = [0.0f32; 80];
        let settings =
            RaySettings::with_defaults(DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap());
        let k = Intrinsics::DEFAULT;
        let truth = Pose::look_at(0.6, 0.2, 4.0);
        let mut depth = vec![0.0; k.pixels()];
        consistency::expected_images(&grid, &k, &truth, &settings, &mut depth, &mut []).unwrap();
        let poses: Vec<Pose> = [0.6f32, 1.4, 2.6]
            .iter()
            .map(|&a| Pose::look_at(a, 0.2, 4.0))
            .collect();
        let mut buf = vec![vec![]];
        let padded = crate::train::views::pad_shapes(&occ, g, &mut buf).unwrap();
        let cands = [Candidates {
            grid: padded[0],
            intrinsics: k,
            observation: Observation::Depth(&depth),
            poses: poses.clone(),
        }];
        let s = score(&cands, &settings).unwrap();
        let full: Vec<f32> = poses
            .iter()
            .map(|&pose| {
                let v = View {
                    intrinsics: k,
                    pose,
                    observation: Observation::Depth(&depth),
                };
                consistency::loss(&grid, &v, &settings).unwrap()
            })
            .collect();
        assert!(s[0] < s[1] && s[0] < s[2], "{s:?}");
        assert!(full[0] < full[1] && full[0] < full[2], "{full:?}");
        for (a, b) in s.iter().zip(&full) {
            assert!((a - b).abs() < 0.35 * b.max(1e-3), "{s:?} vs {full:?}");
        }
    }
}
