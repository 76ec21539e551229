//! Pose-free photo sets: instance folders of photos (PNG or JPEG) with mask files or alpha
//! masks, optional intrinsics, made into training data; a folder with a single photo, an
//! empty folder or a truncated image are errors naming them.

use std::fs;
use std::path::Path;

use indicatif::ProgressBar;
use mvc_infer::geometry::{Intrinsics, Pose};
use mvc_train::camera::IntrinsicsJson;
use mvc_train::data::dataset::Dataset;
use mvc_train::data::loaders::photos;
use mvc_train::data::procedural::Category;
use mvc_train::data::render::{self, Light};
use mvc_train::data::synth;
use mvc_train::io;

/// A "photo" of a procedural object with camera `k` from `pose`: RGB and mask.
fn photo(mesh: &mvc_train::data::mesh::Mesh, k: &Intrinsics, pose: &Pose) -> (Vec<u8>, Vec<u8>) {
    let light = Light {
        direction: mvc_train::data::mesh::unit(mvc_infer::geometry::Vec3::new(0.2, -0.5, -1.0)),
        ambient: 0.35,
        diffuse: 0.6,
    };
    let rgb = render::rgb(mesh, pose, k, &light, 1);
    let (_, mask) = render::depth_and_mask(mesh, pose, k, 20.0);
    (rgb, mask.iter().map(|&m| (m * 255.0) as u8).collect())
}

fn write_rgb(path: &Path, k: &Intrinsics, rgb: &[u8]) {
    image::save_buffer(
        path,
        rgb,
        k.width as u32,
        k.height as u32,
        image::ColorType::Rgb8,
    )
    .unwrap();
}

fn iou(a: &[f32], b: &[f32]) -> f32 {
    let inter = a
        .iter()
        .zip(b)
        .filter(|(x, y)| **x >= 0.5 && **y >= 0.5)
        .count();
    let union = a
        .iter()
        .zip(b)
        .filter(|(x, y)| **x >= 0.5 || **y >= 0.5)
        .count();
    inter as f32 / union.max(1) as f32
}

#[test]
fn a_photo_set_becomes_pose_free_training_data() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("products");
    let k = Intrinsics::new(150.0, 150.0, 70.0, 65.0, 160, 120).unwrap();
    let poses = [
        Pose::look_at(0.3, 0.2, 4.0),
        Pose::look_at(2.0, 0.4, 4.5),
        Pose::look_at(4.0, 0.0, 5.0),
    ];
    let mesh = synth::mesh(Category::Chair, 4, 0).unwrap();

    // Instance "a": PNG photos with _mask files and intrinsics.json; one JPEG with masks/.
    let a = input.join("a");
    fs::create_dir_all(a.join("masks")).unwrap();
    io::write_json(&a.join("intrinsics.json"), &IntrinsicsJson::from(k)).unwrap();
    for (i, pose) in poses.iter().enumerate() {
        let (rgb, mask) = photo(&mesh, &k, pose);
        let mask_img = io::Image8 {
            width: k.width,
            height: k.height,
            channels: 1,
            data: mask,
        };
        if i == 2 {
            write_rgb(&a.join(format!("view{i}.jpg")), &k, &rgb);
            io::write_png(&a.join("masks").join(format!("view{i}.png")), &mask_img).unwrap();
        } else {
            write_rgb(&a.join(format!("view{i}.png")), &k, &rgb);
            io::write_png(&a.join(format!("view{i}_mask.png")), &mask_img).unwrap();
        }
    }
    // Instance "b": RGBA photos whose alpha is the mask, no intrinsics.
    let b = input.join("b");
    fs::create_dir_all(&b).unwrap();
    let car = synth::mesh(Category::Car, 4, 1).unwrap();
    for (i, pose) in poses.iter().take(2).enumerate() {
        let (rgb, mask) = photo(&car, &k, pose);
        let rgba: Vec<u8> = rgb
            .chunks_exact(3)
            .zip(&mask)
            .flat_map(|(c, &m)| [c[0], c[1], c[2], m])
            .collect();
        io::write_png(
            &b.join(format!("{i}.png")),
            &io::Image8 {
                width: k.width,
                height: k.height,
                channels: 4,
                data: rgba,
            },
        )
        .unwrap();
    }
    // Instance "c": a single photo: skipped.
    let c = input.join("c");
    fs::create_dir_all(&c).unwrap();
    fs::copy(b.join("0.png"), c.join("only.png")).unwrap();
    // Instance "d": a truncated photo: skipped.
    let d = input.join("d");
    fs::create_dir_all(&d).unwrap();
    fs::copy(b.join("0.png"), d.join("0.png")).unwrap();
    let bytes = fs::read(b.join("1.png")).unwrap();
    fs::write(d.join("1.png"), &bytes[..bytes.len() / 3]).unwrap();

    let out = tmp.path().join("out");
    let (w, s) = photos::convert(&input, &out, None, 5, &ProgressBar::hidden()).unwrap();
    assert_eq!((w.instances, w.views, s.skipped.len()), (2, 5, 2), "{s}");
    let text = s.to_string();
    assert!(
        text.contains("at least 2 images") && text.contains("/c"),
        "{text}"
    );
    assert!(
        text.contains("1.png") && text.contains("truncated or corrupt"),
        "{text}"
    );

    let (data, summary) = Dataset::load(&out, None).unwrap();
    assert_eq!(summary.instances, 2);
    assert_eq!(data.meta.source, "photos");
    assert_eq!(data.meta.category, "products");
    for inst in &data.instances {
        assert!(inst.voxels.is_none());
        for v in &inst.views {
            assert!(v.true_pose.is_none() && v.depth.is_none());
            assert_eq!((v.rgb.len(), v.mask.len()), (64 * 64 * 3, 32 * 32));
            // The object fills about FILL of the crop and sits in its middle.
            let cols: Vec<usize> = (0..32)
                .filter(|&x| (0..32).any(|y| v.mask[y * 32 + x] >= 0.5))
                .collect();
            let rows: Vec<usize> = (0..32)
                .filter(|&y| (0..32).any(|x| v.mask[y * 32 + x] >= 0.5))
                .collect();
            let extent = (cols.len().max(rows.len())) as f32 / 32.0;
            assert!(
                (extent - photos::FILL).abs() < 0.1,
                "{}: extent {extent}",
                inst.name
            );
            // The background is white.
            assert_eq!(&v.rgb[..3], &[255, 255, 255]);
        }
    }
    // With intrinsics given, the cropped camera is exact: the object rendered with it from the
    // true pose matches the converted mask.
    let a = data.instances.iter().find(|i| i.name == "a").unwrap();
    for (v, pose) in a.views.iter().zip(&poses) {
        let (_, mask) = render::depth_and_mask(&mesh, pose, &v.intrinsics, 20.0);
        let score = iou(&mask, &v.mask);
        println!("cropped camera: mask IoU {score:.3}");
        assert!(score > 0.85, "IoU {score}");
    }
    // Without intrinsics the default camera is used.
    let b = data.instances.iter().find(|i| i.name == "b").unwrap();
    assert!(b.views.iter().all(|v| v.intrinsics == Intrinsics::DEFAULT));

    // An empty photo folder is an error naming it.
    let empty = tmp.path().join("no_photos");
    fs::create_dir_all(&empty).unwrap();
    let e = photos::convert(&empty, &out, None, 5, &ProgressBar::hidden())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no_photos") && e.contains("no instance folders"),
        "{e}"
    );
}
