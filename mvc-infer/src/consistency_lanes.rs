//! The consistency loss of [`crate::consistency::loss`] and
//! [`crate::consistency::loss_and_gradient`] for `f32` grids, eight rays at a time over a
//! zero-padded copy of the grid: the same values, bit for bit, in less time on hosts (the
//! trainer).
//!
//! Why: the trainer scores every pose hypothesis of every image with the loss (192 views a
//! step at the paper's sizes) and takes the gradient of 24 more, and the one-ray sweep is a
//! chain of dependent multiply-adds with a padding check per sample. Here each sample reads
//! its 8 corners from a grid with one cell of zeros on every side ([`PaddedGrid`],
//! `(G + 2)^3` values in a caller buffer), so no sample branches, and eight neighbouring rays
//! advance together in SIMD lanes. `cargo bench --bench consistency`, one view, one thread
//! (AMD EPYC Zen 5): loss 351 -> 209 us, loss and gradients 686 -> 365 us.
//!
//! Why the same bits: every ray's samples are visited in the same order with the same
//! operations as in [`crate::consistency::loss`] (a sample whose corners are all padding
//! reads 0, as there); a sample outside a ray's range leaves that lane untouched; the rays'
//! losses are summed in pixel order as there. The gradient's backward sweep runs ray by ray in
//! pixel order on what the forward recorded, as there, and scatters into a padded gradient
//! buffer: each in-grid corner receives the same additions in the same order (the padding's
//! are dropped by [`unpad`]).
//!
//! On x86-64 builds with AVX2 (the host's `x86-64-v3`) the forward sweep runs in
//! `kernels::x86_rays`; elsewhere in the portable loop below. The gradient keeps a record of
//! 36 bytes per sample and ray on the stack (36 KiB at the 128-sample maximum): a host entry
//! point; devices use [`crate::consistency`].

use crate::consistency::{
    CostKind, MAX_DEPTH_SAMPLES, Observation, PixelCost, PoseGradient, RaySettings, Totals, View,
    check_view, pose_gradient, sample_range_at,
};
use crate::error::{Error, Input, check_len};
use crate::geometry::{Mat3, Vec3};
use crate::grid::{Grid, corner_weights, interpolate, locate};

/// Rays advanced together.
pub const LANES: usize = 8;

/// The number of values of a padded copy of a grid of `size` cells a side, `(size + 2)^3`
/// (`None` if it overflows).
pub fn padded_len(size: usize) -> Option<usize> {
    let p = size.checked_add(2)?;
    p.checked_mul(p)?.checked_mul(p)
}

/// A grid with one cell of zeros on every side, in a caller buffer (see the module docs).
#[derive(Clone, Copy, Debug)]
pub struct PaddedGrid<'a> {
    values: &'a [f32],
    size: usize,
    scale: f32,
}

impl<'a> PaddedGrid<'a> {
    /// Copies `grid` into `buf` (exactly [`padded_len`] of its size) with a border of zeros.
    ///
    /// # Errors
    /// [`Error::BufferSize`] if `buf` has the wrong length.
    pub fn new(grid: &Grid<'_, f32>, buf: &'a mut [f32]) -> Result<PaddedGrid<'a>, Error> {
        let g = grid.size();
        let expected = padded_len(g).unwrap_or(usize::MAX);
        check_len(buf.len(), expected, Input::Grid)?;
        buf.fill(0.0);
        let p = g + 2;
        for (row, src) in grid.values().chunks_exact(g).enumerate() {
            let (z, y) = (row / g, row % g);
            let at = ((z + 1) * p + y + 1) * p + 1;
            if let Some(dst) = buf.get_mut(at..at + g) {
                dst.copy_from_slice(src);
            }
        }
        Ok(PaddedGrid {
            values: buf,
            size: g,
            scale: (g - 1) as f32 * 0.5,
        })
    }

    /// The number of cells a side of the grid it copies, `G`.
    pub fn size(&self) -> usize {
        self.size
    }
}

/// The consistency loss of one view, as [`crate::consistency::loss`] of the grid `grid`
/// copies (the same bits).
///
/// # Errors
/// As [`crate::consistency::loss`].
pub fn loss(
    grid: &PaddedGrid<'_>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
) -> Result<f32, Error> {
    check_view(view)?;
    Ok(sweep_view::<false>(grid, view, settings, &mut [], true).loss)
}

