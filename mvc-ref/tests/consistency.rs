//! `mvc-infer`'s consistency loss and its analytic gradients against the `f64` reference.
//!
//! Every property runs at least 256 random scenes (small grids, images and sample counts, so
//! that finite differences over every voxel stay cheap).

mod common;

use common::{Case, Rotation, assert_close, case, max_abs};
use mvc_infer::consistency;
use mvc_infer::geometry::{Pose, Quat, Vec3};
use mvc_ref::consistency::{self as r, Formula};
use mvc_ref::geometry as rg;
use nalgebra::Vector3;
use proptest::prelude::*;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 256,
        max_global_rejects: 4096,
        ..ProptestConfig::default()
    }
}

/// The reference loss of a case with its rotation and translation replaced.
fn ref_loss_at(c: &Case, rotation: nalgebra::Matrix3<f64>, translation: Vector3<f64>) -> f64 {
    let vox = c.ref_voxels();
    let grid = r::Grid {
        values: &vox,
        size: c.g,
    };
    r::loss(
        &grid,
        &c.ref_view_with(rotation, translation),
        &c.ref_settings(),
    )
}

/// Central difference of `f` at `x` along each coordinate, step `h`.
fn central<const N: usize>(x: [f64; N], h: f64, f: impl Fn([f64; N]) -> f64) -> [f64; N] {
    std::array::from_fn(|k| {
        let (mut a, mut b) = (x, x);
        a[k] += h;
        b[k] -= h;
        (f(a) - f(b)) / (2.0 * h)
    })
}

/// Pose finite-difference step and the kink margin that goes with it. A perturbation of `H`
/// moves a sample by at most about `H * |l - t| * (G - 1) / 2 < 16 * 3.5 * H` cells (depths up to
/// 6, translations near 4, G <= 8), i.e. below `6e-5` cells; a case is kept only if every sample
/// that reads the grid is at least `MARGIN = 1e-4` cells from a cell face, so no sample crosses
/// a face (where the trilinear slope jumps) within the difference stencil, and the central
/// difference sees one smooth polynomial piece. Rejecting cases (rather than comparing one-sided
/// differences) keeps the check two-sided and exact up to O(H^2); about a quarter of the
/// random scenes are rejected.
const H: f64 = 1e-6;
const MARGIN: f64 = 1e-4;

