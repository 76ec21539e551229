//! Eight rays' consistency sweep in AVX2 registers, for [`crate::consistency_lanes`]: one lane
//! per ray, the eight corners of each sample read as four pairs along x, one 8-byte load per
//! lane and pair, from the zero-padded grid (AVX2's gathers cost per element: on the AMD EPYC
//! of docs/TRAINING.md the pair loads read the corners in half the time, and a view's loss
//! took a third less time). Each lane does what the portable sweep does for its ray, operation
//! for operation (`vmulps`, `vaddps` and `vsubps` round as their scalar forms; no fused
//! multiply-adds), so the results are the same bits.
//!
//! Why `unsafe`: the loads read `values` at computed offsets. A lane reads its sample's
//! corners only where the sample lies inside the grid's padded box (`-1 < g < G` on each
//! axis, so the lower corner `fl + 1` is in `0..=G` per axis, and every corner's offset is
//! below `(G + 2)^3`); elsewhere it reads cell 0's neighbourhood (offsets below
//! `(G + 2)^2 + (G + 2) + 2`) and the values are zeroed. `values` is checked to have
//! `(G + 2)^3` values (fitting an `i32`, with `G + 2 >= 3`) before any load.
#![allow(unsafe_code)]

use core::arch::x86_64::{
    __m256, __m256i, _CMP_GT_OQ, _CMP_LT_OQ, _mm_loadl_epi64, _mm_unpacklo_epi64, _mm256_add_epi32,
    _mm256_add_ps, _mm256_and_ps, _mm256_and_si256, _mm256_andnot_ps, _mm256_blendv_ps,
    _mm256_castps_si256, _mm256_castsi128_si256, _mm256_cmp_ps, _mm256_cvtepi32_ps,
    _mm256_cvttps_epi32, _mm256_inserti128_si256, _mm256_loadu_ps, _mm256_loadu_si256,
    _mm256_mul_ps, _mm256_mullo_epi32, _mm256_set1_epi32, _mm256_set1_ps, _mm256_setzero_ps,
    _mm256_shuffle_ps, _mm256_storeu_ps, _mm256_storeu_si256, _mm256_sub_ps,
};

use crate::consistency_lanes::{Rays, Records};

/// The forward sweep of eight rays over samples `first..last`: each lane's `sum_i P_{i-1} o_i
/// psi_i` and transmittance `P`, and with `GRAD` the samples' records; `None` if the grid is
/// not `side^3` values (or too large for 32-bit offsets), for the caller's portable path.
#[inline]
pub(crate) fn sweep<const DEPTH: bool, const GRAD: bool>(
    rays: &Rays<'_>,
    first: usize,
    last: usize,
    records: &mut Option<&mut Records>,
) -> Option<([f32; 8], [f32; 8])> {
    let p = rays.side;
    let cells = p.checked_mul(p)?.checked_mul(p)?;
    if rays.values.len() != cells || i32::try_from(cells).is_err() || p < 3 {
        return None;
    }
    // Safety: the build enables AVX2 (this module is compiled only then); the grid's length
    // was checked above, which is what the gathers rely on (see the module docs).
    Some(unsafe { sweep_avx2::<DEPTH, GRAD>(rays, first, last, records) })
}

