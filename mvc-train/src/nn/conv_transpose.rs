//! 3-D transposed convolution, kernel 4, stride 2, padding 1 (side `n` to `2n`), one image at
//! a time, by one GEMM per slab of input planes and a scatter (col2vol).
//!
//! Shapes: input `(cin, n, n, n)`, output `(cout, 2n, 2n, 2n)`, weight `(cin, cout, 4, 4, 4)`
//! (PyTorch's `ConvTranspose3d` layout) = a row-major `(cin, cout 64)` matrix `W`, bias
//! `(cout,)`. Input voxel `i` (per axis) and tap `k` write output `o = 2 i - 1 + k`.
//! With `x_slab` the `(cin, positions)` slab of the input:
//! - forward: `C = W^T x_slab` (`(cout 64, positions)`), then `out[o] += C` (col2vol), `+ b`
//! - backward: 1. `db += sum dout`, 2. `D = vol2col(dout)` (gather, same index map),
//!   3. `dW += x_slab D^T`, 4. `d_input_slab = W D`.
//!
//! Slabs of input planes keep `C` and `D` under [`crate::nn::conv::SLAB_VALUES`] floats.

use super::Scratch;
use super::conv::SLAB_VALUES;
use super::conv_transpose_direct as direct;
use super::gemm::{View, gemm};

/// One transposed convolution's sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvTransposeShape {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Input side `n` (the output side is `2 n`).
    pub side: usize,
}

impl ConvTransposeShape {
    /// Input values, `cin n^3`.
    pub fn input_len(&self) -> usize {
        self.cin * self.side.pow(3)
    }

    /// Output values, `cout (2n)^3`.
    pub fn output_len(&self) -> usize {
        self.cout * (2 * self.side).pow(3)
    }

    /// Weight elements, `cin cout 64`.
    pub fn weight_len(&self) -> usize {
        self.cin * self.cout * 64
    }

    /// Images that share one product in [`conv_transpose_forward_images`] and
    /// [`conv_transpose_backward_images`]: `SLAB_VALUES / columns` where one image's column
    /// matrix is under half of [`SLAB_VALUES`] (then a whole volume is one slab), else 1.
    pub fn images_per_product(&self) -> usize {
        let per_image = self.cout * 64 * self.side.pow(3);
        if per_image > 0 && 2 * per_image <= SLAB_VALUES {
            SLAB_VALUES / per_image
        } else {
            1
        }
    }

    fn slabs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let plane = self.side * self.side;
        let per = (SLAB_VALUES / (self.cout * 64 * plane).max(1)).clamp(1, self.side.max(1));
        (0..self.side)
            .step_by(per)
            .map(move |z0| (z0, (z0 + per).min(self.side)))
    }
}

/// The output index `2 i - 1 + k` of input index `i` and tap `k`, if inside `0..2n`.
fn target(i: usize, k: usize, n: usize) -> Option<usize> {
    (2 * i + k).checked_sub(1).filter(|&o| o < 2 * n)
}

/// Walks the index map of one slab: for each tap `(co, kz, ky)`, input row `(z, y)` of the
/// slab, calls `f(c, o)` with `c` the offset of that row in the column matrix for `kx = 0`
/// (the rows of `kx = 1, 2, 3` follow, `width` apart) and `o` the offset of output row
/// `(co, 2z - 1 + kz, 2y - 1 + ky)`, or `None` where that row is outside the output.
fn for_each_row(s: ConvTransposeShape, z0: usize, z1: usize, f: impl FnMut(usize, Option<usize>)) {
    let width = (z1 - z0) * s.side * s.side;
    for_each_row_in(s, z0, z1, width, 0, f);
}

