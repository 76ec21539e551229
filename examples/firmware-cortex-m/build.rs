//! Build script: picks the board's `memory.x`, and turns a test-vector folder (made by
//! `mvc selftest`, see `mvc_selftest::vectors`) into `$OUT_DIR/vectors.rs`: the blob and
//! image as `include_bytes!`, the depth observation as a `u16` array, and the model's network
//! sizes as a `NetConfig` preset (`NET`), from which `src/memory.rs` sizes the static arena
//! and grid at compile time with `mvc-infer`'s const fns (so the arena is exactly
//! `Model::arena_len` long).
//!
//! The folder is `$MVC_VECTORS`, by default `../../target/selftest/paper` (mps2, virt) or
//! `../../target/selftest/tiny` (microbit), relative to this crate.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::{env, fs};

use mvc_infer::arch::NetConfig;
use mvc_infer::model::Model;
use mvc_selftest::vectors;

fn fail(msg: String) -> ! {
    eprintln!("error: {msg}");
    std::process::exit(1);
}

fn read(dir: &Path, name: &str) -> (PathBuf, Vec<u8>) {
    let path = dir.join(name);
    println!("cargo:rerun-if-changed={}", path.display());
    match fs::read(&path) {
        Ok(b) => (path, b),
        Err(e) => fail(format!(
            "{}: {e} (make the test vectors with `mvc export --format int8 --out DIR/{}` and \
             `mvc selftest --vectors DIR --make-inputs SEED`, and set MVC_VECTORS=DIR)",
            path.display(),
            vectors::MODEL
        )),
    }
}

/// `net` as a Rust expression naming its preset (the sizes `mvc export` and `mvc train`
/// make), or `None` for other sizes.
fn preset(net: &NetConfig) -> Option<String> {
    let presets = [
        ("PAPER", NetConfig::PAPER),
        ("SMALL", NetConfig::SMALL),
        ("TINY", NetConfig::TINY),
    ];
    let t = net.predict_translation;
    presets
        .into_iter()
        .find(|(_, p)| {
            *net == NetConfig {
                predict_translation: t,
                ..*p
            }
        })
        .map(|(name, _)| format!("NetConfig {{ predict_translation: {t}, ..NetConfig::{name} }}"))
}

fn main() {
    let out = PathBuf::from(env::var("OUT_DIR").unwrap_or_else(|_| fail("no OUT_DIR".into())));
    let target = env::var("TARGET").unwrap_or_default();
    let microbit = env::var_os("CARGO_FEATURE_MICROBIT").is_some();
    let mps2 = env::var_os("CARGO_FEATURE_MPS2").is_some();
    let virt = env::var_os("CARGO_FEATURE_VIRT").is_some();
    if usize::from(microbit) + usize::from(mps2) + usize::from(virt) != 1 {
        fail(
            "choose one board: feature `mps2` (default), or `microbit` or `virt` with \
             --no-default-features"
                .into(),
        );
    }
    let riscv = target.starts_with("riscv32");
    if virt != riscv {
        fail(format!(
            "target {target}: the `virt` board is riscv32 and the others are Cortex-M (build \
             `virt` with --target riscv32imac-unknown-none-elf)"
        ));
    }
    println!("cargo:rustc-env=MVC_TARGET={target}");
    let here = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap_or_default());
    let memory = if microbit {
        "memory-microbit.x"
    } else if virt {
        "memory-virt.x"
    } else {
        "memory-mps2.x"
    };
    println!("cargo:rerun-if-changed={memory}");
    if let Err(e) = fs::copy(here.join(memory), out.join("memory.x")) {
        fail(format!("{memory}: {e}"));
    }
    println!("cargo:rustc-link-search={}", out.display());

    // Stages: refinement is f32 (targets with an FPU); the micro:bit gets the host's grid.
    let fpu = target.ends_with("eabihf");
    println!("cargo::rustc-check-cfg=cfg(has_fpu)");
    println!("cargo::rustc-check-cfg=cfg(given_occupancy)");
    if fpu {
        println!("cargo:rustc-cfg=has_fpu");
    }
    if microbit {
        println!("cargo:rustc-cfg=given_occupancy");
    }

    println!("cargo:rerun-if-env-changed=MVC_VECTORS");
    let dir = env::var_os("MVC_VECTORS").map_or_else(
        || {
            here.join("../../target/selftest")
                .join(if microbit { "tiny" } else { "paper" })
        },
        PathBuf::from,
    );
    let (model_path, blob) = read(&dir, vectors::MODEL);
    let model = Model::parse(&blob)
        .unwrap_or_else(|e| fail(format!("{}: not a model: {e}", model_path.display())));
    let c = model.config();
    let (image_path, image) = read(&dir, vectors::IMAGE);
    let s = c.net.image_size;
    if image.len() != s * s * 3 {
        fail(format!(
            "{}: {} bytes, the model needs {s}x{s} RGB",
            image_path.display(),
            image.len()
        ));
    }
    let (depth_path, depth) = read(&dir, vectors::DEPTH);
    if depth.len() != 2 * c.intrinsics.pixels() {
        fail(format!(
            "{}: {} bytes, the model's camera has {} pixels",
            depth_path.display(),
            depth.len(),
            c.intrinsics.pixels()
        ));
    }
    let g = c.net.grid_size();
    let mut rs = String::new();
    let path = |p: &Path| format!("{:?}", p.display().to_string());
    // The folder's name only: the image must not depend on where the repository is.
    let name = dir
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let _ = writeln!(
        rs,
        "/// The test vector's folder name.\npub const VECTORS: &str = {name:?};"
    );
    let _ = writeln!(
        rs,
        "/// The model blob.\npub static MODEL: &[u8] = include_bytes!({});",
        path(&model_path)
    );
    let _ = writeln!(
        rs,
        "/// The RGB image.\npub static IMAGE: &[u8] = include_bytes!({});",
        path(&image_path)
    );
    let _ = write!(
        rs,
        "/// The depth observation.\npub static DEPTH: [u16; {}] = [",
        depth.len() / 2
    );
    for d in depth.chunks_exact(2) {
        let _ = write!(rs, "{},", u16::from_le_bytes([d[0], d[1]]));
    }
    let _ = writeln!(rs, "];");
    let Some(net) = preset(&c.net) else {
        fail(format!(
            "{}: network sizes {:?} are none of NetConfig::PAPER, SMALL or TINY (the firmware \
             sizes its arena from the preset at compile time)",
            model_path.display(),
            c.net
        ))
    };
    let _ = writeln!(
        rs,
        "/// The model's network sizes.\npub const NET: mvc_infer::arch::NetConfig = {{\n    \
         use mvc_infer::arch::NetConfig;\n    {net}\n}};"
    );
    if microbit {
        let (occ_path, occ) = read(&dir, vectors::OCCUPANCY);
        if occ.len() != g * g * g {
            fail(format!(
                "{}: {} bytes, not {g}^3",
                occ_path.display(),
                occ.len()
            ));
        }
        let _ = writeln!(
            rs,
            "/// The host's occupancy grid.\npub static GIVEN_OCCUPANCY: &[u8] = include_bytes!({});",
            path(&occ_path)
        );
    }
    if let Err(e) = fs::write(out.join("vectors.rs"), rs) {
        fail(format!("vectors.rs: {e}"));
    }
}
