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
use crate::model::{Tensor, byte_i8, le_i32};

/// `round(x * m / 2^n)` (half up) in `i64`; `n` is clamped to `1..=62`. With `|x| <= 2^31`
/// and `0 <= m < 2^31` nothing overflows.
#[inline(always)]
pub fn requantize(x: i32, m: i32, n: u32) -> i64 {
    let n = n.clamp(1, 62);
    let p = i64::from(x) * i64::from(m);
    (p + (1i64 << (n - 1))) >> n
}

/// [`requantize`] for `n >= 32` (the usual case: multipliers are about `2^30`, scales below
/// one) in 32-bit steps, by [`requantize_shifted`] with `s = n - 32` (`n` clamped to
/// `32..=62`). The same value as [`requantize`].
#[cfg(any(mvc_dsp, test))]
#[inline(always)]
pub fn requantize_high(x: i32, m: i32, n: u32) -> i32 {
    requantize_shifted(x, m, n.clamp(32, 62) - 32)
}

/// `round(x m / 2^(32 + s))` (half up) for `s` in `0..=30` and `m >= 0`: with
/// `q = (x m) >> (31 + s)` (which fits `i32`, as `-2^62 < x m < 2^62`), `(x m + 2^(31+s)) >> (32 + s) = (q + 1) >> 1 =
/// (q >> 1) + (q & 1)`, and `q` is one word of the 64-bit product (shifted by 31) shifted by
/// `s`. On the Cortex-M4: one `SMULL` and five simple instructions.
#[cfg(any(mvc_dsp, test))]
#[inline(always)]
pub fn requantize_shifted(x: i32, m: i32, s: u32) -> i32 {
    let p = i64::from(x) * i64::from(m);
    let q = ((p >> 31) as i32).wrapping_shr(s);
    (q >> 1).wrapping_add(q & 1)
}

/// [`requantize`] (its shift clamped to `1..=62`) in 32-bit steps for `m >= 0` (as parsed
/// models have it), where they can give it: for `n >= 32` [`requantize_shifted`] by `n -
/// 32`; for `n` in `1..32` the same with `x` moved up by `32 - n` bits first (`x 2^(32-n) m
/// / 2^32 = x m / 2^n`, so the one rounding is the same), if `x` fits after the move. `None`
/// otherwise (the caller then uses the 64-bit rule): `|x| < 2^(n-1)` always fits, which a
/// pose head's accumulators of 100 products are (shifts 30-32).
#[cfg(any(mvc_dsp, test))]
#[inline(always)]
pub fn requantize32(x: i32, m: i32, n: i32) -> Option<i32> {
    if n >= 32 {
        return Some(requantize_shifted(x, m, (n - 32).min(30) as u32));
    }
    if n < 1 {
        return None;
    }
    let up = (32 - n) as u32;
    let moved = x.wrapping_shl(up);
    (moved.wrapping_shr(up) == x).then(|| requantize_shifted(moved, m, 0))
}

/// [`RowParams::apply`] (the 64-bit rule every requantization of the crate equals) of `x`,
/// its bias already added, by `(m, n)`, out of line and cold: the dense path's fallback
/// where [`requantize32`] gives no value (never for the exported networks' accumulators).
#[cfg(mvc_dsp)]
#[cold]
#[inline(never)]
fn rule64(x: i32, m: i32, n: i32, lo: i32, hi: i32) -> i16 {
    RowParams::new(0, (m, n), None).apply(x, i64::from(lo), i64::from(hi))
}

/// Output channels per staged panel of the int8 outer-product kernel (x86-64 and wasm32
/// with SIMD128 only).
pub const PANEL_I16: usize = 8;

/// Whether a layer whose blocks hold `block_rows` rows (of `reduction` values) is staged in
/// panels for the outer-product kernel ([`stage_panels`]): only on x86-64 (where `pmaddwd`
/// multiplies a broadcast input pair by pairs of 4 or 8 channels) and wasm32 with SIMD128
/// (`i32x4.dot_i16x8_s`, the same operation), and only when every block
/// is whole panels (so panels fit the stage planned for rows) and pairs do not straddle a
/// row's end.
pub const fn uses_panels(block_rows: usize, reduction: usize) -> bool {
    cfg!(mvc_panels)
        && block_rows >= PANEL_I16
        && block_rows.is_multiple_of(PANEL_I16)
        && reduction.is_multiple_of(2)
}

/// Copies rows `r0..r1` of an `i8` weight tensor into `out` as `i16` (as many as fit).
pub fn stage(weight: &Tensor<'_>, r0: usize, r1: usize, out: &mut [i16]) {
    stage_cols(weight, r0, r1, 0..weight.cols, out);
}

/// [`stage`] of the columns `cols` of each row only, row after row (as if the rows were
/// those columns): one parity class of a transposed convolution's rows
/// ([`crate::arena::parity_block_rows`]).
pub fn stage_cols(
    weight: &Tensor<'_>,
    r0: usize,
    r1: usize,
    cols: core::ops::Range<usize>,
    out: &mut [i16],
) {
    let (width, n) = (weight.cols, cols.len());
    debug_assert!(
        r0 <= r1 && r1 * width <= weight.bytes.len() && cols.end <= width,
        "staged rows inside the weight tensor"
    );
    if n == width {
        // Whole rows: one contiguous run of bytes.
        let src = weight.bytes.get(r0 * width..r1 * width).unwrap_or(&[]);
        for (o, &b) in out.iter_mut().zip(src) {
            *o = i16::from(b as i8);
        }
        return;
    }
    for (k, r) in (r0..r1).enumerate() {
        let src = weight
            .bytes
            .get(r * width + cols.start..r * width + cols.end);
        let dst = out.get_mut(k * n..(k + 1) * n);
        for (o, &b) in dst.unwrap_or(&mut []).iter_mut().zip(src.unwrap_or(&[])) {
            *o = i16::from(b as i8);
        }
    }
}

/// Whether the Cortex-M DSP path stages a block of rows `r0..r1` of a layer with `rows` rows
/// of `reduction` values in row pairs ([`stage_pair_cols`], for the 2x2 tiles' `LDRD`):
/// always, but for the first layer's kernel ([`first_layer`]: `arm::C4Block` reads its 8
/// rows one after another) and odd reductions (row after row then, [`stage_cols`]).
#[cfg(mvc_dsp)]
pub const fn dsp_pairs(rows: usize, reduction: usize, r0: usize, r1: usize) -> bool {
    reduction.is_multiple_of(2) && !first_layer(rows, reduction, r0, r1)
}

