//! Loaders for real data: mesh files (OBJ, OFF, STL, PLY) and folders of them including the
//! ShapeNetCore layouts ([`meshes`]), and pose-free multi-view photo sets ([`photos`]). Both
//! write the dataset layout of [`crate::data::dataset`]; a bad input is skipped with an error
//! that names it, and the summary lists what was skipped and why.

pub mod meshes;
pub mod obj;
pub mod off;
mod photo;
pub mod photos;
pub mod ply;
pub mod stl;