proptest! {
    #![proptest_config(config())]

    /// The f32 loss agrees with the f64 reference to 1e-4 relative (f32 rounding of ~10^3
    /// products and sums; measured worst cases are near 1e-6).
    #[test]
    fn loss_matches_reference(c in case(2..=9, 7, 32)) {
        let fast = consistency::loss(&c.grid(), &c.view(), &c.settings()).unwrap() as f64;
        let reference = ref_loss_at(&c, c.ref_rotation(), c.ref_translation());
        prop_assert!((fast - reference).abs() <= 1e-4 * reference.abs() + 1e-7,
            "loss {} vs reference {}", fast, reference);
    }

    /// The voxel gradient agrees with central differences of the reference, every voxel. The
    /// loss is a polynomial in each voxel value, so the difference (step 1e-5, f64) is exact to
    /// ~1e-10. Tolerance: 1e-3 relative (plus the scene's conditioning) plus 1e-4 of the largest
    /// component. An f32 sample point carries ~2e-6 cells of absolute error (see the events
    /// test), hence so does each trilinear weight: a voxel reached only through tiny weights can
    /// be off by a large fraction of its own small value, but by far less than 1e-4 of the
    /// largest component; a wrong formula is off by the order of the largest component itself.
    #[test]
    fn voxel_gradient_matches_finite_differences(c in case(2..=5, 5, 16)) {
        let mut grad = vec![0.0f32; c.voxels.len()];
        consistency::loss_and_gradient(&c.grid(), &c.view(), &c.settings(), &mut grad).unwrap();
        let view = c.ref_view();
        let settings = c.ref_settings();
        let base = c.ref_voxels();
        let fd: Vec<f64> = (0..base.len())
            .map(|i| {
                let h = 1e-5;
                let (mut a, mut b) = (base.clone(), base.clone());
                a[i] += h;
                b[i] -= h;
                let la = r::loss(&r::Grid { values: &a, size: c.g }, &view, &settings);
                let lb = r::loss(&r::Grid { values: &b, size: c.g }, &view, &settings);
                (la - lb) / (2.0 * h)
            })
            .collect();
        let fast: Vec<f64> = grad.iter().map(|&g| g as f64).collect();
        let kappa = c.conditioning();
        prop_assume!(kappa < 0.05);
        assert_close("dL/dvoxel", &fast, &fd, 1e-3 + kappa, 1e-4 * max_abs(&fd) + 1e-9)?;
    }

    /// The fast voxel gradient also agrees with the reference's exact formula expanded term by
    /// term (same tolerance as above, larger scenes than the finite-difference check affords).
    #[test]
    fn voxel_gradient_matches_textbook_formula(c in case(4..=10, 7, 40)) {
        let mut grad = vec![0.0f32; c.voxels.len()];
        consistency::loss_and_gradient(&c.grid(), &c.view(), &c.settings(), &mut grad).unwrap();
        let vox = c.ref_voxels();
        let exact = r::voxel_gradient(&r::Grid { values: &vox, size: c.g }, &c.ref_view(), &c.ref_settings(), Formula::Exact);
        let fast: Vec<f64> = grad.iter().map(|&g| g as f64).collect();
        let kappa = c.conditioning();
        prop_assume!(kappa < 0.05);
        assert_close("dL/dvoxel", &fast, &exact, 1e-3 + kappa, 1e-4 * max_abs(&exact) + 1e-9)?;
    }

    /// dL/dt against central differences of the reference (see `H` and `MARGIN` for the kinks).
    /// Tolerance: 2e-3 relative plus 2e-4 of the vector's norm (f32 sums over every sample).
    #[test]
    fn translation_gradient_matches_finite_differences(c in case(2..=8, 6, 24)) {
        prop_assume!(c.face_margin() > MARGIN);
        let mut grad = vec![0.0f32; c.voxels.len()];
        let (_, d) = consistency::loss_and_gradient(&c.grid(), &c.view(), &c.settings(), &mut grad).unwrap();
        let rot = c.ref_rotation();
        let t = c.ref_translation();
        let fd = central([t.x, t.y, t.z], H, |t| ref_loss_at(&c, rot, Vector3::from(t)));
        let fast = d.translation.to_array().map(f64::from);
        let norm = fd.iter().map(|v| v * v).sum::<f64>().sqrt();
        let kappa = c.conditioning();
        prop_assume!(kappa < 0.05);
        assert_close("dL/dt", &fast, &fd, 2e-3 + kappa, (2e-4 + kappa) * norm + 1e-8)?;
    }

    /// dL/dq for the four quaternion components (the reference normalises the perturbed
    /// quaternion, as the gradient's definition does), and dL/d(azimuth, elevation) for
    /// azimuth/elevation scenes, against central differences; tolerances as for the translation.
    #[test]
    fn rotation_gradient_matches_finite_differences(c in case(2..=8, 6, 24)) {
        prop_assume!(c.face_margin() > MARGIN);
        let mut grad = vec![0.0f32; c.voxels.len()];
        let (_, d) = consistency::loss_and_gradient(&c.grid(), &c.view(), &c.settings(), &mut grad).unwrap();
        let t = c.ref_translation();
        let (fast, fd): (Vec<f64>, Vec<f64>) = match c.rotation {
            Rotation::Quat(q) => {
                let fast = d.quaternion(q).unwrap().map(f64::from);
                let fd = central(q.map(f64::from), H, |q| ref_loss_at(&c, rg::matrix(&rg::quaternion(q)), t));
                (fast.to_vec(), fd.to_vec())
            }
            Rotation::AzEl(a, e) => {
                let (da, de) = d.azimuth_elevation(a, e);
                let fd = central([a as f64, e as f64], H, |x| ref_loss_at(&c, rg::matrix(&rg::azimuth_elevation(x[0], x[1])), t));
                (vec![da as f64, de as f64], fd.to_vec())
            }
        };
        let norm = fd.iter().map(|v| v * v).sum::<f64>().sqrt();
        let kappa = c.conditioning();
        prop_assume!(kappa < 0.05);
        assert_close("dL/drotation", &fast, &fd, 2e-3 + kappa, (2e-4 + kappa) * norm + 1e-8)?;
    }

    /// Event probabilities and expected images against the reference's explicit products.
    /// Tolerance: a sample point is `origin + d * dir`, two vectors of length ~4 that cancel, so
    /// in f32 it carries ~5e-7 units (~2e-6 cells) of absolute error, and an occupancy (slope
    /// at most 1 per cell for values in [0, 1]) the same; hence 1e-5 absolute on each `q_i`.
    #[test]
    fn events_and_expected_images_match_reference(c in case(2..=8, 5, 24)) {
        let (grid, k, pose, settings) = (c.grid(), c.intrinsics(), c.pose(), c.settings());
        let vox = c.ref_voxels();
        let rgrid = r::Grid { values: &vox, size: c.g };
        let (view, rset) = (c.ref_view(), c.ref_settings());
        let mut depth = vec![0.0f32; k.pixels()];
        let mut mask = vec![0.0f32; k.pixels()];
        consistency::expected_images(&grid, &k, &pose, &settings, &mut depth, &mut mask).unwrap();
        let mut q = vec![0.0f32; c.depths.len() + 1];
        for v in 0..c.height {
            for u in 0..c.width {
                consistency::event_probabilities(&grid, &k, &pose, &settings, (u, v), &mut q).unwrap();
                let rq = r::event_probabilities(&r::emptiness(&rgrid, &view, &rset, u, v));
                let fast: Vec<f64> = q.iter().map(|&x| x as f64).collect();
                assert_close("q", &fast, &rq, 1e-4, 1e-5)?;
                let n = rset.depths.len();
                let ed: f64 = rq[..n].iter().zip(&rset.depths).map(|(q, d)| q * d).sum::<f64>() + rq[n] * 20.0;
                let i = v * c.width + u;
                prop_assert!((depth[i] as f64 - ed).abs() < 1e-4 * ed + 1e-4);
                prop_assert!((mask[i] as f64 - (1.0 - rq[n])).abs() < 1e-4);
            }
        }
    }

    /// Where whole slabs of the grid are exactly occupied (x = 0 at some samples), the exact
    /// division-free gradient still matches finite differences.
    #[test]
    fn exact_gradient_holds_on_fully_occupied_slabs(mut c in case(4..=5, 4, 16), lo in 0usize..2) {
        let g = c.g;
        for z in lo..lo + 2 {
            for i in 0..g * g {
                c.voxels[z * g * g + i] = 1.0;
            }
        }
        let mut grad = vec![0.0f32; c.voxels.len()];
        consistency::loss_and_gradient(&c.grid(), &c.view(), &c.settings(), &mut grad).unwrap();
        let (view, settings) = (c.ref_view(), c.ref_settings());
        let base = c.ref_voxels();
        let fd: Vec<f64> = (0..base.len())
            .map(|i| {
                let (mut a, mut b) = (base.clone(), base.clone());
                a[i] += 1e-5;
                b[i] -= 1e-5;
                (r::loss(&r::Grid { values: &a, size: g }, &view, &settings)
                    - r::loss(&r::Grid { values: &b, size: g }, &view, &settings)) / 2e-5
            })
            .collect();
        let fast: Vec<f64> = grad.iter().map(|&g| g as f64).collect();
        let kappa = c.conditioning();
        prop_assume!(kappa < 0.05);
        assert_close("dL/dvoxel", &fast, &fd, 1e-3 + kappa, 1e-4 * max_abs(&fd) + 1e-9)?;
    }
}

