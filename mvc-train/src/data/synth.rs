//! The built-in benchmark: procedural objects rendered from random cameras, in memory
//! ([`instance`]) or on disk ([`write_dataset`]), everything drawn from the seed.
//!
//! Cameras follow the paper: azimuth uniform in [0, 360), elevation uniform in
//! [`ELEVATION_RANGE_DEG`], distance 4 ([`Pose::look_at`]); in the unknown-translation
//! setting the translation `t` gets a uniform offset in `[-r, r]` per axis (default `r = 0.2`,
//! inside the pose network's +-[`TRANSLATION_RANGE`]). Each view has its own light: a
//! direction from the camera's side of the object, and random ambient and directional
//! intensities. Instance `i` draws its shape from stream `(seed, Shape, i)` and its views from
//! `(seed, Views, i)`, so the files do not depend on the number of threads.

use std::path::Path;
use std::time::Instant;

use anyhow::{Result, bail};
use indicatif::ProgressBar;
use mvc_infer::arch::{NetConfig, TRANSLATION_RANGE};
use mvc_infer::consistency::DEFAULT_BACKGROUND_DEPTH;
use mvc_infer::geometry::{DEFAULT_DISTANCE, ELEVATION_RANGE_DEG, Intrinsics, Pose, Vec3};
use rayon::prelude::*;

use super::dataset::{
    self, DepthFormat, Generator, Instance, Meta, Split, Splits, ViewData, WriteSummary,
};
use super::mesh::{Mesh, unit};
use super::procedural::Category;
use super::render::{self, Light};
use super::rng::{self, Purpose, Rng};
use super::voxelize::voxelize;
use crate::io;

/// How views are drawn and rendered (shared by the benchmark and the mesh converter).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewConfig {
    /// Views per instance.
    pub views: usize,
    /// Elevation range, degrees.
    pub elevation_deg: (f32, f32),
    /// Camera distance to the object's origin.
    pub distance: f32,
    /// Half-range of the random translation offset per axis; 0 keeps `t = (0, 0, distance)`.
    pub translation_range: f32,
    /// RGB supersampling per axis.
    pub supersample: usize,
    /// The depth and mask camera (the RGB camera is it scaled to [`RGB_SIZE`] pixels).
    pub intrinsics: Intrinsics,
    /// Side of the ground-truth voxel grid.
    pub grid_size: usize,
    /// How depth files are written.
    pub depth_format: DepthFormat,
    /// Masks as the fraction of each pixel the object covers, on this many sub-samples per
    /// axis ([`render::coverage_mask`]); 1 samples each pixel at its centre, as the depth.
    pub mask_supersample: usize,
}

impl Default for ViewConfig {
    fn default() -> Self {
        ViewConfig {
            views: 5,
            elevation_deg: ELEVATION_RANGE_DEG,
            distance: DEFAULT_DISTANCE,
            translation_range: 0.0,
            supersample: 4,
            intrinsics: Intrinsics::DEFAULT,
            grid_size: NetConfig::PAPER.grid_size(),
            depth_format: DepthFormat::Png,
            mask_supersample: 1,
        }
    }
}

/// Side of the RGB images, pixels: the networks' input.
pub const RGB_SIZE: usize = 64;

/// Sides of the depth and mask images `ViewConfig::with_observation_size` accepts.
pub const OBSERVATION_SIZES: core::ops::RangeInclusive<usize> = 8..=128;

/// The default half-range of the translation offsets of `--translate`.
pub const DEFAULT_TRANSLATION: f32 = 0.2;
const _: () = assert!(DEFAULT_TRANSLATION < TRANSLATION_RANGE);

impl ViewConfig {
    /// Checks the settings.
    ///
    /// # Errors
    /// A message naming the bad setting.
    pub fn validate(&self) -> Result<()> {
        if self.views == 0 {
            bail!("--views must be at least 1");
        }
        let (lo, hi) = self.elevation_deg;
        if !(lo.is_finite() && hi.is_finite() && lo <= hi && lo >= -89.0 && hi <= 89.0) {
            bail!("elevation range [{lo}, {hi}] must be ordered and within (-90, 90) degrees");
        }
        if !(self.distance > 1.5 && self.distance.is_finite()) {
            bail!(
                "camera distance {} must exceed 1.5 (the object fits the unit sphere)",
                self.distance
            );
        }
        if !(self.translation_range >= 0.0 && self.translation_range < 1.0) {
            bail!(
                "translation range {} must be in [0, 1)",
                self.translation_range
            );
        }
        if self.supersample == 0 || self.supersample > 16 {
            bail!("supersample {} must be in 1..=16", self.supersample);
        }
        if self.mask_supersample == 0 || self.mask_supersample > 16 {
            bail!(
                "mask supersample {} must be in 1..=16",
                self.mask_supersample
            );
        }
        if self.grid_size < 2 || self.grid_size > 256 {
            bail!("grid size {} must be in 2..=256", self.grid_size);
        }
        self.intrinsics
            .validate()
            .map_err(|e| anyhow::anyhow!("intrinsics: {e}"))?;
        Ok(())
    }

