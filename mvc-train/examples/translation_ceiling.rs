//! How well the pose network can predict the translation from one image when it is *told*
//! the answer: the translation head trained by direct regression on the true translations of
//! the training views (the consistency loss is not involved), then scored on a split as
//! `mvc eval` scores it. This is the ceiling of the unknown-translation setting for this
//! network, data and budget: self-supervision cannot do better than supervision.
//!
//! ```sh
//! cargo run --release -p mvc-train --example translation_ceiling -- DATA [ITERS (3000)] [SPLIT (test)]
//! ```
//! Batch 24 views, Adam at lr 1e-3 with the trainer's cosine decay to 0.05, the paper's sizes,
//! precise BatchNorm statistics (50 batches) before scoring.

use anyhow::{Result, anyhow};
use mvc_infer::arch::NetConfig;
use mvc_train::data::dataset::{Dataset, Split, ViewData};
use mvc_train::nets::{PoseGrad, PoseNet};
use mvc_train::nn::batchnorm::Mode;
use mvc_train::optim::Adam;
use mvc_train::train::batch::push_chw;
use mvc_train::train::rng::seeded;
use rand::RngExt;

const BATCH: usize = 24;

fn images(views: &[&ViewData]) -> Vec<f32> {
    let mut out = Vec::new();
    for v in views {
        push_chw(&mut out, v);
    }
    out
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [data, rest @ ..] = args.as_slice() else {
        return Err(anyhow!(
            "usage: translation_ceiling DATA [ITERS (3000)] [train|val|test (test)]"
        ));
    };
    let iters: usize = rest.first().map_or(Ok(3000), |s| s.parse())?;
    let split = match rest.get(1).map_or("test", String::as_str) {
        "train" => Split::Train,
        "val" => Split::Val,
        "test" => Split::Test,
        s => return Err(anyhow!("unknown split {s:?} (train, val or test)")),
    };
    let (train, _) = Dataset::load(data.as_ref(), Some(Split::Train))?;
    let (eval, _) = Dataset::load(data.as_ref(), Some(split))?;
    let pool: Vec<&ViewData> = train
        .instances
        .iter()
        .flat_map(|i| i.views.iter())
        .filter(|v| v.true_pose.is_some())
        .collect();
    if pool.is_empty() {
        return Err(anyhow!("{data}: no training views with a true pose"));
    }
    let config = NetConfig {
        predict_translation: true,
        ..NetConfig::PAPER
    };
    let mut net = PoseNet::new(&config, 1)?;
    let mut opt = Adam::with_lr(net.weights().len(), 1e-3);
    let mut rng = seeded(1);
    let k = config.hypotheses;
    let zeros = vec![0.0f32; BATCH * k];
    let start = std::time::Instant::now();
    for it in 0..iters {
        let views: Vec<&ViewData> = (0..BATCH)
            .map(|_| pool[rng.random_range(0..pool.len())])
            .collect();
        let x = images(&views);
        net.weights_mut().zero_grad();
        let out = net.forward(&x, BATCH, Mode::Train)?;
        let t = out
            .translation
            .ok_or_else(|| anyhow!("no translation head"))?;
        let mut d_t = vec![0.0f32; BATCH * 3];
        let mut loss = 0.0f32;
        for (j, v) in views.iter().enumerate() {
            let truth = v
                .true_pose
                .map(|p| p.translation.to_array())
                .unwrap_or([0.0; 3]);
            for a in 0..3 {
                let e = t[3 * j + a] - truth[a];
                loss += e * e / BATCH as f32;
                d_t[3 * j + a] = 2.0 * e / BATCH as f32;
            }
        }
        net.backward(PoseGrad {
            azimuth: &zeros,
            elevation: &zeros,
            probabilities: &zeros,
            translation: Some(&d_t),
        })?;
        let progress = it as f32 / iters as f32;
        opt.lr = 1e-3 * (0.05 + 0.95 * 0.5 * (1.0 + (std::f32::consts::PI * progress).cos()));
        let (p, g) = net.weights_mut().params_and_grads();
        opt.step(p, g)?;
        if it % 500 == 0 || it + 1 == iters {
            println!("iteration {it}: squared error {loss:.5}");
        }
    }
    for b in 0..50u32 {
        let views: Vec<&ViewData> = (0..BATCH)
            .map(|_| pool[rng.random_range(0..pool.len())])
            .collect();
        net.forward(&images(&views), BATCH, Mode::Calibrate(b))?;
    }
    let targets: Vec<&ViewData> = eval
        .instances
        .iter()
        .flat_map(|i| i.views.iter())
        .filter(|v| v.true_pose.is_some())
        .collect();
    let (mut err, mut sq) = (0.0f64, [0.0f64; 3]);
    for chunk in targets.chunks(BATCH) {
        let out = net.forward(&images(chunk), chunk.len(), Mode::Eval)?;
        let t = out.translation.unwrap_or(&[]);
        for (j, v) in chunk.iter().enumerate() {
            let truth = v
                .true_pose
                .map(|p| p.translation.to_array())
                .unwrap_or([0.0; 3]);
            let mut d2 = 0.0f64;
            for a in 0..3 {
                let e = f64::from(t[3 * j + a] - truth[a]);
                sq[a] += e * e;
                d2 += e * e;
            }
            err += d2.sqrt();
        }
    }
    let n = targets.len().max(1) as f64;
    println!(
        "{} views of split {split:?}, {iters} iterations in {:.0} s: mean translation error {:.4}; rms per camera axis x {:.4} y {:.4} z {:.4}",
        targets.len(),
        start.elapsed().as_secs_f64(),
        err / n,
        (sq[0] / n).sqrt(),
        (sq[1] / n).sqrt(),
        (sq[2] / n).sqrt()
    );
    Ok(())
}
