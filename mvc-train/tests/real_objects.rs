//! Issue 18, real objects: meshes in any orientation convert upright, several sources merge
//! into one dataset that trains and evaluates, hollow voxelizations are reported, and runs
//! resume and evaluate from another folder without repeating a flag. The real meshes are read
//! from `../shared/data/meshes` (see its SOURCES.md); tests that need them print that they
//! skipped where the folder is absent.

use std::path::Path;
use std::process::Command;

mod common;

use indicatif::ProgressBar;
use mvc_infer::geometry::Vec3;
use mvc_train::data::dataset::Dataset;
use mvc_train::data::loaders::meshes::{self, ConvertConfig};
use mvc_train::data::mesh::Mesh;
use mvc_train::data::orient::{self, Axis, Orient};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::data::voxel_check::VoxelCheck;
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
/// raise no doubt; most upside-down chairs and cars do, airplanes on their sides do.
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
        let sf = orient::shape_of(&flipped(&m, Axis::Y.flip(), Axis::Z), g).unwrap();
        let df = orient::check_upright(category, &sf);
        // On its side: the source's up is +x.
        let ss = orient::shape_of(&flipped(&m, Axis::X, Axis::Z), g).unwrap();
        let ds = orient::check_upright(category, &ss);
        println!(
            "{name}: upright {:?} mass {:+.2} base {:.2} {d:?}; flipped mass {:+.2} base {:.2} {df:?}; side {:?} {ds:?}",
            s.extent, s.mass_height, s.base_ratio, sf.mass_height, sf.base_ratio, ss.extent
        );
        upright_doubts += usize::from(!d.is_empty());
        if *category == "airplane" {
            assert!(!ds.is_empty(), "{name} on its side");
        } else {
            // Upside down is only judged for what stands on the ground.
            flipped_total += 1;
            flipped_caught += usize::from(!df.is_empty());
        }
    }
    assert_eq!(upright_doubts, 0);
    // Measured: 5 of 6 procedural chairs, 6 of 6 cars (the real chair_model's top third is as
    // wide as its bottom: not judged).
    assert!(
        flipped_caught * 10 >= flipped_total * 8,
        "{flipped_caught} of {flipped_total}"
    );
}

/// The mesh the orientation tests turn around: the real chair where it is, else a
/// procedural one.
fn test_chair() -> Mesh {
    let mut m = match common::real_meshes() {
        Some(dir) => meshes::read_mesh(&dir.join("chair/chair_model.obj")).unwrap(),
        None => synth::mesh(Category::Chair, 9, 0).unwrap(),
    };
    m.normalize().unwrap();
    m
}

