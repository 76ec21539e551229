//! The inner loops: register-blocked products of `P` output positions over a position's
//! [`Run`]s, read in place from the input planes (no gathered copy).
//!
//! Position `p` of a block reads every run at `run.input + p * stride` (the caller only forms
//! blocks of positions whose runs are the same up to that shift: interior positions of an
//! output row).
//!
//! - f32, [`panel_f32`] (every layer with more than one output channel): an outer product.
//!   The weights of one panel of `W` output channels are stored `[k][W]` (little-endian, read
//!   in place from the blob; [`crate::model::layout::f32_weight_index`]); for each reduction
//!   index `k` the kernel loads those `W` weights once and broadcasts input `k` of each of the
//!   `P` positions against them, accumulating `P x W` sums in registers. Each output is one
//!   sequential sum over its runs' values in reduction order (then the caller adds the
//!   bias), so it has the same bits whatever `P` and `W` are. On x86-64 builds with FMA
//!   (the default x86-64-v3) each step is a fused multiply-add (`kernels::x86`); elsewhere a
//!   multiply then an add (Rust never contracts them), so the last bits differ between the
//!   two kinds of target. [`panel_f32_any`] is the same for a narrow last
//!   panel of any width.
//! - f32, [`block_f32`] (one-row layers: the occupancy convolution; its weights are a row):
//!   dot products. Each (position, row) sums its runs' values in chunks of 8 into 8
//!   lanes (lane `l` gets value `8 i + l` of each run), a run's last `len % 8` values into one
//!   scalar in order, then `((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7)) + tail`. The
//!   block shape only interleaves independent sums, so an output has the same bits whatever
//!   `P` and `C` are and on every target.
//! - int8 ([`block_i16`]): activations and staged weights as `i16` (zero points removed),
//!   summed exactly in `i32`, so the loop shape changes no result. On x86-64 the loop is
//!   written with `pmaddwd` (`kernels::x86`: LLVM does not form it from safe scalar code),
//!   on wasm32 with SIMD128 with `i32x4.dot_i16x8_s` (`kernels::wasm`);
//!   on the Cortex-M cores with the DSP extension (`thumbv7em`, `cfg(mvc_dsp)`) the layer
//!   walk does not come here: `kernels::arm`'s `SMLAD` register tiles compute its blocks;
//!   on other 32-bit Arm (thumbv6m) each (position, row) is one out-of-line loop over 16-bit
//!   pairs; elsewhere (RISC-V) a plain pair loop.

use super::Run;

#[inline(always)]
fn f32_at(b: &[u8], i: usize) -> f32 {
    match b.get(4 * i..4 * i + 4) {
        Some(s) => f32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        None => 0.0,
    }
}

#[inline(always)]
fn lanes8(b: &[u8; 32]) -> [f32; 8] {
    core::array::from_fn(|l| {
        f32::from_le_bytes([b[4 * l], b[4 * l + 1], b[4 * l + 2], b[4 * l + 3]])
    })
}

/// The input values of run `r` for each of `P` positions `stride` apart (`None` if one does
/// not fit its plane).
#[inline(always)]
pub(super) fn inputs<'a, T, const P: usize>(
    planes: &[&'a [T]; 3],
    r: &Run,
    stride: usize,
) -> Option<[&'a [T]; P]> {
    let plane = *planes.get(r.plane)?;
    let mut out: [&[T]; P] = [&[]; P];
    for (p, o) in out.iter_mut().enumerate() {
        let at = r.input + p * stride;
        *o = plane.get(at..at + r.len)?;
    }
    Some(out)
}

