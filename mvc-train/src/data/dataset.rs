//! The dataset on disk (documented for users in `docs/DATA.md`) and in memory.
//!
//! ```text
//! DIR/dataset.json                 Meta: source, category, sizes, intrinsics, generator, splits,
//!                                  provenance
//! DIR/<instance>/rgb_<k>.png       64x64 RGB, object on white
//! DIR/<instance>/depth_<k>.png     32x32 16-bit grey, round(depth * 1000); or depth_<k>.npy f32
//! DIR/<instance>/mask_<k>.png      32x32 8-bit grey, 255 object, 0 background
//! DIR/<instance>/camera_<k>.json   the observation's intrinsics only (no pose)
//! DIR/<instance>/voxels.npy        (G, G, G) f32 0/1, [z][y][x]        ground truth
//! DIR/<instance>/truth/poses.json  the true pose of every view          ground truth
//! ```
//! Ground truth (voxels and poses) is kept apart from what a multi-view learner may read:
//! only evaluation and the 3-D / ground-truth-pose control settings open it. [`Dataset::load`]
//! reads a whole split into memory in parallel; a bad instance is skipped with an error naming
//! its file, and the [`LoadSummary`] says how many were skipped and why. The files of one
//! instance are written and read by [`crate::data::instance_files`].

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use mvc_infer::geometry::{Intrinsics, Pose};
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use super::instance_files::{
    DepthFormat, PosesJson, poses_path, read_instance, write_instance,
};
use super::rng::{self, Purpose};
pub use super::summary::{
    Converted, LoadSummary, Skipped, WriteSummary, finish, gather, splits_of,
};
use crate::camera::IntrinsicsJson;
use crate::io;

/// The `format` field of every `dataset.json`.
pub const FORMAT: &str = "mvc-dataset";
/// The version of the layout described here.
pub const VERSION: u32 = 1;
/// Fractions of the instances in the train, validation and test splits.
pub const SPLIT_FRACTIONS: [f64; 3] = [0.7, 0.1, 0.2];

/// A split of the instances.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training instances (70%).
    Train,
    /// Validation instances (10%): thresholds and the frame alignment of the evaluation.
    Val,
    /// Test instances (20%).
    Test,
}

/// The splits of `n` instances: a permutation drawn from `seed`, its first 70% train, the next
/// 10% validation, the rest test (rounded to the nearest instance).
pub fn assign_splits(n: usize, seed: u64) -> Vec<Split> {
    let mut order: Vec<usize> = (0..n).collect();
    order.shuffle(&mut rng::stream(seed, Purpose::Split, 0));
    let n_train = (n as f64 * SPLIT_FRACTIONS[0]).round() as usize;
    let n_val = ((n as f64 * (SPLIT_FRACTIONS[0] + SPLIT_FRACTIONS[1])).round() as usize)
        .saturating_sub(n_train);
    let mut out = vec![Split::Test; n];
    for (rank, &i) in order.iter().enumerate() {
        out[i] = if rank < n_train {
            Split::Train
        } else if rank < n_train + n_val {
            Split::Val
        } else {
            Split::Test
        };
    }
    out
}

/// The instance names of each split, as stored in `dataset.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Splits {
    /// Training instances.
    pub train: Vec<String>,
    /// Validation instances.
    pub val: Vec<String>,
    /// Test instances.
    pub test: Vec<String>,
}

impl Splits {
    /// The names of `split`.
    pub fn names(&self, split: Split) -> &[String] {
        match split {
            Split::Train => &self.train,
            Split::Val => &self.val,
            Split::Test => &self.test,
        }
    }

    /// Adds `name` to `split`.
    pub fn push(&mut self, split: Split, name: String) {
        match split {
            Split::Train => self.train.push(name),
            Split::Val => self.val.push(name),
            Split::Test => self.test.push(name),
        }
    }
}

/// How the views were made (recorded for reproducibility; readers need not use it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Generator {
    /// The seed everything was drawn from.
    pub seed: u64,
    /// Views per instance.
    pub views: usize,
    /// Camera elevation range, degrees (azimuth is uniform in [0, 360)).
    pub elevation_deg: [f32; 2],
    /// Camera distance to the object's origin.
    pub distance: f32,
    /// Half-range of the random translation per axis (0: the translation is known).
    pub translation_range: f32,
    /// RGB supersampling factor per axis.
    pub supersample: usize,
    /// Anything else the source adds (up axis, input folder, ...).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub extra: BTreeMap<String, String>,
}

/// The contents of `dataset.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// Always [`FORMAT`].
    pub format: String,
    /// The layout version, [`VERSION`].
    pub version: u32,
    /// Where the data came from: `synth`, `meshes` or `photos`.
    pub source: String,
    /// The object category (`chair`, `car`, `airplane`, or a user's name).
    pub category: String,
    /// Side of the RGB images, pixels.
    pub rgb_size: usize,
    /// The default intrinsics of the depth and mask images (each view's `camera_k.json` rules).
    pub intrinsics: IntrinsicsJson,
    /// Side `G` of the ground-truth voxel grids.
    pub grid_size: usize,
    /// Depth PNGs hold `round(depth * depth_png_scale)`.
    pub depth_png_scale: f32,
    /// Depth of pixels that see no object.
    pub background_depth: f32,
    /// How the views were made, when generated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<Generator>,
    /// The instances of each split.
    pub splits: Splits,
    /// Where each instance came from (by instance name), for converted and merged datasets.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub provenance: BTreeMap<String, Provenance>,
}

/// Where one instance of a dataset came from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The source file (a mesh), or the dataset folder it was merged from.
    pub source: String,
    /// How the source was turned into the shape frame (`up=+z front=-y`, `rotate=...`).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub orientation: String,
    /// The datasets it was merged from, oldest first (empty unless merged).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<String>,
    /// Its name in the dataset it was merged from, when the merge renamed it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub renamed_from: Option<String>,
}

