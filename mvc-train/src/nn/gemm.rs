//! The one place where matrix products happen: `dst (= or +=) op(a) op(b)` on row-major views
//! over our own contiguous `f32` buffers, through `faer::linalg::matmul::matmul`.
//!
//! Why views and never `faer::Mat`: `Mat` pads its columns and leaves the padding
//! uninitialised; leftover subnormals there made one 8-row product 5-6x slower (SPEC section 10).
//!
//! Why always [`Par::Seq`]: on these networks' per-image shapes (1-30 MFLOP each) threads
//! inside one product gain nothing, so the networks use both cores by splitting the batch
//! into fixed shards instead (`crate::nets`), one sequential product per core. Measured with
//! `cargo bench --bench nets -- gemm_par` (two products, `rayon::join` of `Par::Seq` vs. one
//! after the other with `Par::rayon(2)`; the machine shared, load average about 4, medians):
//! `512x16x1024` (last transposed conv, forward slab) 523 us vs 608 us; `16x512x1024` (its
//! input gradient) 669 us vs 672 us; `8x27x4096` (first conv) 98 us vs 89 us. Splitting the
//! batch is as fast or faster, and it keeps results independent of the thread count.
//!
//! A sequential faer product is deterministic: the same shapes, strides and inputs give
//! bit-identical results on the same machine.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// A read-only row-major matrix view: `rows x cols` values, row `r` starting at
/// `r * row_stride`, optionally used transposed.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// The values (at least `(rows - 1) * row_stride + cols` of them).
    pub data: &'a [f32],
    /// Rows of the stored matrix.
    pub rows: usize,
    /// Columns of the stored matrix.
    pub cols: usize,
    /// Distance between the starts of consecutive rows.
    pub row_stride: usize,
    /// Whether the product uses the transpose of the stored matrix.
    pub transposed: bool,
}

impl<'a> View<'a> {
    /// A dense row-major `rows x cols` matrix.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> View<'a> {
        View::strided(data, rows, cols, cols)
    }

    /// A row-major `rows x cols` matrix whose rows are `row_stride` apart.
    pub fn strided(data: &'a [f32], rows: usize, cols: usize, row_stride: usize) -> View<'a> {
        View {
            data,
            rows,
            cols,
            row_stride,
            transposed: false,
        }
    }

    /// The same view, transposed.
    pub fn t(self) -> View<'a> {
        View {
            transposed: !self.transposed,
            ..self
        }
    }

    /// Rows of the matrix as the product sees it.
    pub fn op_rows(&self) -> usize {
        if self.transposed {
            self.cols
        } else {
            self.rows
        }
    }

    /// Columns of the matrix as the product sees it.
    pub fn op_cols(&self) -> usize {
        if self.transposed {
            self.rows
        } else {
            self.cols
        }
    }

    fn faer(&self) -> MatRef<'a, f32> {
        let data = &self.data[..needed(self.rows, self.cols, self.row_stride)];
        let m =
            MatRef::from_row_major_slice_with_stride(data, self.rows, self.cols, self.row_stride);
        if self.transposed { m.transpose() } else { m }
    }
}

fn needed(rows: usize, cols: usize, row_stride: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * row_stride + cols
    }
}

