//! `mvc import`. A state dict written by the Rust trainer's exporter (plus PyTorch's BatchNorm
//! counters) imports bit for bit into a run folder that `mvc eval`, `mvc export` and `mvc
//! train --resume` accept, and a damaged one is refused with every problem named. On the
//! PyTorch fixture (`python/fixture/`, made once by `python python/mvc_nets.py fixture
//! python/fixture`: the SMALL networks trained briefly on a toy task, their `state_dict()`,
//! 8 input images and PyTorch's outputs on them), the imported networks reproduce PyTorch's
//! outputs and their int8 blob passes the export parity bar. No Python needed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use mvc_infer::model::{Model, PIXEL_MAX};
use mvc_infer::{pose, shape};
use mvc_train::commands::{eval, export as export_cmd, import};
use mvc_train::data::dataset::Split;
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::export::{self, Format, trained};
use mvc_train::nn::Mode;
use mvc_train::train::config::{NetSize, ObsKind, Supervision, TrainConfig};
use mvc_train::train::run;
use safetensors::SafeTensors;
use safetensors::tensor::{Dtype, TensorView};

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../python/fixture")
}

/// Every tensor of a safetensors file: dtype, shape, bytes.
type Tensors = BTreeMap<String, (Dtype, Vec<usize>, Vec<u8>)>;

fn read(path: &Path) -> (Tensors, Option<std::collections::HashMap<String, String>>) {
    let bytes = std::fs::read(path).unwrap();
    let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let t = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, (v.dtype(), v.shape().to_vec(), v.data().to_vec())))
        .collect();
    (t, meta.metadata().clone())
}

fn write(path: &Path, tensors: &Tensors) {
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .map(|(n, (d, s, b))| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    std::fs::write(path, safetensors::serialize(views, None).unwrap()).unwrap();
}

fn floats(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// The fixture's images (interleaved RGB8) and, per image, their `(3, H, W)` network input.
fn images(n: usize) -> (Vec<Vec<u8>>, Vec<f32>) {
    let mut chw = Vec::new();
    let mut rgb = Vec::new();
    for i in 0..n {
        let path = fixture().join(format!("image_{i}.png"));
        let img = export_cmd::read_rgb(&path, 64).unwrap();
        for c in 0..3 {
            chw.extend(img.chunks_exact(3).map(|p| f32::from(p[c]) / PIXEL_MAX));
        }
        rgb.push(img);
    }
    (rgb, chw)
}

fn dataset(dir: &Path) {
    let mut cfg = SynthConfig::new(Category::Car, 12, 4);
    cfg.view.views = 4;
    cfg.view.supersample = 1;
    synth::write_dataset(&cfg, dir, &ProgressBar::hidden()).unwrap();
}

fn args(weights: PathBuf, data: &Path, out: PathBuf) -> import::Args {
    import::Args {
        weights,
        data: data.to_path_buf(),
        out,
        config: NetSize::Small,
        supervision: Supervision::GtPose,
        obs: ObsKind::Depth,
        seed: 0,
    }
}

/// The message of an import that must fail.
fn refused(args: &import::Args) -> String {
    match import::import(args) {
        Ok(_) => panic!("{} was accepted", args.weights.display()),
        Err(e) => e.to_string(),
    }
}

/// The largest `|a - b| / max(|b|, floor)`.
fn worst(a: &[f32], b: &[f32], floor: f32) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(floor))
        .fold(0.0, f32::max)
}