    /// The RGB camera: the observation camera scaled to [`RGB_SIZE`] pixels.
    pub fn rgb_intrinsics(&self) -> Intrinsics {
        self.intrinsics
            .scaled(RGB_SIZE as f32 / self.intrinsics.width as f32)
    }

    /// The same views with `side` x `side` depth and mask images: the default camera
    /// ([`Intrinsics::DEFAULT`], 32 x 32) scaled, so the field of view is unchanged and the
    /// RGB images stay [`RGB_SIZE`] pixels. `side` must be even and in
    /// [`OBSERVATION_SIZES`] (the hypothesis scoring reads every other pixel).
    pub fn with_observation_size(mut self, side: usize) -> Result<ViewConfig> {
        if !OBSERVATION_SIZES.contains(&side) || !side.is_multiple_of(2) {
            bail!(
                "observation size {side} must be even and in {}..={}",
                OBSERVATION_SIZES.start(),
                OBSERVATION_SIZES.end()
            );
        }
        let k = Intrinsics::DEFAULT;
        self.intrinsics = k.scaled(side as f32 / k.width as f32);
        Ok(self)
    }

    /// The generator record of `dataset.json`.
    pub fn generator(&self, seed: u64) -> Generator {
        Generator {
            seed,
            views: self.views,
            elevation_deg: [self.elevation_deg.0, self.elevation_deg.1],
            distance: self.distance,
            translation_range: self.translation_range,
            supersample: self.supersample,
            extra: Default::default(),
        }
    }

    /// The `dataset.json` of a dataset made with these settings (splits empty).
    pub fn meta(&self, source: &str, category: &str, seed: u64) -> Meta {
        Meta {
            format: dataset::FORMAT.to_string(),
            version: dataset::VERSION,
            source: source.to_string(),
            category: category.to_string(),
            rgb_size: self.rgb_intrinsics().width,
            intrinsics: self.intrinsics.into(),
            grid_size: self.grid_size,
            depth_png_scale: io::DEPTH_PNG_SCALE,
            background_depth: DEFAULT_BACKGROUND_DEPTH,
            generator: Some(self.generator(seed)),
            splits: Splits::default(),
            provenance: Default::default(),
        }
    }
}

/// Draws one view's camera pose and light.
pub fn sample_view(rng: &mut Rng, cfg: &ViewConfig) -> (Pose, Light) {
    let azimuth = rng::uniform(rng, 0.0, 360.0).to_radians();
    let elevation = rng::uniform(rng, cfg.elevation_deg.0, cfg.elevation_deg.1).to_radians();
    let mut pose = Pose::look_at(azimuth, elevation, cfg.distance);
    let r = cfg.translation_range;
    if r > 0.0 {
        let offset = Vec3::new(
            rng::uniform(rng, -r, r),
            rng::uniform(rng, -r, r),
            rng::uniform(rng, -r, r),
        );
        pose.translation += offset;
    }
    // From the camera's side (camera z < 0), mostly from above (camera y < 0).
    let direction = unit(Vec3::new(
        rng::uniform(rng, -1.0, 1.0),
        rng::uniform(rng, -1.0, 0.3),
        -rng::uniform(rng, 0.3, 1.2),
    ));
    let light = Light {
        direction,
        ambient: rng::uniform(rng, 0.25, 0.45),
        diffuse: rng::uniform(rng, 0.5, 0.8),
    };
    (pose, light)
}

/// Renders one view of `mesh`: RGB, depth, mask and the true pose.
pub fn render_view(mesh: &Mesh, pose: &Pose, light: &Light, cfg: &ViewConfig) -> ViewData {
    let k = cfg.intrinsics;
    let rgb = render::rgb(mesh, pose, &cfg.rgb_intrinsics(), light, cfg.supersample);
    let (depth, mut mask) = render::depth_and_mask(mesh, pose, &k, DEFAULT_BACKGROUND_DEPTH);
    if cfg.mask_supersample > 1 {
        mask = render::coverage_mask(mesh, pose, &k, cfg.mask_supersample);
    }
    ViewData {
        rgb,
        depth: Some(depth),
        mask,
        intrinsics: k,
        true_pose: Some(*pose),
    }
}