/// The fixture chair turned into all 24 frames (every up axis, every front perpendicular to
/// it), one folder each, converts upright in one `mvc data meshes` with per-source `--up` and
/// `--front`: every instance's voxels are the upright chair's. Converted without those flags,
/// the collection is reported as looking mis-oriented.
#[test]
fn meshes_in_every_orientation_convert_upright() {
    let tmp = tempfile::tempdir().unwrap();
    let chair = test_chair();
    let upright = voxelize(&chair, 32);
    let mut args: Vec<String> = vec!["data".into(), "meshes".into()];
    let (mut ups, mut fronts) = (Vec::new(), Vec::new());
    let mut k = 0;
    for up in Axis::all() {
        for front in Axis::all() {
            if up.index == front.index {
                continue;
            }
            let dir = tmp.path().join(format!("src{k:02}"));
            write_obj(&dir.join("chair.obj"), &into_frame(&chair, up, front));
            args.extend(["--in".into(), s(&dir).into()]);
            ups.extend(["--up".to_string(), up.to_string()]);
            fronts.extend(["--front".to_string(), front.to_string()]);
            k += 1;
        }
    }
    assert_eq!(k, 24);
    let common_flags = ["--category", "chair", "--views", "2", "--supersample", "1"];
    let out = tmp.path().join("upright");
    let mut a = args.clone();
    a.extend(ups.iter().chain(&fronts).cloned());
    a.extend(common_flags.map(String::from));
    a.extend(["--out".into(), s(&out).into()]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let (code, text) = mvc_in(tmp.path(), &a);
    assert_eq!(code, Some(0), "{text}");
    println!("{text}");
    assert!(!text.contains("mis-oriented"), "{text}");
    let (data, summary) = Dataset::load(&out, None).unwrap();
    assert_eq!(summary.instances, 24);
    for inst in &data.instances {
        let v = inst.voxels.as_ref().unwrap();
        let score = iou(v, &upright);
        assert!(
            score > 0.99,
            "{}: IoU {score} with the upright chair",
            inst.name
        );
        let p = &data.meta.provenance[&inst.name];
        assert!(
            p.source.ends_with("chair.obj") && p.orientation.starts_with("up="),
            "{p:?}"
        );
    }
    // Each source folder's name keeps the colliding instance names apart.
    assert!(
        data.meta.provenance.contains_key("src07_chair"),
        "{:?}",
        data.meta.provenance.keys()
    );

    // Without the flags the (procedural, clearly standing) chair is judged mis-oriented.
    let boxy = synth::mesh(Category::Chair, 9, 0).unwrap();
    let mut a = vec!["data".to_string(), "meshes".to_string()];
    for (k, up) in [Axis::Y.flip(), Axis::X, Axis::Z.flip(), Axis::X.flip()]
        .iter()
        .enumerate()
    {
        let dir = tmp.path().join(format!("raw{k}"));
        write_obj(
            &dir.join("chair.obj"),
            &into_frame(&boxy, *up, orient::default_front(*up)),
        );
        a.extend(["--in".into(), s(&dir).into()]);
    }
    a.extend(common_flags.map(String::from));
    a.extend(["--out".into(), s(&tmp.path().join("raw")).into()]);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let (code, text) = mvc_in(tmp.path(), &a);
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("look mis-oriented") && text.contains("--up"),
        "{text}"
    );
    // Bad orientation flags are refused, naming them.
    let (code, text) = mvc_in(
        tmp.path(),
        &[
            "data", "meshes", "--in", "raw0", "--in", "raw1", "--up", "+y", "--up", "+z", "--up",
            "+x", "--out", "x",
        ],
    );
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("--up is given 3 times for 2 --in"), "{text}");
    let (code, text) = mvc_in(
        tmp.path(),
        &[
            "data", "meshes", "--in", "raw0", "--up", "+y", "--front", "-y", "--out", "x",
        ],
    );
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("--front -y") && text.contains("perpendicular"),
        "{text}"
    );
}

/// A ShapeNet-layout folder (`--in .../03001627`) converts with no flag: category `chair`,
/// instances named by model id, turned from ShapeNet's front (-z) to +z.
#[test]
fn a_shapenet_synset_folder_converts_in_its_own_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let chair = test_chair();
    let synset = tmp.path().join("ShapeNetCore.v2/03001627");
    let shapenet = into_frame(&chair, orient::SHAPENET.0, orient::SHAPENET.1);
    write_obj(
        &synset.join("1a2b3c4d/models/model_normalized.obj"),
        &shapenet,
    );
    write_obj(
        &synset.join("5e6f7a8b/models/model_normalized.obj"),
        &shapenet,
    );
    let cfg = ConvertConfig {
        orient: Orient::default(),
        category: None,
        seed: 0,
        view: common::small_view(),
        voxel_check: VoxelCheck::Warn,
    };
    let out = tmp.path().join("out");
    meshes::convert(&synset, &out, &cfg, &ProgressBar::hidden()).unwrap();
    let (data, _) = Dataset::load(&out, None).unwrap();
    assert_eq!(data.meta.category, "chair");
    let mut names: Vec<&str> = data.instances.iter().map(|i| i.name.as_str()).collect();
    names.sort_unstable();
    assert_eq!(names, ["1a2b3c4d", "5e6f7a8b"]);
    let upright = voxelize(&chair, 32);
    for inst in &data.instances {
        assert!(
            iou(inst.voxels.as_ref().unwrap(), &upright) > 0.99,
            "{}",
            inst.name
        );
        assert_eq!(
            data.meta.provenance[&inst.name].orientation,
            "up=+y front=-z"
        );
    }
    // Two instances of one conversion, and the same file converted alone, have their own
    // cameras.
    let poses = |d: &Dataset, i: usize| d.instances[i].views[0].true_pose.unwrap().rotation;
    assert_ne!(poses(&data, 0), poses(&data, 1));
}

