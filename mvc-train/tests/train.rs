//! The trainer end to end on tiny synthetic sets: the consistency loss falls, the gt-pose
//! setting learns shape, a resumed run equals an uninterrupted one bit for bit, the thread count
//! changes nothing, and a damaged checkpoint is refused.

use std::path::Path;

use indicatif::ProgressBar;
use mvc_train::checkpoint;
use mvc_train::data::dataset::{Dataset, Split};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::metrics;
use mvc_train::nn::Mode;
use mvc_train::train::batch::{self, TrainSet};
use mvc_train::train::config::{NetSize, ObsKind, Supervision, TrainConfig};
use mvc_train::train::run;
use mvc_train::train::starts;
use mvc_train::train::trainer::Trainer;

/// A tiny benchmark: `n` cars, 4 views each, no RGB supersampling (fast to make).
fn tiny(n: usize, seed: u64) -> SynthConfig {
    let mut cfg = SynthConfig::new(Category::Car, n, seed);
    cfg.view.views = 4;
    cfg.view.supersample = 1;
    cfg
}

/// The defaults at small sizes, with a constant learning rate: the cosine decay's horizon is
/// `iters`, so a run made shorter to stand for an interrupted one (below) would decay
/// differently; an interrupted run resumed with the same `iters` is bit-identical either way.
fn small(supervision: Supervision, obs: ObsKind, iters: usize) -> TrainConfig {
    TrainConfig {
        net: NetSize::Small,
        iters,
        seed: 5,
        checkpoint_every: 10,
        lr_final: 1.0,
        ..TrainConfig::new(supervision, obs)
    }
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}

/// No shape or pose labels: the consistency loss of the first 20 iterations falls by a third
/// within 200.
#[test]
fn consistency_loss_falls_without_labels() {
    let data = synth::dataset(&tiny(12, 1)).unwrap();
    let cfg = small(Supervision::NoRot, ObsKind::Depth, 200);
    let set = TrainSet::new(&data, &cfg, "tiny").unwrap();
    let mut t = Trainer::new(cfg).unwrap();
    let losses: Vec<f32> = (0..200)
        .map(|_| t.step(&set).unwrap().consistency)
        .collect();
    let (first, last) = (mean(&losses[..20]), mean(&losses[180..]));
    println!("consistency: first 20 {first:.4}, last 20 {last:.4}");
    assert!(last < 0.67 * first, "{first} -> {last}");
}

/// Mean IoU (best of a few thresholds) of the shape network's predictions on the training
/// instances' first views, in evaluation mode.
fn train_iou(t: &mut Trainer, data: &Dataset) -> f32 {
    let insts: Vec<_> = data
        .instances
        .iter()
        .filter(|i| i.split == Split::Train)
        .collect();
    let mut images = Vec::new();
    for inst in &insts {
        batch::push_chw(&mut images, &inst.views[0]);
    }
    let occ = t
        .shape_net_mut()
        .forward(&images, insts.len(), Mode::Eval)
        .unwrap()
        .to_vec();
    let g3 = occ.len() / insts.len();
    [0.3f32, 0.4, 0.5, 0.6]
        .iter()
        .map(|&th| {
            mean(
                &insts
                    .iter()
                    .enumerate()
                    .map(|(i, inst)| {
                        metrics::iou(
                            &occ[i * g3..(i + 1) * g3],
                            inst.voxels.as_ref().unwrap(),
                            th,
                        )
                    })
                    .collect::<Vec<_>>(),
            )
        })
        .fold(0.0, f32::max)
}

/// With the true poses, the shape network learns the shapes: IoU rises well above the
/// untrained network's (learning rate 1e-3 instead of the paper's 1e-4, to learn within a
/// test's budget).
#[test]
fn gt_pose_learns_shape() {
    let data = synth::dataset(&tiny(12, 2)).unwrap();
    let cfg = TrainConfig {
        lr: 1e-3,
        ..small(Supervision::GtPose, ObsKind::Depth, 250)
    };
    let set = TrainSet::new(&data, &cfg, "tiny").unwrap();
    let mut t = Trainer::new(cfg).unwrap();
    let before = train_iou(&mut t, &data);
    let mut pose_loss = Vec::new();
    for _ in 0..250 {
        pose_loss.push(t.step(&set).unwrap().supervised);
    }
    let after = train_iou(&mut t, &data);
    println!(
        "IoU {before:.3} -> {after:.3}; pose regression {:.3} -> {:.3}",
        mean(&pose_loss[..20]),
        mean(&pose_loss[230..])
    );
    assert!(
        after > before + 0.15 && after > 0.3,
        "IoU {before} -> {after}"
    );
    assert!(mean(&pose_loss[230..]) < mean(&pose_loss[..20]));
}

fn write_tiny(dir: &Path, n: usize, seed: u64) {
    synth::write_dataset(&tiny(n, seed), dir, &ProgressBar::hidden()).unwrap();
}

/// The checkpoints of the runs `a` and `b` hold the same settings and tensors, bit for bit.
fn assert_same_checkpoints(a: &Path, b: &Path) {
    let (ca, cb) = (
        checkpoint::load(&a.join(run::CHECKPOINT)).unwrap(),
        checkpoint::load(&b.join(run::CHECKPOINT)).unwrap(),
    );
    assert_eq!(ca.meta, cb.meta);
    assert_eq!(ca.tensors.len(), cb.tensors.len());
    for (x, y) in ca.tensors.iter().zip(&cb.tensors) {
        assert_eq!(x.name, y.name);
        assert!(
            x.data
                .iter()
                .zip(&y.data)
                .all(|(p, q)| p.to_bits() == q.to_bits()),
            "{}",
            x.name
        );
    }
}

