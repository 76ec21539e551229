//! What each bad input gets (the table in `docs/ERRORS.md`): mesh headers, flags and dataset
//! fields out of range, missing files, runs stopped by a non-finite loss, and the litter of
//! killed writes. Each is a clear error naming the file or flag and the allowed range, never an
//! abort or a panic, and nothing already on disk is lost.

use std::fs;
use std::path::Path;
use std::process::Command;

mod common;

use common::fixtures;
use indicatif::ProgressBar;
use mvc_train::checkpoint;
use mvc_train::data::dataset::{Dataset, Meta};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::io;
use mvc_train::train::config::{NetSize, ObsKind, Supervision, TrainConfig};
use mvc_train::train::run;

/// Runs the `mvc` binary: (exit code, stdout and stderr together).
fn mvc(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mvc"))
        .args(args)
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

/// A tiny benchmark: `n` cars, `views` views each, no RGB supersampling.
fn tiny(n: usize, views: usize, seed: u64) -> SynthConfig {
    let mut cfg = SynthConfig::new(Category::Car, n, seed);
    cfg.view.views = views;
    cfg.view.supersample = 1;
    cfg
}

fn write_tiny(dir: &Path, n: usize, views: usize, seed: u64) -> SynthConfig {
    let cfg = tiny(n, views, seed);
    synth::write_dataset(&cfg, dir, &ProgressBar::hidden()).unwrap();
    cfg
}

/// Small networks, a few iterations.
fn small(iters: usize) -> TrainConfig {
    TrainConfig {
        net: NetSize::Small,
        iters,
        seed: 2,
        checkpoint_every: 1000,
        lr_final: 1.0,
        ..TrainConfig::new(Supervision::NoRot, ObsKind::Depth)
    }
}

/// A 30-byte OFF claiming 3e9 vertices aborted `mvc data meshes` (a 48 GB allocation) and with
/// it the conversion of every other file; PLY and STL headers are bounded the same way. Now
/// each is skipped with an error naming it and the bound, and the good mesh converts.
#[test]
fn mesh_headers_beyond_the_file_length_are_skipped_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    fs::create_dir_all(&input).unwrap();
    fs::copy(fixtures().join("meshes/tetra.off"), input.join("tetra.off")).unwrap();
    fs::write(input.join("huge.off"), "OFF\n3000000000 1 0\n0 0 0\n").unwrap();
    fs::write(input.join("endless.off"), "OFF\n1000000000000000000 1 0\n").unwrap();
    fs::write(
        input.join("huge.ply"),
        "ply\nformat binary_little_endian 1.0\nelement vertex 3000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    )
    .unwrap();
    let mut stl = vec![0u8; 80];
    stl.extend(u32::MAX.to_le_bytes());
    fs::write(input.join("huge.stl"), &stl).unwrap();
    let out = tmp.path().join("out");
    let (code, text) = mvc(&[
        "data",
        "meshes",
        "--in",
        s(&input),
        "--out",
        s(&out),
        "--views",
        "2",
        "--supersample",
        "1",
    ]);
    assert_eq!(code, Some(0), "{text}");
    for (file, bound) in [
        ("huge.off", "can hold"),
        ("endless.off", "can hold"),
        ("huge.ply", "can hold"),
        ("huge.stl", "at most 0"),
    ] {
        assert!(
            text.lines().any(|l| l.contains(file) && l.contains(bound)),
            "{file}: {text}"
        );
    }
    let (data, _) = Dataset::load(&out, None).unwrap();
    assert_eq!(data.instances.len(), 1);
}

/// Writes the inputs of `mvc consistency`: a ball of voxels (with `occupancy` at one cell),
/// a camera with focal length `focal`, and an all-background mask.
fn consistency_inputs(dir: &Path, occupancy: f32, focal: f32) {
    let g = 32;
    let mut v = vec![0.0f32; g * g * g];
    v[g * g * g / 2 + g / 2 + g * g / 2] = occupancy;
    io::write_npy(&dir.join("v.npy"), &[g, g, g], &v).unwrap();
    fs::write(
        dir.join("c.json"),
        format!(
            r#"{{"intrinsics": {{"fu": {focal}, "fv": 40, "u0": 16, "v0": 16, "width": 32, "height": 32}}, "pose": {{"azimuth_deg": 30, "elevation_deg": 10}}}}"#
        ),
    )
    .unwrap();
    io::write_npy(&dir.join("o.npy"), &[32, 32], &[0.0; 1024]).unwrap();
}

fn consistency(dir: &Path, extra: &[&str]) -> (Option<i32>, String) {
    consistency_args(dir, "v.npy", "c.json", "o.npy", extra)
}

fn consistency_with(dir: &Path, v: &str, c: &str, o: &str) -> (Option<i32>, String) {
    consistency_args(dir, v, c, o, &[])
}

fn consistency_args(
    dir: &Path,
    v: &str,
    c: &str,
    o: &str,
    extra: &[&str],
) -> (Option<i32>, String) {
    let d = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let (v, c, o) = (d(v), d(c), d(o));
    let mut args = vec![
        "consistency",
        "--voxels",
        &v,
        "--camera",
        &c,
        "--observation",
        &o,
        "--kind",
        "mask",
    ];
    args.extend_from_slice(extra);
    mvc(&args)
}

/// `--samples 100000000000` aborted (the buffer was allocated before the <= 128 check).
#[test]
fn consistency_samples_beyond_the_limit_are_refused_before_allocating() {
    let tmp = tempfile::tempdir().unwrap();
    consistency_inputs(tmp.path(), 1.0, 40.0);
    let (code, text) = consistency(tmp.path(), &[]);
    assert_eq!(code, Some(0), "{text}");
    for n in ["100000000000", "0", "129"] {
        let (code, text) = consistency(tmp.path(), &["--samples", n]);
        assert_eq!(code, Some(1), "{n}: {text}");
        assert!(
            text.contains(&format!("--samples {n}")) && text.contains("1 to 128"),
            "{text}"
        );
    }
}

/// An NPY header whose shape overflows, or is larger than the file, and a PNG header claiming
/// 65535 x 65535 RGBA pixels at 16 bits (34 GB) are refused before anything is allocated,
/// naming the file and the bound.
#[test]
fn consistency_refuses_npy_and_png_headers_beyond_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    consistency_inputs(d, 1.0, 40.0);
    // A shape of 2^120 values (its count overflows) over 6 values of data.
    let data: Vec<u8> = [1.0f32; 6].iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut header =
        "{'descr': '<f4', 'fortran_order': False, 'shape': (1099511627776, 1099511627776, 1099511627776), }".to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut huge = b"\x93NUMPY\x01\x00".to_vec();
    huge.extend((header.len() as u16).to_le_bytes());
    huge.extend(header.as_bytes());
    huge.extend(&data);
    fs::write(d.join("huge.npy"), &huge).unwrap();
    let (code, text) = consistency_with(d, "huge.npy", "c.json", "o.npy");
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("huge.npy") && text.contains("needs more than"),
        "{text}"
    );

    io::write_png16(&d.join("small.png"), 32, 32, &[20000; 1024]).unwrap();
    let mut png = fs::read(d.join("small.png")).unwrap();
    let ihdr = 8;
    assert_eq!(&png[ihdr + 4..ihdr + 8], b"IHDR");
    png[ihdr + 8..ihdr + 12].copy_from_slice(&65535u32.to_be_bytes());
    png[ihdr + 12..ihdr + 16].copy_from_slice(&65535u32.to_be_bytes());
    png[ihdr + 17] = 6; // RGBA
    let crc = crc32fast::hash(&png[ihdr + 4..ihdr + 21]);
    png[ihdr + 21..ihdr + 25].copy_from_slice(&crc.to_be_bytes());
    fs::write(d.join("huge.png"), &png).unwrap();
    let (code, text) = consistency_with(d, "v.npy", "c.json", "huge.png");
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("huge.png") && text.contains("65535x65535") && text.contains("bytes decoded"),
        "{text}"
    );
}