#[test]
fn pytorch_weights_reproduce_pytorch_and_export_faithfully() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let weights = fixture().join("small.safetensors");
    let mut trainer = import::import(&args(weights, &data, tmp.path().join("run"))).unwrap();

    // The Rust networks reproduce PyTorch's outputs.
    let (expected, meta) = read(&fixture().join("expected.safetensors"));
    let meta = meta.unwrap();
    let n: usize = meta["images"].parse().unwrap();
    let stride: usize = meta["occupancy_stride"].parse().unwrap();
    let get = |name: &str| floats(&expected[name].2);
    let (rgb, chw) = images(n);
    let occ = trainer
        .shape_net_mut()
        .forward(&chw, n, Mode::Eval)
        .unwrap()
        .to_vec();
    let g3 = occ.len() / n;
    let sub: Vec<f32> = (0..n)
        .flat_map(|j| occ[j * g3..(j + 1) * g3].iter().step_by(stride).copied())
        .collect();
    let pose_out = trainer.pose_net_mut().forward(&chw, n, Mode::Eval).unwrap();
    let diffs = [
        ("occupancy", worst(&sub, &get("occupancy"), 1e-2)),
        ("azimuth", worst(pose_out.azimuth, &get("azimuth"), 1e-2)),
        (
            "elevation",
            worst(pose_out.elevation, &get("elevation"), 1e-2),
        ),
        (
            "probabilities",
            worst(pose_out.probabilities, &get("probabilities"), 1e-2),
        ),
    ];
    println!("Rust vs PyTorch, worst relative difference: {diffs:?}");
    for (what, d) in diffs {
        assert!(d < 1e-4, "{what}: Rust differs from PyTorch by {d}");
    }
    let filled = occ.iter().filter(|&&v| v >= 0.5).count() as f32 / occ.len() as f32;
    assert!((0.02..0.6).contains(&filled), "trivial shapes: {filled}");

    // The blobs: f32 through mvc-infer equals PyTorch too; int8 agrees with f32 as the
    // export parity test requires of a trained model.
    let k = mvc_infer::geometry::Intrinsics::DEFAULT;
    let config = trained::model_config(&trainer, k);
    let (s, p) = trained::float_nets(&trainer);
    let (f32_blob, _) = export::write_model(&config, &s, &p, Format::F32, &rgb, 0.5).unwrap();
    let (_, report) = export::write_model(&config, &s, &p, Format::Int8, &rgb, 0.5).unwrap();
    let model = Model::parse(&f32_blob).unwrap();
    let mut arena = vec![0.0f32; model.arena_len()];
    let mut blob_occ = Vec::new();
    for img in &rgb {
        let mut o = vec![0.0f32; g3];
        shape::predict_f32(&model, img, &mut arena, &mut o).unwrap();
        blob_occ.extend(o.iter().step_by(stride).copied());
        let pp = pose::predict_f32(&model, img, &mut arena).unwrap();
        assert_eq!(pp.hypotheses.len(), 4);
    }
    let d = worst(&blob_occ, &get("occupancy"), 1e-2);
    assert!(d < 1e-4, "f32 blob differs from PyTorch by {d}");
    // The bar of tests/export_parity.rs for a trained model.
    let a = report.agreement.unwrap();
    println!("int8 vs f32 on the fixture's images: {a:?}");
    assert!(a.mean_iou >= 0.95 && a.fraction_within_5_deg >= 0.95);
}

/// A fresh SMALL trainer's weights as `weights.safetensors` holds them, with PyTorch's
/// BatchNorm counters added (I64 scalars beside every running mean).
fn rust_state_dict(dir: &Path) -> (PathBuf, Tensors) {
    let cfg = args(PathBuf::new(), dir, PathBuf::new()).config();
    let mut source =
        mvc_train::train::trainer::Trainer::new(TrainConfig { seed: 9, ..cfg }).unwrap();
    // Running statistics that are not the initial 0 and 1.
    let vary = |stats: &mut [f32]| {
        for (i, v) in stats.iter_mut().enumerate() {
            *v = 0.5 + (i % 7) as f32 * 0.25;
        }
    };
    vary(source.shape_net_mut().weights_mut().stats_mut());
    vary(source.pose_net_mut().weights_mut().stats_mut());
    let path = dir.join("exported.safetensors");
    run::export_weights(&source, &path).unwrap();
    let (mut t, _) = read(&path);
    let counters: Vec<String> = t
        .keys()
        .filter_map(|n| n.strip_suffix(".running_mean"))
        .map(|bn| format!("{bn}.num_batches_tracked"))
        .collect();
    for name in counters {
        t.insert(name, (Dtype::I64, vec![], 7i64.to_le_bytes().to_vec()));
    }
    let with_counters = dir.join("state_dict.safetensors");
    write(&with_counters, &t);
    let (exported, _) = read(&path);
    (with_counters, exported)
}

