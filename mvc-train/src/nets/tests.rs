//! Tests of the networks: sizes against arch, Eval statistics, determinism across thread
//! counts, whole-network directional derivatives, and a few Adam steps.

use super::*;
use crate::optim::Adam;

/// [`NetConfig::TINY`] with unequal channel counts, 3 hypotheses and the translation head.
const NET: NetConfig = NetConfig {
    encoder_channels: [2, 3, 3, 4, 4],
    feature_sizes: [6, 5],
    decoder_channels: [4, 3, 2, 2, 2],
    hypotheses: 3,
    predict_translation: true,
    ..NetConfig::TINY
};

/// `batch` distinct images: a smooth pattern that differs per image and channel, plus noise
/// (images too alike would leave the dense BatchNorms with near-zero batch variance).
fn images(batch: usize, size: usize, seed: u32) -> Vec<f32> {
    let noise = pattern(batch * 3 * size * size, seed);
    (0..batch * 3 * size * size)
        .map(|i| {
            let (b, c, y, x) = (
                i / (3 * size * size),
                (i / (size * size)) % 3,
                (i / size) % size,
                i % size,
            );
            let f = 0.5 + b as f32 * 0.7 + c as f32 * 0.3;
            let wave = (f * x as f32 / size as f32 * 6.0).sin()
                * (f * 1.3 * y as f32 / size as f32 * 6.0 + b as f32).cos();
            (0.5 + 0.35 * wave + 0.1 * noise[i]).clamp(0.0, 1.0)
        })
        .collect()
}

fn pattern(n: usize, seed: u32) -> Vec<f32> {
    (0..n)
        .map(|i| (((i as u32 ^ seed).wrapping_mul(0x9E37_79B9) >> 9) as f32 / 8_388_608.0) - 1.0)
        .collect()
}

#[test]
fn paper_sizes_match_arch() {
    let cfg = NetConfig::PAPER;
    let shape = ShapeNet::new(&cfg, 0).unwrap();
    assert_eq!(shape.weights().len(), cfg.shape_parameters());
    let pose = PoseNet::new(
        &NetConfig {
            predict_translation: true,
            ..cfg
        },
        0,
    )
    .unwrap();
    assert_eq!(
        pose.weights().len(),
        NetConfig {
            predict_translation: true,
            ..cfg
        }
        .pose_parameters()
    );
    assert_eq!(
        PoseNet::new(&cfg, 0).unwrap().weights().len(),
        cfg.pose_parameters()
    );
    // Every arch layer is listed, with its tensors' sizes.
    let layers = shape.layers();
    assert_eq!(layers.len(), cfg.shape_layers().len());
    for l in &layers {
        assert_eq!((l.weight.len(), l.bias.len()), l.layer.weight_and_bias());
        assert_eq!(l.batch_norm.is_some(), l.layer.batch_norm);
    }
    let w = shape.weights();
    for name in [
        "encoder.0.conv.weight",
        "encoder.6.bn.running_var",
        "decoder.4.deconv.weight",
        "decoder.5.conv.bias",
    ] {
        assert!(w.tensor(name).is_some(), "{name}");
    }
    assert_eq!(
        w.tensors()
            .iter()
            .find(|t| t.name == "decoder.1.deconv.weight")
            .unwrap()
            .shape,
        vec![128, 64, 4, 4, 4]
    );
    let mut names: Vec<_> = w.tensors().iter().map(|t| &t.name).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), w.tensors().len());
    assert_eq!(pose.heads().len(), 4);
    assert!(pose.weights().tensor("translation.weight").is_some());
}

#[test]
fn eval_uses_running_statistics() {
    let mut net = ShapeNet::new(&NET, 3).unwrap();
    let x = images(2, 32, 1);
    let stats0 = net.weights().stats().to_vec();
    let train0 = net.forward(&x, 2, Mode::Train).unwrap()[..100].to_vec();
    assert_ne!(
        net.weights().stats(),
        &stats0[..],
        "training updates running statistics"
    );
    let stats1 = net.weights().stats().to_vec();
    // In Eval an image's output does not depend on the rest of the batch, and running
    // statistics stay.
    let eval_pair = net.forward(&x, 2, Mode::Eval).unwrap()[..100].to_vec();
    let eval_one = net.forward(&x[..3 * 32 * 32], 1, Mode::Eval).unwrap()[..100].to_vec();
    assert_eq!(eval_pair, eval_one);
    assert_eq!(net.weights().stats(), &stats1[..]);
    // In Train it does (batch statistics).
    let mut other = x.clone();
    other[3 * 32 * 32..].iter_mut().for_each(|v| *v = 1.0 - *v);
    let train1 = net.forward(&other, 2, Mode::Train).unwrap()[..100].to_vec();
    assert_ne!(train0, train1);
    assert_ne!(eval_one, train0);
}

