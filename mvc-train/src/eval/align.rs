//! The frame alignment of the evaluation (SPEC section 7, the paper's "prediction frame
//! alignment"): the learned canonical frame is arbitrary, so before scoring, find the rotation
//! `A` that best aligns predicted shapes with the ground-truth frame on a few validation images,
//! by maximising voxel overlap (soft IoU of the rotated predictions against the true voxels).
//!
//! Search: about 4000 rotations spread uniformly over SO(3) (a seeded sample of uniform unit
//! quaternions, ~17 degrees apart) scored on grids downsampled to 16^3, then the best few refined
//! at full resolution by a local search of shrinking rotations (10 degrees down to 0.25).
//! Applying `A`: a predicted shape `s` becomes `s'(p) = s(A^T p)`; a predicted pose `(R, t)`
//! (camera to predicted frame) becomes `(A R, t)`.

use mvc_infer::geometry::{Mat3, Quat, Vec3};
use mvc_infer::grid::Grid;
use rand::RngExt;
use rayon::prelude::*;

/// The rotation of `values` (a `g^3` grid) by `a`: `out(p) = in(a^T p)` at every cell centre,
/// trilinear, zero outside.
pub fn rotate_grid(values: &[f32], g: usize, a: &Quat) -> Vec<f32> {
    let Ok(grid) = Grid::new(values, g) else {
        return vec![0.0; values.len()];
    };
    let at = a.to_matrix().transpose();
    let c = |i: usize| -1.0 + 2.0 * i as f32 / (g - 1) as f32;
    (0..g * g * g)
        .map(|n| {
            let p = Vec3::new(c(n % g), c((n / g) % g), c(n / (g * g)));
            grid.sample(at.mul_vec(p)).value
        })
        .collect()
}

/// A `g^3` grid averaged down by 2 per axis (`g` even).
pub fn downsample(values: &[f32], g: usize) -> Vec<f32> {
    let h = g / 2;
    let mut out = vec![0.0; h * h * h];
    for z in 0..g {
        for y in 0..g {
            for x in 0..g {
                out[((z / 2) * h + y / 2) * h + x / 2] += values[(z * g + y) * g + x] * 0.125;
            }
        }
    }
    out
}

/// Soft IoU `sum p t / sum (p + t - p t)` of probabilities `p` against truth `t`.
pub fn soft_iou(p: &[f32], t: &[f32]) -> f32 {
    let (mut i, mut u) = (0.0f32, 0.0f32);
    for (&a, &b) in p.iter().zip(t) {
        i += a * b;
        u += a + b - a * b;
    }
    if u > 0.0 { i / u } else { 1.0 }
}

/// The mean soft IoU of the predictions rotated by `a` against the truths.
fn score(preds: &[Vec<f32>], truths: &[Vec<f32>], g: usize, a: &Quat) -> f32 {
    preds
        .iter()
        .zip(truths)
        .map(|(p, t)| soft_iou(&rotate_grid(p, g, a), t))
        .sum::<f32>()
        / preds.len().max(1) as f32
}

/// A uniform random rotation (Shoemake's method).
fn uniform_rotation(rng: &mut impl rand::Rng) -> Quat {
    let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (t2, t3) = (std::f32::consts::TAU * u2, std::f32::consts::TAU * u3);
    Quat::new(a * t2.sin(), a * t2.cos(), b * t3.sin(), b * t3.cos()).unwrap_or(Quat::IDENTITY)
}

/// The alignment found and its overlap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Alignment {
    /// The rotation from the predicted frame to the ground-truth frame.
    pub rotation: Quat,
    /// Mean soft IoU of the aligned predictions on the alignment set.
    pub score: f32,
    /// The same without alignment (the identity).
    pub identity_score: f32,
}

