//! The pose-differentiable ray-consistency loss of one view, with its exact gradient.
//!
//! For the ray of pixel `p` with observation `v_p` and depth samples `d_1 < ... < d_N`:
//!
//! - the sample points `p_i = R (d_i r_p - t)` (`r_p` the pixel's camera-frame ray, see
//!   [`crate::geometry`]) read occupancies `o_i = T(occ, p_i)` (trilinear, [`crate::grid`]);
//!   the emptiness is `x_i = 1 - o_i`;
//! - the **event probabilities** are `q_i = P_{i-1} (1 - x_i)` (the ray stops at sample `i`)
//!   and `q_{N+1} = P_N` (it escapes), with `P_0 = 1`, `P_i = x_1 ... x_i`;
//! - the **event costs** are, for depth, `psi_i = |d_p - d_i|` and `psi_{N+1} = |d_max - d_p|`
//!   (`d_max` the background depth); for a mask with foreground probability `m_p` (1 = object),
//!   `psi_i = 1 - m_p` and `psi_{N+1} = m_p` (the paper's `|s_p - 1(i <= N)|`; the original
//!   code stored the complement, 1 = background);
//! - the per-pixel loss is `L_p = w_p sum_i q_i psi_i`, with `w_p = 1` on foreground pixels and
//!   the background weight on background ones (depth `>= d_max`, or `m_p < 0.5`); the view loss
//!   is the mean of `L_p` over the pixels.
//!
//! # The exact gradient
//!
//! Writing `L_p = w_p (psi_1 + sum_{i=1}^N P_i (psi_{i+1} - psi_i))`, the gradient is
//! `dL_p / dx_k = w_p P_{k-1} S_k` with `S_N = psi_{N+1} - psi_N` and
//! `S_k = (psi_{k+1} - psi_k) + x_{k+1} S_{k+1}`: one forward sweep (the `P`) and one backward
//! sweep (the `S`), with no division. (The original code divided `sum_{i>=k} (psi_{i+1} - psi_i)
//! P_i` by `x_k` clamped to 1e-8, which is wrong where a sample is fully occupied.) `S_k` is
//! the expected cost of continuing past sample `k` minus the cost of stopping there; summing
//! cost differences keeps it accurate in `f32` where both costs are nearly equal (for a mask
//! every difference but the last is 0 and `S_k` is a plain product; subtracting the two
//! expected costs instead loses most digits when the ray is almost surely blocked later).
//!
//! Then `dL/do_i = -dL/dx_i`; the trilinear weights scatter it to the 8 corners, and the
//! trilinear spatial gradient gives `g_i = dL/dp_i`, whence `dL/dt = -R^T sum_i g_i` and
//! `dL/dR = sum_i g_i (d_i r_p - t)^T`, which [`PoseGradient`] chains into a quaternion or
//! azimuth and elevation.
//!
//! Only the samples whose 8 corners are not all outside the grid are visited (a slab test per
//! ray); the others have `x_i = 1` and contribute nothing. All functions take shared
//! references and write only into caller buffers, so views can be evaluated from several threads
//! at once (one gradient buffer per thread).

use crate::consistency_fixed::{DEPTH_SCALE, FixedObservation};
use crate::error::{Error, Input, check_finite, check_len};
use crate::geometry::{Intrinsics, Mat3, Pose, Vec3};
#[cfg(target_arch = "wasm32")]
use crate::grid::interpolate_value;
use crate::grid::{Grid, Voxel, corner_weights, interpolate};

/// The largest number of depth samples per ray (the per-ray sweep keeps a 48-byte record per
/// sample on the stack: 6 KiB).
pub const MAX_DEPTH_SAMPLES: usize = 128;
/// The default depth range of the samples (grid units): the object at distance 4 spans [3, 5].
pub const DEFAULT_DEPTH_RANGE: (f32, f32) = (2.0, 6.0);
/// The default number of depth samples per ray (the paper's N = 80; the original code used 81).
pub const DEFAULT_DEPTH_SAMPLE_COUNT: usize = 80;
/// The depth of a pixel that sees no object.
pub const DEFAULT_BACKGROUND_DEPTH: f32 = 20.0;
/// The default weight of background pixels in the loss (the original experiments' `bgWt`).
pub const DEFAULT_BACKGROUND_WEIGHT: f32 = 0.2;

/// A validated list of depth samples: non-empty, finite, strictly increasing, at most
/// [`MAX_DEPTH_SAMPLES`] long; borrowed from the caller ([`DepthSamples::new`],
/// [`DepthSamples::linspace`]) or held inline ([`DepthSamples::evenly_spaced`], what a
/// model's config gives: no buffer to size).
#[derive(Clone, Copy, Debug)]
pub struct DepthSamples<'a> {
    depths: Depths<'a>,
}

// Inline on purpose: no allocation in `no_std`, and a list is 512 bytes at most.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug)]
enum Depths<'a> {
    Borrowed(&'a [f32]),
    Inline {
        values: [f32; MAX_DEPTH_SAMPLES],
        len: usize,
    },
}

