//! The shape network's largest layer, the 16 -> 8 channel transposed convolution from side 16
//! to 32, computed **directly by output parity class** in AVX-512 registers (or AVX2 ones,
//! [`avx2`]): no column matrix.
//!
//! Why: the GEMM form ([`super::conv_transpose`]) writes a `(cout 64, n^3)` column matrix, 8 MB
//! per image here, and reads it back to scatter it (forward), or gathers one as large from
//! `dout` (backward); its products have an inner dimension of 16 (forward) and were the largest
//! row of the step's profile (docs/TRAINING.md). Here every value stays in registers or L2.
//!
//! The index map. Per axis, input `i` and tap `k` write output `o = 2 i - 1 + k`, so an even
//! output `o = 2 m` reads `(i, k) = (m, 1)` and `(m - 1, 3)`, an odd one `o = 2 m + 1` reads
//! `(m, 2)` and `(m + 1, 0)` ([`PAIRS`]). One row of 16 inputs along `x` is one register; its
//! neighbours `x[m - 1]` and `x[m + 1]` are the same register shifted by one lane (`valignd`
//! with zeros), and the even and odd outputs of a row are interleaved on the store. So:
//! - forward: for each `(z, y)` output parity class and output row, 16 registers (8 channels x
//!   2 `x` parities) accumulate `cin x 2 x 2 x 2` terms, and the row of 32 is stored once;
//! - backward: `dout`'s rows are split once into their even and odd lanes, whose shifts by one
//!   lane are the four tap views `E_kx[m] = dout[2 m - 1 + kx]`; the input gradient accumulates,
//!   for a row of 16 inputs, all 16 channels in registers over `cout x 4 x 4 x 4` taps; the
//!   weight gradient accumulates `x` rows times `E` rows over all rows in 16 registers (4 input
//!   channels x 4 taps), and sums each register's lanes at the end.
//!
//! The sums are the same terms as the GEMM form's in a different order (results agree to
//! rounding, tested against it and against the `f64` reference in `mvc-ref`). It runs where the
//! CPU has AVX-512F, else where it has AVX2 and FMA (both checked at run time, as faer does);
//! elsewhere the GEMM form runs.

use super::conv_transpose::ConvTransposeShape;
use super::isa::Kernel;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Input side of the shape the AVX-512 kernel computes (one register of 16 lanes per row).
pub const SIDE: usize = 16;
/// Input channels of that shape.
pub const CIN: usize = 16;
/// Output channels of that shape.
pub const COUT: usize = 8;

/// The shapes this module computes, `(cin, cout, side)`: the 16 -> 8 layer from side 16 (both
/// kernels) and, with the AVX2 kernel only, the 32 -> 16 layer from side 8 (one 8-lane
/// register a row; with AVX-512 that layer runs the GEMM form, not measured against it).
pub const SHAPES: [(usize, usize, usize); 2] = [(CIN, COUT, SIDE), AVX2_ONLY];

/// The shape only the AVX2 kernel computes, `(cin, cout, side)`.
const AVX2_ONLY: (usize, usize, usize) = (32, 16, 8);

/// Per axis, for output parity `e` (`o = 2 m + e`) and choice `j`: `(input offset i - m, tap)`.
pub const PAIRS: [[(isize, usize); 2]; 2] = [[(0, 1), (-1, 3)], [(0, 2), (1, 0)]];

/// Whether `kernel` computes `shape` (whatever this CPU has).
pub fn computes(kernel: Kernel, shape: ConvTransposeShape) -> bool {
    match (shape.cin, shape.cout, shape.side) {
        (CIN, COUT, SIDE) => true,
        AVX2_ONLY => kernel == Kernel::Avx2,
        _ => false,
    }
}

/// The kernel [`forward`] and [`backward`] run for `shape` on this CPU (`None`: the GEMM form).
fn kernel_for(shape: ConvTransposeShape) -> Option<Kernel> {
    Kernel::best().filter(|&k| computes(k, shape))
}

/// Whether [`forward`] and [`backward`] compute `shape` on this CPU.
pub fn runs(shape: ConvTransposeShape) -> bool {
    kernel_for(shape).is_some()
}

