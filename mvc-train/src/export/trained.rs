//! From a training run to the exporter's input: the trainer's networks as [`FloatNet`]s (arch
//! layer order, max pooling skipped, BatchNorm in evaluation form) and the [`ModelConfig`] of
//! the run (network sizes, the dataset's camera, the run's depth samples and background).

use mvc_infer::arch::Op;
use mvc_infer::geometry::Intrinsics;
use mvc_infer::model::ModelConfig;

use super::{BatchNormParams, FloatLayer, FloatNet};
use crate::nets::LayerParams;
use crate::train::trainer::Trainer;

fn float_layers<'a>(layers: impl IntoIterator<Item = LayerParams<'a>>) -> Vec<FloatLayer> {
    layers
        .into_iter()
        .filter(|l| !matches!(l.layer.op, Op::MaxPool2d { .. }))
        .map(|l| FloatLayer {
            weight: l.weight.to_vec(),
            bias: l.bias.to_vec(),
            bn: l.batch_norm.map(|b| BatchNormParams {
                gamma: b.gamma.to_vec(),
                beta: b.beta.to_vec(),
                mean: b.running_mean.to_vec(),
                var: b.running_var.to_vec(),
                eps: b.eps,
            }),
        })
        .collect()
}

/// The trainer's shape and pose networks in the exporter's form.
pub fn float_nets(trainer: &Trainer) -> (FloatNet, FloatNet) {
    let shape = FloatNet {
        layers: float_layers(trainer.shape_net().layers()),
    };
    let pose_net = trainer.pose_net();
    let mut layers = float_layers(pose_net.layers());
    layers.extend(float_layers(pose_net.heads().into_iter().map(|(_, l)| l)));
    (shape, FloatNet { layers })
}

/// The blob's config for a run trained on data with observation camera `intrinsics`. The
/// trainer feeds pixels scaled to [0, 1], the config's default normalisation.
pub fn model_config(trainer: &Trainer, intrinsics: Intrinsics) -> ModelConfig {
    let c = trainer.config();
    ModelConfig {
        intrinsics,
        depth_near: c.depth_range.0,
        depth_far: c.depth_range.1,
        depth_count: c.depth_samples,
        background_depth: c.background_depth,
        background_weight: c.background_weight,
        ..ModelConfig::new(c.net_config())
    }
}
