//! Geometry conventions: vectors, rotations, the camera and the pose. Every other part of the
//! project (the consistency loss, the renderer, the trainer, the evaluation, the reference) takes
//! its conventions from this module.
//!
//! # Frames
//!
//! ```text
//!   shape (canonical) frame                     camera frame
//!
//!          y  up                                   z  forward (optical axis)
//!          |                                      /
//!          |                                     +-------- x  right
//!          +-------- x                           |
//!         /                                      |
//!        z   <- the camera at azimuth 0,          y  down
//!               elevation 0 sits on +z,
//!               looking toward -z
//! ```
//!
//! - **Shape frame**: the object lives in the cube [-1, 1]^3, y up. Its voxel grid is described
//!   in [`crate::grid`].
//! - **Camera frame**: pinhole camera, x right, y down, z forward (OpenCV convention).
//! - **Pose** `(R, t)`: a camera-frame point `p_cam` is the shape-frame point
//!   `p_shape = R (p_cam - t)`. So `t` is the shape-frame origin seen from the camera, and the
//!   columns of `R` are the camera's right, down and forward axes written in the shape frame.
//!   The camera centre is at `-R t` in the shape frame. The default translation is
//!   `t = (0, 0, 4)`: the object 4 units in front of the camera ([`DEFAULT_DISTANCE`]).
//! - **Azimuth and elevation** (radians) place the camera on a sphere around the object:
//!   centre `= r (cos e sin a, sin e, cos e cos a)`, looking at the origin with no roll (the
//!   shape frame's y axis projects upward in the image). Azimuth turns from +z toward +x;
//!   positive elevation puts the camera above the object, looking down. In matrices,
//!   `R(a, e) = R_y(a) R_x(pi - e)`; as a quaternion, `q = q_y(a) q_x(pi - e)`.
//! - **Pixels**: pixel `(u, v)` (column `u`, row `v`, both from 0 at the top left) covers
//!   `[u, u + 1) x [v, v + 1)` and is sampled at its centre `(u + 0.5, v + 0.5)`. Its ray
//!   direction in the camera frame is `((u + 0.5 - u0) / fu, (v + 0.5 - v0) / fv, 1)`, so the
//!   point at depth `d` is `l = d * direction` (depth is the camera-frame z, not the distance).
//! - **Quaternions** are `(w, x, y, z)` with `w` the scalar part, Hamilton product, and
//!   `R(q1 q2) = R(q1) R(q2)`; `q` and `-q` are the same rotation.

use core::ops::{Add, AddAssign, Mul, Neg, Sub};

use crate::error::{Error, Input};

/// The camera's distance to the shape-frame origin in the default pose (grid units).
pub const DEFAULT_DISTANCE: f32 = 4.0;
/// The default range of camera elevations, in degrees, of the data and the pose prior.
pub const ELEVATION_RANGE_DEG: (f32, f32) = (-20.0, 40.0);

/// A 3-vector of `f32`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3 {
    /// First component.
    pub x: f32,
    /// Second component.
    pub y: f32,
    /// Third component.
    pub z: f32,
}

impl Vec3 {
    /// The zero vector.
    pub const ZERO: Vec3 = Vec3::new(0.0, 0.0, 0.0);

    /// A vector from its components.
    pub const fn new(x: f32, y: f32, z: f32) -> Vec3 {
        Vec3 { x, y, z }
    }

    /// The components as an array.
    pub const fn to_array(self) -> [f32; 3] {
        [self.x, self.y, self.z]
    }

    /// A vector from an array.
    pub const fn from_array(a: [f32; 3]) -> Vec3 {
        Vec3::new(a[0], a[1], a[2])
    }

