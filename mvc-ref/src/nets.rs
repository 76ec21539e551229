//! A plain f64 forward pass of both networks, straight from the PyTorch semantics and
//! layouts (channel-major tensors, BatchNorm in evaluation form, no folding, no repacking):
//! the reference that `mvc-infer`'s f32 kernels are checked against.

use mvc_infer::arch::{
    Activation, DECODER_START, LEAKY_SLOPE, Layer, NetConfig, Op, PoseHead, TRANSLATION_RANGE,
};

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

fn conv2d(x: &[f64], cin: usize, cout: usize, s: usize, w: &[f64], b: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; cout * s * s];
    for co in 0..cout {
        for oy in 0..s {
            for ox in 0..s {
                let mut acc = b[co];
                for ci in 0..cin {
                    for ky in 0..3 {
                        for kx in 0..3 {
                            let (iy, ix) =
                                (oy as isize + ky as isize - 1, ox as isize + kx as isize - 1);
                            if iy < 0 || ix < 0 || iy >= s as isize || ix >= s as isize {
                                continue;
                            }
                            acc += w[((co * cin + ci) * 3 + ky) * 3 + kx]
                                * x[(ci * s + iy as usize) * s + ix as usize];
                        }
                    }
                }
                y[(co * s + oy) * s + ox] = acc;
            }
        }
    }
    y
}

fn conv3d(x: &[f64], cin: usize, cout: usize, s: usize, w: &[f64], b: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; cout * s * s * s];
    let inside = |v: isize| v >= 0 && v < s as isize;
    for co in 0..cout {
        for oz in 0..s {
            for oy in 0..s {
                for ox in 0..s {
                    let mut acc = b[co];
                    for ci in 0..cin {
                        for k in 0..27 {
                            let (kz, ky, kx) = (k / 9, (k / 3) % 3, k % 3);
                            let (iz, iy, ix) = (
                                oz as isize + kz as isize - 1,
                                oy as isize + ky as isize - 1,
                                ox as isize + kx as isize - 1,
                            );
                            if inside(iz) && inside(iy) && inside(ix) {
                                let xi =
                                    ((ci * s + iz as usize) * s + iy as usize) * s + ix as usize;
                                acc += w[(co * cin + ci) * 27 + k] * x[xi];
                            }
                        }
                    }
                    y[((co * s + oz) * s + oy) * s + ox] = acc;
                }
            }
        }
    }
    y
}

/// PyTorch `ConvTranspose3d(kernel 4, stride 2, padding 1)`: `out[o] += in[i] w[k]` with
/// `o = 2 i - 1 + k`.
fn conv_transpose3d(
    x: &[f64],
    cin: usize,
    cout: usize,
    s: usize,
    w: &[f64],
    b: &[f64],
) -> Vec<f64> {
    let so = 2 * s;
    let mut y = vec![0.0; cout * so * so * so];
    for co in 0..cout {
        for v in y[co * so * so * so..(co + 1) * so * so * so].iter_mut() {
            *v = b[co];
        }
    }
    for ci in 0..cin {
        for iz in 0..s {
            for iy in 0..s {
                for ix in 0..s {
                    let xv = x[((ci * s + iz) * s + iy) * s + ix];
                    for co in 0..cout {
                        for k in 0..64 {
                            let (kz, ky, kx) = (k / 16, (k / 4) % 4, k % 4);
                            let (oz, oy, ox) = (
                                2 * iz as isize - 1 + kz as isize,
                                2 * iy as isize - 1 + ky as isize,
                                2 * ix as isize - 1 + kx as isize,
                            );
                            let inside = |v: isize| v >= 0 && v < so as isize;
                            if inside(oz) && inside(oy) && inside(ox) {
                                let yi =
                                    ((co * so + oz as usize) * so + oy as usize) * so + ox as usize;
                                y[yi] += xv * w[(ci * cout + co) * 64 + k];
                            }
                        }
                    }
                }
            }
        }
    }
    y
}

fn dense(x: &[f64], inputs: usize, outputs: usize, w: &[f64], b: &[f64]) -> Vec<f64> {
    (0..outputs)
        .map(|o| b[o] + (0..inputs).map(|i| w[o * inputs + i] * x[i]).sum::<f64>())
        .collect()
}

fn maxpool(x: &[f64], c: usize, s: usize) -> Vec<f64> {
    let h = s / 2;
    let mut y = vec![0.0; c * h * h];
    for ch in 0..c {
        for oy in 0..h {
            for ox in 0..h {
                let at = |dy: usize, dx: usize| x[(ch * s + 2 * oy + dy) * s + 2 * ox + dx];
                y[(ch * h + oy) * h + ox] = at(0, 0).max(at(0, 1)).max(at(1, 0)).max(at(1, 1));
            }
        }
    }
    y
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
        (Op::MaxPool2d { channels, size }, _) => return maxpool(x, channels, size),
        (Op::Conv2d { cin, cout, size }, Some(p)) => conv2d(x, cin, cout, size, &p.weight, &p.bias),
        (Op::Conv3d { cin, cout, size }, Some(p)) => conv3d(x, cin, cout, size, &p.weight, &p.bias),
        (Op::ConvTranspose3d { cin, cout, size }, Some(p)) => {
            conv_transpose3d(x, cin, cout, size, &p.weight, &p.bias)
        }
        (Op::Dense { inputs, outputs }, Some(p)) => dense(x, inputs, outputs, &p.weight, &p.bias),
        _ => return x.to_vec(),
    };
    if let Some(bn) = p.and_then(|p| p.bn.as_ref()) {
        let c = l.out_channels();
        let per = y.len() / c;
        for (i, v) in y.iter_mut().enumerate() {
            let ch = i / per;
            *v = bn.gamma[ch] * (*v - bn.mean[ch]) / (bn.var[ch] + bn.eps).sqrt() + bn.beta[ch];
        }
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
            PoseHead::Logits => {
                let m = y.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let e: Vec<f64> = y.iter().map(|v| (v - m).exp()).collect();
                let s: f64 = e.iter().sum();
                out.probability = e.iter().map(|v| v / s).collect();
            }
            PoseHead::Translation => {
                let r = f64::from(TRANSLATION_RANGE);
                out.translation = [r * y[0], r * y[1], 4.0 + r * y[2]];
            }
        }
    }
    out
}