/// A box from `lo` to `hi` with its own vertices, closed and wound outward.
fn closed_box(m: &mut Mesh, lo: Vec3, hi: Vec3) {
    let part = m.add_part([0.6, 0.6, 0.6]);
    let v0 = m.positions.len() as u32;
    for i in 0..8 {
        let pick = |bit: u32, a: f32, b: f32| if i & bit == 0 { a } else { b };
        m.push_vertex(Vec3::new(
            pick(1, lo.x, hi.x),
            pick(2, lo.y, hi.y),
            pick(4, lo.z, hi.z),
        ));
    }
    for [a, b, c, d] in [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ] {
        m.push_triangle(part, [v0 + a, v0 + b, v0 + c]);
        m.push_triangle(part, [v0 + a, v0 + c, v0 + d]);
    }
}

/// A stool of boxes: a thick seat on four legs.
fn stool() -> Mesh {
    let mut m = Mesh::new();
    closed_box(&mut m, Vec3::new(-0.6, 0.0, -0.6), Vec3::new(0.6, 0.5, 0.6));
    for (x, z) in [(-0.6, -0.6), (0.45, -0.6), (-0.6, 0.45), (0.45, 0.45)] {
        closed_box(
            &mut m,
            Vec3::new(x, -1.0, z),
            Vec3::new(x + 0.15, 0.0, z + 0.15),
        );
    }
    m
}

/// The polygon soup of `m`: every triangle a separate piece, drawn from both sides (as
/// exported by tools that do not close or orient their surfaces).
fn soup(m: &Mesh) -> Mesh {
    let mut out = Mesh::new();
    for t in 0..m.triangles.len() {
        let part = out.add_part([0.6, 0.6, 0.6]);
        let [a, b, c] = m.corners(t).map(|p| out.push_vertex(p));
        out.push_triangle(part, [a, b, c]);
        out.push_triangle(part, [a, c, b]);
    }
    out
}

/// A polygon-soup stool voxelizes hollow: the conversion warns with the reason, skips it with
/// `--voxel-check skip`, fills it with `fill`; the closed stool passes.
#[test]
fn a_polygon_soup_is_reported_skipped_or_filled() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("stools");
    write_obj(&input.join("closed.obj"), &stool());
    write_obj(&input.join("soup.obj"), &soup(&stool()));
    let mut cfg = ConvertConfig {
        orient: Orient::default(),
        category: None,
        seed: 0,
        view: common::small_view(),
        voxel_check: VoxelCheck::Warn,
    };
    let (w, s) = meshes::convert(
        &input,
        &tmp.path().join("warn"),
        &cfg,
        &ProgressBar::hidden(),
    )
    .unwrap();
    println!("{s}");
    assert_eq!((w.instances, s.skipped.len()), (2, 0));
    let hollow: Vec<_> = s
        .warnings
        .iter()
        .filter(|w| w.reason.contains("hollow voxels"))
        .collect();
    assert_eq!(hollow.len(), 1, "{s}");
    assert!(hollow[0].path.ends_with("soup.obj"), "{s}");
    let (data, _) = Dataset::load(&tmp.path().join("warn"), None).unwrap();
    let vox = |name: &str| {
        data.instances
            .iter()
            .find(|i| i.name == name)
            .unwrap()
            .voxels
            .clone()
            .unwrap()
    };
    let (closed, soup_vox) = (vox("closed"), vox("soup"));
    let count = |v: &[f32]| v.iter().filter(|&&x| x == 1.0).count();
    println!(
        "closed {} cells, soup {} cells",
        count(&closed),
        count(&soup_vox)
    );
    assert!(count(&soup_vox) * 10 < count(&closed) * 8);

    cfg.voxel_check = VoxelCheck::Skip;
    let (w, s) = meshes::convert(
        &input,
        &tmp.path().join("skip"),
        &cfg,
        &ProgressBar::hidden(),
    )
    .unwrap();
    assert_eq!((w.instances, s.skipped.len()), (1, 1), "{s}");
    assert!(
        s.skipped[0].path.ends_with("soup.obj") && s.skipped[0].reason.contains("hollow voxels"),
        "{s}"
    );

    cfg.voxel_check = VoxelCheck::Fill;
    let (w, s) = meshes::convert(
        &input,
        &tmp.path().join("fill"),
        &cfg,
        &ProgressBar::hidden(),
    )
    .unwrap();
    assert_eq!(w.instances, 2);
    assert!(
        s.warnings.iter().any(|w| w.reason.contains("filled")),
        "{s}"
    );
    assert!(
        !s.warnings
            .iter()
            .any(|w| w.reason.starts_with("hollow voxels:")),
        "{s}"
    );
    let (data, _) = Dataset::load(&tmp.path().join("fill"), None).unwrap();
    let filled = data
        .instances
        .iter()
        .find(|i| i.name == "soup")
        .unwrap()
        .voxels
        .clone()
        .unwrap();
    assert!(iou(&filled, &closed) > 0.9, "{}", iou(&filled, &closed));
}