#[test]
fn bad_inputs_are_refused() {
    let mut net = ShapeNet::new(&NET, 0).unwrap();
    assert!(net.backward(&[0.0]).is_err(), "backward before forward");
    let x = images(2, 32, 0);
    assert!(net.forward(&x[1..], 2, Mode::Train).is_err());
    assert!(net.forward(&x[..3 * 1024], 1, Mode::Train).is_err());
    let mut bad = x.clone();
    bad[5] = f32::NAN;
    assert!(
        net.forward(&bad, 2, Mode::Eval)
            .unwrap_err()
            .to_string()
            .contains("not finite")
    );
    net.forward(&x, 2, Mode::Train).unwrap();
    assert!(net.backward(&[0.0; 10]).is_err());
    let mut pose = PoseNet::new(
        &NetConfig {
            predict_translation: false,
            ..NET
        },
        0,
    )
    .unwrap();
    pose.forward(&x, 2, Mode::Train).unwrap();
    let z = [0.0; 6];
    let g = PoseGrad {
        azimuth: &z,
        elevation: &z,
        probabilities: &z,
        translation: Some(&z),
    };
    assert!(pose.backward(g).is_err());
    assert!(
        ShapeNet::new(
            &NetConfig {
                image_size: 48,
                ..NET
            },
            0
        )
        .is_err()
    );
}

fn assert_send_sync<T: Send + Sync>() {}

#[test]
fn networks_are_send_and_sync() {
    assert_send_sync::<ShapeNet>();
    assert_send_sync::<PoseNet>();
}

/// Runs a shape forward/backward and a pose forward/backward, returning every output and
/// gradient bit.
fn step_bits(batch: usize) -> Vec<u32> {
    let x = images(batch, 32, 7);
    let mut shape = ShapeNet::new(&NET, 11).unwrap();
    let occ = shape.forward(&x, batch, Mode::Train).unwrap().to_vec();
    shape.backward(&pattern(occ.len(), 1)).unwrap();
    let mut pose = PoseNet::new(&NET, 12).unwrap();
    let out = pose.forward(&x, batch, Mode::Train).unwrap();
    let mut bits: Vec<u32> = occ
        .iter()
        .chain(out.azimuth)
        .chain(out.probabilities)
        .map(|v| v.to_bits())
        .collect();
    let k = batch * NET.hypotheses;
    let (a, e, p, t) = (
        pattern(k, 2),
        pattern(k, 3),
        pattern(k, 4),
        pattern(batch * 3, 5),
    );
    pose.backward(PoseGrad {
        azimuth: &a,
        elevation: &e,
        probabilities: &p,
        translation: Some(&t),
    })
    .unwrap();
    bits.extend(
        shape
            .weights()
            .grads()
            .iter()
            .chain(pose.weights().grads())
            .chain(shape.weights().stats())
            .map(|v| v.to_bits()),
    );
    bits
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| step_bits(5))
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
}

/// `sum(r * out)` in f64 for fixed random `r`.
fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| f64::from(x) * f64::from(y))
        .sum()
}

/// Whole-network check of the wiring: the directional derivative `<grad, v>` against
/// `(L(p + h v) - L(p - h v)) / 2h` for a random direction `v` over all parameters (entries
/// of the weights' 0.02 scale), with `L = sum(r * out)`. The tiny networks, with BatchNorm
/// over batches of 3 or 4, are rough functions of their parameters: max-pool winners and
/// ReLU signs switch within a few `1e-3 v`, so the difference quotient converges only
/// linearly in `h` (measured for the pose net's probability term: 0.90, 0.92, 0.96, 0.97 at
/// h = 2e-3, 1e-3, 5e-4, 2.5e-4 against an analytic 0.98). `h = 2.5e-4` keeps that bias
/// near 2% while the f32 rounding of an O(20) loss, about `2e-6 / 2h = 4e-3`, stays below
/// the absolute term; 5% relative still separates a correct backward from a wiring error
/// (a missing or doubled term moves the derivative by far more). Each layer's backward is
/// checked exactly against f64 finite differences in `mvc-ref/tests/layers.rs`.
#[test]
fn shape_network_gradient_matches_a_directional_difference() {
    let x = images(3, 32, 5);
    let mut net = ShapeNet::new(&NET, 21).unwrap();
    let r = pattern(3 * 32 * 32 * 32, 9);
    net.forward(&x, 3, Mode::Train).unwrap();
    net.backward(&r).unwrap();
    let (g, p) = (
        net.weights().grads().to_vec(),
        net.weights().params().to_vec(),
    );
    check_directional(&g, &p, 4, |p| {
        net.weights_mut().params_mut().copy_from_slice(p);
        dot(net.forward(&x, 3, Mode::Train).unwrap(), &r)
    });
}

