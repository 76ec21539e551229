//! The STL (ASCII and binary) mesh reader on arbitrary bytes: a mesh or an error naming the file, never a
//! panic, an overflow (the runs use debug assertions) or an allocation the file cannot back.
//! A mesh that loads is then oriented and normalised as `mvc data meshes` does.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mvc_train::data::loaders::meshes::orient_and_normalize;
use mvc_train::data::loaders::stl;
use mvc_train::data::orient::axis_rotation;

fuzz_target!(|data: &[u8]| {
    let mesh = stl::parse(data, Path::new("fuzz.stl"));
    if let Ok(mut mesh) = mesh {
        let _ = orient_and_normalize(
            &mut mesh,
            &axis_rotation(0, -90.0).mul_mat(&axis_rotation(1, 30.0)),
        );
    }
});
