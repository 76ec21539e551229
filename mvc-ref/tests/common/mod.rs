//! Shared strategies and conversions for the property suites: random small scenes (grid,
//! camera, pose, depth samples, observation) built once in `f32` for `mvc-infer` and converted
//! exactly to `f64` for the reference.

#![allow(dead_code)]

use mvc_infer::consistency::{DepthSamples, Observation, RaySettings, View};
use mvc_infer::geometry::{Intrinsics, Pose, Quat, Vec3};
use mvc_infer::grid::Grid;
use mvc_ref::consistency as r;
use mvc_ref::geometry as rg;
use nalgebra::Vector3;
use proptest::prelude::*;

/// How a case gives its rotation.
#[derive(Clone, Copy, Debug)]
pub enum Rotation {
    /// Azimuth and elevation, radians.
    AzEl(f32, f32),
    /// An arbitrary (not normalised) quaternion `[w, x, y, z]`.
    Quat([f32; 4]),
}

/// One random scene.
#[derive(Clone, Debug)]
pub struct Case {
    pub g: usize,
    pub voxels: Vec<f32>,
    pub fu: f32,
    pub fv: f32,
    pub u0: f32,
    pub v0: f32,
    pub width: usize,
    pub height: usize,
    pub rotation: Rotation,
    pub translation: [f32; 3],
    pub depths: Vec<f32>,
    pub mask: bool,
    pub observation: Vec<f32>,
    pub background_weight: f32,
}

/// Voxel values: mostly uniform in [0, 1], with exact 0s and 1s mixed in.
fn voxel() -> impl Strategy<Value = f32> {
    prop_oneof![6 => 0.0f32..=1.0, 1 => Just(0.0f32), 1 => Just(1.0f32)]
}

/// A random scene of `G` in `grid` cells a side, images of up to `max_px` a side, and up to
/// `max_samples` depth samples.
pub fn case(
    grid: std::ops::RangeInclusive<usize>,
    max_px: usize,
    max_samples: usize,
) -> impl Strategy<Value = Case> {
    (
        grid,
        2..=max_px,
        2..=max_px,
        3..=max_samples,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_flat_map(|(g, width, height, n, mask, quat)| {
            let rotation = if quat {
                prop::array::uniform4(-1.0f32..1.0)
                    .prop_filter("quaternion too short", |q| {
                        q.iter().map(|v| v * v).sum::<f32>() > 0.05
                    })
                    .prop_map(Rotation::Quat)
                    .boxed()
            } else {
                (0.0f32..std::f32::consts::TAU, -0.6f32..1.0)
                    .prop_map(|(a, e)| Rotation::AzEl(a, e))
                    .boxed()
            };
            let observation = if mask {
                prop::collection::vec(
                    prop_oneof![Just(0.0f32), Just(1.0f32), 0.0f32..=1.0],
                    width * height,
                )
                .boxed()
            } else {
                prop::collection::vec(prop_oneof![Just(20.0f32), 2.5f32..5.5], width * height)
                    .boxed()
            };
            (
                prop::collection::vec(voxel(), g * g * g),
                (0.9f32..1.6, 0.9f32..1.6, -0.4f32..0.4, -0.4f32..0.4),
                rotation,
                prop::array::uniform3(-0.3f32..0.3),
                (
                    2.0f32..3.0,
                    5.0f32..6.0,
                    prop::collection::vec(0.0f32..0.3, n),
                ),
                observation,
                prop_oneof![Just(0.2f32), Just(1.0f32), 0.0f32..1.0],
            )
                .prop_map(
                    move |(
                        voxels,
                        (fs, fr, du, dv),
                        rotation,
                        dt,
                        (near, far, jitter),
                        observation,
                        bw,
                    )| {
                        // Focal length about the image width, so the rays cover the cube at depth 4.
                        let fu = fs * width as f32;
                        let fv = fr * height as f32;
                        let step = (far - near) / (n - 1) as f32;
                        let depths = (0..n)
                            .map(|i| near + step * (i as f32 + jitter[i]))
                            .collect();
                        Case {
                            g,
                            voxels,
                            fu,
                            fv,
                            u0: width as f32 / 2.0 + du,
                            v0: height as f32 / 2.0 + dv,
                            width,
                            height,
                            rotation,
                            translation: [dt[0], dt[1], 4.0 + dt[2]],
                            depths,
                            mask,
                            observation,
                            background_weight: bw,
                        }
                    },
                )
        })
}

impl Case {
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::new(self.fu, self.fv, self.u0, self.v0, self.width, self.height).unwrap()
    }

    pub fn pose(&self) -> Pose {
        let rotation = match self.rotation {
            Rotation::AzEl(a, e) => Quat::from_azimuth_elevation(a, e),
            Rotation::Quat([w, x, y, z]) => Quat::new(w, x, y, z).unwrap(),
        };
        Pose {
            rotation,
            translation: Vec3::from_array(self.translation),
        }
    }

    pub fn observation(&self) -> Observation<'_> {
        if self.mask {
            Observation::Mask(&self.observation)
        } else {
            Observation::Depth(&self.observation)
        }
    }

    pub fn view(&self) -> View<'_> {
        View {
            intrinsics: self.intrinsics(),
            pose: self.pose(),
            observation: self.observation(),
        }
    }

    pub fn settings(&self) -> RaySettings<'_> {
        RaySettings::new(
            DepthSamples::new(&self.depths).unwrap(),
            20.0,
            self.background_weight,
        )
        .unwrap()
    }

    pub fn grid(&self) -> Grid<'_> {
        Grid::new(&self.voxels, self.g).unwrap()
    }

    /// The reference's view with an explicit `f64` rotation and translation.
    pub fn ref_view_with(
        &self,
        rotation: nalgebra::Matrix3<f64>,
        translation: Vector3<f64>,
    ) -> r::View {
        r::View {
            camera: rg::Camera {
                fu: self.fu as f64,
                fv: self.fv as f64,
                u0: self.u0 as f64,
                v0: self.v0 as f64,
                width: self.width,
                height: self.height,
            },
            pose: rg::Pose {
                rotation,
                translation,
            },
            kind: if self.mask {
                r::Kind::Mask
            } else {
                r::Kind::Depth
            },
            observation: self.observation.iter().map(|&v| v as f64).collect(),
        }
    }

    /// The reference rotation of this case, computed in `f64` from the same `f32` parameters.
    pub fn ref_rotation(&self) -> nalgebra::Matrix3<f64> {
        match self.rotation {
            Rotation::AzEl(a, e) => rg::matrix(&rg::azimuth_elevation(a as f64, e as f64)),
            Rotation::Quat(q) => rg::matrix(&rg::quaternion(q.map(f64::from))),
        }
    }

    pub fn ref_translation(&self) -> Vector3<f64> {
        Vector3::new(
            self.translation[0] as f64,
            self.translation[1] as f64,
            self.translation[2] as f64,
        )
    }

    pub fn ref_view(&self) -> r::View {
        self.ref_view_with(self.ref_rotation(), self.ref_translation())
    }

    pub fn ref_settings(&self) -> r::Settings {
        r::Settings {
            depths: self.depths.iter().map(|&d| d as f64).collect(),
            background_depth: 20.0,
            background_weight: self.background_weight as f64,
        }
    }

    pub fn ref_voxels(&self) -> Vec<f64> {
        self.voxels.iter().map(|&v| v as f64).collect()
    }

    /// The smallest distance, in cells, from any sample point that reads the grid to a cell
    /// face (where trilinear interpolation has a kink).
    pub fn face_margin(&self) -> f64 {
        let view = self.ref_view();
        let settings = self.ref_settings();
        let vox = self.ref_voxels();
        let grid = r::Grid {
            values: &vox,
            size: self.g,
        };
        let mut m = f64::INFINITY;
        for v in 0..self.height {
            for u in 0..self.width {
                for p in r::sample_points(&view, &settings, u, v) {
                    let g = grid.index(&p);
                    let hi = self.g as f64;
                    if g.iter().all(|&c| c > -1.5 && c < hi + 0.5) {
                        for c in g.iter() {
                            m = m.min((c - c.round()).abs());
                        }
                    }
                }
            }
        }
        m
    }
}

