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
//! A 3-D input is processed in slabs of whole planes so that the column matrices stay under
//! [`SLAB_VALUES`] floats (in L2 cache); they are recomputed in the backward instead of kept.

use super::Scratch;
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

    /// Whether the layer runs in its direct form (see the module docs): 3-D with at most
    /// [`DIRECT_MAX_COUT`] output channels.
    pub fn direct(&self) -> bool {
        self.kernel_depth == 3 && self.cout <= DIRECT_MAX_COUT && self.volume() > 0
    }

    /// Floats of `channels` channels zero-padded by one on every side,
    /// `(channels, depth + 2, side + 2, side + 2)`.
    fn padded_len(&self, channels: usize) -> usize {
        channels * (self.depth + 2) * (self.side + 2) * (self.side + 2)
    }

    /// Copies `channels` channels of `src` (`(channels, depth, side, side)`) into `dst`,
    /// zero-padded by one on every side (`dst[c][z + 1][y + 1][x + 1] = src[c][z][y][x]`).
    fn pad(&self, dst: &mut [f32], src: &[f32], channels: usize) {
        let (depth, side, len) = (self.depth, self.side, self.side + 2);
        let planes = dst[..self.padded_len(channels)].chunks_exact_mut(len * len);
        for (i, plane) in planes.enumerate() {
            let z = i % (depth + 2);
            if z == 0 || z == depth + 1 {
                plane.fill(0.0);
                continue;
            }
            let src = &src[((i / (depth + 2)) * depth + z - 1) * side * side..][..side * side];
            plane[..len].fill(0.0);
            plane[(side + 1) * len..].fill(0.0);
            let rows = plane[len..(side + 1) * len].chunks_exact_mut(len);
            for (d, s) in rows.zip(src.chunks_exact(side)) {
                d[0] = 0.0;
                d[1..=side].copy_from_slice(s);
                d[side + 1] = 0.0;
            }
        }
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

/// `out = conv(input, weight) + bias` for one image (see the module docs).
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
    if shape.direct() {
        let plane = shape.side * (shape.side + 2);
        let (padded, acc) = scratch.two(shape.padded_len(shape.cin), plane);
        shape.pad(padded, input, shape.cin);
        direct_forward(out, padded, weight, bias, shape, acc);
    } else {
        conv_forward_gemm(out, input, weight, bias, shape, scratch);
    }
}

/// The forward by im2col (or col2im) and GEMMs, plain or adjoint form.
fn conv_forward_gemm(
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
    // 1. db += sum of dout over positions.
    for (db, row) in d_bias
        .iter_mut()
        .zip(d_out.chunks_exact(shape.volume().max(1)))
    {
        *db += row.iter().sum::<f32>();
    }
    if shape.direct() {
        conv_backward_direct(d_input, d_weight, d_out, input, weight, shape, scratch);
    } else {
        conv_backward_gemm(d_input, d_weight, d_out, input, weight, shape, scratch);
    }
}

