//! The direct transposed convolutions of [`super`] in AVX2 registers with fused
//! multiply-adds, for x86-64 CPUs without AVX-512F (AMD before Zen 4, most Intel desktop
//! parts): the 16 -> 8 layer from side 16 and the 32 -> 16 layer from side 8, one code
//! generic over the side `N` (a multiple of 8) and the channels. The same index map and data
//! flow as the AVX-512 kernels; what differs is the register width: a row of `N` inputs is
//! `N / 8` registers of 8 (`h`), and each kernel runs its accumulators over one register of a
//! row at a time so that they, the row and its neighbours fit AVX2's 16 registers.
//! - Neighbours: a register's `x[m - 1]` and `x[m + 1]` are unaligned loads one value before
//!   and after it, except at the row's ends ([`super::super::avx2::neighbours`]).
//! - The backward's split rows are stored with a zero before the odd values and after the even
//!   ones (`[0, odd 0..N, even 0..N, 0]`, `2 N + 2` values a row), so that all four tap views
//!   are unaligned loads.

use super::super::avx2::{lane_sum, neighbours};
use super::PAIRS;
use std::arch::x86_64::*;

/// Where each tap view `E_kx` starts in a split row of side `n`: `E0 = odd[m - 1]`, `E1 =
/// even[m]`, `E2 = odd[m]`, `E3 = even[m + 1]`.
const fn view_at(n: usize) -> [usize; 4] {
    [0, n + 1, 1, n + 2]
}

/// See [`super::backward`]: the split rows into `taps`, the weight gradient, and with
/// `d_input` the input gradient (`by_tap` filled by the caller).
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the shape `(CI, CO, N)` and `taps` hold
/// its split rows.
pub unsafe fn backward<const N: usize, const CI: usize, const CO: usize>(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    taps: &mut [f32],
    by_tap: &[f32],
) {
    // SAFETY: the caller's.
    unsafe {
        split_rows::<N, CO>(taps, d_out);
        weight_gradient::<N, CI, CO>(d_weight, input, taps);
        if let Some(d) = d_input {
            input_gradient::<N, CI, CO>(d, taps, by_tap);
        }
    }
}

