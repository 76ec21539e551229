//! The contact sheet of a dataset (`mvc data preview`): one row per instance, and for each view
//! its RGB, its depth, its mask, and the depth that the consistency loss's rays see in the
//! ground-truth voxels from the true pose; at the end of the row the voxels seen from a fixed
//! canonical camera (azimuth 30, elevation 20 degrees, so the front faces the viewer's left).
//! Depth is grey from near (dark) to far (light), the background white. If the data and the
//! loss agree, each view's third and fourth tiles show the same silhouette and shading.

use anyhow::{Result, bail};
use mvc_infer::consistency::{
    self, DEFAULT_DEPTH_RANGE, DEFAULT_DEPTH_SAMPLE_COUNT, DepthSamples, MAX_DEPTH_SAMPLES,
    RaySettings,
};
use mvc_infer::geometry::{Intrinsics, Pose};
use mvc_infer::grid::Grid;

use super::dataset::{Dataset, Instance, ViewData};
use crate::io::Image8;

/// Side of one tile, pixels.
pub const TILE: usize = 64;
const GAP: usize = 4;

/// An RGB canvas.
struct Canvas {
    img: Image8,
}

impl Canvas {
    fn new(width: usize, height: usize) -> Canvas {
        Canvas {
            img: Image8 {
                width,
                height,
                channels: 3,
                data: vec![200; width * height * 3],
            },
        }
    }

    /// Draws a `w x h` picture given per pixel by `f`, scaled up by nearest neighbour to a tile.
    fn tile(
        &mut self,
        x0: usize,
        y0: usize,
        w: usize,
        h: usize,
        f: impl Fn(usize, usize) -> [u8; 3],
    ) {
        for y in 0..TILE {
            for x in 0..TILE {
                let c = f(x * w / TILE, y * h / TILE);
                let (px, py) = (x0 + x, y0 + y);
                if px < self.img.width && py < self.img.height {
                    let i = (py * self.img.width + px) * 3;
                    self.img.data[i..i + 3].copy_from_slice(&c);
                }
            }
        }
    }
}

/// Grey level of a depth: near dark, far light, background (>= 10) white.
fn depth_grey(d: f32) -> [u8; 3] {
    if !d.is_finite() || d >= 10.0 {
        return [255; 3];
    }
    let t = ((d - 2.5) / 3.0).clamp(0.0, 1.0);
    [(30.0 + 190.0 * t) as u8; 3]
}

/// The expected depth of the voxels seen from `pose` with camera `k` (the loss's own rays).
fn voxel_depth(voxels: &[f32], g: usize, k: &Intrinsics, pose: &Pose) -> Result<Vec<f32>> {
    let grid = Grid::new(voxels, g).map_err(|e| anyhow::anyhow!("voxels: {e}"))?;
    // Twice the loss's default sampling (within its limit) for a smoother picture.
    let mut buf = vec![0.0f32; (2 * DEFAULT_DEPTH_SAMPLE_COUNT).min(MAX_DEPTH_SAMPLES)];
    let (near, far) = DEFAULT_DEPTH_RANGE;
    let depths = DepthSamples::linspace(near, far, &mut buf).map_err(|e| anyhow::anyhow!("{e}"))?;
    let settings = RaySettings::with_defaults(depths);
    let mut out = vec![0.0f32; k.pixels()];
    consistency::expected_images(&grid, k, pose, &settings, &mut out, &mut [])
        .map_err(|e| anyhow::anyhow!("voxel render: {e}"))?;
    Ok(out)
}

/// Draws the contact sheet of up to `rows` instances of `data` (spread over the set).
///
/// # Errors
/// An empty dataset, or voxels that do not match the grid size.
pub fn contact_sheet(data: &Dataset, rows: usize) -> Result<Image8> {
    if data.instances.is_empty() {
        bail!("the dataset has no instances to preview");
    }
    let n = rows.clamp(1, data.instances.len());
    let chosen: Vec<&Instance> = (0..n)
        .map(|i| &data.instances[i * data.instances.len() / n])
        .collect();
    let views = chosen.iter().map(|i| i.views.len()).max().unwrap_or(1);
    let cols = views * 4 + 1;
    let step = TILE + GAP;
    let mut c = Canvas::new(cols * step + GAP * (views + 1), n * step + GAP);
    let g = data.meta.grid_size;
    for (row, inst) in chosen.iter().enumerate() {
        let y0 = GAP + row * step;
        for (k, v) in inst.views.iter().enumerate() {
            let x0 = GAP + k * (4 * step + GAP);
            draw_view(&mut c, x0, y0, step, v, inst.voxels.as_deref(), g)?;
        }
        if let Some(vox) = &inst.voxels {
            let k = Intrinsics::DEFAULT.scaled(2.0);
            let pose = Pose::look_at(30f32.to_radians(), 20f32.to_radians(), 4.0);
            let d = voxel_depth(vox, g, &k, &pose)?;
            let x0 = GAP + views * (4 * step + GAP);
            c.tile(x0, y0, k.width, k.height, |x, y| {
                depth_grey(d[y * k.width + x])
            });
        }
    }
    Ok(c.img)
}

fn draw_view(
    c: &mut Canvas,
    x0: usize,
    y0: usize,
    step: usize,
    v: &ViewData,
    voxels: Option<&[f32]>,
    g: usize,
) -> Result<()> {
    let side = (v.rgb.len() / 3).isqrt();
    c.tile(x0, y0, side, side, |x, y| {
        let i = (y * side + x) * 3;
        [v.rgb[i], v.rgb[i + 1], v.rgb[i + 2]]
    });
    let k = v.intrinsics;
    if let Some(d) = &v.depth {
        c.tile(x0 + step, y0, k.width, k.height, |x, y| {
            depth_grey(d[y * k.width + x])
        });
    }
    c.tile(x0 + 2 * step, y0, k.width, k.height, |x, y| {
        let m = v.mask[y * k.width + x].clamp(0.0, 1.0);
        [(255.0 * (1.0 - m)) as u8; 3]
    });
    if let (Some(vox), Some(pose)) = (voxels, v.true_pose) {
        let d = voxel_depth(vox, g, &k, &pose)?;
        c.tile(x0 + 3 * step, y0, k.width, k.height, |x, y| {
            depth_grey(d[y * k.width + x])
        });
    }
    Ok(())
}
