//! The consistency loss of the **true** shape against a rotation offset: for instances of a
//! dataset with ground-truth voxels, each view's loss under its true pose turned by an azimuth
//! offset (-180..180 deg, the elevation kept), for depth and for mask observations.
//!
//! What it answers: does the loss have a basin at offset 0 for each observation kind, how deep
//! is it against the loss of the 180-deg turn (the front/back flip), and how large are the
//! differences REINFORCE sees between hypotheses (the reward scale of each kind).
//!
//! ```sh
//! cargo run --release -p mvc-train --example loss_landscape -- DATA OUT [INSTANCES] [STEP_DEG]
//! ```
//! With `MVC_LANDSCAPE=tz` the offset is added to the translation's z (the distance) instead,
//! in steps of STEP_DEG / 360 grid units over +-0.5.
//! Writes `OUT/landscape.csv` (offset, mean depth loss, mean mask loss, and each normalised
//! to [0, 1] over the offsets) and `OUT/landscape.png`, and prints a summary.

use std::path::PathBuf;

use anyhow::{Context, Result, anyhow};
use mvc_infer::consistency::{self, DepthSamples, Observation, RaySettings, View};
use mvc_infer::geometry::{Pose, Quat};
use mvc_infer::grid::Grid;
use mvc_train::data::dataset::{Dataset, Split};
use mvc_train::plot::{self, Series};
use rayon::prelude::*;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [data, out, rest @ ..] = args.as_slice() else {
        return Err(anyhow!(
            "usage: loss_landscape DATA OUT [INSTANCES (20)] [STEP_DEG (5)]"
        ));
    };
    let n: usize = rest.first().map_or(Ok(20), |s| s.parse())?;
    let step: f32 = rest.get(1).map_or(Ok(5.0), |s| s.parse())?;
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out).with_context(|| format!("{}", out.display()))?;
    let (set, _) = Dataset::load(data.as_ref(), Some(Split::Val))?;
    let g = set.meta.grid_size;
    let mut depths = vec![0.0; consistency::DEFAULT_DEPTH_SAMPLE_COUNT];
    let (near, far) = consistency::DEFAULT_DEPTH_RANGE;
    DepthSamples::linspace(near, far, &mut depths).map_err(|e| anyhow!("{e}"))?;
    let settings =
        RaySettings::with_defaults(DepthSamples::new(&depths).map_err(|e| anyhow!("{e}"))?);
    let tz = std::env::var("MVC_LANDSCAPE").is_ok_and(|v| v == "tz");
    let offsets: Vec<f32> = (0..)
        .map(|i| -180.0 + step * i as f32)
        .take_while(|&o| o <= 180.0 + 1e-3)
        .map(|o| if tz { o / 360.0 } else { o })
        .collect();
    // (instance, view) pairs: the first 2 views of the first n instances.
    let pairs: Vec<(usize, usize)> = (0..set.instances.len().min(n))
        .flat_map(|i| (0..set.instances[i].views.len().min(2)).map(move |v| (i, v)))
        .collect();
    // sums[o] = (depth, mask) summed over pairs.
    let per_pair: Vec<Vec<(f32, f32)>> = pairs
        .par_iter()
        .map(|&(i, v)| -> Result<Vec<(f32, f32)>> {
            let inst = &set.instances[i];
            let vox = inst.voxels.as_ref().ok_or_else(|| anyhow!("no voxels"))?;
            let grid = Grid::new(vox, g).map_err(|e| anyhow!("{e}"))?;
            let view = &inst.views[v];
            let pose = view.true_pose.ok_or_else(|| anyhow!("no true pose"))?;
            let (az, el) = pose.rotation.azimuth_elevation();
            let depth = view.depth.as_deref().ok_or_else(|| anyhow!("no depth"))?;
            offsets
                .iter()
                .map(|o| {
                    let p = if tz {
                        Pose {
                            rotation: pose.rotation,
                            translation: pose.translation
                                + mvc_infer::geometry::Vec3::new(0.0, 0.0, *o),
                        }
                    } else {
                        Pose {
                            rotation: Quat::from_azimuth_elevation(az + o.to_radians(), el),
                            translation: pose.translation,
                        }
                    };
                    let l = |obs| {
                        consistency::loss(
                            &grid,
                            &View {
                                intrinsics: view.intrinsics,
                                pose: p,
                                observation: obs,
                            },
                            &settings,
                        )
                        .map_err(|e| anyhow!("{e}"))
                    };
                    Ok((
                        l(Observation::Depth(depth))?,
                        l(Observation::Mask(&view.mask))?,
                    ))
                })
                .collect()
        })
        .collect::<Result<_>>()?;
    let m = per_pair.len() as f32;
    let mean: Vec<(f32, f32)> = (0..offsets.len())
        .map(|o| {
            let (d, k) = per_pair
                .iter()
                .fold((0.0, 0.0), |(a, b), p| (a + p[o].0, b + p[o].1));
            (d / m, k / m)
        })
        .collect();
    let norm = |f: &dyn Fn(&(f32, f32)) -> f32| -> Vec<f32> {
        let v: Vec<f32> = mean.iter().map(f).collect();
        let (lo, hi) = v
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        v.iter().map(|x| (x - lo) / (hi - lo).max(1e-12)).collect()
    };
    let (nd, nm) = (norm(&|p| p.0), norm(&|p| p.1));
    let mut csv = String::from("offset_deg,depth,mask,depth_normalised,mask_normalised\n");
    for (i, o) in offsets.iter().enumerate() {
        csv += &format!("{o},{},{},{},{}\n", mean[i].0, mean[i].1, nd[i], nm[i]);
    }
    std::fs::write(out.join("landscape.csv"), csv)?;
    let pts = |v: &[f32]| offsets.iter().copied().zip(v.iter().copied()).collect();
    plot::line_panels(
        &out.join("landscape.png"),
        &format!(
            "consistency loss of the true shape vs azimuth offset ({} views of {data})",
            pairs.len()
        ),
        "azimuth offset, degrees",
        &[
            (
                "mean loss",
                vec![
                    Series {
                        label: "depth",
                        points: pts(&mean.iter().map(|p| p.0).collect::<Vec<_>>()),
                    },
                    Series {
                        label: "mask",
                        points: pts(&mean.iter().map(|p| p.1).collect::<Vec<_>>()),
                    },
                ],
            ),
            (
                "normalised",
                vec![
                    Series {
                        label: "depth",
                        points: pts(&nd),
                    },
                    Series {
                        label: "mask",
                        points: pts(&nm),
                    },
                ],
            ),
        ],
        (900, 700),
    )?;
    // Summary: the basin at 0 against the flip at 180 and the mean over offsets, per kind, and
    // the fraction of views whose loss is lowest within 15 deg of 0 / of the flip.
    let at = |deg: f32| {
        offsets
            .iter()
            .position(|&o| (o - deg).abs() < step * 0.5 / if tz { 360.0 } else { 1.0 })
            .unwrap_or(0)
    };
    let (i0, i180) = (at(0.0), at(180.0));
    for (kind, pick) in [("depth", 0usize), ("mask", 1)] {
        let val = |p: &(f32, f32)| if pick == 0 { p.0 } else { p.1 };
        let avg = mean.iter().map(val).sum::<f32>() / mean.len() as f32;
        let (mut near0, mut near180) = (0, 0);
        for p in &per_pair {
            let best = (0..p.len())
                .min_by(|&a, &b| val(&p[a]).total_cmp(&val(&p[b])))
                .unwrap_or(0);
            let o = offsets[best];
            if o.abs() <= 15.0 {
                near0 += 1;
            } else if o.abs() >= 165.0 {
                near180 += 1;
            }
        }
        println!(
            "{kind}: loss at 0 {:.4}, at 180 {:.4}, mean over offsets {:.4}; (flip - 0) / (mean - 0) = {:.3}; minimum within 15 deg of 0 for {:.0}% of views, of the flip for {:.0}%",
            val(&mean[i0]),
            val(&mean[i180]),
            avg,
            (val(&mean[i180]) - val(&mean[i0])) / (avg - val(&mean[i0])).max(1e-12),
            100.0 * near0 as f32 / m,
            100.0 * near180 as f32 / m,
        );
    }
    println!("wrote {}", out.display());
    Ok(())
}
