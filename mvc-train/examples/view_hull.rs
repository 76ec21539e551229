//! What an instance's views determine of its shape: the **view hull**, every voxel that no
//! view shows to be empty, scored against the true voxels. A cell is carved when its centre
//! projects onto a background pixel of a view (the mask), or, with depth, lies in front of
//! the visible surface of that pixel by more than one cell. The consistency loss reads the
//! same pixels (their centres' rays), so with the true poses no loss on these views can tell
//! a shape from its hull: the hull's IoU bounds what multi-view supervision shows of one
//! instance (a network can still learn the rest from the category, as the mean shape shows).
//!
//! ```sh
//! cargo run --release -p mvc-train --example view_hull -- DATA [SPLIT (test)] [VIEWS (all)]
//! ```
//! Prints the mean IoU of the mask hull and of the depth hull of the split's instances with
//! their true voxels, from the first VIEWS views of each, and the fraction of the true voxels
//! the depth hull keeps (the rest some view shows empty: parts thinner than a pixel, which
//! the voxels hold as whole cells).

use anyhow::{Result, anyhow};
use mvc_infer::geometry::Vec3;
use mvc_train::data::dataset::{Dataset, Instance, Split};
use mvc_train::data::voxelize::cell_centre;
use mvc_train::metrics::iou;
use rayon::prelude::*;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [data, rest @ ..] = args.as_slice() else {
        return Err(anyhow!(
            "usage: view_hull DATA [SPLIT (test)] [VIEWS (all)]"
        ));
    };
    let split = match rest.first().map(String::as_str) {
        None | Some("test") => Split::Test,
        Some("val") => Split::Val,
        Some("train") => Split::Train,
        Some(s) => return Err(anyhow!("unknown split {s}")),
    };
    let views: usize = rest.get(1).map_or(Ok(usize::MAX), |s| s.parse())?;
    let (set, _) = Dataset::load(data.as_ref(), Some(split))?;
    let g = set.meta.grid_size;
    let scores: Vec<(f64, f64, f64)> = set
        .instances
        .par_iter()
        .map(|inst| hull_ious(inst, g, views))
        .collect::<Result<_>>()?;
    let n = scores.len() as f64;
    let (mask, depth, kept) = scores
        .iter()
        .fold((0.0, 0.0, 0.0), |(a, b, c), &(m, d, k)| {
            (a + m, b + d, c + k)
        });
    let used = set
        .instances
        .first()
        .map_or(0, |i| i.views.len().min(views));
    println!(
        "{data}: {} instances, {used} views each: mask hull IoU {:.3}, depth hull IoU {:.3}, \
         true voxels kept by the depth hull {:.3}",
        scores.len(),
        mask / n,
        depth / n,
        kept / n
    );
    Ok(())
}

/// The IoU of the mask hull and of the depth hull of `inst`'s first `views` views with its
/// true voxels, and the fraction of the true voxels the depth hull keeps.
fn hull_ious(inst: &Instance, g: usize, views: usize) -> Result<(f64, f64, f64)> {
    let truth = inst.voxels.as_ref().ok_or_else(|| anyhow!("no voxels"))?;
    let cell = 2.0 / (g - 1) as f32;
    let centre = |i: usize| cell_centre(i, g);
    // 1 kept, 0 carved (as the voxels: `metrics::iou` scores them).
    let mut mask_hull = vec![1.0f32; g * g * g];
    let mut depth_hull = vec![1.0f32; g * g * g];
    for view in inst.views.iter().take(views) {
        let pose = view.true_pose.ok_or_else(|| anyhow!("no true pose"))?;
        let depth = view.depth.as_deref().ok_or_else(|| anyhow!("no depth"))?;
        let k = view.intrinsics;
        for z in 0..g {
            for y in 0..g {
                for x in 0..g {
                    let at = (z * g + y) * g + x;
                    let p = pose.to_camera(Vec3::new(centre(x), centre(y), centre(z)));
                    let Some((u, v)) = k.project(p) else { continue };
                    if u < 0.0 || v < 0.0 || u >= k.width as f32 || v >= k.height as f32 {
                        continue;
                    }
                    let px = v as usize * k.width + u as usize;
                    if view.mask[px] < 0.5 {
                        mask_hull[at] = 0.0;
                        depth_hull[at] = 0.0;
                    } else if p.z < depth[px] - cell {
                        depth_hull[at] = 0.0;
                    }
                }
            }
        }
    }
    let (kept, occupied) = depth_hull
        .iter()
        .zip(truth)
        .filter(|(_, t)| **t > 0.5)
        .fold((0usize, 0usize), |(k, n), (&h, _)| {
            (k + usize::from(h > 0.5), n + 1)
        });
    Ok((
        f64::from(iou(&mask_hull, truth, 0.5)),
        f64::from(iou(&depth_hull, truth, 0.5)),
        kept as f64 / occupied.max(1) as f64,
    ))
}
