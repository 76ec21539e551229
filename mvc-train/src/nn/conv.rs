//! Convolution 3x3 (2-D) and 3x3x3 (3-D), stride 1, padding 1, one image at a time, by
//! im2col and one GEMM per slab of output planes.
//!
//! Shapes: input `(cin, depth, side, side)` (`depth = 1` for 2-D), output
//! `(cout, depth, side, side)`, weight `(cout, cin, [3,] 3, 3)` = a row-major
//! `(cout, cin kd 9)` matrix, bias `(cout,)`. With `X` the column matrix of a slab
//! ([`crate::nn::im2col`]) and `W` the weight matrix:
//! - forward: `out_slab = W X + b`
//! - backward: 1. `db += sum over positions of dout`, 2. `dW += dout_slab X^T`,
//!   3. `dX = W^T dout_slab`, `d_input += col2im(dX)`.
//!
//! When `cout < cin` (the decoder's last layer, 8 -> 1 channels) the layer runs in its
//! *adjoint form*, whose column matrices have `cout kd 9` rows instead of `cin kd 9` (27 instead
//! of 216 there): with `F` the weight permuted to `(cout kd 9, cin)` with flipped taps,
//! `F[co, u][ci] = W[co][ci][last - u]` (a flipped tap reads at the opposite offset),
//! - forward: `T = F x` (`(cout kd 9, positions)`), `out = b + col2im(T)`
//! - backward: `E = im2col(dout)`, `d_input = F^T E`, `dF += E x^T` (permuted back into `dW`).
//!
//! The adjoint form computes the same sums as the plain one. On the paper's networks it took
//! one training step's networks (`cargo bench --bench nets -- nets/step`, shared machine)
//! from about 161 ms to about 69 ms: the plain form's im2col/col2im of 216 rows and its
//! 1-row products were a quarter of the step (`perf record`).
//!
//! Where the CPU has AVX-512F (or AVX2 and FMA), that layer at the paper's size (8 -> 1
//! channels at 32^3) runs the direct kernel of [`super::conv_direct`] instead, with fused
//! multiply-adds and no column matrix: on an AVX-512 machine, 8 images, one thread, forward
//! 3.00 against 4.12 ms of CPU and backward 1.44 against 3.62 ms for this form; on an AVX2
//! one (Zen 3), forward 4.3 against 8.2 ms and backward 5.1 against 9.6 ms, interleaved
//! (`layer_profile`, docs/TRAINING.md; the forward rows include the sigmoid). A direct form in
//! portable loops (x86-64-v3, unfused multiplies and adds) had been slower than this one
//! (forward 2.44 against 1.99 ms, backward 5.3 against 4.5 ms, CHANGELOG.md).
//!
//! A 3-D input is processed in slabs of whole planes so that the column matrices stay under
//! [`SLAB_VALUES`] floats (in L2 cache); they are recomputed in the backward instead of kept.

use super::Scratch;
use super::conv_direct as direct;
use super::conv2d_direct as direct2d;
use super::gemm::{View, gemm};
use super::im2col::{Patches, col2im_add, im2col};

/// Upper bound on one slab's column matrix (floats), unless a single plane needs more.
pub const SLAB_VALUES: usize = 1 << 17;

/// One convolution's sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Depth of input and output (1 for 2-D).
    pub depth: usize,
    /// Height and width of input and output.
    pub side: usize,
    /// Kernel depth: 1 (2-D, 3x3) or 3 (3-D, 3x3x3).
    pub kernel_depth: usize,
}

impl ConvShape {
    /// A 2-D 3x3 convolution on `size x size` images.
    pub fn conv2d(cin: usize, cout: usize, size: usize) -> ConvShape {
        ConvShape {
            cin,
            cout,
            depth: 1,
            side: size,
            kernel_depth: 1,
        }
    }

    /// A 3-D 3x3x3 convolution on `size^3` volumes.
    pub fn conv3d(cin: usize, cout: usize, size: usize) -> ConvShape {
        ConvShape {
            cin,
            cout,
            depth: size,
            side: size,
            kernel_depth: 3,
        }
    }

    /// Values per channel (input and output).
    pub fn volume(&self) -> usize {
        self.depth * self.side * self.side
    }

    /// Weight elements, `cout * cin * kd * 9`.
    pub fn weight_len(&self) -> usize {
        self.cout * self.cin * self.kernel_depth * 9
    }

