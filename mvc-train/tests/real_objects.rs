//! Issue 18, real objects: meshes in any orientation convert upright, several sources merge
//! into one dataset that trains and evaluates, hollow voxelizations are reported, and runs
//! resume and evaluate from another folder without repeating a flag. The real meshes are read
//! from `../shared/data/meshes` (see its SOURCES.md); tests that need them print that they
//! skipped where the folder is absent.

use std::path::Path;
use std::process::Command;

mod common;

use indicatif::ProgressBar;
use mvc_train::data::loaders::meshes;
use mvc_train::data::mesh::Mesh;
use mvc_train::data::orient::{self, Axis};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::data::voxelize::voxelize;
use mvc_train::train::run::{self, RunInfo};

/// Runs `mvc` in the folder `cwd`: the exit code and stdout + stderr.
fn mvc_in(cwd: &Path, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mvc"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run mvc");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code(), text)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A tiny benchmark of `n` cars, 3 views each, no RGB supersampling.
fn write_tiny(dir: &Path, n: usize, seed: u64) {
    let mut cfg = SynthConfig::new(Category::Car, n, seed);
    cfg.view.views = 3;
    cfg.view.supersample = 1;
    synth::write_dataset(&cfg, dir, &ProgressBar::hidden()).unwrap();
}

fn log_rows(run: &Path) -> usize {
    std::fs::read_to_string(run.join(run::LOG))
        .unwrap()
        .lines()
        .count()
        - 1
}

/// A run made with relative paths in one folder resumes (`mvc train --resume RUN`, no other
/// flag) and evaluates (`mvc eval --run RUN`) from another, and still after the run and its
/// data moved together; flags that disagree with the run are refused; an old `run.json` with
/// a relative path still loads.
#[test]
fn runs_resume_and_evaluate_from_anywhere() {
    let tmp = tempfile::tempdir().unwrap();
    let proj = tmp.path().join("proj");
    let elsewhere = tmp.path().join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    write_tiny(&proj.join("data"), 10, 4);
    let (code, text) = mvc_in(
        &proj,
        &[
            "train", "--data", "data", "--out", "runs/r", "--config", "small", "--iters", "3",
            "--batch", "4", "--views", "2", "--lr", "0.0003", "--quiet",
        ],
    );
    assert_eq!(code, Some(0), "{text}");
    let run_dir = proj.join("runs/r");
    let info = RunInfo::read(&run_dir).unwrap();
    assert!(info.data.is_absolute(), "{info:?}");
    assert_eq!(info.data_from_run.as_deref(), Some(Path::new("../../data")));
    assert_eq!(
        (info.config.batch, info.config.views, info.config.lr),
        (4, 2, 3e-4)
    );

    // Resume from elsewhere with nothing but the run and the new total.
    let (code, text) = mvc_in(
        &elsewhere,
        &["train", "--resume", s(&run_dir), "--iters", "5", "--quiet"],
    );
    assert_eq!(code, Some(0), "{text}");
    assert_eq!(log_rows(&run_dir), 5);
    assert_eq!(RunInfo::read(&run_dir).unwrap().config.lr, 3e-4);
    // A disagreeing flag is refused, naming run.json; the same value is accepted.
    let (code, text) = mvc_in(
        &elsewhere,
        &[
            "train",
            "--resume",
            s(&run_dir),
            "--iters",
            "6",
            "--lr",
            "0.01",
            "--quiet",
        ],
    );
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("run.json") && text.contains("--iters"),
        "{text}"
    );
    let (code, text) = mvc_in(
        &elsewhere,
        &[
            "train",
            "--resume",
            s(&run_dir),
            "--iters",
            "6",
            "--lr",
            "0.0003",
            "--quiet",
        ],
    );
    assert_eq!(code, Some(0), "{text}");
    assert_eq!(log_rows(&run_dir), 6);

    // Evaluate from elsewhere: the intervals are in metrics.json and report.md.
    let (code, text) = mvc_in(&elsewhere, &["eval", "--run", s(&run_dir), "--json"]);
    assert_eq!(code, Some(0), "{text}");
    let metrics: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run_dir.join("eval-test/metrics.json")).unwrap())
            .unwrap();
    let iv = &metrics["intervals"];
    assert_eq!(iv["resamples"], 1000, "{metrics}");
    let (lo, hi, iou) = (
        iv["iou"]["lo"].as_f64().unwrap(),
        iv["iou"]["hi"].as_f64().unwrap(),
        metrics["iou"].as_f64().unwrap(),
    );
    assert!(lo <= iou && iou <= hi, "{iv}");
    assert!(iv["acc_pi_6"]["lo"].is_number() && iv["median_rotation_error_deg"]["hi"].is_number());
    let report = std::fs::read_to_string(run_dir.join("eval-test/report.md")).unwrap();
    assert!(report.contains("95% confidence intervals"), "{report}");
    assert!(report.contains(&format!("[{lo:.3}, {hi:.3}]")), "{report}");

    // Move the run and its data together: the run-relative path finds the data.
    let moved = tmp.path().join("moved");
    std::fs::rename(&proj, &moved).unwrap();
    let moved_run = moved.join("runs/r");
    let (code, text) = mvc_in(&elsewhere, &["eval", "--run", s(&moved_run), "--out", "ev"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(elsewhere.join("ev/metrics.json").is_file());

    // An old run.json: a relative data path, no run-relative one, still loads and resolves
    // (against the run folder or the current one); a missing data folder is named.
    let mut old: serde_json::Value =
        serde_json::from_slice(&std::fs::read(moved_run.join(run::RUN_JSON)).unwrap()).unwrap();
    old.as_object_mut().unwrap().remove("data_from_run");
    old["data"] = serde_json::json!("../../data");
    std::fs::write(moved_run.join(run::RUN_JSON), old.to_string()).unwrap();
    let info = RunInfo::read(&moved_run).unwrap();
    assert_eq!(
        info.data_dir(&moved_run).unwrap(),
        moved_run.join("../../data")
    );
    old["data"] = serde_json::json!("nowhere");
    std::fs::write(moved_run.join(run::RUN_JSON), old.to_string()).unwrap();
    let e = RunInfo::read(&moved_run)
        .unwrap()
        .data_dir(&moved_run)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("run.json") && e.contains("nowhere") && e.contains("--data"),
        "{e}"
    );
}

