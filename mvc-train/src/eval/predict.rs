//! What the evaluation evaluates: anything that maps RGB images to occupancy grids and poses.
//! A training run's checkpoint (the trainer's networks in evaluation mode) and a `.mvc` weights
//! blob (through `mvc-infer`, int8 or f32) both are.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use mvc_infer::geometry::{DEFAULT_DISTANCE, Pose, Quat, Vec3};
use mvc_infer::model::{Model, ModelConfig, Precision};
use mvc_infer::{pose, shape};
use rayon::prelude::*;

use crate::checkpoint;
use crate::data::dataset::ViewData;
use crate::nn::Mode;
use crate::train::batch::push_chw;
use crate::train::hypotheses::most_probable;
use crate::train::trainer::Trainer;

/// A predicted pose: the most probable hypothesis, and all of them.
#[derive(Clone, Debug, PartialEq)]
pub struct PosePrediction {
    /// The most probable hypothesis' pose.
    pub pose: Pose,
    /// Whether the translation was predicted (otherwise it is the default `(0, 0, 4)`).
    pub translation_predicted: bool,
    /// Every hypothesis: azimuth, elevation (radians) and probability.
    pub hypotheses: Vec<(f32, f32, f32)>,
}

/// Maps images to shapes and poses.
pub trait Predictor {
    /// A short description for reports (e.g. "checkpoint", "int8 blob").
    fn name(&self) -> String;
    /// The side of the occupancy grids.
    fn grid_size(&self) -> usize;
    /// The occupancy grid (`G^3`, grid layout) of each view's RGB.
    fn shapes(&mut self, views: &[&ViewData]) -> Result<Vec<Vec<f32>>>;
    /// The pose of each view's RGB.
    fn poses(&mut self, views: &[&ViewData]) -> Result<Vec<PosePrediction>>;
}

/// The networks of a training checkpoint, in evaluation mode (BatchNorm running statistics).
pub struct CheckpointPredictor {
    trainer: Trainer,
}

impl CheckpointPredictor {
    /// Loads `checkpoint.safetensors` of a run folder (or a checkpoint file).
    ///
    /// # Errors
    /// If the checkpoint cannot be read or is not a trainer's.
    pub fn open(path: &Path) -> Result<CheckpointPredictor> {
        let path = if path.is_dir() {
            path.join(crate::train::run::CHECKPOINT)
        } else {
            path.to_path_buf()
        };
        let ck = checkpoint::load(&path)?;
        Ok(CheckpointPredictor {
            trainer: Trainer::from_checkpoint(&ck, &path)?,
        })
    }

    /// The wrapped trainer.
    pub fn trainer(&self) -> &Trainer {
        &self.trainer
    }
}

/// Batches of at most this many images go through a network at once.
const CHUNK: usize = 32;

impl Predictor for CheckpointPredictor {
    fn name(&self) -> String {
        format!("checkpoint at iteration {}", self.trainer.iteration())
    }

    fn grid_size(&self) -> usize {
        self.trainer.shape_net().config().grid_size()
    }

    fn shapes(&mut self, views: &[&ViewData]) -> Result<Vec<Vec<f32>>> {
        let mut out = Vec::with_capacity(views.len());
        for chunk in views.chunks(CHUNK) {
            let mut images = Vec::new();
            chunk.iter().for_each(|v| push_chw(&mut images, v));
            let occ = self
                .trainer
                .shape_net_mut()
                .forward(&images, chunk.len(), Mode::Eval)?;
            let g3 = occ.len() / chunk.len();
            out.extend(occ.chunks(g3).map(<[f32]>::to_vec));
        }
        Ok(out)
    }