/// Occupancy outside [0, 1] printed a loss of -5.4e24; a negative focal length was accepted.
#[test]
fn consistency_refuses_occupancy_outside_0_1_and_non_positive_focal_lengths() {
    for (occupancy, focal, what) in [
        (1.5, 40.0, "occupancy must be in [0, 1]"),
        (-0.25, 40.0, "occupancy must be in [0, 1]"),
        (1.0, -40.0, "must be positive"),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        consistency_inputs(tmp.path(), occupancy, focal);
        let (code, text) = consistency(tmp.path(), &[]);
        let file = if focal > 0.0 { "v.npy" } else { "c.json" };
        assert_eq!(code, Some(1), "{text}");
        assert!(text.contains(file) && text.contains(what), "{text}");
    }
}

/// Bad `mvc train` flags stop it before anything is read or written, naming the flag, the
/// value and the allowed range (`--lr NaN` trained into NaN weights, `--lr -0.1` uphill,
/// `--prior-weight NaN` ended with exit 0 and a run that could not be used; `--batch` had no
/// upper bound).
#[test]
fn train_refuses_bad_rates_and_weights_before_writing() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let data = tmp.path().join("no_data_needed");
    for (flag, value, range) in [
        ("--lr", "NaN", "finite number above 0"),
        ("--lr", "-0.1", "finite number above 0"),
        ("--lr", "0", "finite number above 0"),
        ("--disc-lr", "inf", "finite number above 0"),
        ("--prior-weight", "NaN", "finite number, 0 or more"),
        ("--prior-weight", "-1", "finite number, 0 or more"),
        ("--translation-prior", "-1", "finite number, 0 or more"),
        ("--background-weight", "-0.5", "finite number, 0 or more"),
        ("--samples", "100000000000", "2 to 128"),
        ("--batch", "80000000000", "2 to 1024"),
        ("--batch", "1025", "2 to 1024"),
        ("--batch", "1", "2 to 1024"),
    ] {
        let (code, text) = mvc(&[
            "train",
            "--data",
            s(&data),
            "--out",
            s(&out),
            "--quiet",
            &format!("{flag}={value}"),
        ]);
        assert_eq!(code, Some(1), "{flag} {value}: {text}");
        assert!(
            text.contains(&format!("{flag} {value}")) && text.contains(range),
            "{flag} {value}: {text}"
        );
        assert!(!out.exists(), "{flag} {value} created the run folder");
    }
    let (code, text) = mvc(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&out),
        "--quiet",
        "--iters=100",
        "--starts=3",
        "--start-iters=100",
    ]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("--start-iters 100") && text.contains("1 to --iters - 1 (99)"),
        "{text}"
    );
    assert!(!out.exists(), "--start-iters created the run folder");
}

