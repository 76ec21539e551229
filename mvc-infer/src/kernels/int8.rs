//! The int8 layer kernel, TFLite-style. Activations are stored as `i16` values `q - z` (the
//! quantized value minus its zero point, in `[-255, 255]`), so the inner loops multiply 16-bit
//! pairs with no zero-point term; weights are symmetric per output channel (zero point 0) and
//! are staged from the blob's `i8` into `i16` blocks of rows ([`stage`]).
//!
//! For output channel `c`, with `acc = bias_c + sum (q_in - z_in) w` in `i32`:
//! `q_out = clamp(z_out + round(acc M_c / 2^n_c), -128, 127)` ([`requantize`], `i64`, one
//! rounding, half up), with `(M, n)` replaced by the negative pair for `acc < 0` in a
//! LeakyReLU layer (slope folded in) and `q_out >= z_out` for ReLU. A final layer instead
//! writes `clamp(round(acc M_c / 2^n_c), -32768, 32767)`, the input of its table
//! ([`super::lut`]).

use super::dot::block_i16;
use super::{BLOCK_I16, ROWS, Runs};
use crate::arch::Activation;
use crate::model::Tensor;

/// `round(x * m / 2^n)` (half up) in `i64`; `n` is clamped to `1..=62`. With `|x| <= 2^31`
/// and `0 <= m < 2^31` nothing overflows.
#[inline(always)]
pub fn requantize(x: i32, m: i32, n: u32) -> i64 {
    let n = n.clamp(1, 62);
    let p = i64::from(x) * i64::from(m);
    (p + (1i64 << (n - 1))) >> n
}

/// Copies rows `r0..r1` of an `i8` weight tensor into `out` as `i16` (as many as fit).
pub fn stage(weight: &Tensor<'_>, r0: usize, r1: usize, out: &mut [i16]) {
    let cols = weight.cols;
    let src = weight.bytes.get(r0 * cols..r1 * cols).unwrap_or(&[]);
    for (o, &b) in out.iter_mut().zip(src.iter()) {
        *o = i16::from(b as i8);
    }
}

/// The requantization parameters of one layer.
#[derive(Clone, Copy, Debug)]
pub struct Requant<'a> {
    /// `[rows]` i32 biases.
    pub bias: Tensor<'a>,
    /// `[rows]` multipliers.
    pub multiplier: Tensor<'a>,
    /// `[rows]` right shifts.
    pub shift: Tensor<'a>,
    /// The negative-side pair of a LeakyReLU layer.
    pub negative: Option<(Tensor<'a>, Tensor<'a>)>,
    /// The output zero point (0 for a final layer).
    pub zero_point: i32,
    /// The activation.
    pub activation: Activation,
    /// Whether the layer is final (16-bit output, no activation).
    pub final_layer: bool,
}

impl Requant<'_> {
    /// The stored output of row `row` for accumulator `acc` (bias not yet added).
    #[inline]
    pub fn apply(&self, row: usize, acc: i32) -> i16 {
        let x = acc.saturating_add(self.bias.i32_at(row));
        let (m, n) = match self.negative {
            Some((m, n)) if x < 0 => (m.i32_at(row), n.i32_at(row)),
            _ => (self.multiplier.i32_at(row), self.shift.i32_at(row)),
        };
        let r = requantize(x, m, n.clamp(1, 62) as u32);
        if self.final_layer {
            return r.clamp(-32768, 32767) as i16;
        }
        let z = i64::from(self.zero_point);
        let lo = if self.activation == Activation::Relu {
            0
        } else {
            -128 - z
        };
        r.clamp(lo, 127 - z) as i16
    }
}

/// One int8 layer with a block of staged weight rows.
#[derive(Debug)]
pub struct Int8Layer<'a, 's> {
    /// Staged rows `r0..r1`, `reduction` values each.
    pub staged: &'s [i16],
    /// First staged row.
    pub r0: usize,
    /// One past the last staged row.
    pub r1: usize,
    /// All rows of the layer.
    pub rows: usize,
    /// Weight columns.
    pub reduction: usize,
    /// Bias, requantization and activation.
    pub requant: Requant<'a>,
}

impl Int8Layer<'_, '_> {
    /// Computes channels `r0..r1` of `n` positions (at most [`BLOCK_I16`]) whose runs are `runs`
    /// shifted by `p * stride` for position `p`, writing position `p`'s channels at
    /// `out[(o0 + p * ostride) * cp..][..cp]` (and zeroing its padding channels when the
    /// block holds the last row).
    #[allow(clippy::too_many_arguments)]
    pub fn positions(
        &self,
        planes: &[&[i16]; 3],
        runs: &Runs,
        stride: usize,
        n: usize,
        out: &mut [i16],
        o0: usize,
        ostride: usize,
        cp: usize,
    ) {
        if n == BLOCK_I16 {
            self.block::<BLOCK_I16>(planes, runs, stride, out, o0, ostride, cp);
        } else {
            for p in 0..n.min(BLOCK_I16) {
                let shifted = runs.shifted(p * stride);
                self.block::<1>(planes, &shifted, 0, out, o0 + p * ostride, 0, cp);
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn block<const P: usize>(
        &self,
        planes: &[&[i16]; 3],
        runs: &Runs,
        stride: usize,
        out: &mut [i16],
        o0: usize,
        ostride: usize,
        cp: usize,
    ) {
        let red = self.reduction;
        let row = |r: usize| {
            let at = (r - self.r0) * red;
            self.staged.get(at..at + red).unwrap_or(&[])
        };
        let runs = runs.as_slice();
        let mut r = self.r0;
        while r < self.r1 {
            let c = (self.r1 - r).min(ROWS);
            let mut d = [[0i32; ROWS]; P];
            if c == ROWS {
                d = block_i16::<P, ROWS>(planes, runs, stride, [0, 1].map(|k| row(r + k)));
            } else {
                let one = block_i16::<P, 1>(planes, runs, stride, [row(r)]);
                for (dp, o) in d.iter_mut().zip(one.iter()) {
                    dp[0] = o[0];
                }
            }
            for (p, dp) in d.iter().enumerate() {
                let at = (o0 + p * ostride) * cp;
                let Some(o) = out.get_mut(at..at + cp) else {
                    continue;
                };
                for (k, &v) in dp.iter().enumerate().take(c) {
                    if let Some(o) = o.get_mut(r + k) {
                        *o = self.requant.apply(r + k, v);
                    }
                }
            }
            r += c;
        }
        if self.r1 >= self.rows {
            for p in 0..P {
                let at = (o0 + p * ostride) * cp;
                if let Some(o) = out.get_mut(at..at + cp) {
                    o.iter_mut().skip(self.rows).for_each(|v| *v = 0);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requantize_rounds_half_up_once() {
        // m / 2^n = 0.5 exactly.
        assert_eq!(requantize(3, 1 << 30, 31), 2); // 1.5 -> 2
        assert_eq!(requantize(-3, 1 << 30, 31), -1); // -1.5 -> -1
        assert_eq!(requantize(i32::MAX, i32::MAX, 62), 1);
        assert_eq!(requantize(i32::MIN, i32::MAX, 1), -(1i64 << 61) + (1 << 30));
    }
}