/// As the shape network's test (same tolerance argument), through the four heads and the
/// softmax, in [`Mode::Eval`] (BatchNorm with running statistics, whose backward is the
/// other branch): the tiny pose net in training mode, with BatchNorm over 4 images of 5-6
/// features, is too rough a function for a 5% check (its difference quotients still move by
/// 3% between h = 5e-4 and 2.5e-4).
#[test]
fn pose_network_gradient_matches_a_directional_difference() {
    let x = images(4, 32, 6);
    let mut net = PoseNet::new(&NET, 22).unwrap();
    let k = 4 * NET.hypotheses;
    let (ra, re, rp, rt) = (pattern(k, 1), pattern(k, 2), pattern(k, 3), pattern(12, 4));
    let loss_of = |o: PoseOutput<'_>| {
        dot(o.azimuth, &ra)
            + dot(o.elevation, &re)
            + 10.0 * dot(o.probabilities, &rp)
            + 10.0 * dot(o.translation.unwrap(), &rt)
    };
    net.forward(&x, 4, Mode::Eval).unwrap();
    let rp10: Vec<f32> = rp.iter().map(|v| 10.0 * v).collect();
    let rt10: Vec<f32> = rt.iter().map(|v| 10.0 * v).collect();
    net.backward(PoseGrad {
        azimuth: &ra,
        elevation: &re,
        probabilities: &rp10,
        translation: Some(&rt10),
    })
    .unwrap();
    let (g, p) = (
        net.weights().grads().to_vec(),
        net.weights().params().to_vec(),
    );
    check_directional(&g, &p, 8, |p| {
        net.weights_mut().params_mut().copy_from_slice(p);
        loss_of(net.forward(&x, 4, Mode::Eval).unwrap())
    });
}

/// `<grads, v>` against `(L(p + h v) - L(p - h v)) / 2h`, `h = 2.5e-4`, for a pseudo-random
/// direction `v` of 0.02-scale entries (the tolerance argument is above).
fn check_directional(
    grads: &[f32],
    params: &[f32],
    seed: u32,
    mut loss_at: impl FnMut(&[f32]) -> f64,
) {
    let v: Vec<f32> = pattern(params.len(), seed)
        .iter()
        .map(|p| 0.02 * p)
        .collect();
    let analytic = dot(grads, &v);
    let h = 2.5e-4f32;
    let mut at = |s: f32| {
        let p: Vec<f32> = params.iter().zip(&v).map(|(p, v)| p + s * v).collect();
        loss_at(&p)
    };
    let fd = (at(h) - at(-h)) / (2.0 * f64::from(h));
    assert!(
        (analytic - fd).abs() <= 0.05 * analytic.abs().max(fd.abs()) + 5e-3,
        "analytic {analytic}, fd {fd}"
    );
}

/// A few Adam steps fit the tiny shape network's occupancy to a fixed sphere: the squared
/// error falls clearly.
#[test]
fn adam_steps_reduce_a_simple_loss() {
    let mut net = ShapeNet::new(&NET, 5).unwrap();
    let g = 32usize;
    let target: Vec<f32> = (0..g * g * g)
        .map(|i| {
            let (x, y, z) = (
                (i % g) as f32 - 15.5,
                ((i / g) % g) as f32 - 15.5,
                (i / (g * g)) as f32 - 15.5,
            );
            if x * x + y * y + z * z < 100.0 {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let x = images(2, 32, 3);
    let mut adam = Adam::with_lr(net.weights().len(), 1e-2);
    let mut losses = Vec::new();
    for _ in 0..15 {
        let occ = net.forward(&x, 2, Mode::Train).unwrap();
        let n = occ.len() as f32;
        let d: Vec<f32> = occ
            .iter()
            .enumerate()
            .map(|(i, o)| 2.0 * (o - target[i % target.len()]) / n)
            .collect();
        losses.push(
            occ.iter()
                .enumerate()
                .map(|(i, o)| (o - target[i % target.len()]).powi(2))
                .sum::<f32>()
                / n,
        );
        net.weights_mut().zero_grad();
        net.backward(&d).unwrap();
        let (p, gr) = net.weights_mut().params_and_grads();
        adam.step(p, gr).unwrap();
    }
    assert!(losses[14] < 0.5 * losses[0], "{losses:?}");
}