/// [`for_each_row`] over a column matrix whose rows are `stride` apart, the slab's columns
/// starting at column `col0` (the images of one product side by side).
fn for_each_row_in(
    s: ConvTransposeShape,
    z0: usize,
    z1: usize,
    stride: usize,
    col0: usize,
    mut f: impl FnMut(usize, Option<usize>),
) {
    let (n, m) = (s.side, 2 * s.side);
    let width = stride;
    for co in 0..s.cout {
        for kz in 0..4 {
            for ky in 0..4 {
                let r = ((co * 4 + kz) * 4 + ky) * 4;
                for z in z0..z1 {
                    let oz = target(z, kz, n);
                    for y in 0..n {
                        let o = oz
                            .zip(target(y, ky, n))
                            .map(|(oz, oy)| ((co * m + oz) * m + oy) * m);
                        f(r * width + col0 + ((z - z0) * n + y) * n, o);
                    }
                }
            }
        }
    }
}

/// The four column-matrix rows `c + kx width .. + n` for `kx = 0..4`.
fn four_rows(buf: &mut [f32], c: usize, width: usize, n: usize) -> [&mut [f32]; 4] {
    let (_, rest) = buf.split_at_mut(c);
    let (r0, rest) = rest.split_at_mut(width);
    let (r1, rest) = rest.split_at_mut(width);
    let (r2, r3) = rest.split_at_mut(width);
    [&mut r0[..n], &mut r1[..n], &mut r2[..n], &mut r3[..n]]
}

/// Adds the four `kx` rows `c0..c3` into an output row of `2n`: `out[2x - 1 + kx] += c_kx[x]`,
/// i.e. `out[2m] += c1[m] + c3[m - 1]` and `out[2m + 1] += c2[m] + c0[m + 1]`.
///
/// One pass over the row (the sums in the same order as two passes: `(out + c1) + c3`).
fn scatter_row(out: &mut [f32], c: [&[f32]; 4]) {
    let [c0, c1, c2, c3] = c;
    let n = c1.len();
    if n == 1 {
        out[0] += c1[0];
        out[1] += c2[0];
        return;
    }
    out[0] += c1[0];
    out[1] = out[1] + c2[0] + c0[1];
    let inner = out[2..2 * n - 2]
        .chunks_exact_mut(2)
        .zip(&c1[1..n - 1])
        .zip(&c2[1..n - 1])
        .zip(&c3[..n - 2])
        .zip(&c0[2..]);
    for ((((o, &a), &b), &p), &q) in inner {
        o[0] = o[0] + a + p;
        o[1] = o[1] + b + q;
    }
    let m = n - 1;
    out[2 * m] = out[2 * m] + c1[m] + c3[m - 1];
    out[2 * m + 1] += c2[m];
}

/// The adjoint of [`scatter_row`]: `c_kx[x] = d[2x - 1 + kx]`, 0 outside: `c1` and `c2` are
/// the even and odd values of `d`, `c0` is `c2` one later and `c3` is `c1` one earlier
/// (written as a de-interleave and two copies, which vectorise).
fn gather_row(c: [&mut [f32]; 4], d: &[f32]) {
    let n = c[1].len();
    let [c0, c1, c2, c3] = c;
    for ((e, o), pair) in c1.iter_mut().zip(c2.iter_mut()).zip(d.chunks_exact(2)) {
        *e = pair[0];
        *o = pair[1];
    }
    c0[0] = 0.0;
    c0[1..].copy_from_slice(&c2[..n - 1]);
    c3[..n - 1].copy_from_slice(&c1[1..]);
    c3[n - 1] = 0.0;
}

/// `out = conv_transpose(input, weight) + bias` for one image (see the module docs; the
/// 16 -> 8 channel layer at side 16 runs [`direct`] where the CPU allows).
///
/// # Panics
/// If a slice's length does not match `shape`.
pub fn conv_transpose_forward(
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvTransposeShape,
    scratch: &mut Scratch,
) {
    if direct::runs(shape) {
        let (packed, _) = scratch.two(direct::forward_scratch(shape), 0);
        direct::forward(out, input, weight, bias, shape, packed);
        return;
    }
    forward_gemm(out, input, weight, bias, shape, scratch);
}

