//! The shape network's last layer, the 8 -> 1 channel 3x3x3 convolution at 32^3, computed
//! **directly** in AVX-512 registers (or AVX2 ones, [`avx2`]): no column matrix.
//!
//! Why: in the GEMM form ([`super::conv`], adjoint) its products have one output row (or 27
//! rows of 8), far from faer's best shapes (the GEMM ceiling of `1 x 216 x 131072` is about 12
//! GFLOP/s, docs/TRAINING.md), and its column matrices are 27 values per voxel.
//!
//! One row of 32 voxels along `x` is two registers; its neighbours `x - 1` and `x + 1` are the
//! same registers shifted by one lane across the pair ([`super::avx512`]). Rows outside the
//! volume read a row of zeros, so the loops have no edge cases but the planes:
//! - forward: four output rows at a time accumulate, for each input channel and kernel plane,
//!   the six input rows they read, nine weights held in registers;
//! - input gradient: one row of all 8 input channels (16 registers) accumulates the nine
//!   `dout` rows it reads, each shifted both ways: `dx[q] = sum_k w[k] dout[q + 1 - k]`;
//! - weight gradient: for each input channel and kernel plane, nine registers (`ky`, `kx`)
//!   accumulate each input row times the three `dout` rows it reaches, and sum their lanes at
//!   the end.
//!
//! The sums are the GEMM form's terms in another order (tested against it, and against the
//! `f64` reference in `mvc-ref`). It runs where the CPU has AVX-512F, else where it has AVX2
//! and FMA ([`avx2`]); elsewhere the GEMM form.

use super::conv::ConvShape;
use super::isa::Kernel;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Side of the one shape this module computes (two registers of 16 lanes per row).
pub const SIDE: usize = 32;
/// Input channels of that shape.
pub const CIN: usize = 8;

/// Whether [`forward`] and [`backward`] compute `shape` on this CPU.
pub fn runs(shape: ConvShape) -> bool {
    shape == ConvShape::conv3d(CIN, 1, SIDE) && Kernel::best().is_some()
}

fn check(input: usize, out: usize, weight: usize) {
    let s = ConvShape::conv3d(CIN, 1, SIDE);
    assert!(
        input == s.cin * s.volume() && out == s.volume() && weight == s.weight_len(),
        "conv_direct: slice lengths do not match {s:?}"
    );
}

/// `out = conv(input, weight) + bias` for one image.
///
/// # Panics
/// If [`runs`] is false for the module's shape, or a slice's length does not match it.
pub fn forward(out: &mut [f32], input: &[f32], weight: &[f32], bias: &[f32]) {
    let kernel = Kernel::best().expect("conv_direct: the CPU has no AVX-512F or AVX2");
    forward_on(kernel, out, input, weight, bias);
}

/// [`forward`] on a given kernel (the tests run each one this CPU has).
///
/// # Panics
/// If the CPU cannot run `kernel`, or a slice's length does not match the module's shape.
pub fn forward_on(kernel: Kernel, out: &mut [f32], input: &[f32], weight: &[f32], bias: &[f32]) {
    check(input.len(), out.len(), weight.len());
    assert_eq!(bias.len(), 1, "conv_direct: bias");
    assert!(
        kernel.runs_here(),
        "conv_direct: the CPU cannot run {kernel:?}"
    );
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU runs the kernel (checked above) and every slice has the module's shape.
    unsafe {
        match kernel {
            Kernel::Avx512 => x86::forward(out, input, weight, bias[0]),
            Kernel::Avx2 => avx2::forward(out, input, weight, bias[0]),
        }
    }
}

/// Backward for one image after the bias gradient: `d_weight += ..` (accumulated) and, when
/// given, `d_input` overwritten.
///
/// # Panics
/// If [`runs`] is false for the module's shape, or a slice's length does not match it.
pub fn backward(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
) {
    let kernel = Kernel::best().expect("conv_direct: the CPU has no AVX-512F or AVX2");
    backward_on(kernel, d_input, d_weight, d_out, input, weight);
}

