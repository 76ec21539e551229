//! What a trained pose network predicts on its training images, before any alignment: the
//! azimuth histogram of the most probable hypothesis, how many hypotheses sit at the end of
//! their azimuth range (a saturated sigmoid), the entropy and the choice of hypothesis; then
//! whether a fresh discriminator can tell those predictions from the pose prior, both the
//! most probable hypotheses (what the evaluation scores) and hypotheses sampled from the
//! predicted probabilities (what the prior's discriminator sees in training).
//!
//! ```sh
//! cargo run --release -p mvc-train --example pose_diagnostics -- RUN DATA [IMAGES] [STEPS]
//! ```
//! A discriminator loss well below `2 ln 2 = 1.386` means the predictions are far from the
//! prior and the prior's discriminator *could* have said so.

use anyhow::{Result, anyhow};
use mvc_infer::geometry::Quat;
use mvc_train::data::dataset::{Dataset, Split, ViewData};
use mvc_train::eval::predict::{CheckpointPredictor, Predictor};
use mvc_train::nets::Discriminator;
use mvc_train::optim::Adam;
use mvc_train::train::hypotheses::{entropy, most_probable, sample};
use mvc_train::train::prior::{discriminator_step, random_sign};
use mvc_train::train::rng::seeded;
use rand::RngExt;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run, data, rest @ ..] = args.as_slice() else {
        return Err(anyhow!(
            "usage: pose_diagnostics RUN DATA [IMAGES (2000)] [STEPS (4000)]"
        ));
    };
    let images: usize = rest.first().map_or(Ok(2000), |s| s.parse())?;
    let steps: usize = rest.get(1).map_or(Ok(4000), |s| s.parse())?;
    let mut p = CheckpointPredictor::open(run.as_ref())?;
    let (set, _) = Dataset::load(data.as_ref(), Some(Split::Train))?;
    let views: Vec<&ViewData> = set
        .instances
        .iter()
        .flat_map(|i| i.views.iter())
        .take(images)
        .collect();
    let preds = p.poses(&views)?;
    let k = preds.first().map_or(0, |p| p.hypotheses.len());
    let mut hist = [0usize; 36];
    let mut hist_sampled = [0usize; 36];
    let mut chosen = vec![0usize; k];
    let (mut saturated, mut ent) = (0usize, 0.0f32);
    let (mut fakes, mut sampled) = (Vec::new(), Vec::new());
    let mut pick = seeded(3);
    for pr in &preds {
        let probs: Vec<f32> = pr.hypotheses.iter().map(|h| h.2).collect();
        let best = most_probable(&probs);
        chosen[best] += 1;
        ent += entropy(&probs);
        let a = pr.hypotheses[best].0.to_degrees().rem_euclid(360.0);
        hist[((a / 10.0) as usize).min(35)] += 1;
        for (h, &(az, _, _)) in pr.hypotheses.iter().enumerate() {
            // The hypothesis' azimuth within its own range [0, 360) from its offset.
            let local = (az.to_degrees() - 360.0 * h as f32 / k as f32).rem_euclid(360.0);
            if !(1.0..=359.0).contains(&local) {
                saturated += 1;
            }
        }
        fakes.push(Quat::from_azimuth_elevation(
            pr.hypotheses[best].0,
            pr.hypotheses[best].1,
        ));
        let h = sample(&probs, &mut pick);
        let a = pr.hypotheses[h].0.to_degrees().rem_euclid(360.0);
        hist_sampled[((a / 10.0) as usize).min(35)] += 1;
        sampled.push(Quat::from_azimuth_elevation(
            pr.hypotheses[h].0,
            pr.hypotheses[h].1,
        ));
    }
    let n = preds.len();
    println!("{n} training images, K = {k}");
    if preds.first().is_some_and(|p| p.translation_predicted) {
        // Per axis: mean predicted and true offset from (0, 0, 4), their correlation, and the
        // mean distance between predicted and true translation.
        let pairs: Vec<([f32; 3], [f32; 3])> = preds
            .iter()
            .zip(&views)
            .filter_map(|(p, v)| {
                let t = v.true_pose?.translation.to_array();
                Some((p.pose.translation.to_array(), t))
            })
            .collect();
        let m = pairs.len().max(1) as f32;
        for axis in 0..3 {
            let base = if axis == 2 { 4.0 } else { 0.0 };
            let (p, t): (Vec<f32>, Vec<f32>) = pairs
                .iter()
                .map(|(p, t)| (p[axis] - base, t[axis] - base))
                .unzip();
            let (mp, mt) = (p.iter().sum::<f32>() / m, t.iter().sum::<f32>() / m);
            let cov: f32 = p.iter().zip(&t).map(|(a, b)| (a - mp) * (b - mt)).sum();
            let vp: f32 = p.iter().map(|a| (a - mp).powi(2)).sum();
            let vt: f32 = t.iter().map(|b| (b - mt).powi(2)).sum();
            println!(
                "translation {}: mean predicted offset {mp:+.3}, true {mt:+.3}, sd {:.3} / {:.3}, correlation {:.3}",
                ["x", "y", "z"][axis],
                (vp / m).sqrt(),
                (vt / m).sqrt(),
                cov / (vp * vt).sqrt().max(1e-12)
            );
        }
        let err: f32 = pairs
            .iter()
            .map(|(p, t)| (0..3).map(|a| (p[a] - t[a]).powi(2)).sum::<f32>().sqrt())
            .sum::<f32>()
            / m;
        println!("mean translation error on these training images: {err:.3}");
    }
    println!(
        "mean entropy {:.3} nats (ln K = {:.3})",
        ent / n as f32,
        (k as f32).ln()
    );
    println!(
        "most probable hypothesis: {:?}",
        chosen
            .iter()
            .map(|&c| format!("{:.0}%", 100.0 * c as f32 / n as f32))
            .collect::<Vec<_>>()
    );
    println!(
        "hypotheses within 1 deg of the ends of their azimuth range: {:.1}%",
        100.0 * saturated as f32 / (n * k) as f32
    );
    for (what, hist) in [("the most probable", &hist), ("a sampled", &hist_sampled)] {
        println!("azimuth histogram of {what} hypothesis (10-deg bins, % of images):");
        let line: Vec<String> = hist
            .iter()
            .enumerate()
            .map(|(i, &c)| format!("{:>3}:{:>4.1}", i * 10, 100.0 * c as f32 / n as f32))
            .collect();
        for chunk in line.chunks(9) {
            println!("  {}", chunk.join("  "));
        }
    }
    // A fresh discriminator against these predictions, 24 a step, at lr 1e-3 and 1e-4.
    for (what, fakes) in [("most probable", &fakes), ("sampled", &sampled)] {
        for (lr, wide) in [(1e-3f32, false), (1e-4, false), (1e-3, true), (1e-2, true)] {
            let mut rng = seeded(7);
            let mut d = Discriminator::new(11);
            if wide {
                // PyTorch's default Linear init instead: U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
                let specs = d.weights().tensors().to_vec();
                let params = d.weights_mut().params_mut();
                for t in &specs {
                    let fan_in = if t.shape.len() == 2 { t.shape[1] } else { 10 };
                    let b = 1.0 / (fan_in as f32).sqrt();
                    for v in &mut params[t.range.clone()] {
                        *v = b * (2.0 * rng.random::<f32>() - 1.0);
                    }
                }
            }
            let mut opt = Adam::with_lr(d.weights().len(), lr);
            let mut tail = Vec::new();
            for s in 0..steps {
                let mut batch = Vec::with_capacity(96);
                for _ in 0..24 {
                    let mut q = fakes[rng.random_range(0..fakes.len())].to_array();
                    random_sign(&mut q, &mut rng);
                    batch.extend_from_slice(&q);
                }
                let l = discriminator_step(&mut d, &mut opt, &batch, (-20.0, 40.0), &mut rng)?;
                if s + 500 >= steps {
                    tail.push(l);
                }
            }
            println!(
                "fresh discriminator against the {what} hypotheses at lr {lr}{}: loss over its last 500 of {steps} steps {:.3}",
                if wide {
                    " (PyTorch's default init)"
                } else {
                    ""
                },
                tail.iter().sum::<f32>() / tail.len().max(1) as f32
            );
        }
    }
    Ok(())
}