    /// The slabs: `Patches` for consecutive ranges of output planes.
    fn slabs(&self) -> impl Iterator<Item = Patches> + '_ {
        let plane = self.side * self.side;
        let channels = if self.adjoint() { self.cout } else { self.cin };
        let rows = channels * self.kernel_depth * 9;
        let per = (SLAB_VALUES / (rows * plane).max(1)).clamp(1, self.depth.max(1));
        (0..self.depth).step_by(per).map(move |z0| Patches {
            channels,
            depth: self.depth,
            side: self.side,
            kernel_depth: self.kernel_depth,
            z0,
            z1: (z0 + per).min(self.depth),
        })
    }

    /// Whether the layer runs in its adjoint form (see the module docs).
    pub fn adjoint(&self) -> bool {
        self.cout < self.cin
    }

    /// Taps per channel pair, `kd 9`.
    fn taps(&self) -> usize {
        self.kernel_depth * 9
    }

    /// `F[co taps + u][ci] = W[co][ci][taps - 1 - u]` into `f` (`(cout taps, cin)`).
    fn flipped(&self, weight: &[f32], f: &mut [f32]) {
        let t = self.taps();
        for co in 0..self.cout {
            for ci in 0..self.cin {
                for u in 0..t {
                    f[(co * t + u) * self.cin + ci] = weight[(co * self.cin + ci) * t + t - 1 - u];
                }
            }
        }
    }

    fn check(&self, input: usize, out: usize, weight: usize, bias: usize) {
        assert!(
            input == self.cin * self.volume()
                && out == self.cout * self.volume()
                && weight == self.weight_len()
                && bias == self.cout,
            "conv: slice lengths do not match {self:?}"
        );
    }
}

/// `out = conv(input, weight) + bias` for one image (see the module docs; the 8 -> 1 channel
/// layer at 32^3 runs [`direct`] where the CPU allows).
///
/// # Panics
/// If a slice's length does not match `shape`.
pub fn conv_forward(
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    shape.check(input.len(), out.len(), weight.len(), bias.len());
    if direct::runs(shape) {
        direct::forward(out, input, weight, bias);
        return;
    }
    if direct2d::runs(shape) {
        direct2d::forward(out, input, weight, bias, shape);
        return;
    }
    forward_gemm(out, input, weight, bias, shape, scratch);
}

/// The GEMM form of [`conv_forward`] for every shape.
fn forward_gemm(
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    let vol = shape.volume();
    let plane = shape.side * shape.side;
    for (row, &b) in out.chunks_exact_mut(vol.max(1)).zip(bias) {
        row.fill(b);
    }
    if shape.adjoint() {
        let (cin, t) = (shape.cin, shape.taps());
        for p in shape.slabs() {
            let (f, cols, _) = scratch.three(shape.weight_len(), p.rows() * p.cols(), 0);
            shape.flipped(weight, f);
            let x = View::strided(&input[p.z0 * plane..], cin, p.cols(), vol);
            gemm(cols, p.cols(), false, View::new(f, shape.cout * t, cin), x);
            col2im_add(out, cols, p);
        }
        return;
    }
    let w = View::new(weight, shape.cout, shape.cin * shape.kernel_depth * 9);
    for p in shape.slabs() {
        let (cols, _) = scratch.two(p.rows() * p.cols(), 0);
        im2col(cols, input, p);
        gemm(
            &mut out[p.z0 * plane..],
            vol,
            true,
            w,
            View::new(cols, p.rows(), p.cols()),
        );
    }
}

/// Backward pass for one image: `d_weight += ..`, `d_bias += ..` (accumulated), and, when
/// given, `d_input` overwritten with the gradient with respect to the input.
///
/// # Panics
/// If a slice's length does not match `shape`.
#[allow(clippy::too_many_arguments)]
pub fn conv_backward(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_bias: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    shape.check(input.len(), d_out.len(), weight.len(), d_bias.len());
    assert_eq!(d_weight.len(), weight.len(), "conv: d_weight length");
    let vol = shape.volume();
    // 1. db += sum of dout over positions.
    for (db, row) in d_bias.iter_mut().zip(d_out.chunks_exact(vol.max(1))) {
        *db += super::sum(row);
    }
    if direct::runs(shape) {
        direct::backward(d_input, d_weight, d_out, input, weight);
        return;
    }
    if direct2d::runs(shape) {
        direct2d::backward(d_input, d_weight, d_out, input, weight, shape, scratch);
        return;
    }
    backward_gemm(d_input, d_weight, d_out, input, weight, shape, scratch);
}