/// The consistency loss of one view and its gradients, as
/// [`crate::consistency::loss_and_gradient`] of the grid `grid` copies (the same bits), but
/// with `dL/docc` **added** into `padded_grad`, a buffer of [`padded_len`] values laid out as
/// the padded grid: start it at zero, add every view of the shape, then [`unpad`] it.
///
/// # Errors
/// As [`crate::consistency::loss_and_gradient`], and [`Error::BufferSize`] if `padded_grad`
/// has the wrong length.
pub fn loss_and_gradient(
    grid: &PaddedGrid<'_>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    padded_grad: &mut [f32],
) -> Result<(f32, PoseGradient), Error> {
    check_view(view)?;
    check_len(padded_grad.len(), grid.values.len(), Input::GridGradient)?;
    let totals = sweep_view::<true>(grid, view, settings, padded_grad, true);
    Ok(pose_gradient(view, totals))
}

/// Copies the interior of a padded gradient buffer (`(G + 2)^3` values) into `out` (`G^3`, the
/// grid layout).
///
/// # Errors
/// [`Error::BufferSize`] if either length is wrong for `size`.
pub fn unpad(padded: &[f32], size: usize, out: &mut [f32]) -> Result<(), Error> {
    check_len(
        padded.len(),
        padded_len(size).unwrap_or(usize::MAX),
        Input::GridGradient,
    )?;
    let cells = size.checked_mul(size).and_then(|s| s.checked_mul(size));
    check_len(out.len(), cells.unwrap_or(usize::MAX), Input::GridGradient)?;
    let p = size + 2;
    for (row, dst) in out.chunks_exact_mut(size.max(1)).enumerate() {
        let (z, y) = (row / size, row % size);
        let at = ((z + 1) * p + y + 1) * p + 1;
        if let Some(src) = padded.get(at..at + size) {
            dst.copy_from_slice(src);
        }
    }
    Ok(())
}

/// Every pixel of a view, eight rays at a time; with `GRAD` the backward sweep of each ray
/// too, in pixel order. A mask's costs do not depend on the depth: one loop for each kind.
/// `simd: false` runs the portable forward sweep where the SIMD one exists (for tests).
fn sweep_view<const GRAD: bool>(
    grid: &PaddedGrid<'_>,
    view: &View<'_>,
    settings: &RaySettings<'_>,
    padded_grad: &mut [f32],
    simd: bool,
) -> Totals {
    let npix = view.intrinsics.pixels();
    let depth = matches!(
        view.observation,
        Observation::Depth(_) | Observation::DepthU16(_)
    );
    let mut totals = Totals {
        loss: 0.0,
        rot: Mat3::ZERO,
        sum_g: Vec3::ZERO,
    };
    // The records only where the backward sweep reads them (36 KiB to initialise).
    let mut storage = GRAD.then_some(Records::EMPTY);
    let mut start = 0;
    while start < npix {
        let lanes = LANES.min(npix - start);
        let chunk = Chunk {
            grid,
            view,
            settings,
            start,
            lanes,
            simd,
        };
        if depth {
            chunk.run::<true, GRAD>(&mut totals, storage.as_mut(), padded_grad);
        } else {
            chunk.run::<false, GRAD>(&mut totals, storage.as_mut(), padded_grad);
        }
        start += lanes;
    }
    totals.loss /= npix as f32;
    totals
}

/// What the forward sweep keeps of each lane's samples for the backward sweep, indexed
/// `[n - first][lane]` (`base` -1 where the sample reads only padding or is not the lane's).
pub(crate) struct Records {
    /// The lower corner's index in the padded grid.
    pub(crate) base: [[i32; LANES]; MAX_DEPTH_SAMPLES],
    /// The fractional offsets, per axis.
    pub(crate) frac: [[[f32; LANES]; MAX_DEPTH_SAMPLES]; 3],
    /// The occupancy's spatial gradient per cell, per axis.
    pub(crate) dg: [[[f32; LANES]; MAX_DEPTH_SAMPLES]; 3],
    /// The emptiness `x = 1 - o`.
    pub(crate) x: [[f32; LANES]; MAX_DEPTH_SAMPLES],
    /// The transmittance before the sample.
    pub(crate) trans: [[f32; LANES]; MAX_DEPTH_SAMPLES],
}

