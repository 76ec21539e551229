//! `mvc consistency` end to end: files in, loss and gradients out, and clear errors for bad
//! files.

use std::path::Path;
use std::process::Command;

use mvc_infer::consistency::{self, DepthSamples, Observation, RaySettings, View};
use mvc_infer::geometry::{Intrinsics, Pose};
use mvc_infer::grid::Grid;
use mvc_train::io;

const G: usize = 32;

/// A ball of radius 0.45 centred off the axis at (0.4, 0, 0.1), so that views from different
/// azimuths differ.
fn ball() -> Vec<f32> {
    let c = |i: usize| -1.0 + 2.0 * i as f32 / (G - 1) as f32;
    (0..G * G * G)
        .map(|n| {
            let (x, y, z) = (c(n % G) - 0.4, c((n / G) % G), c(n / (G * G)) - 0.1);
            if x * x + y * y + z * z < 0.2 {
                1.0
            } else {
                0.0
            }
        })
        .collect()
}

fn mvc(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mvc"))
        .args(args)
        .output()
        .expect("run mvc");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write_camera(path: &Path, pose: &str) {
    std::fs::write(
        path,
        format!(
            r#"{{"intrinsics": {{"fu": 40, "fv": 40, "u0": 16, "v0": 16, "width": 32, "height": 32}}, "pose": {pose}}}"#
        ),
    )
    .unwrap();
}

/// The loss printed equals the library's, the gradients land in files of the right shapes, and
/// a depth PNG gives the same loss as the NPY it was made from (to its 1/1000 quantisation).
#[test]
fn loss_and_gradients_from_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let voxels = ball();
    io::write_npy(&d.join("v.npy"), &[G, G, G], &voxels).unwrap();
    write_camera(
        &d.join("c.json"),
        r#"{"azimuth_deg": 30, "elevation_deg": 10}"#,
    );
    // The observation: the ball's depth from a pose 10 degrees off.
    let grid = Grid::new(&voxels, G).unwrap();
    let mut buf = [0.0f32; 80];
    let settings = RaySettings::with_defaults(DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap());
    let k = Intrinsics::DEFAULT;
    let seen = Pose::look_at(40f32.to_radians(), 10f32.to_radians(), 4.0);
    let mut depth = vec![0.0f32; k.pixels()];
    consistency::expected_images(&grid, &k, &seen, &settings, &mut depth, &mut []).unwrap();
    io::write_npy(&d.join("o.npy"), &[32, 32], &depth).unwrap();
    let png: Vec<u16> = depth
        .iter()
        .map(|&v| (v * io::DEPTH_PNG_SCALE).round() as u16)
        .collect();
    io::write_png16(&d.join("o.png"), 32, 32, &png).unwrap();

    let view = View {
        intrinsics: k,
        pose: Pose::look_at(30f32.to_radians(), 10f32.to_radians(), 4.0),
        observation: Observation::Depth(&depth),
    };
    let expected = consistency::loss(&grid, &view, &settings).unwrap();

    let s = |p: &str| d.join(p).to_string_lossy().into_owned();
    let (ok, out, err) = mvc(&[
        "consistency",
        "--voxels",
        &s("v.npy"),
        "--camera",
        &s("c.json"),
        "--observation",
        &s("o.npy"),
        "--kind",
        "depth",
        "--grad-out",
        &s("g"),
    ]);
    assert!(ok, "{err}");
    let loss: f32 = out.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(
        (loss - expected).abs() < 1e-5 * expected.max(1.0),
        "{loss} vs {expected}"
    );
    let g = io::read_npy(&d.join("g/grad_voxels.npy")).unwrap();
    assert_eq!(g.shape, vec![G, G, G]);
    assert!(g.data.iter().any(|&v| v != 0.0));
    let pose: serde_json::Value = io::read_json(&d.join("g/grad_pose.json")).unwrap();
    let daz = pose["azimuth_elevation_per_radian"][0].as_f64().unwrap();
    // The observation was seen from 10 degrees further round: the loss falls as azimuth grows.
    assert!(daz < 0.0, "{pose}");

    let (ok, out, err) = mvc(&[
        "consistency",
        "--voxels",
        &s("v.npy"),
        "--camera",
        &s("c.json"),
        "--observation",
        &s("o.png"),
        "--kind",
        "depth",
    ]);
    assert!(ok, "{err}");
    let png_loss: f32 = out.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!((png_loss - loss).abs() < 1e-3, "{png_loss} vs {loss}");
}

/// Bad files fail with a message naming the file and the problem, and exit status 1.
#[test]
fn bad_files_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = |p: &str| d.join(p).to_string_lossy().into_owned();
    io::write_npy(&d.join("v.npy"), &[G, G, G], &ball()).unwrap();
    io::write_npy(&d.join("flat.npy"), &[G * G, G], &ball()).unwrap();
    io::write_npy(&d.join("o.npy"), &[32, 32], &[1.0; 1024]).unwrap();
    io::write_npy(&d.join("small.npy"), &[16, 16], &[1.0; 256]).unwrap();
    write_camera(
        &d.join("c.json"),
        r#"{"azimuth_deg": 30, "elevation_deg": 10}"#,
    );
    write_camera(&d.join("zero.json"), r#"{"quaternion": [0, 0, 0, 0]}"#);
    std::fs::write(d.join("broken.json"), "{ not json").unwrap();
    std::fs::write(d.join("junk.npy"), "not an array").unwrap();
    let run = |v: &str, c: &str, o: &str| {
        mvc(&[
            "consistency",
            "--voxels",
            &s(v),
            "--camera",
            &s(c),
            "--observation",
            &s(o),
            "--kind",
            "mask",
        ])
    };
    for (v, c, o, file, what) in [
        (
            "missing.npy",
            "c.json",
            "o.npy",
            "missing.npy",
            "cannot read",
        ),
        ("junk.npy", "c.json", "o.npy", "junk.npy", "not a valid NPY"),
        ("flat.npy", "c.json", "o.npy", "flat.npy", "(G, G, G)"),
        (
            "v.npy",
            "broken.json",
            "o.npy",
            "broken.json",
            "invalid JSON",
        ),
        ("v.npy", "zero.json", "o.npy", "zero.json", "zero length"),
        ("v.npy", "c.json", "small.npy", "small.npy", "16x16"),
    ] {
        let (ok, _, err) = run(v, c, o);
        assert!(!ok, "{file} should fail");
        assert!(err.contains(file) && err.contains(what), "{file}: {err}");
    }
}
