//! The dataset on disk (documented for users in `docs/DATA.md`) and in memory.
//!
//! ```text
//! DIR/dataset.json                 Meta: source, category, sizes, intrinsics, generator, splits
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
//! its file, and the [`LoadSummary`] says how many were skipped and why.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use mvc_infer::geometry::{Intrinsics, Pose};
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::rng::{self, Purpose};
use crate::camera::{CameraJson, IntrinsicsJson, PoseJson};
use crate::io::{self, DEPTH_PNG_SCALE, Image8};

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

/// An input that was skipped, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    /// The instance folder or file.
    pub path: PathBuf,
    /// The error, naming the bad file.
    pub reason: String,
}

/// What a load or conversion read and what it skipped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadSummary {
    /// Instances loaded.
    pub instances: usize,
    /// Views loaded.
    pub views: usize,
    /// Inputs skipped, with their errors.
    pub skipped: Vec<Skipped>,
}

impl fmt::Display for LoadSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} instances ({} views), {} skipped",
            self.instances,
            self.views,
            self.skipped.len()
        )?;
        for s in &self.skipped {
            write!(f, "\n  skipped {}: {}", s.path.display(), s.reason)?;
        }
        Ok(())
    }
}

/// What a dataset writer made.
#[derive(Clone, Debug, PartialEq)]
pub struct WriteSummary {
    /// Instances written.
    pub instances: usize,
    /// Views written.
    pub views: usize,
    /// Instances in the train, validation and test splits.
    pub split_counts: [usize; 3],
    /// Wall time, seconds.
    pub seconds: f64,
}

/// The splits record of `names` with their splits, and the count of each.
pub fn splits_of(names: &[(String, Split)]) -> (Splits, [usize; 3]) {
    let mut splits = Splits::default();
    let mut counts = [0; 3];
    for (n, s) in names {
        splits.push(*s, n.clone());
        counts[*s as usize] += 1;
    }
    (splits, counts)
}

