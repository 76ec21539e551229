//! The shape and pose networks of SPEC section 4, built from [`mvc_infer::arch::NetConfig`]
//! (the single source of truth for their layers), on the layers of [`crate::nn`].
//!
//! ```no_run
//! use mvc_infer::arch::NetConfig;
//! use mvc_train::nets::{PoseGrad, PoseNet, ShapeNet};
//! use mvc_train::nn::Mode;
//! use mvc_train::optim::Adam;
//! # fn main() -> anyhow::Result<()> {
//! let cfg = NetConfig::PAPER;
//! let mut shape = ShapeNet::new(&cfg, 1)?;
//! let mut adam = Adam::new(shape.weights().len());
//! let images = vec![0.5f32; 8 * 3 * 64 * 64]; // (8, 3, 64, 64) in [0, 1]
//! let occupancy = shape.forward(&images, 8, Mode::Train)?; // (8, 32^3) in [0, 1]
//! let d_occupancy = vec![0.0f32; occupancy.len()]; // from the consistency loss
//! shape.weights_mut().zero_grad();
//! shape.backward(&d_occupancy)?;
//! let (params, grads) = shape.weights_mut().params_and_grads();
//! adam.step(params, grads)?;
//!
//! let mut pose = PoseNet::new(&cfg, 2)?;
//! let out = pose.forward(&images, 8, Mode::Train)?; // azimuth, elevation, probabilities: (8, K)
//! let zeros = vec![0.0f32; out.azimuth.len()];
//! pose.backward(PoseGrad { azimuth: &zeros, elevation: &zeros, probabilities: &zeros, translation: None })?;
//! # Ok(())
//! # }
//! ```
//!
//! Each network holds its trainable parameters in one contiguous `Vec<f32>` carved by a size
//! table, the gradients in a second of the same layout, the BatchNorm running statistics in a
//! third ([`Weights`]); [`Weights::tensors`] names every tensor PyTorch-style
//! (`encoder.0.conv.weight`, `encoder.0.bn.running_mean`, `decoder.1.deconv.weight`,
//! `azimuth.bias`, ...), and `layers()` gives each arch layer's weight, bias and BatchNorm
//! tensors in arch order, for exporters.
//!
//! A forward saves what its backward needs; a backward adds into the gradients (call
//! [`Weights::zero_grad`] once per step), so several forwards and backwards may accumulate
//! only if each backward directly follows its own forward.
//!
//! Determinism and threads: the batch is split into [`SHARDS`] fixed shards (see
//! `stack.rs`), so the same seed and inputs give bit-identical outputs and gradients whatever
//! the rayon thread count. Both networks are `Send` and `Sync`.

mod discriminator;
mod pose;
mod shape;
mod stack;
mod table;
mod weights;

pub use discriminator::{Discriminator, softplus};
pub use pose::{PoseGrad, PoseNet, PoseOutput, head_name};
pub use shape::ShapeNet;
pub use stack::{LayerTime, SHARDS, process_cpu_seconds};
pub use table::{Buffer, TensorSpec};
pub use weights::{BnParams, LayerParams, Weights};

use anyhow::{Result, ensure};
use mvc_infer::arch::{Layer, NetConfig, Op};

use crate::nn::Mode;

/// Checks a batch of images for a network of `config`.
fn check_images(images: &[f32], batch: usize, config: &NetConfig, mode: Mode) -> Result<()> {
    let per = 3 * config.image_size * config.image_size;
    ensure!(batch > 0, "network input: empty batch");
    ensure!(
        images.len() == batch * per,
        "network input: {} values are not {batch} images of 3 x {s} x {s}",
        images.len(),
        s = config.image_size
    );
    ensure!(
        mode == Mode::Eval || batch >= 2,
        "network input: training needs a batch of 2 or more images (batch statistics)"
    );
    if let Some(i) = images.iter().position(|v| !v.is_finite()) {
        anyhow::bail!("network input: value {i} (image {}) is not finite", i / per);
    }
    Ok(())
}

/// Tensor-name prefixes of `layers`: `encoder.N` for the first `encoder_len`, `decoder.N`
/// after, N counting the layers with parameters; `""` for a max pool.
fn layer_names(layers: &[Layer], encoder_len: usize) -> Vec<String> {
    let (mut enc, mut dec) = (0, 0);
    layers
        .iter()
        .enumerate()
        .map(|(i, l)| {
            if matches!(l.op, Op::MaxPool2d { .. }) {
                return String::new();
            }
            let (section, n) = if i < encoder_len {
                ("encoder", &mut enc)
            } else {
                ("decoder", &mut dec)
            };
            *n += 1;
            format!("{section}.{}", *n - 1)
        })
        .collect()
}

#[cfg(test)]
mod tests;