/// Whether a block is all 8 rows of a layer of the first layer's shape on the DSP path (a
/// 3x3 convolution of the 4-channel input: [`super::arm::C4_REDUCTION`] values a row).
#[cfg(mvc_dsp)]
const fn first_layer(rows: usize, reduction: usize, r0: usize, r1: usize) -> bool {
    r0 == 0 && r1 == 8 && rows == 8 && reduction == super::arm::C4_REDUCTION
}

/// [`stage_cols`] in row pairs: rows `r0 + 2 g` and `r0 + 2 g + 1` at `2 g n..` (`n =
/// cols.len()`, even) as `[k / 2][row of the pair][k % 2]`, so the two rows' words of one
/// value pair are side by side (one `LDRD` on the Cortex-M4); an odd last row after them, as
/// [`stage_cols`] writes it (the offset of row `r0 + i`'s pair or row is `i n` either way).
#[cfg(any(mvc_dsp, test))]
pub fn stage_pair_cols(
    weight: &Tensor<'_>,
    r0: usize,
    r1: usize,
    cols: core::ops::Range<usize>,
    out: &mut [i16],
) {
    let (width, n) = (weight.cols, cols.len());
    debug_assert!(n.is_multiple_of(2), "row pairs of whole value pairs");
    let row = |r: usize| {
        let w = weight
            .bytes
            .get(r * width + cols.start..r * width + cols.end);
        debug_assert!(w.is_some(), "staged row inside the weight tensor");
        w.unwrap_or(&[])
    };
    let widen = |b: u8| i16::from(b as i8);
    let mut r = r0;
    while r + 1 < r1 {
        let at = (r - r0) * n;
        let dst = out.get_mut(at..at + 2 * n).unwrap_or(&mut []);
        let (a, b) = (row(r), row(r + 1));
        #[cfg(mvc_dsp)]
        let (dst, a, b) = {
            let done = super::arm::stage_pair_quads(a, b, dst);
            (
                dst.get_mut(2 * done..).unwrap_or(&mut []),
                a.get(done..).unwrap_or(&[]),
                b.get(done..).unwrap_or(&[]),
            )
        };
        for ((d, x), y) in dst
            .as_chunks_mut::<4>()
            .0
            .iter_mut()
            .zip(a.as_chunks::<2>().0)
            .zip(b.as_chunks::<2>().0)
        {
            *d = [widen(x[0]), widen(x[1]), widen(y[0]), widen(y[1])];
        }
        r += 2;
    }
    if r < r1 {
        let at = (r - r0) * n;
        let dst = out.get_mut(at..at + n).unwrap_or(&mut []);
        for (o, &b) in dst.iter_mut().zip(row(r)) {
            *o = widen(b);
        }
    }
}

/// Narrows `buf`, `q - zero` values of one int8 activation, to their `i8` bytes `q` in place,
/// two per element (value `2 k` in the low byte of element `k`, `2 k + 1` in the high byte:
/// on a little-endian target the elements' bytes are the `i8` values in order). Returns the
/// elements now holding them (`buf.len().div_ceil(2)`). Lossless for a layer's outputs: its
/// requantization clamps `q` to `-128..=127` ([`Requant::range`]); [`widen_i8`] gives the
/// values back.
pub fn narrow_i8(buf: &mut [i16], zero: i32) -> usize {
    let n = buf.len();
    let byte = |v: i16| {
        let q = i32::from(v).wrapping_add(zero);
        debug_assert!(
            (-128..=127).contains(&q),
            "a stored int8 activation fits i8"
        );
        u16::from(q as i8 as u8)
    };
    // Forward in place: element `k` is written after values `2 k` and `2 k + 1` were read,
    // and no later pair reads it.
    for k in 0..n.div_ceil(2) {
        let lo = buf.get(2 * k).map_or(0, |&v| byte(v));
        let hi = buf.get(2 * k + 1).map_or(0, |&v| byte(v));
        if let Some(o) = buf.get_mut(k) {
            *o = (lo | hi << 8) as i16;
        }
    }
    n.div_ceil(2)
}

/// Widens values `from..from + out.len()` of an activation narrowed by [`narrow_i8`] (`from`
/// even) back to `q - zero` values in `out`; values past `stored`'s end are left as they are.
pub fn widen_i8(stored: &[i16], from: usize, zero: i32, out: &mut [i16]) {
    debug_assert!(from.is_multiple_of(2), "widened from a whole element");
    let z = zero as i16;
    let words = stored.get(from / 2..).unwrap_or(&[]);
    let (pairs, last) = out.as_chunks_mut::<2>();
    for (o, &w) in pairs.iter_mut().zip(words) {
        o[0] = i16::from(w as i8).wrapping_sub(z);
        o[1] = i16::from((w >> 8) as i8).wrapping_sub(z);
    }
    if let (Some(o), Some(&w)) = (last.first_mut(), words.get(pairs.len())) {
        *o = i16::from(w as i8).wrapping_sub(z);
    }
}

/// Stages rows `r0..r1` as `i16` panels of [`PANEL_I16`] rows for the outer-product kernel:
/// panel `g` (rows `r0 + 8 g ..`) is `[k / 2][row in panel][k % 2]`, `8 * reduction` values,
/// rows past `r1` zero. Only the order differs from [`stage`]; every product is the same.
pub fn stage_panels(weight: &Tensor<'_>, r0: usize, r1: usize, out: &mut [i16]) {
    stage_panel_cols(weight, r0, r1, 0..weight.cols, out);
}

