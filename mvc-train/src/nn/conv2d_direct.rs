//! The encoders' first three 2-D convolutions (3x3, padding 1, on images of side 64, 32 and
//! 16) computed **directly** in AVX-512 registers (or AVX2 ones, [`avx2`]): no column matrix.
//!
//! Why: in the GEMM form ([`super::conv`]) the first layer's products are `8 x 27 x 4096` per
//! image and its weight gradient `8 x 4096 x 27`, far from faer's best shapes: 30-42 GFLOP/s
//! against 136 for its forward shape (docs/TRAINING.md), and im2col writes 27 values per pixel.
//!
//! One image row of `16 R` pixels is `R` registers; its neighbours `x - 1` and `x + 1` are the
//! same registers shifted by one lane across the row ([`super::avx512`]), zeros shifted in at
//! the edges. Rows above and below the image are skipped.
//! - forward: one output row of four output channels (`4 R` registers) accumulates, for each
//!   input channel and kernel row, the input row's three shifts times the broadcast weights;
//! - weight gradient: for each input channel and kernel row, twelve registers (four output
//!   channels, `kx`) accumulate each `dout` row times the input row's three shifts, and sum
//!   their lanes at the end;
//! - input gradient: the forward of `dout` with the weights transposed (`cin <-> cout`) and
//!   their taps flipped, `dx[ci][q] = sum_co sum_k w[co][ci][k] dout[co][q + 1 - k]`.
//!
//! The sums are the GEMM form's terms in another order (tested against it, and against the
//! `f64` reference in `mvc-ref`). It runs where the CPU has AVX-512F, else where it has AVX2
//! and FMA ([`avx2`], the same data flow on part of a row at a time); elsewhere the GEMM form.

use super::Scratch;
use super::conv::ConvShape;
use super::isa::Kernel;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Output channels per block of the forward and the weight gradient (both kernels).
#[cfg(target_arch = "x86_64")]
const BLOCK: usize = 4;

/// The output channels' blocks, `(first channel, full)`: each full block of [`BLOCK`]
/// channels, then each channel left over on its own (`full` false).
#[cfg(target_arch = "x86_64")]
fn blocks(cout: usize) -> impl Iterator<Item = (usize, bool)> {
    let full = cout / BLOCK * BLOCK;
    let whole = (0..full).step_by(BLOCK).map(|co| (co, true));
    whole.chain((full..cout).map(|co| (co, false)))
}

/// Whether [`forward`] and [`backward`] compute `shape` on this CPU: a 2-D convolution on
/// images of side 16, 32 or 64.
pub fn runs(shape: ConvShape) -> bool {
    shape.kernel_depth == 1
        && shape.depth == 1
        && matches!(shape.side, 16 | 32 | 64)
        && shape.cin > 0
        && shape.cout > 0
        && Kernel::best().is_some()
}

fn check(kernel: Kernel, shape: ConvShape, input: usize, out: usize, weight: usize) {
    assert!(
        runs(shape) && kernel.runs_here(),
        "conv2d_direct: {shape:?} on {kernel:?} is not a shape it computes on this CPU"
    );
    assert!(
        input == shape.cin * shape.volume()
            && out == shape.cout * shape.volume()
            && weight == shape.weight_len(),
        "conv2d_direct: slice lengths do not match {shape:?}"
    );
}

fn best() -> Kernel {
    Kernel::best().expect("conv2d_direct: the CPU has no AVX-512F or AVX2")
}

/// `out = conv(input, weight) + bias` for one image.
///
/// # Panics
/// If [`runs`] is false for `shape`, or a slice's length does not match it.
pub fn forward(out: &mut [f32], input: &[f32], weight: &[f32], bias: &[f32], shape: ConvShape) {
    forward_on(best(), out, input, weight, bias, shape);
}

/// [`forward`] on a given kernel (the tests run each one this CPU has).
///
/// # Panics
/// If [`runs`] is false for `shape`, the CPU cannot run `kernel`, or a slice's length does not
/// match `shape`.
pub fn forward_on(
    kernel: Kernel,
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvShape,
) {
    check(kernel, shape, input.len(), out.len(), weight.len());
    assert_eq!(bias.len(), shape.cout, "conv2d_direct: bias");
    #[cfg(target_arch = "x86_64")]
    for (co, full) in blocks(shape.cout) {
        let (x, w, b, cin, side) = (input, weight, bias, shape.cin, shape.side);
        // SAFETY: the CPU runs the kernel (`check`), every slice has `shape`'s length, its side
        // is 16, 32 or 64, and the block ends at or before `cout`.
        unsafe {
            match (kernel, full) {
                (Kernel::Avx512, true) => x86::forward_block::<BLOCK>(out, x, w, b, cin, co, side),
                (Kernel::Avx512, false) => x86::forward_block::<1>(out, x, w, b, cin, co, side),
                (Kernel::Avx2, true) => avx2::forward_block::<BLOCK>(out, x, w, b, cin, co, side),
                (Kernel::Avx2, false) => avx2::forward_block::<1>(out, x, w, b, cin, co, side),
            }
        }
    }
}