/// Scratch values [`forward`] needs for `shape`: the packed weights of one `(z, y)` parity
/// class.
pub fn forward_scratch(shape: ConvTransposeShape) -> usize {
    4 * shape.cin * 4 * shape.cout
}

/// Scratch values [`backward`] needs for `shape`, as `(tap views, weights by tap)`: `dout`'s
/// rows split into even and odd lanes (with a zero at each end of a row for the AVX2
/// kernel: two values more), and the transposed weights `[co][kz][ky][kx][ci]`.
pub fn backward_scratch(shape: ConvTransposeShape) -> (usize, usize) {
    let m = 2 * shape.side;
    (shape.cout * m * m * (m + 2), shape.cout * 64 * shape.cin)
}

/// `packed[[jz][jy][ci][t][co]]`: the forward's weights of the `(z, y)` parity class with
/// pairs `pz`, `py`, taps `t` = `kx` 1, 3 (even `x`) and 2, 0 (odd `x`).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn pack_forward<const CI: usize, const CO: usize>(
    packed: &mut [f32],
    w: &[f32],
    pz: &[(isize, usize); 2],
    py: &[(isize, usize); 2],
) {
    const KX: [usize; 4] = [1, 3, 2, 0];
    for jz in 0..2 {
        for jy in 0..2 {
            let (kz, ky) = (pz[jz].1, py[jy].1);
            for ci in 0..CI {
                for (t, kx) in KX.into_iter().enumerate() {
                    for co in 0..CO {
                        packed[(((jz * 2 + jy) * CI + ci) * 4 + t) * CO + co] =
                            w[(ci * CO + co) * 64 + (kz * 4 + ky) * 4 + kx];
                    }
                }
            }
        }
    }
}

/// The taps `k` (ascending, within `0..4`) whose output row `2 i - 1 + k` of input row `i` is
/// inside `0..m` (`m >= 2 i + 1`). A plain range, not an iterator of `Option`s: over the
/// latter the compiler kept the input gradients' accumulators in memory (a store and a load
/// of each per tap pair).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn tap_range(i: usize, m: usize) -> core::ops::Range<usize> {
    usize::from(i == 0)..(m + 1 - 2 * i).min(4)
}

/// Panics unless the CPU runs `kernel`, `kernel` computes `shape` and the slices fit it.
fn check(kernel: Kernel, s: ConvTransposeShape, out: usize, input: usize, weight: usize) {
    assert!(
        kernel.runs_here() && computes(kernel, s),
        "conv_transpose_direct: {kernel:?} does not compute {s:?} on this CPU"
    );
    assert!(
        out == s.output_len() && input == s.input_len() && weight == s.weight_len(),
        "conv_transpose_direct: slice lengths do not match {s:?}"
    );
}

/// `out = conv_transpose(input, weight) + bias` for one image of `shape`.
///
/// # Panics
/// If [`runs`] is false for `shape`, or a slice's length does not match it.
pub fn forward(
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvTransposeShape,
    packed: &mut [f32],
) {
    let kernel = kernel_for(shape).expect("conv_transpose_direct: no kernel for the shape here");
    forward_on(kernel, out, input, weight, bias, shape, packed);
}

/// [`forward`] on a given kernel (the tests run each one this CPU has).
///
/// # Panics
/// If the CPU cannot run `kernel`, `kernel` does not compute `shape`, or a slice's length does
/// not match it.
pub fn forward_on(
    kernel: Kernel,
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvTransposeShape,
    packed: &mut [f32],
) {
    check(kernel, shape, out.len(), input.len(), weight.len());
    assert!(bias.len() == shape.cout && packed.len() >= forward_scratch(shape));
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU runs the kernel, which computes the shape, and every slice fits it
    // (checked above).
    unsafe {
        match (kernel, shape.side) {
            (Kernel::Avx512, _) => x86::forward(out, input, weight, bias, packed),
            (Kernel::Avx2, SIDE) => {
                avx2::forward::<SIDE, CIN, COUT>(out, input, weight, bias, packed)
            }
            (Kernel::Avx2, _) => {
                avx2::forward::<{ AVX2_ONLY.2 }, { AVX2_ONLY.0 }, { AVX2_ONLY.1 }>(
                    out, input, weight, bias, packed,
                )
            }
        }
    }
}