/// Steps 2-3 of [`conv_backward`] in the GEMM form, for every shape.
fn backward_gemm(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    let (vol, plane) = (shape.volume(), shape.side * shape.side);
    if shape.adjoint() {
        conv_backward_adjoint(d_input, d_weight, d_out, input, weight, shape, scratch);
        return;
    }
    let mut d_input = d_input;
    if let Some(d) = d_input.as_deref_mut() {
        assert_eq!(d.len(), input.len(), "conv: d_input length");
        d.fill(0.0);
    }
    let k = shape.cin * shape.kernel_depth * 9;
    let w = View::new(weight, shape.cout, k);
    for p in shape.slabs() {
        let len = p.rows() * p.cols();
        let (cols, dcols) = scratch.two(len, if d_input.is_some() { len } else { 0 });
        im2col(cols, input, p);
        let dout = View::strided(&d_out[p.z0 * plane..], shape.cout, p.cols(), vol);
        // 2. dW += dout X^T.
        gemm(
            d_weight,
            k,
            true,
            dout,
            View::new(cols, p.rows(), p.cols()).t(),
        );
        // 3. dX = W^T dout, scattered back.
        if let Some(d) = d_input.as_deref_mut() {
            gemm(dcols, p.cols(), false, w.t(), dout);
            col2im_add(d, dcols, p);
        }
    }
}

