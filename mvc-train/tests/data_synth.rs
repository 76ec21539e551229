//! The built-in benchmark on disk: the same seed gives the same files whatever the number of
//! threads, what is loaded equals what was generated in memory, and the `mvc data` command line
//! runs end to end with its summary lines.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use indicatif::ProgressBar;
use mvc_infer::geometry::Vec3;
use mvc_train::data::dataset::{self, Dataset, DepthFormat, Split};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig, ViewConfig};

fn small(category: Category, n: usize, seed: u64) -> SynthConfig {
    let mut cfg = SynthConfig::new(category, n, seed);
    cfg.view = ViewConfig {
        views: 2,
        supersample: 2,
        ..ViewConfig::default()
    };
    cfg
}

/// Every file below `dir` (relative path -> bytes).
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

#[test]
fn the_same_seed_gives_the_same_files_on_any_number_of_threads() {
    let cfg = small(Category::Airplane, 6, 42);
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for (dir, threads) in [(a.path(), 1), (b.path(), 3)] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| synth::write_dataset(&cfg, dir, &ProgressBar::hidden()))
            .unwrap();
    }
    let (fa, fb) = (files(a.path()), files(b.path()));
    assert_eq!(fa.len(), 1 + 6 * (2 * 4 + 2));
    assert!(fa == fb, "files differ between 1 and 3 threads");
    // Another seed, other objects.
    let c = tempfile::tempdir().unwrap();
    synth::write_dataset(
        &small(Category::Airplane, 6, 43),
        c.path(),
        &ProgressBar::hidden(),
    )
    .unwrap();
    let fc = files(c.path());
    let key = PathBuf::from("airplane_00000/rgb_0.png");
    assert_ne!(fa[&key], fc[&key]);
}

#[test]
fn what_is_loaded_is_what_was_generated() {
    for format in [DepthFormat::Png, DepthFormat::Npy] {
        let mut cfg = small(Category::Chair, 10, 8);
        cfg.view.translation_range = synth::DEFAULT_TRANSLATION;
        cfg.view.depth_format = format;
        let tmp = tempfile::tempdir().unwrap();
        let w = synth::write_dataset(&cfg, tmp.path(), &ProgressBar::hidden()).unwrap();
        assert_eq!((w.instances, w.views, w.split_counts), (10, 20, [7, 1, 2]));
        let (data, summary) = Dataset::load(tmp.path(), None).unwrap();
        assert!(summary.skipped.is_empty(), "{summary}");
        assert_eq!(data.meta.category, "chair");
        assert_eq!(
            data.meta.generator.as_ref().unwrap().translation_range,
            synth::DEFAULT_TRANSLATION
        );
        let splits = dataset::assign_splits(10, 8);
        for inst in &data.instances {
            let i: usize = inst.name.trim_start_matches("chair_").parse().unwrap();
            assert_eq!(inst.split, splits[i]);
            let mem = synth::instance(&cfg, i, splits[i]).unwrap().instance;
            assert_eq!(inst.voxels, mem.voxels);
            assert_eq!(inst.views.len(), mem.views.len());
            for (d, m) in inst.views.iter().zip(&mem.views) {
                assert_eq!(d.rgb, m.rgb);
                assert_eq!(d.mask, m.mask);
                assert_eq!(d.intrinsics, m.intrinsics);
                let tol = if format == DepthFormat::Png {
                    0.0006
                } else {
                    0.0
                };
                let (dd, md) = (d.depth.as_ref().unwrap(), m.depth.as_ref().unwrap());
                assert!(dd.iter().zip(md).all(|(a, b)| (a - b).abs() <= tol));
                let (dp, mp) = (d.true_pose.unwrap(), m.true_pose.unwrap());
                assert!(dp.rotation.angle_to(mp.rotation) < 1e-3);
                assert!((dp.translation - mp.translation).norm() < 1e-5);
                // Training objects are off (0, 0, 4) by at most 0.2 per axis; validation and
                // test objects stay at the origin.
                let off = mp.translation - Vec3::new(0.0, 0.0, 4.0);
                if inst.split == Split::Train {
                    assert!(off.to_array().iter().all(|c| c.abs() <= 0.2) && off.norm() > 0.0);
                } else {
                    assert_eq!(off.norm(), 0.0, "{} is not centred", inst.name);
                }
            }
        }
        let (val, _) = Dataset::load(tmp.path(), Some(Split::Val)).unwrap();
        assert_eq!(val.instances.len(), 1);
        // The in-memory benchmark is the same set.
        let mem = synth::dataset(&cfg).unwrap();
        assert_eq!(mem.meta, data.meta);
        let names = |d: &Dataset| {
            d.instances
                .iter()
                .map(|i| (i.name.clone(), i.split))
                .collect::<Vec<_>>()
        };
        let mut a = names(&mem);
        let mut b = names(&data);
        a.sort();
        b.sort();
        assert_eq!(a, b);
    }
}

