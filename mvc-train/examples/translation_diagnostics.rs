//! Where a trained model's translation error comes from, on one split (default: test).
//!
//! ```sh
//! cargo run --release -p mvc-train --example translation_diagnostics -- RUN DATA [SPLIT]
//! ```
//! Prints, per camera axis, the mean and spread of the predicted minus the true translation
//! (a mean far from 0 is a bias the whole split shares), the mean error, the error left once
//! that bias is removed, and the predicted shapes' offset: the occupancy-weighted centroid of
//! each predicted shape minus its true voxels' centroid, in the shape frame, and the
//! whole-cell shift of each predicted shape (thresholded at 0.5) that best matches its true
//! voxels, with the IoU before and after it. A shape moved by
//! `s` is rendered the same with the translation `t - R^T s`, so the last line's error (each
//! view's translation corrected by its own predicted shape's offset) is what is left once the
//! shape and the pose agree on where the object is. The frame alignment is not applied: read
//! it for runs whose rotation needs none (no-rot runs whose poses were learned upright).

use anyhow::{Result, anyhow};
use mvc_infer::geometry::Vec3;
use mvc_train::data::dataset::{Dataset, Split, ViewData};
use mvc_train::eval::predict::{CheckpointPredictor, Predictor};

/// The occupancy-weighted centroid of a `(g, g, g)` `[z][y][x]` grid in the shape frame
/// (cell `i` at `-1 + 2 i / (g - 1)`), or `None` for an empty grid.
fn centroid(occ: &[f32], g: usize) -> Option<Vec3> {
    let (mut sum, mut w) = ([0.0f64; 3], 0.0f64);
    let coord = |i: usize| -1.0 + 2.0 * i as f64 / (g - 1) as f64;
    for (n, &o) in occ.iter().enumerate() {
        let (x, y, z) = (n % g, (n / g) % g, n / (g * g));
        let o = f64::from(o);
        sum[0] += o * coord(x);
        sum[1] += o * coord(y);
        sum[2] += o * coord(z);
        w += o;
    }
    (w > 0.0).then(|| {
        Vec3::new(
            (sum[0] / w) as f32,
            (sum[1] / w) as f32,
            (sum[2] / w) as f32,
        )
    })
}

/// The IoU of `pred >= 0.5` moved by `(dx, dy, dz)` cells with `truth`.
fn shifted_iou(pred: &[f32], truth: &[f32], g: usize, d: [i32; 3]) -> f32 {
    let (mut inter, mut union) = (0u32, 0u32);
    let gi = g as i32;
    for z in 0..gi {
        for y in 0..gi {
            for x in 0..gi {
                let t = truth[((z * gi + y) * gi + x) as usize] >= 0.5;
                let (sx, sy, sz) = (x - d[0], y - d[1], z - d[2]);
                let inside =
                    (0..gi).contains(&sx) && (0..gi).contains(&sy) && (0..gi).contains(&sz);
                let p = inside && pred[((sz * gi + sy) * gi + sx) as usize] >= 0.5;
                inter += u32::from(p && t);
                union += u32::from(p || t);
            }
        }
    }
    if union == 0 {
        1.0
    } else {
        inter as f32 / union as f32
    }
}

/// The whole-cell shift within 3 cells a side that maximises [`shifted_iou`], with the IoU
/// unshifted and shifted.
fn best_shift(pred: &[f32], truth: &[f32], g: usize) -> ([i32; 3], f32, f32) {
    let mut best = ([0; 3], shifted_iou(pred, truth, g, [0; 3]));
    let unshifted = best.1;
    for dz in -3..=3 {
        for dy in -3..=3 {
            for dx in -3..=3 {
                let iou = shifted_iou(pred, truth, g, [dx, dy, dz]);
                if iou > best.1 {
                    best = ([dx, dy, dz], iou);
                }
            }
        }
    }
    (best.0, unshifted, best.1)
}

