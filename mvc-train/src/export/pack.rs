//! From the trainer's float layers to the kernel layout: BatchNorm folded into the weights
//! and bias (`s = gamma / sqrt(var + eps)`, `W' = s W`, `b' = s (b - mean) + beta`, per output
//! channel), then every weight moved to its place in `[rows, reduction]`
//! ([`mvc_infer::model::LayerLayout::weight_source`]), padding zero. Computed in f64.

use anyhow::{Result, bail};
use mvc_infer::arch::{Layer, Op};
use mvc_infer::model::{LayerLayout, ModelConfig, Net, layer_layout};

use super::{FloatLayer, FloatNet};

/// One layer in the kernel layout, BatchNorm folded.
#[derive(Clone, Debug)]
pub struct PackedLayer {
    /// The layer's index in its network's list (max pooling included).
    pub index: usize,
    /// Its layout.
    pub layout: LayerLayout,
    /// `[rows, reduction]` weights.
    pub weight: Vec<f64>,
    /// `[rows]` biases.
    pub bias: Vec<f64>,
}

/// The arch layers of a network, with their list indices.
pub fn layers_of(config: &ModelConfig, net: Net) -> Vec<(usize, Layer)> {
    let list: Vec<Layer> = match net {
        Net::Shape => config.net.shape_layers().to_vec(),
        Net::Pose => {
            let mut l = config.net.pose_layers().to_vec();
            l.extend(config.net.pose_heads().iter().map(|(_, l)| *l));
            l
        }
    };
    list.into_iter().enumerate().collect()
}

/// The layers that have weights (all but max pooling), with their list indices: the order of
/// [`FloatNet::layers`].
pub fn weighted_layers(config: &ModelConfig, net: Net) -> Vec<(usize, Layer)> {
    layers_of(config, net)
        .into_iter()
        .filter(|(_, l)| !matches!(l.op, Op::MaxPool2d { .. }))
        .collect()
}

/// Checks a float network against the config's layer list.
///
/// # Errors
/// When the layer count, a weight, bias or BatchNorm length, or the presence of BatchNorm
/// does not match.
pub fn check_net(config: &ModelConfig, net: Net, float: &FloatNet) -> Result<()> {
    let layers = weighted_layers(config, net);
    if layers.len() != float.layers.len() {
        bail!(
            "{net:?} network: {} float layers given, the config has {} layers with weights",
            float.layers.len(),
            layers.len()
        );
    }
    for (k, ((i, l), f)) in layers.iter().zip(float.layers.iter()).enumerate() {
        let (w, b) = l.weight_and_bias();
        if f.weight.len() != w || f.bias.len() != b {
            bail!(
                "{net:?} layer {i} ({:?}): weight/bias have {}/{} values, expected {w}/{b}",
                l.op,
                f.weight.len(),
                f.bias.len()
            );
        }
        match (&f.bn, l.batch_norm) {
            (Some(bn), true) => {
                let c = l.out_channels();
                let lens = [bn.gamma.len(), bn.beta.len(), bn.mean.len(), bn.var.len()];
                if lens.iter().any(|&n| n != c) || bn.eps.is_nan() || bn.eps <= 0.0 {
                    bail!(
                        "{net:?} layer {i}: BatchNorm needs {c} values per parameter and eps > 0, got {lens:?}, eps {}",
                        bn.eps
                    );
                }
                if bn.var.iter().any(|&v| v.is_nan() || v < 0.0) {
                    bail!("{net:?} layer {i}: BatchNorm running variance must be >= 0");
                }
            }
            (None, false) => {}
            (Some(_), false) => bail!(
                "{net:?} layer {i}: has BatchNorm parameters but the architecture has no BatchNorm there"
            ),
            (None, true) => bail!("{net:?} layer {i}: BatchNorm parameters missing"),
        }
        let finite = f.weight.iter().chain(f.bias.iter()).all(|v| v.is_finite());
        if !finite {
            bail!("{net:?} weighted layer {k} (list index {i}): non-finite weight or bias");
        }
    }
    Ok(())
}

/// Folds and packs every weighted layer of a network.
///
/// # Errors
/// As [`check_net`].
pub fn pack_net(config: &ModelConfig, net: Net, float: &FloatNet) -> Result<Vec<PackedLayer>> {
    check_net(config, net, float)?;
    let mut out = Vec::new();
    for ((index, _), f) in weighted_layers(config, net)
        .into_iter()
        .zip(float.layers.iter())
    {
        let Some(layout) = layer_layout(config, net, index) else {
            bail!("{net:?} layer {index}: no layout");
        };
        out.push(pack_layer(index, layout, f));
    }
    Ok(out)
}

fn pack_layer(index: usize, layout: LayerLayout, f: &FloatLayer) -> PackedLayer {
    let channels = f.bias.len();
    let (scale, shift): (Vec<f64>, Vec<f64>) = match &f.bn {
        Some(bn) => (0..channels)
            .map(|c| {
                let s = f64::from(bn.gamma[c]) / (f64::from(bn.var[c]) + f64::from(bn.eps)).sqrt();
                (s, f64::from(bn.beta[c]) - s * f64::from(bn.mean[c]))
            })
            .unzip(),
        None => (vec![1.0; channels], vec![0.0; channels]),
    };
    let (rows, red) = (layout.rows, layout.reduction);
    let mut weight = vec![0.0; rows * red];
    let mut bias = vec![0.0; rows];
    for r in 0..rows {
        let Some(c) = layout.row_source(r) else {
            continue;
        };
        bias[r] = scale[c] * f64::from(f.bias[c]) + shift[c];
        for col in 0..red {
            if let Some(src) = layout.weight_source(r, col) {
                weight[r * red + col] = scale[c] * f64::from(f.weight[src]);
            }
        }
    }
    PackedLayer {
        index,
        layout,
        weight,
        bias,
    }
}
