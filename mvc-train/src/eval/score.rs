//! Scoring a predictor on a dataset split, as the paper does: the frame alignment on the first
//! 8 validation images, the binarisation threshold that is best on the validation split (2
//! images per object), then on the evaluated split (2 images per object) the mean IoU, the
//! rotation error (Acc_pi/6 and the median) and the translation error where it is predicted.

use std::path::Path;

use anyhow::{Result, bail};
use mvc_infer::geometry::Quat;
use serde::{Deserialize, Serialize};

use super::align::{self, Alignment};
use super::baseline::{self, MeanShapeBaseline};
use super::bootstrap::{self, Intervals};
use super::predict::{PosePrediction, Predictor};
use crate::data::dataset::{Dataset, Instance, Split, ViewData};
use crate::metrics;

/// Whether to search for the frame alignment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum AlignMode {
    /// Search (the learned frame is arbitrary).
    Search,
    /// The identity (the model was trained in the ground-truth frame: 3d or gt-pose).
    None,
}

/// Evaluation settings.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalOptions {
    /// The split scored (test by default).
    pub split: Split,
    /// Images scored per object (the paper: 2).
    pub images_per_object: usize,
    /// Validation images the alignment is found on (the paper: 8).
    pub alignment_images: usize,
    /// The frame alignment.
    pub align: AlignMode,
    /// Whether the pose is scored (not for 3-D supervision, whose pose network is untrained).
    pub score_pose: bool,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            split: Split::Test,
            images_per_object: 2,
            alignment_images: 8,
            align: AlignMode::Search,
            score_pose: true,
        }
    }
}

/// The scores of one image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageScore {
    /// Instance name.
    pub instance: String,
    /// View index.
    pub view: usize,
    /// IoU at the chosen threshold, after alignment.
    pub iou: f32,
    /// Geodesic rotation error, degrees, after alignment.
    pub rotation_error_deg: Option<f32>,
    /// Distance between predicted and true translation, grid units.
    pub translation_error: Option<f32>,
    /// True azimuth and elevation, degrees.
    pub true_azimuth_elevation_deg: Option<(f32, f32)>,
    /// Predicted (aligned) azimuth and elevation, degrees.
    pub predicted_azimuth_elevation_deg: Option<(f32, f32)>,
}

/// What `metrics.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// What was evaluated.
    pub model: String,
    /// The dataset folder.
    pub data: String,
    /// The split scored.
    pub split: Split,
    /// Objects scored.
    pub objects: usize,
    /// Images scored.
    pub images: usize,
    /// Mean IoU.
    pub iou: f32,
    /// The binarisation threshold (best mean IoU on the validation split).
    pub threshold: f32,
    /// Mean IoU on the validation split at that threshold.
    pub val_iou: f32,
    /// The mean-shape baseline on the same split (`None` without training voxels, and in
    /// metrics written before it existed).
    #[serde(default)]
    pub baseline: Option<MeanShapeBaseline>,
    /// Fraction of rotation errors under 30 degrees.
    pub acc_pi_6: Option<f32>,
    /// Median rotation error, degrees.
    pub median_rotation_error_deg: Option<f32>,
    /// Mean translation error, when the translation is predicted.
    pub mean_translation_error: Option<f32>,
    /// Bootstrap confidence intervals over objects of the IoU, Acc_pi/6 and the median
    /// rotation error (`None` in metrics written before they existed).
    #[serde(default)]
    pub intervals: Option<Intervals>,
    /// The frame alignment `[w, x, y, z]` (predicted frame to ground truth).
    pub alignment: [f32; 4],
    /// Mean soft IoU of the alignment set, aligned and not.
    pub alignment_score: (f32, f32),
    /// Every image.
    pub per_image: Vec<ImageScore>,
}

/// The views scored of an instance: its first `n`.
fn scored_views(inst: &Instance, n: usize) -> impl Iterator<Item = (usize, &ViewData)> {
    inst.views.iter().enumerate().take(n)
}

fn check(d: &Dataset, dir: &Path, what: Split) -> Result<()> {
    let insts: Vec<_> = d.instances.iter().filter(|i| i.split == what).collect();
    if insts.is_empty() {
        bail!("{}: no {what:?} instances to evaluate on", dir.display());
    }
    if let Some(i) = insts.iter().find(|i| i.voxels.is_none()) {
        bail!(
            "{}: instance {} has no ground-truth voxels; evaluation needs them",
            dir.display(),
            i.name
        );
    }
    Ok(())
}

/// Predicts and aligns the shapes of `views`.
fn aligned_shapes(p: &mut dyn Predictor, views: &[&ViewData], a: &Quat) -> Result<Vec<Vec<f32>>> {
    let g = p.grid_size();
    Ok(p.shapes(views)?
        .iter()
        .map(|s| align::rotate_grid(s, g, a))
        .collect())
}

