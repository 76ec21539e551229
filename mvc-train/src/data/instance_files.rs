//! The files of one instance folder (layout in [`crate::data::dataset`] and `docs/DATA.md`):
//! writing an [`Instance`] and reading one back, every error naming the bad file.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use mvc_infer::geometry::{Intrinsics, Pose};
use serde::{Deserialize, Serialize};

use super::dataset::{Instance, Meta, Split, ViewData};
use crate::camera::{CameraJson, PoseJson};
use crate::io::{self, DEPTH_PNG_SCALE, Image8};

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

/// Reads a depth image: `depth_k.png` (16-bit, `round(depth * scale)`, the dataset's
/// `depth_png_scale`) or `depth_k.npy`, if either exists.
fn read_depth(dir: &Path, k_index: usize, k: &Intrinsics, scale: f32) -> Result<Option<Vec<f32>>> {
    let png = view_file(dir, "depth", k_index, "png");
    let npy = view_file(dir, "depth", k_index, "npy");
    let values = if png.exists() {
        let img = io::read_png(&png)?;
        if img.bit_depth != 16 || img.channels != 1 {
            bail!(
                "{}: a depth PNG must be 16-bit greyscale (depth x {scale})",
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
        img.data.iter().map(|&v| f32::from(v) / scale).collect()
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
            // The views end at the first missing RGB, unless a later file says otherwise.
            let later = [
                view_file(&d, "rgb", k + 1, "png"),
                view_file(&d, "mask", k, "png"),
                view_file(&d, "mask", k, "npy"),
                view_file(&d, "depth", k, "png"),
                view_file(&d, "depth", k, "npy"),
                view_file(&d, "camera", k, "json"),
            ];
            if let Some(other) = later.iter().find(|p| p.exists()) {
                bail!(
                    "{}: missing (view {k} has other files, such as {})",
                    rgb_path.display(),
                    other.display()
                );
            }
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
        let mask_npy = view_file(&d, "mask", k, "npy");
        let mask_path = if mask_png.exists() || !mask_npy.exists() {
            mask_png
        } else {
            mask_npy
        };
        let mask = read_mask(&mask_path, &intrinsics)?;
        let depth = read_depth(&d, k, &intrinsics, meta.depth_png_scale)?;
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
    // Depth images for some views but not all: a file is missing (a photo set has none).
    if let Some(with) = views.iter().position(|v| v.depth.is_some())
        && let Some(without) = views.iter().position(|v| v.depth.is_none())
    {
        bail!(
            "{}: missing (view {with} has {})",
            view_file(&d, "depth", without, "png").display(),
            [
                view_file(&d, "depth", with, "png"),
                view_file(&d, "depth", with, "npy")
            ]
            .iter()
            .find(|p| p.exists())
            .map_or_else(String::new, |p| p.display().to_string())
        );
    }
    if let Some(p) = &poses
        && p.len() > views.len()
    {
        bail!(
            "{}: missing ({} lists {} poses, but the views end at {})",
            view_file(&d, "rgb", views.len(), "png").display(),
            poses_file.display(),
            p.len(),
            views.len()
        );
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