/// `mvc data merge`: two benchmarks and a mesh conversion merge into one dataset (colliding
/// names renamed, splits kept per instance, provenance recorded), which trains and evaluates;
/// datasets sharing cameras are refused; two mesh conversions with one seed do not share
/// cameras.
#[test]
fn a_merged_dataset_trains_and_evaluates() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, same) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("same"),
    );
    write_tiny(&a, 10, 1);
    write_tiny(&b, 10, 2);
    write_tiny(&same, 10, 1);
    // Two mesh folders converted apart with one seed.
    for name in ["m1", "m2"] {
        let dir = tmp.path().join(format!("{name}_in"));
        write_obj(&dir.join("stool.obj"), &stool());
        let (code, text) = mvc_in(
            tmp.path(),
            &[
                "data",
                "meshes",
                "--in",
                s(&dir),
                "--views",
                "3",
                "--supersample",
                "1",
                "--out",
                name,
            ],
        );
        assert_eq!(code, Some(0), "{text}");
    }
    let (code, text) = mvc_in(tmp.path(), &["data", "merge", "a", "same", "--out", "bad"]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("same cameras") && text.contains("car_00000"),
        "{text}"
    );

    let (code, text) = mvc_in(
        tmp.path(),
        &[
            "data",
            "merge",
            "a",
            "b",
            "--in",
            "m1",
            "--in",
            "m2",
            "--out",
            "merged",
            "--category",
            "mixed",
        ],
    );
    assert_eq!(code, Some(0), "{text}");
    let merged = tmp.path().join("merged");
    let (data, summary) = Dataset::load(&merged, None).unwrap();
    assert_eq!(summary.instances, 22, "{summary}");
    assert_eq!(data.meta.category, "mixed");
    assert_eq!(data.meta.source, "merge");
    let p = &data.meta.provenance["b_car_00000"];
    assert_eq!(p.renamed_from.as_deref(), Some("car_00000"));
    assert_eq!(p.merged_from, ["b"]);
    let m2 = &data.meta.provenance["m2_stool"];
    assert!(
        m2.source.ends_with("m2_in/stool.obj") && m2.orientation == "up=+y front=+z",
        "{m2:?}"
    );
    // Every instance keeps the split it had.
    let (src_a, _) = Dataset::load(&a, None).unwrap();
    for inst in &src_a.instances {
        let m = data.instances.iter().find(|i| i.name == inst.name).unwrap();
        assert_eq!(m.split, inst.split);
    }
    let names: std::collections::HashSet<_> = data.instances.iter().map(|i| &i.name).collect();
    assert_eq!(names.len(), 22);

    let (code, text) = mvc_in(
        tmp.path(),
        &[
            "train", "--data", "merged", "--out", "run", "--config", "small", "--iters", "3",
            "--batch", "4", "--views", "2", "--quiet",
        ],
    );
    assert_eq!(code, Some(0), "{text}");
    let (code, text) = mvc_in(tmp.path(), &["eval", "--run", "run"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("IoU"), "{text}");
    assert!(tmp.path().join("run/eval-test/report.md").is_file());
}