#[test]
fn state_dicts_import_bit_for_bit_into_a_working_run() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    dataset(&data);
    let (weights, exported) = rust_state_dict(tmp.path());
    let run_dir = tmp.path().join("run");
    let a = args(weights, &data, run_dir.clone());
    import::import(&a).unwrap();
    // The run's weights.safetensors holds the state dict's tensors, bit for bit (without
    // PyTorch's BatchNorm counters).
    let (ours, _) = read(&run_dir.join(run::WEIGHTS));
    assert_eq!(ours, exported);
    assert!(refused(&a).contains("a run is already there"));

    // The run folder works with export, eval and train --resume.
    export_cmd::export_run(&run_dir, Format::Int8, &tmp.path().join("m.mvc")).unwrap();
    let m = eval::evaluate_run(&eval::Args {
        run: Some(run_dir.clone()),
        model: None,
        data: None,
        split: Split::Test,
        align: None,
        out: None,
        json: false,
    })
    .unwrap();
    assert!(m.images > 0);
    let mut cfg = a.config();
    cfg.iters = 2;
    let o = run::run(cfg, &data, &run_dir, true, false).unwrap();
    assert_eq!(o.iterations, 2);
}

#[test]
fn bad_state_dicts_are_refused_with_every_problem_named() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    let (good, _) = rust_state_dict(tmp.path());
    let (mut t, _) = read(&good);
    t.remove("shape.decoder.2.bn.running_var");
    let w = t.get_mut("pose.logits.weight").unwrap();
    w.1 = vec![w.1[1], w.1[0]];
    let b = t.get_mut("pose.azimuth.bias").unwrap();
    b.0 = Dtype::I32;
    t.insert(
        "pose.extra.weight".into(),
        (Dtype::F32, vec![1], vec![0; 4]),
    );
    let nan = t.get_mut("shape.encoder.0.conv.bias").unwrap();
    nan.2[..4].copy_from_slice(&f32::NAN.to_le_bytes());
    let bad = tmp.path().join("bad.safetensors");
    write(&bad, &t);
    let e = refused(&args(bad.clone(), &data, tmp.path().join("run")));
    println!("{e}");
    for needle in [
        "bad.safetensors",
        "5 problems",
        "missing tensor `shape.decoder.2.bn.running_var` (shape [8])",
        "tensor `pose.logits.weight` has shape [32, 4], expected [4, 32]",
        "tensor `pose.azimuth.bias` is I32, not F32",
        "unexpected tensor `pose.extra.weight`",
        "tensor `shape.encoder.0.conv.bias`: value 0 is NaN",
    ] {
        assert!(e.contains(needle), "`{needle}` not in: {e}");
    }
    assert!(!tmp.path().join("run").exists(), "nothing written");

    // The right file with the wrong sizes: every tensor named, and a hint.
    let paper = import::Args {
        config: NetSize::Paper,
        ..args(good.clone(), &data, tmp.path().join("run"))
    };
    let e = refused(&paper);
    assert!(
        e.contains("expected [8, 3, 3, 3]") && e.contains("fit --config small"),
        "{e}"
    );
    // A translation head the setting does not have.
    let (mut t, _) = read(&good);
    t.insert(
        "pose.translation.bias".into(),
        (Dtype::F32, vec![3], vec![0; 12]),
    );
    write(&bad, &t);
    let e = refused(&args(bad, &data, tmp.path().join("run")));
    assert!(e.contains("--supervision no-rot-trans"), "{e}");
    // Not a dataset.
    let e = refused(&args(good, &data, tmp.path().join("run")));
    assert!(e.contains("dataset.json"), "{e}");
}
