//! Batch normalisation over the channels of a `(batch, channels, spatial)` tensor: 1-D
//! (`spatial = 1`, after a dense layer), 2-D (`spatial = H W`) and 3-D (`spatial = D H W`).
//!
//! PyTorch semantics: in [`Mode::Train`] each channel is normalised with the batch's mean and
//! biased variance over `n = batch * spatial` values, `y = gamma (x - mean) / sqrt(var + eps) +
//! beta` with `eps` = [`BN_EPS`], and the running statistics move by [`BN_MOMENTUM`]:
//! `running = (1 - 0.1) running + 0.1 stat`, the variance entering *unbiased* (`var n / (n-1)`).
//! In [`Mode::Eval`] the running statistics normalise and nothing is updated.
//! [`Mode::Calibrate`] normalises like training but moves the running statistics by
//! `1 / (t + 1)` for the `t`-th calibration batch, so that after batches `0..T` they are the
//! exact averages of the `T` batch statistics ("precise BatchNorm", used after training:
//! the momentum-0.1 averages lag weights that Adam moves quickly, see `Trainer::recalibrate`).
//!
//! Statistics and the backward's sums accumulate in `f64` over values read in a fixed order
//! (image by image), one channel per task: results do not depend on the number of threads.
//! The variance is computed in two passes (mean first), which is exact for large means.
//!
//! Backward (train), with `xhat = (x - mean) rstd`, sums over the channel's `n` values:
//! 1. `dbeta += sum dy`, 2. `dgamma += sum dy xhat`,
//! 3. `dx = gamma rstd (dy - sum(dy) / n - xhat sum(dy xhat) / n)`.
//!
//! Backward (eval): statistics are constants, so `dx = gamma rstd dy`.

use mvc_infer::arch::Activation;
use rayon::prelude::*;

use super::activation::{activation_backward, activation_forward};

/// Running-statistics momentum (PyTorch's default).
pub const BN_MOMENTUM: f64 = 0.1;
/// Added to the variance before the square root (PyTorch's default).
pub const BN_EPS: f32 = 1e-5;

/// Which statistics batch normalisation uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Batch statistics; running statistics updated.
    Train,
    /// Running statistics; nothing updated.
    Eval,
    /// Batch statistics; running statistics set to the running average over calibration
    /// batches: this is batch `t` (0-based) of the calibration, weighted `1 / (t + 1)`.
    Calibrate(u32),
}

impl Mode {
    /// Whether batch statistics normalise (training and calibration).
    pub fn uses_batch_statistics(self) -> bool {
        self != Mode::Eval
    }
}

/// The tensor shape batch normalisation sees: `(batch, channels, spatial)`, C order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BnShape {
    /// Images in the batch.
    pub batch: usize,
    /// Channels (one mean, variance, scale and shift each).
    pub channels: usize,
    /// Values per channel per image (1 for 1-D).
    pub spatial: usize,
}

impl BnShape {
    /// Values in the whole tensor.
    pub fn len(&self) -> usize {
        self.batch * self.channels * self.spatial
    }

    /// Whether the tensor is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Values normalised together per channel, `batch * spatial`.
    pub fn count(&self) -> usize {
        self.batch * self.spatial
    }
}

/// What the forward used, saved for the backward: per-channel mean and `1 / sqrt(var + eps)`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BnSaved {
    /// Mean per channel, `(channels,)`.
    pub mean: Vec<f32>,
    /// Reciprocal standard deviation per channel, `(channels,)`.
    pub rstd: Vec<f32>,
    /// The forward's mode (the backward differs).
    pub train: bool,
}

/// Sums `f(a[i], b[i])` over `i` in `f64`, eight lanes at a time (vectorises; fixed order).
pub(crate) fn sum2(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (a, b) in ac.zip(bc) {
        for l in 0..8 {
            acc[l] += f(a[l], b[l]);
        }
    }
    let tail: f64 = ar.iter().zip(br).map(|(&a, &b)| f(a, b)).sum();
    acc.iter().sum::<f64>() + tail
}

