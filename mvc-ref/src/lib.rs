//! placeholder-free lib, filled below

/// Naive `f64` references of the trainer's layers.
pub mod layers;
