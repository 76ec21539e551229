//! The int8 path's output nonlinearities, read from 257-entry `u16` tables that the exporter
//! fills for each final layer's scale: entry `i` holds `round(65535 g(x_i))` at the table's
//! input `u = 256 i` (`0..=65536`), and a lookup interpolates linearly between the two
//! entries around `u` (8 fractional bits). Integer arithmetic only.
//!
//! The table input `u` is `v + 32768` for a signed 16-bit pre-activation `v` (occupancy,
//! sigmoid, tanh) and `max - v` for the softmax's exponentials (see [`softmax_q16`]).

use crate::model::Tensor;

/// Entries of every table.
pub const TABLE_LEN: usize = 257;

/// The table's value at input `u` (`0..=65535`), interpolated.
#[inline]
pub fn lookup(table: &Tensor<'_>, u: u16) -> u16 {
    let i = usize::from(u >> 8);
    let f = u32::from(u & 0xFF);
    let a = u32::from(table.u16_at(i));
    let b = u32::from(table.u16_at(i + 1));
    ((a * (256 - f) + b * f + 128) >> 8) as u16
}

/// The table's value for a signed pre-activation `v`.
#[inline]
pub fn lookup_signed(table: &Tensor<'_>, v: i16) -> u16 {
    lookup(table, (i32::from(v) + 32768) as u16)
}

/// A `u16` fraction (`65535` = 1) as an 8-bit occupancy (`255` = 1), rounded.
#[inline]
pub fn q16_to_u8(v: u16) -> u8 {
    ((u32::from(v) * 255 + 32767) / 65535) as u8
}

/// Softmax probabilities of signed 16-bit logits, as `u16` fractions (`65535` = 1): the
/// exponential of `v_k - max` is read from `exp_table` at `max - v_k`, and each probability
/// is `e_k * 65535 / sum e`. Writes `out[k]` for `k < min(logits.len(), out.len())`.
pub fn softmax_q16(exp_table: &Tensor<'_>, logits: &[i16], out: &mut [u16]) {
    let max = logits.iter().copied().max().unwrap_or(0);
    let mut sum = 0u32;
    for (o, &v) in out.iter_mut().zip(logits.iter()) {
        let d = (i32::from(max) - i32::from(v)).clamp(0, 65535) as u16;
        let e = lookup(exp_table, d);
        *o = e;
        sum = sum.saturating_add(u32::from(e));
    }
    let sum = sum.max(1);
    for o in out.iter_mut().take(logits.len()) {
        *o = ((u64::from(*o) * 65535 + u64::from(sum / 2)) / u64::from(sum)).min(65535) as u16;
    }
}