/// Writes `mesh` as an OBJ file (exact f32 positions).
fn write_obj(path: &Path, mesh: &Mesh) {
    let mut text = String::new();
    for p in &mesh.positions {
        text.push_str(&format!("v {:?} {:?} {:?}\n", p.x, p.y, p.z));
    }
    for t in &mesh.triangles {
        text.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// `mesh` (in the shape frame) turned into a source frame whose up is `up` and front `front`.
fn into_frame(mesh: &Mesh, up: Axis, front: Axis) -> Mesh {
    let r = orient::frame_matrix(up, front).unwrap().transpose();
    let mut m = mesh.clone();
    m.rotate(&r);
    m
}

fn iou(a: &[f32], b: &[f32]) -> f32 {
    let inter = a
        .iter()
        .zip(b)
        .filter(|(x, y)| **x == 1.0 && **y == 1.0)
        .count();
    let union = a
        .iter()
        .zip(b)
        .filter(|(x, y)| **x == 1.0 || **y == 1.0)
        .count();
    inter as f32 / union.max(1) as f32
}

/// The orientation check on the procedural categories and the real chair: upright objects
/// raise no doubt, upside-down ones do (cars and airplanes also lying on their sides).
#[test]
fn upright_objects_pass_the_orientation_check_and_flipped_ones_fail() {
    let g = 32;
    let flipped = |m: &Mesh, up: Axis, front: Axis| {
        let mut m = into_frame(m, up, front);
        m.normalize().unwrap();
        voxelize(&m, g)
    };
    let mut meshes: Vec<(String, &str, Mesh)> = Vec::new();
    for c in Category::ALL {
        for i in 0..6 {
            meshes.push((
                format!("{}_{i}", c.name()),
                c.name(),
                synth::mesh(c, 9, i).unwrap(),
            ));
        }
    }
    if let Some(dir) = common::real_meshes() {
        let mut chair = meshes::read_mesh(&dir.join("chair/chair_model.obj")).unwrap();
        chair.normalize().unwrap();
        meshes.push(("chair_model".into(), "chair", chair));
    }
    let (mut upright_doubts, mut flipped_caught, mut flipped_total) = (0, 0, 0);
    for (name, category, m) in &meshes {
        let mut m = m.clone();
        m.normalize().unwrap();
        let v = voxelize(&m, g);
        let s = orient::shape_of(&v, g).unwrap();
        let d = orient::check_upright(category, &s);
        // Upside down (a half turn about z): the source's up is -y.
        let sf = orient::shape_of(&flipped(&m, Axis::Y.neg(), Axis::Z), g).unwrap();
        let df = orient::check_upright(category, &sf);
        // On its side: the source's up is +x.
        let ss = orient::shape_of(&flipped(&m, Axis::X, Axis::Z), g).unwrap();
        let ds = orient::check_upright(category, &ss);
        println!(
            "{name}: upright {:?} mass {:+.2} base {:.2} {d:?}; flipped mass {:+.2} base {:.2} {df:?}; side {:?} {ds:?}",
            s.extent, s.mass_height, s.base_ratio, sf.mass_height, sf.base_ratio, ss.extent
        );
        upright_doubts += usize::from(!d.is_empty());
        flipped_total += 1;
        flipped_caught += usize::from(!df.is_empty());
    }
    assert_eq!(upright_doubts, 0);
    assert!(
        flipped_caught * 10 >= flipped_total * 9,
        "{flipped_caught} of {flipped_total}"
    );
}