/// [`stage_panels`] of the columns `cols` of each row only (as if the rows were those
/// columns).
pub fn stage_panel_cols(
    weight: &Tensor<'_>,
    r0: usize,
    r1: usize,
    cols: core::ops::Range<usize>,
    out: &mut [i16],
) {
    let (stride, c0, cols) = (weight.cols, cols.start, cols.len());
    let per_panel = PANEL_I16 * cols;
    for (g, panel) in out.chunks_mut(per_panel.max(1)).enumerate() {
        let base = r0 + g * PANEL_I16;
        if base >= r1 {
            break;
        }
        // Pair k of the panel's rows: the k-th pair of each row, rows past r1 zero.
        let rows: [&[u8]; PANEL_I16] = core::array::from_fn(|j| {
            let at = (base + j) * stride + c0;
            if base + j < r1 {
                // (The assert reads only `w`: a new capture would change the release code.)
                let w = weight.bytes.get(at..at + cols);
                debug_assert!(w.is_some(), "panel row inside the weights");
                w.unwrap_or(&[])
            } else {
                &[]
            }
        });
        let (pairs, _) = panel.as_chunks_mut::<{ 2 * PANEL_I16 }>();
        #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
        let (pairs, rows) = if rows.iter().all(|r| r.len() == cols) {
            let done = super::x86::stage_panel(&rows, pairs);
            let (_, rest) = pairs.split_at_mut(done.min(pairs.len()));
            debug_assert!(
                rows.iter().all(|r| 2 * done <= r.len()),
                "the x86 panel stager stays inside its rows"
            );
            (rest, rows.map(|r| r.get(2 * done..).unwrap_or(&[])))
        } else {
            (pairs, rows)
        };
        for (j, row) in rows.iter().enumerate() {
            if row.len() < 2 * pairs.len() {
                pairs.iter_mut().for_each(|d| d[2 * j..2 * j + 2].fill(0));
                continue;
            }
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            let (pairs, row) = {
                let done = super::simd::stage_row(row, j, pairs);
                (
                    pairs.get_mut(done..).unwrap_or(&mut []),
                    row.get(2 * done..).unwrap_or(&[]),
                )
            };
            for (d, s) in pairs.iter_mut().zip(row.chunks_exact(2)) {
                d[2 * j] = i16::from(s[0] as i8);
                d[2 * j + 1] = i16::from(s[1] as i8);
            }
        }
    }
}

/// The requantization parameters of one layer. (The tensors as their bytes: copied into
/// every block's `Int8Layer`, whole `Tensor`s made it 108 bytes, a `memcpy` per block on
/// the Cortex-M4.)
#[derive(Clone, Copy, Debug)]
pub struct Requant<'a> {
    /// `[rows]` i32 biases, little-endian.
    pub bias: &'a [u8],
    /// `[rows]` i32 multipliers, little-endian.
    pub multiplier: &'a [u8],
    /// `[rows]` i8 right shifts.
    pub shift: &'a [u8],
    /// The negative-side (multipliers, shifts) of a LeakyReLU layer, as `multiplier` and
    /// `shift`.
    pub negative: Option<(&'a [u8], &'a [u8])>,
    /// The output zero point (0 for a final layer).
    pub zero_point: i32,
    /// The activation.
    pub activation: Activation,
    /// Whether the layer is final (16-bit output, no activation).
    pub final_layer: bool,
}

/// One row's requantization parameters, read once for a block of positions.
#[derive(Clone, Copy, Debug, Default)]
pub struct RowParams {
    pub(super) bias: i32,
    pub(super) pos: (i32, i32),
    pub(super) neg: Option<(i32, i32)>,
}

impl RowParams {
    /// From the row's bias, its `(multiplier, shift)` and, for a LeakyReLU layer, the
    /// negative side's pair.
    pub fn new(bias: i32, pos: (i32, i32), neg: Option<(i32, i32)>) -> RowParams {
        RowParams { bias, pos, neg }
    }

    /// The stored output for accumulator `acc` (bias not yet added) in the output range
    /// `lo..=hi` ([`Requant::range`]): `x = acc + bias` (saturating), the side's pair, one
    /// rounding ([`requantize`]), then `max(lo)` and `min(hi)`. Every requantization of the
    /// crate (scalar or SIMD) equals this.
    #[inline(always)]
    pub fn apply(&self, acc: i32, lo: i64, hi: i64) -> i16 {
        let x = acc.saturating_add(self.bias);
        let (m, n) = match self.neg {
            Some(mn) if x < 0 => mn,
            _ => self.pos,
        };
        let r = requantize(x, m, n.clamp(1, 62) as u32);
        // `max` then `min`, not `clamp`: the same for `lo <= hi`, and no panic path.
        r.max(lo).min(hi) as i16
    }
}

/// One row's requantization in 32-bit steps ([`Requant::row32`]): the bias, the
/// `(multiplier, shift - 32)` pairs for `x >= 0` and `x < 0` (the same pair unless the
/// layer is LeakyReLU; side by side, so the side is an index: one `LDRD` from the sign bit,
/// not two selects), and the output range.
#[cfg(mvc_dsp)]
#[derive(Clone, Copy, Debug)]
pub struct Row32 {
    bias: i32,
    sides: [(i32, u32); 2],
    lo: i32,
    hi: i32,
}

#[cfg(mvc_dsp)]
impl Row32 {
    /// A row whose every output is 0: the initial value of the array
    /// [`Requant::rows32`] fills.
    const ZERO: Row32 = Row32 {
        bias: 0,
        sides: [(0, 0); 2],
        lo: 0,
        hi: 0,
    };

    /// [`Requant::apply_row`]'s value for `acc`, by [`requantize_shifted`].
    #[inline(always)]
    pub fn apply(&self, acc: i32) -> i16 {
        let x = acc.saturating_add(self.bias);
        let (m, s) = self.sides[usize::from(x < 0)];
        requantize_shifted(x, m, s).max(self.lo).min(self.hi) as i16
    }

    /// `out[k] = rows[k].apply(acc[k])` (out of line: the first layer's 8 channels of a
    /// position).
    #[inline(never)]
    pub fn apply_all(rows: &[Row32], acc: &[i32], out: &mut [i16]) {
        for ((o, f), &v) in out.iter_mut().zip(rows).zip(acc) {
            *o = f.apply(v);
        }
    }
}