impl Records {
    const EMPTY: Records = Records {
        base: [[-1; LANES]; MAX_DEPTH_SAMPLES],
        frac: [[[0.0; LANES]; MAX_DEPTH_SAMPLES]; 3],
        dg: [[[0.0; LANES]; MAX_DEPTH_SAMPLES]; 3],
        x: [[1.0; LANES]; MAX_DEPTH_SAMPLES],
        trans: [[0.0; LANES]; MAX_DEPTH_SAMPLES],
    };
}

/// The rays of pixels `start..start + lanes` of a view.
struct Chunk<'g, 'v, 's> {
    grid: &'g PaddedGrid<'g>,
    view: &'v View<'v>,
    settings: &'s RaySettings<'s>,
    start: usize,
    lanes: usize,
    /// Whether to use the SIMD forward sweep where there is one (read only where there is).
    #[cfg_attr(
        not(all(target_arch = "x86_64", target_feature = "avx2")),
        allow(dead_code)
    )]
    simd: bool,
}

impl Chunk<'_, '_, '_> {
    /// Adds the rays' weighted losses to `totals.loss` in pixel order, and with `GRAD` their
    /// pose terms to `totals` and their occupancy gradients to `padded_grad`.
    #[inline(always)]
    fn run<const DEPTH: bool, const GRAD: bool>(
        &self,
        totals: &mut Totals,
        mut records: Option<&mut Records>,
        padded_grad: &mut [f32],
    ) {
        let (grid, view, settings) = (self.grid, self.view, self.settings);
        let k = &view.intrinsics;
        let r = view.pose.rotation.to_matrix();
        let origin = -r.mul_vec(view.pose.translation);
        let depths = settings.depths();
        let scale = grid.scale;
        let p = grid.size + 2;
        let mut dir = [[0.0f32; LANES]; 3];
        let mut ray = [Vec3::ZERO; LANES];
        let mut cost = [PixelCost::new(&view.observation, self.start, settings); LANES];
        let mut target = [0.0f32; LANES];
        let (mut lo, mut hi) = ([0i32; LANES], [0i32; LANES]);
        let (mut first, mut last) = (usize::MAX, 0usize);
        for l in 0..self.lanes {
            let index = self.start + l;
            cost[l] = PixelCost::new(&view.observation, index, settings);
            target[l] = match cost[l].kind {
                CostKind::Depth(d) | CostKind::Constant(d) => d,
            };
            ray[l] = k.ray(index % k.width, index / k.width);
            let d = r.mul_vec(ray[l]);
            [dir[0][l], dir[1][l], dir[2][l]] = [d.x, d.y, d.z];
            let (a, b) = sample_range_at(scale, origin, d, depths);
            if a < b {
                first = first.min(a);
                last = last.max(b);
            }
            // Ranges are at most MAX_DEPTH_SAMPLES long.
            lo[l] = i32::try_from(a).unwrap_or(i32::MAX);
            hi[l] = i32::try_from(b).unwrap_or(i32::MAX);
        }
        let rays = Rays {
            values: grid.values,
            side: p,
            scale,
            origin: [origin.x, origin.y, origin.z],
            dir: &dir,
            lo: &lo,
            hi: &hi,
            target: &target,
            depths,
        };
        let (lp, trans) = self.forward::<DEPTH, GRAD>(&rays, first, last, &mut records);
        for l in 0..self.lanes {
            totals.loss += cost[l].weight * (lp[l] + trans[l] * cost[l].escape);
            if let (true, Some(rec)) = (GRAD, records.as_deref()) {
                let range = (lo[l] as usize, hi[l] as usize);
                let (rot, g_sum) =
                    backward(rec, l, range, first, &cost[l], depths, self, padded_grad);
                totals.rot = totals.rot.add(&Mat3::outer(rot, ray[l]));
                totals.sum_g += g_sum;
            }
        }
    }

    /// The forward sweep of the chunk's rays: SIMD where the build has it (and `simd`),
    /// portable otherwise.
    #[inline(always)]
    fn forward<const DEPTH: bool, const GRAD: bool>(
        &self,
        rays: &Rays<'_>,
        first: usize,
        last: usize,
        records: &mut Option<&mut Records>,
    ) -> ([f32; 8], [f32; 8]) {
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        if self.simd
            && let Some(swept) =
                crate::kernels::x86_rays::sweep::<DEPTH, GRAD>(rays, first, last, records)
        {
            return swept;
        }
        sweep::<DEPTH, GRAD>(rays, first, last, records)
    }
}