fn mvc(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mvc"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_command_line_makes_and_previews_datasets() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cars");
    let out_s = out.to_str().unwrap();
    let (ok, stdout, stderr) = mvc(&[
        "data",
        "synth",
        "--category",
        "car",
        "--instances",
        "3",
        "--views",
        "2",
        "--translate",
        "--seed",
        "7",
        "--out",
        out_s,
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("wrote 3 instances") && stdout.contains("6 views"),
        "{stdout}"
    );
    let sheet = tmp.path().join("sheet.png");
    let (ok, stdout, stderr) = mvc(&[
        "data",
        "preview",
        out_s,
        "--out",
        sheet.to_str().unwrap(),
        "--rows",
        "3",
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("3 instances (6 views), 0 skipped"),
        "{stdout}"
    );
    let img = mvc_train::io::read_png(&sheet).unwrap();
    assert!(img.width > 2 * 4 * 64 && img.height > 3 * 64);

    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let (ok, stdout, stderr) = mvc(&[
        "data",
        "meshes",
        "--in",
        fixtures.join("meshes").to_str().unwrap(),
        "--views",
        "1",
        "--up",
        "z",
        "--yaw",
        "-90",
        "--out",
        tmp.path().join("m").to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(
        stdout.contains("wrote 6 instances") && stdout.contains("skipped 0 of 6 meshes"),
        "{stdout}"
    );
    let (ok, _, stderr) = mvc(&[
        "data",
        "meshes",
        "--in",
        fixtures.join("bad").to_str().unwrap(),
        "--out",
        tmp.path().join("b").to_str().unwrap(),
    ]);
    assert!(!ok && stderr.contains("bad_index.obj"), "{stderr}");
    let (ok, _, stderr) = mvc(&[
        "data",
        "preview",
        tmp.path().join("missing").to_str().unwrap(),
        "--out",
        sheet.to_str().unwrap(),
    ]);
    assert!(!ok && stderr.contains("dataset.json"), "{stderr}");
}

/// IoU of a `G^3` voxel grid (`[z][y][x]`) with itself turned by 180 degrees about the
/// vertical axis (x -> -x, z -> -z).
fn half_turn_iou(v: &[f32], g: usize) -> f32 {
    let (mut inter, mut union) = (0usize, 0usize);
    for z in 0..g {
        for y in 0..g {
            for x in 0..g {
                let a = v[(z * g + y) * g + x] > 0.5;
                let b = v[((g - 1 - z) * g + y) * g + (g - 1 - x)] > 0.5;
                inter += usize::from(a && b);
                union += usize::from(a || b);
            }
        }
    }
    inter as f32 / union.max(1) as f32
}

/// Multi-view consistency can only tell a car's front from its back if the car's shape says
/// which is which: the procedural cars must not be near-symmetric under a half turn about the
/// vertical axis (the generator's first cars overlapped their half turns with IoU 0.80 on
/// average, and 40% of the demo's test images were predicted as front/back flips).
#[test]
fn cars_are_front_back_asymmetric() {
    let data = synth::dataset(&small(Category::Car, 40, 11)).unwrap();
    let g = data.meta.grid_size;
    let ious: Vec<f32> = data
        .instances
        .iter()
        .map(|i| half_turn_iou(i.voxels.as_ref().unwrap(), g))
        .collect();
    let mean = ious.iter().sum::<f32>() / ious.len() as f32;
    println!("mean half-turn self-IoU of 40 cars: {mean:.3}");
    assert!(
        mean < 0.74,
        "cars are too symmetric front to back: {mean:.3}"
    );
}

#[test]
fn finer_observations_see_the_same_views() {
    let coarse = small(Category::Airplane, 2, 5);
    let mut fine = coarse.clone();
    fine.view = fine.view.with_observation_size(64).unwrap();
    for bad in [0, 7, 9, 130, 256] {
        assert!(
            coarse.view.clone().with_observation_size(bad).is_err(),
            "{bad}"
        );
    }
    let a = synth::instance(&coarse, 1, Split::Train).unwrap().instance;
    let b = synth::instance(&fine, 1, Split::Train).unwrap().instance;
    assert_eq!(a.voxels, b.voxels);
    for (va, vb) in a.views.iter().zip(&b.views) {
        // The same camera and RGB; only the depth and mask images are finer.
        assert_eq!(va.true_pose, vb.true_pose);
        assert_eq!(va.rgb, vb.rgb);
        assert_eq!((vb.intrinsics.width, vb.intrinsics.height), (64, 64));
        assert_eq!(vb.mask.len(), 64 * 64);
        assert_eq!(vb.depth.as_ref().map(Vec::len), Some(64 * 64));
        // Each coarse pixel's centre lies between four fine pixels: where all four agree on
        // the mask, the coarse pixel agrees with them.
        let (mut agree, mut total) = (0, 0);
        for v in 0..32 {
            for u in 0..32 {
                let quad = [(0, 0), (0, 1), (1, 0), (1, 1)]
                    .map(|(dv, du)| vb.mask[(2 * v + dv) * 64 + 2 * u + du]);
                if quad.iter().all(|&m| m == quad[0]) {
                    total += 1;
                    agree += usize::from(va.mask[v * 32 + u] == quad[0]);
                }
            }
        }
        assert!(total > 900 && agree == total, "{agree} of {total}");
    }
}
