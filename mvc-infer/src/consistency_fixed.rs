//! The consistency loss of [`crate::consistency::loss`] in fixed point, for devices without
//! an FPU: occupancy as bytes (`255` = 1, the int8 shape output), depth as `u16` thousandths
//! of a grid unit (the depth PNG convention) or masks as bytes, and the per-sample work in
//! integers only (the camera is converted to fixed point once per call, [`FixedView::new`]).
//! [`score`] is the one call for a model's own camera and samples:
//!
//! ```
//! use mvc_infer::arch::NetConfig;
//! use mvc_infer::consistency_fixed::{self, FixedObservation};
//! use mvc_infer::geometry::Pose;
//! use mvc_infer::model::ModelConfig;
//! let config = ModelConfig::new(NetConfig::TINY); // a blob's: `*model.config()`
//! let occupancy = [0u8; 32 * 32 * 32]; // shape::predict_int8's output
//! let depth = [20_000u16; 32 * 32]; // 1/1000 grid unit: all background
//! let pose = Pose::look_at(0.5, 0.2, 4.0); // pose::predict_int8(..)?.pose(&config)
//! let q16 = consistency_fixed::score(&config, &occupancy, &pose, FixedObservation::Depth(&depth))?;
//! assert_eq!(q16, 0); // nothing there, nothing seen
//! # Ok::<(), mvc_infer::Error>(())
//! ```
//!
//! Per ray the sample positions are linear in the sample index, so the continuous grid
//! index is `g_i = g_0 + i g_step` in Q16; trilinear weights use 16 fractional bits (each
//! lerp rounds back to 8 extra bits); event
//! probabilities, costs and transmittance are Q16; sums are `u64`. The result is the mean
//! weighted expected cost in Q16 (`65536` = 1).
//!
//! Accuracy (measured by this module's tests against the f32 loss on the same grid): within
//! 0.5% relative plus 2e-5 absolute (measured: 1e-4 relative on depth, 0.3% on masks, whose
//! losses are small); see `docs/INFERENCE.md`.

use crate::consistency::RaySettings;
use crate::error::{Error, Input, check_len};
use crate::geometry::{Intrinsics, Pose, Vec3};
use crate::model::ModelConfig;

/// Q16 one.
const ONE: i64 = 1 << 16;
/// Units of a [`FixedObservation::Depth`] value per grid unit (thousandths, as depth PNGs).
pub const DEPTH_SCALE: u16 = 1000;
/// The largest grid side (keeps the Q32 arithmetic in `i64`).
pub const MAX_SIZE: usize = 256;

