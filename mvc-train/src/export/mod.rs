//! The exporter: from the trainer's float networks to a `.mvc` blob (`docs/FORMAT.md`),
//! f32 or int8, with a quantization report.
//!
//! Input: a [`FloatNet`] per network, one [`FloatLayer`] per layer with weights (every layer
//! but max pooling), in the order of `NetConfig::shape_layers()` (shape) and
//! `pose_layers()` then `pose_heads()` (pose), tensors in PyTorch layout: conv
//! `(cout, cin, 3, 3)`, conv3d `(cout, cin, 3, 3, 3)`, transposed conv3d `(cin, cout, 4, 4, 4)`,
//! linear `(out, in)`, bias `(cout)`, BatchNorm in evaluation form.
//!
//! Steps ([`write_model`]): fold BatchNorm and pack into the kernel layout ([`pack`]); for
//! int8, write the f32 blob, run it through `mvc-infer` on the calibration images to record
//! each layer's output range ([`calibrate`]), quantize ([`quantize`]), write the int8 blob,
//! and compare the two on the same images ([`report`]).

pub mod blob;
pub mod calibrate;
pub mod pack;
pub mod quantize;
pub mod random;
pub mod report;
pub mod trained;

use anyhow::{Result, anyhow, bail};
use mvc_infer::arch::Op;
use mvc_infer::model::{Model, ModelConfig, Net, Precision};

pub use report::{Agreement, LayerError, QuantReport};

/// BatchNorm in evaluation form: `gamma (x - mean) / sqrt(var + eps) + beta` per channel.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchNormParams {
    /// Scale, one per channel.
    pub gamma: Vec<f32>,
    /// Shift.
    pub beta: Vec<f32>,
    /// Running mean.
    pub mean: Vec<f32>,
    /// Running variance.
    pub var: Vec<f32>,
    /// Added to the variance (PyTorch's default 1e-5).
    pub eps: f32,
}

/// One layer's float parameters (PyTorch layout).
#[derive(Clone, Debug, PartialEq)]
pub struct FloatLayer {
    /// Weights.
    pub weight: Vec<f32>,
    /// Bias, one per output channel.
    pub bias: Vec<f32>,
    /// BatchNorm after the operation, where the architecture has one.
    pub bn: Option<BatchNormParams>,
}

/// A network's float layers, in the architecture's order (max pooling skipped).
#[derive(Clone, Debug, PartialEq)]
pub struct FloatNet {
    /// The layers.
    pub layers: Vec<FloatLayer>,
}

/// The precision to export.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// f32 weights.
    F32,
    /// int8 weights and activations.
    Int8,
}

/// A randomly initialised network for tests and demos (until trained weights exist): weights
/// normal with the He scale `sqrt(2 / fan_in)` (so activations stay of order 1 through the
/// layers, unlike the training init of SPEC section 4), biases and BatchNorm statistics
/// perturbed around the identity, all from `seed`.
pub fn random_net(config: &ModelConfig, net: Net, seed: u64) -> FloatNet {
    let mut rng = random::Rng::new(seed.wrapping_mul(2).wrapping_add(net.code().into()));
    let layers = pack::weighted_layers(config, net)
        .into_iter()
        .map(|(_, l)| {
            let (w, b) = l.weight_and_bias();
            let fan_in = match l.op {
                Op::Conv2d { cin, .. } => cin * 9,
                Op::Conv3d { cin, .. } => cin * 27,
                Op::ConvTranspose3d { cin, .. } => cin * 8,
                Op::Dense { inputs, .. } => inputs,
                Op::MaxPool2d { .. } => 1,
            };
            let std = (2.0 / fan_in as f64).sqrt();
            let weight = (0..w).map(|_| (rng.normal() * std) as f32).collect();
            let bias = (0..b).map(|_| (rng.normal() * 0.05) as f32).collect();
            let bn = l.batch_norm.then(|| {
                let c = l.out_channels();
                let mut v = |m: f64, s: f64| {
                    (0..c)
                        .map(|_| (m + s * rng.normal()) as f32)
                        .collect::<Vec<_>>()
                };
                BatchNormParams {
                    gamma: v(1.0, 0.1),
                    beta: v(0.0, 0.1),
                    mean: v(0.0, 0.1),
                    var: v(1.0, 0.1).into_iter().map(|x| x.abs().max(0.1)).collect(),
                    eps: 1e-5,
                }
            });
            FloatLayer { weight, bias, bn }
        })
        .collect();
    FloatNet { layers }
}

