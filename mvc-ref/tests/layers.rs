//! Property suite of the trainer's layers (`mvc_train::nn`): every forward against the naive
//! `f64` reference of `mvc_ref::layers` (direct convolution loops, no im2col or GEMM), and
//! every backward against central finite differences of that reference.
//!
//! How the gradient checks work: for random small shapes and values in [-1, 1], a random
//! `r` defines the scalar `L = sum(r * out)`; the `f32` backward receives `d_out = r` and its
//! gradients with respect to the input and every parameter are compared with
//! `(L(p + h e_i) - L(p - h e_i)) / 2h` evaluated in `f64` on the reference, `h = 1e-6`. That
//! difference quotient is accurate to about `h^2 |L'''| + 1e-16 |L| / h`, below `1e-9` here:
//! the comparison measures the `f32` backward alone. An `f32` gradient entry is a sum of at
//! most a few hundred products of O(1) values, each rounded to 2^-24 relative, so its error
//! is below about `300 * 6e-8 = 2e-5` of the largest entry: the checks allow `1e-4 * (1 +
//! max |gradient|)` per tensor, five times that, yet a wrong index or a missing term (an
//! O(1) error in some entry) fails them. Where a layer has kinks (ReLU, max pool) the inputs
//! are kept `1e-3` away from them, far beyond `h`.

use std::ops::RangeInclusive;

use mvc_ref::layers as r;
use mvc_train::nn::*;
use proptest::prelude::*;
use proptest::test_runner::TestCaseError;

const H: f64 = 1e-6;
const GRAD_TOL: f64 = 1e-4;

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

fn values(n: usize) -> impl Strategy<Value = Vec<f32>> {
    prop::collection::vec(-1.0f32..1.0, n)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Compares the `f32` forward `got` with the `f64` reference `want`: both compute sums of at
/// most `terms` products of values in [-1, 1] (plus a bias), so the `f32` rounding error is
/// below `terms * 2^-24 * terms`; `1e-6 * terms` bounds it for the sizes here.
fn check_forward(got: &[f32], want: &[f64], terms: usize) -> Result<(), TestCaseError> {
    prop_assert_eq!(got.len(), want.len());
    let tol = 1e-6 * terms.max(1) as f64 + 1e-6;
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        prop_assert!(
            (f64::from(g) - w).abs() <= tol,
            "out[{}]: f32 {} reference {}",
            i,
            g,
            w
        );
    }
    Ok(())
}

/// Central differences of `loss` around `x0` at `coords` (all when `None`) against `analytic`.
fn check_grad(
    name: &str,
    analytic: &[f32],
    x0: &[f32],
    coords: Option<&[usize]>,
    loss: impl Fn(&[f64]) -> f64,
) -> Result<(), TestCaseError> {
    prop_assert_eq!(analytic.len(), x0.len(), "{} length", name);
    let x = f64s(x0);
    let all: Vec<usize> = (0..x.len()).collect();
    let coords = coords.unwrap_or(&all);
    let fd: Vec<f64> = coords
        .iter()
        .map(|&i| {
            let (mut p, mut m) = (x.clone(), x.clone());
            p[i] += H;
            m[i] -= H;
            (loss(&p) - loss(&m)) / (2.0 * H)
        })
        .collect();
    let scale = 1.0 + fd.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (&i, &f) in coords.iter().zip(&fd) {
        let a = f64::from(analytic[i]);
        prop_assert!(
            (a - f).abs() <= GRAD_TOL * scale,
            "d{}[{}]: analytic {} finite difference {}",
            name,
            i,
            a,
            f
        );
    }
    Ok(())
}

type Case<S> = (S, Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);

/// A convolution case: shape, input, weight, bias and the loss weights `r`.
fn conv_case(
    cin: RangeInclusive<usize>,
    cout: RangeInclusive<usize>,
    side: RangeInclusive<usize>,
    kd: usize,
) -> impl Strategy<Value = Case<ConvShape>> {
    (cin, cout, side).prop_flat_map(move |(ci, co, s)| {
        let shape = if kd == 1 {
            ConvShape::conv2d(ci, co, s)
        } else {
            ConvShape::conv3d(ci, co, s)
        };
        (
            Just(shape),
            values(ci * shape.volume()),
            values(shape.weight_len()),
            values(co),
            values(co * shape.volume()),
        )
    })
}