/// One ray meets exactly one fully occupied sample (x_k = 0): two adjacent planes of 1s in an
/// otherwise empty 16^3 grid are fully occupied only between their centres, 2/15 of a unit
/// deep, and the samples 1/6 apart put exactly one sample there (depth 4). The camera saw
/// nothing (background depth), so the stop at that sample costs |20 - 4| = 16 and emptying it
/// would save nearly all of it: dL/dx_k = P_{k-1} (C_{k+1} - psi_k) is large. The
/// division-free gradient matches finite differences; the original formula divides
/// `sum_{i>=k} (psi_{i+1} - psi_i) P_i`, which is 0 since every `P_i` (i >= k) holds the factor
/// `x_k = 0`, by the clamp 1e-8, and loses that term entirely.
#[test]
fn original_clamp_formula_fails_where_occupancy_is_one() {
    let g = 16;
    let mut voxels = vec![0.0f32; g * g * g];
    for z in 7..=8 {
        for i in 0..g * g {
            voxels[z * g * g + i] = 1.0;
        }
    }
    let depths: Vec<f32> = (0..25).map(|i| 2.0 + i as f32 / 6.0).collect();
    let c = Case {
        g,
        voxels,
        fu: 2.0,
        fv: 2.0,
        u0: 0.5,
        v0: 0.5,
        width: 1,
        height: 1,
        rotation: Rotation::AzEl(0.0, 0.0),
        translation: [0.05, -0.03, 4.0],
        depths,
        mask: false,
        observation: vec![20.0],
        background_weight: 1.0,
    };
    let mut grad = vec![0.0f32; c.voxels.len()];
    consistency::loss_and_gradient(&c.grid(), &c.view(), &c.settings(), &mut grad).unwrap();
    let (view, settings) = (c.ref_view(), c.ref_settings());
    let base = c.ref_voxels();
    let rgrid = r::Grid {
        values: &base,
        size: g,
    };
    // Exactly one sample has emptiness 0.
    let x = r::emptiness(&rgrid, &view, &settings, 0, 0);
    assert_eq!(x.iter().filter(|&&x| x == 0.0).count(), 1, "{x:?}");
    let fd: Vec<f64> = (0..base.len())
        .map(|i| {
            let (mut a, mut b) = (base.clone(), base.clone());
            a[i] += 1e-6;
            b[i] -= 1e-6;
            (r::loss(
                &r::Grid {
                    values: &a,
                    size: g,
                },
                &view,
                &settings,
            ) - r::loss(
                &r::Grid {
                    values: &b,
                    size: g,
                },
                &view,
                &settings,
            )) / 2e-6
        })
        .collect();
    let exact: Vec<f64> = grad.iter().map(|&v| v as f64).collect();
    let original = r::voxel_gradient(&rgrid, &view, &settings, Formula::OriginalClamp);
    let textbook = r::voxel_gradient(&rgrid, &view, &settings, Formula::Exact);
    let err = |a: &[f64]| {
        a.iter()
            .zip(&fd)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
    };
    let scale = max_abs(&fd);
    assert!(
        scale > 1.0,
        "the stop at the occupied sample must matter: {scale}"
    );
    println!(
        "max |grad - fd| / max |fd|: division-free {:.2e}, textbook {:.2e}, original clamp {:.2e}",
        err(&exact) / scale,
        err(&textbook) / scale,
        err(&original) / scale
    );
    assert!(
        err(&exact) < 1e-4 * scale,
        "division-free gradient must match"
    );
    assert!(
        err(&textbook) < 1e-8 * scale,
        "the reference's exact formula must match"
    );
    assert!(
        err(&original) > 0.5 * scale,
        "the clamp formula should be far off here"
    );
}

