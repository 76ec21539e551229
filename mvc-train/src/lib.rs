//! `mvc-train`: everything that makes and checks the weights `mvc-infer` runs: data generation
//! and loading, the trainer, evaluation, export, and the `mvc` command line.

pub mod camera;
pub mod commands;
pub mod export;
pub mod io;
pub mod render_voxels;