fn conv_ref(s: ConvShape, x: &[f64], w: &[f64], b: &[f64]) -> Vec<f64> {
    r::conv(x, w, b, s.cin, s.cout, s.depth, s.side, s.kernel_depth)
}

/// Restricts `coords` (arbitrary indices) to a tensor of `len`.
fn within(coords: Option<&[usize]>, len: usize) -> Option<Vec<usize>> {
    coords.map(|c| c.iter().map(|i| i % len).collect())
}

/// Forward against the direct convolution, then the backward at `coords`.
fn check_conv_all(c: &Case<ConvShape>, coords: Option<&[usize]>) -> Result<(), TestCaseError> {
    let (s, x, w, b, _) = c;
    let mut out = vec![f32::NAN; s.cout * s.volume()];
    conv_forward(&mut out, x, w, b, *s, &mut Scratch::new());
    check_forward(
        &out,
        &conv_ref(*s, &f64s(x), &f64s(w), &f64s(b)),
        27 * s.cin,
    )?;
    check_conv_backward(c, coords)
}

fn check_conv_backward(c: &Case<ConvShape>, coords: Option<&[usize]>) -> Result<(), TestCaseError> {
    let (s, x, w, b, rr) = c;
    let s = *s;
    let (mut dx, mut dw, mut db) = (
        vec![f32::NAN; x.len()],
        vec![0.0; w.len()],
        vec![0.0; b.len()],
    );
    conv_backward(
        Some(&mut dx),
        &mut dw,
        &mut db,
        rr,
        x,
        w,
        s,
        &mut Scratch::new(),
    );
    let (xf, wf, bf, rf) = (f64s(x), f64s(w), f64s(b), f64s(rr));
    let (cx, cw) = (within(coords, x.len()), within(coords, w.len()));
    check_grad("input", &dx, x, cx.as_deref(), |v| {
        dot(&conv_ref(s, v, &wf, &bf), &rf)
    })?;
    check_grad("weight", &dw, w, cw.as_deref(), |v| {
        dot(&conv_ref(s, &xf, v, &bf), &rf)
    })?;
    check_grad("bias", &db, b, None, |v| {
        dot(&conv_ref(s, &xf, &wf, v), &rf)
    })
}

/// A transposed-convolution case.
fn ct_case(
    cin: RangeInclusive<usize>,
    cout: RangeInclusive<usize>,
    side: RangeInclusive<usize>,
) -> impl Strategy<Value = Case<ConvTransposeShape>> {
    (cin, cout, side).prop_flat_map(|(cin, cout, side)| {
        let s = ConvTransposeShape { cin, cout, side };
        (
            Just(s),
            values(s.input_len()),
            values(s.weight_len()),
            values(cout),
            values(s.output_len()),
        )
    })
}

fn ct_ref(s: ConvTransposeShape, x: &[f64], w: &[f64], b: &[f64]) -> Vec<f64> {
    r::conv_transpose(x, w, b, s.cin, s.cout, s.side)
}