impl Requant<'_> {
    /// Row `row`'s parameters. (Out of line on wasm: read once per panel, inlined it is 0.7
    /// KB of module.)
    #[cfg_attr(not(target_arch = "wasm32"), inline)]
    #[cfg_attr(target_arch = "wasm32", inline(never))]
    pub fn row(&self, row: usize) -> RowParams {
        RowParams {
            bias: le_i32(self.bias, row),
            pos: (
                le_i32(self.multiplier, row),
                i32::from(byte_i8(self.shift, row)),
            ),
            neg: self
                .negative
                .map(|(m, n)| (le_i32(m, row), i32::from(byte_i8(n, row)))),
        }
    }

    /// The stored output of row `row` for accumulator `acc` (bias not yet added).
    #[inline]
    pub fn apply(&self, row: usize, acc: i32) -> i16 {
        self.apply_row(&self.row(row), acc)
    }

    /// [`Requant::apply`] with the row's parameters already read.
    #[inline(always)]
    pub fn apply_row(&self, rp: &RowParams, acc: i32) -> i16 {
        let (lo, hi) = self.range();
        rp.apply(acc, lo, hi)
    }

    /// [`Requant::apply_row`] out of line: the DSP tiles' fallback for a row whose shift is
    /// below 32 (in the exported networks only the pose heads', which are dense layers:
    /// [`Requant::apply_rows`]), kept out of the inlined output loops.
    #[cfg(mvc_dsp)]
    #[cold]
    #[inline(never)]
    pub fn apply_row_cold(&self, rp: &RowParams, acc: i32) -> i16 {
        self.apply_row(rp, acc)
    }

    /// `out[k]` = [`Requant::apply`] of row `r0 + k` for `acc[k]`, the dense layers' outputs
    /// on the DSP path: the rows' parameters read in order (zipped slices: no check per
    /// row), each row in 32-bit steps ([`requantize32`], also for the pose heads' shifts
    /// below 32) or, where they cannot give it, the 64-bit rule. Rows without parameters
    /// (never in a parsed model) are left as they are.
    #[cfg(mvc_dsp)]
    #[inline(never)]
    pub fn apply_rows(&self, r0: usize, acc: &[i32], out: &mut [i16]) {
        let (lo, hi) = self.range();
        let (lo, hi) = (lo as i32, hi as i32);
        let from = r0.saturating_mul(4);
        fn words(b: &[u8], from: usize) -> &[[u8; 4]] {
            b.get(from..).unwrap_or(&[]).as_chunks::<4>().0
        }
        let word = |w: &[u8; 4]| i32::from_le_bytes(*w);
        let rule = |x: i32, m: &[u8; 4], n: &u8, (lo, hi): (i32, i32)| {
            let (m, n) = (word(m), i32::from(*n as i8));
            match requantize32(x, m, n) {
                Some(r) => r.max(lo).min(hi) as i16,
                None => rule64(x, m, n, lo, hi),
            }
        };
        let rows = words(self.bias, from)
            .iter()
            .zip(words(self.multiplier, from))
            .zip(self.shift.get(r0..).unwrap_or(&[]));
        debug_assert!(rows.len() >= acc.len(), "every row has its parameters");
        let outs = out.iter_mut().zip(acc);
        match self.negative {
            // A final layer's range as constants (one `SSAT`, not two compares and selects).
            None if self.final_layer => {
                for ((o, &a), ((b, m), n)) in outs.zip(rows) {
                    *o = rule(a.saturating_add(word(b)), m, n, (-32768, 32767));
                }
            }
            None => {
                for ((o, &a), ((b, m), n)) in outs.zip(rows) {
                    *o = rule(a.saturating_add(word(b)), m, n, (lo, hi));
                }
            }
            Some((nm, ns)) => {
                let neg = words(nm, from).iter().zip(ns.get(r0..).unwrap_or(&[]));
                for (((o, &a), ((b, m), n)), (nm, ns)) in outs.zip(rows).zip(neg) {
                    let x = a.saturating_add(word(b));
                    *o = if x < 0 {
                        rule(x, nm, ns, (lo, hi))
                    } else {
                        rule(x, m, n, (lo, hi))
                    };
                }
            }
        }
    }

    /// [`Requant::row32`] of rows `r0..r0 + out.len()` into `out`; `None` if a row has no
    /// 32-bit rule. (Out of line, a loop: unrolled for 8 rows it was 1 KB of flash.)
    #[cfg(mvc_dsp)]
    #[inline(never)]
    pub fn rows32(&self, r0: usize, out: &mut [Row32]) -> Option<()> {
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.row32_once(r0 + k)?;
        }
        Some(())
    }

    /// [`Requant::row32`] out of line, for the few-output paths above (the tiles' loops keep
    /// it inlined: out of line there, the shape network took 6% more instructions).
    #[cfg(mvc_dsp)]
    #[inline(never)]
    fn row32_once(&self, row: usize) -> Option<Row32> {
        self.row32(row)
    }

    /// Row `row`'s parameters for [`Row32::apply`], if both its shifts are at least 32 and
    /// its multipliers not negative (as validated; else [`Requant::apply_row`] is needed). The zero point is validated to
    /// `-128..=127`, so the output range fits `i32` (wrapping only keeps an overflow panic
    /// path out).
    #[cfg(mvc_dsp)]
    #[inline]
    pub fn row32(&self, row: usize) -> Option<Row32> {
        self.row32_of(&self.row(row))
    }

    /// [`Requant::row32`] from a row's parameters already read.
    #[cfg(mvc_dsp)]
    #[inline(always)]
    fn row32_of(&self, rp: &RowParams) -> Option<Row32> {
        let (lo, hi) = if self.final_layer {
            (-32768, 32767)
        } else {
            let lo = if self.activation == Activation::Relu {
                0
            } else {
                (-128i32).wrapping_sub(self.zero_point)
            };
            (lo, 127i32.wrapping_sub(self.zero_point))
        };
        let short = |(m, n): (i32, i32)| (n >= 32 && m >= 0).then(|| (m, n.min(62) as u32 - 32));
        Some(Row32 {
            bias: rp.bias,
            sides: [
                short(rp.pos)?,
                match rp.neg {
                    Some(mn) => short(mn)?,
                    None => short(rp.pos)?,
                },
            ],
            lo,
            hi,
        })
    }

    /// [`Requant::apply_row`] for the channels of one panel (`o` and `acc` in step with
    /// `params`). Out of line on wasm: inlined into each block size, the unrolled
    /// requantizations cost several KB of module each.
    /// (The same arithmetic as [`Requant::apply_row`] with the output range read once.)
    #[cfg(not(target_feature = "avx2"))]
    #[cfg_attr(target_arch = "wasm32", inline(never))]
    pub fn apply_panel(
        &self,
        params: &[RowParams; PANEL_I16],
        acc: &[i32; PANEL_I16],
        o: &mut [i16],
    ) {
        let (lo, hi) = self.range();
        for ((o, &v), rp) in o.iter_mut().zip(acc.iter()).zip(params.iter()) {
            *o = rp.apply(v, lo, hi);
        }
    }

    /// The range of stored outputs: `q - z` for `q` in `-128..=127` (from 0 for ReLU), or
    /// the 16-bit range of a final layer.
    #[inline(always)]
    pub fn range(&self) -> (i64, i64) {
        if self.final_layer {
            return (-32768, 32767);
        }
        let z = i64::from(self.zero_point);
        let lo = if self.activation == Activation::Relu {
            0
        } else {
            -128 - z
        };
        (lo, 127 - z)
    }

    /// Rows `base..base + 8`'s parameters for the SIMD128 panel requantization.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    pub fn lanes8(&self, base: usize) -> PanelLanes {
        let rows = core::array::from_fn(|j| self.row(base + j));
        super::simd::PanelRequant::new(&rows, self.range())
    }

    /// Rows `base..base + 8`'s parameters for the 8-lane requantization.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    pub fn lanes8(&self, base: usize) -> super::x86::Requant8 {
        let (lo, hi) = self.range();
        super::x86::Requant8::new(
            core::array::from_fn(|j| {
                let r = self.row(base + j);
                (r.bias, r.pos, r.neg)
            }),
            lo,
            hi,
        )
    }
}

