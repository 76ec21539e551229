//! The ray-consistency loss in `f64`, per pixel and per sample, as SPEC section 3 writes it.
//!
//! Grid: `G^3` values indexed `[z][y][x]`, coordinate `c` in [-1, 1] at continuous index
//! `(c + 1) (G - 1) / 2`, zero outside (restated from `mvc_infer::grid`).
//! For pixel `p` with samples `d_1..d_N`: `x_i = 1 - T(occ, R (l_i - t))`, `P_i = x_1 ... x_i`,
//! `q_i = P_{i-1} (1 - x_i)`, `q_{N+1} = P_N`, `L_p = w_p sum_i q_i psi_i`, view loss the mean
//! over pixels. Every sample of every ray is evaluated (no skipping).

use nalgebra::Vector3;

use crate::geometry::{Camera, Pose};

/// The observation's kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Depth image.
    Depth,
    /// Mask, 1 = foreground.
    Mask,
}

/// The loss's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Depth samples, increasing.
    pub depths: Vec<f64>,
    /// Depth of background pixels, `d_max`.
    pub background_depth: f64,
    /// Weight of background pixels.
    pub background_weight: f64,
}

/// One view: camera, pose, and observation (row-major, one value per pixel).
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// Intrinsics.
    pub camera: Camera,
    /// Pose.
    pub pose: Pose,
    /// Depth or mask.
    pub kind: Kind,
    /// The observation.
    pub observation: Vec<f64>,
}

/// A cubic grid of `size^3` values.
#[derive(Clone, Copy, Debug)]
pub struct Grid<'a> {
    /// The values, `[z][y][x]`.
    pub values: &'a [f64],
    /// Cells a side.
    pub size: usize,
}

impl Grid<'_> {
    /// The continuous index of a shape-frame point.
    pub fn index(&self, p: &Vector3<f64>) -> Vector3<f64> {
        p.map(|c| (c + 1.0) * (self.size - 1) as f64 / 2.0)
    }

    /// The inside corners around `p` and their trilinear weights.
    pub fn corners(&self, p: &Vector3<f64>) -> Vec<(usize, f64)> {
        let g = self.index(p);
        let base = g.map(f64::floor);
        let f = g - base;
        let n = self.size as i64;
        let mut out = Vec::new();
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let (i, j, k) = (base.x as i64 + dx, base.y as i64 + dy, base.z as i64 + dz);
                    if [i, j, k].iter().all(|&v| (0..n).contains(&v)) {
                        let w = (if dx == 1 { f.x } else { 1.0 - f.x })
                            * (if dy == 1 { f.y } else { 1.0 - f.y })
                            * (if dz == 1 { f.z } else { 1.0 - f.z });
                        out.push((((k * n + j) * n + i) as usize, w));
                    }
                }
            }
        }
        out
    }

    /// The trilinear sample at a shape-frame point (zero padding).
    pub fn sample(&self, p: &Vector3<f64>) -> f64 {
        self.corners(p)
            .iter()
            .map(|&(i, w)| self.values[i] * w)
            .sum()
    }
}

/// The shape-frame sample points of pixel `(u, v)`.
pub fn sample_points(view: &View, settings: &Settings, u: usize, v: usize) -> Vec<Vector3<f64>> {
    settings
        .depths
        .iter()
        .map(|&d| view.pose.to_shape(&view.camera.point(u, v, d)))
        .collect()
}

/// The event costs `psi_1 .. psi_{N+1}` and the weight `w_p` of pixel `index`.
pub fn costs(view: &View, settings: &Settings, index: usize) -> (Vec<f64>, f64) {
    let o = view.observation[index];
    match view.kind {
        Kind::Depth => {
            let mut psi: Vec<f64> = settings.depths.iter().map(|d| (o - d).abs()).collect();
            psi.push((settings.background_depth - o).abs());
            let w = if o >= settings.background_depth {
                settings.background_weight
            } else {
                1.0
            };
            (psi, w)
        }
        Kind::Mask => {
            let mut psi = vec![(o - 1.0).abs(); settings.depths.len()];
            psi.push(o.abs());
            let w = if o < 0.5 {
                settings.background_weight
            } else {
                1.0
            };
            (psi, w)
        }
    }
}

/// The emptiness `x_i = 1 - o_i` of every sample of pixel `(u, v)`.
pub fn emptiness(
    grid: &Grid<'_>,
    view: &View,
    settings: &Settings,
    u: usize,
    v: usize,
) -> Vec<f64> {
    sample_points(view, settings, u, v)
        .iter()
        .map(|p| 1.0 - grid.sample(p))
        .collect()
}

/// The event probabilities `q_1 .. q_{N+1}` of a ray with emptiness `x`.
pub fn event_probabilities(x: &[f64]) -> Vec<f64> {
    let mut q = Vec::with_capacity(x.len() + 1);
    for i in 0..x.len() {
        let reach: f64 = x[..i].iter().product();
        q.push(reach * (1.0 - x[i]));
    }
    q.push(x.iter().product());
    q
}

/// The view loss: the mean over pixels of `w_p sum_i q_i psi_i`.
pub fn loss(grid: &Grid<'_>, view: &View, settings: &Settings) -> f64 {
    let c = &view.camera;
    let mut total = 0.0;
    for v in 0..c.height {
        for u in 0..c.width {
            let q = event_probabilities(&emptiness(grid, view, settings, u, v));
            let (psi, w) = costs(view, settings, v * c.width + u);
            total += w * q.iter().zip(&psi).map(|(q, p)| q * p).sum::<f64>();
        }
    }
    total / (c.width * c.height) as f64
}

/// Which formula [`voxel_gradient`] uses for `dL_p/dx_k`, with `L_p = psi_1 + sum_i P_i
/// (psi_{i+1} - psi_i)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Formula {
    /// The exact derivative, `sum_{i>=k} (psi_{i+1} - psi_i) prod_{j<=i, j!=k} x_j`, expanded
    /// term by term (quadratic in N, no division).
    Exact,
    /// The original code's `sum_{i>=k} (psi_{i+1} - psi_i) P_i / max(x_k, 1e-8)`, which is wrong
    /// where a sample is fully occupied (`x_k = 0`).
    OriginalClamp,
}

/// The gradient of the view loss with respect to every voxel.
pub fn voxel_gradient(
    grid: &Grid<'_>,
    view: &View,
    settings: &Settings,
    formula: Formula,
) -> Vec<f64> {
    let c = &view.camera;
    let npix = (c.width * c.height) as f64;
    let mut grad = vec![0.0; grid.values.len()];
    for v in 0..c.height {
        for u in 0..c.width {
            let points = sample_points(view, settings, u, v);
            let x: Vec<f64> = points.iter().map(|p| 1.0 - grid.sample(p)).collect();
            let (psi, w) = costs(view, settings, v * c.width + u);
            let n = x.len();
            for k in 0..n {
                let dx = match formula {
                    Formula::Exact => (k..n)
                        .map(|i| {
                            let others: f64 = (0..=i).filter(|&j| j != k).map(|j| x[j]).product();
                            (psi[i + 1] - psi[i]) * others
                        })
                        .sum::<f64>(),
                    Formula::OriginalClamp => {
                        let s: f64 = (k..n)
                            .map(|i| (psi[i + 1] - psi[i]) * x[..=i].iter().product::<f64>())
                            .sum();
                        s / x[k].max(1e-8)
                    }
                };
                // x = 1 - o and o = sum of weights times voxels.
                for (idx, wt) in grid.corners(&points[k]) {
                    grad[idx] += -dx * wt * w / npix;
                }
            }
        }
    }
    grad
}