/// Fills `out` with depths evenly spaced from `near` to `far`, both included.
fn fill_evenly(near: f32, far: f32, out: &mut [f32]) {
    let n = out.len();
    let step = if n > 1 {
        (far - near) / (n - 1) as f32
    } else {
        0.0
    };
    for (i, d) in out.iter_mut().enumerate() {
        *d = near + step * i as f32;
    }
    if let (true, Some(last)) = (n > 1, out.last_mut()) {
        *last = far;
    }
}

/// Checks a list of depths (see [`DepthSamples`]).
fn check_depths(depths: &[f32]) -> Result<(), Error> {
    if depths.is_empty() {
        return Err(Error::EmptyDepthSamples);
    }
    if depths.len() > MAX_DEPTH_SAMPLES {
        return Err(Error::TooManyDepthSamples {
            count: depths.len(),
        });
    }
    check_finite(depths, Input::DepthSamples)?;
    if depths.windows(2).any(|w| w[0] >= w[1]) {
        return Err(Error::UnsortedDepthSamples);
    }
    Ok(())
}

impl<'a> DepthSamples<'a> {
    /// Validates a list of depths.
    ///
    /// # Errors
    /// [`Error::EmptyDepthSamples`], [`Error::NonFinite`], [`Error::UnsortedDepthSamples`] or
    /// [`Error::TooManyDepthSamples`].
    pub fn new(depths: &'a [f32]) -> Result<DepthSamples<'a>, Error> {
        check_depths(depths)?;
        Ok(DepthSamples {
            depths: Depths::Borrowed(depths),
        })
    }

    /// Fills `out` with `out.len()` depths evenly spaced from `near` to `far` (both included)
    /// and validates them.
    ///
    /// # Errors
    /// As [`DepthSamples::new`] (e.g. `near >= far` with two or more samples).
    pub fn linspace(near: f32, far: f32, out: &'a mut [f32]) -> Result<DepthSamples<'a>, Error> {
        fill_evenly(near, far, out);
        DepthSamples::new(out)
    }

    /// The depths.
    pub fn as_slice(&self) -> &[f32] {
        match &self.depths {
            Depths::Borrowed(d) => d,
            Depths::Inline { values, len } => {
                debug_assert!(*len <= values.len(), "evenly_spaced checked the count");
                values.get(..*len).unwrap_or(values)
            }
        }
    }
}

impl DepthSamples<'static> {
    /// `count` depths evenly spaced from `near` to `far` (both included), held inline: the
    /// same values as [`DepthSamples::linspace`].
    ///
    /// # Errors
    /// As [`DepthSamples::new`].
    pub fn evenly_spaced(
        near: f32,
        far: f32,
        count: usize,
    ) -> Result<DepthSamples<'static>, Error> {
        let mut values = [0.0; MAX_DEPTH_SAMPLES];
        let out = values
            .get_mut(..count)
            .ok_or(Error::TooManyDepthSamples { count })?;
        fill_evenly(near, far, out);
        check_depths(out)?;
        Ok(DepthSamples {
            depths: Depths::Inline { values, len: count },
        })
    }
}

/// An observed image of the view: depth (grid units along the camera z axis, the background
/// depth where no object is seen) or mask (foreground probability, 1 = object), one value per
/// pixel in row-major order (`v * width + u`); as floats, or as the integers of
/// [`FixedObservation`] (`From` converts), which the loss reads as floats pixel by pixel.
#[derive(Clone, Copy, Debug)]
pub enum Observation<'a> {
    /// A depth image.
    Depth(&'a [f32]),
    /// A foreground mask (1 = object, 0 = background; soft values allowed).
    Mask(&'a [f32]),
    /// A depth image in 1/[`DEPTH_SCALE`] of a grid unit (the depth PNGs' unit): `d / 1000`.
    DepthU16(&'a [u16]),
    /// A foreground mask as bytes, `255` = object: `m / 255`.
    MaskU8(&'a [u8]),
}

impl<'a> From<FixedObservation<'a>> for Observation<'a> {
    fn from(o: FixedObservation<'a>) -> Observation<'a> {
        match o {
            FixedObservation::Depth(d) => Observation::DepthU16(d),
            FixedObservation::Mask(m) => Observation::MaskU8(m),
        }
    }
}

impl Observation<'_> {
    /// Values (one per pixel).
    fn len(&self) -> usize {
        match self {
            Observation::Depth(v) | Observation::Mask(v) => v.len(),
            Observation::DepthU16(v) => v.len(),
            Observation::MaskU8(v) => v.len(),
        }
    }

    /// Checks that float values are finite (integers always are).
    fn check_finite(&self) -> Result<(), Error> {
        match self {
            Observation::Depth(v) | Observation::Mask(v) => check_finite(v, Input::Observation),
            Observation::DepthU16(_) | Observation::MaskU8(_) => Ok(()),
        }
    }
}

/// The loss's settings: depth samples, background depth and background weight.
#[derive(Clone, Copy, Debug)]
pub struct RaySettings<'a> {
    depths: DepthSamples<'a>,
    background_depth: f32,
    background_weight: f32,
}

impl<'a> RaySettings<'a> {
    /// Settings from their parts.
    ///
    /// # Errors
    /// [`Error::NonFinite`] or [`Error::InvalidSetting`] for a non-finite background depth, or a
    /// background weight that is negative or not finite.
    pub fn new(
        depths: DepthSamples<'a>,
        background_depth: f32,
        background_weight: f32,
    ) -> Result<RaySettings<'a>, Error> {
        if !background_depth.is_finite() || !background_weight.is_finite() {
            return Err(Error::NonFinite {
                input: Input::Setting,
            });
        }
        if background_weight < 0.0 {
            return Err(Error::InvalidSetting);
        }
        Ok(RaySettings {
            depths,
            background_depth,
            background_weight,
        })
    }

    /// The default settings over the given samples: background depth 20, background weight 0.2.
    pub fn with_defaults(depths: DepthSamples<'a>) -> RaySettings<'a> {
        RaySettings {
            depths,
            background_depth: DEFAULT_BACKGROUND_DEPTH,
            background_weight: DEFAULT_BACKGROUND_WEIGHT,
        }
    }

    /// The depth samples.
    pub fn depths(&self) -> &[f32] {
        self.depths.as_slice()
    }

    /// The background depth `d_max`.
    pub fn background_depth(&self) -> f32 {
        self.background_depth
    }

    /// The weight of background pixels.
    pub fn background_weight(&self) -> f32 {
        self.background_weight
    }
}

impl Default for RaySettings<'static> {
    /// The project's defaults: [`DEFAULT_DEPTH_SAMPLE_COUNT`] samples over
    /// [`DEFAULT_DEPTH_RANGE`], background depth 20, background weight 0.2.
    fn default() -> RaySettings<'static> {
        let (near, far) = DEFAULT_DEPTH_RANGE;
        match DepthSamples::evenly_spaced(near, far, DEFAULT_DEPTH_SAMPLE_COUNT) {
            Ok(depths) => RaySettings::with_defaults(depths),
            // The defaults are valid (tested); an empty list would fail every loss call.
            Err(_) => RaySettings::with_defaults(DepthSamples {
                depths: Depths::Borrowed(&[]),
            }),
        }
    }
}