/// The four tap views of register `h` of the split row of side `N` at `t`.
///
/// # Safety
/// AVX2 must be present; `t` must point at `2 N + 2` readable values, `8 h < N`.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn views<const N: usize>(t: *const f32, h: usize) -> [__m256; 4] {
    // SAFETY: view_at(N)[k] + 8 h + 8 <= 2 N + 2 (the caller's row). (Four loads, not
    // `array::map`, which is compiled without AVX2 and would not inline.)
    unsafe {
        let at = |k: usize| t.add(view_at(N)[k] + 8 * h);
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
/// AVX2 and FMA must be present; the slices must have the shape `(CI, CO, N)`.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn forward<const N: usize, const CI: usize, const CO: usize>(
    out: &mut [f32],
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    packed: &mut [f32],
) {
    /// Output channels a pass (8 accumulators: 4 channels x 2 parities).
    const BLOCK: usize = 4;
    let (m, regs) = (2 * N, N / 8);
    let (xp, op) = (x.as_ptr(), out.as_mut_ptr());
    for (ez, pz) in PAIRS.iter().enumerate() {
        for (ey, py) in PAIRS.iter().enumerate() {
            super::pack_forward::<CI, CO>(packed, w, pz, py);
            let wp = packed.as_ptr();
            for mz in 0..N {
                for my in 0..N {
                    let (oz, oy) = (2 * mz + ez, 2 * my + ey);
                    for cb in (0..CO).step_by(BLOCK) {
                        for h in 0..regs {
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
                                    for ci in 0..CI {
                                        // SAFETY: the row's N values are inside channel ci;
                                        // the packed block is 16 CI CO values long.
                                        unsafe {
                                            let [before, v, after] =
                                                neighbours(xp.add(ci * N * N * N + row), h, N / 8);
                                            let wc =
                                                wp.add(((jz * 2 + jy) * CI + ci) * 4 * CO + cb);
                                            for c in 0..BLOCK {
                                                let w = |t: usize| {
                                                    _mm256_broadcast_ss(&*wc.add(t * CO + c))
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
                                let base = (((cb + c) * m + oz) * m + oy) * m + 16 * h;
                                // SAFETY: base + 16 <= CO m^3.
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

/// Each row of `dout` into `taps` as `[0, odd 0..N, even 0..N, 0]` (`2 N + 2` values a row).
///
/// # Safety
/// AVX2 must be present; `taps` must hold `CO (2 N)^2 (2 N + 2)` values and `dout` one image.
#[target_feature(enable = "avx2,fma")]
unsafe fn split_rows<const N: usize, const CO: usize>(taps: &mut [f32], dout: &[f32]) {
    let (m, row) = (2 * N, 2 * N + 2);
    debug_assert!(taps.len() >= CO * m * m * row && dout.len() == CO * m * m * m);
    let (dp, tp) = (dout.as_ptr(), taps.as_mut_ptr());
    for r in 0..CO * m * m {
        // SAFETY: row r of dout is m values at r m, its split `row` values at r row.
        unsafe {
            let d = dp.add(r * m);
            let t = tp.add(r * row);
            for h in 0..N / 8 {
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
            *t.add(row - 1) = 0.0;
        }
    }
}

/// See the AVX-512 kernel's `weight_gradient`: `dW[ci][co][kz][ky][kx] += sum over inputs of
/// x[ci][i] E_kx[co][oz][oy][i_x]`, two input channels x 4 taps in registers over every
/// register of every row.
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the shape `(CI, CO, N)`, `taps` filled
/// by [`split_rows`].
#[target_feature(enable = "avx2,fma")]
unsafe fn weight_gradient<const N: usize, const CI: usize, const CO: usize>(
    dw: &mut [f32],
    x: &[f32],
    taps: &[f32],
) {
    const BLOCK: usize = 2;
    let (m, row) = (2 * N, 2 * N + 2);
    let (xp, tp) = (x.as_ptr(), taps.as_ptr());
    for co in 0..CO {
        for kz in 0..4 {
            for ky in 0..4 {
                // The input rows whose output row 2 i - 1 + k is inside 0..m.
                let zs = usize::from(kz == 0)..N - usize::from(kz == 3);
                let ys = usize::from(ky == 0)..N - usize::from(ky == 3);
                for cb in (0..CI).step_by(BLOCK) {
                    let mut acc = [[_mm256_setzero_ps(); 4]; BLOCK];
                    for iz in zs.clone() {
                        let oz = 2 * iz + kz - 1;
                        for iy in ys.clone() {
                            let oy = 2 * iy + ky - 1;
                            // SAFETY: the split row (co, oz, oy) is `row` values; the x rows
                            // (ci, iz, iy) N values inside channel ci < CI.
                            unsafe {
                                let t = tp.add(((co * m + oz) * m + oy) * row);
                                let x = xp.add(((cb * N + iz) * N + iy) * N);
                                for h in 0..N / 8 {
                                    let e = views::<N>(t, h);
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
                            dw[((cb + c) * CO + co) * 64 + (kz * 4 + ky) * 4 + k] += lane_sum(v);
                        }
                    }
                }
            }
        }
    }
}

/// See the AVX-512 kernel's `input_gradient`: `dX[ci][i] = sum over co and taps of
/// W[ci][co][k] E_kx[co][2 iz - 1 + kz][..][i_x]`, eight input channels of one register of a
/// row in registers at a time.
///
/// # Safety
/// AVX2 and FMA must be present; the slices must have the shape `(CI, CO, N)`, `taps` filled
/// by [`split_rows`], `by_tap[(co 64 + t) CI + ci] = W[ci][co][t]`.
#[target_feature(enable = "avx2,fma")]
unsafe fn input_gradient<const N: usize, const CI: usize, const CO: usize>(
    dx: &mut [f32],
    taps: &[f32],
    by_tap: &[f32],
) {
    const BLOCK: usize = 8;
    let (m, row) = (2 * N, 2 * N + 2);
    let (tp, wp, dp) = (taps.as_ptr(), by_tap.as_ptr(), dx.as_mut_ptr());
    for iz in 0..N {
        for iy in 0..N {
            for cb in (0..CI).step_by(BLOCK) {
                for h in 0..N / 8 {
                    let mut acc = [_mm256_setzero_ps(); BLOCK];
                    for co in 0..CO {
                        for kz in super::tap_range(iz, m) {
                            let oz = 2 * iz + kz - 1;
                            for ky in super::tap_range(iy, m) {
                                let oy = 2 * iy + ky - 1;
                                // SAFETY: the split row (co, oz, oy) is `row` values; 4 x CI
                                // weights.
                                unsafe {
                                    let t = tp.add(((co * m + oz) * m + oy) * row);
                                    let e = views::<N>(t, h);
                                    let wt = wp.add((co * 64 + (kz * 4 + ky) * 4) * CI + cb);
                                    for (kx, &e) in e.iter().enumerate() {
                                        for (c, a) in acc.iter_mut().enumerate() {
                                            let w = _mm256_broadcast_ss(&*wt.add(kx * CI + c));
                                            *a = _mm256_fmadd_ps(e, w, *a);
                                        }
                                    }
                                }
                            }
                        }
                    }
                    for (c, a) in acc.into_iter().enumerate() {
                        let o = (((cb + c) * N + iz) * N + iy) * N + 8 * h;
                        // SAFETY: register h of row (ci, iz, iy) is 8 values inside dx.
                        unsafe { _mm256_storeu_ps(dp.add(o), a) };
                    }
                }
            }
        }
    }
}