/// `out[p][c] = sum over runs of input(p) . row c` for `P` positions `stride` apart and `C`
/// rows of little-endian f32 weights (see the module docs for the summation order). Runs
/// outside a plane or a row are skipped. Out of line: inlined into the layer loop, LLVM
/// assembled the weight lanes with shuffles and spilled the accumulators.
#[inline(never)]
pub fn block_f32<const P: usize, const C: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    rows: [&[u8]; C],
) -> [[f32; C]; P] {
    let mut s = [[[0.0f32; 8]; C]; P];
    let mut t = [[0.0f32; C]; P];
    for r in runs {
        let Some(a) = inputs::<f32, P>(planes, r, stride) else {
            continue;
        };
        let mut w: [&[u8]; C] = [&[]; C];
        if w.iter_mut().zip(rows.iter()).any(|(o, row)| {
            *o = row.get(4 * r.weight..4 * (r.weight + r.len)).unwrap_or(&[]);
            o.len() != 4 * r.len
        }) {
            continue;
        }
        let n = r.len / 8;
        let a8: [&[[f32; 8]]; P] = a.map(|x| x.as_chunks::<8>().0);
        let w8: [&[[u8; 32]]; C] = w.map(|x| x.as_chunks::<32>().0);
        if a8.iter().any(|x| x.len() != n) || w8.iter().any(|x| x.len() != n) {
            continue;
        }
        for i in 0..n {
            let wv: [[f32; 8]; C] = core::array::from_fn(|c| lanes8(&w8[c][i]));
            for p in 0..P {
                let x = a8[p][i];
                for c in 0..C {
                    for l in 0..8 {
                        s[p][c][l] += x[l] * wv[c][l];
                    }
                }
            }
        }
        for k in 8 * n..r.len {
            for p in 0..P {
                debug_assert!(k < a[p].len(), "f32 block: input as long as the run");
                let x = a[p].get(k).copied().unwrap_or(0.0);
                for c in 0..C {
                    t[p][c] += x * f32_at(w[c], k);
                }
            }
        }
    }
    core::array::from_fn(|p| {
        core::array::from_fn(|c| {
            let v = &s[p][c];
            (((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7]))) + t[p][c]
        })
    })
}

/// The weights of one reduction index `k` for the `W` channels of a panel.
#[inline(always)]
fn panel_lanes<const W: usize>(b: &[u8]) -> [f32; W] {
    core::array::from_fn(|j| match b.get(4 * j..4 * j + 4) {
        Some(s) => f32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        None => 0.0,
    })
}

/// The outer-product microkernel: `out[p][j] = sum over runs, over k in order of
/// input(p)[k] * panel[(run.weight + k) W + j]` for `P` positions `stride` apart and the `W`
/// output channels of one f32 weight panel (little-endian bytes, stored `[k][W]`, see
/// [`crate::model::layout::f32_weight_index`]). Each step broadcasts one input value of
/// each position against the panel's `W` weights of that `k`: the `P x W` sums stay in
/// registers, each loaded weight serves `P` positions and each loaded input `W` channels,
/// and no horizontal sum is needed. Every output is one sequential sum in reduction order,
/// so its bits do not depend on `P` or `W` (fused on x86-64 with FMA: see the module docs).
/// Runs outside a plane or the panel are skipped.
#[cfg_attr(mvc_fma, inline(always))]
#[cfg_attr(not(mvc_fma), inline(never))]
pub fn panel_f32<const P: usize, const W: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[u8],
) -> [[f32; W]; P] {
    #[cfg(mvc_fma)]
    if W == 8 || W == 16 {
        return super::x86::panel_f32_fma::<P, W>(planes, runs, stride, panel, W);
    }
    let mut s = [[0.0f32; W]; P];
    for r in runs {
        let Some(a) = inputs::<f32, P>(planes, r, stride) else {
            continue;
        };
        let Some(w) = panel.get(4 * W * r.weight..4 * W * (r.weight + r.len)) else {
            continue;
        };
        let (w4, _) = w.as_chunks::<4>();
        let (wk, _) = w4.as_chunks::<W>();
        let n = r.len;
        // (Always true; stated so that the loop below has no bounds checks.)
        if wk.len() != n || a.iter().any(|x| x.len() != n) {
            continue;
        }
        for k in 0..n {
            let wv: [f32; W] = wk[k].map(f32::from_le_bytes);
            for p in 0..P {
                let x = a[p][k];
                for j in 0..W {
                    s[p][j] += x * wv[j];
                }
            }
        }
    }
    s
}