/// Normalises `x` into `out` (see the module docs), saving what the backward needs.
///
/// # Panics
/// If a slice's length does not match `shape`, or in training with `batch * spatial < 2`
/// (the unbiased variance needs two values; PyTorch refuses too).
#[allow(clippy::too_many_arguments)]
pub fn batchnorm_forward(
    out: &mut [f32],
    x: &[f32],
    shape: BnShape,
    gamma: &[f32],
    beta: &[f32],
    running_mean: &mut [f32],
    running_var: &mut [f32],
    mode: Mode,
    saved: &mut BnSaved,
) {
    batchnorm_activation_forward(
        out,
        x,
        shape,
        gamma,
        beta,
        running_mean,
        running_var,
        mode,
        saved,
        Activation::Identity,
    );
}

/// [`batchnorm_forward`] followed by `act` on its output, in one pass over the output (each
/// channel's plane activated while it is in cache; the same values as the two passes).
///
/// # Panics
/// As [`batchnorm_forward`].
#[allow(clippy::too_many_arguments)]
pub fn batchnorm_activation_forward(
    out: &mut [f32],
    x: &[f32],
    shape: BnShape,
    gamma: &[f32],
    beta: &[f32],
    running_mean: &mut [f32],
    running_var: &mut [f32],
    mode: Mode,
    saved: &mut BnSaved,
    act: Activation,
) {
    let BnShape {
        channels: c,
        spatial: s,
        ..
    } = shape;
    assert!(
        out.len() == shape.len() && x.len() == shape.len(),
        "batchnorm: tensor lengths"
    );
    assert!(
        gamma.len() == c && beta.len() == c && running_mean.len() == c && running_var.len() == c
    );
    saved.mean.resize(c, 0.0);
    saved.rstd.resize(c, 0.0);
    saved.train = mode.uses_batch_statistics();
    match mode {
        Mode::Train | Mode::Calibrate(_) => {
            let momentum = match mode {
                Mode::Calibrate(t) => 1.0 / (f64::from(t) + 1.0),
                _ => BN_MOMENTUM,
            };
            let n = shape.count();
            assert!(
                n >= 2,
                "batchnorm: training needs more than one value per channel"
            );
            let stats: Vec<(f64, f64)> = (0..c)
                .into_par_iter()
                .map(|ch| {
                    let planes = || x.chunks_exact(c * s).map(|img| &img[ch * s..(ch + 1) * s]);
                    let mean = planes()
                        .map(|p| sum2(p, p, |a, _| f64::from(a)))
                        .sum::<f64>()
                        / n as f64;
                    let ss: f64 = planes()
                        .map(|p| sum2(p, p, |a, _| (f64::from(a) - mean).powi(2)))
                        .sum();
                    (mean, ss / n as f64)
                })
                .collect();
            for (ch, &(mean, var)) in stats.iter().enumerate() {
                saved.mean[ch] = mean as f32;
                saved.rstd[ch] = (1.0 / (var + f64::from(BN_EPS)).sqrt()) as f32;
                let unbiased = var * n as f64 / (n - 1) as f64;
                running_mean[ch] =
                    ((1.0 - momentum) * f64::from(running_mean[ch]) + momentum * mean) as f32;
                running_var[ch] =
                    ((1.0 - momentum) * f64::from(running_var[ch]) + momentum * unbiased) as f32;
            }
        }
        Mode::Eval => {
            for ch in 0..c {
                saved.mean[ch] = running_mean[ch];
                saved.rstd[ch] =
                    (1.0 / (f64::from(running_var[ch]) + f64::from(BN_EPS)).sqrt()) as f32;
            }
        }
    }
    let (mean, rstd) = (&saved.mean, &saved.rstd);
    if c * s == 0 {
        return;
    }
    out.par_chunks_mut(c * s)
        .zip(x.par_chunks(c * s))
        .for_each(|(o, x)| {
            for ch in 0..c {
                let scale = gamma[ch] * rstd[ch];
                let shift = beta[ch] - mean[ch] * scale;
                let r = ch * s..(ch + 1) * s;
                for (o, &x) in o[r.clone()].iter_mut().zip(&x[r.clone()]) {
                    *o = x * scale + shift;
                }
                activation_forward(act, &mut o[r]);
            }
        });
}