/// [`backward`] on a given kernel (the tests run each one this CPU has).
///
/// # Panics
/// If the CPU cannot run `kernel`, or a slice's length does not match the module's shape.
pub fn backward_on(
    kernel: Kernel,
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
) {
    check(input.len(), d_out.len(), weight.len());
    assert_eq!(d_weight.len(), weight.len(), "conv_direct: d_weight");
    if let Some(d) = &d_input {
        assert_eq!(d.len(), input.len(), "conv_direct: d_input");
    }
    assert!(
        kernel.runs_here(),
        "conv_direct: the CPU cannot run {kernel:?}"
    );
    #[cfg(target_arch = "x86_64")]
    // SAFETY: the CPU runs the kernel (checked above) and every slice has the module's shape.
    unsafe {
        match kernel {
            Kernel::Avx512 => {
                x86::weight_gradient(d_weight, input, d_out);
                if let Some(d) = d_input {
                    x86::input_gradient(d, d_out, weight);
                }
            }
            Kernel::Avx2 => {
                avx2::weight_gradient(d_weight, input, d_out);
                if let Some(d) = d_input {
                    avx2::input_gradient(d, d_out, weight);
                }
            }
        }
    }
}

/// What a row outside the volume reads (both kernels).
#[cfg(target_arch = "x86_64")]
static ZEROS: [f32; SIDE] = [0.0; SIDE];

