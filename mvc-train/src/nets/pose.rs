//! The pose network `f_p` (SPEC section 4): the encoder of [`NetConfig::pose_layers`], then
//! the heads of [`NetConfig::pose_heads`] on the feature, decoded by [`mvc_infer::pose_head`]
//! (azimuth and elevation of each of the K hypotheses, the translation when predicted; the
//! backward multiplies by the same maps' slopes), and `softmax(logits)` over the hypotheses.

use anyhow::{Result, bail, ensure};
use mvc_infer::arch::{Layer, NetConfig, Op, PoseHead};
use mvc_infer::pose_head;

use super::stack::{LayerTime, Stack};
use super::table::{LayerSlots, Table};
use super::weights::{LayerParams, Weights};
use super::{check_images, layer_names};
use crate::nn::{
    LinearShape, Mode, activation_backward, activation_forward, linear_backward, linear_forward,
    softmax_backward, softmax_forward,
};

/// One head: a dense layer and what its forward saved.
#[derive(Clone, Debug)]
struct Head {
    kind: PoseHead,
    layer: Layer,
    slots: LayerSlots,
    /// `(batch, outputs)`: the activation's output (the logits themselves for `Logits`).
    act: Vec<f32>,
    /// `(batch, outputs)`: the head's final values (angles, probabilities, translation).
    value: Vec<f32>,
}

impl Head {
    fn outputs(&self) -> usize {
        match self.layer.op {
            Op::Dense { outputs, .. } => outputs,
            _ => 0,
        }
    }
}

/// The pose network's outputs for a batch, each row-major `(batch, n)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseOutput<'a> {
    /// `(batch, K)`: azimuth of each hypothesis, radians, in `[2 pi k / K, 2 pi (k + 1) / K]`.
    pub azimuth: &'a [f32],
    /// `(batch, K)`: elevation of each hypothesis, radians.
    pub elevation: &'a [f32],
    /// `(batch, K)`: the hypotheses' logits.
    pub logits: &'a [f32],
    /// `(batch, K)`: the hypotheses' probabilities (softmax of the logits).
    pub probabilities: &'a [f32],
    /// `(batch, 3)`: translation (camera frame), when the config predicts it.
    pub translation: Option<&'a [f32]>,
}

/// Gradients of a loss with respect to a [`PoseOutput`], same shapes. A gradient that does
/// not apply (e.g. no translation loss) may be all zeros; `translation: None` means zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseGrad<'a> {
    /// `(batch, K)`: d loss / d azimuth.
    pub azimuth: &'a [f32],
    /// `(batch, K)`: d loss / d elevation.
    pub elevation: &'a [f32],
    /// `(batch, K)`: d loss / d **probabilities** (the softmax is backpropagated here; for
    /// REINFORCE, `(reward - baseline) / p_chosen` on the chosen hypothesis, 0 elsewhere).
    pub probabilities: &'a [f32],
    /// `(batch, 3)`: d loss / d translation, or `None` for zero.
    pub translation: Option<&'a [f32]>,
}

/// The pose network: encoder and heads; parameters in one flat buffer.
#[derive(Clone, Debug)]
pub struct PoseNet {
    config: NetConfig,
    layers: Vec<Layer>,
    names: Vec<String>,
    weights: Weights,
    stack: Stack,
    heads: Vec<Head>,
    /// `(batch, feature)`: the encoder's output.
    feature: Vec<f32>,
    /// `(batch, feature)`: the feature's gradient, and one head's share of it.
    d_feature: Vec<f32>,
    d_part: Vec<f32>,
    d_z: Vec<f32>,
}