/// [`panel_f32`] for a panel of any width `w <= 16` (the narrow last panel of a layer whose
/// channel count is not a multiple of 16): the same sums in the same order.
#[cfg_attr(mvc_fma, inline(always))]
#[cfg_attr(not(mvc_fma), inline(never))]
pub fn panel_f32_any<const P: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[u8],
    w: usize,
) -> [[f32; 16]; P] {
    #[cfg(mvc_fma)]
    {
        return super::x86::panel_f32_fma::<P, 16>(planes, runs, stride, panel, w.min(16));
    }
    #[allow(unreachable_code)]
    let mut s = [[0.0f32; 16]; P];
    let w = w.min(16);
    for r in runs {
        let Some(a) = inputs::<f32, P>(planes, r, stride) else {
            continue;
        };
        let Some(wb) = panel.get(4 * w * r.weight..4 * w * (r.weight + r.len)) else {
            continue;
        };
        for (k, wk) in wb.chunks_exact(4 * w.max(1)).enumerate() {
            let wv: [f32; 16] = panel_lanes::<16>(wk);
            for p in 0..P {
                debug_assert!(k < a[p].len(), "f32 narrow panel: input as long as the run");
                let x = a[p].get(k).copied().unwrap_or(0.0);
                for (acc, &wj) in s[p].iter_mut().zip(wv.iter()).take(w) {
                    *acc += x * wj;
                }
            }
        }
    }
    s
}

/// `sum_i a[i] * w[i]` in `i32` over the common length (wrapping; the parser bounds
/// reductions so that it never wraps).
///
/// On 32-bit Arm the loop is written over 16-bit pairs into one accumulator (the pattern
/// LLVM turns into `SMLAD` where the core has it, two multiply-adds per instruction; the
/// `thumbv7em` layer walk uses `kernels::arm` instead), and kept out of line:
/// inlined next to other rows, the shared loads defeat the pattern.
#[cfg_attr(target_arch = "arm", inline(never))]
#[cfg_attr(not(target_arch = "arm"), inline)]
pub fn dot_i16(a: &[i16], w: &[i16]) -> i32 {
    let mut acc = 0i32;
    for (x, y) in a.chunks_exact(2).zip(w.chunks_exact(2)) {
        let p = i32::from(x[0]) * i32::from(y[0]) + i32::from(x[1]) * i32::from(y[1]);
        acc = acc.wrapping_add(p);
    }
    let n = a.len().min(w.len());
    if n % 2 == 1
        && let (Some(&x), Some(&y)) = (a.get(n - 1), w.get(n - 1))
    {
        acc = acc.wrapping_add(i32::from(x) * i32::from(y));
    }
    acc
}

/// The portable int8 block: each (position, row) one [`dot_i16`] per run.
#[inline(always)]
pub fn block_i16_portable<const P: usize, const C: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    rows: [&[i16]; C],
) -> [[i32; C]; P] {
    let mut s = [[0i32; C]; P];
    for r in runs {
        let Some(a) = inputs::<i16, P>(planes, r, stride) else {
            continue;
        };
        for c in 0..C {
            let Some(w) = rows[c].get(r.weight..r.weight + r.len) else {
                continue;
            };
            for p in 0..P {
                s[p][c] = s[p][c].wrapping_add(dot_i16(a[p], w));
            }
        }
    }
    s
}

