//! The evaluation's figures (PNG): predicted shapes and poses beside the truth for a few test
//! images, and the distribution of predicted camera positions beside the true ones (the paper's
//! Figs. 3, 4 and 7).

use std::path::Path;

use anyhow::Result;
use mvc_infer::geometry::{Intrinsics, Pose, Quat};
use mvc_infer::grid::Grid;
use plotters::style::RGBColor;

use super::align;
use super::predict::Predictor;
use super::score::Metrics;
use crate::data::dataset::Instance;
use crate::io::{self, Image8};
use crate::plot;
use crate::render_voxels;

/// Side of a tile, pixels.
const TILE: usize = 128;
const GAP: usize = 4;

/// The fixed view the shapes are shown from: azimuth 45, elevation 25 degrees.
pub fn display_pose() -> Pose {
    Pose::look_at(45f32.to_radians(), 25f32.to_radians(), 4.0)
}

fn camera() -> Intrinsics {
    Intrinsics::DEFAULT.scaled(TILE as f32 / Intrinsics::DEFAULT.width as f32)
}

fn blit(sheet: &mut Image8, img: &Image8, x0: usize, y0: usize) {
    for y in 0..TILE {
        for x in 0..TILE {
            let (sx, sy) = (x * img.width / TILE, y * img.height / TILE);
            let s = (sy * img.width + sx) * img.channels;
            let d = ((y0 + y) * sheet.width + x0 + x) * 3;
            if d + 3 <= sheet.data.len() && s + 3 <= img.data.len() {
                sheet.data[d..d + 3].copy_from_slice(&img.data[s..s + 3]);
            }
        }
    }
}

fn render(voxels: &[f32], g: usize, pose: &Pose, threshold: f32) -> Image8 {
    match Grid::new(voxels, g) {
        Ok(grid) => render_voxels::render(&grid, &camera(), pose, threshold),
        Err(_) => Image8 {
            width: TILE,
            height: TILE,
            channels: 3,
            data: vec![255; TILE * TILE * 3],
        },
    }
}

/// One row per image, five columns: the input RGB; the true voxels and the predicted voxels
/// (after the frame alignment) from the same fixed view; the true voxels seen from the
/// predicted pose (aligned) and from the true pose. Shapes are cut at `threshold`.
///
/// # Errors
/// If a prediction fails.
pub fn shape_pose_sheet(
    predictor: &mut dyn Predictor,
    instances: &[&Instance],
    alignment: Quat,
    threshold: f32,
) -> Result<Image8> {
    let g = predictor.grid_size();
    let views: Vec<_> = instances.iter().map(|i| &i.views[0]).collect();
    let shapes = predictor.shapes(&views)?;
    let poses = predictor.poses(&views)?;
    let cols = 5;
    let (w, h) = (
        cols * (TILE + GAP) + GAP,
        instances.len() * (TILE + GAP) + GAP,
    );
    let mut sheet = Image8 {
        width: w,
        height: h,
        channels: 3,
        data: vec![200; w * h * 3],
    };
    let fixed = display_pose();
    for (row, ((inst, shape), pred)) in instances.iter().zip(&shapes).zip(&poses).enumerate() {
        let view = &inst.views[0];
        let side = (view.rgb.len() / 3).isqrt();
        let rgb = Image8 {
            width: side,
            height: side,
            channels: 3,
            data: view.rgb.clone(),
        };
        let truth = inst.voxels.clone().unwrap_or_default();
        let aligned = align::rotate_grid(shape, g, &alignment);
        let predicted_pose = Pose {
            rotation: align::align_rotation(&alignment, pred.pose.rotation),
            translation: pred.pose.translation,
        };
        let tiles = [
            rgb,
            render(&truth, g, &fixed, 0.5),
            render(&aligned, g, &fixed, threshold),
            render(&truth, g, &predicted_pose, 0.5),
            view.true_pose.map_or_else(
                || render(&[], g, &fixed, 0.5),
                |p| render(&truth, g, &p, 0.5),
            ),
        ];
        for (c, t) in tiles.iter().enumerate() {
            blit(
                &mut sheet,
                t,
                GAP + c * (TILE + GAP),
                GAP + row * (TILE + GAP),
            );
        }
    }
    Ok(sheet)
}

/// The true and predicted camera positions (azimuth, elevation) of every scored image.
///
/// # Errors
/// If the plot cannot be written.
pub fn pose_distribution(metrics: &Metrics, path: &Path) -> Result<()> {
    let true_pts: Vec<(f32, f32)> = metrics
        .per_image
        .iter()
        .filter_map(|s| s.true_azimuth_elevation_deg)
        .collect();
    let pred_pts: Vec<(f32, f32)> = metrics
        .per_image
        .iter()
        .filter_map(|s| s.predicted_azimuth_elevation_deg)
        .collect();
    let blue = RGBColor(40, 90, 200);
    let red = RGBColor(210, 50, 40);
    plot::scatter_panels(
        path,
        ("azimuth (deg)", "elevation (deg)"),
        (0.0, 360.0),
        (-90.0, 90.0),
        &[
            ("true camera positions", vec![("true", true_pts, blue)]),
            ("predicted (aligned)", vec![("predicted", pred_pts, red)]),
        ],
        (1000, 420),
    )
}

/// Writes `shapes.png` (for the first `n` objects) and `poses.png` into `out`.
///
/// # Errors
/// If a prediction or a file fails.
pub fn write_all(
    predictor: &mut dyn Predictor,
    instances: &[&Instance],
    metrics: &Metrics,
    out: &Path,
    n: usize,
) -> Result<()> {
    let a = metrics.alignment;
    let alignment = Quat::new(a[0], a[1], a[2], a[3]).unwrap_or(Quat::IDENTITY);
    let chosen: Vec<&Instance> = instances.iter().take(n).copied().collect();
    let sheet = shape_pose_sheet(predictor, &chosen, alignment, metrics.threshold)?;
    io::write_png(&out.join("shapes.png"), &sheet)?;
    if metrics
        .per_image
        .iter()
        .any(|s| s.predicted_azimuth_elevation_deg.is_some())
    {
        pose_distribution(metrics, &out.join("poses.png"))?;
    }
    Ok(())
}
