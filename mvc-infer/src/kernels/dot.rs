//! The inner loops: dot products of activation runs with weight rows.
//!
//! - f32: activations `&[f32]`, weights read in place from the blob's little-endian bytes.
//!   Four lanes of partial sums, summed in a fixed order, so a row gives the same bits whether
//!   it is computed alone or in a block of four (and on every target: the f32 path is
//!   bit-identical between host and device).
//! - int8: activations and staged weights as `i16` (zero points already removed), summed in
//!   `i32`. On 32-bit Arm over pairs, `acc += a[2i] w[2i] + a[2i+1] w[2i+1]`, a
//!   single-accumulator loop that LLVM turns into `SMLAD` (two multiply-adds per instruction,
//!   Cortex-M4); elsewhere as a plain reduction (x86: `pmaddwd`). Integer sums are exact, so
//!   the loop shape changes no result. Patches always have an even length (channels are
//!   padded to even).

#[inline(always)]
fn w32(b: &[u8], i: usize) -> f32 {
    match b.get(4 * i..4 * i + 4) {
        Some(s) => f32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        None => 0.0,
    }
}

/// The eight partial sums of `a . w` over whole chunks of 8, folded to four lanes
/// (`lane l` + `lane l + 4`). Kept out of line and free of the final horizontal sum: seen
/// together with it (or side by side with other rows), LLVM's SLP vectorizer packs the
/// lanes with a shuffle per step; alone it emits plain 4-wide loads, multiplies and adds.
#[inline(never)]
fn lanes_f32(a: &[f32], w: &[u8]) -> [f32; 4] {
    let (mut p, mut q) = ([0.0f32; 4], [0.0f32; 4]);
    for (x, y) in a.chunks_exact(8).zip(w.chunks_exact(32)) {
        // In range: the chunks hold exactly 8 values and 32 bytes.
        for l in 0..4 {
            p[l] += x[l] * f32::from_le_bytes([y[4 * l], y[4 * l + 1], y[4 * l + 2], y[4 * l + 3]]);
            q[l] += x[l + 4]
                * f32::from_le_bytes([y[16 + 4 * l], y[17 + 4 * l], y[18 + 4 * l], y[19 + 4 * l]]);
        }
    }
    core::array::from_fn(|l| p[l] + q[l])
}

/// `sum_i a[i] * w[i]` with `w` as little-endian f32 bytes (`4 a.len()` of them; missing
/// weights read as 0): eight partial sums, added in a fixed order, then the tail.
#[inline]
pub fn dot_f32(a: &[f32], w: &[u8]) -> f32 {
    let n = a.len() / 8 * 8;
    let (head, tail) = a.split_at(n);
    let v = lanes_f32(head, w.get(..4 * n).unwrap_or(&[]));
    let mut s = (v[0] + v[1]) + (v[2] + v[3]);
    for (i, &x) in tail.iter().enumerate() {
        s += x * w32(w, n + i);
    }
    s
}

/// Four rows: `[dot_f32(a, w[0]), ..., dot_f32(a, w[3])]`. (Fusing the rows into one loop
/// lets LLVM's SLP vectorizer pack lanes across rows, with a transpose per step: slower.)
#[inline]
pub fn dot4_f32(a: &[f32], w: [&[u8]; 4]) -> [f32; 4] {
    w.map(|r| dot_f32(a, r))
}

/// `sum_i a[i] * w[i]` in `i32` (wrapping; the parser bounds reductions so that it never
/// wraps). Extra values of the longer slice are ignored.
///
/// On 32-bit Arm the loop is written over 16-bit pairs into one accumulator, the pattern
/// LLVM turns into `SMLAD` (two multiply-adds per instruction); elsewhere as a plain
/// reduction, which x86 vectorizes with `pmaddwd`. On Arm it is never inlined: inlined side
/// by side for several rows, the shared activation loads would defeat the SMLAD pattern.
#[cfg_attr(target_arch = "arm", inline(never))]
#[cfg_attr(not(target_arch = "arm"), inline)]
pub fn dot_i16(a: &[i16], w: &[i16]) -> i32 {
    let mut acc = 0i32;
    #[cfg(target_arch = "arm")]
    {
        // One accumulator over pairs: LLVM unrolls it by four, one SMLAD per two products
        // (more accumulators spill registers on Cortex-M4).
        for (x, y) in a.chunks_exact(2).zip(w.chunks_exact(2)) {
            let p = i32::from(x[0]) * i32::from(y[0]) + i32::from(x[1]) * i32::from(y[1]);
            acc = acc.wrapping_add(p);
        }
        if a.len() % 2 == 1 && w.len() >= a.len() {
            if let (Some(&x), Some(&y)) = (a.last(), w.get(a.len() - 1)) {
                acc = acc.wrapping_add(i32::from(x) * i32::from(y));
            }
        }
    }
    #[cfg(not(target_arch = "arm"))]
    {
        for (&x, &y) in a.iter().zip(w.iter()) {
            acc = acc.wrapping_add(i32::from(x) * i32::from(y));
        }
    }
    acc
}

/// Four rows: `[dot_i16(a, w[0]), ..., dot_i16(a, w[3])]`. (Blocking the rows to share the
/// activation loads defeats both LLVM patterns above, so each row is its own loop.)
#[inline]
pub fn dot4_i16(a: &[i16], w: [&[i16]; 4]) -> [i32; 4] {
    w.map(|r| dot_i16(a, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_equals_single() {
        for n in [0usize, 1, 2, 3, 4, 5, 15, 16, 17, 64, 130] {
            let a: std::vec::Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
            let rows: std::vec::Vec<std::vec::Vec<u8>> = (0..4)
                .map(|k| {
                    (0..n)
                        .flat_map(|i| ((i * 7 + k) as f32 * 0.11).cos().to_le_bytes())
                        .collect()
                })
                .collect();
            let w = [&rows[0][..], &rows[1][..], &rows[2][..], &rows[3][..]];
            let single = w.map(|r| dot_f32(&a, r));
            assert_eq!(dot4_f32(&a, w), single, "n {n}");
            let naive: f64 = (0..n)
                .map(|i| f64::from(a[i]) * f64::from(((i * 7) as f32 * 0.11).cos()))
                .sum();
            assert!((f64::from(single[0]) - naive).abs() < 1e-4);

            let ai: std::vec::Vec<i16> = (0..n & !1).map(|i| (i as i16 * 37) % 255 - 127).collect();
            let wi: std::vec::Vec<std::vec::Vec<i16>> = (0..4)
                .map(|k| {
                    (0..n & !1)
                        .map(|i| ((i * 13 + k) as i16 % 255) - 127)
                        .collect()
                })
                .collect();
            let wr = [&wi[0][..], &wi[1][..], &wi[2][..], &wi[3][..]];
            let exact: std::vec::Vec<i32> = wr
                .iter()
                .map(|r| {
                    ai.iter()
                        .zip(r.iter())
                        .map(|(&x, &y)| i32::from(x) * i32::from(y))
                        .sum()
                })
                .collect();
            assert_eq!(dot4_i16(&ai, wr).to_vec(), exact);
            assert_eq!(dot_i16(&ai, wr[2]), exact[2]);
        }
    }
}