/// `dst = op(a) op(b)` (`add == false`) or `dst += op(a) op(b)` (`add == true`), where `dst` is
/// a row-major `op(a).rows x op(b).cols` matrix with rows `dst_stride` apart.
///
/// # Panics
/// If the inner dimensions differ or a slice is too short for its shape (a programming error
/// in a layer, never a data error).
pub fn gemm(dst: &mut [f32], dst_stride: usize, add: bool, a: View<'_>, b: View<'_>) {
    let (m, k, n) = (a.op_rows(), a.op_cols(), b.op_cols());
    assert_eq!(
        k,
        b.op_rows(),
        "gemm: inner dimensions {k} and {}",
        b.op_rows()
    );
    if m == 0 || n == 0 {
        return;
    }
    let len = needed(m, n, dst_stride);
    if k == 0 {
        if !add {
            for r in 0..m {
                dst[r * dst_stride..r * dst_stride + n].fill(0.0);
            }
        }
        return;
    }
    let accum = if add { Accum::Add } else { Accum::Replace };
    // A row-major destination is the transpose of a column-major `n x m` one. (Not
    // `MatMut::from_row_major_slice_with_stride_mut`: in faer 0.24.4 it builds the strides
    // swapped, a column-major view, and products through it write out of bounds.)
    let d = MatMut::from_column_major_slice_with_stride_mut(&mut dst[..len], n, m, dst_stride)
        .transpose_mut();
    matmul(d, accum, a.faer(), b.faer(), 1.0, Par::Seq);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &View<'_>, b: &View<'_>) -> Vec<f64> {
        let at = |v: &View<'_>, r: usize, c: usize| -> f64 {
            let (r, c) = if v.transposed { (c, r) } else { (r, c) };
            f64::from(v.data[r * v.row_stride + c])
        };
        let (m, k, n) = (a.op_rows(), a.op_cols(), b.op_cols());
        let mut out = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k).map(|l| at(a, i, l) * at(b, l, j)).sum();
            }
        }
        out
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                ((i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 20) as f32 / 2048.0
                    - 1.0
            })
            .collect()
    }

    /// Sizes around the SIMD edges (15/16/17) in every transpose combination, with a strided
    /// operand and accumulation, against a naive f64 product.
    #[test]
    fn matches_a_naive_product() {
        for &(m, k, n) in &[
            (1, 1, 1),
            (15, 16, 17),
            (17, 15, 16),
            (16, 17, 3),
            (33, 1, 64),
        ] {
            for ta in [false, true] {
                for tb in [false, true] {
                    let (ar, ac) = if ta { (k, m) } else { (m, k) };
                    let (br, bc) = if tb { (n, k) } else { (k, n) };
                    let ad = values(ar * (ac + 3), 1);
                    let bd = values(br * bc, 2);
                    let mut a = View::strided(&ad, ar, ac, ac + 3);
                    let mut b = View::new(&bd, br, bc);
                    if ta {
                        a = a.t();
                    }
                    if tb {
                        b = b.t();
                    }
                    let want = naive(&a, &b);
                    let mut dst = values(m * n, 3);
                    let before = dst.clone();
                    gemm(&mut dst, n, true, a, b);
                    for i in 0..m * n {
                        let w = want[i] + f64::from(before[i]);
                        assert!(
                            (f64::from(dst[i]) - w).abs() < 1e-4 * (1.0 + k as f64),
                            "{m}x{k}x{n} {ta} {tb}"
                        );
                    }
                    gemm(&mut dst, n, false, a, b);
                    for i in 0..m * n {
                        assert!((f64::from(dst[i]) - want[i]).abs() < 1e-4 * (1.0 + k as f64));
                    }
                }
            }
        }
    }

    #[test]
    fn par_seq_is_deterministic() {
        let a = values(512 * 16, 4);
        let b = values(16 * 4096, 5);
        let run = || {
            let mut d = vec![0.0; 512 * 4096];
            gemm(
                &mut d,
                4096,
                false,
                View::new(&a, 16, 512).t(),
                View::new(&b, 16, 4096),
            );
            d
        };
        let first = run();
        assert!(
            first
                .iter()
                .zip(run())
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
    }

    /// Each column of a product is the same bits whatever the other columns: the premise of
    /// `conv_transpose_forward_images`, which puts several images' columns into one product
    /// and must give the one-image-at-a-time results (training stays bit-identical to the
    /// code that measured the README's figures). Shapes of the first transposed convolution
    /// (`(4096, 128) x (128, 8 images)`) and a few others.
    #[test]
    fn columns_do_not_depend_on_the_other_columns() {
        for &(m, k, n, images) in &[
            (4096, 128, 8, 4),
            (2048, 64, 64, 3),
            (512, 16, 256, 2),
            (64, 300, 5, 7),
        ] {
            let a = values(k * m, 11);
            let wide = values(k * n * images, 12);
            let mut all = vec![0.0; m * n * images];
            gemm(
                &mut all,
                n * images,
                false,
                View::new(&a, k, m).t(),
                View::new(&wide, k, n * images),
            );
            for j in 0..images {
                let mut one = vec![0.0; m * n];
                let b = View::strided(&wide[j * n..], k, n, n * images);
                gemm(&mut one, n, false, View::new(&a, k, m).t(), b);
                for r in 0..m {
                    let got = &all[r * n * images + j * n..r * n * images + (j + 1) * n];
                    let want = &one[r * n..(r + 1) * n];
                    assert!(
                        got.iter()
                            .zip(want)
                            .all(|(x, y)| x.to_bits() == y.to_bits()),
                        "{m}x{k}x{n} image {j} row {r}"
                    );
                }
            }
        }
    }

    /// The same for the backward's layouts of the first transposed convolution: the input
    /// gradient `(128, 4096) x (4096, 8 images)` with a non-transposed left factor, and the
    /// weight gradient `(128, 8) x (8, 4096)` with the right factor read transposed from a
    /// matrix whose rows hold several images (its row stride is not its width).
    #[test]
    fn backward_layouts_do_not_depend_on_the_other_columns() {
        let (m, k, n, images) = (128, 4096, 8, 4);
        let a = values(m * k, 13);
        let wide = values(k * n * images, 14);
        let mut all = vec![0.0; m * n * images];
        gemm(
            &mut all,
            n * images,
            false,
            View::new(&a, m, k),
            View::new(&wide, k, n * images),
        );
        for j in 0..images {
            let mut one = vec![0.0; m * n];
            let alone: Vec<f32> = (0..k)
                .flat_map(|r| wide[r * n * images + j * n..r * n * images + (j + 1) * n].to_vec())
                .collect();
            gemm(
                &mut one,
                n,
                false,
                View::new(&a, m, k),
                View::new(&alone, k, n),
            );
            for r in 0..m {
                let got = &all[r * n * images + j * n..r * n * images + (j + 1) * n];
                assert!(
                    got.iter()
                        .zip(&one[r * n..(r + 1) * n])
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "input gradient, image {j} row {r}"
                );
            }
            // dW += x D_j^T, D_j read from the wide matrix or from a copy of its own.
            let x = values(m * n, 15 + j as u32);
            let (mut dw_wide, mut dw_alone) = (values(m * k, 20), values(m * k, 20));
            let dj = View::strided(&wide[j * n..], k, n, n * images);
            gemm(&mut dw_wide, k, true, View::new(&x, m, n), dj.t());
            gemm(
                &mut dw_alone,
                k,
                true,
                View::new(&x, m, n),
                View::new(&alone, k, n).t(),
            );
            assert!(
                dw_wide
                    .iter()
                    .zip(&dw_alone)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "weight gradient, image {j}"
            );
        }
    }
}
