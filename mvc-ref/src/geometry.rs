//! Rotations and rays in `f64` with `nalgebra`, following the conventions documented in
//! `mvc_infer::geometry` (restated here, not imported, so that the tests compare two
//! independent implementations).

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// The camera rotation of azimuth `a` and elevation `e` (radians): the rotation about y by `a`
/// after the rotation about x by `pi - e` (the camera at azimuth 0, elevation 0 looks down -z
/// with its y axis pointing down).
pub fn azimuth_elevation(a: f64, e: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), a)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI - e)
}

/// The rotation of the quaternion `[w, x, y, z]`, normalised.
pub fn quaternion(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// The rotation matrix of a unit quaternion.
pub fn matrix(q: &UnitQuaternion<f64>) -> Matrix3<f64> {
    *Rotation3::from(*q).matrix()
}

/// A pinhole camera with the pixel-centre convention: pixel `(u, v)`'s ray is
/// `((u + 0.5 - u0) / fu, (v + 0.5 - v0) / fv, 1)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Horizontal focal length, pixels.
    pub fu: f64,
    /// Vertical focal length, pixels.
    pub fv: f64,
    /// Principal point, horizontal.
    pub u0: f64,
    /// Principal point, vertical.
    pub v0: f64,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
}

impl Camera {
    /// The camera-frame point at depth `d` on the ray of pixel `(u, v)`.
    pub fn point(&self, u: usize, v: usize, d: f64) -> Vector3<f64> {
        Vector3::new(
            (u as f64 + 0.5 - self.u0) / self.fu * d,
            (v as f64 + 0.5 - self.v0) / self.fv * d,
            d,
        )
    }
}

/// A pose: `p_shape = R (p_cam - t)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// The rotation `R`.
    pub rotation: Matrix3<f64>,
    /// The translation `t`.
    pub translation: Vector3<f64>,
}

impl Pose {
    /// The shape-frame point of a camera-frame point.
    pub fn to_shape(&self, p_cam: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (p_cam - self.translation)
    }
}