/// A panel's requantization parameters, made once per layer for its first panels
/// ([`Lanes`]): 8 lanes of `pmuldq` operands on x86-64 with AVX2, vectors per channel (and
/// the channels' [`RowParams`]) on wasm32 with SIMD128.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
pub type PanelLanes = super::x86::Requant8;

/// A panel's requantization parameters, made once per layer for its first panels
/// ([`Lanes`]): 8 lanes of `pmuldq` operands on x86-64 with AVX2, vectors per channel (and
/// the channels' [`RowParams`]) on wasm32 with SIMD128.
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub type PanelLanes = super::simd::PanelRequant;

/// Where one panel's outputs go: channels `base..base + w` of positions `ostride` apart
/// with `cp` channels each.
#[cfg(mvc_panels)]
struct Dest8 {
    base: usize,
    w: usize,
    ostride: usize,
    cp: usize,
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
    /// Whether the rows are staged in panels ([`stage_panels`], [`uses_panels`]) rather
    /// than row after row ([`stage`]).
    pub panels: bool,
    /// The 8-lane requantization parameters of the layer's first panels (rows `8 i ..`),
    /// made once per layer ([`Lanes`]); later panels make theirs per call.
    #[cfg(any(
        all(target_arch = "x86_64", target_feature = "avx2"),
        all(target_arch = "wasm32", target_feature = "simd128")
    ))]
    pub lanes: &'s [PanelLanes],
}

/// Most panels whose requantization parameters a layer keeps (128 rows).
#[cfg(any(
    all(target_arch = "x86_64", target_feature = "avx2"),
    all(target_arch = "wasm32", target_feature = "simd128")
))]
pub const LANES: usize = 16;

/// A layer's panel requantization parameters for its first [`LANES`] panels.
#[cfg(any(
    all(target_arch = "x86_64", target_feature = "avx2"),
    all(target_arch = "wasm32", target_feature = "simd128")
))]
pub type Lanes = heapless::Vec<PanelLanes, LANES>;

/// The parameters of the panels of `rows` rows, as far as [`LANES`] go.
#[cfg(any(
    all(target_arch = "x86_64", target_feature = "avx2"),
    all(target_arch = "wasm32", target_feature = "simd128")
))]
pub fn lanes(requant: &Requant<'_>, rows: usize) -> Lanes {
    let mut v = Lanes::new();
    for g in 0..rows.div_ceil(PANEL_I16).min(LANES) {
        // (Within capacity by the bound above.)
        let _ = v.push(requant.lanes8(g * PANEL_I16));
    }
    v
}

impl Int8Layer<'_, '_> {
    /// Zeroes the padding channels (from `rows` to `cp`) of `n` positions when this block
    /// holds the layer's last row.
    #[inline(always)]
    fn zero_padding(&self, n: usize, out: &mut [i16], o0: usize, ostride: usize, cp: usize) {
        let pad = cp.saturating_sub(self.rows);
        if self.r1 < self.rows || pad == 0 {
            return;
        }
        for p in 0..n {
            let at = (o0 + p * ostride) * cp + self.rows;
            debug_assert!(at + pad <= out.len(), "padded position inside the output");
            // (One padding channel, the layers' case, without a loop over it.)
            if pad == 1 {
                if let Some(v) = out.get_mut(at) {
                    *v = 0;
                }
            } else if let Some(o) = out.get_mut(at..at + pad) {
                o.iter_mut().for_each(|v| *v = 0);
            }
        }
    }

    /// Computes channels `r0..r1` of the `n` positions of `work` (at most [`BLOCK_I16`]),
    /// writing position `p`'s channels at `out[(o0 + p * ostride) * cp..][..cp]` (`place`;
    /// and zeroing its padding channels when the block holds the last row).
    pub fn positions(&self, work: super::Work<'_, i16>, out: &mut [i16], place: super::Place) {
        let n = work.n.min(BLOCK_I16);
        #[cfg(mvc_panels)]
        if self.panels {
            return self.panel_positions(super::Work { n, ..work }, out, place);
        }
        #[cfg(mvc_dsp)]
        return self.dsp_positions(super::Work { n, ..work }, out, place);
        #[allow(unreachable_code)]
        let super::Work {
            planes,
            runs,
            stride,
            ..
        } = work;
        let super::Place { o0, ostride, cp } = place;
        let mut p0 = 0;
        while p0 < n {
            // (On wasm with SIMD128 one position at a time: its multi-position layers all
            // take the panel path, and the 4-position block would cost 6.5 KB of module.)
            let m = if n - p0 >= 4 && !(cfg!(target_arch = "wasm32") && cfg!(mvc_panels)) {
                4
            } else {
                1
            };
            let shift = p0 * stride;
            let shifted = planes.map(|p| {
                debug_assert!(
                    p.is_empty() || shift <= p.len(),
                    "int8 block inside its plane"
                );
                p.get(shift..).unwrap_or(&[])
            });
            let o = o0 + p0 * ostride;
            if m == 4 {
                self.block::<4>(&shifted, runs, stride, out, o, ostride, cp);
            } else {
                self.block::<1>(&shifted, runs, 0, out, o, 0, cp);
            }
            p0 += m;
        }
    }