#[target_feature(enable = "avx2")]
unsafe fn sweep_avx2<const DEPTH: bool, const GRAD: bool>(
    rays: &Rays<'_>,
    first: usize,
    last: usize,
    records: &mut Option<&mut Records>,
) -> ([f32; 8], [f32; 8]) {
    let p = rays.side as i32;
    let (sy, sz) = (p, p * p);
    let base = rays.values.as_ptr();
    let scale = _mm256_set1_ps(rays.scale);
    let one = _mm256_set1_ps(1.0);
    let minus_one = _mm256_set1_ps(-1.0);
    let upper = _mm256_set1_ps((rays.side - 3) as f32 + 1.0);
    let sign = _mm256_set1_ps(-0.0);
    let [ox, oy, oz] = rays.origin.map(|v| _mm256_set1_ps(v));
    let [dx, dy, dz] = rays.dir.each_ref().map(|d| {
        // Safety: `d` is 8 readable floats; the load needs no alignment.
        unsafe { _mm256_loadu_ps(d.as_ptr()) }
    });
    let load_i = |x: &[i32; 8]| -> __m256i {
        // Safety: `x` is 32 readable bytes; the load needs no alignment.
        unsafe { _mm256_loadu_si256(x.as_ptr().cast()) }
    };
    let (lo, hi) = (load_i(rays.lo), load_i(rays.hi));
    // Safety: as above.
    let target = unsafe { _mm256_loadu_ps(rays.target.as_ptr()) };
    let vp = _mm256_set1_epi32(p);
    let shift = _mm256_set1_epi32(sz + sy + 1);
    let pair_offsets = [0, sy, sz, sz + sy].map(|o| o as usize);
    let mut trans = one;
    let mut lp = _mm256_setzero_ps();
    for (n, &d) in rays.depths.iter().enumerate().take(last).skip(first) {
        let dv = _mm256_set1_ps(d);
        let nv = _mm256_set1_epi32(n as i32);
        // lo <= n < hi, as a float mask.
        let active = _mm256_andnot_ps(
            as_ps(core::arch::x86_64::_mm256_cmpgt_epi32(lo, nv)),
            as_ps(core::arch::x86_64::_mm256_cmpgt_epi32(hi, nv)),
        );
        let gx = _mm256_mul_ps(
            _mm256_add_ps(_mm256_add_ps(ox, _mm256_mul_ps(dx, dv)), one),
            scale,
        );
        let gy = _mm256_mul_ps(
            _mm256_add_ps(_mm256_add_ps(oy, _mm256_mul_ps(dy, dv)), one),
            scale,
        );
        let gz = _mm256_mul_ps(
            _mm256_add_ps(_mm256_add_ps(oz, _mm256_mul_ps(dz, dv)), one),
            scale,
        );
        let within = |g: __m256| {
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GT_OQ>(g, minus_one),
                _mm256_cmp_ps::<_CMP_LT_OQ>(g, upper),
            )
        };
        let inside = _mm256_and_ps(
            active,
            _mm256_and_ps(within(gx), _mm256_and_ps(within(gy), within(gz))),
        );
        // Floor by truncation, as `Grid::locate`: t - (g < t).
        let floor = |g: __m256| {
            let t = _mm256_cvttps_epi32(g);
            let below = _mm256_cmp_ps::<_CMP_LT_OQ>(g, _mm256_cvtepi32_ps(t));
            _mm256_add_epi32(t, _mm256_castps_si256(below))
        };
        let (ix, iy, iz) = (floor(gx), floor(gy), floor(gz));
        let fx = _mm256_sub_ps(gx, _mm256_cvtepi32_ps(ix));
        let fy = _mm256_sub_ps(gy, _mm256_cvtepi32_ps(iy));
        let fz = _mm256_sub_ps(gz, _mm256_cvtepi32_ps(iz));
        // ((fl_z + 1) p + fl_y + 1) p + fl_x + 1 = (fl_z p + fl_y) p + fl_x + (p^2 + p + 1).
        let b = _mm256_add_epi32(
            _mm256_add_epi32(
                _mm256_mullo_epi32(_mm256_add_epi32(_mm256_mullo_epi32(iz, vp), iy), vp),
                ix,
            ),
            shift,
        );
        // The eight corners as four pairs along x, each pair one 8-byte load per lane (four
        // times faster than a gather per corner here: gathers cost per element), from the
        // lower corner of the lanes inside the box and from cell 0 for the others (whose
        // values are then zeroed, as a masked gather leaves them).
        let mut at = [0i32; 8];
        // Safety: `at` is 32 writable bytes; the store needs no alignment.
        unsafe { _mm256_storeu_si256(at.as_mut_ptr().cast(), _mm256_and_si256(b, as_si(inside))) };
        // (Called four times, not through `array::map`: the closure must inline into this
        // AVX2 function, and `map` is compiled without AVX2.)
        let pair = |off: usize| {
            let load = |l: usize| {
                let i = at[l] as usize + off;
                // Safety: lane `l`'s `i` is `b + off` where it is inside (both values of the
                // pair, `i` and `i + 1`, are corners, in the grid: module docs) and `off` from
                // cell 0 elsewhere (below `sz + sy + 2 <= (G + 2)^3`).
                unsafe { _mm_loadl_epi64(base.add(i).cast()) }
            };
            let x01 = _mm_unpacklo_epi64(load(0), load(1));
            let x23 = _mm_unpacklo_epi64(load(2), load(3));
            let x45 = _mm_unpacklo_epi64(load(4), load(5));
            let x67 = _mm_unpacklo_epi64(load(6), load(7));
            // Lanes 0, 1 | 4, 5 and 2, 3 | 6, 7: the even and odd floats of the two are the
            // pairs' first and second values in lane order.
            let y0 = as_ps(_mm256_inserti128_si256::<1>(
                _mm256_castsi128_si256(x01),
                x45,
            ));
            let y1 = as_ps(_mm256_inserti128_si256::<1>(
                _mm256_castsi128_si256(x23),
                x67,
            ));
            [
                _mm256_and_ps(_mm256_shuffle_ps::<0x88>(y0, y1), inside),
                _mm256_and_ps(_mm256_shuffle_ps::<0xDD>(y0, y1), inside),
            ]
        };
        let ([v0, v1], [v2, v3]) = (pair(pair_offsets[0]), pair(pair_offsets[1]));
        let ([v4, v5], [v6, v7]) = (pair(pair_offsets[2]), pair(pair_offsets[3]));
        let v = [v0, v1, v2, v3, v4, v5, v6, v7];
        let lerp = |a: __m256, c: __m256, f: __m256| {
            _mm256_add_ps(a, _mm256_mul_ps(f, _mm256_sub_ps(c, a)))
        };
        let e00 = lerp(v[0], v[1], fx);
        let e10 = lerp(v[2], v[3], fx);
        let e01 = lerp(v[4], v[5], fx);
        let e11 = lerp(v[6], v[7], fx);
        let f0 = lerp(e00, e10, fy);
        let f1 = lerp(e01, e11, fy);
        let o = _mm256_and_ps(lerp(f0, f1, fz), inside);
        if let (true, Some(rec)) = (GRAD, records.as_deref_mut()) {
            // The spatial gradient as `grid::interpolate`.
            let dz = _mm256_sub_ps(f1, f0);
            let (ey0, ey1) = (_mm256_sub_ps(e10, e00), _mm256_sub_ps(e11, e01));
            let dy = _mm256_add_ps(ey0, _mm256_mul_ps(fz, _mm256_sub_ps(ey1, ey0)));
            let diff = |a: usize, c: usize| _mm256_sub_ps(v[c], v[a]);
            let dx0 = _mm256_add_ps(
                diff(0, 1),
                _mm256_mul_ps(fy, _mm256_sub_ps(diff(2, 3), diff(0, 1))),
            );
            let dx1 = _mm256_add_ps(
                diff(4, 5),
                _mm256_mul_ps(fy, _mm256_sub_ps(diff(6, 7), diff(4, 5))),
            );
            let dx = _mm256_add_ps(dx0, _mm256_mul_ps(fz, _mm256_sub_ps(dx1, dx0)));
            let base_or_none = _mm256_blendv_ps(as_ps(_mm256_set1_epi32(-1)), as_ps(b), inside);
            let at = n - first;
            let store = |slot: Option<&mut [f32; 8]>, x: __m256| {
                if let Some(slot) = slot {
                    // Safety: `slot` is 8 writable floats; the store needs no alignment.
                    unsafe { _mm256_storeu_ps(slot.as_mut_ptr(), x) }
                }
            };
            if let Some(slot) = rec.base.get_mut(at) {
                // Safety: `slot` is 8 writable i32; the store needs no alignment.
                unsafe { _mm256_storeu_ps(slot.as_mut_ptr().cast(), base_or_none) }
            }
            store(rec.x.get_mut(at), _mm256_sub_ps(one, o));
            store(rec.trans.get_mut(at), trans);
            let [rfx, rfy, rfz] = &mut rec.frac;
            store(rfx.get_mut(at), fx);
            store(rfy.get_mut(at), fy);
            store(rfz.get_mut(at), fz);
            let [rdx, rdy, rdz] = &mut rec.dg;
            store(rdx.get_mut(at), dx);
            store(rdy.get_mut(at), dy);
            store(rdz.get_mut(at), dz);
        }
        let cost = if DEPTH {
            _mm256_andnot_ps(sign, _mm256_sub_ps(target, dv))
        } else {
            target
        };
        let lp_next = _mm256_add_ps(lp, _mm256_mul_ps(_mm256_mul_ps(trans, o), cost));
        let trans_next = _mm256_mul_ps(trans, _mm256_sub_ps(one, o));
        lp = _mm256_blendv_ps(lp, lp_next, active);
        trans = _mm256_blendv_ps(trans, trans_next, active);
    }
    let (mut lp_out, mut trans_out) = ([0.0f32; 8], [0.0f32; 8]);
    // Safety: each array is 8 writable floats; the store needs no alignment.
    unsafe {
        _mm256_storeu_ps(lp_out.as_mut_ptr(), lp);
        _mm256_storeu_ps(trans_out.as_mut_ptr(), trans);
    }
    (lp_out, trans_out)
}

#[inline(always)]
fn as_si(x: __m256) -> __m256i {
    // Safety: a bit cast between vectors of the same size (AVX, which the build enables).
    unsafe { core::arch::x86_64::_mm256_castps_si256(x) }
}

#[inline(always)]
fn as_ps(x: __m256i) -> __m256 {
    // Safety: a bit cast between vectors of the same size (AVX, which the build enables).
    unsafe { core::arch::x86_64::_mm256_castsi256_ps(x) }
}
