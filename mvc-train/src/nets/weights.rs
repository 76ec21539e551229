//! A network's flat buffers and their named views: the trainable parameters, their gradients
//! (same layout) and the BatchNorm running statistics, carved by the size table
//! ([`TensorSpec`]). Checkpoints save the two value buffers as they are; safetensors export
//! walks [`Weights::tensors`]; the quantized exporter walks [`LayerParams`] in arch order.

use anyhow::{Result, ensure};
use mvc_infer::arch::Layer;

use super::table::{Buffer, LayerSlots, TensorSpec};
use crate::nn::BN_EPS;

/// The flat buffers of one network.
#[derive(Clone, Debug, PartialEq)]
pub struct Weights {
    tensors: Vec<TensorSpec>,
    /// `(parameters,)`: all trainable tensors, in table order.
    params: Vec<f32>,
    /// `(parameters,)`: their gradients.
    grads: Vec<f32>,
    /// `(statistics,)`: BatchNorm running means and variances, in table order.
    stats: Vec<f32>,
}

impl Weights {
    pub(crate) fn new(tensors: Vec<TensorSpec>, params: Vec<f32>, stats: Vec<f32>) -> Weights {
        let grads = vec![0.0; params.len()];
        Weights {
            tensors,
            params,
            grads,
            stats,
        }
    }

    /// Every tensor, in storage order (parameters and statistics interleaved as the layers
    /// define them; each says which buffer it is in).
    pub fn tensors(&self) -> &[TensorSpec] {
        &self.tensors
    }

    /// The trainable parameters.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// The trainable parameters, writable (length fixed).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The accumulated gradients (same layout as [`Weights::params`]).
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    /// The gradients, writable (e.g. to scale them).
    pub fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }

    /// Parameters (writable) and gradients together, for an optimiser step.
    pub fn params_and_grads(&mut self) -> (&mut [f32], &[f32]) {
        (&mut self.params, &self.grads)
    }

    /// The BatchNorm running statistics.
    pub fn stats(&self) -> &[f32] {
        &self.stats
    }

    /// The running statistics, writable.
    pub fn stats_mut(&mut self) -> &mut [f32] {
        &mut self.stats
    }

    /// Sets every gradient to 0.
    pub fn zero_grad(&mut self) {
        self.grads.fill(0.0);
    }

    /// Number of trainable parameters.
    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// Whether the network has no parameters.
    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// The values of the tensor named `name` (from whichever buffer holds it).
    pub fn tensor(&self, name: &str) -> Option<&[f32]> {
        let t = self.tensors.iter().find(|t| t.name == name)?;
        Some(match t.buffer {
            Buffer::Params => &self.params[t.range.clone()],
            Buffer::Stats => &self.stats[t.range.clone()],
        })
    }

    /// The gradient of the trainable tensor named `name`.
    pub fn grad(&self, name: &str) -> Option<&[f32]> {
        let t = self
            .tensors
            .iter()
            .find(|t| t.name == name && t.buffer == Buffer::Params)?;
        Some(&self.grads[t.range.clone()])
    }

    /// Every tensor with its values, in storage order: what a safetensors file holds.
    pub fn named(&self) -> Vec<(&TensorSpec, &[f32])> {
        self.tensors
            .iter()
            .map(|t| {
                let v = match t.buffer {
                    Buffer::Params => &self.params[t.range.clone()],
                    Buffer::Stats => &self.stats[t.range.clone()],
                };
                (t, v)
            })
            .collect()
    }

    /// Replaces parameters and running statistics (e.g. from a checkpoint).
    ///
    /// # Errors
    /// If a length differs from this network's (a checkpoint of another configuration).
    pub fn load(&mut self, params: &[f32], stats: &[f32]) -> Result<()> {
        ensure!(
            params.len() == self.params.len() && stats.len() == self.stats.len(),
            "weights of {} parameters and {} statistics do not fit a network of {} and {}",
            params.len(),
            stats.len(),
            self.params.len(),
            self.stats.len()
        );
        self.params.copy_from_slice(params);
        self.stats.copy_from_slice(stats);
        Ok(())
    }

    /// Parameters, gradients and statistics, borrowed together.
    pub(crate) fn parts(&mut self) -> (&[f32], &mut [f32], &mut [f32]) {
        (&self.params, &mut self.grads, &mut self.stats)
    }

    pub(crate) fn layer<'a>(&'a self, layer: Layer, name: &str, s: &LayerSlots) -> LayerParams<'a> {
        LayerParams {
            layer,
            name: name.to_string(),
            weight: &self.params[s.weight.clone()],
            bias: &self.params[s.bias.clone()],
            batch_norm: s.bn.as_ref().map(|bn| BnParams {
                gamma: &self.params[bn.gamma.clone()],
                beta: &self.params[bn.beta.clone()],
                running_mean: &self.stats[bn.mean.clone()],
                running_var: &self.stats[bn.var.clone()],
                eps: BN_EPS,
            }),
        }
    }
}

/// One arch layer's tensors, for exporters (empty slices for a layer without parameters).
#[derive(Clone, Debug, PartialEq)]
pub struct LayerParams<'a> {
    /// The layer (from [`mvc_infer::arch`]).
    pub layer: Layer,
    /// The tensors' name prefix, e.g. `encoder.0` (`""` for a max pool).
    pub name: String,
    /// The weight, PyTorch layout (see [`crate::nn`]).
    pub weight: &'a [f32],
    /// The bias, `(out_channels,)`.
    pub bias: &'a [f32],
    /// The BatchNorm after the operation, if any.
    pub batch_norm: Option<BnParams<'a>>,
}

/// One BatchNorm's tensors, each `(channels,)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BnParams<'a> {
    /// Scale.
    pub gamma: &'a [f32],
    /// Shift.
    pub beta: &'a [f32],
    /// Running mean.
    pub running_mean: &'a [f32],
    /// Running (unbiased) variance.
    pub running_var: &'a [f32],
    /// Added to the variance: [`BN_EPS`].
    pub eps: f32,
}