    fn poses(&mut self, views: &[&ViewData]) -> Result<Vec<PosePrediction>> {
        let mut out = Vec::with_capacity(views.len());
        for chunk in views.chunks(CHUNK) {
            let mut images = Vec::new();
            chunk.iter().for_each(|v| push_chw(&mut images, v));
            let p = self
                .trainer
                .pose_net_mut()
                .forward(&images, chunk.len(), Mode::Eval)?;
            let k = p.probabilities.len() / chunk.len();
            for j in 0..chunk.len() {
                let hyps: Vec<(f32, f32, f32)> = (0..k)
                    .map(|h| {
                        (
                            p.azimuth[j * k + h],
                            p.elevation[j * k + h],
                            p.probabilities[j * k + h],
                        )
                    })
                    .collect();
                let probs: Vec<f32> = hyps.iter().map(|h| h.2).collect();
                let best = hyps[most_probable(&probs)];
                let translation = p
                    .translation
                    .map_or(Vec3::new(0.0, 0.0, DEFAULT_DISTANCE), |t| {
                        Vec3::new(t[3 * j], t[3 * j + 1], t[3 * j + 2])
                    });
                out.push(PosePrediction {
                    pose: Pose {
                        rotation: Quat::from_azimuth_elevation(best.0, best.1),
                        translation,
                    },
                    translation_predicted: p.translation.is_some(),
                    hypotheses: hyps,
                });
            }
        }
        Ok(out)
    }
}

/// A `.mvc` weights blob, run through `mvc-infer` exactly as a device runs it (f32 or int8,
/// one arena per thread).
pub struct BlobPredictor {
    bytes: Vec<u8>,
    name: String,
}

impl BlobPredictor {
    /// Reads and validates a blob.
    ///
    /// # Errors
    /// If the file cannot be read or is not a valid blob (naming the file).
    pub fn open(path: &Path) -> Result<BlobPredictor> {
        let bytes =
            std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
        let model = Model::parse(&bytes).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let name = format!(
            "{} blob {}",
            precision_name(model.precision()),
            path.display()
        );
        Ok(BlobPredictor { bytes, name })
    }

    fn model(&self) -> Result<Model<'_>> {
        Model::parse(&self.bytes).map_err(|e| anyhow!("{}: {e}", self.name))
    }

    /// The blob's config.
    pub fn config(&self) -> Result<ModelConfig> {
        Ok(*self.model()?.config())
    }
}

fn precision_name(p: Precision) -> &'static str {
    match p {
        Precision::F32 => "f32",
        Precision::Int8 => "int8",
    }
}

impl Predictor for BlobPredictor {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn grid_size(&self) -> usize {
        self.model().map_or(32, |m| m.config().net.grid_size())
    }

    fn shapes(&mut self, views: &[&ViewData]) -> Result<Vec<Vec<f32>>> {
        let model = self.model()?;
        let g = model.config().net.grid_size();
        let n = model.arena_len();
        views
            .par_iter()
            .map_init(
                || (vec![0.0f32; n], vec![0i16; n], vec![0u8; g * g * g]),
                |(af, ai, bytes), v| -> Result<Vec<f32>> {
                    let mut occ = vec![0.0f32; g * g * g];
                    match model.precision() {
                        Precision::F32 => shape::predict_f32(&model, &v.rgb, af, &mut occ),
                        Precision::Int8 => shape::predict_int8(&model, &v.rgb, ai, bytes)
                            .map(|()| shape::occupancy_to_f32(bytes, &mut occ)),
                    }
                    .map_err(|e| anyhow!("shape inference: {e}"))?;
                    Ok(occ)
                },
            )
            .collect()
    }

    fn poses(&mut self, views: &[&ViewData]) -> Result<Vec<PosePrediction>> {
        let model = self.model()?;
        let config = *model.config();
        let n = model.arena_len();
        views
            .par_iter()
            .map_init(
                || (vec![0.0f32; n], vec![0i16; n]),
                |(af, ai), v| -> Result<PosePrediction> {
                    let p = match model.precision() {
                        Precision::F32 => pose::predict_f32(&model, &v.rgb, af),
                        Precision::Int8 => {
                            pose::predict_int8(&model, &v.rgb, ai).map(|f| f.to_prediction(&config))
                        }
                    }
                    .map_err(|e| anyhow!("pose inference: {e}"))?;
                    Ok(PosePrediction {
                        pose: p.pose(),
                        translation_predicted: config.net.predict_translation,
                        hypotheses: p
                            .hypotheses
                            .iter()
                            .map(|h| (h.azimuth, h.elevation, h.probability))
                            .collect(),
                    })
                },
            )
            .collect()
    }
}