    /// [`Int8Layer::positions`] with the Cortex-M DSP tiles (`kernels::arm`): for each pair
    /// of rows, their requantization parameters once, then the positions two at a time
    /// (2x2 tiles); a last odd row four positions at a time.
    #[cfg(mvc_dsp)]
    fn dsp_positions(&self, work: super::Work<'_, i16>, out: &mut [i16], place: super::Place) {
        let super::Work {
            planes,
            runs,
            stride,
            n,
        } = work;
        let super::Place { o0, ostride, cp } = place;
        use super::arm::{Checked, tile11, tile12, tile22, tile41};
        if self
            .dsp_first_layer(planes, runs.as_slice(), stride, n, out, o0, ostride, cp)
            .is_some()
        {
            return;
        }
        let red = self.reduction;
        // Row `r`'s values (`len = red`), or its pair's (`2 red`: [`stage_pair_cols`]).
        let row = |r: usize, len: usize| {
            let at = (r - self.r0) * red;
            let w = self.staged.get(at..at + len);
            debug_assert!(w.is_some(), "staged row inside the stage");
            w.unwrap_or(&[])
        };
        let paired = dsp_pairs(self.rows, red, self.r0, self.r1);
        let runs = runs.as_slice();
        let put = |out: &mut [i16], p: usize, r: usize, rp: &(RowParams, Option<Row32>), v: i32| {
            debug_assert!(
                (o0 + p * ostride) * cp + r < out.len(),
                "SMLAD tile output inside the output"
            );
            if let Some(o) = out.get_mut((o0 + p * ostride) * cp + r) {
                *o = match &rp.1 {
                    Some(f) => f.apply(v),
                    None => self.requant.apply_row_cold(&rp.0, v),
                };
            }
        };
        let params = |r: usize| (self.requant.row(r), self.requant.row32(r));
        let checked = Checked::new(planes, runs, stride, n, red);
        let mut r = self.r0;
        while r < self.r1 {
            if self.r1 - r >= 2 && paired {
                let rp = [params(r), params(r + 1)];
                let w = row(r, 2 * red);
                let pair = checked.pair22(w);
                let mut p = 0;
                while p + 2 <= n {
                    let t = match pair.as_ref().and_then(|q| q.tile(p)) {
                        Some(t) => t,
                        None => tile22(planes, runs, p * stride, stride, w),
                    };
                    for (j, tj) in t.iter().enumerate() {
                        // Both rows' outputs of a position are neighbours: one bounds
                        // check, and no per-output choice of the rule where both rows
                        // have the 32-bit one (always, in the exported networks).
                        let at = (o0 + (p + j) * ostride) * cp + r;
                        match (&rp[0].1, &rp[1].1, out.get_mut(at..at + 2)) {
                            (Some(f0), Some(f1), Some([o0v, o1v])) => {
                                *o0v = f0.apply(tj[0]);
                                *o1v = f1.apply(tj[1]);
                            }
                            _ => {
                                put(out, p + j, r, &rp[0], tj[0]);
                                put(out, p + j, r + 1, &rp[1], tj[1]);
                            }
                        }
                    }
                    p += 2;
                }
                if p < n {
                    let t = tile12(planes, runs, p * stride, w);
                    put(out, p, r, &rp[0], t[0]);
                    put(out, p, r + 1, &rp[1], t[1]);
                }
                r += 2;
            } else {
                // A layer's odd last row, or a row of a layer staged row after row.
                let rp = params(r);
                let w = row(r, red);
                let mut p = 0;
                while p + 4 <= n {
                    let t = match checked.tile41(p, w) {
                        Some(t) => t,
                        None => tile41(planes, runs, p * stride, stride, w),
                    };
                    for (j, &v) in t.iter().enumerate() {
                        put(out, p + j, r, &rp, v);
                    }
                    p += 4;
                }
                while p < n {
                    put(out, p, r, &rp, tile11(planes, runs, p * stride, w));
                    p += 1;
                }
                r += 1;
            }
        }
        self.zero_padding(n, out, o0, ostride, cp);
    }

    /// [`Int8Layer::dsp_positions`] for the first layer's blocks (8 rows of 3 runs of
    /// [`super::arm::C4_RUN`], a 3x3 convolution of the 4-channel input, all rows staged):
    /// each position's 8 channels at once ([`super::arm::C4Block`]), requantized together.
    /// `None` where the block is not of that shape (the caller's tiles then compute every
    /// position, over anything written here). (Its arguments one by one, not a `Work` and a
    /// `Place` as the other helpers: with those LLVM laid out the M4 tiles' loops otherwise,
    /// 0.9% more instructions for the shape network.)
    #[cfg(mvc_dsp)]
    #[allow(clippy::too_many_arguments)]
    fn dsp_first_layer(
        &self,
        planes: &[&[i16]; 3],
        runs: &[super::Run],
        stride: usize,
        n: usize,
        out: &mut [i16],
        o0: usize,
        ostride: usize,
        cp: usize,
    ) -> Option<()> {
        use super::arm::{C4_REDUCTION, C4_RUN, C4Block};
        let shaped = self.r0 == 0
            && self.r1 == 8
            && self.rows == 8
            && self.reduction == C4_REDUCTION
            && runs.len() == 3
            && runs
                .iter()
                .enumerate()
                .all(|(j, r)| r.len == C4_RUN && r.weight == j * C4_RUN);
        if !shaped {
            return None;
        }
        let input = |j: usize| {
            let r = runs.get(j)?;
            planes.get(r.plane)?.get(r.input..)
        };
        let block = C4Block::new([input(0)?, input(1)?, input(2)?], stride, n, self.staged)?;
        let mut params = [Row32::ZERO; 8];
        self.requant.rows32(0, &mut params)?;
        for p in 0..n {
            let s = block.sums(p)?;
            let at = (o0 + p * ostride) * cp;
            Row32::apply_all(&params, &s, out.get_mut(at..at + 8)?);
        }
        self.zero_padding(n, out, o0, ostride, cp);
        Some(())
    }