/// The pose gradient of a rotation given as a quaternion agrees with the one chained through
/// azimuth and elevation for the same rotation (both are views of dL/dR).
#[test]
fn quaternion_and_azimuth_elevation_gradients_agree() {
    let g = 6;
    let voxels: Vec<f32> = (0..g * g * g)
        .map(|i| ((i * 37) % 11) as f32 / 10.0)
        .collect();
    let grid = mvc_infer::grid::Grid::new(&voxels, g).unwrap();
    let depths: Vec<f32> = (0..30).map(|i| 2.0 + i as f32 * 4.0 / 29.0).collect();
    let settings =
        consistency::RaySettings::with_defaults(consistency::DepthSamples::new(&depths).unwrap());
    let k = mvc_infer::geometry::Intrinsics::new(6.0, 6.0, 3.0, 3.0, 6, 6).unwrap();
    let obs = vec![3.8f32; 36];
    let (a, e) = (0.9f32, 0.25f32);
    let pose = Pose::look_at(a, e, 4.0);
    let view = consistency::View {
        intrinsics: k,
        pose,
        observation: consistency::Observation::Depth(&obs),
    };
    let mut grad = vec![0.0f32; voxels.len()];
    let (_, d) = consistency::loss_and_gradient(&grid, &view, &settings, &mut grad).unwrap();
    let (da, de) = d.azimuth_elevation(a, e);
    // d/da of the quaternion path: dq/da . dL/dq, with dq/da by central differences of the
    // (smooth) quaternion map.
    let q = |a: f32, e: f32| Quat::from_azimuth_elevation(a, e).to_array();
    let dq = d.quaternion(q(a, e)).unwrap();
    let h = 1e-3f32;
    let chain = |qa: [f32; 4], qb: [f32; 4]| -> f32 {
        (0..4).map(|i| (qa[i] - qb[i]) / (2.0 * h) * dq[i]).sum()
    };
    let via_q_a = chain(q(a + h, e), q(a - h, e));
    let via_q_e = chain(q(a, e + h), q(a, e - h));
    assert!(
        (via_q_a - da).abs() < 1e-3 * da.abs().max(1e-2),
        "{via_q_a} vs {da}"
    );
    assert!(
        (via_q_e - de).abs() < 1e-3 * de.abs().max(1e-2),
        "{via_q_e} vs {de}"
    );
    let _ = Vec3::ZERO;
}
