//! Per-layer forward and backward times of one training step's networks at the paper's sizes
//! (the shape network on 8 images, the pose network's encoder on 24: what `cargo bench --bench
//! nets` times as a whole), with each layer's GFLOP/s and the faer GEMM ceiling of its shape.
//!
//! ```sh
//! cargo run --release -p mvc-train --example layer_profile [-- STEPS]
//! ```
//! Each figure is the **minimum** over `STEPS` (default 20) steps, wall-clock and, in
//! parentheses, CPU time of the process (all threads: on a machine shared with other work the
//! wall-clock of a layer includes the time its threads wait for a core, its CPU time much
//! less so; with `RAYON_NUM_THREADS=1` the CPU time is the layer's work on one core). The
//! GFLOP/s are per CPU second. FLOP: forward `2 MACs` per image, backward `4 MACs` (`2 MACs`
//! for the first layer, whose input gradient is not computed). The ceiling is the rate, per
//! core and in CPU time, of one `Par::Seq` faer product of the layer's forward shape
//! `(M, K, N)` with half the batch in `N` (one shard per core): what the layer's forward would
//! reach if it were that one product per core and nothing else.

use std::time::Instant;

use anyhow::Result;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use mvc_infer::arch::{Layer, NetConfig, Op};
use mvc_train::nets::{LayerTime, PoseGrad, PoseNet, ShapeNet, process_cpu_seconds as cpu_seconds};
use mvc_train::nn::Mode;

const SHAPE_BATCH: usize = 8;
const POSE_BATCH: usize = 24;

fn values(n: usize, seed: u32, scale: f32, offset: f32) -> Vec<f32> {
    (0..n)
        .map(|i| {
            ((i as u32 ^ seed).wrapping_mul(0x9E37_79B9) >> 8) as f32 / 16_777_216.0 * scale
                + offset
        })
        .collect()
}

/// The forward product `(M, K, N)` of `layer` for `images` images in one product.
fn forward_shape(layer: &Layer, images: usize) -> Option<(usize, usize, usize)> {
    match layer.op {
        Op::Conv2d { cin, cout, size } => Some((cout, cin * 9, images * size * size)),
        Op::Conv3d { cin, cout, size } => Some((cout, cin * 27, images * size.pow(3))),
        Op::ConvTranspose3d { cin, cout, size } => Some((cout * 64, cin, images * size.pow(3))),
        Op::Dense { inputs, outputs } => Some((images, inputs, outputs)),
        Op::MaxPool2d { .. } => None,
    }
}

/// GFLOP/s of one sequential faer product of `(m, k, n)` in CPU time (robust to other load),
/// the best of a few repetitions.
fn gemm_rate((m, k, n): (usize, usize, usize)) -> f64 {
    let a = values(m * k, 5, 1.0, -0.5);
    let b = values(k * n, 6, 1.0, -0.5);
    let mut d = vec![0.0f32; m * n];
    let reps = (1e9 / (2.0 * (m * k * n) as f64)).clamp(3.0, 200.0) as usize;
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let start = cpu_seconds();
        for _ in 0..reps {
            let dst = MatMut::from_column_major_slice_mut(&mut d, n, m).transpose_mut();
            let lhs = MatRef::from_row_major_slice(&a, m, k);
            let rhs = MatRef::from_row_major_slice(&b, k, n);
            matmul(dst, Accum::Replace, lhs, rhs, 1.0, Par::Seq);
        }
        best = best.min((cpu_seconds() - start) / reps as f64);
    }
    2.0 * (m * k * n) as f64 / best / 1e9
}

fn label(layer: &Layer) -> String {
    match layer.op {
        Op::Conv2d { cin, cout, size } => format!("conv2d {cin}->{cout} @{size}^2"),
        Op::Conv3d { cin, cout, size } => format!("conv3d {cin}->{cout} @{size}^3"),
        Op::ConvTranspose3d { cin, cout, size } => {
            format!("convT3d {cin}->{cout} @{size}^3->{}^3", 2 * size)
        }
        Op::Dense { inputs, outputs } => format!("dense {inputs}->{outputs}"),
        Op::MaxPool2d { channels, size } => format!("maxpool {channels} @{size}^2"),
    }
}

/// Keeps the per-layer minimum of forward and backward over steps.
fn keep_min(best: &mut Vec<LayerTime>, now: Vec<LayerTime>) {
    if best.is_empty() {
        *best = now;
        return;
    }
    for (b, n) in best.iter_mut().zip(now) {
        b.forward = b.forward.min(n.forward);
        b.backward = b.backward.min(n.backward);
        b.forward_cpu = b.forward_cpu.min(n.forward_cpu);
        b.backward_cpu = b.backward_cpu.min(n.backward_cpu);
    }
}

