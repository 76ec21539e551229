//! Pose-free multi-view photo sets made into training data (`mvc data photos`), the paper's
//! "online products" setting: no poses, no depth, no voxels.
//!
//! Input: one folder per instance, each with two or more images (`.png`, `.jpg`, `.jpeg`) and a
//! mask per image: `<stem>_mask.png`, or `masks/<stem>.png`, or else the image's own alpha
//! channel (grey masks: 0 background, 255 object, soft values allowed). Optional
//! `intrinsics.json` (in the instance folder, or at the set's root for all) gives the images'
//! pinhole intrinsics in the format of [`IntrinsicsJson`].
//!
//! Each view is cropped to a square centred on the mask's bounding box, whose longer side fills
//! [`FILL`] of the crop (as the benchmark's objects do at distance 4), padded with white where
//! the crop leaves the photo, and resampled (4 x 4 samples per output pixel, bilinear) to 64x64
//! RGB composited on white with the mask and a 32x32 mask. The observation intrinsics follow the
//! crop exactly from the given intrinsics (`f' = f * 32 / S`, `c' = (c - crop origin) * 32 / S`
//! for a crop of side `S`); without `intrinsics.json` they are [`Intrinsics::DEFAULT`] (the
//! crop is taken as a view with the benchmark's 43.6 degree field of view, centred on the
//! object).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::ProgressBar;
use mvc_infer::geometry::Intrinsics;
use rayon::prelude::*;

pub use super::photo::FILL;
use super::photo::{is_image, read_photo};
use crate::camera::IntrinsicsJson;
use crate::data::dataset::WriteSummary;
use crate::data::dataset::{
    self, Converted, DepthFormat, Instance, LoadSummary, Meta, Skipped, Split, ViewData,
};
use crate::data::synth::ViewConfig;
use crate::io;

/// The images of an instance folder, sorted (masks excluded).
fn images_in(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in
        std::fs::read_dir(dir).with_context(|| format!("{}: cannot read folder", dir.display()))?
    {
        let p = e
            .with_context(|| format!("{}: cannot read folder", dir.display()))?
            .path();
        let stem = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if p.is_file() && is_image(&p) && !stem.ends_with("_mask") {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Reads `intrinsics.json` from the instance folder or the set's root, if present.
fn intrinsics_for(instance_dir: &Path, root: &Path) -> Result<Option<Intrinsics>> {
    for p in [
        instance_dir.join("intrinsics.json"),
        root.join("intrinsics.json"),
    ] {
        if p.exists() {
            let j: IntrinsicsJson = io::read_json(&p)?;
            return Ok(Some(j.to_intrinsics(&p)?));
        }
    }
    Ok(None)
}

/// Makes one instance from a photo folder.
///
/// # Errors
/// An error naming the bad file or folder: fewer than 2 usable images, an unreadable image,
/// a missing, mismatched or empty mask.
pub fn read_instance(
    dir: &Path,
    root: &Path,
    name: &str,
    split: Split,
    view: &ViewConfig,
) -> Result<Instance> {
    let images = images_in(dir)?;
    if images.len() < 2 {
        bail!(
            "{}: needs at least 2 images with masks, found {}",
            dir.display(),
            images.len()
        );
    }
    let k_in = intrinsics_for(dir, root)?;
    let obs = view.intrinsics.width;
    let rgb_size = view.rgb_intrinsics().width;
    let mut views = Vec::new();
    for path in &images {
        let photo = read_photo(path)?;
        if let Some(k) = &k_in
            && (k.width, k.height) != (photo.width, photo.height)
        {
            bail!(
                "{}: image is {}x{} but intrinsics.json says {}x{}",
                path.display(),
                photo.width,
                photo.height,
                k.width,
                k.height
            );
        }
        let crop = photo
            .crop()
            .with_context(|| format!("{}: the mask is empty (no pixel >= 0.5)", path.display()))?;
        let (rgb, _) = photo.resample(crop, rgb_size);
        let (_, mask) = photo.resample(crop, obs);
        let intrinsics = match &k_in {
            Some(k) => {
                let s = obs as f32 / crop.2;
                Intrinsics::new(
                    k.fu * s,
                    k.fv * s,
                    (k.u0 - crop.0) * s,
                    (k.v0 - crop.1) * s,
                    obs,
                    obs,
                )
                .map_err(|e| {
                    anyhow::anyhow!("{}: intrinsics after cropping: {e}", path.display())
                })?
            }
            None => view.intrinsics,
        };
        views.push(ViewData {
            rgb: rgb
                .iter()
                .map(|&c| (c * 255.0).round().clamp(0.0, 255.0) as u8)
                .collect(),
            depth: None,
            mask,
            intrinsics,
            true_pose: None,
        });
    }
    Ok(Instance {
        name: name.to_string(),
        split,
        views,
        voxels: None,
    })
}

/// Converts the photo set in `input` (one folder per instance) into a dataset in `out`, in
/// parallel, ticking `progress` once per instance. Bad instances are skipped and listed.
///
/// # Errors
/// An input folder without instance folders, no instance converted, or an output file that
/// cannot be written.
pub fn convert(
    input: &Path,
    out: &Path,
    category: Option<&str>,
    seed: u64,
    progress: &ProgressBar,
) -> Result<(WriteSummary, LoadSummary)> {
    let start = Instant::now();
    let view = ViewConfig::default();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(input)
        .with_context(|| format!("{}: cannot read folder", input.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_dir()
                && !p
                    .file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with('.'))
        })
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        bail!(
            "{}: no instance folders (one folder of images and masks per object)",
            input.display()
        );
    }
    let splits = dataset::assign_splits(dirs.len(), seed);
    progress.set_length(dirs.len() as u64);
    let results: Vec<Converted> = dirs
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            let name: String = d
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let r = read_instance(d, input, &name, splits[i], &view).and_then(|inst| {
                dataset::write_instance(out, &inst, DepthFormat::Png, view.grid_size)
                    .map(|()| inst.views.len())
            });
            progress.inc(1);
            match r {
                Ok(n) => Ok((name, splits[i], n)),
                Err(e) => Err(Skipped {
                    path: d.clone(),
                    reason: format!("{e:#}"),
                }),
            }
        })
        .collect();
    let (names, summary) = dataset::gather(results, input, "instances")?;
    let category = category.map(str::to_string).unwrap_or_else(|| {
        input.file_name().map_or_else(
            || "photos".to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    });
    let meta = Meta {
        generator: None,
        ..view.meta("photos", &category, seed)
    };
    let w = dataset::finish(out, meta, &names, summary.views, start)?;
    Ok((w, summary))
}