/// Voxelizes `mesh` and renders `cfg.views` views drawn from `rng`: a complete instance.
/// Random translations apply to training instances only: validation and test instances are
/// rendered at the origin, so that every supervision setting is evaluated on the same views
/// (as the paper does).
pub fn render_instance(
    name: String,
    split: Split,
    mesh: &Mesh,
    rng: &mut Rng,
    cfg: &ViewConfig,
) -> Instance {
    let centred;
    let cfg = if split == Split::Train || cfg.translation_range == 0.0 {
        cfg
    } else {
        centred = ViewConfig {
            translation_range: 0.0,
            ..cfg.clone()
        };
        &centred
    };
    let views = (0..cfg.views)
        .map(|_| {
            let (pose, light) = sample_view(rng, cfg);
            render_view(mesh, &pose, &light, cfg)
        })
        .collect();
    Instance {
        name,
        split,
        views,
        voxels: Some(voxelize(mesh, cfg.grid_size)),
    }
}

/// The settings of the built-in benchmark.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    /// The object category.
    pub category: Category,
    /// Number of instances.
    pub instances: usize,
    /// The seed of everything.
    pub seed: u64,
    /// Cameras, rendering and voxels.
    pub view: ViewConfig,
}

impl SynthConfig {
    /// The default settings for `instances` objects of `category` (5 views, known translation).
    pub fn new(category: Category, instances: usize, seed: u64) -> SynthConfig {
        SynthConfig {
            category,
            instances,
            seed,
            view: ViewConfig::default(),
        }
    }

    /// The folder name of instance `index`.
    pub fn name(&self, index: usize) -> String {
        format!("{}_{index:05}", self.category.name())
    }
}

/// A generated instance with the mesh it came from.
#[derive(Clone, Debug)]
pub struct SynthInstance {
    /// The instance (views, ground-truth voxels and poses).
    pub instance: Instance,
    /// Its mesh, normalised.
    pub mesh: Mesh,
}

/// The procedural mesh of instance `index`.
///
/// # Errors
/// If the generator made a degenerate mesh (a bug).
pub fn mesh(category: Category, seed: u64, index: usize) -> Result<Mesh> {
    category.generate(&mut rng::stream(seed, Purpose::Shape, index as u64))
}

/// Instance `index` of the benchmark `cfg`, in memory (with `split` its split in a dataset of
/// `cfg.instances`; pass it from [`dataset::assign_splits`] to avoid recomputing).
///
/// # Errors
/// As [`mesh`].
pub fn instance(cfg: &SynthConfig, index: usize, split: Split) -> Result<SynthInstance> {
    let mesh = mesh(cfg.category, cfg.seed, index)?;
    let mut rng = rng::stream(cfg.seed, Purpose::Views, index as u64);
    let instance = render_instance(cfg.name(index), split, &mesh, &mut rng, &cfg.view);
    Ok(SynthInstance { instance, mesh })
}

/// The whole benchmark `cfg` in memory (no files), generated in parallel: the same instances,
/// splits and `meta` that [`write_dataset`] writes and [`dataset::Dataset::load`] reads back.
///
/// # Errors
/// Bad settings.
pub fn dataset(cfg: &SynthConfig) -> Result<dataset::Dataset> {
    cfg.view.validate()?;
    let splits = dataset::assign_splits(cfg.instances, cfg.seed);
    let instances = (0..cfg.instances)
        .into_par_iter()
        .map(|i| instance(cfg, i, splits[i]).map(|s| s.instance))
        .collect::<Result<Vec<Instance>>>()?;
    let names: Vec<(String, Split)> = instances
        .iter()
        .map(|i| (i.name.clone(), i.split))
        .collect();
    let mut meta = cfg.view.meta("synth", cfg.category.name(), cfg.seed);
    meta.splits = dataset::splits_of(&names).0;
    Ok(dataset::Dataset { meta, instances })
}

/// Generates the benchmark into `out` (one folder per instance, then `dataset.json`), in
/// parallel on rayon's pool, ticking `progress` once per instance.
///
/// # Errors
/// Bad settings, or a file that cannot be written.
pub fn write_dataset(
    cfg: &SynthConfig,
    out: &Path,
    progress: &ProgressBar,
) -> Result<WriteSummary> {
    let start = Instant::now();
    cfg.view.validate()?;
    if cfg.instances == 0 {
        bail!("--instances must be at least 1");
    }
    let splits = dataset::assign_splits(cfg.instances, cfg.seed);
    progress.set_length(cfg.instances as u64);
    (0..cfg.instances)
        .into_par_iter()
        .try_for_each(|i| -> Result<()> {
            let inst = instance(cfg, i, splits[i])?;
            dataset::write_instance(
                out,
                &inst.instance,
                cfg.view.depth_format,
                cfg.view.grid_size,
            )?;
            progress.inc(1);
            Ok(())
        })?;
    let names: Vec<(String, Split)> = (0..cfg.instances)
        .map(|i| (cfg.name(i), splits[i]))
        .collect();
    let meta = cfg.view.meta("synth", cfg.category.name(), cfg.seed);
    dataset::finish(out, meta, &names, cfg.instances * cfg.view.views, start)
}