/// The backward sweep of lane `l`'s ray over its samples `range` (as the one-ray sweep's):
/// scatters `dL/docc` into `padded_grad` and returns `(sum_i d_i g_i, sum_i g_i)`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn backward(
    rec: &Records,
    l: usize,
    (lo, hi): (usize, usize),
    first: usize,
    cost: &PixelCost,
    depths: &[f32],
    chunk: &Chunk<'_, '_, '_>,
    padded_grad: &mut [f32],
) -> (Vec3, Vec3) {
    let npix = chunk.view.intrinsics.pixels() as f32;
    let coef = cost.weight / npix;
    let p = chunk.grid.size + 2;
    let (sy, sz) = (p, p * p);
    let offsets = [0, 1, sy, sy + 1, sz, sz + 1, sz + sy, sz + sy + 1];
    let visited = depths.get(lo..hi).unwrap_or_default();
    let mut s = match visited.last() {
        Some(&d) => cost.escape - cost.at(d),
        None => 0.0,
    };
    let (mut g_sum, mut gd_sum) = (Vec3::ZERO, Vec3::ZERO);
    for (i, &d) in visited.iter().enumerate().rev() {
        let at = lo + i - first;
        let (Some(x), Some(trans), Some(&base)) = (
            rec.x.get(at).map(|r| r[l]),
            rec.trans.get(at).map(|r| r[l]),
            rec.base.get(at).map(|r| &r[l]),
        ) else {
            continue;
        };
        let d_occ = -trans * s * coef;
        if let Some(&prev) = i.checked_sub(1).and_then(|m| visited.get(m)) {
            s = (cost.at(d) - cost.at(prev)) + x * s;
        }
        let Ok(base) = usize::try_from(base) else {
            continue;
        };
        let frac = [rec.frac[0][at][l], rec.frac[1][at][l], rec.frac[2][at][l]];
        let w = corner_weights(frac);
        for (off, wc) in offsets.iter().zip(w.iter()) {
            if let Some(slot) = padded_grad.get_mut(base + off) {
                *slot += d_occ * wc;
            }
        }
        let dg = Vec3::new(rec.dg[0][at][l], rec.dg[1][at][l], rec.dg[2][at][l]);
        let g = dg * (d_occ * chunk.grid.scale);
        g_sum += g;
        gd_sum += g * d;
    }
    (gd_sum, g_sum)
}

/// What the forward sweep of eight rays needs (one lane per ray).
pub(crate) struct Rays<'a> {
    /// The padded grid, `(G + 2)^3` values.
    pub values: &'a [f32],
    /// `G + 2`.
    pub side: usize,
    /// `(G - 1) / 2`.
    pub scale: f32,
    /// The camera centre in the shape frame.
    pub origin: [f32; 3],
    /// Each lane's ray direction, per axis.
    pub dir: &'a [[f32; 8]; 3],
    /// Each lane's sample range `[lo, hi)`.
    pub lo: &'a [i32; 8],
    /// See `lo`.
    pub hi: &'a [i32; 8],
    /// Each lane's observed depth (depth) or constant cost (mask).
    pub target: &'a [f32; 8],
    /// The depth samples.
    pub depths: &'a [f32],
}