impl Case {
    /// How much f32 rounding of the sample positions can perturb the gradients, relatively:
    /// the largest, over rays, of `sum_j 4e-6 / x_j` over the samples with `0 < x_j < 1`. A
    /// sample position carries ~2e-6 cells of error in f32, so its occupancy (slope at most 1
    /// per cell) carries ~2e-6 absolute, which is a relative error of 2e-6 / x_j in the
    /// emptiness and in every transmittance product through it; an exact 0 (all corners
    /// exactly 1) stays exact. Near-full occupancy makes the gradient itself ill-conditioned in
    /// the positions; the gradient tests widen their relative tolerance by this amount.
    pub fn conditioning(&self) -> f64 {
        let view = self.ref_view();
        let settings = self.ref_settings();
        let vox = self.ref_voxels();
        let grid = r::Grid {
            values: &vox,
            size: self.g,
        };
        let mut worst = 0.0f64;
        for v in 0..self.height {
            for u in 0..self.width {
                let x = r::emptiness(&grid, &view, &settings, u, v);
                let k: f64 = x
                    .iter()
                    .filter(|&&x| x > 0.0 && x < 1.0)
                    .map(|x| 4e-6 / x)
                    .sum();
                worst = worst.max(k);
            }
        }
        worst
    }
}

/// `|a - b| <= rtol |b| + atol` for every element, with a message naming the worst element.
pub fn assert_close(
    what: &str,
    actual: &[f64],
    expected: &[f64],
    rtol: f64,
    atol: f64,
) -> Result<(), TestCaseError> {
    prop_assert_eq!(actual.len(), expected.len());
    let mut worst = (0usize, 0.0f64);
    for (i, (a, b)) in actual.iter().zip(expected).enumerate() {
        let excess = (a - b).abs() - (rtol * b.abs() + atol);
        if excess > worst.1 {
            worst = (i, excess);
        }
    }
    let i = worst.0;
    prop_assert!(
        worst.1 <= 0.0,
        "{}: element {} is {} but should be {} (rtol {}, atol {}); first values {:?} vs {:?}",
        what,
        i,
        actual[i],
        expected[i],
        rtol,
        atol,
        &actual[..actual.len().min(4)],
        &expected[..expected.len().min(4)]
    );
    Ok(())
}

/// The largest absolute value.
pub fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}