/// `--views 100` on a dataset of 2 views was silently reduced to 2.
#[test]
fn train_refuses_more_views_than_the_data_has() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_tiny(&data, 6, 2, 1);
    let (code, text) = mvc(&[
        "train",
        "--data",
        s(&data),
        "--out",
        s(&tmp.path().join("run")),
        "--config",
        "small",
        "--quiet",
        "--iters",
        "2",
        "--views",
        "100",
    ]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("--views 100") && text.contains("the 2 views"),
        "{text}"
    );
}

/// Rewrites every depth PNG of a dataset from `round(d * 1000)` to `round(d * 1000) * factor`
/// (exact in 16 bits), and maps its background value `from` to `to` (grid units).
fn rewrite_depths(dir: &Path, meta: &mut Meta, factor: u16, background: Option<(f32, f32)>) {
    let scale = meta.depth_png_scale;
    for entry in fs::read_dir(dir).unwrap() {
        let inst = entry.unwrap().path();
        if !inst.is_dir() {
            continue;
        }
        for f in fs::read_dir(&inst).unwrap() {
            let p = f.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if !(name.starts_with("depth_") && name.ends_with(".png")) {
                continue;
            }
            let img = io::read_png(&p).unwrap();
            let data: Vec<u16> = img
                .data
                .iter()
                .map(|&v| match background {
                    Some((from, to)) if v == (from * scale) as u16 => (to * scale) as u16,
                    _ => v,
                })
                .map(|v| v * factor)
                .collect();
            io::write_png16(&p, img.width, img.height, &data).unwrap();
        }
    }
    meta.depth_png_scale = scale * f32::from(factor);
    if let Some((_, to)) = background {
        meta.background_depth = to;
    }
    io::write_json(&dir.join("dataset.json"), meta).unwrap();
}