    /// [`Int8Layer::positions`] through the staged panels ([`stage_panels`]): for each
    /// panel, its requantization parameters once, then the positions in register blocks of
    /// [`super::PANEL_POSITIONS_I16`].
    #[cfg(mvc_panels)]
    fn panel_positions(&self, work: super::Work<'_, i16>, out: &mut [i16], place: super::Place) {
        let super::Work {
            planes,
            runs,
            stride,
            n,
        } = work;
        let super::Place { o0, ostride, cp } = place;
        let per_panel = PANEL_I16 * self.reduction;
        let runs = runs.as_slice();
        for (g, panel) in self.staged.chunks(per_panel.max(1)).enumerate() {
            let base = self.r0 + g * PANEL_I16;
            if base >= self.r1 {
                break;
            }
            #[cfg(any(
                all(target_arch = "x86_64", target_feature = "avx2"),
                all(target_arch = "wasm32", target_feature = "simd128")
            ))]
            let made;
            #[cfg(any(
                all(target_arch = "x86_64", target_feature = "avx2"),
                all(target_arch = "wasm32", target_feature = "simd128")
            ))]
            let params = match self.lanes.get(base / PANEL_I16) {
                Some(p) => p,
                None => {
                    made = self.requant.lanes8(base);
                    &made
                }
            };
            #[cfg(not(any(
                all(target_arch = "x86_64", target_feature = "avx2"),
                all(target_arch = "wasm32", target_feature = "simd128")
            )))]
            let params: &[RowParams; PANEL_I16] =
                &core::array::from_fn(|j| self.requant.row(base + j));
            let d = Dest8 {
                base,
                w: (self.r1 - base).min(PANEL_I16),
                ostride,
                cp,
            };
            let mut p0 = 0;
            while p0 < n {
                #[allow(unused_mut)]
                let mut m = (n - p0).min(super::PANEL_POSITIONS_I16);
                // Without AVX2 blocks of 4, 2 and 1 positions only: a last block of 2 or 3
                // after blocks of 4 is a block of 4 that starts early, computing some
                // positions twice (the same values written again); 3 positions alone are 2
                // and 1. (A block of 3 would be 2.5 KB more module on wasm.)
                #[cfg(not(target_feature = "avx2"))]
                if m > 1 && m < 4 {
                    if n >= 4 {
                        (m, p0) = (4, n - 4);
                    } else {
                        m = 2;
                    }
                }
                let shift = p0 * stride;
                let sh = planes.map(|p| {
                    debug_assert!(
                        p.is_empty() || shift <= p.len(),
                        "panel block inside its plane"
                    );
                    p.get(shift..).unwrap_or(&[])
                });
                let o = o0 + p0 * ostride;
                match m {
                    1 => self.panel_block::<1>(&sh, runs, stride, panel, params, &d, out, o),
                    2 => self.panel_block::<2>(&sh, runs, stride, panel, params, &d, out, o),
                    #[cfg(target_feature = "avx2")]
                    3 => self.panel_block::<3>(&sh, runs, stride, panel, params, &d, out, o),
                    // (Without AVX2 a block is 1, 2 or 4 positions: no code for others.)
                    #[cfg(not(target_feature = "avx2"))]
                    _ => self.panel_block::<4>(&sh, runs, stride, panel, params, &d, out, o),
                    #[cfg(target_feature = "avx2")]
                    4 => self.panel_block::<4>(&sh, runs, stride, panel, params, &d, out, o),
                    #[cfg(target_feature = "avx2")]
                    5 => self.panel_block::<5>(&sh, runs, stride, panel, params, &d, out, o),
                    #[cfg(target_feature = "avx2")]
                    6 => self.panel_block::<6>(&sh, runs, stride, panel, params, &d, out, o),
                    #[cfg(target_feature = "avx2")]
                    7 => self.panel_block::<7>(&sh, runs, stride, panel, params, &d, out, o),
                    #[cfg(target_feature = "avx2")]
                    _ => self.panel_block::<8>(&sh, runs, stride, panel, params, &d, out, o),
                }
                p0 += m;
            }
        }
        self.zero_padding(n, out, o0, ostride, cp);
    }

    /// `P` positions through one staged panel, requantized with `params`.
    #[cfg(mvc_panels)]
    #[allow(clippy::too_many_arguments)]
    #[cfg_attr(target_arch = "x86_64", inline(always))]
    // (On wasm out of line: inlined, the four block sizes cost 20 KB of module.)
    #[cfg_attr(not(target_arch = "x86_64"), inline(never))]
    fn panel_block<const P: usize>(
        &self,
        planes: &[&[i16]; 3],
        runs: &[super::Run],
        stride: usize,
        panel: &[i16],
        #[cfg(any(
            all(target_arch = "x86_64", target_feature = "avx2"),
            all(target_arch = "wasm32", target_feature = "simd128")
        ))]
        params: &PanelLanes,
        #[cfg(not(any(
            all(target_arch = "x86_64", target_feature = "avx2"),
            all(target_arch = "wasm32", target_feature = "simd128")
        )))]
        params: &[RowParams; PANEL_I16],
        d: &Dest8,
        out: &mut [i16],
        o0: usize,
    ) {
        // wasm32: blocks of 2-4 positions requantize one channel across the positions at a
        // time (SIMD128 has no per-lane shift, and a channel's shift is one number).
        #[cfg(target_arch = "wasm32")]
        if P > 1 {
            let sums = super::simd::panel_sums::<P>(planes, runs, stride, panel);
            let q = super::simd::requant_panel::<P>(&sums, params);
            for (p, qp) in q.iter().enumerate() {
                let at = (o0 + p * d.ostride) * d.cp + d.base;
                if let Some(o) = out.get_mut(at..at + d.w) {
                    if let Ok(o) = <&mut [i16; PANEL_I16]>::try_from(&mut *o) {
                        *o = *qp;
                    } else {
                        o.iter_mut().zip(qp).for_each(|(o, &v)| *o = v);
                    }
                }
            }
            return;
        }
        let sums = super::simd::panel_i16::<P>(planes, runs, stride, panel);
        for (p, dp) in sums.iter().enumerate() {
            let at = (o0 + p * d.ostride) * d.cp + d.base;
            debug_assert!(
                at + d.w <= out.len(),
                "int8 panel outputs inside the output"
            );
            let Some(o) = out.get_mut(at..at + d.w) else {
                continue;
            };
            #[cfg(target_feature = "avx2")]
            {
                let q = super::x86::requant8(*dp, params);
                o.iter_mut().zip(q).for_each(|(o, v)| *o = v as i16);
            }
            #[cfg(not(any(
                all(target_arch = "x86_64", target_feature = "avx2"),
                all(target_arch = "wasm32", target_feature = "simd128")
            )))]
            self.requant.apply_panel(params, dp, o);
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            self.requant.apply_panel(&params.rows, dp, o);
        }
    }

    #[allow(clippy::too_many_arguments)]
    #[cfg_attr(not(all(target_arch = "wasm32", mvc_panels)), inline(always))]
    #[cfg_attr(all(target_arch = "wasm32", mvc_panels), inline(never))]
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
            // (No assert: even one on `get`'s result changed the x86-64 release code.)
            self.staged.get(at..at + red).unwrap_or(&[])
        };
        let runs = runs.as_slice();
        let mut r = self.r0;
        while r < self.r1 {
            // (On wasm with SIMD128 one row at a time: only the few small layers that are not
            // staged in panels come here, and the 2-row kernel would be 0.6 KB of module.)
            let c = if cfg!(all(target_arch = "wasm32", mvc_panels)) {
                1
            } else {
                (self.r1 - r).min(ROWS)
            };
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
                debug_assert!(at + cp <= out.len(), "int8 block outputs inside the output");
                let Some(o) = out.get_mut(at..at + cp) else {
                    continue;
                };
                for (k, &v) in dp.iter().enumerate().take(c) {
                    debug_assert!(r + k < o.len(), "output channel inside the position");
                    if let Some(o) = o.get_mut(r + k) {
                        *o = self.requant.apply(r + k, v);
                    }
                }
            }
            r += c;
        }
        self.zero_padding(P, out, o0, ostride, cp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_pairs_hold_each_value_where_the_tiles_read_it() {
        // 7 rows of 10 columns; rows 1..6 (two pairs and an odd last row) of columns 2..8.
        let bytes: std::vec::Vec<u8> = (0..70).map(|i| (i * 37 % 256) as u8).collect();
        let weight = Tensor {
            dtype: crate::model::DType::I8,
            rows: 7,
            cols: 10,
            bytes: &bytes,
        };
        let (r0, r1, cols) = (1, 6, 2..8);
        let n = cols.len();
        let mut out = std::vec![0i16; (r1 - r0) * n];
        stage_pair_cols(&weight, r0, r1, cols.clone(), &mut out);
        let value = |r: usize, k: usize| i16::from(bytes[r * 10 + cols.start + k] as i8);
        for i in 0..4 {
            let (g, c) = (i / 2, i % 2);
            for k in 0..n {
                let at = 2 * g * n + 4 * (k / 2) + 2 * c + k % 2;
                assert_eq!(out[at], value(r0 + i, k), "row {} value {k}", r0 + i);
            }
        }
        for k in 0..n {
            assert_eq!(out[4 * n + k], value(r1 - 1, k), "odd last row, value {k}");
        }
    }

    #[test]
    fn narrowed_activations_widen_to_the_same_values() {
        // Every zero point, every stored value `q - z` for `q` in -128..=127, odd and even
        // lengths, widened whole and from an even offset.
        for zero in [-128i32, -37, -1, 0, 1, 64, 127] {
            for len in [0usize, 1, 2, 7, 256, 513] {
                let values: std::vec::Vec<i16> = (0..len)
                    .map(|i| ((i * 97 + 11) % 256) as i16 - 128 - zero as i16)
                    .collect();
                let mut buf = values.clone();
                let words = narrow_i8(&mut buf, zero);
                assert_eq!(words, len.div_ceil(2));
                // Little-endian byte order: element k holds values 2k (low) and 2k + 1.
                for (k, &w) in buf[..words].iter().enumerate() {
                    let q0 = i32::from(values[2 * k]) + zero;
                    assert_eq!(i32::from(w as i8), q0);
                    if let Some(&v1) = values.get(2 * k + 1) {
                        assert_eq!(i32::from((w >> 8) as i8), i32::from(v1) + zero);
                    }
                }
                let mut out = std::vec![i16::MIN; len];
                widen_i8(&buf[..words], 0, zero, &mut out);
                assert_eq!(out, values, "zero {zero} len {len}");
                if len >= 8 {
                    let mut part = std::vec![0i16; len - 4];
                    widen_i8(&buf[..words], 4, zero, &mut part);
                    assert_eq!(part, values[4..]);
                }
            }
        }
        // Past the stored words: left as they were.
        let mut out = [7i16; 3];
        widen_i8(&[0x7f80u16 as i16], 0, 0, &mut out);
        assert_eq!(out, [-128, 127, 7]);
    }

    #[test]
    fn requantize_rounds_half_up_once() {
        // m / 2^n = 0.5 exactly.
        assert_eq!(requantize(3, 1 << 30, 31), 2); // 1.5 -> 2
        assert_eq!(requantize(-3, 1 << 30, 31), -1); // -1.5 -> -1
        assert_eq!(requantize(i32::MAX, i32::MAX, 62), 1);
        assert_eq!(requantize(i32::MIN, i32::MAX, 1), -(1i64 << 61) + (1 << 30));
        // The 32-bit form for n >= 32 is the same value.
        let xs = [
            0,
            1,
            -1,
            3,
            -3,
            12345,
            -98765,
            i32::MAX,
            i32::MIN,
            1 << 30,
            -(1 << 30),
        ];
        let ms = [0, 1, 1 << 30, (1 << 30) + 12345, i32::MAX, 1_518_500_250];
        for &x in &xs {
            for &m in &ms {
                for n in 32..=62u32 {
                    assert_eq!(
                        i64::from(requantize_high(x, m, n)),
                        requantize(x, m, n),
                        "x {x} m {m} n {n}"
                    );
                }
                // Any shift (clamped as `requantize`'s): the same value wherever the 32-bit
                // steps give one, and one for every shift from 32 and every `|x| < 2^(n-1)`.
                for n in -2..=66i32 {
                    let got = requantize32(x, m, n);
                    let want = requantize(x, m, n.clamp(1, 62) as u32);
                    if let Some(v) = got {
                        assert_eq!(i64::from(v), want, "x {x} m {m} n {n}");
                    }
                    let fits = n >= 32 || (n >= 1 && i64::from(x).abs() < 1i64 << (n - 1));
                    assert!(!fits || got.is_some(), "x {x} m {m} n {n}: no 32-bit value");
                }
            }
        }
    }
}
