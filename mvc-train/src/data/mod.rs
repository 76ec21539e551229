//! The data pipeline: the built-in multi-view benchmark (procedural chairs, cars and
//! airplanes), the voxelizer and renderer that turn a mesh into ground truth and views, the
//! dataset layout on disk (`docs/DATA.md`), and loaders for real data (mesh folders,
//! ShapeNet layouts, pose-free photo sets).
//!
//! The flow: [`procedural`] (from [`primitives`], seeded by [`rng`]) or [`loaders::meshes`] make
//! a [`mesh::Mesh`]; [`voxelize`] (with [`surface`]) gives its ground-truth occupancy; [`render`]
//! draws its RGB, depth and mask from the cameras drawn by [`synth`]; [`dataset`] holds the
//! result in memory and describes the layout on disk, which [`instance_files`] writes and reads
//! and [`summary`] reports; [`orient`] turns sources upright and checks them, [`voxel_check`]
//! finds hollow voxelizations, [`merge`] joins datasets; [`loaders::photos`] makes the same from photo sets; [`preview`]
//! draws a contact sheet.

pub mod dataset;
pub mod instance_files;
pub mod loaders;
pub mod merge;
pub mod mesh;
pub mod orient;
pub mod preview;
pub mod primitives;
pub mod procedural;
pub mod render;
pub mod rng;
pub mod summary;
pub mod surface;
pub mod synth;
pub mod voxel_check;
pub mod voxelize;
