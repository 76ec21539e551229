//! The direct 16 -> 8 transposed convolution of [`super`] in AVX2 registers with fused
//! multiply-adds, for x86-64 CPUs without AVX-512F (AMD before Zen 4, most Intel desktop
//! parts). The same index map and data flow as the AVX-512 kernels; what differs is the
//! register width: a row of 16 inputs is two registers of 8 (`h = 0, 1`), and each kernel
//! runs its accumulators over one half row at a time so that they, the row and its
//! neighbours fit AVX2's 16 registers.
//! - Neighbours: a half row's `x[m - 1]` and `x[m + 1]` are unaligned loads one value before
//!   and after it, except at the row's ends ([`super::super::avx2::neighbours`]).
//! - The backward's split rows are stored with a zero before the odd values and after the even
//!   ones (`[0, odd 0..16, even 0..16, 0]`, [`SPLIT_ROW`] values a row), so that all four tap
//!   views are unaligned loads.

use super::super::avx2::{lane_sum, neighbours};
use super::{CIN, COUT, PAIRS, SIDE as N};
use std::arch::x86_64::*;

const M: usize = 2 * N;
/// Values of one split `dout` row: `[0, odd 0..16, even 0..16, 0]`.
const SPLIT_ROW: usize = 2 * N + 2;
/// Values of one image's split `dout` rows.
const SPLIT_ROWS: usize = COUT * M * M * SPLIT_ROW;
const _: () = assert!(SPLIT_ROWS == super::SPLIT_ROWS_EITHER);
/// Where each tap view `E_kx` starts in a split row: `E0 = odd[m - 1]`, `E1 = even[m]`,
/// `E2 = odd[m]`, `E3 = even[m + 1]`.
const VIEW_AT: [usize; 4] = [0, N + 1, 1, N + 2];

/// The four tap views of half `h` of the split row at `t`.
///
/// # Safety
/// AVX2 must be present; `t` must point at [`SPLIT_ROW`] readable values.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn views(t: *const f32, h: usize) -> [__m256; 4] {
    // SAFETY: VIEW_AT[k] + 8 h + 8 <= SPLIT_ROW (the caller's row). (Four loads, not
    // `array::map`, which is compiled without AVX2 and would not inline.)
    unsafe {
        let at = |k: usize| t.add(VIEW_AT[k] + 8 * h);
        [
            _mm256_loadu_ps(at(0)),
            _mm256_loadu_ps(at(1)),
            _mm256_loadu_ps(at(2)),
            _mm256_loadu_ps(at(3)),
        ]
    }
}