/// One view of an instance, in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewData {
    /// `(H, W, 3)` RGB bytes as in the PNG (64 x 64 by default).
    pub rgb: Vec<u8>,
    /// `(h, w)` camera-frame depth, row-major (32 x 32 by default); `None` for photo sets.
    pub depth: Option<Vec<f32>>,
    /// `(h, w)` foreground mask, 1 = object, row-major.
    pub mask: Vec<f32>,
    /// The camera of the depth and mask images (the RGB is the same camera at its size).
    pub intrinsics: Intrinsics,
    /// The true pose (ground truth), when known.
    pub true_pose: Option<Pose>,
}

/// One object instance: its views and, when known, its ground-truth voxels.
#[derive(Clone, Debug, PartialEq)]
pub struct Instance {
    /// The folder name.
    pub name: String,
    /// Its split.
    pub split: Split,
    /// Its views.
    pub views: Vec<ViewData>,
    /// `(G, G, G)` occupancy, `[z][y][x]`, 0 or 1; `None` for photo sets.
    pub voxels: Option<Vec<f32>>,
}

/// A dataset in memory.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The `dataset.json` contents.
    pub meta: Meta,
    /// The loaded instances, in `dataset.json` order (train, val, test).
    pub instances: Vec<Instance>,
}

/// Reads and checks `dataset.json` of the dataset in `dir`: its format and version, a grid of
/// at least 2 cells a side, valid intrinsics, a `depth_png_scale` and `background_depth`
/// the readers can honour (finite and above 0), and instance names that are folder names
/// (a name such as `../x` or `/home` would read outside the dataset).
///
/// # Errors
/// When the file is missing or invalid, naming it and the field.
pub fn read_meta(dir: &Path) -> Result<Meta> {
    let meta_path = dir.join("dataset.json");
    let bytes = std::fs::read(&meta_path)
        .with_context(|| format!("{}: cannot read", meta_path.display()))?;
    parse_meta(&bytes, &meta_path)
}

/// Parses and checks a `dataset.json` held in memory, as [`read_meta`]; `meta_path` names it
/// in errors.
///
/// # Errors
/// As [`read_meta`].
pub fn parse_meta(bytes: &[u8], meta_path: &Path) -> Result<Meta> {
    let meta: Meta = io::parse_json(bytes, meta_path)?;
    if meta.format != FORMAT {
        bail!(
            "{}: format is '{}', expected '{FORMAT}'",
            meta_path.display(),
            meta.format
        );
    }
    if meta.version > VERSION {
        bail!(
            "{}: version {} is newer than this program's {VERSION}",
            meta_path.display(),
            meta.version
        );
    }
    if meta.grid_size < 2 {
        bail!("{}: grid_size must be at least 2", meta_path.display());
    }
    meta.intrinsics.to_intrinsics(meta_path)?;
    for (name, v) in [
        ("depth_png_scale", meta.depth_png_scale),
        ("background_depth", meta.background_depth),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!(
                "{}: {name} is {v}; it must be a finite number above 0",
                meta_path.display()
            );
        }
    }
    for split in [Split::Train, Split::Val, Split::Test] {
        for name in meta.splits.names(split) {
            let mut parts = Path::new(name).components();
            let plain = matches!(
                (parts.next(), parts.next()),
                (Some(std::path::Component::Normal(_)), None)
            );
            if !plain || name.contains(['/', '\\']) {
                bail!(
                    "{}: instance name {name:?} is not a folder name (no '/', '\\', '..' or absolute paths)",
                    meta_path.display()
                );
            }
        }
    }
    Ok(meta)
}

impl Dataset {
    /// Loads the instances of `split` (all splits for `None`) of the dataset in `dir` into
    /// memory, in parallel. Bad instances are skipped and listed in the summary.
    ///
    /// # Errors
    /// When `dataset.json` is missing or invalid (instances' errors are skipped instead).
    pub fn load(dir: &Path, split: Option<Split>) -> Result<(Dataset, LoadSummary)> {
        let meta = read_meta(dir)?;
        let wanted: Vec<(Split, &String)> = [Split::Train, Split::Val, Split::Test]
            .into_iter()
            .filter(|s| split.is_none_or(|w| w == *s))
            .flat_map(|s| meta.splits.names(s).iter().map(move |n| (s, n)))
            .collect();
        let results: Vec<Result<Instance>> = wanted
            .par_iter()
            .map(|(s, name)| read_instance(dir, name, *s, &meta))
            .collect();
        let mut summary = LoadSummary::default();
        let mut instances = Vec::new();
        for ((_, name), r) in wanted.iter().zip(results) {
            match r {
                Ok(inst) => {
                    summary.instances += 1;
                    summary.views += inst.views.len();
                    instances.push(inst);
                }
                Err(e) => summary.skipped.push(Skipped {
                    path: dir.join(name),
                    reason: format!("{e:#}"),
                }),
            }
        }
        Ok((Dataset { meta, instances }, summary))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_follow_the_fractions_and_the_seed() {
        let s = assign_splits(1000, 3);
        let count = |x| s.iter().filter(|&&v| v == x).count();
        assert_eq!(
            (count(Split::Train), count(Split::Val), count(Split::Test)),
            (700, 100, 200)
        );
        assert_eq!(s, assign_splits(1000, 3));
        assert_ne!(s, assign_splits(1000, 4));
        let small = assign_splits(10, 1);
        assert_eq!(small.iter().filter(|&&v| v == Split::Train).count(), 7);
        assert_eq!(small.iter().filter(|&&v| v == Split::Val).count(), 1);
        assert!(assign_splits(0, 1).is_empty());
    }
}
