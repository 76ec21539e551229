//! `mvc-infer`'s rotation conventions against `nalgebra`: azimuth/elevation to matrix,
//! quaternion to matrix and back, composition, angles, and the camera placement they imply.

use mvc_infer::geometry::{Mat3, Pose, Quat, azimuth_elevation_matrix};
use mvc_ref::geometry as rg;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 256,
        ..ProptestConfig::default()
    }
}

fn to_na(m: &Mat3) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| m.0[r][c] as f64)
}

fn quat() -> impl Strategy<Value = [f32; 4]> {
    prop::array::uniform4(-1.0f32..1.0)
        .prop_filter("too short", |q| q.iter().map(|v| v * v).sum::<f32>() > 0.01)
}

/// f32 rotation entries are within a few ulps of 1: 1e-5 absolute leaves a margin of ~10x.
const TOL: f64 = 1e-5;

proptest! {
    #![proptest_config(config())]

    /// `Quat::from_azimuth_elevation` and `azimuth_elevation_matrix` equal nalgebra's
    /// `R_y(a) R_x(pi - e)`, and the camera sits at `4 (cos e sin a, sin e, cos e cos a)`.
    #[test]
    fn azimuth_elevation_matches_nalgebra(a in 0.0f32..std::f32::consts::TAU, e in -1.5f32..1.5) {
        let expected = rg::matrix(&rg::azimuth_elevation(a as f64, e as f64));
        let from_q = to_na(&Quat::from_azimuth_elevation(a, e).to_matrix());
        let direct = to_na(&azimuth_elevation_matrix(a, e));
        prop_assert!((from_q - expected).abs().max() < TOL, "{} vs {}", from_q, expected);
        prop_assert!((direct - expected).abs().max() < TOL);
        let c = Pose::look_at(a, e, 4.0).camera_centre();
        let (a, e) = (a as f64, e as f64);
        let want = Vector3::new(e.cos() * a.sin(), e.sin(), e.cos() * a.cos()) * 4.0;
        prop_assert!((Vector3::new(c.x as f64, c.y as f64, c.z as f64) - want).norm() < 1e-4);
    }

    /// Azimuth and elevation come back from the rotation (no roll), away from the poles.
    #[test]
    fn azimuth_elevation_round_trip(a in 0.0f32..6.2, e in -1.4f32..1.4) {
        let (a2, e2) = Quat::from_azimuth_elevation(a, e).azimuth_elevation();
        let da = (a2 - a).rem_euclid(std::f32::consts::TAU);
        let da = da.min(std::f32::consts::TAU - da);
        prop_assert!(da < 1e-3 && (e2 - e).abs() < 1e-3, "({}, {}) -> ({}, {})", a, e, a2, e2);
    }

    /// Quaternion to matrix, matrix to quaternion, and the normalisation agree with nalgebra.
    #[test]
    fn quaternion_matrix_matches_nalgebra(q in quat()) {
        let ours = Quat::new(q[0], q[1], q[2], q[3]).unwrap();
        let theirs = rg::quaternion(q.map(f64::from));
        prop_assert!((to_na(&ours.to_matrix()) - rg::matrix(&theirs)).abs().max() < TOL);
        let back = Quat::from_matrix(&ours.to_matrix()).unwrap();
        let na_back = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rg::matrix(&theirs)));
        let b = back.to_array();
        let same = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64));
        prop_assert!(same.angle_to(&na_back) < 1e-3);
    }

    /// The quaternion's Jacobian in azimuth and elevation against central differences (f64
    /// differences of f32 evaluations, step 1e-3: truncation ~1e-7, rounding ~1e-4).
    #[test]
    fn quaternion_jacobian_matches_finite_differences(a in 0.0f32..6.2, e in -1.4f32..1.4) {
        let (da, de) = mvc_infer::geometry::azimuth_elevation_quaternion_jacobian(a, e);
        let h = 1e-3f32;
        let q = |a: f32, e: f32| Quat::from_azimuth_elevation(a, e).to_array();
        for i in 0..4 {
            let fa = (q(a + h, e)[i] - q(a - h, e)[i]) / (2.0 * h);
            let fe = (q(a, e + h)[i] - q(a, e - h)[i]) / (2.0 * h);
            prop_assert!((fa - da[i]).abs() < 2e-4 && (fe - de[i]).abs() < 2e-4, "{} {} {} {}", fa, da[i], fe, de[i]);
        }
    }

    /// Composition: `R(a b) = R(a) R(b)` as nalgebra composes, and geodesic angles agree.
    #[test]
    fn composition_and_angles_match_nalgebra(p in quat(), q in quat()) {
        let (a, b) = (Quat::new(p[0], p[1], p[2], p[3]).unwrap(), Quat::new(q[0], q[1], q[2], q[3]).unwrap());
        let (na, nb) = (rg::quaternion(p.map(f64::from)), rg::quaternion(q.map(f64::from)));
        prop_assert!((to_na(&(a * b).to_matrix()) - rg::matrix(&(na * nb))).abs().max() < TOL);
        let angle = a.angle_to(b) as f64;
        prop_assert!((angle - na.angle_to(&nb)).abs() < 2e-3, "{} vs {}", angle, na.angle_to(&nb));
    }

    /// `p_shape = R (p_cam - t)` and its inverse, against nalgebra's rotation of vectors.
    #[test]
    fn pose_transform_matches_nalgebra(q in quat(), p in prop::array::uniform3(-3.0f32..3.0), t in prop::array::uniform3(-1.0f32..5.0)) {
        let pose = Pose { rotation: Quat::new(q[0], q[1], q[2], q[3]).unwrap(), translation: mvc_infer::geometry::Vec3::from_array(t) };
        let ours = pose.to_shape(mvc_infer::geometry::Vec3::from_array(p));
        let r = rg::Pose { rotation: rg::matrix(&rg::quaternion(q.map(f64::from))), translation: Vector3::from(t.map(f64::from)) };
        let theirs = r.to_shape(&Vector3::from(p.map(f64::from)));
        prop_assert!((Vector3::new(ours.x as f64, ours.y as f64, ours.z as f64) - theirs).norm() < 1e-4);
        let back = pose.to_camera(ours);
        prop_assert!((back.x - p[0]).abs() < 1e-4 && (back.y - p[1]).abs() < 1e-4 && (back.z - p[2]).abs() < 1e-4);
    }
}
