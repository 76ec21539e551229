//! Neural-network layers as explicit forward/backward pairs (llm.c style, no dynamic graph),
//! on `f32` slices in PyTorch layouts, every matrix product through faer ([`gemm`]).
//!
//! Conventions shared by every layer:
//! - activations are C-order `(batch, channels, [depth,] height, width)`; 3-D `(D, H, W)` is
//!   the grid's `[z][y][x]` ([`mvc_infer::grid`]); weights are PyTorch's: conv
//!   `(cout, cin, k, k[, k])`, transposed conv `(cin, cout, 4, 4, 4)`, linear `(out, in)`.
//! - a backward **overwrites** the gradient with respect to its input and **accumulates**
//!   (`+=`) into parameter gradients, so a caller zeroes parameter gradients once per step.
//! - convolutions work on one image (the networks split the batch over threads); linear,
//!   batch norm and softmax take the whole batch.
//! - shape mismatches are programming errors and panic (the networks check their inputs and
//!   return errors before calling layers).
//!
//! Every backward is checked against central finite differences of an `f64` reference in
//! `mvc-ref/tests/layers.rs`.

pub mod activation;
pub mod avx2;
pub mod avx512;
pub mod batchnorm;
pub mod conv;
pub mod conv2d_direct;
pub mod conv_direct;
pub mod conv_transpose;
pub mod conv_transpose_direct;
pub mod gemm;
pub mod im2col;
pub mod isa;
pub mod linear;
pub mod maxpool;
pub mod softmax;

pub use activation::{activation_backward, activation_forward};
pub use batchnorm::{
    BN_EPS, BN_MOMENTUM, BnSaved, BnShape, Mode, batchnorm_activation_backward,
    batchnorm_activation_forward, batchnorm_backward, batchnorm_forward,
};
pub use conv::{ConvShape, conv_backward, conv_forward};
pub use conv_transpose::{
    ConvTransposeShape, conv_transpose_backward, conv_transpose_backward_images,
    conv_transpose_forward, conv_transpose_forward_images,
};
pub use linear::{LinearShape, linear_backward, linear_forward};
pub use maxpool::{maxpool2_backward, maxpool2_forward};
pub use softmax::{softmax_backward, softmax_forward};

/// What the layers' unit tests share.
#[cfg(test)]
pub(crate) mod testing {
    /// Value `i` of the fixed test pattern `k`, in [-1, 1).
    pub fn pattern(i: usize, k: usize) -> f32 {
        (((i * 7919 + k * 104_729) % 1000) as f32) / 500.0 - 1.0
    }

    /// Asserts that `got` is within `1e-5` of `want`'s largest magnitude everywhere (f32
    /// rounding of sums in another order), naming `what` and the worst difference if not.
    pub fn assert_close(got: &[f32], want: &[f32], what: &str) {
        let scale = want.iter().fold(0f32, |m, v| m.max(v.abs()));
        let worst = got
            .iter()
            .zip(want)
            .fold(0f32, |m, (g, w)| m.max((g - w).abs()));
        assert!(
            worst <= 1e-5 * scale,
            "{what}: worst {worst} of scale {scale}"
        );
    }
}

/// The sum of `values` in `f64`, eight lanes at a time (vectorises; a fixed order): the bias
/// gradients' sums over positions, which one serial `f32` chain made latency-bound (2.5 ms of
/// a step's 8 images at 32^3, `perf record`).
pub(crate) fn sum(values: &[f32]) -> f32 {
    batchnorm::sum2(values, values, |a, _| f64::from(a)) as f32
}

/// Reusable work buffers for the im2col-based layers (one per thread), so that a training step
/// allocates nothing once warmed up.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl Scratch {
    /// Empty buffers (they grow on first use).
    pub fn new() -> Scratch {
        Scratch::default()
    }

    /// Two disjoint buffers of at least `a` and `b` values (contents unspecified).
    pub(crate) fn two(&mut self, a: usize, b: usize) -> (&mut [f32], &mut [f32]) {
        if self.a.len() < a {
            self.a.resize(a, 0.0);
        }
        if self.b.len() < b {
            self.b.resize(b, 0.0);
        }
        (&mut self.a[..a], &mut self.b[..b])
    }

    /// Three disjoint buffers of at least `a`, `b` and `c` values (contents unspecified).
    pub(crate) fn three(
        &mut self,
        a: usize,
        b: usize,
        c: usize,
    ) -> (&mut [f32], &mut [f32], &mut [f32]) {
        for (v, n) in [(&mut self.a, a), (&mut self.b, b), (&mut self.c, c)] {
            if v.len() < n {
                v.resize(n, 0.0);
            }
        }
        (&mut self.a[..a], &mut self.b[..b], &mut self.c[..c])
    }
}