/// See [`super::forward`]; `packed` as the AVX-512 kernel packs it (`[jz][jy][ci][t][co]`,
/// `t` the taps `kx = 1, 3` for even `x` and `2, 0` for odd).
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the module's shape.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn forward(out: &mut [f32], x: &[f32], w: &[f32], bias: &[f32], packed: &mut [f32]) {
    /// Output channels a pass (8 accumulators: 4 channels x 2 parities).
    const BLOCK: usize = 4;
    let (xp, op) = (x.as_ptr(), out.as_mut_ptr());
    for (ez, pz) in PAIRS.iter().enumerate() {
        for (ey, py) in PAIRS.iter().enumerate() {
            super::pack_forward(packed, w, pz, py);
            let wp = packed.as_ptr();
            for mz in 0..N {
                for my in 0..N {
                    let (oz, oy) = (2 * mz + ez, 2 * my + ey);
                    for cb in (0..COUT).step_by(BLOCK) {
                        for h in 0..2 {
                            let mut even = [_mm256_setzero_ps(); BLOCK];
                            let mut odd = [_mm256_setzero_ps(); BLOCK];
                            for c in 0..BLOCK {
                                even[c] = _mm256_set1_ps(bias[cb + c]);
                                odd[c] = even[c];
                            }
                            for (jz, &(dz, _)) in pz.iter().enumerate() {
                                let iz = mz as isize + dz;
                                if !(0..N as isize).contains(&iz) {
                                    continue;
                                }
                                for (jy, &(dy, _)) in py.iter().enumerate() {
                                    let iy = my as isize + dy;
                                    if !(0..N as isize).contains(&iy) {
                                        continue;
                                    }
                                    let row = (iz as usize * N + iy as usize) * N;
                                    for ci in 0..CIN {
                                        // SAFETY: the row's 16 values are inside channel ci;
                                        // the packed block is PACKED_FORWARD values long.
                                        unsafe {
                                            let [before, v, after] =
                                                neighbours::<2>(xp.add(ci * N * N * N + row), h);
                                            let wc =
                                                wp.add(((jz * 2 + jy) * CIN + ci) * 4 * COUT + cb);
                                            for c in 0..BLOCK {
                                                let w = |t: usize| {
                                                    _mm256_broadcast_ss(&*wc.add(t * COUT + c))
                                                };
                                                even[c] = _mm256_fmadd_ps(v, w(0), even[c]);
                                                even[c] = _mm256_fmadd_ps(before, w(1), even[c]);
                                                odd[c] = _mm256_fmadd_ps(v, w(2), odd[c]);
                                                odd[c] = _mm256_fmadd_ps(after, w(3), odd[c]);
                                            }
                                        }
                                    }
                                }
                            }
                            for c in 0..BLOCK {
                                let base = (((cb + c) * M + oz) * M + oy) * M + 16 * h;
                                // SAFETY: base + 16 <= cout M^3.
                                unsafe {
                                    let lo = _mm256_unpacklo_ps(even[c], odd[c]);
                                    let hi = _mm256_unpackhi_ps(even[c], odd[c]);
                                    let a = _mm256_permute2f128_ps::<0x20>(lo, hi);
                                    let b = _mm256_permute2f128_ps::<0x31>(lo, hi);
                                    _mm256_storeu_ps(op.add(base), a);
                                    _mm256_storeu_ps(op.add(base + 8), b);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Each row of `dout` into `taps` as `[0, odd 0..16, even 0..16, 0]` ([`SPLIT_ROW`] a row).
///
/// # Safety
/// AVX2 must be present; `taps` must hold [`SPLIT_ROWS`] values and `dout` one image.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn split_rows(taps: &mut [f32], dout: &[f32]) {
    debug_assert!(taps.len() >= SPLIT_ROWS);
    let (dp, tp) = (dout.as_ptr(), taps.as_mut_ptr());
    for r in 0..COUT * M * M {
        // SAFETY: row r of dout is 32 values at r M, its split SPLIT_ROW values at
        // r SPLIT_ROW.
        unsafe {
            let d = dp.add(r * M);
            let t = tp.add(r * SPLIT_ROW);
            for h in 0..2 {
                let a = _mm256_loadu_ps(d.add(16 * h));
                let b = _mm256_loadu_ps(d.add(16 * h + 8));
                // [a0 a2 b0 b2 | a4 a6 b4 b6] -> [a0 a2 a4 a6 b0 b2 b4 b6], and the odd.
                let even = _mm256_shuffle_ps::<0x88>(a, b);
                let odd = _mm256_shuffle_ps::<0xDD>(a, b);
                let order = |v: __m256| {
                    _mm256_castpd_ps(_mm256_permute4x64_pd::<0xD8>(_mm256_castps_pd(v)))
                };
                _mm256_storeu_ps(t.add(1 + 8 * h), order(odd));
                _mm256_storeu_ps(t.add(N + 1 + 8 * h), order(even));
            }
            *t = 0.0;
            *t.add(SPLIT_ROW - 1) = 0.0;
        }
    }
}

/// See the AVX-512 kernel's `weight_gradient`: `dW[ci][co][kz][ky][kx] += sum over inputs of
/// x[ci][i] E_kx[co][oz][oy][i_x]`, two input channels x 4 taps in registers over both halves
/// of every row.
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the module's shape, `taps` filled by
/// [`split_rows`].
#[target_feature(enable = "avx2,fma")]
pub unsafe fn weight_gradient(dw: &mut [f32], x: &[f32], taps: &[f32]) {
    const BLOCK: usize = 2;
    let (xp, tp) = (x.as_ptr(), taps.as_ptr());
    for co in 0..COUT {
        for kz in 0..4 {
            for ky in 0..4 {
                // The input rows whose output row 2 i - 1 + k is inside 0..M.
                let zs = usize::from(kz == 0)..N - usize::from(kz == 3);
                let ys = usize::from(ky == 0)..N - usize::from(ky == 3);
                for cb in (0..CIN).step_by(BLOCK) {
                    let mut acc = [[_mm256_setzero_ps(); 4]; BLOCK];
                    for iz in zs.clone() {
                        let oz = 2 * iz + kz - 1;
                        for iy in ys.clone() {
                            let oy = 2 * iy + ky - 1;
                            // SAFETY: the split row (co, oz, oy) is SPLIT_ROW values; the x
                            // rows (ci, iz, iy) 16 values inside channel ci < CIN.
                            unsafe {
                                let t = tp.add(((co * M + oz) * M + oy) * SPLIT_ROW);
                                let x = xp.add(((cb * N + iz) * N + iy) * N);
                                for h in 0..2 {
                                    let e = views(t, h);
                                    for (c, a) in acc.iter_mut().enumerate() {
                                        let v = _mm256_loadu_ps(x.add(c * N * N * N + 8 * h));
                                        for k in 0..4 {
                                            a[k] = _mm256_fmadd_ps(v, e[k], a[k]);
                                        }
                                    }
                                }
                            }
                        }
                    }
                    for (c, a) in acc.iter().enumerate() {
                        for (k, &v) in a.iter().enumerate() {
                            dw[((cb + c) * COUT + co) * 64 + (kz * 4 + ky) * 4 + k] += lane_sum(v);
                        }
                    }
                }
            }
        }
    }
}

/// See the AVX-512 kernel's `input_gradient`: `dX[ci][i] = sum over co and taps of
/// W[ci][co][k] E_kx[co][2 iz - 1 + kz][..][i_x]`, eight input channels of one half row in
/// registers at a time.
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the module's shape, `taps` filled by
/// [`split_rows`], `by_tap[(co 64 + t) CIN + ci] = W[ci][co][t]`.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn input_gradient(dx: &mut [f32], taps: &[f32], by_tap: &[f32]) {
    const BLOCK: usize = 8;
    let (tp, wp, dp) = (taps.as_ptr(), by_tap.as_ptr(), dx.as_mut_ptr());
    for iz in 0..N {
        for iy in 0..N {
            for cb in (0..CIN).step_by(BLOCK) {
                for h in 0..2 {
                    let mut acc = [_mm256_setzero_ps(); BLOCK];
                    for co in 0..COUT {
                        for (kz, oz) in super::targets(iz) {
                            for (ky, oy) in super::targets(iy) {
                                // SAFETY: the split row (co, oz, oy) is SPLIT_ROW values;
                                // 4 x CIN weights.
                                unsafe {
                                    let e = views(tp.add(((co * M + oz) * M + oy) * SPLIT_ROW), h);
                                    let wt = wp.add((co * 64 + (kz * 4 + ky) * 4) * CIN + cb);
                                    for (kx, &e) in e.iter().enumerate() {
                                        for (c, a) in acc.iter_mut().enumerate() {
                                            let w = _mm256_broadcast_ss(&*wt.add(kx * CIN + c));
                                            *a = _mm256_fmadd_ps(e, w, *a);
                                        }
                                    }
                                }
                            }
                        }
                    }
                    for (c, a) in acc.into_iter().enumerate() {
                        // SAFETY: half row h of row (ci, iz, iy) is 8 values inside dx.
                        unsafe {
                            _mm256_storeu_ps(dp.add((((cb + c) * N + iz) * N + iy) * N + 8 * h), a)
                        };
                    }
                }
            }
        }
    }
}