/// Backward for one image of `shape`: `d_weight += ..` (accumulated) and, when given,
/// `d_input` overwritten (the bias gradient is the caller's: a plain sum of `d_out`).
///
/// # Panics
/// If [`runs`] is false for `shape`, or a slice's length does not match it.
#[allow(clippy::too_many_arguments)]
pub fn backward(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvTransposeShape,
    scratch: (&mut [f32], &mut [f32]),
) {
    let kernel = kernel_for(shape).expect("conv_transpose_direct: no kernel for the shape here");
    backward_on(
        kernel, d_input, d_weight, d_out, input, weight, shape, scratch,
    );
}

/// [`backward`] on a given kernel (the tests run each one this CPU has).
///
/// # Panics
/// If the CPU cannot run `kernel`, `kernel` does not compute `shape`, or a slice's length does
/// not match it.
#[allow(clippy::too_many_arguments)]
pub fn backward_on(
    kernel: Kernel,
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvTransposeShape,
    scratch: (&mut [f32], &mut [f32]),
) {
    check(kernel, shape, d_out.len(), input.len(), weight.len());
    assert_eq!(
        d_weight.len(),
        weight.len(),
        "conv_transpose_direct: d_weight"
    );
    if let Some(d) = &d_input {
        assert_eq!(d.len(), input.len(), "conv_transpose_direct: d_input");
    }
    let (taps, by_tap) = scratch;
    let (need_taps, need_by_tap) = backward_scratch(shape);
    assert!(taps.len() >= need_taps && by_tap.len() >= need_by_tap);
    let (cin, cout) = (shape.cin, shape.cout);
    if d_input.is_some() {
        for co in 0..cout {
            for t in 0..64 {
                for ci in 0..cin {
                    by_tap[(co * 64 + t) * cin + ci] = weight[(ci * cout + co) * 64 + t];
                }
            }
        }
    }
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU runs the kernel, which computes the shape, and every slice fits it
    // (checked above).
    unsafe {
        match (kernel, shape.side) {
            (Kernel::Avx512, _) => {
                x86::split_rows(taps, d_out);
                x86::weight_gradient(d_weight, input, taps);
                if let Some(d) = d_input {
                    x86::input_gradient(d, taps, by_tap);
                }
            }
            (Kernel::Avx2, SIDE) => {
                avx2::backward::<SIDE, CIN, COUT>(d_input, d_weight, d_out, input, taps, by_tap)
            }
            (Kernel::Avx2, _) => {
                avx2::backward::<{ AVX2_ONLY.2 }, { AVX2_ONLY.0 }, { AVX2_ONLY.1 }>(
                    d_input, d_weight, d_out, input, taps, by_tap,
                )
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::super::avx512::{indices, shift_down, shift_up};
    use super::{CIN, COUT, PAIRS, SIDE as N};
    use std::arch::x86_64::*;

    const M: usize = 2 * N;

    /// See [`super::forward`]. `packed` holds, for one `(z, y)` parity class,
    /// `[jz][jy][ci][t][co]` with `t` the taps `kx = 1, 3` (even `x`) and `2, 0` (odd `x`).
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the module's shape.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn forward(out: &mut [f32], x: &[f32], w: &[f32], bias: &[f32], packed: &mut [f32]) {
        let lo = indices([0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23]);
        let hi = indices([8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31]);
        let (xp, op) = (x.as_ptr(), out.as_mut_ptr());
        for (ez, pz) in PAIRS.iter().enumerate() {
            for (ey, py) in PAIRS.iter().enumerate() {
                super::pack_forward::<CIN, COUT>(packed, w, pz, py);
                let wp = packed.as_ptr();
                for mz in 0..N {
                    for my in 0..N {
                        let mut even = [_mm512_setzero_ps(); COUT];
                        let mut odd = [_mm512_setzero_ps(); COUT];
                        for co in 0..COUT {
                            even[co] = _mm512_set1_ps(bias[co]);
                            odd[co] = even[co];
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
                                    // SAFETY: row + 16 <= N^3 within channel ci; the packed
                                    // block is PACKED_FORWARD values long.
                                    unsafe {
                                        let v = _mm512_loadu_ps(xp.add(ci * N * N * N + row));
                                        let (before, after) = (shift_up(v), shift_down(v));
                                        let wc = wp.add(((jz * 2 + jy) * CIN + ci) * 4 * COUT);
                                        for co in 0..COUT {
                                            let w =
                                                |t: usize| _mm512_set1_ps(*wc.add(t * COUT + co));
                                            even[co] = _mm512_fmadd_ps(v, w(0), even[co]);
                                            even[co] = _mm512_fmadd_ps(before, w(1), even[co]);
                                            odd[co] = _mm512_fmadd_ps(v, w(2), odd[co]);
                                            odd[co] = _mm512_fmadd_ps(after, w(3), odd[co]);
                                        }
                                    }
                                }
                            }
                        }
                        let (oz, oy) = (2 * mz + ez, 2 * my + ey);
                        for co in 0..COUT {
                            let base = ((co * M + oz) * M + oy) * M;
                            // SAFETY: base + 32 <= cout M^3.
                            unsafe {
                                let a = _mm512_permutex2var_ps(even[co], lo, odd[co]);
                                let b = _mm512_permutex2var_ps(even[co], hi, odd[co]);
                                _mm512_storeu_ps(op.add(base), a);
                                _mm512_storeu_ps(op.add(base + 16), b);
                            }
                        }
                    }
                }
            }
        }
    }

    /// `taps[((co M + oz) M + oy) 2 + p][m] = dout[co][oz][oy][2 m + p]`: each row's even
    /// and odd lanes ([`views`] makes the four tap views of them).
    ///
    /// # Safety
    /// AVX-512F must be present; `taps` must hold `SPLIT_ROWS` values and `dout` one image.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn split_rows(taps: &mut [f32], dout: &[f32]) {
        let evens = indices([0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30]);
        let odds = indices([1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31]);
        let (dp, tp) = (dout.as_ptr(), taps.as_mut_ptr());
        for r in 0..COUT * M * M {
            // SAFETY: row r of dout is 32 values at r M, and so is its split in taps.
            unsafe {
                let a = _mm512_loadu_ps(dp.add(r * M));
                let b = _mm512_loadu_ps(dp.add(r * M + 16));
                _mm512_storeu_ps(tp.add(r * M), _mm512_permutex2var_ps(a, evens, b));
                _mm512_storeu_ps(tp.add(r * M + 16), _mm512_permutex2var_ps(a, odds, b));
            }
        }
    }

    /// The four tap views `E_kx[m] = dout[2 m - 1 + kx]` of the split row at `t`.
    ///
    /// # Safety
    /// AVX-512F must be present; `t` must point at 32 readable values.
    #[target_feature(enable = "avx512f")]
    unsafe fn views(t: *const f32) -> [__m512; 4] {
        // SAFETY: the caller's.
        let (even, odd) = unsafe { (_mm512_loadu_ps(t), _mm512_loadu_ps(t.add(16))) };
        [shift_up(odd), even, odd, shift_down(even)]
    }

    /// `acc[c][k] += x[c][r] E_k[r]` over `rows` rows: `x` rows 16 apart (channels `N^3`
    /// apart), split `dout` rows `t` two output rows (`2 M`) apart.
    ///
    /// # Safety
    /// AVX-512F must be present; the rows must be readable.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn row_products(
        mut acc: [[__m512; 4]; 4],
        t: *const f32,
        x: *const f32,
        rows: usize,
    ) -> [[__m512; 4]; 4] {
        for r in 0..rows {
            // SAFETY: the caller's.
            unsafe {
                let e = views(t.add(r * 2 * M));
                for (c, a) in acc.iter_mut().enumerate() {
                    let v = _mm512_loadu_ps(x.add(c * N * N * N + r * N));
                    for k in 0..4 {
                        a[k] = _mm512_fmadd_ps(v, e[k], a[k]);
                    }
                }
            }
        }
        acc
    }

    /// `dW[ci][co][kz][ky][kx] += sum over inputs of x[ci][i] E_kx[co][oz][oy][i_x]`.
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the module's shape, `taps` filled by
    /// [`split_rows`].
    #[target_feature(enable = "avx512f")]
    pub unsafe fn weight_gradient(dw: &mut [f32], x: &[f32], taps: &[f32]) {
        const BLOCK: usize = 4;
        let (xp, tp) = (x.as_ptr(), taps.as_ptr());
        for co in 0..COUT {
            for kz in 0..4 {
                for ky in 0..4 {
                    // The input rows whose output row 2 i - 1 + k is inside 0..M.
                    let zs = usize::from(kz == 0)..N - usize::from(kz == 3);
                    let ys = usize::from(ky == 0)..N - usize::from(ky == 3);
                    for cb in (0..CIN).step_by(BLOCK) {
                        let mut acc = [[_mm512_setzero_ps(); 4]; BLOCK];
                        for iz in zs.clone() {
                            let oz = 2 * iz + kz - 1;
                            // SAFETY: the split rows (co, oz, oy) are 32 values; x rows
                            // (ci, iz, iy) 16 values inside channel ci < CIN.
                            unsafe {
                                let t = tp.add(((co * M + oz) * M + 2 * ys.start + ky - 1) * M);
                                let x = xp.add(((cb * N + iz) * N + ys.start) * N);
                                acc = row_products(acc, t, x, ys.len());
                            }
                        }
                        for c in 0..BLOCK {
                            for k in 0..4 {
                                dw[((cb + c) * COUT + co) * 64 + (kz * 4 + ky) * 4 + k] +=
                                    _mm512_reduce_add_ps(acc[c][k]);
                            }
                        }
                    }
                }
            }
        }
    }

    /// `dX[ci][i] = sum over co and taps of W[ci][co][k] E_kx[co][2 iz - 1 + kz][..][i_x]`.
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the module's shape, `taps` filled by
    /// [`split_rows`], `by_tap[(co 64 + t) CIN + ci] = W[ci][co][t]`.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn input_gradient(dx: &mut [f32], taps: &[f32], by_tap: &[f32]) {
        let (tp, wp, dp) = (taps.as_ptr(), by_tap.as_ptr(), dx.as_mut_ptr());
        for iz in 0..N {
            for iy in 0..N {
                let mut acc = [_mm512_setzero_ps(); CIN];
                for co in 0..COUT {
                    for kz in super::tap_range(iz, M) {
                        let oz = 2 * iz + kz - 1;
                        for ky in super::tap_range(iy, M) {
                            let oy = 2 * iy + ky - 1;
                            // SAFETY: the split row (co, oz, oy) is 32 values; 4 x CIN
                            // weights.
                            unsafe {
                                let views = views(tp.add(((co * M + oz) * M + oy) * M));
                                let wt = wp.add((co * 64 + (kz * 4 + ky) * 4) * CIN);
                                for (kx, &e) in views.iter().enumerate() {
                                    for (ci, a) in acc.iter_mut().enumerate() {
                                        let w = _mm512_set1_ps(*wt.add(kx * CIN + ci));
                                        *a = _mm512_fmadd_ps(e, w, *a);
                                    }
                                }
                            }
                        }
                    }
                }
                for (ci, a) in acc.into_iter().enumerate() {
                    // SAFETY: row (ci, iz, iy) is 16 values inside dx.
                    unsafe { _mm512_storeu_ps(dp.add(((ci * N + iz) * N + iy) * N), a) };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::tap_range;

    /// The range is exactly the taps whose output row `2 i - 1 + k` lies inside `0..m`, for
    /// the kernels' sides and a few more.
    #[test]
    fn tap_range_is_the_taps_inside_the_output() {
        for n in [1usize, 2, 4, 8, 16, 32] {
            let m = 2 * n;
            for i in 0..n {
                let inside: Vec<usize> = (0..4)
                    .filter(|&k| (2 * i + k).checked_sub(1).is_some_and(|o| o < m))
                    .collect();
                assert_eq!(tap_range(i, m).collect::<Vec<_>>(), inside, "n {n}, i {i}");
            }
        }
    }
}
