//! A plain f64 forward pass of both networks, straight from the PyTorch semantics and
//! layouts (channel-major tensors, BatchNorm in evaluation form, no folding, no repacking):
//! the reference that `mvc-infer`'s f32 kernels are checked against, built from the layer
//! references of [`crate::layers`].

use mvc_infer::arch::{
    Activation, DECODER_START, LEAKY_SLOPE, Layer, NetConfig, Op, PoseHead, TRANSLATION_RANGE,
};

use crate::layers;

/// BatchNorm parameters (evaluation form).
#[derive(Clone, Debug)]
pub struct RefBatchNorm {
    /// Scale.
    pub gamma: Vec<f64>,
    /// Shift.
    pub beta: Vec<f64>,
    /// Running mean.
    pub mean: Vec<f64>,
    /// Running variance.
    pub var: Vec<f64>,
    /// Epsilon.
    pub eps: f64,
}

/// One layer with weights, PyTorch layout.
#[derive(Clone, Debug)]
pub struct RefLayer {
    /// Weights.
    pub weight: Vec<f64>,
    /// Bias.
    pub bias: Vec<f64>,
    /// BatchNorm.
    pub bn: Option<RefBatchNorm>,
}

/// The output of the pose network: per hypothesis azimuth, elevation (radians) and
/// probability, and the translation.
#[derive(Clone, Debug)]
pub struct RefPose {
    /// Azimuths in `[0, 2 pi)`.
    pub azimuth: Vec<f64>,
    /// Elevations.
    pub elevation: Vec<f64>,
    /// Probabilities.
    pub probability: Vec<f64>,
    /// Translation.
    pub translation: [f64; 3],
}

fn activate(a: Activation, x: f64) -> f64 {
    match a {
        Activation::Identity => x,
        Activation::Relu => x.max(0.0),
        Activation::LeakyRelu => {
            if x > 0.0 {
                x
            } else {
                f64::from(LEAKY_SLOPE) * x
            }
        }
        Activation::Occupancy => (x.tanh() + 1.0) / 2.0,
        Activation::Sigmoid => 1.0 / (1.0 + (-x).exp()),
        Activation::Tanh => x.tanh(),
    }
}

/// One layer of the arch (max pooling takes no parameters: `p` is ignored).
fn layer(l: &Layer, p: Option<&RefLayer>, x: &[f64]) -> Vec<f64> {
    let mut y = match (l.op, p) {
        (Op::MaxPool2d { channels, size }, _) => return layers::maxpool2(x, channels, size),
        (Op::Conv2d { cin, cout, size }, Some(p)) => {
            layers::conv(x, &p.weight, &p.bias, cin, cout, 1, size, 1)
        }
        (Op::Conv3d { cin, cout, size }, Some(p)) => {
            layers::conv(x, &p.weight, &p.bias, cin, cout, size, size, 3)
        }
        (Op::ConvTranspose3d { cin, cout, size }, Some(p)) => {
            layers::conv_transpose(x, &p.weight, &p.bias, cin, cout, size)
        }
        (Op::Dense { inputs, outputs }, Some(p)) => {
            layers::linear(x, &p.weight, &p.bias, inputs, outputs)
        }
        _ => return x.to_vec(),
    };
    if let Some(bn) = p.and_then(|p| p.bn.as_ref()) {
        let c = l.out_channels();
        let running = Some((&bn.mean[..], &bn.var[..]));
        y = layers::batchnorm(&y, &bn.gamma, &bn.beta, c, y.len() / c, running, bn.eps);
    }
    y.iter().map(|&v| activate(l.activation, v)).collect()
}

/// The normalised `(3, H, W)` input of an interleaved RGB8 image.
pub fn input(image: &[u8], size: usize, scale: [f64; 3], offset: [f64; 3]) -> Vec<f64> {
    let mut x = vec![0.0; 3 * size * size];
    for p in 0..size * size {
        for c in 0..3 {
            x[c * size * size + p] = f64::from(image[p * 3 + c]) * scale[c] + offset[c];
        }
    }
    x
}

fn run(layers: &[Layer], params: &[RefLayer], mut x: Vec<f64>) -> Vec<f64> {
    let mut it = params.iter();
    for l in layers {
        let p = if matches!(l.op, Op::MaxPool2d { .. }) {
            None
        } else {
            it.next()
        };
        x = layer(l, p, &x);
    }
    x
}

/// The occupancy grid (`G^3`, `[z][y][x]`) of the shape network on input `x`; `params` has
/// one entry per layer with weights.
pub fn shape(config: &NetConfig, params: &[RefLayer], x: Vec<f64>) -> Vec<f64> {
    debug_assert_eq!(DECODER_START, 2);
    run(&config.shape_layers(), params, x)
}

/// The pose network on input `x`: the encoder, then each head (SPEC section 4).
pub fn pose(config: &NetConfig, params: &[RefLayer], x: Vec<f64>) -> RefPose {
    let enc = config.pose_layers();
    let n_enc = enc
        .iter()
        .filter(|l| !matches!(l.op, Op::MaxPool2d { .. }))
        .count();
    let feature = run(&enc, &params[..n_enc], x);
    let k = config.hypotheses;
    let mut out = RefPose {
        azimuth: vec![],
        elevation: vec![],
        probability: vec![],
        translation: [0.0, 0.0, 4.0],
    };
    for ((head, l), p) in config.pose_heads().iter().zip(params[n_enc..].iter()) {
        let y = layer(l, Some(p), &feature);
        let tau = std::f64::consts::TAU;
        match head {
            PoseHead::Azimuth => {
                out.azimuth = (0..k)
                    .map(|i| (tau * y[i] + tau * i as f64 / k as f64).rem_euclid(tau))
                    .collect();
            }
            PoseHead::Elevation => {
                out.elevation = y
                    .iter()
                    .map(|&s| {
                        f64::from(config.elevation_min) + f64::from(config.elevation_range) * s
                    })
                    .collect();
            }
            PoseHead::Logits => out.probability = layers::softmax(&y, k),
            PoseHead::Translation => {
                let r = f64::from(TRANSLATION_RANGE);
                out.translation = [r * y[0], r * y[1], 4.0 + r * y[2]];
            }
        }
    }
    out
}