/// Backward pass, in place: `d` holds the gradient with respect to the output on entry and
/// with respect to the input `x` on exit; `dgamma` and `dbeta` are accumulated (`+=`).
///
/// # Panics
/// If a slice's length does not match `shape` or `saved` is not from a forward of this shape.
pub fn batchnorm_backward(
    d: &mut [f32],
    x: &[f32],
    shape: BnShape,
    gamma: &[f32],
    saved: &BnSaved,
    dgamma: &mut [f32],
    dbeta: &mut [f32],
) {
    batchnorm_activation_backward(
        d,
        x,
        shape,
        gamma,
        saved,
        dgamma,
        dbeta,
        Activation::Identity,
        &[],
    );
}

/// The backward of [`batchnorm_activation_forward`], in place: `d` holds the gradient with
/// respect to the activation's output on entry (`output` is that output, ignored for
/// [`Activation::Identity`]) and with respect to the BatchNorm input `x` on exit. The
/// activation's backward runs inside the pass that sums each channel's gradients, not as a
/// pass of its own; the values and the order of every sum are those of
/// [`crate::nn::activation_backward`] followed by [`batchnorm_backward`].
///
/// # Panics
/// As [`batchnorm_backward`], or if `output`'s length differs from `d`'s (unless `act` is
/// the identity).
#[allow(clippy::too_many_arguments)]
pub fn batchnorm_activation_backward(
    d: &mut [f32],
    x: &[f32],
    shape: BnShape,
    gamma: &[f32],
    saved: &BnSaved,
    dgamma: &mut [f32],
    dbeta: &mut [f32],
    act: Activation,
    output: &[f32],
) {
    let BnShape {
        channels: c,
        spatial: s,
        ..
    } = shape;
    assert!(
        d.len() == shape.len() && x.len() == shape.len(),
        "batchnorm_backward: lengths"
    );
    assert!(gamma.len() == c && dgamma.len() == c && dbeta.len() == c && saved.mean.len() == c);
    if c * s == 0 {
        return;
    }
    let identity = act == Activation::Identity;
    assert!(
        identity || output.len() == d.len(),
        "batchnorm_backward: output length"
    );
    let (mean, rstd) = (&saved.mean, &saved.rstd);
    // Each channel's planes, image by image (disjoint), so that one task per channel can
    // apply the activation's backward to them before summing.
    let mut planes: Vec<Vec<&mut [f32]>> =
        (0..c).map(|_| Vec::with_capacity(shape.batch)).collect();
    for img in d.chunks_exact_mut(c * s) {
        for (ch, p) in img.chunks_exact_mut(s).enumerate() {
            planes[ch].push(p);
        }
    }
    let sums: Vec<(f64, f64)> = planes
        .into_par_iter()
        .enumerate()
        .map(|(ch, planes)| {
            let (m, r) = (f64::from(mean[ch]), f64::from(rstd[ch]));
            let mut s1 = 0.0;
            let mut s2 = 0.0;
            for (j, dp) in planes.into_iter().enumerate() {
                let at = (j * c + ch) * s..(j * c + ch + 1) * s;
                if !identity {
                    activation_backward(act, dp, &output[at.clone()]);
                }
                let (dp, xp): (&[f32], &[f32]) = (dp, &x[at]);
                s1 += sum2(dp, dp, |a, _| f64::from(a));
                s2 += sum2(dp, xp, |g, x| f64::from(g) * (f64::from(x) - m)) * r;
            }
            (s1, s2)
        })
        .collect();
    let n = shape.count() as f64;
    let mut coef = vec![(0.0f32, 0.0f32, 0.0f32); c];
    for ch in 0..c {
        let (s1, s2) = sums[ch];
        dbeta[ch] += s1 as f32;
        dgamma[ch] += s2 as f32;
        // dx = k (dy - a - xhat b) with k = gamma rstd, a = s1 / n, b = s2 / n.
        coef[ch] = if saved.train {
            (gamma[ch] * rstd[ch], (s1 / n) as f32, (s2 / n) as f32)
        } else {
            (gamma[ch] * rstd[ch], 0.0, 0.0)
        };
    }
    d.par_chunks_mut(c * s)
        .zip(x.par_chunks(c * s))
        .for_each(|(d, x)| {
            for ch in 0..c {
                let (k, a, b) = coef[ch];
                let (m, r) = (mean[ch], rstd[ch]);
                let rg = ch * s..(ch + 1) * s;
                for (d, &x) in d[rg.clone()].iter_mut().zip(&x[rg]) {
                    *d = k * (*d - a - (x - m) * r * b);
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(x: &[f32], shape: BnShape, mode: Mode, rm: &mut [f32], rv: &mut [f32]) -> Vec<f32> {
        let c = shape.channels;
        let mut out = vec![0.0; x.len()];
        let mut saved = BnSaved::default();
        batchnorm_forward(
            &mut out,
            x,
            shape,
            &vec![1.0; c],
            &vec![0.0; c],
            rm,
            rv,
            mode,
            &mut saved,
        );
        out
    }

    #[test]
    fn train_normalises_and_updates_running_stats_like_pytorch() {
        // One channel, values 1..4 over batch 2 x spatial 2: mean 2.5, biased var 1.25,
        // unbiased var 5/3.
        let shape = BnShape {
            batch: 2,
            channels: 1,
            spatial: 2,
        };
        let (mut rm, mut rv) = ([0.0], [1.0]);
        let out = run(&[1.0, 2.0, 3.0, 4.0], shape, Mode::Train, &mut rm, &mut rv);
        let r = 1.0 / (1.25f32 + BN_EPS).sqrt();
        assert!((out[0] + 1.5 * r).abs() < 1e-6 && (out[3] - 1.5 * r).abs() < 1e-6);
        assert!((rm[0] - 0.25).abs() < 1e-7);
        assert!((rv[0] - (0.9 + 0.1 * 5.0 / 3.0)).abs() < 1e-6);
    }

    #[test]
    fn calibration_sets_running_stats_to_the_average_of_the_batches() {
        // Whatever the running statistics were, after calibration batches 0..3 they are the
        // plain averages of the three batches' means and unbiased variances.
        let shape = BnShape {
            batch: 2,
            channels: 1,
            spatial: 1,
        };
        let batches = [[1.0, 3.0], [0.0, 4.0], [5.0, 6.0]];
        let (mut rm, mut rv) = ([100.0], [-7.0]);
        let mut train_out = None;
        for (t, x) in batches.iter().enumerate() {
            let out = run(x, shape, Mode::Calibrate(t as u32), &mut rm, &mut rv);
            if t == 0 {
                let (mut m2, mut v2) = ([0.0], [1.0]);
                train_out = Some(run(x, shape, Mode::Train, &mut m2, &mut v2));
                assert_eq!(Some(out), train_out, "calibration normalises like training");
            }
        }
        let means = [2.0, 2.0, 5.5];
        let vars = [2.0, 8.0, 0.5]; // unbiased, n = 2
        assert!(
            (rm[0] - means.iter().sum::<f32>() / 3.0).abs() < 1e-6,
            "{rm:?}"
        );
        assert!(
            (rv[0] - vars.iter().sum::<f32>() / 3.0).abs() < 1e-6,
            "{rv:?}"
        );
        assert!(train_out.is_some());
    }

    #[test]
    fn eval_uses_running_stats() {
        let shape = BnShape {
            batch: 1,
            channels: 2,
            spatial: 2,
        };
        let (mut rm, mut rv) = ([1.0, -1.0], [4.0, 0.25]);
        let out = run(&[3.0, 1.0, 0.0, -1.0], shape, Mode::Eval, &mut rm, &mut rv);
        let want = [
            2.0 / (4.0f32 + BN_EPS).sqrt(),
            0.0,
            1.0 / (0.25f32 + BN_EPS).sqrt(),
            0.0,
        ];
        assert!(
            out.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
            "{out:?}"
        );
        assert_eq!((rm, rv), ([1.0, -1.0], [4.0, 0.25]));
    }

    #[test]
    fn train_backward_of_the_sum_is_zero() {
        // sum(y) does not depend on x in training (the mean is subtracted): dx = 0.
        let shape = BnShape {
            batch: 3,
            channels: 2,
            spatial: 3,
        };
        let x: Vec<f32> = (0..18).map(|i| ((i * 7) % 11) as f32 * 0.3).collect();
        let (mut rm, mut rv) = ([0.0; 2], [1.0; 2]);
        let mut out = vec![0.0; 18];
        let mut saved = BnSaved::default();
        let g = [1.5, 0.5];
        batchnorm_forward(
            &mut out,
            &x,
            shape,
            &g,
            &[0.0; 2],
            &mut rm,
            &mut rv,
            Mode::Train,
            &mut saved,
        );
        let mut d = vec![1.0; 18];
        let (mut dg, mut db) = ([0.0; 2], [0.0; 2]);
        batchnorm_backward(&mut d, &x, shape, &g, &saved, &mut dg, &mut db);
        assert!(d.iter().all(|v| v.abs() < 1e-5), "{d:?}");
        assert_eq!(db, [9.0, 9.0]);
        assert!(dg.iter().all(|v| v.abs() < 1e-5));
    }

    /// The fused passes give the separate passes' values bit for bit, for every activation,
    /// in training and evaluation.
    #[test]
    fn fused_activation_passes_equal_the_separate_ones() {
        use crate::nn::activation::{activation_backward, activation_forward};
        let shape = BnShape {
            batch: 3,
            channels: 4,
            spatial: 37,
        };
        let val =
            |i: usize, seed: usize| (((i * 7919 + seed * 104_729) % 1000) as f32) / 250.0 - 2.0;
        let x: Vec<f32> = (0..shape.len()).map(|i| val(i, 1)).collect();
        let dy: Vec<f32> = (0..shape.len()).map(|i| val(i, 2)).collect();
        let gamma = [0.5, 1.5, -0.7, 1.0];
        let beta = [0.1, -0.2, 0.3, 0.0];
        for act in [
            Activation::Identity,
            Activation::Relu,
            Activation::LeakyRelu,
            Activation::Occupancy,
            Activation::Sigmoid,
            Activation::Tanh,
        ] {
            for mode in [Mode::Train, Mode::Eval] {
                let fwd = |fused: bool| {
                    let (mut rm, mut rv) = ([0.1; 4], [1.2; 4]);
                    let mut out = vec![0.0; x.len()];
                    let mut saved = BnSaved::default();
                    if fused {
                        batchnorm_activation_forward(
                            &mut out, &x, shape, &gamma, &beta, &mut rm, &mut rv, mode, &mut saved,
                            act,
                        );
                    } else {
                        batchnorm_forward(
                            &mut out, &x, shape, &gamma, &beta, &mut rm, &mut rv, mode, &mut saved,
                        );
                        activation_forward(act, &mut out);
                    }
                    (out, saved, rm, rv)
                };
                let (out, saved, rm, rv) = fwd(true);
                let (out2, saved2, rm2, rv2) = fwd(false);
                let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&out), bits(&out2), "{act:?} {mode:?} forward");
                assert_eq!(
                    (saved.clone(), bits(&rm), bits(&rv)),
                    (saved2, bits(&rm2), bits(&rv2))
                );
                let bwd = |fused: bool| {
                    let mut d = dy.clone();
                    let (mut dg, mut db) = ([0.25; 4], [-0.5; 4]);
                    if fused {
                        batchnorm_activation_backward(
                            &mut d, &x, shape, &gamma, &saved, &mut dg, &mut db, act, &out,
                        );
                    } else {
                        activation_backward(act, &mut d, &out);
                        batchnorm_backward(&mut d, &x, shape, &gamma, &saved, &mut dg, &mut db);
                    }
                    (bits(&d), bits(&dg), bits(&db))
                };
                assert_eq!(bwd(true), bwd(false), "{act:?} {mode:?} backward");
            }
        }
    }
}
