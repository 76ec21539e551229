//! `mvc-train`: everything that makes and checks the weights `mvc-infer` runs: data generation
//! and loading, the trainer, evaluation, export, and the `mvc` command line.

pub mod camera;
pub mod checkpoint;
pub mod commands;
pub mod data;
pub mod eval;
pub mod export;
pub mod io;
pub mod metrics;
pub mod nets;
pub mod nn;
pub mod optim;
pub mod plot;
pub mod progress;
pub mod render_voxels;
pub mod train;
