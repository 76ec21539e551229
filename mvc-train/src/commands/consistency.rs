//! `mvc consistency`: how well a voxel grid seen from a pose explains a depth or mask image.
//! Prints the loss; with `--grad-out`, writes its gradient with respect to every voxel
//! (`grad_voxels.npy`, the voxels' shape) and to the pose (`grad_pose.json`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args as ClapArgs, ValueEnum};
use mvc_infer::consistency::{
    self, DEFAULT_BACKGROUND_DEPTH, DEFAULT_BACKGROUND_WEIGHT, DEFAULT_DEPTH_RANGE,
    DEFAULT_DEPTH_SAMPLE_COUNT, DepthSamples, MAX_DEPTH_SAMPLES, Observation, RaySettings, View,
};
use mvc_infer::geometry::Intrinsics;
use mvc_infer::grid::Grid;
use serde::Serialize;

use crate::camera::CameraJson;
use crate::io;

/// The kind of observation image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Kind {
    /// Depth along the camera z axis, grid units (background at the background depth).
    Depth,
    /// Foreground mask: 1 = object, 0 = background.
    Mask,
}

/// Arguments of `mvc consistency`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// Occupancy grid, NPY of shape (G, G, G) indexed [z][y][x] (or with leading 1s), values in [0, 1].
    #[arg(long)]
    pub voxels: PathBuf,
    /// Camera JSON with intrinsics and pose.
    #[arg(long)]
    pub camera: PathBuf,
    /// Observation: NPY (H, W) of f32, or PNG (16-bit depth in 1/1000 units, or 8/16-bit mask).
    #[arg(long)]
    pub observation: PathBuf,
    /// Whether the observation is a depth image or a mask.
    #[arg(long, value_enum)]
    pub kind: Kind,
    /// Folder for the gradients (grad_voxels.npy, grad_pose.json).
    #[arg(long)]
    pub grad_out: Option<PathBuf>,
    /// Number of depth samples per ray.
    #[arg(long, default_value_t = DEFAULT_DEPTH_SAMPLE_COUNT)]
    pub samples: usize,
    /// Nearest depth sample.
    #[arg(long, default_value_t = DEFAULT_DEPTH_RANGE.0)]
    pub near: f32,
    /// Farthest depth sample.
    #[arg(long, default_value_t = DEFAULT_DEPTH_RANGE.1)]
    pub far: f32,
    /// Depth of pixels that see no object.
    #[arg(long, default_value_t = DEFAULT_BACKGROUND_DEPTH)]
    pub background_depth: f32,
    /// Weight of background pixels in the loss (1 = unweighted).
    #[arg(long, default_value_t = DEFAULT_BACKGROUND_WEIGHT)]
    pub background_weight: f32,
}

/// The pose gradient as written to `grad_pose.json`.
#[derive(Debug, Serialize)]
struct PoseGradientJson {
    loss: f32,
    /// dL/dR, rows of the rotation matrix.
    rotation_matrix: [[f32; 3]; 3],
    /// dL/dt.
    translation: [f32; 3],
    /// dL/dq for the pose's unit quaternion [w, x, y, z].
    quaternion: [f32; 4],
    /// dL/d(azimuth, elevation) per radian, when the pose was given that way.
    #[serde(skip_serializing_if = "Option::is_none")]
    azimuth_elevation_per_radian: Option<[f32; 2]>,
}

/// Reads a voxel grid NPY: shape (G, G, G) with any number of leading 1s, occupancy in [0, 1].
pub fn read_voxels(path: &Path) -> Result<(Vec<usize>, usize, Vec<f32>)> {
    let a = io::read_npy(path)?;
    let dims: Vec<usize> = a.shape.iter().copied().skip_while(|&d| d == 1).collect();
    if dims.len() != 3 || dims[0] != dims[1] || dims[1] != dims[2] {
        bail!(
            "{}: voxels must have shape (G, G, G) (leading 1s allowed), found {:?}",
            path.display(),
            a.shape
        );
    }
    if let Some((i, v)) = a
        .data
        .iter()
        .enumerate()
        .find(|(_, v)| !(0.0..=1.0).contains(*v))
    {
        bail!(
            "{}: voxel {i} is {v}; occupancy must be in [0, 1]",
            path.display()
        );
    }
    Ok((a.shape, dims[0], a.data))
}

