//! The camera JSON (`--camera`, `camera_k.json`) and the true-poses file (`truth/poses.json`)
//! on arbitrary bytes: validated intrinsics and poses, or an error naming the file; never a
//! panic. What validates must be usable: finite, positive focal lengths and a unit rotation.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mvc_train::camera::CameraJson;
use mvc_train::data::dataset::PosesJson;
use mvc_train::io::parse_json;

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz.json");
    if let Ok(cam) = parse_json::<CameraJson>(data, path) {
        if let Ok(k) = cam.intrinsics.to_intrinsics(path) {
            assert!(k.fu > 0.0 && k.fv > 0.0 && k.fu.is_finite() && k.fv.is_finite());
            assert!(k.pixels() > 0);
        }
        if let Some(p) = cam.pose {
            if let Ok(pose) = p.to_pose(path) {
                let norm = pose
                    .rotation
                    .to_array()
                    .iter()
                    .map(|v| v * v)
                    .sum::<f32>()
                    .sqrt();
                assert!((norm - 1.0).abs() < 1e-3, "{norm}");
            }
        }
    }
    if let Ok(poses) = parse_json::<PosesJson>(data, path) {
        for p in &poses.poses {
            let _ = p.to_pose(path);
        }
    }
});
