//! Adam (Kingma and Ba), exactly as PyTorch's `torch.optim.Adam` without weight decay or
//! amsgrad, over a network's flat parameter buffer:
//!
//! ```text
//! m = beta1 m + (1 - beta1) g        v = beta2 v + (1 - beta2) g^2
//! p -= lr / (1 - beta1^t) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps)
//! ```
//! Defaults are SPEC section 4's: lr 1e-4, beta1 0.9, beta2 0.999, eps 1e-8. The whole state
//! is the public fields (serde-serialisable), so a checkpoint restores it bit for bit. The
//! update is elementwise (split over threads in fixed chunks): deterministic.

use anyhow::{Result, bail, ensure};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Adam's hyperparameters and state for one flat parameter buffer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// Decay of the first-moment estimate.
    pub beta1: f32,
    /// Decay of the second-moment estimate.
    pub beta2: f32,
    /// Added to the denominator.
    pub eps: f32,
    /// Steps taken so far (`t` of the bias corrections).
    pub step: u64,
    /// `(parameters,)`: first-moment estimate.
    pub m: Vec<f32>,
    /// `(parameters,)`: second-moment estimate.
    pub v: Vec<f32>,
}

impl Adam {
    /// SPEC's learning rate.
    pub const LR: f32 = 1e-4;

    /// Adam with SPEC's hyperparameters for `n` parameters, zero state.
    pub fn new(n: usize) -> Adam {
        Adam::with_lr(n, Adam::LR)
    }

    /// Adam with learning rate `lr` (other hyperparameters as SPEC's).
    pub fn with_lr(n: usize, lr: f32) -> Adam {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// One update of `params` with `grads`.
    ///
    /// # Errors
    /// If the lengths differ from the state's, or a gradient is not finite (the state and
    /// the parameters are then left unchanged).
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Result<()> {
        ensure!(
            params.len() == self.m.len()
                && grads.len() == self.m.len()
                && self.v.len() == self.m.len(),
            "adam: {} parameters and {} gradients for a state of {}",
            params.len(),
            grads.len(),
            self.m.len()
        );
        if let Some(i) = grads.iter().position(|g| !g.is_finite()) {
            bail!(
                "adam: gradient {i} is {} (not finite); parameters not updated",
                grads[i]
            );
        }
        self.step += 1;
        let t = self.step as f64;
        let (b1, b2) = (self.beta1, self.beta2);
        let bc1 = 1.0 - f64::from(b1).powf(t);
        let bc2_sqrt = (1.0 - f64::from(b2).powf(t)).sqrt();
        let step_size = (f64::from(self.lr) / bc1) as f32;
        let inv_bc2_sqrt = (1.0 / bc2_sqrt) as f32;
        let eps = self.eps;
        const CHUNK: usize = 1 << 14;
        params
            .par_chunks_mut(CHUNK)
            .zip(grads.par_chunks(CHUNK))
            .zip(
                self.m
                    .par_chunks_mut(CHUNK)
                    .zip(self.v.par_chunks_mut(CHUNK)),
            )
            .for_each(|((p, g), (m, v))| {
                for i in 0..p.len() {
                    m[i] = b1 * m[i] + (1.0 - b1) * g[i];
                    v[i] = b2 * v[i] + (1.0 - b2) * g[i] * g[i];
                    p[i] -= step_size * m[i] / (v[i].sqrt() * inv_bc2_sqrt + eps);
                }
            });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first step moves every parameter by about lr against its gradient's sign
    /// (m / sqrt(v) = g / |g| after bias correction), as PyTorch does.
    #[test]
    fn first_step_is_lr_times_the_sign() {
        let mut adam = Adam::with_lr(3, 0.01);
        let mut p = [1.0, 1.0, 1.0];
        adam.step(&mut p, &[2.0, -0.5, 0.0]).unwrap();
        assert!(
            (p[0] - 0.99).abs() < 1e-6 && (p[1] - 1.01).abs() < 1e-6 && p[2] == 1.0,
            "{p:?}"
        );
        assert_eq!(adam.step, 1);
    }

    #[test]
    fn minimises_a_quadratic_and_refuses_bad_gradients() {
        let mut adam = Adam::with_lr(2, 0.05);
        let mut p = [3.0f32, -2.0];
        for _ in 0..400 {
            let g = [2.0 * p[0], 2.0 * (p[1] - 1.0)];
            adam.step(&mut p, &g).unwrap();
        }
        assert!(p[0].abs() < 0.05 && (p[1] - 1.0).abs() < 0.05, "{p:?}");
        let before = (p, adam.clone());
        assert!(adam.step(&mut p, &[f32::NAN, 0.0]).is_err());
        assert!(adam.step(&mut p, &[0.0]).is_err());
        assert_eq!((p, adam), before);
    }

    #[test]
    fn state_round_trips_through_serde() {
        let mut adam = Adam::new(4);
        adam.step(&mut [0.0; 4], &[1.0, 2.0, 3.0, 4.0]).unwrap();
        let json = serde_json::to_string(&adam).unwrap();
        assert_eq!(serde_json::from_str::<Adam>(&json).unwrap(), adam);
    }
}