/// The backward by im2col and GEMMs after the bias gradient, plain or adjoint form.
fn conv_backward_gemm(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvShape,
    scratch: &mut Scratch,
) {
    let vol = shape.volume();
    let plane = shape.side * shape.side;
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

/// The direct form applies to 3-D layers with at most this many output channels.
pub const DIRECT_MAX_COUT: usize = 2;

/// One kernel plane on one output plane: `acc[j] += sum over (dy, dx) of
/// w[3 dy + dx] src[j + dy len + dx]` for `j < acc.len()`, separate multiplies and adds, each
/// kernel row's three products summed first. With `src` a padded input plane (row stride
/// `len = side + 2`) and `j = y len + x`, that is the plane's contribution to output `(y, x)`
/// for `x < side` (`x = side, side + 1` are padding, computed and discarded).
#[inline(always)]
fn taps9(acc: &mut [f32], w: &[f32], src: &[f32], len: usize) {
    let n = acc.len();
    let w: &[f32; 9] = w[..9].try_into().unwrap();
    let r = |o: usize| &src[o..o + n];
    let (a0, a1, a2) = (r(0), r(1), r(2));
    let (b0, b1, b2) = (r(len), r(len + 1), r(len + 2));
    let (c0, c1, c2) = (r(2 * len), r(2 * len + 1), r(2 * len + 2));
    for j in 0..n {
        let ra = w[0] * a0[j] + w[1] * a1[j] + w[2] * a2[j];
        let rb = w[3] * b0[j] + w[4] * b1[j] + w[5] * b2[j];
        let rc = w[6] * c0[j] + w[7] * c1[j] + w[8] * c2[j];
        acc[j] += ra + rb + rc;
    }
}

/// The direct forward (see the module docs): output plane `(co, z)` = `bias[co]` plus
/// [`taps9`] over input channels `ci` and kernel planes `dz` of padded input plane
/// `(ci, z + dz)`, accumulated in `acc` (`side (side + 2)` floats, row stride `side + 2`) and
/// then copied out. `padded` is the input through [`ConvShape::pad`]; `weight` is
/// `(cout, cin, 3, 3, 3)`; an empty `bias` stands for zeros.
fn direct_forward(
    out: &mut [f32],
    padded: &[f32],
    weight: &[f32],
    bias: &[f32],
    s: ConvShape,
    acc: &mut [f32],
) {
    let (cin, depth, side, len) = (s.cin, s.depth, s.side, s.side + 2);
    let acc = &mut acc[..side * len];
    // The last two positions are padding, and reading them would run past the input plane.
    let n = side * len - 2;
    let plane = |c: usize, z: usize| &padded[(c * (depth + 2) + z) * len * len..][..len * len];
    for (co, out) in out.chunks_exact_mut(s.volume()).enumerate() {
        let w = &weight[co * cin * 27..][..cin * 27];
        let b = bias.get(co).copied().unwrap_or(0.0);
        for (z, out) in out.chunks_exact_mut(side * side).enumerate() {
            acc.fill(b);
            for ci in 0..cin {
                for dz in 0..3 {
                    taps9(
                        &mut acc[..n],
                        &w[ci * 27 + dz * 9..],
                        plane(ci, z + dz),
                        len,
                    );
                }
            }
            for (o, a) in out.chunks_exact_mut(side).zip(acc.chunks_exact(len)) {
                o.copy_from_slice(&a[..side]);
            }
        }
    }
}

/// Nine dot products of one kernel plane: `dot[3 dy + dx] = sum over j < g.len() of
/// g[j] src[j + dy len + dx]` (`g` an output gradient plane with row stride `len`, zeros in
/// its padding columns; `src` a padded input plane), each in [`LANES`] lanes (and one for the
/// last `g.len() % LANES` positions) summed in order at the end, one kernel row at a time.
#[inline(always)]
fn grad9(g: &[f32], src: &[f32], len: usize) -> [f32; 9] {
    let n = g.len();
    let mut dots = [0.0; 9];
    for dy in 0..3 {
        let r = |dx: usize| &src[dy * len + dx..][..n];
        let (r0, r1, r2) = (r(0), r(1), r(2));
        let (mut l0, mut l1, mut l2) = ([0.0f32; LANES], [0.0f32; LANES], [0.0f32; LANES]);
        let chunks = g
            .chunks_exact(LANES)
            .zip(r0.chunks_exact(LANES))
            .zip(r1.chunks_exact(LANES).zip(r2.chunks_exact(LANES)));
        for ((g, r0), (r1, r2)) in chunks {
            for k in 0..LANES {
                l0[k] += g[k] * r0[k];
                l1[k] += g[k] * r1[k];
                l2[k] += g[k] * r2[k];
            }
        }
        let mut tail = [0.0f32; 3];
        for j in n / LANES * LANES..n {
            tail[0] += g[j] * r0[j];
            tail[1] += g[j] * r1[j];
            tail[2] += g[j] * r2[j];
        }
        let mut sums = tail;
        for k in 0..LANES {
            sums[0] += l0[k];
            sums[1] += l1[k];
            sums[2] += l2[k];
        }
        dots[3 * dy..3 * dy + 3].copy_from_slice(&sums);
    }
    dots
}

/// Lanes of [`grad9`]'s partial sums (two AVX2 vectors per dot product).
const LANES: usize = 16;

/// The backward of the direct form (after the bias gradient). `dW[co][ci][dz]` (nine taps)
/// adds, output plane `z` by output plane, the [`grad9`] dot products of the gradient plane
/// `(co, z)` (copied to row stride `side + 2`, zero padding columns) with padded input plane
/// `(ci, z + dz)`. `d_input` (when asked) is the direct forward of the padded `d_out` with the
/// kernel transposed and flipped, `W'[ci][co][26 - t] = W[co][ci][t]`, bias 0.
fn conv_backward_direct(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    s: ConvShape,
    scratch: &mut Scratch,
) {
    let (cin, cout, depth, side, wl) = (s.cin, s.cout, s.depth, s.side, s.weight_len());
    let len = side + 2;
    let (px, pd, small) = scratch.three(s.padded_len(cin), s.padded_len(cout), side * len + wl);
    s.pad(px, input, cin);
    let (g, flipped) = small.split_at_mut(side * len);
    let n = side * len - 2;
    let plane = |c: usize, z: usize| &px[(c * (depth + 2) + z) * len * len..][..len * len];
    for (co, d_out) in d_out.chunks_exact(s.volume()).enumerate() {
        for (z, d_out) in d_out.chunks_exact(side * side).enumerate() {
            for (g, d) in g.chunks_exact_mut(len).zip(d_out.chunks_exact(side)) {
                g[..side].copy_from_slice(d);
                g[side..].fill(0.0);
            }
            for ci in 0..cin {
                for dz in 0..3 {
                    let dots = grad9(&g[..n], plane(ci, z + dz), len);
                    let t = (co * cin + ci) * 27 + dz * 9;
                    for (dw, v) in d_weight[t..t + 9].iter_mut().zip(dots) {
                        *dw += v;
                    }
                }
            }
        }
    }
    if let Some(d) = d_input {
        assert_eq!(d.len(), input.len(), "conv: d_input length");
        for co in 0..cout {
            for ci in 0..cin {
                for t in 0..27 {
                    flipped[(ci * cout + co) * 27 + 26 - t] = weight[(co * cin + ci) * 27 + t];
                }
            }
        }
        s.pad(pd, d_out, cout);
        let transposed = ConvShape {
            cin: cout,
            cout: cin,
            ..s
        };
        direct_forward(d, pd, flipped, &[], transposed, g);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// Deterministic values in `[-1, 1)` (a multiplicative hash of the index and `seed`).
    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n as u32)
            .map(|i| {
                let h = (i ^ seed.wrapping_mul(0x85EB_CA6B)).wrapping_mul(0x9E37_79B9);
                let h = (h ^ (h >> 15)).wrapping_mul(0x2C1B_3C6D);
                (h >> 8) as f32 / 8_388_608.0 - 1.0
            })
            .collect()
    }

    /// `a` equals `b` up to `1e-5` of `b`'s largest magnitude (the two forms add the same
    /// products in different orders).
    fn assert_close(what: &str, a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len(), "{what}: lengths");
        let scale = b.iter().fold(1e-6f32, |m, v| m.max(v.abs()));
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!(
                (x - y).abs() <= 1e-5 * scale,
                "{what}[{i}]: direct {x} vs gemm {y} (scale {scale})"
            );
        }
    }

    #[test]
    fn direct_form_matches_the_gemm_forms() {
        for (cin, cout, side) in [
            (1, 1, 4),
            (3, 1, 5),
            (8, 1, 4),
            (8, 1, 5),
            (3, 2, 5),
            (1, 2, 7),
            (2, 1, 9),
            (3, 1, 17),
            (1, 1, 32),
            (3, 1, 32),
            (8, 1, 32),
            (8, 2, 20),
        ] {
            let s = ConvShape::conv3d(cin, cout, side);
            assert!(s.direct(), "{s:?}");
            let what = |t: &str| format!("{t} {cin}->{cout} @{side}");
            let seed = (cin * 100 + cout * 10 + side) as u32;
            let x = values(cin * s.volume(), seed);
            let w = values(s.weight_len(), seed + 1);
            let b = values(cout, seed + 2);
            let g = values(cout * s.volume(), seed + 3);
            let mut sc = Scratch::new();
            let (mut out, mut out_g) = (vec![f32::NAN; g.len()], vec![f32::NAN; g.len()]);
            conv_forward(&mut out, &x, &w, &b, s, &mut sc);
            conv_forward_gemm(&mut out_g, &x, &w, &b, s, &mut Scratch::new());
            assert_close(&what("forward"), &out, &out_g);
            // Parameter gradients accumulate onto what is there; d_input is overwritten.
            let (mut dx, mut dw, mut db) = (vec![f32::NAN; x.len()], w.clone(), b.clone());
            conv_backward(Some(&mut dx), &mut dw, &mut db, &g, &x, &w, s, &mut sc);
            let (mut dx_g, mut dw_g, mut db_g) = (vec![f32::NAN; x.len()], w.clone(), b.clone());
            for (db, row) in db_g.iter_mut().zip(g.chunks_exact(s.volume())) {
                *db += row.iter().sum::<f32>();
            }
            let mut sg = Scratch::new();
            conv_backward_gemm(Some(&mut dx_g), &mut dw_g, &g, &x, &w, s, &mut sg);
            assert_close(&what("d_input"), &dx, &dx_g);
            assert_close(&what("d_weight"), &dw, &dw_g);
            assert_close(&what("d_bias"), &db, &db_g);
            // Without d_input, the same parameter gradients.
            let (mut dw2, mut db2) = (w.clone(), b.clone());
            conv_backward(None, &mut dw2, &mut db2, &g, &x, &w, s, &mut sc);
            assert!(dw2 == dw && db2 == db, "{}", what("without d_input"));
        }
    }

    #[test]
    fn direct_form_runs_for_small_3d_outputs_only() {
        assert!(ConvShape::conv3d(8, 1, 32).direct());
        assert!(ConvShape::conv3d(8, 2, 32).direct());
        assert!(!ConvShape::conv3d(8, 3, 32).direct());
        assert!(!ConvShape::conv3d(16, 17, 32).direct());
        assert!(!ConvShape::conv2d(8, 1, 32).direct());
        assert!(!ConvShape::conv3d(8, 1, 0).direct());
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
