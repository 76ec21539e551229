//! One whole training step at the paper's sizes, on both cores: 8 shape images and 24 pose
//! images (8 instances x 3 views), the consistency loss of 24 views (32 x 32 pixels, 80
//! samples, 32^3 grids) with its gradients, the exact scoring of the 24 x 8 pose hypotheses
//! (the default hypothesis gradient), the adversarial prior and its discriminator step, both
//! networks' backward passes and the Adam updates. The networks alone are `cargo bench --bench
//! nets` (`nets/step`). About 4.4 GFLOP per step are the networks'.

use criterion::{Criterion, criterion_group, criterion_main};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::train::batch::TrainSet;
use mvc_train::train::config::{ObsKind, Supervision, TrainConfig};
use mvc_train::train::trainer::Trainer;

/// Multiply-adds of the networks' forward passes in one step (8 shapes, 24 poses).
fn step_flop() -> f64 {
    let c = mvc_infer::arch::NetConfig::PAPER;
    // Forward, and a backward of about twice the forward's work; 2 FLOP per multiply-add.
    2.0 * 3.0 * (8 * c.shape_macs() + 24 * c.pose_macs()) as f64
}

fn bench(c: &mut Criterion) {
    let mut cfg = SynthConfig::new(Category::Car, 16, 1);
    cfg.view.supersample = 1;
    let data = synth::dataset(&cfg).unwrap();
    let tc = TrainConfig::new(Supervision::NoRot, ObsKind::Depth);
    let set = TrainSet::new(&data, &tc, "bench").unwrap();
    let mut trainer = Trainer::new(tc).unwrap();
    // Warm the buffers up.
    trainer.step(&set).unwrap();
    let flop = step_flop();
    let mut g = c.benchmark_group("train");
    g.sample_size(30);
    g.bench_function("step paper sizes, 2 threads", |b| {
        b.iter(|| trainer.step(&set).unwrap())
    });
    g.finish();
    let start = std::time::Instant::now();
    let n = 20;
    for _ in 0..n {
        trainer.step(&set).unwrap();
    }
    let secs = start.elapsed().as_secs_f64() / n as f64;
    println!(
        "train step: {:.1} ms; networks' {:.2} GFLOP at {:.1} GFLOP/s over the whole step",
        secs * 1e3,
        flop / 1e9,
        flop / secs / 1e9
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