/// Reads an observation image for a camera: NPY of shape (H, W) or (H * W), or a PNG.
pub fn read_observation(path: &Path, kind: Kind, k: &Intrinsics) -> Result<Vec<f32>> {
    let is_png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    let (w, h, values) = if is_png {
        let img = io::read_png(path)?;
        let values = match kind {
            Kind::Mask => img.to_unit_grey(),
            Kind::Depth => {
                if img.bit_depth != 16 || img.channels != 1 {
                    bail!(
                        "{}: a depth PNG must be 16-bit greyscale (depth x {})",
                        path.display(),
                        io::DEPTH_PNG_SCALE
                    );
                }
                img.data
                    .iter()
                    .map(|&v| f32::from(v) / io::DEPTH_PNG_SCALE)
                    .collect()
            }
        };
        (img.width, img.height, values)
    } else {
        let a = io::read_npy(path)?;
        match a.shape[..] {
            [h, w] => (w, h, a.data),
            [n] if n == k.pixels() => (k.width, k.height, a.data),
            _ => bail!(
                "{}: observation must have shape (H, W), found {:?}",
                path.display(),
                a.shape
            ),
        }
    };
    if (w, h) != (k.width, k.height) {
        bail!(
            "{}: observation is {w}x{h} but the camera's intrinsics say {}x{}",
            path.display(),
            k.width,
            k.height
        );
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        bail!("{}: value {i} is not finite", path.display());
    }
    Ok(values)
}

/// Runs `mvc consistency`.
pub fn run(args: &Args) -> Result<()> {
    // Checked before anything is read or allocated.
    if !(1..=MAX_DEPTH_SAMPLES).contains(&args.samples) {
        bail!(
            "--samples {}: must be 1 to {MAX_DEPTH_SAMPLES} (mvc_infer::consistency::MAX_DEPTH_SAMPLES)",
            args.samples
        );
    }
    let (shape, g, voxels) = read_voxels(&args.voxels)?;
    let grid = Grid::new(&voxels, g).map_err(|e| anyhow!("{}: {e}", args.voxels.display()))?;
    let cam: CameraJson = io::read_json(&args.camera)?;
    let k = cam.intrinsics.to_intrinsics(&args.camera)?;
    let pose_json = cam
        .pose
        .ok_or_else(|| anyhow!("{}: no \"pose\" given", args.camera.display()))?;
    let pose = pose_json.to_pose(&args.camera)?;
    let obs = read_observation(&args.observation, args.kind, &k)?;
    let mut depth_buf = vec![0.0f32; args.samples];
    let depths = DepthSamples::linspace(args.near, args.far, &mut depth_buf)
        .map_err(|e| anyhow!("--samples/--near/--far: {e}"))?;
    let settings = RaySettings::new(depths, args.background_depth, args.background_weight)
        .map_err(|e| anyhow!("--background-depth/--background-weight: {e}"))?;
    let observation = match args.kind {
        Kind::Depth => Observation::Depth(&obs),
        Kind::Mask => Observation::Mask(&obs),
    };
    let view = View {
        intrinsics: k,
        pose,
        observation,
    };
    let mut grad = vec![0.0f32; voxels.len()];
    let (loss, d_pose) = consistency::loss_and_gradient(&grid, &view, &settings, &mut grad)
        .map_err(|e| anyhow!("consistency: {e}"))?;
    println!("loss {loss:.6}");
    let d_quat = d_pose
        .quaternion(pose.rotation.to_array())
        .map_err(|e| anyhow!("{e}"))?;
    let d_azel = pose_json
        .azimuth_elevation()
        .map(|(a, e)| d_pose.azimuth_elevation(a, e))
        .map(|(a, e)| [a, e]);
    let t = d_pose.translation;
    println!(
        "d/dt [{:.6}, {:.6}, {:.6}]  |d/dvoxels| {:.6}",
        t.x,
        t.y,
        t.z,
        grad.iter().map(|v| v * v).sum::<f32>().sqrt()
    );
    if let Some([a, e]) = d_azel {
        println!(
            "d/d(azimuth, elevation) per degree [{:.6}, {:.6}]",
            a.to_radians(),
            e.to_radians()
        );
    }
    if let Some(dir) = &args.grad_out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create folder", dir.display()))?;
        io::write_npy(&dir.join("grad_voxels.npy"), &shape, &grad)?;
        io::write_json(
            &dir.join("grad_pose.json"),
            &PoseGradientJson {
                loss,
                rotation_matrix: d_pose.rotation.0,
                translation: t.to_array(),
                quaternion: d_quat,
                azimuth_elevation_per_radian: d_azel,
            },
        )?;
        println!("gradients written to {}", dir.display());
    }
    Ok(())
}
