//! The adversarial pose prior's discriminator (SPEC section 5): an MLP on unit quaternions,
//! 4 -> 10 -> 10 -> 1, LeakyReLU(0.2) between layers, giving a logit (the probability that a
//! rotation is a "real" one from the prior is its sigmoid). Initialised like the networks
//! (weights N(0, 0.02), biases 0), parameters in one flat buffer.

use anyhow::{Result, ensure};
use mvc_infer::arch::{Activation, Layer, Op};

use super::table::{LayerSlots, Table};
use super::weights::Weights;
use crate::nn::{
    LinearShape, activation_backward, activation_forward, linear_backward, linear_forward,
};

/// Widths of the layers, input first.
pub const WIDTHS: [usize; 4] = [4, 10, 10, 1];

/// The discriminator and what its last forward saved.
#[derive(Clone, Debug)]
pub struct Discriminator {
    weights: Weights,
    slots: Vec<LayerSlots>,
    /// `(n, 4)`: the last input.
    input: Vec<f32>,
    /// Each layer's output after its activation, `(n, width)`.
    acts: Vec<Vec<f32>>,
    batch: usize,
}

fn layer(i: usize) -> Layer {
    let act = if i + 1 < WIDTHS.len() - 1 {
        Activation::LeakyRelu
    } else {
        Activation::Identity
    };
    Layer::new(
        Op::Dense {
            inputs: WIDTHS[i],
            outputs: WIDTHS[i + 1],
        },
        false,
        act,
    )
}

impl Discriminator {
    /// A discriminator initialised from `seed`.
    pub fn new(seed: u64) -> Discriminator {
        let mut table = Table::default();
        let slots = (0..WIDTHS.len() - 1)
            .map(|i| table.add_head(&format!("layers.{i}"), &layer(i)))
            .collect();
        let (params, stats) = table.init(seed);
        Discriminator {
            weights: Weights::new(table.tensors, params, stats),
            slots,
            input: Vec::new(),
            acts: Vec::new(),
            batch: 0,
        }
    }

    /// The flat buffers.
    pub fn weights(&self) -> &Weights {
        &self.weights
    }

    /// The flat buffers, writable.
    pub fn weights_mut(&mut self) -> &mut Weights {
        &mut self.weights
    }

    /// The logits of `n` quaternions (`(n, 4)`, row-major), saving what backward needs.
    ///
    /// # Errors
    /// If the input is not a whole number of quaternions.
    pub fn forward(&mut self, quaternions: &[f32]) -> Result<&[f32]> {
        ensure!(
            quaternions.len().is_multiple_of(4),
            "discriminator: {} values are not whole quaternions",
            quaternions.len()
        );
        let n = quaternions.len() / 4;
        self.batch = n;
        self.input.clear();
        self.input.extend_from_slice(quaternions);
        self.acts.resize(WIDTHS.len() - 1, Vec::new());
        let params = self.weights.params();
        for i in 0..WIDTHS.len() - 1 {
            let shape = LinearShape {
                batch: n,
                inputs: WIDTHS[i],
                outputs: WIDTHS[i + 1],
            };
            let mut out = std::mem::take(&mut self.acts[i]);
            out.resize(n * WIDTHS[i + 1], 0.0);
            let x = if i == 0 {
                &self.input
            } else {
                &self.acts[i - 1]
            };
            let s = &self.slots[i];
            linear_forward(
                &mut out,
                x,
                &params[s.weight.clone()],
                &params[s.bias.clone()],
                shape,
            );
            activation_forward(layer(i).activation, &mut out);
            self.acts[i] = out;
        }
        Ok(&self.acts[WIDTHS.len() - 2])
    }

    /// Backpropagates `d_logits` (`(n,)`) of the last forward: **adds** the parameter
    /// gradients and returns the gradient with respect to the input quaternions (`(n, 4)`).
    ///
    /// # Errors
    /// If `d_logits` does not match the last forward's batch.
    pub fn backward(&mut self, d_logits: &[f32]) -> Result<Vec<f32>> {
        let n = self.batch;
        ensure!(
            d_logits.len() == n && self.acts.len() == WIDTHS.len() - 1,
            "discriminator: backward of {} values after a forward of {n}",
            d_logits.len()
        );
        let mut d = d_logits.to_vec();
        let (params, grads, _) = self.weights.parts();
        for i in (0..WIDTHS.len() - 1).rev() {
            activation_backward(layer(i).activation, &mut d, &self.acts[i]);
            let shape = LinearShape {
                batch: n,
                inputs: WIDTHS[i],
                outputs: WIDTHS[i + 1],
            };
            let x = if i == 0 {
                &self.input
            } else {
                &self.acts[i - 1]
            };
            let s = &self.slots[i];
            let mut d_in = vec![0.0; n * WIDTHS[i]];
            let (lo, hi) = grads.split_at_mut(s.bias.start);
            linear_backward(
                Some(&mut d_in),
                &mut lo[s.weight.clone()],
                &mut hi[..s.bias.len()],
                &d,
                x,
                &params[s.weight.clone()],
                shape,
            );
            d = d_in;
        }
        Ok(d)
    }
}

/// `log(1 + exp(x))`, without overflow.
pub fn softplus(x: f32) -> f32 {
    if x > 0.0 {
        x + (-x).exp().ln_1p()
    } else {
        x.exp().ln_1p()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_gradient_matches_finite_differences() {
        let mut d = Discriminator::new(5);
        // Larger weights than the init so the function is not nearly flat.
        d.weights_mut()
            .params_mut()
            .iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v += ((i * 7919) % 13) as f32 / 13.0 - 0.5);
        let q = [0.3f32, -0.5, 0.7, 0.1, -0.2, 0.9, 0.1, -0.4];
        let f = |d: &mut Discriminator, q: &[f32]| -> f32 {
            d.forward(q).unwrap().iter().map(|z| softplus(-z)).sum()
        };
        let logits = d.forward(&q).unwrap().to_vec();
        let dl: Vec<f32> = logits
            .iter()
            .map(|&z| 1.0 / (1.0 + (-z).exp()) - 1.0)
            .collect();
        let dq = d.backward(&dl).unwrap();
        for i in 0..q.len() {
            let h = 1e-3;
            let (mut a, mut b) = (q, q);
            a[i] += h;
            b[i] -= h;
            let fd = (f(&mut d, &a) - f(&mut d, &b)) / (2.0 * h);
            assert!(
                (fd - dq[i]).abs() < 2e-3 * (1.0 + fd.abs()),
                "{i}: {fd} vs {}",
                dq[i]
            );
        }
        assert!(softplus(100.0).is_finite() && (softplus(0.0) - 2f32.ln()).abs() < 1e-6);
    }
}
