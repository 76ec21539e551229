//! The mesh loaders on small fixtures of every format (tests/fixtures/meshes, including
//! ShapeNetCore v1 and v2 layouts), and the bad inputs: an OBJ with an out-of-range face index,
//! a truncated PNG, an empty folder. The real meshes are in `data_real_meshes.rs`.

use std::fs;

mod common;

use common::{fixtures, occupied, small_view};
use indicatif::ProgressBar;
use mvc_infer::geometry::Mat3;
use mvc_train::data::dataset::Dataset;
use mvc_train::data::loaders::meshes::{self, ConvertConfig};
use mvc_train::data::orient::Orient;
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::data::voxelize::voxelize;

#[test]
fn every_fixture_format_loads_as_a_closed_solid() {
    let dir = fixtures().join("meshes");
    for (file, triangles) in [
        ("cube.obj", 12),
        ("tetra.off", 4),
        ("wedge.stl", 8),
        ("pyramid.ply", 6),
        ("shapenet_v1/03001627/1a2b3c/model.obj", 36),
        (
            "shapenet_v2/02958343/4d5e6f/models/model_normalized.obj",
            24,
        ),
    ] {
        let mut m = meshes::read_mesh(&dir.join(file)).unwrap();
        assert_eq!(m.triangles.len(), triangles, "{file}");
        assert!(m.signed_volume() > 0.0, "{file}: outward normals expected");
        meshes::orient_and_normalize(&mut m, &Mat3::IDENTITY).unwrap();
        let (lo, hi) = m.bounds().unwrap();
        assert!(((hi - lo).norm() - 2.0).abs() < 1e-4, "{file}");
        let vox = voxelize(&m, 32);
        assert!(occupied(&vox) > 200, "{file}: {} cells", occupied(&vox));
    }
    // The OBJ's material colours its part.
    let cube = meshes::read_mesh(&dir.join("cube.obj")).unwrap();
    assert_eq!(cube.part_albedo, vec![[0.8, 0.1, 0.1]]);
    // A ShapeNet model keeps one part per object.
    let v1 = meshes::read_mesh(&dir.join("shapenet_v1/03001627/1a2b3c/model.obj")).unwrap();
    assert_eq!(v1.part_albedo.len(), 3);
}

/// Binary STL and PLY (both byte orders) hold the same mesh as their ASCII fixtures.
#[test]
fn binary_stl_and_ply_match_ascii() {
    let tmp = tempfile::tempdir().unwrap();
    let ascii = meshes::read_mesh(&fixtures().join("meshes/wedge.stl")).unwrap();
    let mut stl = vec![0u8; 80];
    stl.extend((ascii.triangles.len() as u32).to_le_bytes());
    for t in &ascii.triangles {
        stl.extend([0u8; 12]);
        for &i in t {
            for c in ascii.positions[i as usize].to_array() {
                stl.extend(c.to_le_bytes());
            }
        }
        stl.extend([0u8; 2]);
    }
    let p = tmp.path().join("wedge_bin.stl");
    fs::write(&p, &stl).unwrap();
    let bin = meshes::read_mesh(&p).unwrap();
    assert_eq!(bin.triangles.len(), ascii.triangles.len());
    assert!((bin.signed_volume() - ascii.signed_volume()).abs() < 1e-6);

    let ply = meshes::read_mesh(&fixtures().join("meshes/pyramid.ply")).unwrap();
    for (format, be) in [("binary_little_endian", false), ("binary_big_endian", true)] {
        let mut b = format!(
            "ply\nformat {format} 1.0\nelement vertex 5\nproperty double x\nproperty double y\nproperty double z\nelement face 5\nproperty list uint8 uint32 vertex_indices\nend_header\n"
        )
        .into_bytes();
        for p in &ply.positions {
            for c in p.to_array() {
                let c = f64::from(c);
                b.extend(if be { c.to_be_bytes() } else { c.to_le_bytes() });
            }
        }
        for f in [
            vec![0u32, 1, 2, 3],
            vec![0, 4, 1],
            vec![1, 4, 2],
            vec![2, 4, 3],
            vec![3, 4, 0],
        ] {
            b.push(f.len() as u8);
            for i in f {
                b.extend(if be { i.to_be_bytes() } else { i.to_le_bytes() });
            }
        }
        let p = tmp.path().join(format!("{format}.ply"));
        fs::write(&p, &b).unwrap();
        assert_eq!(meshes::read_mesh(&p).unwrap(), ply, "{format}");
    }
}