fn log_rows(run: &Path) -> Vec<String> {
    fs::read_to_string(run.join(run::LOG))
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

/// `depth_png_scale` of dataset.json was ignored: a dataset written at another scale trained
/// on misread depths. The same depths stored at scales 1000 and 2000 now load bit for bit the
/// same and train to the same log.
#[test]
fn two_depth_scales_load_and_train_the_same() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    write_tiny(&a, 8, 3, 4);
    write_tiny(&b, 8, 3, 4);
    let mut meta: Meta = io::read_json(&b.join("dataset.json")).unwrap();
    rewrite_depths(&b, &mut meta, 2, None);
    let (da, _) = Dataset::load(&a, None).unwrap();
    let (db, sb) = Dataset::load(&b, None).unwrap();
    assert!(sb.skipped.is_empty(), "{sb}");
    assert_eq!(db.meta.depth_png_scale, 2000.0);
    let bits = |d: &Dataset| -> Vec<u32> {
        d.instances
            .iter()
            .flat_map(|i| &i.views)
            .flat_map(|v| v.depth.as_ref().unwrap().iter().map(|x| x.to_bits()))
            .collect()
    };
    assert!(!bits(&da).is_empty());
    assert!(
        bits(&da) == bits(&db),
        "the two scales load different depths"
    );
    let cfg = small(4);
    run::run(cfg.clone(), &a, &tmp.path().join("ra"), false, false).unwrap();
    run::run(cfg, &b, &tmp.path().join("rb"), false, false).unwrap();
    assert_eq!(
        log_rows(&tmp.path().join("ra")),
        log_rows(&tmp.path().join("rb"))
    );
}

/// `background_depth` of dataset.json was ignored by the trainer (it used 20 whatever the
/// data said). Now a run trains against the dataset's, and a value the readers cannot honour
/// is refused naming the file and the field.
#[test]
fn the_datasets_background_depth_is_used_or_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_tiny(&data, 6, 3, 5);
    let original: Meta = io::read_json(&data.join("dataset.json")).unwrap();
    let mut meta = original.clone();
    rewrite_depths(&data, &mut meta, 1, Some((20.0, 30.0)));
    let out = tmp.path().join("run");
    run::run(small(2), &data, &out, false, false).unwrap();
    let info: run::RunInfo = io::read_json(&out.join(run::RUN_JSON)).unwrap();
    assert_eq!(info.config.background_depth, 30.0);

    for (field, scale, background) in [
        ("depth_png_scale", 0.0, 30.0),
        ("depth_png_scale", -1000.0, 30.0),
        ("background_depth", 1000.0, -5.0),
    ] {
        let bad = Meta {
            depth_png_scale: scale,
            background_depth: background,
            ..meta.clone()
        };
        io::write_json(&data.join("dataset.json"), &bad).unwrap();
        let e = format!("{:#}", Dataset::load(&data, None).unwrap_err());
        assert!(
            e.contains("dataset.json") && e.contains(field) && e.contains("above 0"),
            "{e}"
        );
    }
    // Nearer than the farthest depth sample (6): background and object cannot be told apart.
    let near = Meta {
        background_depth: 5.0,
        ..meta.clone()
    };
    io::write_json(&data.join("dataset.json"), &near).unwrap();
    let e = format!(
        "{:#}",
        run::run(small(2), &data, &tmp.path().join("run2"), false, false).unwrap_err()
    );
    assert!(
        e.contains("dataset.json") && e.contains("background_depth 5") && e.contains("beyond"),
        "{e}"
    );
}

/// One missing `depth_1.png` failed the whole run with "has no depth images"; a missing
/// `rgb_1.png` silently cut the instance's views. Each is now reported by its path and only
/// its instance is skipped.
#[test]
fn a_missing_file_of_one_view_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let cfg = write_tiny(&data, 8, 3, 6);
    let meta: Meta = io::read_json(&data.join("dataset.json")).unwrap();
    let (a, b) = (&meta.splits.train[0], &meta.splits.train[1]);
    fs::remove_file(data.join(a).join("depth_1.png")).unwrap();
    fs::remove_file(data.join(b).join("rgb_1.png")).unwrap();
    let (d, summary) = Dataset::load(&data, None).unwrap();
    assert_eq!(d.instances.len(), cfg.instances - 2, "{summary}");
    let text = summary.to_string();
    for (inst, file) in [(a, "depth_1.png"), (b, "rgb_1.png")] {
        let path = data.join(inst).join(file);
        assert!(
            text.lines()
                .any(|l| l.contains(&path.display().to_string()) && l.contains("missing")),
            "{file}: {text}"
        );
    }
    // The run trains on the rest.
    run::run(small(2), &data, &tmp.path().join("run"), false, false).unwrap();
}