/// One view to check a shape against: its camera, its pose and its observed image.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// The camera of the observation image.
    pub intrinsics: Intrinsics,
    /// The pose of the camera relative to the shape.
    pub pose: Pose,
    /// The observed depth or mask, `intrinsics.width * intrinsics.height` values.
    pub observation: Observation<'a>,
}

/// The gradient of a view loss with respect to the pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseGradient {
    /// `dL/dR`, with respect to the entries of the rotation matrix.
    pub rotation: Mat3,
    /// `dL/dt`.
    pub translation: Vec3,
}

impl PoseGradient {
    /// The gradient with respect to the four components of a quaternion `q` (not necessarily
    /// unit) whose normalisation is the pose's rotation; see
    /// [`crate::geometry::quaternion_gradient`].
    ///
    /// # Errors
    /// As [`crate::geometry::Quat::new`] for `q`.
    pub fn quaternion(&self, q: [f32; 4]) -> Result<[f32; 4], Error> {
        crate::geometry::quaternion_gradient(q, &self.rotation)
    }

    /// The gradient with respect to the azimuth and elevation (radians) of a pose built by
    /// [`Pose::look_at`].
    pub fn azimuth_elevation(&self, azimuth: f32, elevation: f32) -> (f32, f32) {
        crate::geometry::azimuth_elevation_gradient(azimuth, elevation, &self.rotation)
    }
}

/// The per-pixel quantities of the loss.
#[derive(Clone, Copy)]
pub(crate) struct PixelCost {
    /// `|d_p - d_i|` is `(psi_target - d_i).abs()` for depth; a constant for masks.
    pub(crate) kind: CostKind,
    /// `psi_{N+1}`.
    pub(crate) escape: f32,
    /// `w_p`.
    pub(crate) weight: f32,
}

/// How a pixel's event cost depends on the sample's depth.
#[derive(Clone, Copy)]
pub(crate) enum CostKind {
    /// `|d_p - d_i|`, with the pixel's depth `d_p`.
    Depth(f32),
    /// The same cost at every depth (a mask's `1 - m_p`).
    Constant(f32),
}

impl PixelCost {
    pub(crate) fn new(
        obs: &Observation<'_>,
        index: usize,
        settings: &RaySettings<'_>,
    ) -> PixelCost {
        let depth =
            |d: Option<f32>| PixelCost::depth(d.unwrap_or(settings.background_depth), settings);
        let mask = |m: Option<f32>| PixelCost::mask(m.unwrap_or(0.0), settings);
        match *obs {
            Observation::Depth(d) => depth(d.get(index).copied()),
            Observation::DepthU16(d) => {
                depth(d.get(index).map(|&v| f32::from(v) / f32::from(DEPTH_SCALE)))
            }
            Observation::Mask(m) => mask(m.get(index).copied()),
            Observation::MaskU8(m) => mask(m.get(index).map(|&v| f32::from(v) / 255.0)),
        }
    }

    /// The cost of a pixel observed at depth `d`.
    #[inline(always)]
    fn depth(d: f32, settings: &RaySettings<'_>) -> PixelCost {
        let background = d >= settings.background_depth;
        PixelCost {
            kind: CostKind::Depth(d),
            escape: (settings.background_depth - d).abs(),
            weight: if background {
                settings.background_weight
            } else {
                1.0
            },
        }
    }

