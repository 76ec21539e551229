//! The quantization report: per-layer error of the int8 model against the f32 one on the
//! same images, and the agreement of their outputs (shape IoU at 0.5, rotation error of the
//! most probable hypotheses).

use anyhow::{Context, Result, anyhow};
use mvc_infer::model::{Model, Net, Precision};
use serde::Serialize;

use super::calibrate::{CaptureObserver, predict};
use super::pack::layers_of;
use crate::metrics;

/// One layer's int8 error.
#[derive(Clone, Debug, Serialize)]
pub struct LayerError {
    /// `shape` or `pose`.
    pub net: String,
    /// Layer index in the network's list.
    pub layer: usize,
    /// The operation.
    pub op: String,
    /// Largest |int8 - f32| of the layer's output over all images and values.
    pub max_abs_error: f64,
    /// Largest |f32| of the layer's output (the scale the error compares to).
    pub max_abs_value: f64,
}

/// Agreement of the int8 and f32 models' outputs.
#[derive(Clone, Debug, Serialize)]
pub struct Agreement {
    /// Images compared.
    pub images: usize,
    /// The binarisation threshold of the IoU (for a trained run, the f32 model's best on the
    /// validation split: its occupancies rarely reach 0.5; 0.5 otherwise).
    pub threshold: f32,
    /// Shape IoU per image of the int8 occupancy against the f32 one, both binarised at
    /// `threshold` (1 when both are empty).
    pub iou: Vec<f64>,
    /// Mean IoU.
    pub mean_iou: f64,
    /// Smallest IoU.
    pub min_iou: f64,
    /// Largest |int8 - f32| of an occupancy value.
    pub max_occupancy_error: f64,
    /// Geodesic angle between the most probable rotations, degrees, per image.
    pub rotation_error_deg: Vec<f64>,
    /// Median of `rotation_error_deg`.
    pub median_rotation_error_deg: f64,
    /// Fraction of images whose rotation error is at most 5 degrees.
    pub fraction_within_5_deg: f64,
    /// Fraction of images whose most probable hypothesis is the same.
    pub same_best_hypothesis: f64,
    /// Largest |int8 - f32| of a hypothesis probability.
    pub max_probability_error: f64,
}

/// The report [`super::write_model`] returns.
#[derive(Clone, Debug, Serialize)]
pub struct QuantReport {
    /// `f32` or `int8`.
    pub format: String,
    /// Images the activation ranges were calibrated on.
    pub calibration_images: usize,
    /// Size of the blob, bytes.
    pub blob_bytes: usize,
    /// Per-layer errors (int8 only).
    pub layers: Vec<LayerError>,
    /// Output agreement with the f32 model (int8 only).
    pub agreement: Option<Agreement>,
}

/// Compares an int8 blob with the f32 blob it was quantized from on `images`, shapes
/// binarised at `threshold`.
///
/// # Errors
/// When a blob does not parse, has the wrong precision, or inference fails.
pub fn compare(
    f32_blob: &[u8],
    int8_blob: &[u8],
    images: &[impl AsRef<[u8]>],
    threshold: f32,
) -> Result<(Vec<LayerError>, Agreement)> {
    let mf = Model::parse(f32_blob).map_err(|e| anyhow!("f32 blob: {e}"))?;
    let mq = Model::parse(int8_blob).map_err(|e| anyhow!("int8 blob: {e}"))?;
    if mf.precision() != Precision::F32 || mq.precision() != Precision::Int8 {
        return Err(anyhow!("compare needs an f32 blob and an int8 blob"));
    }
    let mut layer_err: std::collections::BTreeMap<(u8, usize), (f64, f64)> = Default::default();
    let (mut iou, mut rot) = (Vec::new(), Vec::new());
    let (mut occ_err, mut prob_err, mut same) = (0.0f64, 0.0f64, 0usize);
    for (k, img) in images.iter().enumerate() {
        let mut of = CaptureObserver::new(&mf);
        let mut oq = CaptureObserver::new(&mq);
        let pf = predict(&mf, img.as_ref(), &mut of).with_context(|| format!("image {k}, f32"))?;
        let pq = predict(&mq, img.as_ref(), &mut oq).with_context(|| format!("image {k}, int8"))?;
        for (key, vf) in &of.outputs {
            let Some(vq) = oq.outputs.get(key) else {
                continue;
            };
            let e = layer_err.entry(*key).or_insert((0.0, 0.0));
            for (a, b) in vf.iter().zip(vq.iter()) {
                e.0 = e.0.max(f64::from((a - b).abs()));
                e.1 = e.1.max(f64::from(a.abs()));
            }
        }
        iou.push(f64::from(metrics::iou_at(
            &pq.occupancy,
            threshold,
            &pf.occupancy,
            threshold,
        )));
        for (a, b) in pf.occupancy.iter().zip(pq.occupancy.iter()) {
            occ_err = occ_err.max(f64::from((a - b).abs()));
        }
        let r = metrics::rotation_error_deg(pf.pose.pose().rotation, pq.pose.pose().rotation);
        rot.push(f64::from(r));
        same += usize::from(pf.pose.best_index() == pq.pose.best_index());
        for (a, b) in pf.pose.hypotheses.iter().zip(pq.pose.hypotheses.iter()) {
            prob_err = prob_err.max(f64::from((a.probability - b.probability).abs()));
        }
    }
    let n = images.len().max(1) as f64;
    let rot32: Vec<f32> = rot.iter().map(|&r| r as f32).collect();
    let median = f64::from(metrics::median(&rot32));
    let config = mf.config();
    let layers = layer_err
        .into_iter()
        .map(|((net, layer), (max_abs_error, max_abs_value))| {
            let net_e = if net == 0 { Net::Shape } else { Net::Pose };
            let op = layers_of(config, net_e)
                .get(layer)
                .map(|(_, l)| format!("{:?}", l.op))
                .unwrap_or_default();
            LayerError {
                net: if net == 0 { "shape" } else { "pose" }.to_string(),
                layer,
                op,
                max_abs_error,
                max_abs_value,
            }
        })
        .collect();
    let agreement = Agreement {
        images: images.len(),
        threshold,
        mean_iou: iou.iter().sum::<f64>() / n,
        min_iou: iou.iter().copied().fold(1.0, f64::min),
        iou,
        max_occupancy_error: occ_err,
        median_rotation_error_deg: median,
        fraction_within_5_deg: rot.iter().filter(|&&r| r <= 5.0).count() as f64 / n,
        rotation_error_deg: rot,
        same_best_hypothesis: same as f64 / n,
        max_probability_error: prob_err,
    };
    Ok((layers, agreement))
}
