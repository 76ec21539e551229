//! The unknown-translation path end to end, as the trainer chains it: the pose network's
//! translation head -> `t` -> the consistency loss of a real view of a real object -> back
//! through the head, checked against central finite differences of that loss with respect to
//! the head's parameters. A sign or scale error anywhere on the path (the head's range, its
//! tanh, the loss's `dL/dt`, the camera-frame convention of `t`) fails it.

use mvc_infer::consistency::{self, DepthSamples, Observation, RaySettings, View};
use mvc_infer::geometry::{Pose, Vec3};
use mvc_infer::grid::Grid;
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, SynthConfig};
use mvc_train::nets::{PoseGrad, PoseNet};
use mvc_train::nn::Mode;
use mvc_train::train::batch::push_chw;
use mvc_train::train::config::{NetSize, ObsKind, Supervision, TrainConfig};

#[test]
fn translation_head_gradient_matches_finite_differences() {
    let mut data_cfg = SynthConfig::new(Category::Car, 3, 4);
    data_cfg.view.views = 2;
    data_cfg.view.supersample = 1;
    data_cfg.view.translation_range = 0.15;
    let data = synth::dataset(&data_cfg).unwrap();
    let inst = &data.instances[0];
    // A smoothed copy of the true voxels, so the loss is not flat between cell faces.
    let g = data.meta.grid_size;
    let vox = inst.voxels.as_ref().unwrap();
    let occ: Vec<f32> = (0..vox.len())
        .map(|i| {
            let (z, y, x) = (i / (g * g), (i / g) % g, i % g);
            let mut s = 0.0;
            let mut n = 0.0;
            for dz in -1i32..=1 {
                for dy in -1i32..=1 {
                    for dx in -1i32..=1 {
                        let (zz, yy, xx) = (z as i32 + dz, y as i32 + dy, x as i32 + dx);
                        if [zz, yy, xx].iter().all(|&c| c >= 0 && c < g as i32) {
                            s += vox[(zz as usize * g + yy as usize) * g + xx as usize];
                            n += 1.0;
                        }
                    }
                }
            }
            0.05 + 0.9 * s / n
        })
        .collect();
    let grid = Grid::new(&occ, g).unwrap();
    let mut depths = vec![0.0; consistency::DEFAULT_DEPTH_SAMPLE_COUNT];
    let (near, far) = consistency::DEFAULT_DEPTH_RANGE;
    DepthSamples::linspace(near, far, &mut depths).unwrap();
    let settings = RaySettings::with_defaults(DepthSamples::new(&depths).unwrap());

    let cfg = TrainConfig {
        net: NetSize::Small,
        ..TrainConfig::new(Supervision::NoRotTrans, ObsKind::Depth)
    };
    let mut net = PoseNet::new(&cfg.net_config(), 9).unwrap();
    // Weights larger than the init, so the head's output is far from t = (0, 0, 4).
    {
        let w = net.weights().tensors().to_vec();
        let params = net.weights_mut().params_mut();
        for t in w.iter().filter(|t| t.name.starts_with("translation.")) {
            for (i, v) in params[t.range.clone()].iter_mut().enumerate() {
                *v += 0.3 * ((i * 7 + 3) % 11) as f32 / 11.0 - 0.15;
            }
        }
    }
    let mut images = Vec::new();
    push_chw(&mut images, &inst.views[0]);
    push_chw(&mut images, &inst.views[1]);
    let view = &inst.views[1];
    let truth = view.true_pose.unwrap();
    let depth = view.depth.as_deref().unwrap();
    // The loss of view 1 (observation and true rotation) at the translation the network
    // predicts for image 1.
    let loss_at = |net: &mut PoseNet| -> (f32, Vec3) {
        let out = net.forward(&images, 2, Mode::Eval).unwrap();
        let t = out.translation.unwrap();
        let t = Vec3::new(t[3], t[4], t[5]);
        let pose = Pose {
            rotation: truth.rotation,
            translation: t,
        };
        let v = View {
            intrinsics: view.intrinsics,
            pose,
            observation: Observation::Depth(depth),
        };
        (consistency::loss(&grid, &v, &settings).unwrap(), t)
    };
    let (l0, t0) = loss_at(&mut net);
    let v = View {
        intrinsics: view.intrinsics,
        pose: Pose {
            rotation: truth.rotation,
            translation: t0,
        },
        observation: Observation::Depth(depth),
    };
    let mut d_occ = vec![0.0; occ.len()];
    let (l, pg) = consistency::loss_and_gradient(&grid, &v, &settings, &mut d_occ).unwrap();
    assert!((l - l0).abs() < 1e-6);
    let k = cfg.net_config().hypotheses;
    let zeros = vec![0.0; 2 * k];
    let mut dt = vec![0.0; 6];
    dt[3..].copy_from_slice(&pg.translation.to_array());
    net.weights_mut().zero_grad();
    net.forward(&images, 2, Mode::Eval).unwrap();
    net.backward(PoseGrad {
        azimuth: &zeros,
        elevation: &zeros,
        probabilities: &zeros,
        translation: Some(&dt),
    })
    .unwrap();
    let spec = net
        .weights()
        .tensors()
        .iter()
        .find(|t| t.name == "translation.bias")
        .unwrap()
        .clone();
    let analytic: Vec<f32> = net.weights().grad("translation.bias").unwrap().to_vec();
    assert!(
        analytic.iter().any(|g| g.abs() > 1e-3),
        "a vanishing gradient checks nothing: {analytic:?}"
    );
    for (c, &want) in analytic.iter().enumerate() {
        let h = 1e-3;
        let i = spec.range.start + c;
        let base = net.weights().params()[i];
        net.weights_mut().params_mut()[i] = base + h;
        let (lp, _) = loss_at(&mut net);
        net.weights_mut().params_mut()[i] = base - h;
        let (lm, _) = loss_at(&mut net);
        net.weights_mut().params_mut()[i] = base;
        let fd = (lp - lm) / (2.0 * h);
        assert!(
            (fd - want).abs() < 0.05 * want.abs().max(fd.abs()) + 1e-3,
            "translation.bias[{c}]: analytic {} vs finite difference {fd} (t = {t0:?})",
            want
        );
    }
}
