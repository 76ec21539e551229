//! Helpers shared by the data tests: the fixture folder, the shared real meshes, small view
//! settings.
#![allow(dead_code)] // each test file uses some of them

use std::path::{Path, PathBuf};

use mvc_train::data::synth::ViewConfig;

/// The committed fixtures, `mvc-train/tests/fixtures`.
pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// The shared real meshes: `$MVC_MESHES`, else `<workspace>/../shared/data/meshes`; `None`
/// (after printing that the test skipped) where absent.
pub fn real_meshes() -> Option<PathBuf> {
    let dir = std::env::var_os("MVC_MESHES")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/meshes"));
    if dir.is_dir() {
        Some(dir)
    } else {
        println!(
            "skipped: no real meshes at {} (set MVC_MESHES)",
            dir.display()
        );
        None
    }
}

/// The number of occupied cells of a grid.
pub fn occupied(v: &[f32]) -> usize {
    v.iter().filter(|&&x| x == 1.0).count()
}

/// Two views, 2x2 supersampling: enough for loader tests, quick to render.
pub fn small_view() -> ViewConfig {
    ViewConfig {
        views: 2,
        supersample: 2,
        ..ViewConfig::default()
    }
}