#[test]
fn a_folder_with_shapenet_layouts_converts_into_a_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = ConvertConfig {
        orient: Orient::default(),
        voxel_check: Default::default(),
        category: None,
        seed: 3,
        view: small_view(),
    };
    let (w, s) = meshes::convert(
        &fixtures().join("meshes"),
        tmp.path(),
        &cfg,
        &ProgressBar::hidden(),
    )
    .unwrap();
    assert_eq!((w.instances, s.skipped.len()), (6, 0), "{s}");
    let (data, summary) = Dataset::load(tmp.path(), None).unwrap();
    assert_eq!(summary.instances, 6);
    let mut names: Vec<&str> = data.instances.iter().map(|i| i.name.as_str()).collect();
    names.sort_unstable();
    assert_eq!(
        names,
        ["1a2b3c", "4d5e6f", "cube", "pyramid", "tetra", "wedge"]
    );
    assert_eq!(data.meta.source, "meshes");
    for inst in &data.instances {
        assert_eq!(inst.views.len(), 2);
        assert!(inst.voxels.as_ref().is_some_and(|v| occupied(v) > 100));
        assert!(
            inst.views
                .iter()
                .all(|v| v.true_pose.is_some() && v.depth.is_some())
        );
        assert!(
            inst.views.iter().all(|v| v.mask.iter().sum::<f32>() > 20.0),
            "{} is visible",
            inst.name
        );
    }
    // A folder of one ShapeNet synset takes its category.
    let tmp2 = tempfile::tempdir().unwrap();
    let (_, _) = meshes::convert(
        &fixtures().join("meshes/shapenet_v1"),
        tmp2.path(),
        &cfg,
        &ProgressBar::hidden(),
    )
    .unwrap();
    let (d2, _) = Dataset::load(tmp2.path(), None).unwrap();
    assert_eq!(d2.meta.category, "chair");
}

#[test]
fn bad_meshes_are_skipped_with_an_error_naming_the_file() {
    let bad = fixtures().join("bad/bad_index.obj");
    let e = format!("{:#}", meshes::read_mesh(&bad).unwrap_err());
    assert!(
        e.contains("bad_index.obj") && e.contains("out of range"),
        "{e}"
    );

    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("in");
    fs::create_dir_all(&input).unwrap();
    fs::copy(&bad, input.join("bad_index.obj")).unwrap();
    fs::copy(fixtures().join("meshes/tetra.off"), input.join("tetra.off")).unwrap();
    fs::write(input.join("empty.off"), "OFF\n0 0 0\n").unwrap();
    let cfg = ConvertConfig {
        orient: Orient::default(),
        voxel_check: Default::default(),
        category: Some("things".into()),
        seed: 1,
        view: small_view(),
    };
    let out = tmp.path().join("out");
    let (w, s) = meshes::convert(&input, &out, &cfg, &ProgressBar::hidden()).unwrap();
    assert_eq!((w.instances, s.skipped.len()), (1, 2), "{s}");
    let text = s.to_string();
    assert!(
        text.contains("bad_index.obj")
            && text.contains("empty.off")
            && text.contains("no triangles"),
        "{text}"
    );

    // An empty folder is an error naming it.
    let empty = tmp.path().join("nothing_here");
    fs::create_dir_all(&empty).unwrap();
    let e = meshes::convert(&empty, &out, &cfg, &ProgressBar::hidden())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("nothing_here") && e.contains("no mesh files"),
        "{e}"
    );
}

#[test]
fn a_truncated_png_skips_its_instance_and_names_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cfg = SynthConfig::new(Category::Car, 4, 9);
    cfg.view = small_view();
    synth::write_dataset(&cfg, tmp.path(), &ProgressBar::hidden()).unwrap();
    let victim = tmp.path().join(cfg.name(2)).join("rgb_1.png");
    let bytes = fs::read(&victim).unwrap();
    fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let (data, summary) = Dataset::load(tmp.path(), None).unwrap();
    assert_eq!(data.instances.len(), 3);
    assert_eq!(summary.skipped.len(), 1);
    let text = summary.to_string();
    assert!(
        text.contains("1 skipped") && text.contains("rgb_1.png"),
        "{text}"
    );
    // A missing dataset.json is an error naming it.
    let e = Dataset::load(&tmp.path().join(cfg.name(0)), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("dataset.json"), "{e}");
}