    /// Dot product.
    pub fn dot(self, o: Vec3) -> f32 {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// Cross product.
    pub fn cross(self, o: Vec3) -> Vec3 {
        Vec3::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    /// Euclidean length.
    pub fn norm(self) -> f32 {
        crate::math::sqrtf(self.dot(self))
    }

    /// Whether every component is finite.
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }
}

impl Add for Vec3 {
    type Output = Vec3;
    fn add(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl AddAssign for Vec3 {
    fn add_assign(&mut self, o: Vec3) {
        *self = *self + o;
    }
}

impl Sub for Vec3 {
    type Output = Vec3;
    fn sub(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl Neg for Vec3 {
    type Output = Vec3;
    fn neg(self) -> Vec3 {
        Vec3::new(-self.x, -self.y, -self.z)
    }
}

impl Mul<f32> for Vec3 {
    type Output = Vec3;
    fn mul(self, s: f32) -> Vec3 {
        Vec3::new(self.x * s, self.y * s, self.z * s)
    }
}

/// A 3x3 matrix of `f32`, stored by rows: `self.0[row][col]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Mat3(pub [[f32; 3]; 3]);

impl Mat3 {
    /// The identity.
    pub const IDENTITY: Mat3 = Mat3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    /// The zero matrix.
    pub const ZERO: Mat3 = Mat3([[0.0; 3]; 3]);

    /// A matrix whose columns are `c0`, `c1`, `c2`.
    pub fn from_cols(c0: Vec3, c1: Vec3, c2: Vec3) -> Mat3 {
        Mat3([[c0.x, c1.x, c2.x], [c0.y, c1.y, c2.y], [c0.z, c1.z, c2.z]])
    }

    /// Column `j` (0, 1 or 2; larger values are taken modulo 3).
    pub fn col(&self, j: usize) -> Vec3 {
        let j = j % 3;
        Vec3::new(self.0[0][j], self.0[1][j], self.0[2][j])
    }

    /// The outer product `a b^T`.
    pub fn outer(a: Vec3, b: Vec3) -> Mat3 {
        let (a, b) = (a.to_array(), b.to_array());
        let mut m = [[0.0; 3]; 3];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = a[r] * b[c];
            }
        }
        Mat3(m)
    }

    /// The transpose.
    pub fn transpose(&self) -> Mat3 {
        let m = &self.0;
        Mat3([
            [m[0][0], m[1][0], m[2][0]],
            [m[0][1], m[1][1], m[2][1]],
            [m[0][2], m[1][2], m[2][2]],
        ])
    }

    /// The product `self * v`.
    pub fn mul_vec(&self, v: Vec3) -> Vec3 {
        let m = &self.0;
        Vec3::new(
            m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z,
            m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z,
            m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z,
        )
    }

    /// The product `self * o`.
    pub fn mul_mat(&self, o: &Mat3) -> Mat3 {
        let mut m = [[0.0; 3]; 3];
        for (r, row) in m.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.0[r][k] * o.0[k][c]).sum();
            }
        }
        Mat3(m)
    }

    /// The sum `self + o`.
    pub fn add(&self, o: &Mat3) -> Mat3 {
        let mut m = self.0;
        for (row, orow) in m.iter_mut().zip(o.0.iter()) {
            for (v, ov) in row.iter_mut().zip(orow.iter()) {
                *v += ov;
            }
        }
        Mat3(m)
    }

    /// `self * s`.
    pub fn scale(&self, s: f32) -> Mat3 {
        let mut m = self.0;
        m.iter_mut().flatten().for_each(|v| *v *= s);
        Mat3(m)
    }

    /// The Frobenius inner product `sum_ij self_ij o_ij`: the chain rule's contraction of a
    /// matrix gradient with a matrix derivative.
    pub fn inner(&self, o: &Mat3) -> f32 {
        self.0
            .iter()
            .flatten()
            .zip(o.0.iter().flatten())
            .map(|(a, b)| a * b)
            .sum()
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().flatten().all(|v| v.is_finite())
    }
}

/// A unit quaternion `(w, x, y, z)`, `w` the scalar part: a rotation.
///
/// Constructors normalise, so a `Quat` always has unit length (to `f32` rounding).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat {
    w: f32,
    x: f32,
    y: f32,
    z: f32,
}

impl Quat {
    /// The identity rotation.
    pub const IDENTITY: Quat = Quat {
        w: 1.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };

