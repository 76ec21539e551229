//! The direct 2-D convolutions of [`super`] in AVX2 registers with fused multiply-adds, for
//! x86-64 CPUs without AVX-512F. The AVX-512 kernels' data flow on part of a row at a time, so
//! that the accumulators and the rows' registers with their neighbours
//! ([`super::super::avx2::neighbours`]) fit AVX2's 16 registers; the weights are broadcast
//! from memory at each use.
//! - forward: four output channels' two registers (16 pixels) of one output row in eight
//!   accumulators; each input row's two registers and their neighbours are loaded once per
//!   input channel and kernel row, and each weight is broadcast once for both;
//! - weight gradient: for each input channel and kernel row, twelve accumulators (four output
//!   channels, `kx`) take each `dout` register times the input register's three neighbours.

use super::super::avx2::{lane_sum, neighbours};
use std::arch::x86_64::*;

/// Registers of a row of the forward's accumulators.
const PART: usize = 2;

/// Output channels `co..co + C` of [`super::forward`] (`cin`, `side` as the shape's).
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the shape's lengths, `side` must be a
/// multiple of 16 and `co + C <= cout`.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn forward_block<const C: usize>(
    out: &mut [f32],
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    cin: usize,
    co: usize,
    side: usize,
) {
    let (regs, plane) = (side / 8, side * side);
    let (xp, wp, op) = (x.as_ptr(), w.as_ptr(), out.as_mut_ptr());
    for y in 0..side {
        for q in (0..regs).step_by(PART) {
            let mut acc: [[__m256; PART]; C] =
                core::array::from_fn(|c| [_mm256_set1_ps(bias[co + c]); PART]);
            for ci in 0..cin {
                for ky in 0..3 {
                    let iy = (y + ky).wrapping_sub(1);
                    if iy >= side {
                        continue;
                    }
                    let row = xp.wrapping_add(ci * plane + iy * side);
                    // SAFETY: row `iy < side` of input channel `ci < cin`, `q + p < regs`.
                    let s: [[__m256; 3]; PART] =
                        core::array::from_fn(|p| unsafe { neighbours(row, q + p, regs) });
                    let wk = wp.wrapping_add((co * cin + ci) * 9 + ky * 3);
                    for kx in 0..3 {
                        for (c, acc) in acc.iter_mut().enumerate() {
                            // SAFETY: weight `(co + c, ci, ky, kx)` of `cout cin 9`.
                            let wv = unsafe { _mm256_broadcast_ss(&*wk.add(c * cin * 9 + kx)) };
                            for (a, s) in acc.iter_mut().zip(&s) {
                                *a = _mm256_fmadd_ps(s[kx], wv, *a);
                            }
                        }
                    }
                }
            }
            for (c, acc) in acc.iter().enumerate() {
                for (p, a) in acc.iter().enumerate() {
                    let at = (co + c) * plane + y * side + 8 * (q + p);
                    // SAFETY: register `q + p` of row `y` of output channel `co + c < cout`.
                    unsafe { _mm256_storeu_ps(op.add(at), *a) };
                }
            }
        }
    }
}

/// Output channels `co..co + C` of `dw += dout x^T` through the taps (`cin`, `side` as the
/// shape's).
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the shape's lengths, `side` must be a
/// multiple of 16 and `co + C <= cout`.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn weight_block<const C: usize>(
    dw: &mut [f32],
    x: &[f32],
    dout: &[f32],
    cin: usize,
    co: usize,
    side: usize,
) {
    let (regs, plane) = (side / 8, side * side);
    let (xp, dp) = (x.as_ptr(), dout.as_ptr());
    for ci in 0..cin {
        for ky in 0..3 {
            let mut acc = [[_mm256_setzero_ps(); 3]; C];
            for y in 0..side {
                let iy = (y + ky).wrapping_sub(1);
                if iy >= side {
                    continue;
                }
                let row = xp.wrapping_add(ci * plane + iy * side);
                for q in 0..regs {
                    // SAFETY: row `iy < side` of input channel `ci < cin`, `q < regs`.
                    let s = unsafe { neighbours(row, q, regs) };
                    for (c, acc) in acc.iter_mut().enumerate() {
                        let at = (co + c) * plane + y * side + 8 * q;
                        // SAFETY: register `q` of row `y` of dout channel `co + c < cout`.
                        let d = unsafe { _mm256_loadu_ps(dp.add(at)) };
                        for (a, s) in acc.iter_mut().zip(&s) {
                            *a = _mm256_fmadd_ps(d, *s, *a);
                        }
                    }
                }
            }
            for (c, acc) in acc.iter().enumerate() {
                for (kx, a) in acc.iter().enumerate() {
                    dw[((co + c) * cin + ci) * 9 + ky * 3 + kx] += lane_sum(*a);
                }
            }
        }
    }
}