    /// The cost of a pixel of foreground probability `m`.
    #[inline(always)]
    fn mask(m: f32, settings: &RaySettings<'_>) -> PixelCost {
        PixelCost {
            kind: CostKind::Constant(1.0 - m),
            escape: m,
            weight: if m < 0.5 {
                settings.background_weight
            } else {
                1.0
            },
        }
    }

    #[inline(always)]
    pub(crate) fn at(&self, depth: f32) -> f32 {
        match self.kind {
            CostKind::Depth(d) => (d - depth).abs(),
            CostKind::Constant(c) => c,
        }
    }
}

/// What one pass over the pixels accumulates.
pub(crate) struct Totals {
    /// The sum of the pixels' weighted losses (then their mean).
    pub(crate) loss: f32,
    /// `sum over rays of (sum_i d_i g_i) r_p^T`.
    pub(crate) rot: Mat3,
    /// `sum over all samples of g_i`.
    pub(crate) sum_g: Vec3,
}

/// Checks the inputs shared by every entry point.
pub(crate) fn check_view(view: &View<'_>) -> Result<(), Error> {
    view.intrinsics.validate()?;
    view.pose.validate()?;
    let obs = &view.observation;
    check_len(obs.len(), view.intrinsics.pixels(), Input::Observation)?;
    obs.check_finite()
}

/// The range `[lo, hi)` of sample indices whose points may read a nonzero value: the ray's
/// interval inside the grid's padded box (a little enlarged, so rounding never drops a sample).
#[inline]
fn sample_range<V: Voxel>(
    grid: &Grid<'_, V>,
    origin: Vec3,
    dir: Vec3,
    depths: &[f32],
) -> (usize, usize) {
    sample_range_at(grid.scale(), origin, dir, depths)
}