/// `out[p][c] = sum over runs of input(p) . row c`, exactly, in `i32` (wrapping), for `P`
/// positions `stride` apart and `C` rows of staged `i16` weights. Runs outside a plane or a
/// row are skipped.
#[inline(always)]
pub fn block_i16<const P: usize, const C: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    rows: [&[i16]; C],
) -> [[i32; C]; P] {
    #[cfg(target_arch = "x86_64")]
    {
        super::x86::block_i16::<P, C>(planes, runs, stride, rows)
    }
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    {
        super::wasm::block_i16::<P, C>(planes, runs, stride, rows)
    }
    #[cfg(not(any(
        target_arch = "x86_64",
        all(target_arch = "wasm32", target_feature = "simd128")
    )))]
    {
        block_i16_portable::<P, C>(planes, runs, stride, rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn runs_over(n: usize) -> [Run; 2] {
        // Two runs: the first `n / 2` values, then the rest, read at different offsets.
        let h = n / 2;
        [
            Run {
                plane: 0,
                input: 0,
                weight: 0,
                len: h,
            },
            Run {
                plane: 1,
                input: 3,
                weight: h,
                len: n - h,
            },
        ]
    }

    #[test]
    fn blocks_equal_single_positions_and_naive_sums() {
        for n in [0usize, 1, 2, 3, 4, 5, 12, 15, 16, 17, 24, 33, 64, 130] {
            let stride = 5;
            let p0: std::vec::Vec<f32> = (0..n + 20).map(|i| (i as f32 * 0.37).sin()).collect();
            let p1: std::vec::Vec<f32> = (0..n + 20).map(|i| (i as f32 * 0.21).cos()).collect();
            let rows: std::vec::Vec<std::vec::Vec<u8>> = (0..2)
                .map(|k| {
                    (0..n)
                        .flat_map(|i| ((i * 7 + k) as f32 * 0.11).cos().to_le_bytes())
                        .collect()
                })
                .collect();
            let runs = runs_over(n);
            let planes = [&p0[..], &p1[..], &[][..]];
            let w = [&rows[0][..], &rows[1][..]];
            let b = block_f32::<4, 2>(&planes, &runs, stride, w);
            for (p, bp) in b.iter().enumerate() {
                let shifted = runs.map(|r| Run {
                    input: r.input + p * stride,
                    ..r
                });
                let single = block_f32::<1, 1>(&planes, &shifted, 0, [w[1]]);
                assert_eq!(bp[1], single[0][0], "n {n} p {p}");
                let naive: f64 = shifted
                    .iter()
                    .flat_map(|r| {
                        let pl = planes[r.plane];
                        (0..r.len).map(move |k| (pl[r.input + k], r.weight + k))
                    })
                    .map(|(x, k)| f64::from(x) * f64::from(f32_at(w[1], k)))
                    .sum();
                assert!((f64::from(bp[1]) - naive).abs() < 1e-4, "n {n}");
            }

            let q0: std::vec::Vec<i16> = (0..n + 20).map(|i| (i as i16 * 37) % 255 - 127).collect();
            let q1: std::vec::Vec<i16> = (0..n + 20).map(|i| (i as i16 * 11) % 511 - 255).collect();
            let wi: std::vec::Vec<std::vec::Vec<i16>> = (0..3)
                .map(|k| (0..n).map(|i| ((i * 13 + k) as i16 % 255) - 127).collect())
                .collect();
            let planes = [&q0[..], &q1[..], &[][..]];
            let w = [&wi[0][..], &wi[1][..], &wi[2][..]];
            let b = block_i16::<4, 3>(&planes, &runs, stride, w);
            let portable = block_i16_portable::<4, 3>(&planes, &runs, stride, w);
            assert_eq!(b, portable);
            for p in 0..4 {
                for c in 0..3 {
                    let exact: i32 = runs
                        .iter()
                        .flat_map(|r| (0..r.len).map(move |k| (r, k)))
                        .map(|(r, k)| {
                            i32::from(planes[r.plane][r.input + p * stride + k])
                                * i32::from(w[c][r.weight + k])
                        })
                        .sum();
                    assert_eq!(b[p][c], exact, "n {n} p {p} c {c}");
                }
            }
        }
    }
}