    /// The rotation of the quaternion `(w, x, y, z) / |(w, x, y, z)|`.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a NaN or infinite component, [`Error::ZeroQuaternion`] for a
    /// zero quaternion.
    pub fn new(w: f32, x: f32, y: f32, z: f32) -> Result<Quat, Error> {
        let q = [w, x, y, z];
        if !q.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite {
                input: Input::Rotation,
            });
        }
        // Scale first so that huge or tiny components neither overflow nor underflow.
        let m = q.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        if m == 0.0 {
            return Err(Error::ZeroQuaternion);
        }
        let [w, x, y, z] = q.map(|v| v / m);
        let n = crate::math::sqrtf(w * w + x * x + y * y + z * z);
        Ok(Quat {
            w: w / n,
            x: x / n,
            y: y / n,
            z: z / n,
        })
    }

    /// The components `[w, x, y, z]`.
    pub fn to_array(self) -> [f32; 4] {
        [self.w, self.x, self.y, self.z]
    }

    /// The rotation by `angle` radians about a unit `axis` (not checked).
    pub fn from_axis_angle(axis: Vec3, angle: f32) -> Quat {
        let (s, c) = libm::sincosf(angle * 0.5);
        Quat {
            w: c,
            x: axis.x * s,
            y: axis.y * s,
            z: axis.z * s,
        }
    }

    /// The camera rotation looking at the origin from azimuth `azimuth` and elevation
    /// `elevation` (radians): `q_y(azimuth) q_x(pi - elevation)` (see the module docs).
    pub fn from_azimuth_elevation(azimuth: f32, elevation: f32) -> Quat {
        let (sa, ca) = libm::sincosf(azimuth * 0.5);
        let (se, ce) = libm::sincosf(elevation * 0.5);
        Quat {
            w: ca * se,
            x: ca * ce,
            y: sa * se,
            z: -sa * ce,
        }
    }

    /// The rotation of a rotation matrix (Shepperd's method; the matrix is assumed orthonormal).
    ///
    /// # Errors
    /// [`Error::NonFinite`] if the matrix holds a NaN or an infinity.
    pub fn from_matrix(r: &Mat3) -> Result<Quat, Error> {
        if !r.is_finite() {
            return Err(Error::NonFinite {
                input: Input::Rotation,
            });
        }
        let m = &r.0;
        let trace = m[0][0] + m[1][1] + m[2][2];
        // Pick the largest of 4w^2, 4x^2, 4y^2, 4z^2 to divide by.
        let q = if trace >= m[0][0].max(m[1][1]).max(m[2][2]) {
            let s = crate::math::sqrtf((1.0 + trace).max(0.0)) * 2.0;
            [
                0.25 * s,
                (m[2][1] - m[1][2]) / s,
                (m[0][2] - m[2][0]) / s,
                (m[1][0] - m[0][1]) / s,
            ]
        } else if m[0][0] >= m[1][1] && m[0][0] >= m[2][2] {
            let s = crate::math::sqrtf((1.0 + m[0][0] - m[1][1] - m[2][2]).max(0.0)) * 2.0;
            [
                (m[2][1] - m[1][2]) / s,
                0.25 * s,
                (m[0][1] + m[1][0]) / s,
                (m[0][2] + m[2][0]) / s,
            ]
        } else if m[1][1] >= m[2][2] {
            let s = crate::math::sqrtf((1.0 + m[1][1] - m[0][0] - m[2][2]).max(0.0)) * 2.0;
            [
                (m[0][2] - m[2][0]) / s,
                (m[0][1] + m[1][0]) / s,
                0.25 * s,
                (m[1][2] + m[2][1]) / s,
            ]
        } else {
            let s = crate::math::sqrtf((1.0 + m[2][2] - m[0][0] - m[1][1]).max(0.0)) * 2.0;
            [
                (m[1][0] - m[0][1]) / s,
                (m[0][2] + m[2][0]) / s,
                (m[1][2] + m[2][1]) / s,
                0.25 * s,
            ]
        };
        Quat::new(q[0], q[1], q[2], q[3])
    }

    /// The inverse rotation.
    pub fn conjugate(self) -> Quat {
        Quat {
            w: self.w,
            x: -self.x,
            y: -self.y,
            z: -self.z,
        }
    }

    /// The rotation matrix.
    pub fn to_matrix(self) -> Mat3 {
        quat_matrix([self.w, self.x, self.y, self.z])
    }

    /// The azimuth and elevation (radians) of a camera with this rotation, read from its
    /// forward axis (the roll is ignored): azimuth in `[0, 2 pi)`, elevation in
    /// `[-pi/2, pi/2]`. The inverse of [`Quat::from_azimuth_elevation`] for rotations without roll.
    pub fn azimuth_elevation(self) -> (f32, f32) {
        let f = self.to_matrix().col(2);
        let elevation = libm::asinf((-f.y).clamp(-1.0, 1.0));
        let mut azimuth = libm::atan2f(-f.x, -f.z);
        if azimuth < 0.0 {
            azimuth += core::f32::consts::TAU;
        }
        if azimuth >= core::f32::consts::TAU {
            azimuth = 0.0;
        }
        (azimuth, elevation)
    }

    /// The geodesic angle (radians, in `[0, pi]`) between two rotations.
    pub fn angle_to(self, o: Quat) -> f32 {
        let d = (self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z).abs();
        2.0 * libm::acosf(d.min(1.0))
    }
}