/// The forward sweep of eight rays over samples `first..last` (the portable form of
/// `kernels::x86_rays::sweep`, the same bits): each lane's `sum_i P_{i-1} o_i psi_i` and
/// transmittance, and with `GRAD` the records of the samples in `records`.
fn sweep<const DEPTH: bool, const GRAD: bool>(
    rays: &Rays<'_>,
    first: usize,
    last: usize,
    records: &mut Option<&mut Records>,
) -> ([f32; 8], [f32; 8]) {
    let p = rays.side;
    let (sy, sz) = (p, p * p);
    let [ox, oy, oz] = rays.origin;
    let mut trans = [1.0f32; LANES];
    let mut lp = [0.0f32; LANES];
    for (n, &d) in rays.depths.iter().enumerate().take(last).skip(first) {
        for l in 0..LANES {
            let n_lane = n as i32;
            if n_lane < rays.lo[l] || n_lane >= rays.hi[l] {
                continue;
            }
            let point = Vec3::new(
                ox + rays.dir[0][l] * d,
                oy + rays.dir[1][l] * d,
                oz + rays.dir[2][l] * d,
            );
            let cell = locate(rays.scale, p - 2, point);
            // The lower corner in the padded grid: `base + 1` is in `0..=G` per axis.
            let b = cell.map(|c| {
                let [x, y, z] = c.base.map(|v| (v + 1) as usize);
                (z * p + y) * p + x
            });
            let frac = cell.map_or([0.0; 3], |c| c.frac);
            let (o, dg) = if let Some(b) = b {
                let at = |i: usize| rays.values.get(b + i).copied().unwrap_or(0.0);
                let v = [
                    at(0),
                    at(1),
                    at(sy),
                    at(sy + 1),
                    at(sz),
                    at(sz + 1),
                    at(sz + sy),
                    at(sz + sy + 1),
                ];
                interpolate(&v, frac)
            } else {
                (0.0, Vec3::ZERO)
            };
            if let (true, Some(rec)) = (GRAD, records.as_deref_mut()) {
                let at = n - first;
                if let Some(slot) = rec.base.get_mut(at) {
                    slot[l] = b.map_or(-1, |b| i32::try_from(b).unwrap_or(-1));
                    rec.x[at][l] = 1.0 - o;
                    rec.trans[at][l] = trans[l];
                    for (axis, &f) in rec.frac.iter_mut().zip(&frac) {
                        axis[at][l] = f;
                    }
                    [rec.dg[0][at][l], rec.dg[1][at][l], rec.dg[2][at][l]] = [dg.x, dg.y, dg.z];
                }
            }
            let target = rays.target[l];
            let cost = if DEPTH { (target - d).abs() } else { target };
            lp[l] += trans[l] * o * cost;
            trans[l] *= 1.0 - o;
        }
    }
    (lp, trans)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::consistency::{self, DepthSamples, Observation};
    use crate::geometry::{Intrinsics, Pose, Quat, Vec3};
    use std::vec;
    use std::vec::Vec;

    /// A deterministic pseudo-random stream in [0, 1).
    fn stream(seed: u32) -> impl FnMut() -> f32 {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s >> 8) as f32 / (1u32 << 24) as f32
        }
    }

    /// Random grids, cameras (sizes that leave a partial last chunk), poses (some with the
    /// grid partly out of view), depth and mask observations and settings: the padded loss and
    /// gradients (SIMD and portable) are the one-ray ones, bit for bit.
    #[test]
    fn the_padded_loss_and_gradients_are_the_ones_bit_for_bit() {
        let mut rnd = stream(7);
        let mut seen = 0;
        for case in 0..60u32 {
            let g = [2, 3, 5, 8, 16][case as usize % 5];
            let values: Vec<f32> = (0..g * g * g)
                .map(|_| {
                    let x = rnd();
                    if x < 0.3 {
                        0.0
                    } else if x > 0.9 {
                        1.0
                    } else {
                        x
                    }
                })
                .collect();
            let grid = Grid::new(&values, g).unwrap();
            let mut buf = vec![f32::NAN; padded_len(g).unwrap()];
            let padded = PaddedGrid::new(&grid, &mut buf).unwrap();
            let (w, h) = (3 + case as usize % 11, 2 + case as usize % 7);
            let k = Intrinsics {
                fu: 0.8 * w as f32 + 4.0 * rnd(),
                fv: 0.8 * h as f32 + 4.0 * rnd(),
                u0: w as f32 * (0.3 + 0.4 * rnd()),
                v0: h as f32 * (0.3 + 0.4 * rnd()),
                width: w,
                height: h,
            };
            let rotation = Quat::from_azimuth_elevation(6.3 * rnd(), 1.2 * rnd() - 0.6);
            let pose = Pose {
                rotation,
                translation: Vec3::new(0.6 * rnd() - 0.3, 0.6 * rnd() - 0.3, 2.5 + 3.0 * rnd()),
            };
            let obs: Vec<f32> = (0..w * h)
                .map(|_| {
                    if case % 2 == 0 {
                        1.5 + 6.0 * rnd()
                    } else {
                        rnd()
                    }
                })
                .collect();
            let observation = if case % 2 == 0 {
                Observation::Depth(&obs)
            } else {
                Observation::Mask(&obs)
            };
            let view = View {
                intrinsics: k,
                pose,
                observation,
            };
            let depths =
                DepthSamples::evenly_spaced(1.0 + rnd(), 6.0 + rnd(), 1 + case as usize % 90)
                    .unwrap();
            let settings = RaySettings::new(depths, 8.0, 0.3).unwrap();
            let want = consistency::loss(&grid, &view, &settings).unwrap();
            let got = loss(&padded, &view, &settings).unwrap();
            assert_eq!(
                want.to_bits(),
                got.to_bits(),
                "case {case}: {want} vs {got}"
            );
            let portable = sweep_view::<false>(&padded, &view, &settings, &mut [], false).loss;
            assert_eq!(want.to_bits(), portable.to_bits(), "case {case}, portable");
            // The gradients of this view and of a second pose, accumulated from zero.
            let second = View {
                pose: Pose::look_at(6.3 * rnd(), 0.5 * rnd(), 3.0 + rnd()),
                ..view
            };
            let mut want_grad = vec![0.0f32; g * g * g];
            let mut padded_grad = vec![0.0f32; padded_len(g).unwrap()];
            let mut portable_grad = padded_grad.clone();
            for v in [&view, &second] {
                let (wl, wg) =
                    consistency::loss_and_gradient(&grid, v, &settings, &mut want_grad).unwrap();
                let (gl, gg) = loss_and_gradient(&padded, v, &settings, &mut padded_grad).unwrap();
                assert_eq!(wl.to_bits(), gl.to_bits(), "case {case}: gradient's loss");
                assert_eq!(wg, gg, "case {case}: pose gradient");
                let t = sweep_view::<true>(&padded, v, &settings, &mut portable_grad, false);
                assert_eq!(
                    pose_gradient(v, t).1,
                    wg,
                    "case {case}: portable pose gradient"
                );
            }
            let mut got_grad = vec![f32::NAN; g * g * g];
            unpad(&padded_grad, g, &mut got_grad).unwrap();
            let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&want_grad),
                bits(&got_grad),
                "case {case}: occupancy gradient"
            );
            unpad(&portable_grad, g, &mut got_grad).unwrap();
            assert_eq!(
                bits(&want_grad),
                bits(&got_grad),
                "case {case}: portable gradient"
            );
            seen += usize::from(want != 0.0 && want_grad.iter().any(|&v| v != 0.0));
        }
        // Most cases see the shape (the test compares more than zeros).
        assert!(
            seen > 40,
            "{seen} of 60 cases with a nonzero loss and gradient"
        );
    }

    #[test]
    fn bad_buffers_and_views_are_errors() {
        let values = [0.5f32; 8];
        let grid = Grid::new(&values, 2).unwrap();
        let mut small = [0.0f32; 63];
        assert!(matches!(
            PaddedGrid::new(&grid, &mut small),
            Err(Error::BufferSize { .. })
        ));
        let mut buf = [0.0f32; 64];
        let padded = PaddedGrid::new(&grid, &mut buf).unwrap();
        let obs = [1.0f32; 3];
        let view = View {
            intrinsics: Intrinsics {
                fu: 2.0,
                fv: 2.0,
                u0: 1.0,
                v0: 1.0,
                width: 2,
                height: 2,
            },
            pose: Pose::look_at(0.0, 0.0, 3.0),
            observation: Observation::Depth(&obs),
        };
        let settings = RaySettings::default();
        assert!(matches!(
            loss(&padded, &view, &settings),
            Err(Error::BufferSize { .. })
        ));
    }
}