fn check_ct_backward(
    c: &Case<ConvTransposeShape>,
    coords: Option<&[usize]>,
) -> Result<(), TestCaseError> {
    let (s, x, w, b, rr) = c;
    let s = *s;
    let (mut dx, mut dw, mut db) = (
        vec![f32::NAN; x.len()],
        vec![0.0; w.len()],
        vec![0.0; b.len()],
    );
    conv_transpose_backward(
        Some(&mut dx),
        &mut dw,
        &mut db,
        rr,
        x,
        w,
        s,
        &mut Scratch::new(),
    );
    let (xf, wf, bf, rf) = (f64s(x), f64s(w), f64s(b), f64s(rr));
    let (cx, cw) = (within(coords, x.len()), within(coords, w.len()));
    check_grad("input", &dx, x, cx.as_deref(), |v| {
        dot(&ct_ref(s, v, &wf, &bf), &rf)
    })?;
    check_grad("weight", &dw, w, cw.as_deref(), |v| {
        dot(&ct_ref(s, &xf, v, &bf), &rf)
    })?;
    check_grad("bias", &db, b, None, |v| dot(&ct_ref(s, &xf, &wf, v), &rf))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The im2col + GEMM 2-D convolution equals the direct one.
    #[test]
    fn conv2d_forward_matches_direct((s, x, w, b, _) in conv_case(1..=4, 1..=4, 1..=7, 1)) {
        let mut out = vec![f32::NAN; s.cout * s.volume()];
        conv_forward(&mut out, &x, &w, &b, s, &mut Scratch::new());
        check_forward(&out, &conv_ref(s, &f64s(&x), &f64s(&w), &f64s(&b)), 9 * s.cin)?;
    }

    /// The slab-wise 3-D convolution equals the direct one.
    #[test]
    fn conv3d_forward_matches_direct((s, x, w, b, _) in conv_case(1..=3, 1..=3, 1..=5, 3)) {
        let mut out = vec![f32::NAN; s.cout * s.volume()];
        conv_forward(&mut out, &x, &w, &b, s, &mut Scratch::new());
        check_forward(&out, &conv_ref(s, &f64s(&x), &f64s(&w), &f64s(&b)), 27 * s.cin)?;
    }

    /// The transposed convolution (GEMM + col2vol) equals the direct scatter.
    #[test]
    fn conv_transpose_forward_matches_direct((s, x, w, b, _) in ct_case(1..=3, 1..=3, 1..=4)) {
        let mut out = vec![f32::NAN; s.output_len()];
        conv_transpose_forward(&mut out, &x, &w, &b, s, &mut Scratch::new());
        check_forward(&out, &ct_ref(s, &f64s(&x), &f64s(&w), &f64s(&b)), 8 * s.cin)?;
    }

    /// 2-D convolution backward (input, weight, bias) against finite differences.
    #[test]
    fn conv2d_backward_matches_finite_differences(c in conv_case(1..=2, 1..=2, 1..=4, 1)) {
        check_conv_backward(&c, None)?;
    }

    /// 3-D convolution backward against finite differences.
    #[test]
    fn conv3d_backward_matches_finite_differences(c in conv_case(1..=2, 1..=2, 1..=3, 3)) {
        check_conv_backward(&c, None)?;
    }

    /// Transposed convolution backward against finite differences.
    #[test]
    fn conv_transpose_backward_matches_finite_differences(c in ct_case(1..=2, 1..=2, 1..=3)) {
        check_ct_backward(&c, None)?;
    }

    /// Linear forward against the reference and backward against finite differences.
    #[test]
    fn linear_matches_reference_and_finite_differences(
        (shape, x, w, b, rr) in (1usize..=4, 1usize..=6, 1usize..=5).prop_flat_map(|(batch, inputs, outputs)| {
            let s = LinearShape { batch, inputs, outputs };
            (Just(s), values(batch * inputs), values(outputs * inputs), values(outputs), values(batch * outputs))
        })
    ) {
        let LinearShape { inputs, outputs, .. } = shape;
        let mut out = vec![f32::NAN; rr.len()];
        linear_forward(&mut out, &x, &w, &b, shape);
        let (xf, wf, bf, rf) = (f64s(&x), f64s(&w), f64s(&b), f64s(&rr));
        check_forward(&out, &r::linear(&xf, &wf, &bf, inputs, outputs), inputs)?;
        let (mut dx, mut dw, mut db) = (vec![f32::NAN; x.len()], vec![0.0; w.len()], vec![0.0; b.len()]);
        linear_backward(Some(&mut dx), &mut dw, &mut db, &rr, &x, &w, shape);
        check_grad("input", &dx, &x, None, |v| dot(&r::linear(v, &wf, &bf, inputs, outputs), &rf))?;
        check_grad("weight", &dw, &w, None, |v| dot(&r::linear(&xf, v, &bf, inputs, outputs), &rf))?;
        check_grad("bias", &db, &b, None, |v| dot(&r::linear(&xf, &wf, v, inputs, outputs), &rf))?;
    }

    /// Max pooling against the reference and finite differences (windows whose two largest
    /// values are closer than 1e-3 are skipped: there the max is not differentiable).
    #[test]
    fn maxpool_matches_reference_and_finite_differences(
        (planes, side, x, rr) in (1usize..=3, 1usize..=3)
            .prop_flat_map(|(p, h)| (Just(p), Just(2 * h), values(p * 4 * h * h), values(p * h * h)))
    ) {
        let h = side / 2;
        for o in 0..rr.len() {
            let (p, y, xx) = (o / (h * h), (o / h) % h, o % h);
            let base = p * side * side + 2 * y * side + 2 * xx;
            let mut win = [x[base], x[base + 1], x[base + side], x[base + side + 1]];
            win.sort_by(|a, b| b.total_cmp(a));
            prop_assume!(win[0] - win[1] > 1e-3);
        }
        let mut out = vec![f32::NAN; rr.len()];
        maxpool2_forward(&mut out, &x, planes, side);
        check_forward(&out, &r::maxpool2(&f64s(&x), planes, side), 0)?;
        let mut dx = vec![f32::NAN; x.len()];
        maxpool2_backward(&mut dx, &rr, &x, planes, side);
        let rf = f64s(&rr);
        check_grad("input", &dx, &x, None, |v| dot(&r::maxpool2(v, planes, side), &rf))?;
    }

    /// Batch norm in training: normalisation, PyTorch's running-statistics update (momentum
    /// 0.1, unbiased variance), and the backward through the batch statistics. Channels with
    /// a batch variance under 0.05 are skipped (the gradient grows as 1 / std^3 there, and
    /// the f32 forward's own cancellation would dominate the comparison).
    #[test]
    fn batchnorm_train_matches_reference_and_finite_differences(
        (shape, x, g, b, rr) in (1usize..=3, 1usize..=3, 1usize..=4).prop_flat_map(|(batch, channels, spatial)| {
            let s = BnShape { batch, channels, spatial };
            (Just(s), values(s.len()), values(channels), values(channels), values(s.len()))
        })
    ) {
        let BnShape { channels: c, spatial: sp, .. } = shape;
        prop_assume!(shape.count() >= 2);
        let xf = f64s(&x);
        for ch in 0..c {
            prop_assume!(r::batch_stats(&xf, ch, c, sp).1 > 0.05);
        }
        let (mut rm, mut rv) = (vec![0.5f32; c], vec![2.0f32; c]);
        let mut out = vec![f32::NAN; x.len()];
        let mut saved = BnSaved::default();
        batchnorm_forward(&mut out, &x, shape, &g, &b, &mut rm, &mut rv, Mode::Train, &mut saved);
        let (gf, bf, rf) = (f64s(&g), f64s(&b), f64s(&rr));
        let eps = f64::from(BN_EPS);
        // Normalised values are O(1 / std) <= 4.5: allow that many more rounding steps.
        check_forward(&out, &r::batchnorm(&xf, &gf, &bf, c, sp, None, eps), 8)?;
        for ch in 0..c {
            let (mean, var) = r::batch_stats(&xf, ch, c, sp);
            let n = shape.count() as f64;
            prop_assert!((f64::from(rm[ch]) - (0.9 * 0.5 + 0.1 * mean)).abs() < 1e-6);
            prop_assert!((f64::from(rv[ch]) - (0.9 * 2.0 + 0.1 * var * n / (n - 1.0))).abs() < 1e-5);
        }
        let mut d = rr.clone();
        let (mut dg, mut db) = (vec![0.0; c], vec![0.0; c]);
        batchnorm_backward(&mut d, &x, shape, &g, &saved, &mut dg, &mut db);
        check_grad("input", &d, &x, None, |v| dot(&r::batchnorm(v, &gf, &bf, c, sp, None, eps), &rf))?;
        check_grad("gamma", &dg, &g, None, |v| dot(&r::batchnorm(&xf, v, &bf, c, sp, None, eps), &rf))?;
        check_grad("beta", &db, &b, None, |v| dot(&r::batchnorm(&xf, &gf, v, c, sp, None, eps), &rf))?;
    }

    /// Batch norm in evaluation: running statistics normalise (any batch size, even 1),
    /// are left unchanged, and the backward treats them as constants.
    #[test]
    fn batchnorm_eval_matches_reference_and_finite_differences(
        (shape, x, g, b, rr, m, v) in (1usize..=3, 1usize..=3, 1usize..=4).prop_flat_map(|(batch, channels, spatial)| {
            let s = BnShape { batch, channels, spatial };
            let var = prop::collection::vec(0.1f32..2.0, channels);
            (Just(s), values(s.len()), values(channels), values(channels), values(s.len()), values(channels), var)
        })
    ) {
        let BnShape { channels: c, spatial: sp, .. } = shape;
        let (mut rm, mut rv) = (m.clone(), v.clone());
        let mut out = vec![f32::NAN; x.len()];
        let mut saved = BnSaved::default();
        batchnorm_forward(&mut out, &x, shape, &g, &b, &mut rm, &mut rv, Mode::Eval, &mut saved);
        prop_assert!(rm == m && rv == v, "eval leaves running statistics");
        let (xf, gf, bf, rf, mf, vf) = (f64s(&x), f64s(&g), f64s(&b), f64s(&rr), f64s(&m), f64s(&v));
        let eps = f64::from(BN_EPS);
        let run = Some((&mf[..], &vf[..]));
        check_forward(&out, &r::batchnorm(&xf, &gf, &bf, c, sp, run, eps), 8)?;
        let mut d = rr.clone();
        let (mut dg, mut db) = (vec![0.0; c], vec![0.0; c]);
        batchnorm_backward(&mut d, &x, shape, &g, &saved, &mut dg, &mut db);
        check_grad("input", &d, &x, None, |u| dot(&r::batchnorm(u, &gf, &bf, c, sp, run, eps), &rf))?;
        check_grad("gamma", &dg, &g, None, |u| dot(&r::batchnorm(&xf, u, &bf, c, sp, run, eps), &rf))?;
        check_grad("beta", &db, &b, None, |u| dot(&r::batchnorm(&xf, &gf, u, c, sp, run, eps), &rf))?;
    }

    /// Every activation's backward (computed from its output) against finite differences of
    /// its `f64` definition, inputs in [-4, 4] kept 1e-3 from ReLU's and LeakyReLU's kink.
    #[test]
    fn activations_match_finite_differences(
        kind in 0usize..6,
        y in prop::collection::vec(-4.0f32..4.0, 1..40),
        rr in prop::collection::vec(-1.0f32..1.0, 40),
    ) {
        use mvc_infer::arch::Activation::*;
        let act = [Identity, Relu, LeakyRelu, Occupancy, Sigmoid, Tanh][kind];
        prop_assume!(y.iter().all(|v| v.abs() > 1e-3));
        let f = |v: f64| match act {
            Identity => v,
            Relu => v.max(0.0),
            LeakyRelu => if v > 0.0 { v } else { 0.2 * v },
            Occupancy => (v.tanh() + 1.0) / 2.0,
            Sigmoid => 1.0 / (1.0 + (-v).exp()),
            Tanh => v.tanh(),
        };
        let rr = &rr[..y.len()];
        let mut out = y.clone();
        activation_forward(act, &mut out);
        let want: Vec<f64> = y.iter().map(|&v| f(f64::from(v))).collect();
        check_forward(&out, &want, 1)?;
        let mut d = rr.to_vec();
        activation_backward(act, &mut d, &out);
        let rf = f64s(rr);
        check_grad("input", &d, &y, None, |v| v.iter().zip(&rf).map(|(&v, r)| f(v) * r).sum())?;
    }

    /// Softmax against the reference and finite differences.
    #[test]
    fn softmax_matches_reference_and_finite_differences(
        (k, z, rr) in (1usize..=8, 1usize..=3)
            .prop_flat_map(|(k, rows)| (Just(k), prop::collection::vec(-5.0f32..5.0, k * rows), values(k * rows)))
    ) {
        let mut p = vec![f32::NAN; z.len()];
        softmax_forward(&mut p, &z, k);
        check_forward(&p, &r::softmax(&f64s(&z), k), k)?;
        let mut dz = vec![f32::NAN; z.len()];
        softmax_backward(&mut dz, &rr, &p, k);
        let rf = f64s(&rr);
        check_grad("logits", &dz, &z, None, |v| dot(&r::softmax(v, k), &rf))?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3))]

    /// Shapes large enough that the 3-D convolution works in several slabs, forward against
    /// the direct convolution and backward at 24 random coordinates per tensor: 8 -> 1 or 2
    /// channels run the adjoint form (27 or 54 rows x 20^2 columns, several planes a slab).
    /// Few cases: each difference is a 3.5-7 M multiply-add reference run.
    #[test]
    fn conv3d_adjoint_in_slabs_matches_reference(
        c in conv_case(8..=8, 1..=2, 20..=20, 3),
        coords in prop::collection::vec(0usize..1_000_000, 24),
    ) {
        check_conv_all(&c, Some(&coords))?;
    }

    /// The plain form in several slabs: 8 -> 9 channels, 216 rows x 18^2 columns exceed the
    /// slab budget, one plane a slab; 8 coordinates per tensor (each difference is an 11 M
    /// multiply-add reference run).
    #[test]
    fn conv3d_plain_in_slabs_matches_reference(
        c in conv_case(8..=8, 9..=9, 18..=18, 3),
        coords in prop::collection::vec(0usize..1_000_000, 8),
    ) {
        prop_assert!(!c.0.adjoint());
        check_conv_all(&c, Some(&coords))?;
    }

    /// The transposed convolution in several slabs (8 x 64 rows x 12^2 columns per input
    /// plane exceeds the slab budget), forward and backward at random coordinates.
    #[test]
    fn conv_transpose_in_slabs_matches_reference(
        c in ct_case(2..=2, 8..=8, 12..=12),
        coords in prop::collection::vec(0usize..1_000_000, 24),
    ) {
        let (s, x, w, b, _) = &c;
        let mut out = vec![f32::NAN; s.output_len()];
        conv_transpose_forward(&mut out, x, w, b, *s, &mut Scratch::new());
        check_forward(&out, &ct_ref(*s, &f64s(x), &f64s(w), &f64s(b)), 8 * s.cin)?;
        check_ct_backward(&c, Some(&coords))?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1))]

    /// The layers that run direct AVX-512 or AVX2 kernels where the CPU has them (the GEMM
    /// form elsewhere), at their paper sizes: the shape network's three largest
    /// (`conv_direct`, `conv_transpose_direct`'s 16 -> 8 and, with AVX2, 32 -> 16) and the
    /// encoders' first three (`conv2d_direct`: 3 -> 8 at 64^2, 8 -> 16 at 32^2, 16 -> 32 at
    /// 16^2). Forward against the reference everywhere, backward at 6 random coordinates per
    /// tensor (each difference is a 7 M (conv3d), 34 M (transposed) or 1-2 M (2-D) multiply-add
    /// reference run).
    #[test]
    fn the_direct_layers_match_the_reference(
        c in conv_case(8..=8, 1..=1, 32..=32, 3),
        t in ct_case(16..=16, 8..=8, 16..=16),
        t2 in ct_case(32..=32, 16..=16, 8..=8),
        e0 in conv_case(3..=3, 8..=8, 64..=64, 1),
        e1 in conv_case(8..=8, 16..=16, 32..=32, 1),
        e2 in conv_case(16..=16, 32..=32, 16..=16, 1),
        coords in prop::collection::vec(0usize..1_000_000, 6),
    ) {
        check_conv_all(&c, Some(&coords))?;
        check_conv_all(&e0, Some(&coords))?;
        check_conv_all(&e1, Some(&coords))?;
        check_conv_all(&e2, Some(&coords))?;
        for t in [&t, &t2] {
            let (s, x, w, b, _) = t;
            let mut out = vec![f32::NAN; s.output_len()];
            conv_transpose_forward(&mut out, x, w, b, *s, &mut Scratch::new());
            check_forward(&out, &ct_ref(*s, &f64s(x), &f64s(w), &f64s(b)), 8 * s.cin)?;
            check_ct_backward(t, Some(&coords))?;
        }
    }
}
