//! The consistency loss of a batch: every instance's predicted shape against its verification
//! views, in parallel over instances (each task walks its views in order and accumulates one
//! gradient buffer, so results do not depend on the number of threads). The loss runs eight
//! rays at a time over a zero-padded copy of each shape (`consistency_lanes`, made once a step by
//! [`pad_shapes`]), which gives the same bits as `consistency::loss_and_gradient`.

use anyhow::{Result, anyhow};
use mvc_infer::consistency::{PoseGradient, RaySettings, View};
use mvc_infer::consistency_lanes::{self, PaddedGrid};
use mvc_infer::grid::Grid;
use rayon::prelude::*;

/// Each shape checked and copied into a zero-padded grid (`consistency_lanes`), in parallel:
/// `occupancy` holds `buffers.len()` shapes of `grid_size^3` values; every buffer becomes one
/// grid, which both the views' losses ([`evaluate`]) and the hypotheses' scores
/// (`scoring::score`) read, so that each shape is padded once a step.
///
/// # Errors
/// If a shape is invalid (non-finite values, out of `[0, 1]`, wrong size).
pub fn pad_shapes<'a>(
    occupancy: &[f32],
    grid_size: usize,
    buffers: &'a mut [Vec<f32>],
) -> Result<Vec<PaddedGrid<'a>>> {
    let len = consistency_lanes::padded_len(grid_size)
        .ok_or_else(|| anyhow!("a grid of side {grid_size} is too large"))?;
    let cells = grid_size.pow(3);
    if occupancy.len() != buffers.len() * cells {
        return Err(anyhow!(
            "{} occupancy values for {} shapes of side {grid_size}",
            occupancy.len(),
            buffers.len()
        ));
    }
    buffers
        .par_iter_mut()
        .zip(occupancy.par_chunks_exact(cells.max(1)))
        .enumerate()
        .map(|(i, (buf, occ))| {
            let grid = Grid::new(occ, grid_size)
                .map_err(|e| anyhow!("shape {i}: predicted occupancy: {e}"))?;
            buf.resize(len, 0.0);
            PaddedGrid::new(&grid, buf).map_err(|e| anyhow!("shape {i}: {e}"))
        })
        .collect()
}

/// One instance's shape and the views it must explain.
pub struct ShapeViews<'a> {
    /// The predicted occupancy, padded ([`pad_shapes`]).
    pub grid: PaddedGrid<'a>,
    /// The verification views (camera, pose, observation).
    pub views: Vec<View<'a>>,
}

/// What one instance's views give back.
#[derive(Clone, Debug)]
pub struct ShapeResult {
    /// The consistency loss of each view.
    pub losses: Vec<f32>,
    /// Each view's pose gradient.
    pub pose_grads: Vec<PoseGradient>,
    /// The sum over the views of `dL_view / d occupancy`.
    pub d_occupancy: Vec<f32>,
}

/// Evaluates every instance's views, in parallel over instances.
///
/// # Errors
/// If a view is invalid (non-finite values, wrong sizes).
pub fn evaluate(shapes: &[ShapeViews<'_>], settings: &RaySettings<'_>) -> Result<Vec<ShapeResult>> {
    shapes
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let g = s.grid.size();
            let len = consistency_lanes::padded_len(g)
                .ok_or_else(|| anyhow!("a grid of side {g} is too large"))?;
            let mut padded_grad = vec![0.0f32; len];
            let mut losses = Vec::with_capacity(s.views.len());
            let mut pose_grads = Vec::with_capacity(s.views.len());
            for (v, view) in s.views.iter().enumerate() {
                let (l, grad) =
                    consistency_lanes::loss_and_gradient(&s.grid, view, settings, &mut padded_grad)
                        .map_err(|e| anyhow!("shape {i}, view {v}: {e}"))?;
                losses.push(l);
                pose_grads.push(grad);
            }
            let mut d_occupancy = vec![0.0f32; g.pow(3)];
            consistency_lanes::unpad(&padded_grad, g, &mut d_occupancy)
                .map_err(|e| anyhow!("shape {i}: {e}"))?;
            Ok(ShapeResult {
                losses,
                pose_grads,
                d_occupancy,
            })
        })
        .collect()
}