/// The Hamilton product `a * b`: the rotation `b` followed by `a`, `R(a b) = R(a) R(b)`.
impl Mul for Quat {
    type Output = Quat;
    fn mul(self, o: Quat) -> Quat {
        let (a, b) = (self, o);
        Quat {
            w: a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
            x: a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
            y: a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
            z: a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
        }
    }
}

/// The rotation matrix of the unit quaternion `q = [w, x, y, z]` (the polynomial formula).
fn quat_matrix(q: [f32; 4]) -> Mat3 {
    let [w, x, y, z] = q;
    Mat3([
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ])
}

/// The gradient of a loss with respect to the four components of a quaternion `q` (not
/// necessarily of unit length), given the gradient `d_rotation` with respect to the rotation
/// matrix `R(q / |q|)`. The result is orthogonal to `q`: scaling `q` does not change the
/// rotation.
///
/// # Errors
/// As [`Quat::new`] for `q`.
pub fn quaternion_gradient(q: [f32; 4], d_rotation: &Mat3) -> Result<[f32; 4], Error> {
    let u = Quat::new(q[0], q[1], q[2], q[3])?.to_array();
    let norm = crate::math::sqrtf(q.iter().map(|v| v * v).sum::<f32>());
    let g = &d_rotation.0;
    let [w, x, y, z] = u;
    // d R_ij / d u_k of the polynomial formula, contracted with g.
    let dw =
        2.0 * (-z * g[0][1] + y * g[0][2] + z * g[1][0] - x * g[1][2] - y * g[2][0] + x * g[2][1]);
    let dx = 2.0
        * (y * g[0][1] + z * g[0][2] + y * g[1][0] - 2.0 * x * g[1][1] - w * g[1][2]
            + z * g[2][0]
            + w * g[2][1]
            - 2.0 * x * g[2][2]);
    let dy = 2.0
        * (-2.0 * y * g[0][0] + x * g[0][1] + w * g[0][2] + x * g[1][0] + z * g[1][2]
            - w * g[2][0]
            + z * g[2][1]
            - 2.0 * y * g[2][2]);
    let dz = 2.0
        * (-2.0 * z * g[0][0] - w * g[0][1] + x * g[0][2] + w * g[1][0] - 2.0 * z * g[1][1]
            + y * g[1][2]
            + x * g[2][0]
            + y * g[2][1]);
    let du = [dw, dx, dy, dz];
    // Through the normalisation u = q / |q|: dL/dq = (I - u u^T) dL/du / |q|.
    let along: f32 = du.iter().zip(u.iter()).map(|(a, b)| a * b).sum();
    Ok([0, 1, 2, 3].map(|k| (du[k] - along * u[k]) / norm))
}