fn table(name: &str, times: &[LayerTime], batch: usize) {
    println!("\n{name}, batch {batch}");
    println!(
        "| layer | forward ms (CPU ms) | GFLOP/s per CPU s | backward ms (CPU ms) | GFLOP/s per CPU s | GEMM ceiling GFLOP/s per core (M x K x N) |"
    );
    println!("|---|---:|---:|---:|---:|---|");
    let (mut tf, mut tb, mut cf, mut cb, mut flop) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, t) in times.iter().enumerate() {
        let Some(layer) = t.layer else { continue };
        let macs = (layer.macs() * batch) as f64;
        let (ff, fb) = (2.0 * macs, if i == 0 { 2.0 } else { 4.0 } * macs);
        let rate = |f: f64, s: f64| {
            if f > 0.0 {
                format!("{:.1}", f / s / 1e9)
            } else {
                "-".to_string()
            }
        };
        let ceiling = forward_shape(&layer, batch / 2).map_or("-".to_string(), |s| {
            format!("{:.0} ({} x {} x {})", gemm_rate(s), s.0, s.1, s.2)
        });
        println!(
            "| {} | {:.2} ({:.2}) | {} | {:.2} ({:.2}) | {} | {} |",
            label(&layer),
            t.forward * 1e3,
            t.forward_cpu * 1e3,
            rate(ff, t.forward_cpu),
            t.backward * 1e3,
            t.backward_cpu * 1e3,
            rate(fb, t.backward_cpu),
            ceiling
        );
        tf += t.forward;
        tb += t.backward;
        cf += t.forward_cpu;
        cb += t.backward_cpu;
        flop += ff + fb;
    }
    println!(
        "| **sum** | {:.2} ({:.2}) | | {:.2} ({:.2}) | | {:.1} GFLOP/s per CPU second over forward + backward |",
        tf * 1e3,
        cf * 1e3,
        tb * 1e3,
        cb * 1e3,
        flop / (cf + cb) / 1e9
    );
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let [g, m, k, n] = args.as_slice()
        && g == "gemm"
    {
        let s = (m.parse()?, k.parse()?, n.parse()?);
        let r = gemm_rate(s);
        println!("{s:?}: {r:.1} GFLOP/s (one core, CPU time)");
        return Ok(());
    }
    let steps: usize = args.first().map_or(Ok(20), |s| s.parse())?;
    let cfg = NetConfig::PAPER;
    let s = cfg.image_size;
    let mut shape = ShapeNet::new(&cfg, 1)?;
    let mut pose = PoseNet::new(&cfg, 2)?;
    let shape_images = values(SHAPE_BATCH * 3 * s * s, 1, 1.0, 0.0);
    let pose_images = values(POSE_BATCH * 3 * s * s, 2, 1.0, 0.0);
    let d_occupancy = values(SHAPE_BATCH * cfg.grid_size().pow(3), 3, 2e-5, -1e-5);
    let d_pose = values(POSE_BATCH * cfg.hypotheses, 4, 0.1, -0.05);
    let (mut best_shape, mut best_pose) = (Vec::new(), Vec::new());
    let mut best_step = f64::INFINITY;
    let mut cpu = 0.0;
    for step in 0..steps + 1 {
        let start = Instant::now();
        let c0 = cpu_seconds();
        shape.forward(&shape_images, SHAPE_BATCH, Mode::Train)?;
        shape.weights_mut().zero_grad();
        shape.backward(&d_occupancy)?;
        pose.forward(&pose_images, POSE_BATCH, Mode::Train)?;
        pose.weights_mut().zero_grad();
        pose.backward(PoseGrad {
            azimuth: &d_pose,
            elevation: &d_pose,
            probabilities: &d_pose,
            translation: None,
        })?;
        best_step = best_step.min(start.elapsed().as_secs_f64());
        if step > 0 {
            cpu += cpu_seconds() - c0;
        }
        keep_min(&mut best_shape, shape.layer_times());
        keep_min(&mut best_pose, pose.layer_times());
    }
    let flop = 6.0 * (cfg.shape_macs() * SHAPE_BATCH + cfg.pose_macs() * POSE_BATCH) as f64;
    println!(
        "rayon threads {}; best of {steps} steps: networks' forward + backward {:.1} ms, {:.1} GFLOP/s ({:.2} GFLOP as `--bench nets` counts it)",
        rayon::current_num_threads(),
        best_step * 1e3,
        flop / best_step / 1e9,
        flop / 1e9
    );
    println!(
        "CPU time per step (all threads, mean): {:.1} ms",
        cpu / steps as f64 * 1e3
    );
    table("shape network", &best_shape, SHAPE_BATCH);
    table("pose network (encoder)", &best_pose, POSE_BATCH);
    Ok(())
}