/// The GEMM form of [`conv_transpose_forward`] for every shape.
fn forward_gemm(
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvTransposeShape,
    scratch: &mut Scratch,
) {
    let s = shape;
    assert!(
        input.len() == s.input_len()
            && out.len() == s.output_len()
            && weight.len() == s.weight_len()
            && bias.len() == s.cout
    );
    let (n, vol) = (s.side, s.side.pow(3));
    for (row, &b) in out.chunks_exact_mut((8 * vol).max(1)).zip(bias) {
        row.fill(b);
    }
    let w = View::new(weight, s.cin, s.cout * 64);
    for (z0, z1) in s.slabs() {
        let width = (z1 - z0) * n * n;
        let (cols, _) = scratch.two(s.cout * 64 * width, 0);
        gemm(
            cols,
            width,
            false,
            w.t(),
            View::strided(&input[z0 * n * n..], s.cin, width, vol),
        );
        let cols: &[f32] = cols;
        for_each_row(s, z0, z1, |c, o| {
            if let Some(o) = o {
                let row = |k: usize| &cols[c + k * width..c + k * width + n];
                scatter_row(&mut out[o..o + 2 * n], [row(0), row(1), row(2), row(3)]);
            }
        });
    }
}

/// [`conv_transpose_forward`] for `images` images (`input` and `out` hold them one after the
/// other). Where one image's column matrix is small (a whole volume in one slab, under half of
/// [`SLAB_VALUES`]: the first transposed convolution, 8 positions per image), up to
/// `SLAB_VALUES / columns` images share one product: their inputs side by side as the columns
/// of one `(cin, images n^3)` matrix. Each output value is the same dot product, and each image's
/// scatter the same sums in the same order, as one image at a time.
///
/// # Panics
/// If a slice's length does not match `shape` and `images`.
pub fn conv_transpose_forward_images(
    out: &mut [f32],
    input: &[f32],
    weight: &[f32],
    bias: &[f32],
    shape: ConvTransposeShape,
    images: usize,
    scratch: &mut Scratch,
) {
    let s = shape;
    let (il, ol) = (s.input_len(), s.output_len());
    assert!(input.len() == images * il && out.len() == images * ol);
    let (n, vol) = (s.side, s.side.pow(3));
    let group = s.images_per_product();
    if group <= 1 {
        for (o, x) in out
            .chunks_exact_mut(ol.max(1))
            .zip(input.chunks_exact(il.max(1)))
        {
            conv_transpose_forward(o, x, weight, bias, s, scratch);
        }
        return;
    }
    assert!(
        weight.len() == s.weight_len() && bias.len() == s.cout,
        "conv_transpose: weight or bias length"
    );
    let w = View::new(weight, s.cin, s.cout * 64);
    for first in (0..images).step_by(group) {
        let count = group.min(images - first);
        let stride = count * vol;
        let (cols, xs) = scratch.two(s.cout * 64 * stride, s.cin * stride);
        // X[ci][j vol + p] = input_j[ci][p].
        for j in 0..count {
            let x = &input[(first + j) * il..(first + j + 1) * il];
            for (ci, row) in x.chunks_exact(vol).enumerate() {
                xs[ci * stride + j * vol..ci * stride + (j + 1) * vol].copy_from_slice(row);
            }
        }
        gemm(cols, stride, false, w.t(), View::new(xs, s.cin, stride));
        let cols: &[f32] = cols;
        for j in 0..count {
            let o = &mut out[(first + j) * ol..(first + j + 1) * ol];
            for (row, &b) in o.chunks_exact_mut(8 * vol).zip(bias) {
                row.fill(b);
            }
            for_each_row_in(s, 0, n, stride, j * vol, |c, t| {
                if let Some(t) = t {
                    let row = |k: usize| &cols[c + k * stride..c + k * stride + n];
                    scatter_row(&mut o[t..t + 2 * n], [row(0), row(1), row(2), row(3)]);
                }
            });
        }
    }
}