/// The camera rotation matrix `R_y(azimuth) R_x(pi - elevation)` (radians), written out.
pub fn azimuth_elevation_matrix(azimuth: f32, elevation: f32) -> Mat3 {
    let (sa, ca) = libm::sincosf(azimuth);
    let (se, ce) = libm::sincosf(elevation);
    Mat3([
        [ca, sa * se, -sa * ce],
        [0.0, -ce, -se],
        [-sa, ca * se, -ca * ce],
    ])
}

/// The gradient `(dL/d azimuth, dL/d elevation)` given the gradient `d_rotation` of a loss with
/// respect to the rotation matrix [`azimuth_elevation_matrix`]`(azimuth, elevation)`.
pub fn azimuth_elevation_gradient(azimuth: f32, elevation: f32, d_rotation: &Mat3) -> (f32, f32) {
    let (sa, ca) = libm::sincosf(azimuth);
    let (se, ce) = libm::sincosf(elevation);
    let d_az = Mat3([
        [-sa, ca * se, -ca * ce],
        [0.0, 0.0, 0.0],
        [-ca, -sa * se, sa * ce],
    ]);
    let d_el = Mat3([
        [0.0, sa * ce, sa * se],
        [0.0, se, -ce],
        [0.0, ca * ce, ca * se],
    ]);
    (d_rotation.inner(&d_az), d_rotation.inner(&d_el))
}

/// The derivatives of [`Quat::from_azimuth_elevation`]'s components `[w, x, y, z]` with
/// respect to the azimuth and to the elevation (radians): `(dq/da, dq/de)`. With them a
/// gradient on the quaternion (e.g. from a pose prior that looks at quaternions) chains into
/// azimuth and elevation.
pub fn azimuth_elevation_quaternion_jacobian(azimuth: f32, elevation: f32) -> ([f32; 4], [f32; 4]) {
    let (sa, ca) = libm::sincosf(azimuth * 0.5);
    let (se, ce) = libm::sincosf(elevation * 0.5);
    (
        [
            -0.5 * sa * se,
            -0.5 * sa * ce,
            0.5 * ca * se,
            -0.5 * ca * ce,
        ],
        [0.5 * ca * ce, -0.5 * ca * se, 0.5 * sa * ce, 0.5 * sa * se],
    )
}

/// Pinhole camera intrinsics for an image of `width` x `height` pixels (see the module docs for
/// the pixel convention). With the `serde` feature it (de)serialises as a map of these six
/// fields (`{"fu": 40.0, "fv": 40.0, "u0": 16.0, "v0": 16.0, "width": 32, "height": 32}`);
/// a deserialised value is unchecked until [`Intrinsics::validate`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Intrinsics {
    /// Horizontal focal length, pixels.
    pub fu: f32,
    /// Vertical focal length, pixels.
    pub fv: f32,
    /// Principal point, horizontal, pixels from the left edge.
    pub u0: f32,
    /// Principal point, vertical, pixels from the top edge.
    pub v0: f32,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
}

impl Intrinsics {
    /// The default camera of the observations (depth and mask images, 32 x 32): focal length
    /// 40 pixels, principal point at the image centre; a field of view of 43.6 degrees, in which
    /// an object of radius 1 at distance 4 fills at most 65% of the frame, leaving room for the
    /// random translations of the unknown-translation setting. The RGB images use the same
    /// camera at twice the resolution ([`Intrinsics::scaled`] by 2).
    pub const DEFAULT: Intrinsics = Intrinsics {
        fu: 40.0,
        fv: 40.0,
        u0: 16.0,
        v0: 16.0,
        width: 32,
        height: 32,
    };

    /// Intrinsics from their parts, validated.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite value, [`Error::DegenerateIntrinsics`] for a zero
    /// focal length or an empty image.
    pub fn new(
        fu: f32,
        fv: f32,
        u0: f32,
        v0: f32,
        width: usize,
        height: usize,
    ) -> Result<Intrinsics, Error> {
        let k = Intrinsics {
            fu,
            fv,
            u0,
            v0,
            width,
            height,
        };
        k.validate()?;
        Ok(k)
    }