/// Row `r` of the plane at `plane` (`SIDE x SIDE` values), or [`ZEROS`] outside `0..SIDE`.
#[cfg(target_arch = "x86_64")]
fn row(plane: *const f32, r: isize) -> *const f32 {
    if (0..SIDE as isize).contains(&r) {
        plane.wrapping_add(r as usize * SIDE)
    } else {
        ZEROS.as_ptr()
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::super::avx512::{shift_down, shift_down_from, shift_up, shift_up_from};
    use super::{CIN, SIDE as N, row};
    use std::arch::x86_64::*;

    /// A row of 32 and its shifts: `[x - 1, x, x + 1]`, each as its two registers.
    type Shifted = [[__m512; 2]; 3];

    /// The 32 values at `p` and their shifts by one voxel either way (zeros shifted in).
    ///
    /// # Safety
    /// AVX-512F must be present; `p` must point at 32 readable values.
    #[target_feature(enable = "avx512f")]
    unsafe fn shifted(p: *const f32) -> Shifted {
        // SAFETY: the caller's.
        let (lo, hi) = unsafe { (_mm512_loadu_ps(p), _mm512_loadu_ps(p.add(16))) };
        [
            [shift_up(lo), shift_up_from(hi, lo)],
            [lo, hi],
            [shift_down_from(lo, hi), shift_down(hi)],
        ]
    }

    /// See [`super::forward`].
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the module's shape.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn forward(out: &mut [f32], x: &[f32], w: &[f32], bias: f32) {
        const ROWS: usize = 4;
        let (xp, op) = (x.as_ptr(), out.as_mut_ptr());
        for z in 0..N {
            for y0 in (0..N).step_by(ROWS) {
                let mut acc = [[_mm512_set1_ps(bias); 2]; ROWS];
                for ci in 0..CIN {
                    for kz in 0..3 {
                        let iz = (z + kz).wrapping_sub(1);
                        if iz >= N {
                            continue;
                        }
                        let mut wk = [[_mm512_setzero_ps(); 3]; 3];
                        for (ky, wr) in wk.iter_mut().enumerate() {
                            for (kx, v) in wr.iter_mut().enumerate() {
                                *v = _mm512_set1_ps(w[ci * 27 + kz * 9 + ky * 3 + kx]);
                            }
                        }
                        let plane = xp.wrapping_add((ci * N + iz) * N * N);
                        // Input rows y0 - 1 .. y0 + ROWS + 1; row y0 - 1 + i feeds output
                        // row y0 + j through ky = i - j.
                        for i in 0..ROWS + 2 {
                            // SAFETY: a row of the plane (inside x) or of ZEROS.
                            let s = unsafe { shifted(row(plane, (y0 + i) as isize - 1)) };
                            for (j, a) in acc.iter_mut().enumerate() {
                                let Some(ky) = i.checked_sub(j).filter(|&k| k < 3) else {
                                    continue;
                                };
                                for (kx, v) in s.iter().enumerate() {
                                    for h in 0..2 {
                                        a[h] = _mm512_fmadd_ps(v[h], wk[ky][kx], a[h]);
                                    }
                                }
                            }
                        }
                    }
                }
                for (j, a) in acc.iter().enumerate() {
                    let o = (z * N + y0 + j) * N;
                    // SAFETY: output row (z, y0 + j) is 32 values inside out.
                    unsafe {
                        _mm512_storeu_ps(op.add(o), a[0]);
                        _mm512_storeu_ps(op.add(o + 16), a[1]);
                    }
                }
            }
        }
    }

    /// `dx[ci][q] = sum over taps k of w[ci][k] dout[q + 1 - k]` (per axis).
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the module's shape.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn input_gradient(dx: &mut [f32], dout: &[f32], w: &[f32]) {
        let (dp, xp) = (dout.as_ptr(), dx.as_mut_ptr());
        for z in 0..N {
            for y in 0..N {
                let mut acc = [[_mm512_setzero_ps(); 2]; CIN];
                for kz in 0..3 {
                    let dz = (z + 1).wrapping_sub(kz);
                    if dz >= N {
                        continue;
                    }
                    let plane = dp.wrapping_add(dz * N * N);
                    for ky in 0..3 {
                        // SAFETY: a row of the plane (inside dout) or of ZEROS.
                        let s = unsafe { shifted(row(plane, (y + 1) as isize - ky as isize)) };
                        // Tap kx reads dout[x + 1 - kx]: s[2 - kx].
                        for (ci, a) in acc.iter_mut().enumerate() {
                            for kx in 0..3 {
                                let wv = _mm512_set1_ps(w[ci * 27 + kz * 9 + ky * 3 + kx]);
                                for h in 0..2 {
                                    a[h] = _mm512_fmadd_ps(s[2 - kx][h], wv, a[h]);
                                }
                            }
                        }
                    }
                }
                for (ci, a) in acc.iter().enumerate() {
                    let o = ((ci * N + z) * N + y) * N;
                    // SAFETY: row (ci, z, y) is 32 values inside dx.
                    unsafe {
                        _mm512_storeu_ps(xp.add(o), a[0]);
                        _mm512_storeu_ps(xp.add(o + 16), a[1]);
                    }
                }
            }
        }
    }

    /// `acc[ky][kx] += sum over the rows r of a plane pair of x[r][. + kx - 1] dout[r + 1 - ky]`.
    ///
    /// # Safety
    /// AVX-512F must be present; `xplane` and `dplane` must point at `N x N` readable values.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn plane_products(
        mut acc: [[__m512; 3]; 3],
        xplane: *const f32,
        dplane: *const f32,
    ) -> [[__m512; 3]; 3] {
        for r in 0..N {
            // SAFETY: the caller's; rows outside the plane read ZEROS.
            unsafe {
                let s = shifted(xplane.add(r * N));
                for (ky, a) in acc.iter_mut().enumerate() {
                    let d = row(dplane, (r + 1) as isize - ky as isize);
                    let (lo, hi) = (_mm512_loadu_ps(d), _mm512_loadu_ps(d.add(16)));
                    for kx in 0..3 {
                        a[kx] = _mm512_fmadd_ps(s[kx][0], lo, a[kx]);
                        a[kx] = _mm512_fmadd_ps(s[kx][1], hi, a[kx]);
                    }
                }
            }
        }
        acc
    }

    /// `dw[ci][kz][ky][kx] += sum over voxels of dout[p] x[ci][p + k - 1]`.
    ///
    /// # Safety
    /// AVX-512F must be present; the slices must have the module's shape.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn weight_gradient(dw: &mut [f32], x: &[f32], dout: &[f32]) {
        let (xp, dp) = (x.as_ptr(), dout.as_ptr());
        for ci in 0..CIN {
            for kz in 0..3 {
                let mut acc = [[_mm512_setzero_ps(); 3]; 3];
                for z in 0..N {
                    let iz = (z + kz).wrapping_sub(1);
                    if iz >= N {
                        continue;
                    }
                    // SAFETY: planes (ci, iz) of x and z of dout are N x N values.
                    acc = unsafe {
                        plane_products(acc, xp.add((ci * N + iz) * N * N), dp.add(z * N * N))
                    };
                }
                for (ky, a) in acc.iter().enumerate() {
                    for (kx, &v) in a.iter().enumerate() {
                        dw[ci * 27 + kz * 9 + ky * 3 + kx] += _mm512_reduce_add_ps(v);
                    }
                }
            }
        }
    }
}