/// Backward for one image after the bias gradient: `d_weight += ..` (accumulated) and, when
/// given, `d_input` overwritten (the transposed weights it needs go to `scratch`).
///
/// # Panics
/// If [`runs`] is false for `shape`, or a slice's length does not match it.
pub fn backward(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    backward_on(
        best(),
        d_input,
        d_weight,
        d_out,
        input,
        weight,
        shape,
        scratch,
    );
}

/// [`backward`] on a given kernel (the tests run each one this CPU has).
///
/// # Panics
/// If [`runs`] is false for `shape`, the CPU cannot run `kernel`, or a slice's length does not
/// match `shape`.
#[allow(clippy::too_many_arguments)]
pub fn backward_on(
    kernel: Kernel,
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    check(kernel, shape, input.len(), d_out.len(), weight.len());
    assert_eq!(d_weight.len(), weight.len(), "conv2d_direct: d_weight");
    if let Some(d) = &d_input {
        assert_eq!(d.len(), input.len(), "conv2d_direct: d_input");
    }
    let (cin, cout) = (shape.cin, shape.cout);
    #[cfg(target_arch = "x86_64")]
    for (co, full) in blocks(cout) {
        let (dw, x, dy, side) = (&mut *d_weight, input, d_out, shape.side);
        // SAFETY: the CPU runs the kernel (`check`), every slice has `shape`'s length, its side
        // is 16, 32 or 64, and the block ends at or before `cout`.
        unsafe {
            match (kernel, full) {
                (Kernel::Avx512, true) => x86::weight_block::<BLOCK>(dw, x, dy, cin, co, side),
                (Kernel::Avx512, false) => x86::weight_block::<1>(dw, x, dy, cin, co, side),
                (Kernel::Avx2, true) => avx2::weight_block::<BLOCK>(dw, x, dy, cin, co, side),
                (Kernel::Avx2, false) => avx2::weight_block::<1>(dw, x, dy, cin, co, side),
            }
        }
    }
    if let Some(d) = d_input {
        // wt[ci][co][k] = w[co][ci][8 - k]: the forward of dout computes dx (every value of
        // `wt` is written; `zero` is the forward's bias).
        let (wt, zero) = scratch.two(weight.len(), cin);
        zero.fill(0.0);
        for co in 0..cout {
            for ci in 0..cin {
                for k in 0..9 {
                    wt[(ci * cout + co) * 9 + k] = weight[(co * cin + ci) * 9 + 8 - k];
                }
            }
        }
        let transposed = ConvShape {
            cin: cout,
            cout: cin,
            ..shape
        };
        forward_on(kernel, d, d_out, wt, zero, transposed);
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::super::avx512::{shift_down, shift_down_from, shift_up, shift_up_from};
    use std::arch::x86_64::*;

    /// The `16 R` values at `p` and their shifts by one pixel either way (zeros shifted in):
    /// `[x - 1, x, x + 1]`, each as `R` registers.
    ///
    /// # Safety
    /// AVX-512F must be present; `p` must point at `16 R` readable values.
    #[target_feature(enable = "avx512f")]
    unsafe fn shifted<const R: usize>(p: *const f32) -> [[__m512; R]; 3] {
        // SAFETY: the caller's.
        let v: [__m512; R] = core::array::from_fn(|r| unsafe { _mm512_loadu_ps(p.add(16 * r)) });
        let left = core::array::from_fn(|r| {
            if r == 0 {
                shift_up(v[0])
            } else {
                shift_up_from(v[r], v[r - 1])
            }
        });
        let right = core::array::from_fn(|r| {
            if r + 1 == R {
                shift_down(v[r])
            } else {
                shift_down_from(v[r], v[r + 1])
            }
        });
        [left, v, right]
    }

    /// Output channels `co..co + C` of [`super::forward`], by side (`cin`, `side` as the
    /// shape's).
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the shape's lengths and `co + C <= cout`.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn forward_block<const C: usize>(
        out: &mut [f32],
        x: &[f32],
        w: &[f32],
        bias: &[f32],
        cin: usize,
        co: usize,
        side: usize,
    ) {
        // SAFETY: the caller's.
        unsafe {
            match side {
                64 => forward_rows::<C, 4>(out, x, w, bias, cin, co),
                32 => forward_rows::<C, 2>(out, x, w, bias, cin, co),
                _ => forward_rows::<C, 1>(out, x, w, bias, cin, co),
            }
        }
    }

    /// [`forward_block`] on images of side `16 R`.
    ///
    /// # Safety
    /// As [`forward_block`], with side `16 R`.
    #[target_feature(enable = "avx512f")]
    unsafe fn forward_rows<const C: usize, const R: usize>(
        out: &mut [f32],
        x: &[f32],
        w: &[f32],
        bias: &[f32],
        cin: usize,
        co: usize,
    ) {
        let n = 16 * R;
        let plane = n * n;
        let (xp, wp, op) = (x.as_ptr(), w.as_ptr(), out.as_mut_ptr());
        for y in 0..n {
            let mut acc: [[__m512; R]; C] =
                core::array::from_fn(|c| [_mm512_set1_ps(bias[co + c]); R]);
            for ci in 0..cin {
                for ky in 0..3 {
                    let iy = (y + ky).wrapping_sub(1);
                    if iy >= n {
                        continue;
                    }
                    // SAFETY: row `iy < n` of input channel `ci < cin`.
                    let s = unsafe { shifted::<R>(xp.add(ci * plane + iy * n)) };
                    for (kx, s) in s.iter().enumerate() {
                        for (c, acc) in acc.iter_mut().enumerate() {
                            // SAFETY: weight `(co + c, ci, ky, kx)` of `cout cin 9`.
                            let wv = unsafe {
                                _mm512_set1_ps(*wp.add(((co + c) * cin + ci) * 9 + ky * 3 + kx))
                            };
                            for (a, v) in acc.iter_mut().zip(s) {
                                *a = _mm512_fmadd_ps(wv, *v, *a);
                            }
                        }
                    }
                }
            }
            for (c, acc) in acc.iter().enumerate() {
                for (r, a) in acc.iter().enumerate() {
                    // SAFETY: row `y` of output channel `co + c < cout`.
                    unsafe { _mm512_storeu_ps(op.add((co + c) * plane + y * n + 16 * r), *a) };
                }
            }
        }
    }

    /// Output channels `co..co + C` of `dw += dout x^T` through the taps (see the module docs),
    /// by side (`cin`, `side` as the shape's).
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the shape's lengths and `co + C <= cout`.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn weight_block<const C: usize>(
        dw: &mut [f32],
        x: &[f32],
        dout: &[f32],
        cin: usize,
        co: usize,
        side: usize,
    ) {
        // SAFETY: the caller's.
        unsafe {
            match side {
                64 => weight_rows::<C, 4>(dw, x, dout, cin, co),
                32 => weight_rows::<C, 2>(dw, x, dout, cin, co),
                _ => weight_rows::<C, 1>(dw, x, dout, cin, co),
            }
        }
    }

    /// Output channels `co..co + C` of [`weight_gradient`] on images of side `16 R`.
    ///
    /// # Safety
    /// As [`weight_gradient`], with side `16 R` and `co + C <= cout`.
    #[target_feature(enable = "avx512f")]
    unsafe fn weight_rows<const C: usize, const R: usize>(
        dw: &mut [f32],
        x: &[f32],
        dout: &[f32],
        cin: usize,
        co: usize,
    ) {
        let n = 16 * R;
        let plane = n * n;
        let (xp, dp) = (x.as_ptr(), dout.as_ptr());
        for ci in 0..cin {
            for ky in 0..3 {
                let mut acc = [[_mm512_setzero_ps(); 3]; C];
                for y in 0..n {
                    let iy = (y + ky).wrapping_sub(1);
                    if iy >= n {
                        continue;
                    }
                    // SAFETY: row `iy < n` of input channel `ci < cin`.
                    let s = unsafe { shifted::<R>(xp.add(ci * plane + iy * n)) };
                    for (c, acc) in acc.iter_mut().enumerate() {
                        for r in 0..R {
                            // SAFETY: row `y` of dout channel `co + c < cout`.
                            let d = unsafe {
                                _mm512_loadu_ps(dp.add((co + c) * plane + y * n + 16 * r))
                            };
                            for (a, s) in acc.iter_mut().zip(&s) {
                                *a = _mm512_fmadd_ps(d, s[r], *a);
                            }
                        }
                    }
                }
                for (c, acc) in acc.iter().enumerate() {
                    for (kx, a) in acc.iter().enumerate() {
                        dw[((co + c) * cin + ci) * 9 + ky * 3 + kx] += _mm512_reduce_add_ps(*a);
                    }
                }
            }
        }
    }
}
