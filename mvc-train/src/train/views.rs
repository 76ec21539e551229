//! The consistency loss of a batch: every instance's predicted shape against its verification
//! views, in parallel over instances (each task walks its views in order and accumulates one
//! gradient buffer, so results do not depend on the number of threads). The loss runs eight
//! rays at a time over a zero-padded copy of each shape (`consistency_lanes`), which gives the
//! same bits as `consistency::loss_and_gradient`.

use anyhow::{Result, anyhow};
use mvc_infer::consistency::{PoseGradient, RaySettings, View};
use mvc_infer::consistency_lanes::{self, PaddedGrid};
use mvc_infer::grid::Grid;
use rayon::prelude::*;

/// One instance's shape and the views it must explain.
pub struct ShapeViews<'a> {
    /// The predicted occupancy, `G^3` values in the grid layout.
    pub occupancy: &'a [f32],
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
/// If a shape or a view is invalid (non-finite values, wrong sizes).
pub fn evaluate(
    shapes: &[ShapeViews<'_>],
    grid_size: usize,
    settings: &RaySettings<'_>,
) -> Result<Vec<ShapeResult>> {
    shapes
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let grid = Grid::new(s.occupancy, grid_size)
                .map_err(|e| anyhow!("shape {i}: predicted occupancy: {e}"))?;
            // The zero-padded copy and gradient of `consistency_lanes` (the same bits).
            let len = consistency_lanes::padded_len(grid_size)
                .ok_or_else(|| anyhow!("a grid of side {grid_size} is too large"))?;
            let mut buf = vec![0.0f32; len];
            let padded = PaddedGrid::new(&grid, &mut buf).map_err(|e| anyhow!("shape {i}: {e}"))?;
            let mut padded_grad = vec![0.0f32; len];
            let mut losses = Vec::with_capacity(s.views.len());
            let mut pose_grads = Vec::with_capacity(s.views.len());
            for (v, view) in s.views.iter().enumerate() {
                let (l, g) =
                    consistency_lanes::loss_and_gradient(&padded, view, settings, &mut padded_grad)
                        .map_err(|e| anyhow!("shape {i}, view {v}: {e}"))?;
                losses.push(l);
                pose_grads.push(g);
            }
            let mut d_occupancy = vec![0.0f32; s.occupancy.len()];
            consistency_lanes::unpad(&padded_grad, grid_size, &mut d_occupancy)
                .map_err(|e| anyhow!("shape {i}: {e}"))?;
            Ok(ShapeResult {
                losses,
                pose_grads,
                d_occupancy,
            })
        })
        .collect()
}
