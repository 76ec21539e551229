//! The mean-shape baseline: the training split's mean voxels predicted for every image,
//! binarised at the threshold best on the validation split, scored on the evaluated split as a
//! network is. A network that learned only the category's average shape scores about this;
//! every IoU this project reports stands beside it.

use serde::{Deserialize, Serialize};

use crate::data::dataset::{Instance, Split};
use crate::metrics;

/// The thresholds searched, for networks and for this baseline alike: 0.05, 0.10, ..., 0.95.
pub fn thresholds() -> impl Iterator<Item = f32> {
    (1..20).map(|i| i as f32 * 0.05)
}

/// The mean-shape baseline's scores.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanShapeBaseline {
    /// Mean IoU on the evaluated split.
    pub iou: f32,
    /// Its binarisation threshold (best on the validation split).
    pub threshold: f32,
    /// Mean IoU on the validation split at that threshold.
    pub val_iou: f32,
    /// Training instances averaged.
    pub train_objects: usize,
}

/// The mean voxels of the training split's instances that have voxels (`None` when none has,
/// or when their grids differ in size).
pub fn mean_shape(instances: &[Instance]) -> Option<Vec<f32>> {
    let mut grids = instances
        .iter()
        .filter(|i| i.split == Split::Train)
        .filter_map(|i| i.voxels.as_deref());
    let first = grids.next()?;
    let mut sum: Vec<f64> = first.iter().map(|&v| f64::from(v)).collect();
    let mut n = 1usize;
    for g in grids {
        if g.len() != sum.len() {
            return None;
        }
        for (s, &v) in sum.iter_mut().zip(g) {
            *s += f64::from(v);
        }
        n += 1;
    }
    Some(sum.iter().map(|&s| (s / n as f64) as f32).collect())
}

/// Mean IoU of `shape` against every instance of `split` with voxels (`None` when none has).
/// Each object counts once: the baseline's prediction is the same for all its images, so this
/// equals the per-image mean of an evaluation with the same images per object.
fn split_iou(instances: &[Instance], split: Split, shape: &[f32], threshold: f32) -> Option<f32> {
    let ious: Vec<f32> = instances
        .iter()
        .filter(|i| i.split == split)
        .filter_map(|i| i.voxels.as_deref())
        .filter(|t| t.len() == shape.len())
        .map(|t| metrics::iou(shape, t, threshold))
        .collect();
    (!ious.is_empty()).then(|| ious.iter().sum::<f32>() / ious.len() as f32)
}

/// The baseline of a dataset's `instances` scored on `split` (`None` when the training, validation or evaluated
/// split has no voxels).
pub fn mean_shape_baseline(instances: &[Instance], split: Split) -> Option<MeanShapeBaseline> {
    let shape = mean_shape(instances)?;
    let (threshold, val_iou) = thresholds()
        .filter_map(|th| split_iou(instances, Split::Val, &shape, th).map(|v| (th, v)))
        .fold(None, |best: Option<(f32, f32)>, c| match best {
            Some(b) if b.1 >= c.1 => Some(b),
            _ => Some(c),
        })?;
    let train_objects = instances
        .iter()
        .filter(|i| i.split == Split::Train && i.voxels.is_some())
        .count();
    Some(MeanShapeBaseline {
        iou: split_iou(instances, split, &shape, threshold)?,
        threshold,
        val_iou,
        train_objects,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inst(split: Split, voxels: Option<Vec<f32>>) -> Instance {
        Instance {
            name: format!("{split:?}"),
            split,
            views: Vec::new(),
            voxels,
        }
    }

    #[test]
    fn the_mean_of_identical_shapes_scores_one() {
        let s = vec![1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let d = [
            inst(Split::Train, Some(s.clone())),
            inst(Split::Train, Some(s.clone())),
            inst(Split::Val, Some(s.clone())),
            inst(Split::Test, Some(s)),
        ];
        let b = mean_shape_baseline(&d, Split::Test).unwrap();
        assert_eq!((b.iou, b.val_iou, b.train_objects), (1.0, 1.0, 2));
    }

    #[test]
    fn the_threshold_is_chosen_on_validation_and_scored_on_test() {
        // Train: voxel 0 always full, voxel 1 in one of four shapes. Validation objects hold
        // only voxel 0, so the best threshold keeps voxel 0 and drops voxel 1 (mean 0.25).
        let a = vec![1.0, 1.0, 0.0, 0.0];
        let b = vec![1.0, 0.0, 0.0, 0.0];
        let d = [
            inst(Split::Train, Some(a.clone())),
            inst(Split::Train, Some(b.clone())),
            inst(Split::Train, Some(b.clone())),
            inst(Split::Train, Some(b.clone())),
            inst(Split::Val, Some(b.clone())),
            inst(Split::Test, Some(a)),
        ];
        let m = mean_shape_baseline(&d, Split::Test).unwrap();
        assert!(m.threshold > 0.25, "threshold {}", m.threshold);
        assert_eq!(m.val_iou, 1.0);
        assert_eq!(
            m.iou, 0.5,
            "the test object holds voxels 0 and 1; the mean shape only 0"
        );
    }

    #[test]
    fn no_voxels_no_baseline() {
        let d = [
            inst(Split::Train, None),
            inst(Split::Val, Some(vec![1.0])),
            inst(Split::Test, Some(vec![1.0])),
        ];
        assert_eq!(mean_shape_baseline(&d, Split::Test), None);
        let d = [
            inst(Split::Train, Some(vec![1.0])),
            inst(Split::Train, Some(vec![1.0, 0.0])),
        ];
        assert_eq!(
            mean_shape(&d),
            None,
            "grids of different sizes have no mean"
        );
    }
}