/// Scores `predictor` on the dataset in `dir`.
///
/// # Errors
/// If the dataset lacks what evaluation needs (validation and evaluated instances with voxels)
/// or a prediction fails.
pub fn evaluate(predictor: &mut dyn Predictor, dir: &Path, opts: &EvalOptions) -> Result<Metrics> {
    let (data, summary) = Dataset::load(dir, None)?;
    if !summary.skipped.is_empty() {
        eprintln!("{summary}");
    }
    check(&data, dir, Split::Val)?;
    check(&data, dir, opts.split)?;
    let val: Vec<&Instance> = data
        .instances
        .iter()
        .filter(|i| i.split == Split::Val)
        .collect();
    let eval: Vec<&Instance> = data
        .instances
        .iter()
        .filter(|i| i.split == opts.split)
        .collect();
    let g = predictor.grid_size();
    let truth = |i: &Instance| i.voxels.clone().unwrap_or_default();

    // 1. The frame alignment, on the first validation images.
    let set: Vec<&Instance> = val.iter().take(opts.alignment_images).copied().collect();
    let set_views: Vec<&ViewData> = set.iter().map(|i| &i.views[0]).collect();
    let alignment = match opts.align {
        AlignMode::Search => {
            let preds = predictor.shapes(&set_views)?;
            let truths: Vec<Vec<f32>> = set.iter().map(|i| truth(i)).collect();
            align::find_alignment(&preds, &truths, g)
        }
        AlignMode::None => Alignment {
            rotation: Quat::IDENTITY,
            score: f32::NAN,
            identity_score: f32::NAN,
        },
    };
    let a = alignment.rotation;

    // 2. The threshold that is best on the validation split.
    let mut val_views = Vec::new();
    let mut val_truth = Vec::new();
    for inst in &val {
        for (_, v) in scored_views(inst, opts.images_per_object) {
            val_views.push(v);
            val_truth.push(truth(inst));
        }
    }
    let val_shapes = aligned_shapes(predictor, &val_views, &a)?;
    let thresholds: Vec<f32> = baseline::thresholds().collect();
    let mean_iou = |shapes: &[Vec<f32>], truths: &[Vec<f32>], th: f32| {
        shapes
            .iter()
            .zip(truths)
            .map(|(s, t)| metrics::iou(s, t, th))
            .sum::<f32>()
            / shapes.len().max(1) as f32
    };
    let (threshold, val_iou) = thresholds
        .iter()
        .map(|&th| (th, mean_iou(&val_shapes, &val_truth, th)))
        .fold(
            (0.5, f32::NEG_INFINITY),
            |b, c| if c.1 > b.1 { c } else { b },
        );

    // 3. The evaluated split.
    let mut views = Vec::new();
    let mut owners = Vec::new();
    for inst in &eval {
        for (k, v) in scored_views(inst, opts.images_per_object) {
            views.push(v);
            owners.push((*inst, k));
        }
    }
    let shapes = aligned_shapes(predictor, &views, &a)?;
    let poses: Vec<Option<PosePrediction>> = if opts.score_pose {
        predictor.poses(&views)?.into_iter().map(Some).collect()
    } else {
        vec![None; views.len()]
    };
    let mut per_image = Vec::with_capacity(views.len());
    for (((inst, k), shape), (view, pose)) in
        owners.iter().zip(&shapes).zip(views.iter().zip(&poses))
    {
        let iou = metrics::iou(shape, inst.voxels.as_deref().unwrap_or(&[]), threshold);
        let (mut rot, mut trans, mut t_ae, mut p_ae) = (None, None, None, None);
        if let (Some(p), Some(t)) = (pose, view.true_pose) {
            let r = align::align_rotation(&a, p.pose.rotation);
            rot = Some(metrics::rotation_error_deg(r, t.rotation));
            if p.translation_predicted {
                trans = Some((p.pose.translation - t.translation).norm());
            }
            let deg = |(x, y): (f32, f32)| (x.to_degrees(), y.to_degrees());
            t_ae = Some(deg(t.rotation.azimuth_elevation()));
            p_ae = Some(deg(r.azimuth_elevation()));
        }
        per_image.push(ImageScore {
            instance: inst.name.clone(),
            view: *k,
            iou,
            rotation_error_deg: rot,
            translation_error: trans,
            true_azimuth_elevation_deg: t_ae,
            predicted_azimuth_elevation_deg: p_ae,
        });
    }
    let errors: Vec<f32> = per_image
        .iter()
        .filter_map(|s| s.rotation_error_deg)
        .collect();
    let trans: Vec<f32> = per_image
        .iter()
        .filter_map(|s| s.translation_error)
        .collect();
    let n = per_image.len();
    Ok(Metrics {
        model: predictor.name(),
        data: dir.display().to_string(),
        split: opts.split,
        objects: eval.len(),
        images: n,
        iou: per_image.iter().map(|s| s.iou).sum::<f32>() / n.max(1) as f32,
        threshold,
        val_iou,
        baseline: baseline::mean_shape_baseline(&data.instances, opts.split),
        acc_pi_6: (!errors.is_empty()).then(|| metrics::accuracy_pi_6(&errors)),
        median_rotation_error_deg: (!errors.is_empty()).then(|| metrics::median(&errors)),
        mean_translation_error: (!trans.is_empty())
            .then(|| trans.iter().sum::<f32>() / trans.len() as f32),
        intervals: bootstrap::intervals(
            &per_image,
            bootstrap::RESAMPLES,
            bootstrap::LEVEL,
            bootstrap::SEED,
        ),
        alignment: a.to_array(),
        alignment_score: (alignment.score, alignment.identity_score),
        per_image,
    })
}