/// Backward pass for one image: `d_weight`, `d_bias` accumulated (`+=`); `d_input`, when
/// given, overwritten.
///
/// # Panics
/// If a slice's length does not match `shape`.
#[allow(clippy::too_many_arguments)]
pub fn conv_transpose_backward(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_bias: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvTransposeShape,
    scratch: &mut Scratch,
) {
    let s = shape;
    assert!(
        input.len() == s.input_len()
            && d_out.len() == s.output_len()
            && weight.len() == s.weight_len()
    );
    assert!(
        d_weight.len() == weight.len() && d_bias.len() == s.cout,
        "conv_transpose: gradient lengths"
    );
    let vol = s.side.pow(3);
    // 1. db += sum of dout.
    for (db, row) in d_bias.iter_mut().zip(d_out.chunks_exact((8 * vol).max(1))) {
        *db += super::sum(row);
    }
    if direct::runs(s) {
        let (taps, by_tap) = direct::backward_scratch(s);
        let buffers = scratch.two(taps, by_tap);
        direct::backward(d_input, d_weight, d_out, input, weight, s, buffers);
        return;
    }
    backward_gemm(d_input, d_weight, d_out, input, weight, s, scratch);
}

/// Steps 2-4 of [`conv_transpose_backward`] in the GEMM form, for every shape.
fn backward_gemm(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    s: ConvTransposeShape,
    scratch: &mut Scratch,
) {
    let (n, vol) = (s.side, s.side.pow(3));
    let mut d_input = d_input;
    let w = View::new(weight, s.cin, s.cout * 64);
    for (z0, z1) in s.slabs() {
        let width = (z1 - z0) * n * n;
        let (d, _) = scratch.two(s.cout * 64 * width, 0);
        // 2. D = vol2col(dout).
        for_each_row(s, z0, z1, |c, o| {
            let rows = four_rows(d, c, width, n);
            match o {
                Some(o) => gather_row(rows, &d_out[o..o + 2 * n]),
                None => rows.into_iter().for_each(|r| r.fill(0.0)),
            }
        });
        let dv = View::new(d, s.cout * 64, width);
        let x_slab = View::strided(&input[z0 * n * n..], s.cin, width, vol);
        // 3. dW += x_slab D^T.
        gemm(d_weight, s.cout * 64, true, x_slab, dv.t());
        // 4. d_input_slab = W D.
        if let Some(di) = d_input.as_deref_mut() {
            assert_eq!(di.len(), input.len(), "conv_transpose: d_input length");
            gemm(&mut di[z0 * n * n..], vol, false, w, dv);
        }
    }
}