fn mean_sd(v: &[f32]) -> (f32, f32) {
    let n = v.len().max(1) as f32;
    let m = v.iter().sum::<f32>() / n;
    (
        m,
        (v.iter().map(|a| (a - m).powi(2)).sum::<f32>() / n).sqrt(),
    )
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run, data, rest @ ..] = args.as_slice() else {
        return Err(anyhow!(
            "usage: translation_diagnostics RUN DATA [train|val|test (test)]"
        ));
    };
    let split = match rest.first().map_or("test", String::as_str) {
        "train" => Split::Train,
        "val" => Split::Val,
        "test" => Split::Test,
        s => return Err(anyhow!("unknown split {s:?} (train, val or test)")),
    };
    let mut p = CheckpointPredictor::open(run.as_ref())?;
    let (set, _) = Dataset::load(data.as_ref(), Some(split))?;
    let views: Vec<(&ViewData, Option<&[f32]>)> = set
        .instances
        .iter()
        .flat_map(|i| i.views.iter().map(|v| (v, i.voxels.as_deref())))
        .collect();
    let only: Vec<&ViewData> = views.iter().map(|(v, _)| *v).collect();
    let poses = p.poses(&only)?;
    if !poses.first().is_some_and(|p| p.translation_predicted) {
        return Err(anyhow!("{run}: the model does not predict the translation"));
    }
    let shapes = p.shapes(&only)?;
    let g = (shapes.first().map_or(0, Vec::len) as f64).cbrt().round() as usize;
    let mut diffs: [Vec<f32>; 3] = Default::default();
    let mut shape_offsets: [Vec<f32>; 3] = Default::default();
    let (mut err, mut corrected) = (Vec::new(), Vec::new());
    let mut shifts: [Vec<f32>; 3] = Default::default();
    let (mut iou_before, mut iou_after, mut shift_corrected) = (Vec::new(), Vec::new(), Vec::new());
    for (((view, voxels), pose), shape) in views.iter().zip(&poses).zip(&shapes) {
        let Some(truth) = view.true_pose else {
            continue;
        };
        let d = pose.pose.translation - truth.translation;
        for (a, v) in d.to_array().into_iter().enumerate() {
            diffs[a].push(v);
        }
        err.push(d.norm());
        let (Some(cp), Some(ct)) = (centroid(shape, g), voxels.and_then(|v| centroid(v, g))) else {
            continue;
        };
        let (cells, before, after) = best_shift(shape, voxels.unwrap_or(&[]), g);
        iou_before.push(before);
        iou_after.push(after);
        let cell = 2.0 / (g - 1) as f32;
        // The shape is moved by -cells to match the truth: its offset is +cells.
        let moved = Vec3::new(
            -cells[0] as f32 * cell,
            -cells[1] as f32 * cell,
            -cells[2] as f32 * cell,
        );
        for (a, v) in moved.to_array().into_iter().enumerate() {
            shifts[a].push(v);
        }
        let r_t = pose.pose.rotation.to_matrix().transpose();
        shift_corrected
            .push((pose.pose.translation + r_t.mul_vec(moved) - truth.translation).norm());
        let s = cp - ct;
        for (a, v) in s.to_array().into_iter().enumerate() {
            shape_offsets[a].push(v);
        }
        // t' = t - R^T s for a shape moved by s: undo it with the predicted rotation.
        corrected.push((pose.pose.translation + r_t.mul_vec(s) - truth.translation).norm());
    }
    println!("{} views of split {split:?}", err.len());
    let mut bias = [0.0f32; 3];
    for (a, d) in diffs.iter().enumerate() {
        let (m, sd) = mean_sd(d);
        bias[a] = m;
        println!(
            "camera {}: predicted - true translation mean {m:+.4}, sd {sd:.4}",
            ["x", "y", "z"][a]
        );
    }
    let (e, _) = mean_sd(&err);
    let unbiased: Vec<f32> = (0..err.len())
        .map(|i| {
            (0..3)
                .map(|a| (diffs[a][i] - bias[a]).powi(2))
                .sum::<f32>()
                .sqrt()
        })
        .collect();
    println!("mean translation error {e:.4}");
    println!(
        "mean translation error with the split's mean bias removed {:.4}",
        mean_sd(&unbiased).0
    );
    for (a, s) in shape_offsets.iter().enumerate() {
        let (m, sd) = mean_sd(s);
        println!(
            "shape {}: predicted - true centroid mean {m:+.4}, sd {sd:.4}",
            ["x", "y", "z"][a]
        );
    }
    println!(
        "mean translation error with each view corrected by its shape's centroid offset {:.4}",
        mean_sd(&corrected).0
    );
    for (a, s) in shifts.iter().enumerate() {
        let (m, sd) = mean_sd(s);
        println!(
            "shape {}: best whole-cell offset mean {m:+.4}, sd {sd:.4}",
            ["x", "y", "z"][a]
        );
    }
    println!(
        "IoU at 0.5 {:.4}, after each shape's best shift {:.4}; translation error corrected by that shift {:.4}",
        mean_sd(&iou_before).0,
        mean_sd(&iou_after).0,
        mean_sd(&shift_corrected).0
    );
    Ok(())
}