/// Deterministic synthetic RGB8 images (`size x size`, interleaved) for calibrating random
/// networks: smooth colour gradients with a disc of another colour on a white background,
/// like the renderer's objects on white.
pub fn synthetic_images(size: usize, count: usize, seed: u64) -> Vec<Vec<u8>> {
    let mut rng = random::Rng::new(seed);
    (0..count)
        .map(|_| {
            let (cx, cy, r) = (rng.uniform(), rng.uniform(), 0.15 + 0.3 * rng.uniform());
            let base: [f64; 3] = [rng.uniform(), rng.uniform(), rng.uniform()];
            let grad: [f64; 3] = [rng.uniform(), rng.uniform(), rng.uniform()];
            let mut img = vec![255u8; size * size * 3];
            for y in 0..size {
                for x in 0..size {
                    let (u, v) = (x as f64 / size as f64, y as f64 / size as f64);
                    if (u - cx).powi(2) + (v - cy).powi(2) < r * r {
                        for c in 0..3 {
                            let val = 255.0 * (base[c] * (1.0 - v) + grad[c] * v);
                            img[(y * size + x) * 3 + c] = val.clamp(0.0, 255.0) as u8;
                        }
                    }
                }
            }
            img
        })
        .collect()
}

/// Writes a model blob from the float networks: f32, or int8 calibrated on
/// `calibration_images` (interleaved RGB8 of the config's image size; the validation split's
/// images in a real export). Returns the blob and the quantization report (for int8: the
/// per-layer error and the output agreement with the f32 model on the same images, shapes
/// binarised at `agreement_threshold`).
///
/// # Errors
/// When a network does not match the config, an int8 export has no calibration image, or a
/// blob fails to parse back (a bug).
pub fn write_model(
    config: &ModelConfig,
    shape: &FloatNet,
    pose: &FloatNet,
    format: Format,
    calibration_images: &[impl AsRef<[u8]>],
    agreement_threshold: f32,
) -> Result<(Vec<u8>, QuantReport)> {
    config.validate().map_err(|e| anyhow!("config: {e}"))?;
    let ps = pack::pack_net(config, Net::Shape, shape)?;
    let pp = pack::pack_net(config, Net::Pose, pose)?;
    let mut tensors = quantize::f32_tensors(Net::Shape, &ps);
    tensors.extend(quantize::f32_tensors(Net::Pose, &pp));
    let f32_blob = blob::write_blob(config, Precision::F32, &tensors)?;
    let f32_model =
        Model::parse(&f32_blob).map_err(|e| anyhow!("f32 blob does not parse back: {e}"))?;
    if format == Format::F32 {
        let n = f32_blob.len();
        return Ok((
            f32_blob,
            QuantReport {
                format: "f32".into(),
                calibration_images: 0,
                blob_bytes: n,
                layers: Vec::new(),
                agreement: None,
            },
        ));
    }
    if calibration_images.is_empty() {
        bail!("an int8 export needs calibration images");
    }
    let mut ranges = calibrate::RangeObserver::default();
    for (k, img) in calibration_images.iter().enumerate() {
        calibrate::predict(&f32_model, img.as_ref(), &mut ranges)
            .map_err(|e| anyhow!("calibration image {k}: {e}"))?;
    }
    let mut tensors = quantize::int8_tensors(config, Net::Shape, &ps, &ranges.shape)?;
    tensors.extend(quantize::int8_tensors(
        config,
        Net::Pose,
        &pp,
        &ranges.pose,
    )?);
    let int8_blob = blob::write_blob(config, Precision::Int8, &tensors)?;
    let (layers, agreement) = report::compare(
        &f32_blob,
        &int8_blob,
        calibration_images,
        agreement_threshold,
    )?;
    let n = int8_blob.len();
    Ok((
        int8_blob,
        QuantReport {
            format: "int8".into(),
            calibration_images: calibration_images.len(),
            blob_bytes: n,
            layers,
            agreement: Some(agreement),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mvc_infer::arch::NetConfig;

    #[test]
    fn small_random_model_exports_and_int8_agrees() {
        let config = ModelConfig::new(NetConfig::SMALL);
        let shape = random_net(&config, Net::Shape, 1);
        let pose = random_net(&config, Net::Pose, 1);
        let images = synthetic_images(64, 6, 3);
        let (f32_blob, _) = write_model(&config, &shape, &pose, Format::F32, &images, 0.5).unwrap();
        assert!(Model::parse(&f32_blob).is_ok());
        let (blob, report) =
            write_model(&config, &shape, &pose, Format::Int8, &images, 0.5).unwrap();
        let m = Model::parse(&blob).unwrap();
        assert_eq!(m.precision(), Precision::Int8);
        let a = report.agreement.unwrap();
        eprintln!(
            "SMALL random int8 vs f32: mean IoU {:.4}, min IoU {:.4}, median rot {:.3} deg, max occ err {:.4}",
            a.mean_iou, a.min_iou, a.median_rotation_error_deg, a.max_occupancy_error
        );
        for l in &report.layers {
            eprintln!(
                "  {} {} {}: {:.4} of {:.4}",
                l.net, l.layer, l.op, l.max_abs_error, l.max_abs_value
            );
        }
        assert!(a.mean_iou > 0.8, "{a:?}");
        let mut bad = shape.clone();
        bad.layers.pop();
        assert!(write_model(&config, &bad, &pose, Format::F32, &images, 0.5).is_err());
    }
}
