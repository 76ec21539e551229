//! The inner loops: dot products of activation runs with weight rows.
//!
//! - f32: activations `&[f32]`, weights read in place from the blob's little-endian bytes.
//!   Four lanes of partial sums, summed in a fixed order, so a row gives the same bits whether
//!   it is computed alone or in a block of four (and on every target: the f32 path is
//!   bit-identical between host and device).
//! - int8: activations and staged weights as `i16` (zero points already removed), summed in
//!   `i32` over pairs: `acc += a[2i] w[2i] + a[2i+1] w[2i+1]`. On Cortex-M4 LLVM turns that
//!   single-accumulator loop into `SMLAD` (two multiply-adds per instruction); on x86 into
//!   `pmaddwd`, where blocks of four rows share each activation load. Integer sums are exact,
//!   so the blocking changes no result. Runs always have an even length (channels are padded
//!   to even).

/// Partial-sum lanes of the f32 dot product.
const LANES: usize = 4;

#[inline(always)]
fn w32(b: &[u8], i: usize) -> f32 {
    match b.get(4 * i..4 * i + 4) {
        Some(s) => f32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        None => 0.0,
    }
}

#[inline(always)]
fn lanes_sum(acc: [f32; LANES]) -> f32 {
    (acc[0] + acc[2]) + (acc[1] + acc[3])
}

/// `sum_i a[i] * w[i]` with `w` as little-endian f32 bytes (`4 a.len()` of them; missing
/// weights read as 0).
#[inline]
pub fn dot_f32(a: &[f32], w: &[u8]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let n = a.len() / LANES * LANES;
    let (head, tail) = a.split_at(n);
    let wh = w.get(..4 * n).unwrap_or(&[]);
    for (x, y) in head.chunks_exact(LANES).zip(wh.chunks_exact(4 * LANES)) {
        for l in 0..LANES {
            acc[l] += x[l] * w32(y, l);
        }
    }
    let mut s = lanes_sum(acc);
    for (i, &x) in tail.iter().enumerate() {
        s += x * w32(w, n + i);
    }
    s
}

/// Four rows at once: `[dot_f32(a, w[0]), ..., dot_f32(a, w[3])]`, bit for bit.
#[inline]
pub fn dot4_f32(a: &[f32], w: [&[u8]; 4]) -> [f32; 4] {
    let n = a.len() / LANES * LANES;
    let (head, tail) = a.split_at(n);
    let full = w.iter().all(|r| r.len() >= 4 * a.len());
    if !full {
        return w.map(|r| dot_f32(a, r));
    }
    let mut acc = [[0.0f32; LANES]; 4];
    let rows = w.map(|r| r.get(..4 * n).unwrap_or(&[]));
    let it = head
        .chunks_exact(LANES)
        .zip(rows[0].chunks_exact(4 * LANES))
        .zip(rows[1].chunks_exact(4 * LANES))
        .zip(rows[2].chunks_exact(4 * LANES))
        .zip(rows[3].chunks_exact(4 * LANES));
    for ((((x, y0), y1), y2), y3) in it {
        for l in 0..LANES {
            acc[0][l] += x[l] * w32(y0, l);
            acc[1][l] += x[l] * w32(y1, l);
            acc[2][l] += x[l] * w32(y2, l);
            acc[3][l] += x[l] * w32(y3, l);
        }
    }
    let mut s = acc.map(lanes_sum);
    for (i, &x) in tail.iter().enumerate() {
        for (sk, r) in s.iter_mut().zip(w.iter()) {
            *sk += x * w32(r, n + i);
        }
    }
    s
}

/// `sum_i a[i] * w[i]` over 16-bit pairs, in `i32` (wrapping; the parser bounds reductions
/// so that it never wraps). Extra values of the longer slice are ignored.
#[inline]
pub fn dot_i16(a: &[i16], w: &[i16]) -> i32 {
    let mut acc = 0i32;
    for (x, y) in a.chunks_exact(2).zip(w.chunks_exact(2)) {
        let p = i32::from(x[0]) * i32::from(y[0]) + i32::from(x[1]) * i32::from(y[1]);
        acc = acc.wrapping_add(p);
    }
    acc
}

/// Four rows at once: `[dot_i16(a, w[0]), ..., dot_i16(a, w[3])]` (exactly).
#[inline]
pub fn dot4_i16(a: &[i16], w: [&[i16]; 4]) -> [i32; 4] {
    #[cfg(target_arch = "arm")]
    {
        // One accumulator per loop keeps LLVM's SMLAD pattern (it needs single-use loads).
        w.map(|r| dot_i16(a, r))
    }
    #[cfg(not(target_arch = "arm"))]
    {
        let n = w.iter().fold(a.len(), |n, r| n.min(r.len()));
        let (a, w) = (
            a.get(..n).unwrap_or(&[]),
            w.map(|r| r.get(..n).unwrap_or(&[])),
        );
        let mut acc = [0i32; 4];
        for i in 0..n {
            let x = i32::from(a[i]);
            for (k, r) in w.iter().enumerate() {
                acc[k] = acc[k].wrapping_add(x * i32::from(r[i]));
            }
        }
        acc
    }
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
