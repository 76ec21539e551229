//! `mvc-ref`: a plain, slow, obviously correct `f64` reference of the geometry and the
//! ray-consistency loss, written independently of `mvc-infer`'s fast paths (per-pixel loops, the
//! textbook formulas of SPEC section 3, `nalgebra` for rotations), and the property suites in
//! `tests/` that check `mvc-infer` against it: the loss, every analytic gradient (against central
//! finite differences of this reference), and the rotation conventions.
//!
//! Run the suite alone with `cargo test -p mvc-ref`.

pub mod consistency;
pub mod geometry;
/// Naive `f64` references of the trainer's layers (`mvc_train::nn`).
pub mod layers;
/// A plain f64 forward of both networks from PyTorch-layout weights (the reference of `mvc-infer`'s kernels).
pub mod nets;
