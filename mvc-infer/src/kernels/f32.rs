//! The f32 layer kernel: bias, the runs' dot products, and the activation, for every output
//! channel of one position. BatchNorm is folded into the weights at export.
//!
//! Final layers (the occupancy conv, the pose heads) write their pre-activation; the entry
//! points apply the output function ([`output`]) after an observer has seen it, so the f32
//! and int8 paths expose the same quantity per layer.

use super::dot::{dot_f32, dot4_f32};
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
    /// Computes every output channel of one position from its patch (the reduction's input
    /// values, against weight columns `offset..offset + patch.len()`) into `out` (padding
    /// channels set to 0).
    pub fn position(&self, patch: &[f32], offset: usize, out: &mut [f32]) {
        let rows = self.weight.rows;
        let w = |r: usize| {
            let row = self.weight.row(r.min(rows.saturating_sub(1)));
            row.get(4 * offset..).unwrap_or(&[])
        };
        let mut r = 0;
        while r < rows {
            let n = (rows - r).min(4);
            let d = if n == 4 {
                dot4_f32(patch, [w(r), w(r + 1), w(r + 2), w(r + 3)])
            } else {
                let mut d = [0.0f32; 4];
                for (k, v) in d.iter_mut().enumerate().take(n) {
                    *v = dot_f32(patch, w(r + k));
                }
                d
            };
            for (k, &s) in d.iter().enumerate().take(n) {
                if let Some(o) = out.get_mut(r + k) {
                    let s = self.bias.f32_at(r + k) + s;
                    *o = if self.final_layer {
                        s
                    } else {
                        hidden(self.activation, s)
                    };
                }
            }
            r += n;
        }
        for o in out.iter_mut().skip(rows) {
            *o = 0.0;
        }
    }
}