/// [`sample_range`] for a grid of `scale = (G - 1) / 2`.
#[inline]
pub(crate) fn sample_range_at(
    scale: f32,
    origin: Vec3,
    dir: Vec3,
    depths: &[f32],
) -> (usize, usize) {
    // Some corner is inside iff -1 < g < G on each axis: |c| < 1 + 2 / (G - 1).
    let bound = 1.0 + 1.0 / scale + 1e-4;
    let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
    for (o, d) in [(origin.x, dir.x), (origin.y, dir.y), (origin.z, dir.z)] {
        if d.abs() < 1e-12 {
            if o.abs() >= bound {
                return (0, 0);
            }
        } else {
            let (a, b) = ((-bound - o) / d, (bound - o) / d);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    if t0.is_nan() || t1.is_nan() || t0 > t1 {
        return (0, 0);
    }
    // Samples per unit of depth, for the estimates (0 for fewer than two distinct depths).
    let per = match (depths.first(), depths.last()) {
        (Some(&first), Some(&last)) if last > first => (depths.len() - 1) as f32 / (last - first),
        _ => 0.0,
    };
    let lo = count_below(depths, per, t0, false);
    let hi = count_below(depths, per, t1, true);
    (lo, hi.max(lo))
}

/// How many of the ascending `depths` are below `t` (`d < t`, or with `inclusive` `d <= t`):
/// `depths.partition_point(..)`, found from where `t` falls between the first and last
/// depth (`per` samples per unit of depth: exact for evenly spaced samples up to rounding),
/// then moved by at most three places, and by the binary search only if that fails: a ray's
/// range without the search's chain of dependent loads (a quarter of the time of a view's
/// loss, measured). On wasm32 the binary search alone: the estimate cost 420 B of module,
/// over its budget (docs/EMBEDDING.md), for the same values.
#[inline]
fn count_below(depths: &[f32], per: f32, t: f32, inclusive: bool) -> usize {
    let below = |d: f32| if inclusive { d <= t } else { d < t };
    if cfg!(target_arch = "wasm32") {
        return depths.partition_point(|&d| below(d));
    }
    let n = depths.len();
    let Some(&first) = depths.first() else {
        return 0;
    };
    // The index of the depth nearest `t` (saturating: -inf and NaN give 0, +inf n).
    let at = ((t - first) * per + 0.5) as usize;
    let mut i = at.min(n);
    let holds = |k: usize| depths.get(k).is_some_and(|&d| below(d));
    for _ in 0..3 {
        let down = i > 0 && !holds(i - 1);
        let up = holds(i);
        match (down, up) {
            (false, false) => return i,
            (true, false) => i -= 1,
            (false, true) => i += 1,
            // Not a prefix (unsorted depths): the search's answer.
            (true, true) => break,
        }
    }
    depths.partition_point(|&d| below(d))
}

/// One pass over every pixel: the loss, and with `GRAD` the gradients: a copy for each
/// `GRAD` without the other's branches ([`sweep_body`] inlined), except on wasm32, where both
/// call one shared copy that takes the flag at run time (3 KB less module; the loss computes
/// the same values either way).
fn sweep<V: Voxel, const GRAD: bool>(
    grid: &Grid<'_, V>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    grid_grad: &mut [f32],
) -> Totals {
    #[cfg(target_arch = "wasm32")]
    {
        sweep_shared(grid, view, settings, GRAD, grid_grad)
    }
    #[cfg(not(target_arch = "wasm32"))]
    {
        sweep_body(grid, view, settings, GRAD, grid_grad)
    }
}

/// [`sweep_body`] out of line, for both flags.
#[cfg(target_arch = "wasm32")]
#[inline(never)]
fn sweep_shared<V: Voxel>(
    grid: &Grid<'_, V>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    grad: bool,
    grid_grad: &mut [f32],
) -> Totals {
    sweep_body(grid, view, settings, grad, grid_grad)
}

/// [`sweep`]'s pass, with the flag as a parameter.
#[inline(always)]
fn sweep_body<V: Voxel>(
    grid: &Grid<'_, V>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    grad: bool,
    grid_grad: &mut [f32],
) -> Totals {
    let k = &view.intrinsics;
    let r = view.pose.rotation.to_matrix();
    let t = view.pose.translation;
    let origin = -r.mul_vec(t);
    let depths = settings.depths();
    let npix = k.pixels() as f32;
    let scale = grid.scale();
    let mut totals = Totals {
        loss: 0.0,
        rot: Mat3::ZERO,
        sum_g: Vec3::ZERO,
    };
    // Per-ray scratch: what the backward sweep needs of each visited sample.
    let mut records = [Record::EMPTY; MAX_DEPTH_SAMPLES];
    for v in 0..k.height {
        for u in 0..k.width {
            let index = v * k.width + u;
            let cost = PixelCost::new(&view.observation, index, settings);
            let ray = k.ray(u, v);
            let dir = r.mul_vec(ray);
            let (lo, hi) = sample_range(grid, origin, dir, depths);
            // `get`: `sample_range` gives `lo <= hi <= depths.len()` (no panic path).
            debug_assert!(lo <= hi && hi <= depths.len(), "sample range in the depths");
            let visited = depths.get(lo..hi).unwrap_or_default();

            // Forward: L_p = sum_i P_{i-1} o_i psi_i + P_N psi_{N+1}.
            let mut trans = 1.0f32;
            let mut lp = 0.0f32;
            for (n, &d) in visited.iter().enumerate() {
                // On wasm32, where the flag is known at run time only, the record and the
                // gradient are made only with `grad`, so that the loss's pass skips them;
                // elsewhere (a constant flag) the form the other targets were measured with.
                #[cfg(target_arch = "wasm32")]
                let o = match grid.locate(origin + dir * d) {
                    Some(cell) => {
                        let v = grid.corner_values(&cell);
                        if grad {
                            let (o, dg) = interpolate(&v, cell.frac);
                            if let Some(slot) = records.get_mut(n) {
                                *slot = Record {
                                    cell: Some(cell),
                                    dg,
                                    x: 1.0 - o,
                                    trans,
                                };
                            }
                            o
                        } else {
                            interpolate_value(&v, cell.frac)
                        }
                    }
                    None => {
                        if let (true, Some(slot)) = (grad, records.get_mut(n)) {
                            *slot = Record {
                                trans,
                                ..Record::EMPTY
                            };
                        }
                        0.0
                    }
                };
                #[cfg(target_arch = "wasm32")]
                {
                    lp += trans * o * cost.at(d);
                }
                #[cfg(not(target_arch = "wasm32"))]
                let (o, rec) = match grid.locate(origin + dir * d) {
                    Some(cell) => {
                        let (o, dg) = interpolate(&grid.corner_values(&cell), cell.frac);
                        (
                            o,
                            Record {
                                cell: Some(cell),
                                dg,
                                x: 1.0 - o,
                                trans,
                            },
                        )
                    }
                    None => (
                        0.0,
                        Record {
                            trans,
                            ..Record::EMPTY
                        },
                    ),
                };
                #[cfg(not(target_arch = "wasm32"))]
                {
                    lp += trans * o * cost.at(d);
                    if let (true, Some(slot)) = (grad, records.get_mut(n)) {
                        *slot = rec;
                    }
                }
                trans *= 1.0 - o;
            }
            lp += trans * cost.escape;
            totals.loss += cost.weight * lp;

            if !grad {
                continue;
            }
            // Backward: S_k = (psi_{k+1} - psi_k) + x_{k+1} S_{k+1}; dL/dx_k = P_{k-1} S_k.
            // Past the last visited sample every x is 1, so the ray escapes from there.
            let coef = cost.weight / npix;
            let mut s = match visited.last() {
                Some(&d) => cost.escape - cost.at(d),
                None => 0.0,
            };
            let (mut g_sum, mut gd_sum) = (Vec3::ZERO, Vec3::ZERO);
            for (n, (&d, rec)) in visited.iter().zip(records.iter()).enumerate().rev() {
                let d_occ = -rec.trans * s * coef;
                if let Some(&prev) = n.checked_sub(1).and_then(|m| visited.get(m)) {
                    s = (cost.at(d) - cost.at(prev)) + rec.x * s;
                }
                let Some(cell) = rec.cell else {
                    continue;
                };
                if !grid_grad.is_empty() {
                    scatter(grid, &cell, d_occ, grid_grad);
                }
                let g = rec.dg * (d_occ * scale);
                g_sum += g;
                gd_sum += g * d;
            }
            totals.rot = totals.rot.add(&Mat3::outer(gd_sum, ray));
            totals.sum_g += g_sum;
        }
    }
    totals.loss /= npix;
    totals
}

/// What the forward sweep keeps of one visited sample for the backward sweep.
#[derive(Clone, Copy)]
struct Record {
    /// The sample's cell, `None` if all its corners are outside.
    cell: Option<crate::grid::Cell>,
    /// Spatial gradient of the occupancy, per cell.
    dg: Vec3,
    /// Emptiness `x_k`.
    x: f32,
    /// Transmittance before the sample, `P_{k-1}`.
    trans: f32,
}

impl Record {
    const EMPTY: Record = Record {
        cell: None,
        dg: Vec3::ZERO,
        x: 1.0,
        trans: 0.0,
    };
}

/// Adds `d_occ` times the trilinear weights of `cell` to the gradient buffer.
#[inline(always)]
fn scatter<V: Voxel>(grid: &Grid<'_, V>, cell: &crate::grid::Cell, d_occ: f32, grad: &mut [f32]) {
    let w = corner_weights(cell.frac);
    if grid.interior(cell) {
        let g = grid.size();
        let b = grid.flat(cell);
        let offsets = [0, 1, g, g + 1, g * g, g * g + 1, g * g + g, g * g + g + 1];
        for (off, wc) in offsets.iter().zip(w.iter()) {
            if let Some(slot) = grad.get_mut(b + off) {
                *slot += d_occ * wc;
            }
        }
    } else {
        for (corner, wc) in w.iter().enumerate() {
            if let Some(slot) = grid
                .corner_index(cell, corner)
                .and_then(|i| grad.get_mut(i))
            {
                *slot += d_occ * wc;
            }
        }
    }
}

/// The consistency loss of one view: the mean over pixels of the weighted expected event cost.
///
/// # Errors
/// [`Error::BufferSize`] if the observation does not have one value per pixel,
/// [`Error::NonFinite`] for a non-finite observation or translation,
/// [`Error::DegenerateIntrinsics`] for bad intrinsics.
pub fn loss<V: Voxel>(
    grid: &Grid<'_, V>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
) -> Result<f32, Error> {
    check_view(view)?;
    Ok(sweep::<V, false>(grid, view, settings, &mut []).loss)
}

/// The consistency loss of one view and its exact gradient: `grid_grad` (`G^3` values, laid out
/// as the grid) is **incremented** by `dL/docc`, so the gradients of several views of one shape
/// can be accumulated into one buffer; the pose gradient is returned.
///
/// # Errors
/// As [`loss`], and [`Error::BufferSize`] if `grid_grad` does not have `G^3` values.
pub fn loss_and_gradient<V: Voxel>(
    grid: &Grid<'_, V>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    grid_grad: &mut [f32],
) -> Result<(f32, PoseGradient), Error> {
    check_view(view)?;
    check_len(grid_grad.len(), grid.values().len(), Input::GridGradient)?;
    let totals = sweep::<V, true>(grid, view, settings, grid_grad);
    Ok(pose_gradient(view, totals))
}

/// The consistency loss of one view and its gradient with respect to the pose only: the same
/// values as [`loss_and_gradient`] without the `G^3` occupancy gradient buffer (what pose
/// refinement needs, in a quarter of the memory on a device).
///
/// # Errors
/// As [`loss`].
pub fn loss_and_pose_gradient<V: Voxel>(
    grid: &Grid<'_, V>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
) -> Result<(f32, PoseGradient), Error> {
    check_view(view)?;
    Ok(pose_gradient(
        view,
        sweep::<V, true>(grid, view, settings, &mut []),
    ))
}

/// The loss and pose gradient from a gradient sweep's totals.
pub(crate) fn pose_gradient(view: &View<'_>, totals: Totals) -> (f32, PoseGradient) {
    let r = view.pose.rotation.to_matrix();
    let t = view.pose.translation;
    // dL/dR = sum_i g_i (d_i r_p - t)^T; dL/dt = -R^T sum_i g_i.
    let rotation = totals.rot.add(&Mat3::outer(totals.sum_g, t).scale(-1.0));
    let translation = -r.transpose().mul_vec(totals.sum_g);
    (
        totals.loss,
        PoseGradient {
            rotation,
            translation,
        },
    )
}

/// The expected depth `sum_i q_i d_i + q_{N+1} d_max` and the expected mask `1 - q_{N+1}` of
/// every pixel of a camera at `pose`, for figures. Either output may be empty to skip it;
/// otherwise each holds one value per pixel, row-major.
///
/// # Errors
/// [`Error::BufferSize`] for an output of the wrong size, and the intrinsics and pose errors of
/// [`loss`].
pub fn expected_images<V: Voxel>(
    grid: &Grid<'_, V>,
    intrinsics: &Intrinsics,
    pose: &Pose,
    settings: &RaySettings<'_>,
    depth_out: &mut [f32],
    mask_out: &mut [f32],
) -> Result<(), Error> {
    intrinsics.validate()?;
    pose.validate()?;
    let npix = intrinsics.pixels();
    for out in [&*depth_out, &*mask_out] {
        if !out.is_empty() {
            check_len(out.len(), npix, Input::Output)?;
        }
    }
    let r = pose.rotation.to_matrix();
    let origin = -r.mul_vec(pose.translation);
    let depths = settings.depths();
    for v in 0..intrinsics.height {
        for u in 0..intrinsics.width {
            let dir = r.mul_vec(intrinsics.ray(u, v));
            let (lo, hi) = sample_range(grid, origin, dir, depths);
            let (mut trans, mut depth) = (1.0f32, 0.0f32);
            for &d in &depths[lo..hi] {
                let o = grid.sample(origin + dir * d).value;
                depth += trans * o * d;
                trans *= 1.0 - o;
            }
            depth += trans * settings.background_depth;
            let index = v * intrinsics.width + u;
            if let Some(slot) = depth_out.get_mut(index) {
                *slot = depth;
            }
            if let Some(slot) = mask_out.get_mut(index) {
                *slot = 1.0 - trans;
            }
        }
    }
    Ok(())
}

/// The event probabilities of the ray of pixel `(u, v)`: `out[i] = q_{i+1}` for the `N` depth
/// samples and `out[N] = q_{N+1}` (the ray escapes). They sum to 1 (for occupancies in [0, 1]).
///
/// # Errors
/// [`Error::BufferSize`] if `out` does not have `N + 1` values or `(u, v)` is outside the image,
/// and the intrinsics and pose errors of [`loss`].
pub fn event_probabilities<V: Voxel>(
    grid: &Grid<'_, V>,
    intrinsics: &Intrinsics,
    pose: &Pose,
    settings: &RaySettings<'_>,
    pixel: (usize, usize),
    out: &mut [f32],
) -> Result<(), Error> {
    intrinsics.validate()?;
    pose.validate()?;
    let depths = settings.depths();
    check_len(out.len(), depths.len() + 1, Input::Events)?;
    let (u, v) = pixel;
    if u >= intrinsics.width || v >= intrinsics.height {
        return Err(Error::BufferSize {
            input: Input::Output,
            expected: intrinsics.pixels(),
            actual: v.saturating_mul(intrinsics.width).saturating_add(u),
        });
    }
    let r = pose.rotation.to_matrix();
    let origin = -r.mul_vec(pose.translation);
    let dir = r.mul_vec(intrinsics.ray(u, v));
    let mut trans = 1.0f32;
    for (slot, &d) in out.iter_mut().zip(depths.iter()) {
        let o = grid.sample(origin + dir * d).value;
        *slot = trans * o;
        trans *= 1.0 - o;
    }
    if let Some(last) = out.last_mut() {
        *last = trans;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Quat;

    const G: usize = 8;

    fn ball() -> [f32; G * G * G] {
        let mut v = [0.0; G * G * G];
        for (n, val) in v.iter_mut().enumerate() {
            let c = |i: usize| -1.0 + 2.0 * i as f32 / (G - 1) as f32;
            let (x, y, z) = (c(n % G), c((n / G) % G), c(n / (G * G)));
            *val = if x * x + y * y + z * z < 0.5 {
                0.9
            } else {
                0.05
            };
        }
        v
    }

    #[test]
    fn sample_counts_equal_the_binary_search() {
        // Evenly spaced depths (every length up to 128, odd ends), uneven ones, one depth,
        // and thresholds inside, outside, exactly on samples, infinite.
        let mut state = 0x2545_f491u32;
        let mut rnd = move || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32
        };
        let mut buf = [0.0f32; 128];
        for case in 0..600 {
            let n = 1 + case % 128;
            let d = &mut buf[..n];
            let (near, far) = (0.1 + 3.0 * rnd(), 4.0 + 5.0 * rnd());
            if n == 1 {
                d[0] = near;
            } else {
                DepthSamples::linspace(near, far, d).unwrap();
            }
            if case % 3 == 1 {
                // Uneven: squared spacing.
                for (i, v) in d.iter_mut().enumerate() {
                    let f = i as f32 / n as f32;
                    *v = near + (far - near) * f * f;
                }
            }
            let on = d[(rnd() * (n - 1) as f32) as usize];
            for t in [
                near + (far - near + 2.0) * rnd() - 1.0,
                on,
                on + 1e-6,
                on - 1e-6,
                f32::INFINITY,
                f32::NEG_INFINITY,
                near,
                far,
            ] {
                let per = if n > 1 {
                    (n - 1) as f32 / (d[n - 1] - d[0])
                } else {
                    0.0
                };
                assert_eq!(
                    count_below(d, per, t, false),
                    d.partition_point(|&x| x < t),
                    "case {case} n {n} t {t} <"
                );
                assert_eq!(
                    count_below(d, per, t, true),
                    d.partition_point(|&x| x <= t),
                    "case {case} n {n} t {t} <="
                );
            }
        }
        assert_eq!(count_below(&[], 1.0, 1.0, false), 0);
    }

    fn depths() -> [f32; 40] {
        let mut d = [0.0; 40];
        DepthSamples::linspace(2.0, 6.0, &mut d).unwrap();
        d
    }

    #[test]
    fn ball_seen_by_its_own_render_beats_an_empty_guess() {
        let vals = ball();
        let grid = Grid::new(&vals, G).unwrap();
        let d = depths();
        let settings = RaySettings::with_defaults(DepthSamples::new(&d).unwrap());
        let k = Intrinsics::new(8.0, 8.0, 4.0, 4.0, 8, 8).unwrap();
        let pose = Pose::look_at(0.3, 0.2, 4.0);
        let mut depth = [0.0; 64];
        expected_images(&grid, &k, &pose, &settings, &mut depth, &mut []).unwrap();
        let view = View {
            intrinsics: k,
            pose,
            observation: Observation::Depth(&depth),
        };
        let good = loss(&grid, &view, &settings).unwrap();
        let empty = [0.0f32; G * G * G];
        let bad = loss(&Grid::new(&empty, G).unwrap(), &view, &settings).unwrap();
        assert!(good < bad, "{good} vs {bad}");
    }

    #[test]
    fn events_sum_to_one() {
        let vals = ball();
        let grid = Grid::new(&vals, G).unwrap();
        let d = depths();
        let settings = RaySettings::with_defaults(DepthSamples::new(&d).unwrap());
        let mut q = [0.0; 41];
        let pose = Pose::look_at(1.0, -0.2, 4.0);
        event_probabilities(
            &grid,
            &Intrinsics::DEFAULT,
            &pose,
            &settings,
            (16, 15),
            &mut q,
        )
        .unwrap();
        let s: f32 = q.iter().sum();
        assert!((s - 1.0).abs() < 1e-5, "{s}");
        assert!(q[40] < 0.5, "the central ray should hit the ball");
    }

    #[test]
    fn gradient_accumulates_and_bad_inputs_are_errors() {
        let vals = ball();
        let grid = Grid::new(&vals, G).unwrap();
        let d = depths();
        let settings = RaySettings::with_defaults(DepthSamples::new(&d).unwrap());
        let k = Intrinsics::new(8.0, 8.0, 4.0, 4.0, 8, 8).unwrap();
        let mask = [1.0; 64];
        let view = View {
            intrinsics: k,
            pose: Pose::look_at(0.0, 0.0, 4.0),
            observation: Observation::Mask(&mask),
        };
        let mut g1 = [0.0; G * G * G];
        let (l, _) = loss_and_gradient(&grid, &view, &settings, &mut g1).unwrap();
        assert!((l - loss(&grid, &view, &settings).unwrap()).abs() < 1e-7);
        let mut g2 = g1;
        loss_and_gradient(&grid, &view, &settings, &mut g2).unwrap();
        assert!(
            g1.iter()
                .zip(g2.iter())
                .all(|(a, b)| (2.0 * a - b).abs() < 1e-6)
        );
        assert!(g1.iter().any(|&g| g != 0.0));

        let short = [1.0; 63];
        let bad = View {
            observation: Observation::Mask(&short),
            ..view
        };
        assert!(matches!(
            loss(&grid, &bad, &settings),
            Err(Error::BufferSize { .. })
        ));
        let nan = [f32::NAN; 64];
        let bad = View {
            observation: Observation::Depth(&nan),
            ..view
        };
        assert!(matches!(
            loss(&grid, &bad, &settings),
            Err(Error::NonFinite { .. })
        ));
        let (lp, gp) = loss_and_pose_gradient(&grid, &view, &settings).unwrap();
        let (lg, gg) = loss_and_gradient(&grid, &view, &settings, &mut g2).unwrap();
        assert_eq!((lp.to_bits(), gp), (lg.to_bits(), gg));
        let mut small = [0.0; 3];
        assert!(loss_and_gradient(&grid, &view, &settings, &mut small).is_err());
        let bad = View {
            pose: Pose {
                rotation: Quat::IDENTITY,
                translation: Vec3::new(f32::INFINITY, 0.0, 0.0),
            },
            ..view
        };
        assert!(loss(&grid, &bad, &settings).is_err());
        assert_eq!(
            DepthSamples::new(&[]).unwrap_err(),
            Error::EmptyDepthSamples
        );
        assert_eq!(
            DepthSamples::new(&[1.0, 1.0]).unwrap_err(),
            Error::UnsortedDepthSamples
        );
        assert!(RaySettings::new(DepthSamples::new(&d).unwrap(), 20.0, -1.0).is_err());
        // Inline samples: the same values as a linspace, and the same checks.
        let mut buf = [0.0; DEFAULT_DEPTH_SAMPLE_COUNT];
        let by_hand = DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap();
        assert_eq!(RaySettings::default().depths(), by_hand.as_slice());
        assert_eq!(
            DepthSamples::evenly_spaced(2.0, 6.0, 0).unwrap_err(),
            Error::EmptyDepthSamples
        );
        assert_eq!(
            DepthSamples::evenly_spaced(2.0, 6.0, MAX_DEPTH_SAMPLES + 1).unwrap_err(),
            Error::TooManyDepthSamples {
                count: MAX_DEPTH_SAMPLES + 1
            }
        );
        assert_eq!(
            DepthSamples::evenly_spaced(6.0, 2.0, 3).unwrap_err(),
            Error::UnsortedDepthSamples
        );
        // An integer observation of the wrong size is an error too.
        let short = View {
            observation: Observation::MaskU8(&[255; 3]),
            ..view
        };
        assert!(loss(&grid, &short, &settings).is_err());
    }
}
