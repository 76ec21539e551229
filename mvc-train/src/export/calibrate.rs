//! Calibration and comparison runs through `mvc-infer`: observers that record each layer's
//! output range (f32 path) or its whole output (either path, dequantized), and helpers that
//! run both networks on an image.

use std::collections::HashMap;

use anyhow::{Result, anyhow};
use mvc_infer::forward::Observer;
use mvc_infer::model::{Model, Net, Precision, Role};
use mvc_infer::pose::PosePrediction;
use mvc_infer::{pose, shape};

/// Records the `[min, max]` of every layer's f32 output, per network, keyed by layer index.
#[derive(Debug, Default)]
pub struct RangeObserver {
    /// Shape network ranges.
    pub shape: HashMap<usize, (f64, f64)>,
    /// Pose network ranges.
    pub pose: HashMap<usize, (f64, f64)>,
}

impl Observer for RangeObserver {
    fn f32(&mut self, net: Net, layer: usize, _offset: usize, values: &[f32]) {
        let map = match net {
            Net::Shape => &mut self.shape,
            Net::Pose => &mut self.pose,
        };
        let e = map
            .entry(layer)
            .or_insert((f64::INFINITY, f64::NEG_INFINITY));
        for &v in values {
            e.0 = e.0.min(f64::from(v));
            e.1 = e.1.max(f64::from(v));
        }
    }
}

/// Records every layer's whole output as f32 (int8 values multiplied by their scale).
#[derive(Debug, Default)]
pub struct CaptureObserver {
    /// Output values per (network code, layer), in the kernel layout.
    pub outputs: HashMap<(u8, usize), Vec<f32>>,
    /// Scale of each int8 layer's stored values.
    pub scales: HashMap<(u8, usize), f32>,
}

impl CaptureObserver {
    /// An observer for `model` (for int8, it reads every layer's output scale; a max pooling
    /// layer has its input's).
    pub fn new(model: &Model<'_>) -> CaptureObserver {
        let mut scales = HashMap::new();
        if model.precision() == Precision::Int8 {
            for net in [Net::Shape, Net::Pose] {
                let n = super::pack::layers_of(model.config(), net).len();
                let mut last = 1.0;
                for i in 0..n {
                    if let Some(t) = model.tensor(net, i, Role::OutputScale) {
                        last = t.f32_at(0);
                    }
                    scales.insert((net.code(), i), last);
                }
            }
        }
        CaptureObserver {
            outputs: HashMap::new(),
            scales,
        }
    }

    fn store(&mut self, key: (u8, usize), offset: usize, values: impl Iterator<Item = f32>) {
        let v = self.outputs.entry(key).or_default();
        for (k, x) in values.enumerate() {
            if v.len() <= offset + k {
                v.resize(offset + k + 1, 0.0);
            }
            v[offset + k] = x;
        }
    }
}

impl Observer for CaptureObserver {
    fn f32(&mut self, net: Net, layer: usize, offset: usize, values: &[f32]) {
        self.store((net.code(), layer), offset, values.iter().copied());
    }
    fn int8(&mut self, net: Net, layer: usize, offset: usize, values: &[i16]) {
        let s = self
            .scales
            .get(&(net.code(), layer))
            .copied()
            .unwrap_or(1.0);
        self.store(
            (net.code(), layer),
            offset,
            values.iter().map(|&v| f32::from(v) * s),
        );
    }
}

/// What one image gives through a model: the occupancy in `[0, 1]` and the pose.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// `G^3` occupancy values.
    pub occupancy: Vec<f32>,
    /// The pose.
    pub pose: PosePrediction,
}

/// Runs both networks of `model` (either precision) on an image, reporting to `obs`.
///
/// # Errors
/// When the image does not fit the model or inference fails.
pub fn predict(model: &Model<'_>, image: &[u8], obs: &mut dyn Observer) -> Result<Prediction> {
    let g = model.config().net.grid_size();
    let mut occupancy = vec![0.0f32; g * g * g];
    let err = |e: mvc_infer::Error| anyhow!("inference: {e}");
    let pose = match model.precision() {
        Precision::F32 => {
            let mut arena = vec![0.0f32; model.arena_len()];
            shape::predict_f32_observed(model, image, &mut arena, &mut occupancy, obs)
                .map_err(err)?;
            pose::predict_f32_observed(model, image, &mut arena, obs).map_err(err)?
        }
        Precision::Int8 => {
            let mut arena = vec![0i16; model.arena_len()];
            let mut bytes = vec![0u8; g * g * g];
            shape::predict_int8_observed(model, image, &mut arena, &mut bytes, obs).map_err(err)?;
            shape::occupancy_to_f32(&bytes, &mut occupancy);
            pose::predict_int8_observed(model, image, &mut arena, obs)
                .map_err(err)?
                .to_prediction(model.config())
        }
    };
    Ok(Prediction { occupancy, pose })
}