    /// Checks the intrinsics (fields are public, so a value may have been built by hand).
    ///
    /// # Errors
    /// As [`Intrinsics::new`].
    pub fn validate(&self) -> Result<(), Error> {
        if ![self.fu, self.fv, self.u0, self.v0]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(Error::NonFinite {
                input: Input::Intrinsics,
            });
        }
        // Reject focal lengths so small that 1/f overflows, as well as zero.
        if self.fu.abs() < 1e-30 || self.fv.abs() < 1e-30 || self.width == 0 || self.height == 0 {
            return Err(Error::DegenerateIntrinsics);
        }
        Ok(())
    }

    /// The number of pixels.
    pub fn pixels(&self) -> usize {
        self.width.saturating_mul(self.height)
    }

    /// The same camera for an image `factor` times larger (or smaller) in each direction:
    /// focal lengths and principal point scale with the image (pixel centres keep their
    /// meaning). Sizes are rounded to the nearest integer.
    pub fn scaled(&self, factor: f32) -> Intrinsics {
        Intrinsics {
            fu: self.fu * factor,
            fv: self.fv * factor,
            u0: self.u0 * factor,
            v0: self.v0 * factor,
            width: libm::roundf(self.width as f32 * factor) as usize,
            height: libm::roundf(self.height as f32 * factor) as usize,
        }
    }

    /// The camera-frame direction of the ray through the centre of pixel `(u, v)`, with unit
    /// z component: the point at depth `d` is `d * ray(u, v)`.
    pub fn ray(&self, u: usize, v: usize) -> Vec3 {
        Vec3::new(
            (u as f32 + 0.5 - self.u0) / self.fu,
            (v as f32 + 0.5 - self.v0) / self.fv,
            1.0,
        )
    }

    /// The pixel coordinates (continuous, pixel centres at `k + 0.5`) at which a camera-frame
    /// point projects, or `None` behind the camera (`z <= 0`).
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        (p.z > 0.0).then(|| (self.fu * p.x / p.z + self.u0, self.fv * p.y / p.z + self.v0))
    }
}

/// A camera pose: `p_shape = R (p_cam - t)` (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// The rotation `R`.
    pub rotation: Quat,
    /// The translation `t`: the shape-frame origin in camera coordinates.
    pub translation: Vec3,
}

impl Pose {
    /// The camera at azimuth and elevation (radians) at `distance` from the origin, looking at it.
    pub fn look_at(azimuth: f32, elevation: f32, distance: f32) -> Pose {
        Pose {
            rotation: Quat::from_azimuth_elevation(azimuth, elevation),
            translation: Vec3::new(0.0, 0.0, distance),
        }
    }

    /// Checks that the translation is finite (a [`Quat`] is valid by construction).
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a non-finite translation.
    pub fn validate(&self) -> Result<(), Error> {
        if self.translation.is_finite() {
            Ok(())
        } else {
            Err(Error::NonFinite {
                input: Input::Translation,
            })
        }
    }

    /// The shape-frame point of camera-frame point `p_cam`.
    pub fn to_shape(&self, p_cam: Vec3) -> Vec3 {
        self.rotation.to_matrix().mul_vec(p_cam - self.translation)
    }

    /// The camera-frame point of shape-frame point `p_shape`: `R^T p_shape + t`.
    pub fn to_camera(&self, p_shape: Vec3) -> Vec3 {
        self.rotation.to_matrix().transpose().mul_vec(p_shape) + self.translation
    }