/// Finds the rotation that best aligns predicted shapes (`g^3` grids of probabilities) with
/// their ground-truth voxels.
pub fn find_alignment(preds: &[Vec<f32>], truths: &[Vec<f32>], g: usize) -> Alignment {
    let identity_score = score(preds, truths, g, &Quat::IDENTITY);
    let halve = g.is_multiple_of(2) && g >= 8;
    let (small_p, small_t): (Vec<Vec<f32>>, Vec<Vec<f32>>) = if halve {
        (
            preds.iter().map(|p| downsample(p, g)).collect(),
            truths.iter().map(|t| downsample(t, g)).collect(),
        )
    } else {
        (preds.to_vec(), truths.to_vec())
    };
    let gs = if halve { g / 2 } else { g };
    let mut rng = crate::train::rng::seeded(0x5eed);
    let mut candidates: Vec<Quat> = vec![Quat::IDENTITY];
    candidates.extend((0..4000).map(|_| uniform_rotation(&mut rng)));
    let mut scored: Vec<(f32, Quat)> = candidates
        .par_iter()
        .map(|q| (score(&small_p, &small_t, gs, q), *q))
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let refined: Vec<(f32, Quat)> = scored
        .iter()
        .take(4)
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&&(_, q)| refine(preds, truths, g, q))
        .collect();
    let best = refined
        .into_iter()
        .fold((f32::NEG_INFINITY, Quat::IDENTITY), |a, b| {
            if b.0 > a.0 { b } else { a }
        });
    Alignment {
        rotation: best.1,
        score: best.0,
        identity_score,
    }
}

/// Local search around `q`: try small rotations about the 3 axes both ways, keep improvements,
/// halve the step when none helps.
fn refine(preds: &[Vec<f32>], truths: &[Vec<f32>], g: usize, q: Quat) -> (f32, Quat) {
    let mut best = (score(preds, truths, g, &q), q);
    let mut step = 10f32.to_radians();
    let axes = [
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    while step > 0.25f32.to_radians() {
        let mut improved = false;
        for axis in axes {
            for sign in [1.0, -1.0] {
                let cand = Quat::from_axis_angle(axis, sign * step) * best.1;
                let s = score(preds, truths, g, &cand);
                if s > best.0 {
                    best = (s, cand);
                    improved = true;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    best
}

/// A predicted camera rotation (camera to predicted frame) in the ground-truth frame.
pub fn align_rotation(alignment: &Quat, predicted: Quat) -> Quat {
    *alignment * predicted
}

/// `A R` as a matrix, for tests.
pub fn aligned_matrix(alignment: &Quat, predicted: &Mat3) -> Mat3 {
    alignment.to_matrix().mul_mat(predicted)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An asymmetric "L" of boxes.
    fn shape(g: usize) -> Vec<f32> {
        let c = |i: usize| -1.0 + 2.0 * i as f32 / (g - 1) as f32;
        (0..g * g * g)
            .map(|n| {
                let (x, y, z) = (c(n % g), c((n / g) % g), c(n / (g * g)));
                let bar = x.abs() < 0.7 && y.abs() < 0.15 && z.abs() < 0.15;
                let post = (x - 0.55).abs() < 0.15 && y > -0.15 && y < 0.6 && z.abs() < 0.15;
                let foot = (z - 0.3).abs() < 0.25 && (x + 0.55).abs() < 0.12 && y.abs() < 0.12;
                if bar || post || foot { 1.0 } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_rotation() {
        let g = 32;
        let truth = shape(g);
        // Predictions live in a frame rotated by `r`: pred(p) = truth(r p), so A = r.
        let r = Quat::from_axis_angle(Vec3::new(0.3, 0.9, -0.3) * (1.0 / 0.9950), 2.1);
        let pred = rotate_grid(&truth, g, &r.conjugate());
        let a = find_alignment(&[pred], &[truth], g);
        let err = a.rotation.angle_to(r).to_degrees();
        assert!(
            err < 5.0,
            "alignment off by {err} degrees (score {})",
            a.score
        );
        // Trilinear resampling blurs the thin bars: a perfect alignment scores about 0.7.
        assert!(a.score > 0.6 && a.score > a.identity_score + 0.3, "{a:?}");
    }
}
