//! A trained model through the whole export path: the f32 blob run by `mvc-infer` equals the
//! trainer's evaluation forward, and the int8 blob agrees with the f32 one (IoU >= 0.95,
//! rotation within 5 degrees on >= 95% of the validation images).

use indicatif::ProgressBar;
use mvc_infer::model::Model;
use mvc_infer::{pose, shape};
use mvc_train::data::dataset::{Dataset, Split};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::export::{self, Format, trained};
use mvc_train::metrics;
use mvc_train::nn::Mode;
use mvc_train::train::batch::push_chw;
use mvc_train::train::config::{NetSize, ObsKind, Supervision, TrainConfig};
use mvc_train::train::run;
use mvc_train::train::trainer::Trainer;

/// Trains the paper-size networks for a while on a tiny car set, with the true poses and lr 1e-3 so
/// that the shapes become confident (occupancies above 0.5) within a test's budget; returns
/// the trainer, the validation split and the run folder's temp dir.
fn trained() -> (Trainer, Dataset, tempfile::TempDir) {
    let tmp = tempfile::tempdir().unwrap();
    // 100 instances: 10 validation objects, 20 images, so that one image is 5% of the
    // agreement's sample (with 12, a single image at 6.6 deg failed the 95% bar).
    let mut cfg = SynthConfig::new(Category::Car, 100, 9);
    cfg.view.views = 4;
    cfg.view.supersample = 1;
    let data = tmp.path().join("data");
    synth::write_dataset(&cfg, &data, &ProgressBar::hidden()).unwrap();
    let tc = TrainConfig {
        net: NetSize::Paper,
        lr: 1e-3,
        disc_lr: 1e-3,
        iters: 250,
        checkpoint_every: 250,
        seed: 3,
        ..TrainConfig::new(Supervision::GtPose, ObsKind::Depth)
    };
    let out = tmp.path().join("run");
    run::run(tc, &data, &out, false, false).unwrap();
    let ck = mvc_train::checkpoint::load(&out.join(run::CHECKPOINT)).unwrap();
    let trainer = Trainer::from_checkpoint(&ck, &out).unwrap();
    let (d, _) = Dataset::load(&data, Some(Split::Val)).unwrap();
    (trainer, d, tmp)
}

#[test]
fn trained_model_exports_faithfully() {
    let (mut trainer, val, _tmp) = trained();
    let views: Vec<_> = val
        .instances
        .iter()
        .flat_map(|i| i.views.iter().take(2))
        .collect();
    let images: Vec<Vec<u8>> = views.iter().map(|v| v.rgb.clone()).collect();
    let k = val
        .meta
        .intrinsics
        .to_intrinsics(std::path::Path::new("dataset.json"))
        .unwrap();
    let config = trained::model_config(&trainer, k);
    let (s, p) = trained::float_nets(&trainer);
    // The trainer's evaluation forward on the validation images.
    let mut chw = Vec::new();
    views.iter().for_each(|v| push_chw(&mut chw, v));
    let n = views.len();
    let occ = trainer
        .shape_net_mut()
        .forward(&chw, n, Mode::Eval)
        .unwrap()
        .to_vec();
    // The threshold the evaluation would use: best IoU against the true voxels (gt-pose: the
    // true frame, no alignment).
    let g3 = occ.len() / n;
    let truths: Vec<&Vec<f32>> = val
        .instances
        .iter()
        .flat_map(|i| std::iter::repeat_n(i.voxels.as_ref().unwrap(), 2))
        .collect();
    let (threshold, best) = (1..20)
        .map(|t| {
            let t = t as f32 * 0.05;
            let m: f32 = (0..n)
                .map(|j| metrics::iou(&occ[j * g3..(j + 1) * g3], truths[j], t))
                .sum::<f32>()
                / n as f32;
            (t, m)
        })
        .fold((0.5, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    println!("validation IoU {best:.3} at threshold {threshold:.2}");
    let (f32_blob, _) =
        export::write_model(&config, &s, &p, Format::F32, &images, threshold).unwrap();
    let (int8_blob, report) =
        export::write_model(&config, &s, &p, Format::Int8, &images, threshold).unwrap();
    let out = trainer.pose_net_mut().forward(&chw, n, Mode::Eval).unwrap();
    let (az, el, pr) = (
        out.azimuth.to_vec(),
        out.elevation.to_vec(),
        out.probabilities.to_vec(),
    );
    let tr = out
        .translation
        .map_or([0.0, 0.0, 4.0].repeat(n), <[f32]>::to_vec);

    let model = Model::parse(&f32_blob).unwrap();
    let mut arena = vec![0.0f32; model.arena_len()];
    let kk = az.len() / n;
    let mut worst = 0.0f32;
    for (j, img) in images.iter().enumerate() {
        let mut o = vec![0.0f32; g3];
        shape::predict_f32(&model, img, &mut arena, &mut o).unwrap();
        for (a, b) in o.iter().zip(&occ[j * g3..(j + 1) * g3]) {
            worst = worst.max((a - b).abs() / b.abs().max(1e-2));
        }
        let pp = pose::predict_f32(&model, img, &mut arena).unwrap();
        for (h, hyp) in pp.hypotheses.iter().enumerate() {
            let i = j * kk + h;
            let az_ref = az[i].rem_euclid(std::f32::consts::TAU);
            for (a, b) in [
                (hyp.azimuth, az_ref),
                (hyp.elevation, el[i]),
                (hyp.probability, pr[i]),
            ] {
                worst = worst.max((a - b).abs() / b.abs().max(1e-2));
            }
        }
        for c in 0..3 {
            worst = worst.max((pp.translation.to_array()[c] - tr[3 * j + c]).abs() / 4.0);
        }
    }
    println!("f32 blob vs trainer: worst relative difference {worst:.2e} over {n} images");
    // The check means something only if the shapes are not trivial (empty or full).
    let filled = occ.iter().filter(|&&v| v >= threshold).count() as f32 / occ.len() as f32;
    println!("{:.1}% of the voxels are occupied", 100.0 * filled);
    assert!((0.01..0.5).contains(&filled), "trivial shapes: {filled}");
    assert!(worst < 1e-4, "f32 blob differs from the trainer by {worst}");

    let a = report.agreement.unwrap();
    println!(
        "int8 vs f32: mean IoU {:.4} (min {:.4}), {:.1}% within 5 degrees",
        a.mean_iou,
        a.min_iou,
        100.0 * a.fraction_within_5_deg
    );
    assert!(
        best > 0.3,
        "the model should have learned shapes: validation IoU {best}"
    );
    assert!(
        a.mean_iou >= 0.95 && a.fraction_within_5_deg >= 0.95,
        "{a:?}"
    );
    Model::parse(&int8_blob).unwrap();
}