impl PoseNet {
    /// A network of `config`'s sizes, initialised from `seed` (SPEC section 4).
    ///
    /// # Errors
    /// If the configuration is invalid ([`NetConfig::is_valid`]).
    pub fn new(config: &NetConfig, seed: u64) -> Result<PoseNet> {
        ensure!(
            config.is_valid(),
            "invalid network configuration {config:?}"
        );
        let layers: Vec<Layer> = config.pose_layers().iter().copied().collect();
        let names = layer_names(&layers, layers.len());
        let mut table = Table::default();
        let stack = Stack::new(&layers, &mut table, |i| names[i].clone());
        let heads = config
            .pose_heads()
            .iter()
            .map(|&(kind, layer)| Head {
                kind,
                layer,
                slots: table.add_head(head_name(kind), &layer),
                act: Vec::new(),
                value: Vec::new(),
            })
            .collect();
        let (params, stats) = table.init(seed);
        Ok(PoseNet {
            config: *config,
            layers,
            names,
            weights: Weights::new(table.tensors, params, stats),
            stack,
            heads,
            feature: Vec::new(),
            d_feature: Vec::new(),
            d_part: Vec::new(),
            d_z: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &NetConfig {
        &self.config
    }

    /// Runs the network on `images` (`(batch, 3, S, S)` in `[0, 1]`), saving what
    /// [`PoseNet::backward`] needs; in [`Mode::Train`] updates the running statistics.
    ///
    /// # Errors
    /// As [`crate::nets::ShapeNet::forward`].
    pub fn forward(&mut self, images: &[f32], batch: usize, mode: Mode) -> Result<PoseOutput<'_>> {
        check_images(images, batch, &self.config, mode)?;
        let (params, _, stats) = self.weights.parts();
        let feature = self.stack.forward(images, batch, mode, params, stats);
        self.feature.clear();
        self.feature.extend_from_slice(feature);
        let f = self.config.feature_size();
        let k = self.config.hypotheses;
        let net = self.config;
        for h in &mut self.heads {
            let n = h.outputs();
            let shape = LinearShape {
                batch,
                inputs: f,
                outputs: n,
            };
            h.act.resize(batch * n, 0.0);
            h.value.resize(batch * n, 0.0);
            let (w, b) = (
                &params[h.slots.weight.clone()],
                &params[h.slots.bias.clone()],
            );
            linear_forward(&mut h.act, &self.feature, w, b, shape);
            activation_forward(h.layer.activation, &mut h.act);
            match h.kind {
                PoseHead::Azimuth => {
                    for (i, (v, &a)) in h.value.iter_mut().zip(&h.act).enumerate() {
                        *v = pose_head::azimuth(a, i % k, k);
                    }
                }
                PoseHead::Elevation => {
                    h.value
                        .iter_mut()
                        .zip(&h.act)
                        .for_each(|(v, &a)| *v = pose_head::elevation(a, &net));
                }
                PoseHead::Logits => {
                    softmax_forward(&mut h.value, &h.act, n);
                }
                PoseHead::Translation => {
                    for (i, (v, &a)) in h.value.iter_mut().zip(&h.act).enumerate() {
                        *v = pose_head::translation_axis(i % 3, a);
                    }
                }
            }
        }
        self.output()
            .ok_or_else(|| anyhow::anyhow!("pose network: heads missing"))
    }

    /// The last forward's outputs (`None` before any forward).
    pub fn output(&self) -> Option<PoseOutput<'_>> {
        self.stack.last_forward()?;
        let get = |kind| self.heads.iter().find(|h| h.kind == kind);
        let logits = get(PoseHead::Logits)?;
        Some(PoseOutput {
            azimuth: &get(PoseHead::Azimuth)?.value,
            elevation: &get(PoseHead::Elevation)?.value,
            logits: &logits.act,
            probabilities: &logits.value,
            translation: get(PoseHead::Translation).map(|h| &h.value[..]),
        })
    }

    /// Backpropagates the gradients of a loss with respect to the last forward's outputs,
    /// **adding** the parameter gradients into [`Weights::grads`].
    ///
    /// # Errors
    /// If no forward ran, a gradient's length differs from its output's, or a translation
    /// gradient is given to a network without the translation head.
    pub fn backward(&mut self, grad: PoseGrad<'_>) -> Result<()> {
        let Some((batch, _)) = self.stack.last_forward() else {
            bail!("pose network: backward before any forward");
        };
        let (k, f) = (self.config.hypotheses, self.config.feature_size());
        for (name, g) in [
            ("azimuth", grad.azimuth),
            ("elevation", grad.elevation),
            ("probabilities", grad.probabilities),
        ] {
            ensure!(
                g.len() == batch * k,
                "pose network: d {name} has {} values, expected {batch} x {k}",
                g.len()
            );
        }
        if let Some(t) = grad.translation {
            ensure!(
                self.config.predict_translation,
                "pose network: translation gradient without a translation head"
            );
            ensure!(
                t.len() == batch * 3,
                "pose network: d translation has {} values, expected {batch} x 3",
                t.len()
            );
        }
        let el_gain = pose_head::elevation_gain(&self.config);
        self.d_feature.clear();
        self.d_feature.resize(batch * f, 0.0);
        self.d_part.resize(batch * f, 0.0);
        let (params, grads, _) = self.weights.parts();
        for h in &self.heads {
            let n = h.outputs();
            self.d_z.resize(batch * n, 0.0);
            // d loss / d activation output, then through the activation.
            match (h.kind, grad.translation) {
                (PoseHead::Azimuth, _) => {
                    scaled(&mut self.d_z, grad.azimuth, pose_head::AZIMUTH_GAIN)
                }
                (PoseHead::Elevation, _) => scaled(&mut self.d_z, grad.elevation, el_gain),
                (PoseHead::Logits, _) => {
                    softmax_backward(&mut self.d_z, grad.probabilities, &h.value, n)
                }
                (PoseHead::Translation, Some(t)) => {
                    scaled(&mut self.d_z, t, pose_head::TRANSLATION_GAIN)
                }
                (PoseHead::Translation, None) => self.d_z.fill(0.0),
            }
            activation_backward(h.layer.activation, &mut self.d_z, &h.act);
            let (wr, br) = (h.slots.weight.clone(), h.slots.bias.clone());
            let (lo, hi) = grads.split_at_mut(br.start);
            let shape = LinearShape {
                batch,
                inputs: f,
                outputs: n,
            };
            let w = &params[wr.clone()];
            linear_backward(
                Some(&mut self.d_part),
                &mut lo[wr],
                &mut hi[..br.len()],
                &self.d_z,
                &self.feature,
                w,
                shape,
            );
            self.d_feature
                .iter_mut()
                .zip(&self.d_part)
                .for_each(|(a, b)| *a += b);
        }
        self.stack.backward(&self.d_feature, params, grads);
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

    /// Wall-clock time of every encoder layer of [`NetConfig::pose_layers`] (the heads are not timed) in the last forward and backward, in arch order.
    pub fn layer_times(&self) -> Vec<LayerTime> {
        self.stack.layer_times()
    }

    /// Every encoder layer of [`NetConfig::pose_layers`] with its tensors, in that order.
    pub fn layers(&self) -> Vec<LayerParams<'_>> {
        (0..self.layers.len())
            .map(|i| {
                self.weights
                    .layer(self.layers[i], &self.names[i], self.stack.slots(i))
            })
            .collect()
    }

    /// Every head of [`NetConfig::pose_heads`] with its tensors, in that order.
    pub fn heads(&self) -> Vec<(PoseHead, LayerParams<'_>)> {
        self.heads
            .iter()
            .map(|h| {
                (
                    h.kind,
                    self.weights.layer(h.layer, head_name(h.kind), &h.slots),
                )
            })
            .collect()
    }
}

/// `dst = src * s`.
fn scaled(dst: &mut [f32], src: &[f32], s: f32) {
    dst.iter_mut().zip(src).for_each(|(d, &g)| *d = g * s);
}

/// The tensor-name prefix of a head.
pub fn head_name(kind: PoseHead) -> &'static str {
    match kind {
        PoseHead::Azimuth => "azimuth",
        PoseHead::Elevation => "elevation",
        PoseHead::Logits => "logits",
        PoseHead::Translation => "translation",
    }
}
