//! The direct 8 -> 1 conv3d of [`super`] in AVX2 registers with fused multiply-adds, for
//! x86-64 CPUs without AVX-512F. The AVX-512 kernels' data flow on a quarter of a row (8 of
//! its 32 voxels, `q = 0..4`) at a time, so that the accumulators, a row's register and its
//! two neighbours ([`super::super::avx2::neighbours`]) fit AVX2's 16 registers; the weights
//! are broadcast from memory at each use.

use super::super::avx2::{lane_sum, neighbours};
use super::{CIN, SIDE as N, row};
use std::arch::x86_64::*;

/// Registers of a row.
const REGS: usize = N / 8;

/// Output rows [`forward`] accumulates at a time, each as two quarters (eight registers).
const ROWS: usize = 4;

/// Input row `y0 - 1 + I` of a block (its two quarters' neighbours `s`) into the output rows
/// it feeds, `y0 + I - ky` for `ky = 0..3` inside the block; each weight is broadcast once for
/// both quarters. `I` is a constant so that every accumulator stays in a register.
///
/// # Safety
/// AVX2 and FMA must be present; `wk` must point at the 9 weights of one channel and kernel
/// plane.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn row_terms<const I: usize>(
    acc: &mut [[__m256; 2]; ROWS],
    s: [[__m256; 3]; 2],
    wk: *const f32,
) {
    for ky in 0..3 {
        if I >= ky && I - ky < ROWS {
            let a = &mut acc[I - ky];
            for (kx, (&lo, &hi)) in s[0].iter().zip(&s[1]).enumerate() {
                // SAFETY: ky * 3 + kx < 9 (the caller's).
                let wv = unsafe { _mm256_broadcast_ss(&*wk.add(ky * 3 + kx)) };
                a[0] = _mm256_fmadd_ps(lo, wv, a[0]);
                a[1] = _mm256_fmadd_ps(hi, wv, a[1]);
            }
        }
    }
}

/// See [`super::forward`]: four output rows' two quarters `q, q + 1` at a time in eight
/// registers; each of the six input rows they read is loaded once per channel and kernel
/// plane and its terms go to the (up to three) rows it feeds.
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the module's shape.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn forward(out: &mut [f32], x: &[f32], w: &[f32], bias: f32) {
    let (xp, op, wp) = (x.as_ptr(), out.as_mut_ptr(), w.as_ptr());
    for z in 0..N {
        for y0 in (0..N).step_by(ROWS) {
            for q in (0..REGS).step_by(2) {
                let mut acc = [[_mm256_set1_ps(bias); 2]; ROWS];
                for ci in 0..CIN {
                    for kz in 0..3 {
                        let iz = (z + kz).wrapping_sub(1);
                        if iz >= N {
                            continue;
                        }
                        let plane = xp.wrapping_add((ci * N + iz) * N * N);
                        let wk = wp.wrapping_add(ci * 27 + kz * 9);
                        // SAFETY: rows of the plane (inside x) or of ZEROS; the 9 weights of
                        // (ci, kz) are inside w.
                        unsafe {
                            let s = |i: usize| {
                                let r = row(plane, (y0 + i) as isize - 1);
                                [neighbours(r, q, REGS), neighbours(r, q + 1, REGS)]
                            };
                            row_terms::<0>(&mut acc, s(0), wk);
                            row_terms::<1>(&mut acc, s(1), wk);
                            row_terms::<2>(&mut acc, s(2), wk);
                            row_terms::<3>(&mut acc, s(3), wk);
                            row_terms::<4>(&mut acc, s(4), wk);
                            row_terms::<5>(&mut acc, s(5), wk);
                        }
                    }
                }
                for (j, a) in acc.iter().enumerate() {
                    let o = (z * N + y0 + j) * N + 8 * q;
                    // SAFETY: quarters q, q + 1 of output row (z, y0 + j) are 16 values
                    // inside out.
                    unsafe {
                        _mm256_storeu_ps(op.add(o), a[0]);
                        _mm256_storeu_ps(op.add(o + 8), a[1]);
                    }
                }
            }
        }
    }
}

/// `dx[ci][q] = sum over taps k of w[ci][k] dout[q + 1 - k]` (per axis): all 8 input
/// channels of one quarter row in registers.
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the module's shape.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn input_gradient(dx: &mut [f32], dout: &[f32], w: &[f32]) {
    let (dp, xp, wp) = (dout.as_ptr(), dx.as_mut_ptr(), w.as_ptr());
    for z in 0..N {
        for y in 0..N {
            for q in 0..REGS {
                let mut acc = [_mm256_setzero_ps(); CIN];
                for kz in 0..3 {
                    let dz = (z + 1).wrapping_sub(kz);
                    if dz >= N {
                        continue;
                    }
                    let plane = dp.wrapping_add(dz * N * N);
                    for ky in 0..3 {
                        // SAFETY: a row of the plane (inside dout) or of ZEROS; the weights
                        // are inside w.
                        unsafe {
                            let s = neighbours(row(plane, (y + 1) as isize - ky as isize), q, REGS);
                            // Tap kx reads dout[x + 1 - kx]: s[2 - kx].
                            for (ci, a) in acc.iter_mut().enumerate() {
                                for kx in 0..3 {
                                    let wv = _mm256_broadcast_ss(
                                        &*wp.add(ci * 27 + kz * 9 + ky * 3 + kx),
                                    );
                                    *a = _mm256_fmadd_ps(s[2 - kx], wv, *a);
                                }
                            }
                        }
                    }
                }
                for (ci, &a) in acc.iter().enumerate() {
                    let o = ((ci * N + z) * N + y) * N + 8 * q;
                    // SAFETY: quarter q of row (ci, z, y) is 8 values inside dx.
                    unsafe { _mm256_storeu_ps(xp.add(o), a) };
                }
            }
        }
    }
}

/// `dw[ci][kz][ky][kx] += sum over voxels of dout[p] x[ci][p + k - 1]`: for each input channel
/// and kernel plane, nine registers (`ky`, `kx`) over every quarter of every row, their lanes
/// summed at the end.
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the module's shape.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn weight_gradient(dw: &mut [f32], x: &[f32], dout: &[f32]) {
    let (xp, dp) = (x.as_ptr(), dout.as_ptr());
    for ci in 0..CIN {
        for kz in 0..3 {
            let mut acc = [[_mm256_setzero_ps(); 3]; 3];
            for z in 0..N {
                let iz = (z + kz).wrapping_sub(1);
                if iz >= N {
                    continue;
                }
                let (xplane, dplane) = (
                    xp.wrapping_add((ci * N + iz) * N * N),
                    dp.wrapping_add(z * N * N),
                );
                for r in 0..N {
                    for q in 0..REGS {
                        // SAFETY: rows of the planes (inside x and dout) or of ZEROS.
                        unsafe {
                            let s = neighbours(xplane.add(r * N), q, REGS);
                            for (ky, a) in acc.iter_mut().enumerate() {
                                let d = row(dplane, (r + 1) as isize - ky as isize);
                                let dv = _mm256_loadu_ps(d.add(8 * q));
                                for kx in 0..3 {
                                    a[kx] = _mm256_fmadd_ps(s[kx], dv, a[kx]);
                                }
                            }
                        }
                    }
                }
            }
            for (ky, a) in acc.iter().enumerate() {
                for (kx, &v) in a.iter().enumerate() {
                    dw[ci * 27 + kz * 9 + ky * 3 + kx] += lane_sum(v);
                }
            }
        }
    }
}
