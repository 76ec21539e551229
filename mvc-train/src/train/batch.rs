//! Drawing a training batch: `batch` instances, for each one view whose RGB goes to the shape
//! network and `views` distinct verification views (their RGB to the pose network, their depth or
//! mask as observations; the shape's own view may be among them, as in the original code).

use anyhow::{Result, bail};
use mvc_infer::consistency::Observation;
use mvc_infer::model::PIXEL_MAX;
use rand::{Rng, RngExt};

use super::config::{ObsKind, Supervision, TrainConfig};
use crate::data::dataset::{Dataset, Instance, Split, ViewData};

/// The training instances of a dataset, checked for what a setting needs.
pub struct TrainSet<'a> {
    /// The instances (the training split).
    pub instances: Vec<&'a Instance>,
    /// The observation kind.
    pub obs: ObsKind,
}

impl<'a> TrainSet<'a> {
    /// What the consistency loss compares `view` with: its depth or its mask (`obs`).
    pub fn observation<'v>(&self, view: &'v ViewData) -> Observation<'v> {
        match self.obs {
            ObsKind::Depth => Observation::Depth(view.depth.as_deref().unwrap_or(&[])),
            ObsKind::Mask => Observation::Mask(&view.mask),
        }
    }

    /// The training split of `data`, checked against `cfg`: at least two views per instance
    /// (one for multi-view settings is not enough) and at least `cfg.views`, depth images for
    /// depth observations, true poses for `gt-pose`, voxels for `3d`. `source` names the
    /// dataset in errors.
    ///
    /// # Errors
    /// When no instance is usable, naming the first problem.
    pub fn new(data: &'a Dataset, cfg: &TrainConfig, source: &str) -> Result<TrainSet<'a>> {
        let instances: Vec<&Instance> = data
            .instances
            .iter()
            .filter(|i| i.split == Split::Train)
            .collect();
        if instances.is_empty() {
            bail!("{source}: no training instances");
        }
        for inst in &instances {
            let problem = if cfg.supervision != Supervision::ThreeD && inst.views.len() < 2 {
                Some("has fewer than 2 views")
            } else if inst.views.is_empty() {
                Some("has no views")
            } else if cfg.obs == ObsKind::Depth
                && cfg.supervision != Supervision::ThreeD
                && inst.views.iter().any(|v| v.depth.is_none())
            {
                Some("has no depth images (use --obs mask)")
            } else if cfg.supervision == Supervision::GtPose
                && inst.views.iter().any(|v| v.true_pose.is_none())
            {
                Some("has no true poses (gt-pose needs them)")
            } else if cfg.supervision == Supervision::ThreeD && inst.voxels.is_none() {
                Some("has no voxels (3d needs them)")
            } else {
                None
            };
            if let Some(p) = problem {
                bail!("{source}: instance {} {p}", inst.name);
            }
        }
        // Verification views are drawn without repeats: not more than an instance has.
        if cfg.supervision != Supervision::ThreeD
            && let Some(few) = instances.iter().min_by_key(|i| i.views.len())
            && cfg.views > few.views.len()
        {
            bail!(
                "--views {}: more than the {} views instance {} of {source} has (use --views {} or fewer)",
                cfg.views,
                few.views.len(),
                few.name,
                few.views.len()
            );
        }
        Ok(TrainSet {
            instances,
            obs: cfg.obs,
        })
    }
}

/// One drawn batch: indices into the set and its views.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Batch {
    /// For each slot `b`: the instance index and the view whose RGB the shape network sees.
    pub shapes: Vec<(usize, usize)>,
    /// The verification views `(slot b, view index)`, grouped by slot in order.
    pub views: Vec<(usize, usize)>,
}

/// Draws a batch of `batch` instances (with replacement) with up to `views` verification
/// views each (all of an instance's views if it has fewer).
pub fn draw(set: &TrainSet<'_>, batch: usize, views: usize, rng: &mut impl Rng) -> Batch {
    let mut shapes = Vec::with_capacity(batch);
    let mut verification = Vec::with_capacity(batch * views);
    for b in 0..batch {
        let i = rng.random_range(0..set.instances.len());
        let n = set.instances[i].views.len();
        shapes.push((i, rng.random_range(0..n)));
        // A partial Fisher-Yates shuffle picks distinct views.
        let mut order: Vec<usize> = (0..n).collect();
        for k in 0..views.min(n) {
            let j = rng.random_range(k..n);
            order.swap(k, j);
            verification.push((b, order[k]));
        }
    }
    Batch {
        shapes,
        views: verification,
    }
}

/// Appends a view's RGB (HWC bytes) as `(3, H, W)` values in [0, 1] (`pixel / PIXEL_MAX`,
/// the normalisation a blob records, [`mvc_infer::model::INPUT_SCALE`]).
pub fn push_chw(out: &mut Vec<f32>, view: &ViewData) {
    let hw = view.rgb.len() / 3;
    for c in 0..3 {
        out.extend((0..hw).map(|p| f32::from(view.rgb[3 * p + c]) / PIXEL_MAX));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::procedural::Category;
    use crate::data::synth::{self, SynthConfig};

    #[test]
    fn batches_are_distinct_views_of_drawn_instances() {
        let mut cfg = SynthConfig::new(Category::Chair, 6, 3);
        cfg.view.views = 4;
        cfg.view.supersample = 1;
        let data = synth::dataset(&cfg).unwrap();
        let tc = TrainConfig::new(Supervision::NoRot, ObsKind::Depth);
        let set = TrainSet::new(&data, &tc, "test").unwrap();
        let mut rng = crate::train::rng::seeded(1);
        let b = draw(&set, 8, 3, &mut rng);
        assert_eq!((b.shapes.len(), b.views.len()), (8, 24));
        for slot in 0..8 {
            let mut vs: Vec<usize> = b
                .views
                .iter()
                .filter(|v| v.0 == slot)
                .map(|v| v.1)
                .collect();
            vs.sort();
            vs.dedup();
            assert_eq!(vs.len(), 3);
        }
        let mut again = crate::train::rng::seeded(1);
        assert_eq!(draw(&set, 8, 3, &mut again), b);
        let mut img = Vec::new();
        push_chw(&mut img, &set.instances[0].views[0]);
        assert_eq!(img.len(), 3 * 64 * 64);
        assert!(img.iter().all(|v| (0.0..=1.0).contains(v)));
    }
}