/// Writes `dataset.json` (`meta` with the splits of `names`) after the instances, and returns
/// the summary of the whole write, timed from `start`.
///
/// # Errors
/// When the file cannot be written.
pub fn finish(
    out: &Path,
    mut meta: Meta,
    names: &[(String, Split)],
    views: usize,
    start: Instant,
) -> Result<WriteSummary> {
    let (splits, split_counts) = splits_of(names);
    meta.splits = splits;
    io::write_json(&out.join("dataset.json"), &meta)?;
    Ok(WriteSummary {
        instances: names.len(),
        views,
        split_counts,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// One input of a conversion: its instance name, split and number of views, or why it was
/// skipped.
pub type Converted = Result<(String, Split, usize), Skipped>;

/// Gathers the results of converting `total` inputs of `input` (called `what`, e.g. "meshes"):
/// the converted instances with their splits, and the summary of what was loaded and skipped.
///
/// # Errors
/// When no input was converted (the error quotes the first skip).
pub fn gather(
    results: Vec<Converted>,
    input: &Path,
    what: &str,
) -> Result<(Vec<(String, Split)>, LoadSummary)> {
    let total = results.len();
    let mut summary = LoadSummary::default();
    let mut names = Vec::new();
    for r in results {
        match r {
            Ok((name, split, views)) => {
                summary.instances += 1;
                summary.views += views;
                names.push((name, split));
            }
            Err(s) => summary.skipped.push(s),
        }
    }
    if names.is_empty() {
        let why = summary
            .skipped
            .first()
            .map(|s| s.reason.clone())
            .unwrap_or_default();
        bail!(
            "{}: none of the {total} {what} could be converted (first error: {why})",
            input.display()
        );
    }
    Ok((names, summary))
}

/// The path of view `k`'s file `stem_k.ext` in `dir`.
fn view_file(dir: &Path, stem: &str, k: usize, ext: &str) -> PathBuf {
    dir.join(format!("{stem}_{k}.{ext}"))
}

/// The true poses file of an instance folder.
pub fn poses_path(instance_dir: &Path) -> PathBuf {
    instance_dir.join("truth").join("poses.json")
}

/// `truth/poses.json`: one pose per view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosesJson {
    /// The pose of view k at index k.
    pub poses: Vec<PoseJson>,
}

/// How depth images are written.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum DepthFormat {
    /// `depth_k.png`, 16-bit, `round(depth * 1000)`.
    #[default]
    Png,
    /// `depth_k.npy`, `(h, w)` float32.
    Npy,
}

/// Writes one instance folder `dir/<name>/` (see the module docs).
///
/// # Errors
/// When a file cannot be written, or a view's buffers do not match its intrinsics.
pub fn write_instance(
    dir: &Path,
    inst: &Instance,
    depth_format: DepthFormat,
    grid_size: usize,
) -> Result<()> {
    let d = dir.join(&inst.name);
    let mut poses = Vec::new();
    for (k, view) in inst.views.iter().enumerate() {
        let kk = &view.intrinsics;
        let side = (view.rgb.len() / 3).isqrt();
        io::write_png(
            &view_file(&d, "rgb", k, "png"),
            &Image8 {
                width: side,
                height: side,
                channels: 3,
                data: view.rgb.clone(),
            },
        )?;
        let mask: Vec<u8> = view
            .mask
            .iter()
            .map(|&m| (m.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect();
        io::write_png(
            &view_file(&d, "mask", k, "png"),
            &Image8 {
                width: kk.width,
                height: kk.height,
                channels: 1,
                data: mask,
            },
        )?;
        if let Some(depth) = &view.depth {
            match depth_format {
                DepthFormat::Png => {
                    let q: Vec<u16> = depth
                        .iter()
                        .map(|&z| (z * DEPTH_PNG_SCALE).round().clamp(0.0, 65535.0) as u16)
                        .collect();
                    io::write_png16(&view_file(&d, "depth", k, "png"), kk.width, kk.height, &q)?;
                }
                DepthFormat::Npy => io::write_npy(
                    &view_file(&d, "depth", k, "npy"),
                    &[kk.height, kk.width],
                    depth,
                )?,
            }
        }
        io::write_json(
            &view_file(&d, "camera", k, "json"),
            &CameraJson {
                intrinsics: (*kk).into(),
                pose: None,
            },
        )?;
        if let Some(p) = &view.true_pose {
            let (az, el) = p.rotation.azimuth_elevation();
            let mut pj = PoseJson::from_azimuth_elevation(az, el, p.translation);
            // Rotations with roll do not fit azimuth and elevation: store the quaternion.
            if Pose::look_at(az, el, 1.0).rotation.angle_to(p.rotation) > 1e-4 {
                pj = PoseJson {
                    quaternion: Some(p.rotation.to_array()),
                    azimuth_deg: None,
                    elevation_deg: None,
                    ..pj
                };
            }
            poses.push(pj);
        }
    }
    if !poses.is_empty() {
        io::write_json(&poses_path(&d), &PosesJson { poses })?;
    }
    if let Some(v) = &inst.voxels {
        io::write_npy(&d.join("voxels.npy"), &[grid_size; 3], v)?;
    }
    Ok(())
}

/// Reads a mask image (PNG, any bit depth, first channel; or NPY) of the given size.
fn read_mask(path: &Path, k: &Intrinsics) -> Result<Vec<f32>> {
    let values = if path.extension().is_some_and(|e| e == "npy") {
        let a = io::read_npy(path)?;
        if a.data.len() != k.pixels() {
            bail!(
                "{}: mask has shape {:?}, expected ({}, {})",
                path.display(),
                a.shape,
                k.height,
                k.width
            );
        }
        a.data
    } else {
        let img = io::read_png(path)?;
        if (img.width, img.height) != (k.width, k.height) {
            bail!(
                "{}: mask is {}x{}, expected {}x{}",
                path.display(),
                img.width,
                img.height,
                k.width,
                k.height
            );
        }
        img.to_unit_grey()
    };
    if values.iter().any(|v| !v.is_finite()) {
        bail!("{}: mask holds a non-finite value", path.display());
    }
    Ok(values)
}

/// Reads a depth image: `depth_k.png` (16-bit) or `depth_k.npy`, if either exists.
fn read_depth(dir: &Path, k_index: usize, k: &Intrinsics) -> Result<Option<Vec<f32>>> {
    let png = view_file(dir, "depth", k_index, "png");
    let npy = view_file(dir, "depth", k_index, "npy");
    let values = if png.exists() {
        let img = io::read_png(&png)?;
        if img.bit_depth != 16 || img.channels != 1 {
            bail!(
                "{}: a depth PNG must be 16-bit greyscale (depth x {DEPTH_PNG_SCALE})",
                png.display()
            );
        }
        if (img.width, img.height) != (k.width, k.height) {
            bail!(
                "{}: depth is {}x{}, expected {}x{}",
                png.display(),
                img.width,
                img.height,
                k.width,
                k.height
            );
        }
        img.data
            .iter()
            .map(|&v| f32::from(v) / DEPTH_PNG_SCALE)
            .collect()
    } else if npy.exists() {
        let a = io::read_npy(&npy)?;
        if a.data.len() != k.pixels() {
            bail!(
                "{}: depth has shape {:?}, expected ({}, {})",
                npy.display(),
                a.shape,
                k.height,
                k.width
            );
        }
        if a.data.iter().any(|v| !v.is_finite()) {
            bail!("{}: depth holds a non-finite value", npy.display());
        }
        a.data
    } else {
        return Ok(None);
    };
    Ok(Some(values))
}

/// Reads one instance folder.
///
/// # Errors
/// An error naming the first bad or missing file.
pub fn read_instance(dir: &Path, name: &str, split: Split, meta: &Meta) -> Result<Instance> {
    let d = dir.join(name);
    if !d.is_dir() {
        bail!("{}: instance folder not found", d.display());
    }
    let default_k = meta.intrinsics.to_intrinsics(&dir.join("dataset.json"))?;
    let poses_file = poses_path(&d);
    let poses = if poses_file.exists() {
        let p: PosesJson = io::read_json(&poses_file)?;
        Some(
            p.poses
                .iter()
                .map(|p| p.to_pose(&poses_file))
                .collect::<Result<Vec<_>>>()?,
        )
    } else {
        None
    };
    let mut views = Vec::new();
    for k in 0.. {
        let rgb_path = view_file(&d, "rgb", k, "png");
        if !rgb_path.exists() {
            break;
        }
        let rgb = io::read_png(&rgb_path)?.to_rgb8();
        if (rgb.width, rgb.height) != (meta.rgb_size, meta.rgb_size) {
            bail!(
                "{}: RGB is {}x{}, expected {}x{}",
                rgb_path.display(),
                rgb.width,
                rgb.height,
                meta.rgb_size,
                meta.rgb_size
            );
        }
        let cam_path = view_file(&d, "camera", k, "json");
        let intrinsics = if cam_path.exists() {
            io::read_json::<CameraJson>(&cam_path)?
                .intrinsics
                .to_intrinsics(&cam_path)?
        } else {
            default_k
        };
        let mask_png = view_file(&d, "mask", k, "png");
        let mask_path = if mask_png.exists() {
            mask_png
        } else {
            view_file(&d, "mask", k, "npy")
        };
        let mask = read_mask(&mask_path, &intrinsics)?;
        let depth = read_depth(&d, k, &intrinsics)?;
        let true_pose = match &poses {
            Some(p) => Some(
                *p.get(k)
                    .with_context(|| format!("{}: no pose for view {k}", poses_file.display()))?,
            ),
            None => None,
        };
        views.push(ViewData {
            rgb: rgb.data,
            depth,
            mask,
            intrinsics,
            true_pose,
        });
    }
    if views.is_empty() {
        bail!("{}: no views (rgb_0.png is missing)", d.display());
    }
    let vox_path = d.join("voxels.npy");
    let voxels = if vox_path.exists() {
        let a = io::read_npy(&vox_path)?;
        let g = meta.grid_size;
        if a.data.len() != g * g * g {
            bail!(
                "{}: voxels have shape {:?}, expected ({g}, {g}, {g})",
                vox_path.display(),
                a.shape
            );
        }
        if a.data.iter().any(|v| !v.is_finite()) {
            bail!("{}: voxels hold a non-finite value", vox_path.display());
        }
        Some(a.data)
    } else {
        None
    };
    Ok(Instance {
        name: name.to_string(),
        split,
        views,
        voxels,
    })
}

impl Dataset {
    /// Loads the instances of `split` (all splits for `None`) of the dataset in `dir` into
    /// memory, in parallel. Bad instances are skipped and listed in the summary.
    ///
    /// # Errors
    /// When `dataset.json` is missing or invalid (instances' errors are skipped instead).
    pub fn load(dir: &Path, split: Option<Split>) -> Result<(Dataset, LoadSummary)> {
        let meta_path = dir.join("dataset.json");
        let meta: Meta = io::read_json(&meta_path)?;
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
        meta.intrinsics.to_intrinsics(&meta_path)?;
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
