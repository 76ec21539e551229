//! The shape network `f_s` (SPEC section 4): 64x64 RGB to a 32^3 occupancy grid, built by
//! walking [`NetConfig::shape_layers`].

use anyhow::{Result, ensure};
use mvc_infer::arch::{Layer, NetConfig};

use super::stack::{LayerTime, Stack};
use super::table::Table;
use super::weights::{LayerParams, Weights};
use super::{check_images, layer_names};
use crate::nn::Mode;

/// The shape network: encoder, decoder, `(tanh + 1) / 2`; parameters in one flat buffer.
#[derive(Clone, Debug)]
pub struct ShapeNet {
    config: NetConfig,
    layers: Vec<Layer>,
    names: Vec<String>,
    weights: Weights,
    stack: Stack,
}

impl ShapeNet {
    /// A network of `config`'s sizes, initialised from `seed` (SPEC section 4).
    ///
    /// # Errors
    /// If the configuration is invalid ([`NetConfig::is_valid`]).
    pub fn new(config: &NetConfig, seed: u64) -> Result<ShapeNet> {
        ensure!(
            config.is_valid(),
            "invalid network configuration {config:?}"
        );
        let layers: Vec<Layer> = config.shape_layers().iter().copied().collect();
        let names = layer_names(&layers, config.pose_layers().len());
        let mut table = Table::default();
        let stack = Stack::new(&layers, &mut table, |i| names[i].clone());
        let (params, stats) = table.init(seed);
        Ok(ShapeNet {
            config: *config,
            layers,
            names,
            weights: Weights::new(table.tensors, params, stats),
            stack,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// Occupancy values per image, `G^3` (32768).
    pub fn output_len(&self) -> usize {
        self.config.grid_size().pow(3)
    }

    /// Runs the network on `images` (`(batch, 3, S, S)` in `[0, 1]`, `S` the config's image
    /// size), returning the occupancy `(batch, G^3)` in `[0, 1]`, each grid in the layout of
    /// [`mvc_infer::grid`]. Saves what [`ShapeNet::backward`] needs; in [`Mode::Train`]
    /// updates the BatchNorm running statistics.
    ///
    /// # Errors
    /// If `images` is not `batch` images of the config's size, holds a non-finite value, or
    /// `batch` is 0, or below 2 in training (BatchNorm after a dense layer needs two values).
    pub fn forward(&mut self, images: &[f32], batch: usize, mode: Mode) -> Result<&[f32]> {
        check_images(images, batch, &self.config, mode)?;
        let (params, _, stats) = self.weights.parts();
        Ok(self.stack.forward(images, batch, mode, params, stats))
    }

    /// The last forward's occupancy, `(batch, G^3)` (empty before any forward).
    pub fn occupancy(&self) -> &[f32] {
        self.stack.output()
    }

    /// Backpropagates `d_occupancy` (`(batch, G^3)`: d loss / d occupancy for the last
    /// forward's batch), **adding** the parameter gradients into [`Weights::grads`].
    ///
    /// # Errors
    /// If no forward ran or `d_occupancy` does not have the last forward's length.
    pub fn backward(&mut self, d_occupancy: &[f32]) -> Result<()> {
        let Some((batch, _)) = self.stack.last_forward() else {
            anyhow::bail!("shape network: backward before any forward");
        };
        ensure!(
            d_occupancy.len() == batch * self.output_len(),
            "shape network: d_occupancy has {} values, the last forward produced {batch} x {}",
            d_occupancy.len(),
            self.output_len()
        );
        let (params, grads, _) = self.weights.parts();
        self.stack.backward(d_occupancy, params, grads);
        Ok(())
    }

    /// The flat buffers and named tensors.
    pub fn weights(&self) -> &Weights {
        &self.weights
    }

    /// The flat buffers, writable.
    pub fn weights_mut(&mut self) -> &mut Weights {
        &mut self.weights
    }

    /// Wall-clock time of every layer of [`NetConfig::shape_layers`] in the last forward and backward, in arch order.
    pub fn layer_times(&self) -> Vec<LayerTime> {
        self.stack.layer_times()
    }

    /// Every layer of [`NetConfig::shape_layers`] with its tensors, in that order.
    pub fn layers(&self) -> Vec<LayerParams<'_>> {
        (0..self.layers.len())
            .map(|i| {
                self.weights
                    .layer(self.layers[i], &self.names[i], self.stack.slots(i))
            })
            .collect()
    }
}
