//! `mvc-infer`: single-image shape and pose prediction and the pose-differentiable
//! ray-consistency loss of "Multi-view Consistency as Supervisory Signal for Learning Shape and
//! Pose Prediction" (Tulsiani, Efros, Malik, CVPR 2018), for firmware and WebAssembly.
//!
//! `#![no_std]`, no allocation, no `unsafe` outside `kernels::x86` and `kernels::x86_rays`
//! (x86-64 SIMD intrinsics) and `kernels::arm` (the Cortex-M4/M7 `SMLAD` loops, inline assembly, compiled only for
//! `thumbv7em`), no panics on any input: every fallible function returns [`Error`].
//!
//! The data flow, module by module:
//! - [`geometry`]: the conventions (frames, pose, azimuth and elevation, pixels, quaternions);
//! - [`grid`]: the voxel grid's layout and trilinear sampling;
//! - [`consistency`]: how well an occupancy grid seen from a pose explains a depth or mask
//!   image, with the exact gradient with respect to every voxel and the pose;
//!   [`consistency_fixed`]: the same score in fixed point, for devices without an FPU;
//!   [`consistency_lanes`]: the same loss and gradients, bit for bit, eight rays at a time
//!   over a zero-padded grid (the trainer's, on hosts);
//! - [`arch`]: the two networks' layer lists; [`model`]: the `.mvc` weights format (parse,
//!   validate, read tensors in place); [`kernels`]: the f32 and int8 layer kernels;
//!   [`forward`] and [`arena`]: the layer walk inside one caller-provided arena;
//! - [`shape`] and [`pose`]: the entry points (image to occupancy, image to pose hypotheses);
//!   [`pose_head`]: the one definition of how the pose heads' outputs become angles;
//!   [`refine`]: pose refinement by gradient steps on the consistency loss.
//!
//! `docs/INFERENCE.md` has the API in one page, the arena sizes, the accuracy and the speed.
//!
//! # Example
//! ```
//! use mvc_infer::consistency::{self, Observation, RaySettings, View};
//! use mvc_infer::geometry::{Intrinsics, Pose};
//! use mvc_infer::grid::Grid;
//!
//! let g = 32;
//! let occupancy = vec![0.1f32; g * g * g]; // a faint fog filling the cube
//! let grid = Grid::new(&occupancy, g)?;
//! let settings = RaySettings::default(); // 80 depth samples in [2, 6], background 20 and 0.2
//! let mask = vec![0.0f32; 32 * 32]; // the camera saw nothing
//! let view = View {
//!     intrinsics: Intrinsics::DEFAULT,
//!     pose: Pose::look_at(0.5, 0.2, 4.0),
//!     observation: Observation::Mask(&mask),
//! };
//! let mut d_occupancy = vec![0.0f32; g * g * g];
//! let (loss, d_pose) = consistency::loss_and_gradient(&grid, &view, &settings, &mut d_occupancy)?;
//! assert!(loss > 0.0);
//! // Emptying the fog lowers the loss: the gradient on occupancy is positive.
//! assert!(d_occupancy.iter().all(|&d| d >= 0.0));
//! let (d_azimuth, d_elevation) = d_pose.azimuth_elevation(0.5, 0.2);
//! # let _ = (d_azimuth, d_elevation);
//! # Ok::<(), mvc_infer::Error>(())
//! ```
#![no_std]
// Three modules allow `unsafe`, each documenting why: `kernels::x86` and
// `kernels::x86_rays` (compile-time SIMD features, the latter's gathers) and `kernels::arm` (the inline `SMLAD` loops, thumbv7em only).
#![deny(unsafe_code)]
#![deny(missing_docs)]

#[cfg(test)]
extern crate std;

pub mod arch;
pub mod arena;
pub mod consistency;
pub mod consistency_fixed;
pub mod consistency_lanes;
pub mod error;
pub mod forward;
pub mod geometry;
pub mod grid;
pub mod kernels;
mod math;
pub mod model;
pub mod pose;
pub mod pose_head;
pub mod refine;
pub mod shape;

pub use error::Error;
