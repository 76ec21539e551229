//! `mvc-selftest`: the end-to-end run that shows `mvc-infer` works on a target, and the
//! digests that show it computes there exactly what it computes on the host.
//!
//! One run ([`run::run`]) takes a model blob (int8), one RGB image and one depth observation
//! (a *test vector*) and goes through what a device does with them:
//! 1. **parse** the blob ([`mvc_infer::model::Model::parse`], which checks its CRC);
//! 2. **shape**: the occupancy grid of the image ([`mvc_infer::shape::predict_int8`]);
//! 3. **pose**: the pose hypotheses of the image ([`mvc_infer::pose::predict_int8`]);
//! 4. **consistency**: the fixed-point consistency loss of the occupancy seen from the most
//!    probable pose against the depth observation ([`mvc_infer::consistency_fixed::score`]);
//! 5. **refine**: a few gradient steps on the pose against the same observation
//!    ([`mvc_infer::refine::refine_model`], f32, on the occupancy bytes).
//!
//! Each stage reports its time on the target's clock ([`run::Clock`]: SysTick ticks on a
//! Cortex-M, nanoseconds on the host), the networks report the time of every layer, and each
//! stage's outputs are reduced to a CRC-32 digest ([`digest`]). [`report::write`] prints
//! it all in one line-based format, the same on every target, so a firmware's output is
//! checked against the host's with a line comparison (`scripts/embed-check.sh`).
//!
//! The crate is `no_std`, allocation-free and forbids `unsafe`: the memory comes from the
//! caller (the networks' `i16` arena; the consistency loss and refinement read the occupancy
//! bytes and the depth observation as they are, and need no other buffer).
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

#[cfg(test)]
extern crate std;

pub mod digest;
pub mod report;
pub mod run;
pub mod vectors;

pub use run::{Clock, Failure, Occupancy, Options, Report, Stage, run};

/// Depth observations of a test vector are `u16` in these units per grid unit
/// ([`mvc_infer::consistency_fixed::DEPTH_SCALE`], as the dataset's depth PNGs).
pub const DEPTH_SCALE: f32 = mvc_infer::consistency_fixed::DEPTH_SCALE as f32;
