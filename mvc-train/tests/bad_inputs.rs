//! What each bad input gets (the table in `docs/ERRORS.md`): mesh headers, flags and dataset
//! fields out of range, missing files, runs stopped by a non-finite loss, and the litter of
//! killed writes. Each is a clear error naming the file or flag and the allowed range, never an
//! abort or a panic, and nothing already on disk is lost.

use std::fs;
use std::path::Path;
use std::process::Command;

mod common;

use common::fixtures;
use mvc_train::data::dataset::Dataset;
use mvc_train::io;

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
    while (10 + header.len() + 1) % 64 != 0 {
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
