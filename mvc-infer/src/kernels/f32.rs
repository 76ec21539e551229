//! The f32 layer kernel: bias, the runs' dot products, and the activation, for every output
//! channel of one position. BatchNorm is folded into the weights at export.
//!
//! Final layers (the occupancy conv, the pose heads) write their pre-activation; the entry
//! points apply the output function ([`output`]) after an observer has seen it, so the f32
//! and int8 paths expose the same quantity per layer.

use super::Run;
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
    /// Computes every output channel of one position into `out` (padding channels set to 0).
    pub fn position(&self, planes: &[&[f32]; 3], runs: &[Run], out: &mut [f32]) {
        let rows = self.weight.rows;
        let mut r = 0;
        while r < rows {
            let n = (rows - r).min(4);
            let mut acc = [0.0f32; 4];
            for (k, a) in acc.iter_mut().enumerate().take(n) {
                *a = self.bias.f32_at(r + k);
            }
            for run in runs {
                let a = planes
                    .get(run.plane)
                    .and_then(|p| p.get(run.input..run.input + run.len))
                    .unwrap_or(&[]);
                let w = |k: usize| {
                    let row = self.weight.row((r + k).min(rows - 1));
                    row.get(4 * run.weight..).unwrap_or(&[])
                };
                if n == 4 {
                    let d = dot4_f32(a, [w(0), w(1), w(2), w(3)]);
                    for k in 0..4 {
                        acc[k] += d[k];
                    }
                } else {
                    for (k, s) in acc.iter_mut().enumerate().take(n) {
                        *s += dot_f32(a, w(k));
                    }
                }
            }
            for (k, &s) in acc.iter().enumerate().take(n) {
                if let Some(o) = out.get_mut(r + k) {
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