/// 30 iterations in one go, and 20 then a resume to 30, give the same log and the same
/// checkpoint, bit for bit.
#[test]
fn resume_equals_an_uninterrupted_run() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_tiny(&data, 8, 3);
    let cfg = small(Supervision::NoRotTrans, ObsKind::Mask, 30);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run::run(cfg.clone(), &data, &a, false, false).unwrap();
    run::run(
        TrainConfig {
            iters: 20,
            ..cfg.clone()
        },
        &data,
        &b,
        false,
        false,
    )
    .unwrap();
    run::run(cfg.clone(), &data, &b, true, false).unwrap();
    let rows = |p: &Path| -> Vec<String> {
        std::fs::read_to_string(p.join(run::LOG))
            .unwrap()
            .lines()
            // Drop the wall-clock column.
            .map(|l| l.rsplit_once(',').unwrap().0.to_string())
            .collect()
    };
    assert_eq!(rows(&a).len(), 31);
    assert_eq!(rows(&a), rows(&b));
    assert_same_checkpoints(&a, &b);
    assert!(a.join(run::CURVES).exists() && a.join(run::WEIGHTS).exists());
    // Resuming with other settings is refused; a fresh run over an existing one too.
    let other = TrainConfig {
        lr: 1e-3,
        ..cfg.clone()
    };
    let e = run::run(other, &data, &b, true, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("other settings"), "{e}");
    let e = run::run(cfg, &data, &b, false, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--resume"), "{e}");
}

/// Three starts of 10 iterations, then 10 more: the run goes on with the start of the lowest
/// consistency loss over its last 2 iterations (`starts.json`), and ends bit for bit where a
/// single run with that seed ends.
#[test]
fn several_starts_go_on_with_the_lowest_loss() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_tiny(&data, 8, 3);
    let cfg = TrainConfig {
        starts: 3,
        start_iters: 10,
        seed: 5,
        ..small(Supervision::NoRot, ObsKind::Depth, 20)
    };
    let out = tmp.path().join("multi");
    starts::run(cfg.clone(), &data, &out, false, false).unwrap();
    let choice: starts::Choice =
        serde_json::from_str(&std::fs::read_to_string(out.join(starts::STARTS_JSON)).unwrap())
            .unwrap();
    assert_eq!(choice.seeds, [5, 6, 7]);
    assert_eq!(choice.window, 2);
    for (seed, loss) in choice.seeds.iter().zip(&choice.losses) {
        let log = starts::start_dir(&out, *seed).join(run::LOG);
        assert_eq!(*loss, starts::mean_consistency(&log, 2).unwrap());
    }
    let best = choice.losses.iter().copied().fold(f32::INFINITY, f32::min);
    let k = choice.losses.iter().position(|&l| l == best).unwrap();
    assert_eq!(choice.chosen, choice.seeds[k]);
    let single = tmp.path().join("single");
    let chosen = TrainConfig {
        seed: choice.chosen,
        ..cfg.clone()
    };
    run::run(chosen, &data, &single, false, false).unwrap();
    assert_same_checkpoints(&out, &single);
    // Starting again over the finished run is refused; resuming it (with the base seed, as
    // `mvc table1` does: the choice comes from starts.json) keeps it.
    let e = starts::run(cfg.clone(), &data, &out, false, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("--resume"), "{e}");
    let o = starts::run(cfg, &data, &out, true, false).unwrap();
    assert_eq!(o.iterations, 20);
    assert_same_checkpoints(&out, &single);
}

/// A damaged checkpoint is refused with a message naming it.
#[test]
fn corrupt_checkpoint_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_tiny(&data, 8, 4);
    let cfg = small(Supervision::NoRot, ObsKind::Depth, 10);
    let out = tmp.path().join("run");
    run::run(cfg.clone(), &data, &out, false, false).unwrap();
    let p = out.join(run::CHECKPOINT);
    let mut bytes = std::fs::read(&p).unwrap();
    let n = bytes.len();
    bytes[n - 100] ^= 0x40;
    std::fs::write(&p, &bytes).unwrap();
    let e = run::run(TrainConfig { iters: 20, ..cfg }, &data, &out, true, false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("checkpoint.safetensors") && e.contains("checksum"),
        "{e}"
    );
}

/// The same state and data give bit-identical steps on one thread and on two.
#[test]
fn thread_count_does_not_change_results() {
    let data = synth::dataset(&tiny(8, 6)).unwrap();
    let cfg = small(Supervision::NoRotTrans, ObsKind::Depth, 5);
    let set = TrainSet::new(&data, &cfg, "tiny").unwrap();
    let steps = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut t = Trainer::new(cfg.clone()).unwrap();
            let stats: Vec<_> = (0..5).map(|_| t.step(&set).unwrap()).collect();
            (
                stats,
                t.pose_net().weights().params().to_vec(),
                t.shape_net().weights().params().to_vec(),
            )
        })
    };
    let (a, b) = (steps(1), steps(2));
    assert_eq!(a.0, b.0);
    assert!(
        a.1.iter()
            .zip(&b.1)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert!(
        a.2.iter()
            .zip(&b.2)
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
}