/// A run stopped by a non-finite loss says where its last finite checkpoint is, and that
/// checkpoint loads with finite tensors; when none was written it says so (it claimed "the
/// last good checkpoint", which did not exist).
#[test]
fn a_diverged_run_keeps_its_last_finite_checkpoint() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_tiny(&data, 6, 3, 7);
    for every in [1000, 1] {
        let out = tmp.path().join(format!("run{every}"));
        // A finite but absurd learning rate: the weights overflow within a few steps.
        let cfg = TrainConfig {
            lr: 1e30,
            disc_lr: 1e30,
            checkpoint_every: every,
            ..small(50)
        };
        let e = format!(
            "{:#}",
            run::run(cfg, &data, &out, false, false).unwrap_err()
        );
        let ck = out.join(run::CHECKPOINT);
        assert!(e.contains("training stopped"), "{e}");
        if every == 1000 {
            assert!(!ck.exists());
            assert!(e.contains("no finite checkpoint was written"), "{e}");
        } else {
            let saved = checkpoint::load(&ck).unwrap();
            assert!(
                saved
                    .tensors
                    .iter()
                    .all(|t| t.data.iter().all(|v| v.is_finite())),
                "the kept checkpoint holds non-finite values"
            );
            let it = saved.meta["iteration"].as_u64().unwrap();
            assert!(
                e.contains(&format!(
                    "the last finite checkpoint (iteration {it}) is {}",
                    ck.display()
                )),
                "{e}"
            );
        }
    }
}

/// Each kill during a checkpoint write left a `.checkpoint.safetensors.tmp<PID>` that was
/// never removed; the next start of the same run now removes them (fresh or resumed), and a
/// refused start over another run touches nothing.
#[test]
fn stale_temporaries_are_removed_at_the_next_start() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    write_tiny(&data, 6, 3, 8);
    let out = tmp.path().join("run");
    fs::create_dir_all(&out).unwrap();
    let litter = [".checkpoint.safetensors.tmp4242", ".log.csv.tmp17"];
    for f in litter {
        fs::write(out.join(f), b"half a checkpoint").unwrap();
    }
    fs::write(out.join("notes.txt"), b"mine").unwrap();
    run::run(small(2), &data, &out, false, false).unwrap();
    for f in litter {
        assert!(!out.join(f).exists(), "{f} is still there");
    }
    assert!(out.join("notes.txt").exists());
    // A fresh start over the finished run is refused and leaves its files alone.
    let kept = out.join(".checkpoint.safetensors.tmp99");
    fs::write(&kept, b"x").unwrap();
    assert!(run::run(small(2), &data, &out, false, false).is_err());
    assert!(kept.exists());
    // A resume removes it.
    run::run(small(4), &data, &out, true, false).unwrap();
    assert!(!kept.exists());
}

/// An instance name such as `../a` or `/home` in `dataset.json` was joined to the dataset
/// folder, so the loader read folders outside it. Now only folder names are accepted.
#[test]
fn instance_names_must_be_folder_names() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    fs::create_dir_all(&data).unwrap();
    let out = tmp.path().join("run");
    for name in ["../a", "/home", "a/b", "a\\b", ".", "..", ""] {
        let meta = serde_json::json!({
            "format": "mvc-dataset", "version": 1, "source": "synth", "category": "car",
            "rgb_size": 64, "grid_size": 32, "depth_png_scale": 1000.0, "background_depth": 20.0,
            "intrinsics": {"fu": 40.0, "fv": 40.0, "u0": 16.0, "v0": 16.0, "width": 32, "height": 32},
            "splits": {"train": ["car_00000", name], "val": [], "test": []}
        });
        fs::write(data.join("dataset.json"), meta.to_string()).unwrap();
        let e = format!("{:#}", Dataset::load(&data, None).unwrap_err());
        assert!(
            e.contains("dataset.json") && e.contains(&format!("{name:?} is not a folder name")),
            "{name}: {e}"
        );
        let (code, text) = mvc(&["train", "--data", s(&data), "--out", s(&out), "--quiet"]);
        assert_eq!(code, Some(1), "{name}: {text}");
        assert!(text.contains("is not a folder name"), "{name}: {text}");
        assert!(!out.exists(), "{name}: the run folder was made");
    }
}
