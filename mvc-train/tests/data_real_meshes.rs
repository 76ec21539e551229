//! The mesh loaders on the real meshes in `../shared/data/meshes` (see its SOURCES.md; read in
//! place, never copied; each test prints that it skipped where the folder is absent).

use std::fs;
use std::path::Path;

mod common;

use common::{occupied, real_meshes, small_view};
use indicatif::ProgressBar;
use mvc_train::data::dataset::{Dataset, Split};
use mvc_train::data::loaders::meshes::{self, ConvertConfig};
use mvc_train::data::mesh::Mesh;
use mvc_train::data::orient::{Axis, Orient};
use mvc_train::data::voxelize::voxelize;

/// The real meshes load, orient and voxelize into plausible solids; the chair's voxels agree
/// with the binvox file published with it.
#[test]
fn real_meshes_load_and_voxelize() {
    let Some(dir) = real_meshes() else { return };
    let sources = meshes::discover(&dir).unwrap();
    assert!(sources.len() >= 8, "{sources:?}");
    for src in &sources {
        let mut m = meshes::read_mesh(&src.path).unwrap();
        let up = if src.name.starts_with("airplane") {
            Axis::Z
        } else {
            Axis::Y
        };
        let r = Orient {
            up: Some(up),
            ..Orient::default()
        }
        .matrix((Axis::Y, Axis::Z))
        .unwrap();
        meshes::orient_and_normalize(&mut m, &r).unwrap();
        let vox = voxelize(&m, 32);
        let n = occupied(&vox);
        assert!(n > 150 && n < 32 * 32 * 32 / 2, "{}: {n} cells", src.name);
        if src.name.starts_with("airplane") {
            // z-up airplanes come out flat: their height is the smallest extent.
            let (lo, hi) = m.bounds().unwrap();
            let e = hi - lo;
            assert!(e.y < e.x && e.y < e.z, "{}: extent {e:?}", src.name);
        }
    }
    let chair = dir.join("chair/chair_model.obj");
    let binvox = dir.join("chair/chair_model.binvox");
    if chair.exists() && binvox.exists() {
        let iou = binvox_iou(&chair, &binvox);
        println!("chair_model: IoU with its binvox {iou:.3}");
        assert!(iou > 0.5, "IoU {iou}");
    }
}

/// Reads a binvox file: (dims, translate, scale, occupancy in x-z-y order).
fn read_binvox(path: &Path) -> (usize, [f32; 3], f32, Vec<bool>) {
    let bytes = fs::read(path).unwrap();
    let data_at = bytes.windows(5).position(|w| w == b"data\n").unwrap();
    let header = String::from_utf8_lossy(&bytes[..data_at]);
    let (mut dim, mut tr, mut scale) = (0, [0.0f32; 3], 1.0f32);
    for line in header.lines() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.first().copied() {
            Some("dim") => dim = t[1].parse().unwrap(),
            Some("translate") => {
                tr = [
                    t[1].parse().unwrap(),
                    t[2].parse().unwrap(),
                    t[3].parse().unwrap(),
                ]
            }
            Some("scale") => scale = t[1].parse().unwrap(),
            _ => {}
        }
    }
    let mut vox = Vec::with_capacity(dim * dim * dim);
    for pair in bytes[data_at + 5..].chunks_exact(2) {
        vox.extend(std::iter::repeat_n(pair[0] == 1, usize::from(pair[1])));
    }
    assert_eq!(vox.len(), dim * dim * dim);
    (dim, tr, scale, vox)
}

/// IoU of our voxels of `obj` with the binvox voxels, compared at our cell centres mapped back
/// to the model's original coordinates.
fn binvox_iou(obj: &Path, binvox: &Path) -> f32 {
    let raw: Mesh = meshes::read_mesh(obj).unwrap();
    let (lo, hi) = raw.bounds().unwrap();
    let (centre, scale) = ((lo + hi) * 0.5, 2.0 / (hi - lo).norm());
    let mut m = raw.clone();
    m.normalize().unwrap();
    let ours = voxelize(&m, 32);
    let (dim, tr, bscale, theirs) = read_binvox(binvox);
    let (mut inter, mut union) = (0, 0);
    for z in 0..32 {
        for y in 0..32 {
            for x in 0..32 {
                let c = |i: usize| -1.0 + 2.0 * i as f32 / 31.0;
                let p = [
                    c(x) / scale + centre.x,
                    c(y) / scale + centre.y,
                    c(z) / scale + centre.z,
                ];
                let idx = p.map(|_| 0usize);
                let mut inside = true;
                let mut b = idx;
                for k in 0..3 {
                    let f = (p[k] - tr[k]) / bscale * dim as f32;
                    if f < 0.0 || f >= dim as f32 {
                        inside = false;
                    } else {
                        b[k] = f as usize;
                    }
                }
                // binvox order: x slowest, then z, then y fastest.
                let t = inside && theirs[(b[0] * dim + b[2]) * dim + b[1]];
                let o = ours[(z * 32 + y) * 32 + x] == 1.0;
                inter += usize::from(o && t);
                union += usize::from(o || t);
            }
        }
    }
    inter as f32 / union.max(1) as f32
}

#[test]
fn real_meshes_convert_with_the_cli_options() {
    let Some(dir) = real_meshes() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let cfg = ConvertConfig {
        orient: Orient {
            up: Some(Axis::Z),
            yaw_deg: 90.0,
            ..Orient::default()
        },
        voxel_check: Default::default(),
        category: None,
        seed: 2,
        view: small_view(),
    };
    let (w, s) = meshes::convert(
        &dir.join("airplane"),
        tmp.path(),
        &cfg,
        &ProgressBar::hidden(),
    )
    .unwrap();
    assert_eq!((w.instances, s.skipped.len()), (2, 0), "{s}");
    let (data, _) = Dataset::load(tmp.path(), Some(Split::Train)).unwrap();
    assert!(data.instances.iter().all(|i| i.split == Split::Train));
    assert!(
        data.meta
            .generator
            .as_ref()
            .unwrap()
            .extra
            .get("orientation")
            .map(String::as_str)
            .is_some_and(|o| o.ends_with("up=+z front=-y yaw=90")),
        "{:?}",
        data.meta.generator
    );
}
