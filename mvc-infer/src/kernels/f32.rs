//! The f32 layer kernel: bias, the runs' dot products, and the activation, for every output
//! channel of one position. BatchNorm is folded into the weights at export.
//!
//! Final layers (the occupancy conv, the pose heads) write their pre-activation; the entry
//! points apply the output function ([`output`]) after an observer has seen it, so the f32
//! and int8 paths expose the same quantity per layer.

use super::dot::block_f32;
use super::{BLOCK_F32, ROWS, Runs};
use crate::arch::{Activation, LEAKY_SLOPE};
use crate::model::Tensor;

/// One f32 layer's weights and activation.
#[derive(Clone, Copy, Debug)]
pub struct F32Layer<'a> {
    /// `[rows, reduction]` f32 weights.
    pub weight: Tensor<'a>,
    /// `[rows]` f32 biases.
    pub bias: Tensor<'a>,
    /// The activation (not applied on final layers).
    pub activation: Activation,
    /// Whether the layer is final (writes its pre-activation).
    pub final_layer: bool,
}

/// Applies a hidden layer's activation.
#[inline(always)]
pub fn hidden(activation: Activation, x: f32) -> f32 {
    match activation {
        Activation::Relu => x.max(0.0),
        Activation::LeakyRelu => {
            if x > 0.0 {
                x
            } else {
                x * LEAKY_SLOPE
            }
        }
        _ => x,
    }
}

/// The output function of a final layer: `(tanh + 1) / 2`, sigmoid, tanh or identity.
#[inline]
pub fn output(activation: Activation, x: f32) -> f32 {
    match activation {
        Activation::Occupancy => (crate::math::tanhf(x) + 1.0) * 0.5,
        Activation::Sigmoid => crate::math::sigmoidf(x),
        Activation::Tanh => crate::math::tanhf(x),
        _ => hidden(activation, x),
    }
}

impl F32Layer<'_> {
    /// Computes every output channel of `n` positions (at most [`BLOCK_F32`]) whose runs are
    /// `runs` shifted by `p * stride` for position `p`, writing position `p`'s channels at
    /// `out[(o0 + p * ostride) * cp..][..cp]` (padding channels set to 0).
    #[allow(clippy::too_many_arguments)]
    pub fn positions(
        &self,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        n: usize,
        out: &mut [f32],
        o0: usize,
        ostride: usize,
        cp: usize,
    ) {
        if n == BLOCK_F32 {
            self.block::<BLOCK_F32>(planes, runs, stride, out, o0, ostride, cp);
        } else {
            for p in 0..n.min(BLOCK_F32) {
                let shifted = runs.shifted(p * stride);
                self.block::<1>(planes, &shifted, 0, out, o0 + p * ostride, 0, cp);
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn block<const P: usize>(
        &self,
        planes: &[&[f32]; 3],
        runs: &Runs,
        stride: usize,
        out: &mut [f32],
        o0: usize,
        ostride: usize,
        cp: usize,
    ) {
        let rows = self.weight.rows;
        let runs = runs.as_slice();
        let mut r = 0;
        while r < rows {
            let c = (rows - r).min(ROWS);
            let mut d = [[0.0f32; ROWS]; P];
            if c == ROWS {
                d = block_f32::<P, ROWS>(
                    planes,
                    runs,
                    stride,
                    [0, 1].map(|k| self.weight.row(r + k)),
                );
            } else {
                let one = block_f32::<P, 1>(planes, runs, stride, [self.weight.row(r)]);
                for (dp, o) in d.iter_mut().zip(one.iter()) {
                    dp[0] = o[0];
                }
            }
            for (p, dp) in d.iter().enumerate() {
                let at = (o0 + p * ostride) * cp;
                let Some(o) = out.get_mut(at..at + cp) else {
                    continue;
                };
                for (k, &v) in dp.iter().enumerate().take(c) {
                    if let Some(o) = o.get_mut(r + k) {
                        let s = self.bias.f32_at(r + k) + v;
                        *o = if self.final_layer {
                            s
                        } else {
                            hidden(self.activation, s)
                        };
                    }
                }
            }
            r += c;
        }
        for p in 0..P {
            let at = (o0 + p * ostride) * cp;
            if let Some(o) = out.get_mut(at..at + cp) {
                o.iter_mut().skip(rows).for_each(|v| *v = 0.0);
            }
        }
    }
}