/// [`conv_transpose_backward`] for `images` images (`input`, `d_out` and `d_input` hold them
/// one after the other). Where [`conv_transpose_forward_images`] groups images, the input
/// gradient `W D` of a group is one product over the images' gathered columns side by side;
/// the bias and weight gradients are still accumulated image by image, in image order, with
/// the same sums as one image at a time (a weight gradient's inner dimension is the
/// positions, so grouping them would change the order of its sums).
///
/// # Panics
/// If a slice's length does not match `shape` and `images`.
#[allow(clippy::too_many_arguments)]
pub fn conv_transpose_backward_images(
    d_input: Option<&mut [f32]>,
    d_weight: &mut [f32],
    d_bias: &mut [f32],
    d_out: &[f32],
    input: &[f32],
    weight: &[f32],
    shape: ConvTransposeShape,
    images: usize,
    scratch: &mut Scratch,
) {
    let s = shape;
    let (il, ol) = (s.input_len(), s.output_len());
    assert!(input.len() == images * il && d_out.len() == images * ol);
    let mut d_input = d_input;
    let group = s.images_per_product();
    if group <= 1 {
        for j in 0..images {
            let di = d_input.as_deref_mut().map(|d| &mut d[j * il..(j + 1) * il]);
            conv_transpose_backward(
                di,
                d_weight,
                d_bias,
                &d_out[j * ol..(j + 1) * ol],
                &input[j * il..(j + 1) * il],
                weight,
                s,
                scratch,
            );
        }
        return;
    }
    assert!(
        weight.len() == s.weight_len() && d_weight.len() == weight.len() && d_bias.len() == s.cout,
        "conv_transpose: weight or gradient lengths"
    );
    let (n, vol) = (s.side, s.side.pow(3));
    let w = View::new(weight, s.cin, s.cout * 64);
    for first in (0..images).step_by(group) {
        let count = group.min(images - first);
        let stride = count * vol;
        let with_input = d_input.is_some();
        let (d, di, _) = scratch.three(
            s.cout * 64 * stride,
            if with_input { s.cin * stride } else { 0 },
            0,
        );
        for j in 0..count {
            let img = first + j;
            let dout = &d_out[img * ol..(img + 1) * ol];
            // 1. db += sum of dout (this image).
            for (db, row) in d_bias.iter_mut().zip(dout.chunks_exact(8 * vol)) {
                *db += super::sum(row);
            }
            // 2. D_j = vol2col(dout), columns j vol.. of the group's matrix.
            for_each_row_in(s, 0, n, stride, j * vol, |c, o| {
                let rows = four_rows(d, c, stride, n);
                match o {
                    Some(o) => gather_row(rows, &dout[o..o + 2 * n]),
                    None => rows.into_iter().for_each(|r| r.fill(0.0)),
                }
            });
            // 3. dW += x_j D_j^T.
            let x = View::new(&input[img * il..(img + 1) * il], s.cin, vol);
            let dj = View::strided(&d[j * vol..], s.cout * 64, vol, stride);
            gemm(d_weight, s.cout * 64, true, x, dj.t());
        }
        // 4. d_input = W D for the group, then each image's columns into place.
        if let Some(dst) = d_input.as_deref_mut() {
            assert_eq!(dst.len(), input.len(), "conv_transpose: d_input length");
            gemm(di, stride, false, w, View::new(d, s.cout * 64, stride));
            for j in 0..count {
                let out = &mut dst[(first + j) * il..(first + j + 1) * il];
                for (ci, row) in out.chunks_exact_mut(vol).enumerate() {
                    row.copy_from_slice(&di[ci * stride + j * vol..ci * stride + (j + 1) * vol]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::testing::assert_close;

    /// One input voxel of value 1 with all weights 1 writes 1 to each output it reaches: the
    /// 4 taps per axis minus those falling off the border.
    #[test]
    fn a_single_voxel_spreads_over_its_taps() {
        let s = ConvTransposeShape {
            cin: 1,
            cout: 1,
            side: 2,
        };
        let mut x = vec![0.0; 8];
        x[0] = 1.0; // voxel (0, 0, 0): outputs -1..=2 per axis, 0..=2 inside.
        let mut out = vec![0.0; 64];
        conv_transpose_forward(&mut out, &x, &[1.0; 64], &[0.5], s, &mut Scratch::default());
        let ones = out.iter().filter(|&&v| v == 1.5).count();
        assert_eq!(ones, 27);
        assert_eq!(out.iter().filter(|&&v| v == 0.5).count(), 64 - 27);
    }

    /// The direct layers ([`direct`]), each shape with each kernel this CPU has that computes
    /// it, against the GEMM form: forward, input and weight gradients agree to f32 rounding of
    /// sums of 128-256 (forward) to 512-1024 (gradients) terms.
    #[test]
    fn the_direct_layers_equal_the_gemm_form() {
        let kernels = crate::nn::isa::Kernel::available();
        for (cin, cout, side) in direct::SHAPES {
            let s = ConvTransposeShape { cin, cout, side };
            let here: Vec<_> = kernels
                .iter()
                .copied()
                .filter(|&k| direct::computes(k, s))
                .collect();
            assert_eq!(
                direct::runs(s),
                here.first() == kernels.first() && !here.is_empty()
            );
            if here.is_empty() {
                eprintln!("{s:?}: no direct kernel here, nothing to compare");
                continue;
            }
            let val = crate::nn::testing::pattern;
            let x: Vec<f32> = (0..s.input_len()).map(|i| val(i, 1)).collect();
            let w: Vec<f32> = (0..s.weight_len()).map(|i| val(i, 2) * 0.1).collect();
            let b: Vec<f32> = (0..s.cout).map(|i| val(i, 4)).collect();
            let dy: Vec<f32> = (0..s.output_len()).map(|i| val(i, 3)).collect();
            let mut sc = Scratch::default();
            let mut want = vec![0.0; s.output_len()];
            forward_gemm(&mut want, &x, &w, &b, s, &mut sc);
            let (mut gx, mut gw) = (vec![f32::NAN; x.len()], vec![0.5; w.len()]);
            backward_gemm(Some(&mut gx), &mut gw, &dy, &x, &w, s, &mut sc);
            for kernel in here {
                let what = |part: &str| format!("{kernel:?} {s:?} {part}");
                let mut got = vec![f32::NAN; s.output_len()];
                let (packed, _) = sc.two(direct::forward_scratch(s), 0);
                direct::forward_on(kernel, &mut got, &x, &w, &b, s, packed);
                assert_close(&got, &want, &what("forward"));
                let (mut dx, mut dw) = (vec![f32::NAN; x.len()], vec![0.5; w.len()]);
                let (taps, by_tap) = direct::backward_scratch(s);
                let buffers = sc.two(taps, by_tap);
                direct::backward_on(kernel, Some(&mut dx), &mut dw, &dy, &x, &w, s, buffers);
                assert_close(&dx, &gx, &what("input gradient"));
                assert_close(&dw, &gw, &what("weight gradient"));
                let mut dw2 = vec![0.5; w.len()];
                let (taps, by_tap) = direct::backward_scratch(s);
                let buffers = sc.two(taps, by_tap);
                direct::backward_on(kernel, None, &mut dw2, &dy, &x, &w, s, buffers);
                assert_eq!(dw, dw2, "{}", what("weight gradient without d_input"));
            }
        }
    }

    /// The grouped forward and backward give the one-image-at-a-time results bit for bit
    /// (a shape small enough for many images per product, 5 images: a group and a remainder).
    #[test]
    fn grouped_images_equal_one_image_at_a_time() {
        let s = ConvTransposeShape {
            cin: 3,
            cout: 2,
            side: 2,
        };
        assert!(s.images_per_product() > 1);
        let images = 5;
        let val = crate::nn::testing::pattern;
        let x: Vec<f32> = (0..images * s.input_len()).map(|i| val(i, 1)).collect();
        let w: Vec<f32> = (0..s.weight_len()).map(|i| val(i, 2)).collect();
        let b = [0.25, -0.5];
        let dy: Vec<f32> = (0..images * s.output_len()).map(|i| val(i, 3)).collect();
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        let mut sc = Scratch::default();
        let mut grouped = vec![0.0; images * s.output_len()];
        conv_transpose_forward_images(&mut grouped, &x, &w, &b, s, images, &mut sc);
        let (mut gdx, mut gdw, mut gdb) = (vec![0.0; x.len()], vec![0.5; w.len()], [0.1, 0.2]);
        conv_transpose_backward_images(
            Some(&mut gdx),
            &mut gdw,
            &mut gdb,
            &dy,
            &x,
            &w,
            s,
            images,
            &mut sc,
        );
        let mut single = vec![0.0; grouped.len()];
        let (mut dx, mut dw, mut db) = (vec![0.0; x.len()], vec![0.5; w.len()], [0.1, 0.2]);
        let (il, ol) = (s.input_len(), s.output_len());
        for j in 0..images {
            let xj = &x[j * il..(j + 1) * il];
            conv_transpose_forward(&mut single[j * ol..(j + 1) * ol], xj, &w, &b, s, &mut sc);
            conv_transpose_backward(
                Some(&mut dx[j * il..(j + 1) * il]),
                &mut dw,
                &mut db,
                &dy[j * ol..(j + 1) * ol],
                xj,
                &w,
                s,
                &mut sc,
            );
        }
        assert_eq!(bits(&grouped), bits(&single));
        assert_eq!(bits(&gdx), bits(&dx));
        assert_eq!(bits(&gdw), bits(&dw));
        assert_eq!(bits(&gdb), bits(&db));
    }
}