/// An observed image in fixed point.
#[derive(Clone, Copy, Debug)]
pub enum FixedObservation<'a> {
    /// Depth in thousandths of a grid unit, one per pixel (row-major).
    Depth(&'a [u16]),
    /// Foreground mask, `255` = object.
    Mask(&'a [u8]),
}

/// A camera, pose and loss settings in fixed point.
#[derive(Clone, Debug)]
pub struct FixedView {
    width: usize,
    height: usize,
    /// Per pixel ray start `g_0` and step `g_step` are affine in `(u, v)`:
    /// `g_0 = base0 + u du0 + v dv0`, per axis, Q32 shape-frame units.
    base0: [i64; 3],
    du0: [i64; 3],
    dv0: [i64; 3],
    base_s: [i64; 3],
    du_s: [i64; 3],
    dv_s: [i64; 3],
    /// Sample depths in Q16.
    near: i64,
    step: i64,
    count: usize,
    background_depth: i64,
    background_weight: i64,
}

/// Evenly spaced depth samples and the background settings, as [`FixedView`] needs them.
struct Samples {
    near: f32,
    step: f32,
    count: usize,
    background_depth: f32,
    background_weight: f32,
}

fn q16(v: f32) -> i64 {
    libm::roundf(v * 65536.0) as i64
}

/// Q32 (the per-pixel coefficients: a step's error is multiplied by up to `width * count`).
fn q32(v: f32) -> i64 {
    libm::round(f64::from(v) * 4_294_967_296.0) as i64
}

impl FixedView {
    /// Converts a camera, pose and loss settings (the only floating-point step).
    ///
    /// # Errors
    /// As [`crate::consistency::loss`] for the intrinsics and pose; [`Error::InvalidSetting`]
    /// for unevenly spaced depth samples (the fixed-point path needs a `linspace`) or values
    /// out of the fixed-point range (|grid index| below 32768).
    pub fn new(
        intrinsics: &Intrinsics,
        pose: &Pose,
        settings: &RaySettings<'_>,
    ) -> Result<FixedView, Error> {
        let d = settings.depths();
        let count = d.len();
        let near = d.first().copied().unwrap_or(0.0);
        let step = if count > 1 {
            (d[count - 1] - near) / (count - 1) as f32
        } else {
            0.0
        };
        if d.iter()
            .enumerate()
            .any(|(i, &x)| (x - (near + step * i as f32)).abs() > 1e-3 * (1.0 + x.abs()))
        {
            return Err(Error::InvalidSetting);
        }
        let samples = Samples {
            near,
            step,
            count,
            background_depth: settings.background_depth(),
            background_weight: settings.background_weight(),
        };
        FixedView::from_samples(intrinsics, pose, &samples)
    }

    /// The view of a model's camera (its intrinsics, depth samples and background settings)
    /// at `pose`: what [`FixedView::new`] gives for `config.ray_settings()`, without building
    /// the sample list.
    ///
    /// # Errors
    /// As [`FixedView::new`].
    pub fn for_model(config: &ModelConfig, pose: &Pose) -> Result<FixedView, Error> {
        let count = config.depth_count;
        let near = config.depth_near;
        let step = if count > 1 {
            (config.depth_far - near) / (count - 1) as f32
        } else {
            0.0
        };
        let samples = Samples {
            near,
            step,
            count,
            background_depth: config.background_depth,
            background_weight: config.background_weight,
        };
        FixedView::from_samples(&config.intrinsics, pose, &samples)
    }

    fn from_samples(
        intrinsics: &Intrinsics,
        pose: &Pose,
        samples: &Samples,
    ) -> Result<FixedView, Error> {
        intrinsics.validate()?;
        pose.validate()?;
        let Samples {
            near, step, count, ..
        } = *samples;
        let r = pose.rotation.to_matrix();
        let origin = -r.mul_vec(pose.translation);
        // grid index per shape unit, for a 32-cell grid (the model's); see `loss` for G.
        let k = intrinsics;
        let dir = |u: f32, v: f32| {
            r.mul_vec(Vec3::new(
                (u + 0.5 - k.u0) / k.fu,
                (v + 0.5 - k.v0) / k.fv,
                1.0,
            ))
        };
        let (d00, d10, d01) = (dir(0.0, 0.0), dir(1.0, 0.0), dir(0.0, 1.0));
        let (du, dv) = (d10 - d00, d01 - d00);
        let arr = |v: Vec3| [v.x, v.y, v.z];
        let start = origin + d00 * near;
        let ok = [
            start,
            d00 * step,
            du * near,
            dv * near,
            du * step,
            dv * step,
            origin,
        ]
        .iter()
        .all(|v| v.is_finite() && v.x.abs() < 200.0 && v.y.abs() < 200.0 && v.z.abs() < 200.0);
        let in_range =
            samples.background_depth.abs() < 30000.0 && samples.background_weight < 30000.0;
        if !ok || !in_range {
            return Err(Error::InvalidSetting);
        }
        Ok(FixedView {
            width: k.width,
            height: k.height,
            base0: arr(start).map(q32),
            du0: arr(du * near).map(q32),
            dv0: arr(dv * near).map(q32),
            base_s: arr(d00 * step).map(q32),
            du_s: arr(du * step).map(q32),
            dv_s: arr(dv * step).map(q32),
            near: q16(near),
            step: q16(step),
            count,
            background_depth: q16(samples.background_depth),
            background_weight: q16(samples.background_weight),
        })
    }

    /// The number of pixels the observation must have.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }
}

/// The trilinear occupancy (Q16) at continuous grid index `g` (Q16), zero outside.
#[inline]
fn sample(occ: &[u8], size: usize, g: [i64; 3]) -> i64 {
    let s = size as i64;
    let fl = g.map(|v| v >> 16);
    if fl.iter().any(|&b| b < -1 || b >= s) {
        return 0;
    }
    let f = g.map(|v| v & 0xFFFF);
    let at = |dx: i64, dy: i64, dz: i64| -> i64 {
        let (x, y, z) = (fl[0] + dx, fl[1] + dy, fl[2] + dz);
        if x < 0 || y < 0 || z < 0 || x >= s || y >= s || z >= s {
            0
        } else {
            occ.get(((z * s + y) * s + x) as usize)
                .map_or(0, |&v| i64::from(v))
        }
    };
    let lerp = |a: i64, b: i64, t: i64| (a * (ONE - t) + b * t + (1 << 7)) >> 8;
    let y0 = lerp(
        lerp(at(0, 0, 0), at(1, 0, 0), f[0]),
        lerp(at(0, 1, 0), at(1, 1, 0), f[0]),
        f[1],
    );
    let y1 = lerp(
        lerp(at(0, 0, 1), at(1, 0, 1), f[0]),
        lerp(at(0, 1, 1), at(1, 1, 1), f[0]),
        f[1],
    );
    let v = lerp(y0, y1, f[2]); // occupancy * 255 * 2^24
    (v * 257 + (1 << 23)) >> 24
}

/// The fixed-point consistency loss (Q16) of an occupancy grid of `size^3` bytes seen from
/// `view` against an observation.
///
/// # Errors
/// [`Error::GridTooSmall`], [`Error::InvalidSetting`] for a side above [`MAX_SIZE`],
/// [`Error::BufferSize`] for a grid or observation of the wrong size.
pub fn loss(
    occupancy: &[u8],
    size: usize,
    view: &FixedView,
    observation: FixedObservation<'_>,
) -> Result<u32, Error> {
    if size < 2 {
        return Err(Error::GridTooSmall { size });
    }
    if size > MAX_SIZE {
        return Err(Error::InvalidSetting);
    }
    check_len(
        occupancy.len(),
        size.saturating_mul(size).saturating_mul(size),
        Input::Grid,
    )?;
    let n = match observation {
        FixedObservation::Depth(d) => d.len(),
        FixedObservation::Mask(m) => m.len(),
    };
    check_len(n, view.pixels(), Input::Observation)?;
    // Shape units to grid index: g = (c + 1) (G - 1) / 2.
    let half = (size as i64 - 1) * ONE / 2;
    // Q32 shape units to Q16 grid index (origin) and Q24 grid index (step).
    let to_grid = |c: i64| ((c + (1i64 << 32)) * half) >> 32;
    let scale = |c: i64| (c * half) >> 24;
    let mut total: u64 = 0;
    for v in 0..view.height {
        for u in 0..view.width {
            let index = v * view.width + u;
            let (ui, vi) = (u as i64, v as i64);
            let g0: [i64; 3] = core::array::from_fn(|a| {
                to_grid(view.base0[a] + ui * view.du0[a] + vi * view.dv0[a])
            });
            let gs: [i64; 3] = core::array::from_fn(|a| {
                scale(view.base_s[a] + ui * view.du_s[a] + vi * view.dv_s[a])
            });
            // Costs (Q16): depth |d_p - d_i| or mask 1 - m; escape; weight.
            let (target, constant, escape, weight) = match observation {
                FixedObservation::Depth(d) => {
                    let dp = d.get(index).map_or(view.background_depth, |&x| {
                        i64::from(x) * ONE / i64::from(DEPTH_SCALE)
                    });
                    let bg = dp >= view.background_depth;
                    (
                        Some(dp),
                        0,
                        (view.background_depth - dp).abs(),
                        if bg { view.background_weight } else { ONE },
                    )
                }
                FixedObservation::Mask(m) => {
                    let mp = m.get(index).map_or(0, |&x| i64::from(x) * ONE / 255);
                    (
                        None,
                        ONE - mp,
                        mp,
                        if mp < ONE / 2 {
                            view.background_weight
                        } else {
                            ONE
                        },
                    )
                }
            };
            let mut trans = ONE;
            let mut lp: i64 = 0;
            for i in 0..view.count as i64 {
                let g = [0, 1, 2].map(|a| g0[a] + ((i * gs[a]) >> 8));
                let o = sample(occupancy, size, g);
                if o == 0 {
                    continue;
                }
                let psi = match target {
                    Some(dp) => (dp - (view.near + i * view.step)).abs(),
                    None => constant,
                };
                let q = (trans * o + (1 << 15)) >> 16;
                lp += (q * psi + (1 << 15)) >> 16;
                trans = (trans * (ONE - o) + (1 << 15)) >> 16;
            }
            lp += (trans * escape) >> 16;
            total += ((lp.max(0) * weight) >> 16) as u64;
        }
    }
    Ok((total / view.pixels().max(1) as u64).min(u64::from(u32::MAX)) as u32)
}

/// The fixed-point consistency loss (Q16, `65536` = 1) of a model's occupancy output (`G^3`
/// bytes, `255` = 1, from [`crate::shape::predict_int8`]) seen from `pose` through the model's
/// camera against an observation: [`FixedView::for_model`] then [`loss`], in one call.
///
/// # Errors
/// As [`FixedView::new`] and [`loss`].
pub fn score(
    config: &ModelConfig,
    occupancy: &[u8],
    pose: &Pose,
    observation: FixedObservation<'_>,
) -> Result<u32, Error> {
    let view = FixedView::for_model(config, pose)?;
    loss(occupancy, config.net.grid_size(), &view, observation)
}

/// A Q16 loss as f32.
pub fn to_f32(loss: u32) -> f32 {
    loss as f32 / 65536.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::consistency::{self, DepthSamples, Observation, View};
    use crate::grid::Grid;

    #[test]
    fn agrees_with_the_f32_loss() {
        let g = 32;
        let mut occ = std::vec![0u8; g * g * g];
        for (n, o) in occ.iter_mut().enumerate() {
            let c = |i: usize| -1.0 + 2.0 * i as f32 / (g - 1) as f32;
            let (x, y, z) = (c(n % g), c((n / g) % g), c(n / (g * g)));
            let r = (x * x / 0.5 + y * y / 0.2 + z * z / 0.3).sqrt();
            *o = (255.0 * (1.5 - 2.0 * r).clamp(0.0, 1.0)) as u8;
        }
        let occ_f: std::vec::Vec<f32> = occ.iter().map(|&b| f32::from(b) / 255.0).collect();
        let grid = Grid::new(&occ_f, g).unwrap();
        let mut buf = [0.0f32; 80];
        let settings = consistency::RaySettings::with_defaults(
            DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap(),
        );
        let k = Intrinsics::DEFAULT;
        let truth = Pose::look_at(0.6, 0.3, 4.0);
        let mut depth = std::vec![0.0f32; k.pixels()];
        let mut mask = std::vec![0.0f32; k.pixels()];
        consistency::expected_images(&grid, &k, &truth, &settings, &mut depth, &mut mask).unwrap();
        let depth_q: std::vec::Vec<u16> = depth
            .iter()
            .map(|&d| (d * 1000.0).round().min(65535.0) as u16)
            .collect();
        let mask_q: std::vec::Vec<u8> = mask.iter().map(|&m| (m * 255.0).round() as u8).collect();
        let depth_f: std::vec::Vec<f32> = depth_q.iter().map(|&d| f32::from(d) / 1000.0).collect();
        let mask_f: std::vec::Vec<f32> = mask_q.iter().map(|&m| f32::from(m) / 255.0).collect();
        for pose in [
            truth,
            Pose::look_at(0.9, 0.1, 4.0),
            Pose::look_at(2.0, -0.2, 4.2),
        ] {
            let fv = FixedView::new(&k, &pose, &settings).unwrap();
            for (obs_f, obs_q) in [
                (
                    Observation::Depth(&depth_f),
                    FixedObservation::Depth(&depth_q),
                ),
                (Observation::Mask(&mask_f), FixedObservation::Mask(&mask_q)),
            ] {
                let view = View {
                    intrinsics: k,
                    pose,
                    observation: obs_f,
                };
                let lf = consistency::loss(&grid, &view, &settings).unwrap();
                let lq = to_f32(loss(&occ, g, &fv, obs_q).unwrap());
                std::eprintln!("f32 {lf:.6} fixed {lq:.6}");
                assert!((lf - lq).abs() <= 0.005 * lf + 2e-5, "f32 {lf} fixed {lq}");
            }
        }
        assert!(
            loss(
                &occ[1..],
                g,
                &FixedView::new(&k, &truth, &settings).unwrap(),
                FixedObservation::Mask(&mask_q)
            )
            .is_err()
        );
    }

    /// `score` (the model's camera and samples, no list built) is `FixedView::new` over
    /// `config.ray_settings()` then `loss`, bit for bit; the f32 loss reads the same integer
    /// observation as its float copy.
    #[test]
    fn score_is_the_view_of_the_config() {
        let mut config = crate::model::ModelConfig::new(crate::arch::NetConfig::TINY);
        config.depth_count = 37;
        config.depth_far = 5.5;
        let g = config.net.grid_size();
        let occ: std::vec::Vec<u8> = (0..g * g * g).map(|i| (i * 7919 % 256) as u8).collect();
        let depth: std::vec::Vec<u16> = (0..config.intrinsics.pixels())
            .map(|i| 3000 + (i * 13 % 2000) as u16)
            .collect();
        let pose = Pose::look_at(0.7, 0.3, 4.0);
        let settings = config.ray_settings().unwrap();
        let by_hand = FixedView::new(&config.intrinsics, &pose, &settings).unwrap();
        let obs = FixedObservation::Depth(&depth);
        assert_eq!(
            score(&config, &occ, &pose, obs).unwrap(),
            loss(&occ, g, &by_hand, obs).unwrap()
        );
        assert!(score(&config, &occ[1..], &pose, obs).is_err());
        let occ_f: std::vec::Vec<f32> = occ
            .iter()
            .map(|&b| crate::grid::byte_occupancy(b))
            .collect();
        let depth_f: std::vec::Vec<f32> = depth.iter().map(|&d| f32::from(d) / 1000.0).collect();
        let view = |observation| View {
            intrinsics: config.intrinsics,
            pose,
            observation,
        };
        let floats = consistency::loss(
            &Grid::new(&occ_f, g).unwrap(),
            &view(Observation::Depth(&depth_f)),
            &settings,
        );
        let bytes = consistency::loss(
            &Grid::new(&occ, g).unwrap(),
            &view(Observation::from(obs)),
            &settings,
        );
        assert_eq!(floats, bytes);
    }
}