    /// The camera centre in the shape frame, `-R t`.
    pub fn camera_centre(&self) -> Vec3 {
        -self.rotation.to_matrix().mul_vec(self.translation)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    fn mat_close(a: &Mat3, b: &Mat3, tol: f32) -> bool {
        a.0.iter()
            .flatten()
            .zip(b.0.iter().flatten())
            .all(|(x, y)| close(*x, *y, tol))
    }

    #[test]
    fn default_pose_looks_down_minus_z() {
        let pose = Pose::look_at(0.0, 0.0, 4.0);
        let c = pose.camera_centre();
        assert!(close(c.x, 0.0, 1e-6) && close(c.y, 0.0, 1e-6) && close(c.z, 4.0, 1e-6));
        // The origin is straight ahead at depth 4.
        let o = pose.to_camera(Vec3::ZERO);
        assert!(close(o.z, 4.0, 1e-6) && close(o.x, 0.0, 1e-6));
        // Shape-frame up (+y) appears upward in the image (negative camera y).
        let up = pose.to_camera(Vec3::new(0.0, 1.0, 0.0)) - o;
        assert!(up.y < -0.99);
        // Shape-frame +x appears to the right.
        let right = pose.to_camera(Vec3::new(1.0, 0.0, 0.0)) - o;
        assert!(right.x > 0.99);
    }

    #[test]
    fn camera_position_from_azimuth_elevation() {
        let (a, e) = (0.7f32, 0.3f32);
        let c = Pose::look_at(a, e, 4.0).camera_centre();
        let expected = Vec3::new(e.cos() * a.sin(), e.sin(), e.cos() * a.cos()) * 4.0;
        assert!((c - expected).norm() < 1e-5, "{c:?} vs {expected:?}");
    }

    #[test]
    fn quaternion_and_matrix_forms_agree() {
        for &(a, e) in &[(0.0, 0.0), (1.0, 0.5), (4.0, -0.3), (6.0, 0.69)] {
            let q = Quat::from_azimuth_elevation(a, e).to_matrix();
            assert!(mat_close(&q, &azimuth_elevation_matrix(a, e), 1e-6));
            let back = Quat::from_azimuth_elevation(a, e).azimuth_elevation();
            assert!(close(back.0, a, 1e-5) && close(back.1, e, 1e-5), "{back:?}");
            let qm = Quat::from_matrix(&q).unwrap();
            assert!(qm.angle_to(Quat::from_azimuth_elevation(a, e)) < 1e-3);
        }
    }

    #[test]
    fn composition_matches_matrix_product() {
        let a = Quat::new(0.3, -0.2, 0.9, 0.1).unwrap();
        let b = Quat::from_azimuth_elevation(2.0, 0.4);
        let ab = (a * b).to_matrix();
        assert!(mat_close(&ab, &a.to_matrix().mul_mat(&b.to_matrix()), 1e-6));
        assert!(mat_close(
            &(a * a.conjugate()).to_matrix(),
            &Mat3::IDENTITY,
            1e-6
        ));
    }

    #[test]
    fn bad_quaternions_are_errors() {
        assert_eq!(Quat::new(0.0, 0.0, 0.0, 0.0), Err(Error::ZeroQuaternion));
        assert!(matches!(
            Quat::new(f32::NAN, 0.0, 0.0, 1.0),
            Err(Error::NonFinite { .. })
        ));
        // Huge and tiny components still normalise.
        assert!(Quat::new(f32::MAX, f32::MAX, 0.0, 0.0).is_ok());
        assert!(Quat::new(1e-40, 0.0, 0.0, 0.0).is_ok());
    }

    #[test]
    fn degenerate_intrinsics_are_errors() {
        assert_eq!(
            Intrinsics::new(0.0, 1.0, 0.0, 0.0, 4, 4),
            Err(Error::DegenerateIntrinsics)
        );
        assert_eq!(
            Intrinsics::new(1.0, 1.0, 0.0, 0.0, 0, 4),
            Err(Error::DegenerateIntrinsics)
        );
        assert!(Intrinsics::new(1.0, f32::INFINITY, 0.0, 0.0, 4, 4).is_err());
    }

    #[test]
    fn projection_inverts_the_ray() {
        let k = Intrinsics::DEFAULT;
        let (u, v) = (5, 27);
        let p = k.ray(u, v) * 3.5;
        let (pu, pv) = k.project(p).unwrap();
        assert!(close(pu, 5.5, 1e-4) && close(pv, 27.5, 1e-4));
        let big = k.scaled(2.0);
        assert_eq!((big.width, big.height), (64, 64));
        let (bu, bv) = big.project(p).unwrap();
        assert!(close(bu, 11.0, 1e-4) && close(bv, 55.0, 1e-4));
    }
}
