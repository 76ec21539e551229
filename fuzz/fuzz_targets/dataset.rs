//! The dataset loader on arbitrary files: the input is cut into up to ten files (each a
//! little-endian u16 length, then that many bytes; length 0 leaves the file out), written into
//! a scratch dataset folder, and read as `mvc train` reads a dataset (`dataset.json` checked,
//! then every listed instance: PNG images, camera JSON, NPY masks, depths and voxels, poses).
//! The result must be instances that match `dataset.json` or errors naming a file; never a
//! panic or an allocation the files cannot back.
#![no_main]

use std::fs;
use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use mvc_train::data::dataset::{Split, read_instance, read_meta};

/// The files, in the order the input gives them (instance `a`).
const FILES: [&str; 10] = [
    "dataset.json",
    "a/truth/poses.json",
    "a/rgb_0.png",
    "a/camera_0.json",
    "a/mask_0.png",
    "a/depth_0.png",
    "a/depth_0.npy",
    "a/voxels.npy",
    "a/rgb_1.png",
    "a/mask_1.npy",
];

/// A scratch folder of this process (in memory when /dev/shm exists).
fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = PathBuf::from("/dev/shm");
        let base = if base.is_dir() {
            base
        } else {
            std::env::temp_dir()
        };
        let dir = base.join(format!("mvc-fuzz-dataset-{}", std::process::id()));
        fs::create_dir_all(dir.join("a/truth")).expect("scratch folder");
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    let dir = scratch();
    let mut rest = data;
    for name in FILES {
        let path = dir.join(name);
        let len = match rest {
            [a, b, tail @ ..] => {
                rest = tail;
                usize::from(u16::from_le_bytes([*a, *b])).min(rest.len())
            }
            _ => 0,
        };
        let (body, tail) = rest.split_at(len);
        rest = tail;
        if len == 0 {
            let _ = fs::remove_file(&path);
        } else {
            fs::write(&path, body).expect("scratch file");
        }
    }
    let Ok(meta) = read_meta(dir) else { return };
    for split in [Split::Train, Split::Val, Split::Test] {
        for name in meta.splits.names(split) {
            if let Ok(inst) = read_instance(dir, name, split, &meta) {
                assert!(!inst.views.is_empty());
                for v in &inst.views {
                    assert_eq!(v.rgb.len(), meta.rgb_size * meta.rgb_size * 3);
                    assert_eq!(v.mask.len(), v.intrinsics.pixels());
                    assert!(v.depth.as_ref().is_none_or(|d| d.len() == v.mask.len()));
                }
                let g = meta.grid_size;
                assert!(inst.voxels.as_ref().is_none_or(|x| x.len() == g * g * g));
            }
        }
    }
});
