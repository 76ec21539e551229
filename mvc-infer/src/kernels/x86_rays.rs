//! Eight rays' consistency sweep in AVX2 registers, for [`crate::consistency_lanes`]: one lane
//! per ray, the eight corners of each sample read with masked gathers from the zero-padded
//! grid. Each lane does what the portable sweep does for its ray, operation for operation
//! (`vmulps`, `vaddps` and `vsubps` round as their scalar forms; no fused multiply-adds), so
//! the results are the same bits.
//!
//! Why `unsafe`: the gathers read `values` at computed offsets. Each lane is gathered only
//! where its mask is set, which is only where the sample lies inside the grid's padded box
//! (`-1 < g < G` on each axis, so the lower corner `fl + 1` is in `0..=G` per axis); then every
//! corner's offset is below `(G + 2)^3`, the length `values` is checked to have (and to fit an
//! `i32`) before any gather.
#![allow(unsafe_code)]

use core::arch::x86_64::{
    __m256, __m256i, _CMP_GT_OQ, _CMP_LT_OQ, _mm256_add_epi32, _mm256_add_ps, _mm256_and_ps,
    _mm256_andnot_ps, _mm256_blendv_ps, _mm256_castps_si256, _mm256_cmp_ps, _mm256_cvtepi32_ps,
    _mm256_cvttps_epi32, _mm256_loadu_ps, _mm256_loadu_si256, _mm256_mask_i32gather_ps,
    _mm256_mul_ps, _mm256_mullo_epi32, _mm256_set1_epi32, _mm256_set1_ps, _mm256_setzero_ps,
    _mm256_storeu_ps, _mm256_sub_ps,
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
    let offsets = [0, 1, sy, sy + 1, sz, sz + 1, sz + sy, sz + sy + 1];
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
        let corner = |off: i32| {
            // Safety: lanes are read only where `inside` is set, where `b + off` is in the
            // grid (module docs).
            unsafe {
                _mm256_mask_i32gather_ps::<4>(
                    _mm256_setzero_ps(),
                    base,
                    _mm256_add_epi32(b, _mm256_set1_epi32(off)),
                    inside,
                )
            }
        };
        let v = offsets.map(corner);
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
fn as_ps(x: __m256i) -> __m256 {
    // Safety: a bit cast between vectors of the same size (AVX, which the build enables).
    unsafe { core::arch::x86_64::_mm256_castsi256_ps(x) }
}
