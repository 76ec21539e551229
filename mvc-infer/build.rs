//! Short names for the target-feature sets of the x86-64 f32 kernels, so that the kernels'
//! `cfg`s say one word: `mvc_fma` (x86-64 with AVX and FMA, as x86-64-v3 builds have: the
//! fused 256-bit kernels) and `mvc_wide` (`mvc_fma` plus XSAVE: the 512-bit kernels are
//! compiled, and chosen at run time where the CPU has AVX-512), and `mvc_panels` (the int8
//! outer-product path: x86-64, or wasm32 with SIMD128; `kernels::int8::uses_panels`), and
//! `mvc_dsp` (32-bit Arm with the DSP extension, the `thumbv7em-*` targets: the `SMLAD`
//! tiles of `kernels::arm`; stable Rust sets no `target_feature = "dsp"` cfg, so the
//! target's name says it).

fn main() {
    println!("cargo::rustc-check-cfg=cfg(mvc_fma)");
    println!("cargo::rustc-check-cfg=cfg(mvc_wide)");
    println!("cargo::rustc-check-cfg=cfg(mvc_panels)");
    println!("cargo::rustc-check-cfg=cfg(mvc_dsp)");
    let arch = std::env::var("CARGO_CFG_TARGET_ARCH").unwrap_or_default();
    let features = std::env::var("CARGO_CFG_TARGET_FEATURE").unwrap_or_default();
    let has = |f: &str| features.split(',').any(|x| x == f);
    if arch == "x86_64" || (arch == "wasm32" && has("simd128")) {
        println!("cargo::rustc-cfg=mvc_panels");
    }
    let target = std::env::var("TARGET").unwrap_or_default();
    if arch == "arm" && (target.starts_with("thumbv7em") || has("dsp")) {
        println!("cargo::rustc-cfg=mvc_dsp");
    }
    if arch == "x86_64" && has("avx") && has("fma") {
        println!("cargo::rustc-cfg=mvc_fma");
        if has("xsave") {
            println!("cargo::rustc-cfg=mvc_wide");
        }
    }
}