/// The backward of the adjoint form (after the bias gradient): `E = im2col(dout)`,
/// `d_input = F^T E`, `dF += E x^T`, then `dW[co][ci][taps - 1 - u] += dF[co, u][ci]`.
fn conv_backward_adjoint(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    let (cin, cout, t) = (shape.cin, shape.cout, shape.taps());
    let (vol, plane) = (shape.volume(), shape.side * shape.side);
    let mut d_input = d_input;
    let wl = shape.weight_len();
    for (i, p) in shape.slabs().enumerate() {
        let (fd, e, _) = scratch.three(2 * wl, p.rows() * p.cols(), 0);
        let (f, df) = fd.split_at_mut(wl);
        shape.flipped(weight, f);
        im2col(e, d_out, p);
        let ev = View::new(e, cout * t, p.cols());
        let x = View::strided(&input[p.z0 * plane..], cin, p.cols(), vol);
        gemm(df, cin, i > 0, ev, x.t());
        if let Some(d) = d_input.as_deref_mut() {
            assert_eq!(d.len(), input.len(), "conv: d_input length");
            gemm(
                &mut d[p.z0 * plane..],
                vol,
                false,
                View::new(f, cout * t, cin).t(),
                ev,
            );
        }
    }
    // The slabs' dF accumulated in scratch (first slab replaced it): add it into dW.
    let (fd, _, _) = scratch.three(2 * wl, 0, 0);
    let df = &fd[wl..];
    for co in 0..cout {
        for ci in 0..cin {
            for u in 0..t {
                d_weight[(co * cin + ci) * t + t - 1 - u] += df[(co * t + u) * cin + ci];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::testing::assert_close;

    #[test]
    fn identity_kernel_copies_the_input_in_every_slab() {
        // A 3-D conv whose only non-zero tap is the centre, weight 2, bias 1: out = 2 x + 1.
        let shape = ConvShape::conv3d(1, 1, 4);
        let x: Vec<f32> = (0..64).map(|i| i as f32).collect();
        let mut w = vec![0.0; 27];
        w[13] = 2.0;
        let mut out = vec![0.0; 64];
        conv_forward(&mut out, &x, &w, &[1.0], shape, &mut Scratch::default());
        assert!(out.iter().zip(&x).all(|(o, x)| *o == 2.0 * x + 1.0));
    }

    /// The direct 8 -> 1 layer ([`direct`]), each kernel this CPU has, against the GEMM form:
    /// forward, input and weight gradients agree to f32 rounding.
    #[test]
    fn the_direct_layer_equals_the_gemm_form() {
        let s = ConvShape::conv3d(direct::CIN, 1, direct::SIDE);
        let kernels = crate::nn::isa::Kernel::available();
        assert_eq!(direct::runs(s), !kernels.is_empty());
        if kernels.is_empty() {
            eprintln!("no AVX-512F or AVX2 here: the direct layer is not used, nothing to compare");
            return;
        }
        let val = crate::nn::testing::pattern;
        let x: Vec<f32> = (0..s.cin * s.volume()).map(|i| val(i, 1)).collect();
        let w: Vec<f32> = (0..s.weight_len()).map(|i| val(i, 2) * 0.1).collect();
        let dy: Vec<f32> = (0..s.volume()).map(|i| val(i, 3)).collect();
        let mut sc = Scratch::default();
        let mut want = vec![0.0; s.volume()];
        forward_gemm(&mut want, &x, &w, &[0.25], s, &mut sc);
        let (mut gx, mut gw) = (vec![f32::NAN; x.len()], vec![0.5; w.len()]);
        backward_gemm(Some(&mut gx), &mut gw, &dy, &x, &w, s, &mut sc);
        for &kernel in kernels {
            let mut got = vec![f32::NAN; s.volume()];
            direct::forward_on(kernel, &mut got, &x, &w, &[0.25]);
            assert_close(&got, &want, &format!("{kernel:?} forward"));
            let (mut dx, mut dw) = (vec![f32::NAN; x.len()], vec![0.5; w.len()]);
            direct::backward_on(kernel, Some(&mut dx), &mut dw, &dy, &x, &w);
            assert_close(&dx, &gx, &format!("{kernel:?} input gradient"));
            assert_close(&dw, &gw, &format!("{kernel:?} weight gradient"));
        }
    }

    /// The direct 2-D layers ([`direct2d`]), each kernel this CPU has, against the GEMM form,
    /// at the encoders' first three shapes and at one with a partial block of output channels
    /// and an odd input count; and the layer's own dispatch (`conv_forward`, `conv_backward`).
    #[test]
    fn the_direct_2d_layers_equal_the_gemm_form() {
        let kernels = crate::nn::isa::Kernel::available();
        for s in [
            ConvShape::conv2d(3, 8, 64),
            ConvShape::conv2d(8, 16, 32),
            ConvShape::conv2d(16, 32, 16),
            ConvShape::conv2d(3, 6, 32),
        ] {
            assert_eq!(direct2d::runs(s), !kernels.is_empty());
            if kernels.is_empty() {
                eprintln!("no AVX-512F or AVX2 here: the direct 2-D layers are not used");
                return;
            }
            let val = crate::nn::testing::pattern;
            let x: Vec<f32> = (0..s.cin * s.volume()).map(|i| val(i, 1)).collect();
            let w: Vec<f32> = (0..s.weight_len()).map(|i| val(i, 2) * 0.1).collect();
            let b: Vec<f32> = (0..s.cout).map(|i| val(i, 4)).collect();
            let dy: Vec<f32> = (0..s.cout * s.volume()).map(|i| val(i, 3)).collect();
            let mut sc = Scratch::default();
            let n = s.cout * s.volume();
            let mut want = vec![0.0; n];
            forward_gemm(&mut want, &x, &w, &b, s, &mut sc);
            let (mut gx, mut gw) = (vec![f32::NAN; x.len()], vec![0.5; w.len()]);
            backward_gemm(Some(&mut gx), &mut gw, &dy, &x, &w, s, &mut sc);
            for &kernel in kernels {
                let what = |part: &str| format!("{s:?} {kernel:?} {part}");
                let mut got = vec![f32::NAN; n];
                direct2d::forward_on(kernel, &mut got, &x, &w, &b, s);
                assert_close(&got, &want, &what("forward"));
                let (mut dx, mut dw) = (vec![f32::NAN; x.len()], vec![0.5; w.len()]);
                direct2d::backward_on(kernel, Some(&mut dx), &mut dw, &dy, &x, &w, s, &mut sc);
                assert_close(&dx, &gx, &what("input gradient"));
                assert_close(&dw, &gw, &what("weight gradient"));
                // Without an input gradient, the same weight gradient.
                let mut dw2 = vec![0.5; w.len()];
                direct2d::backward_on(kernel, None, &mut dw2, &dy, &x, &w, s, &mut sc);
                assert_eq!(dw, dw2, "{}", what("weight gradient without d_input"));
            }
            // The layer runs the best kernel, with the bias gradient beside it.
            let mut got = vec![f32::NAN; n];
            conv_forward(&mut got, &x, &w, &b, s, &mut sc);
            assert_close(&got, &want, "conv_forward");
            let mut db = vec![0.0; s.cout];
            let (mut dx, mut dw) = (vec![f32::NAN; x.len()], vec![0.5; w.len()]);
            conv_backward(Some(&mut dx), &mut dw, &mut db, &dy, &x, &w, s, &mut sc);
            assert_close(&dx, &gx, "conv_backward input gradient");
            assert_close(&dw, &gw, "conv_backward weight gradient");
        }
    }

    #[test]
    fn large_volumes_are_split_into_slabs() {
        let shape = ConvShape::conv3d(8, 1, 32);
        assert!(shape.adjoint());
        assert_eq!(shape.slabs().count(), 8); // 27 x 4 planes of 1024 per slab.
        assert_eq!(ConvShape::conv3d(16, 17, 32).slabs().count(), 32);
        assert_eq!(ConvShape::conv2d(3, 8, 64).slabs().count(), 1);
    }
}
