//! The Cortex-M int8 kernels for cores with the DSP extension (`cfg(mvc_dsp)`: the
//! `thumbv7em-*` targets, Cortex-M4/M7; `build.rs`): `SMLAD`, two 16-bit multiply-adds into
//! one 32-bit accumulator per instruction, over register tiles of output positions and
//! weight rows.
//!
//! Activations are stored as `i16` (`q - z`) and the staged weight rows as `i16` too
//! ([`super::int8::stage`]), so one 32-bit load is one pair of either, ready for `SMLAD`
//! with no unpacking. [`tile`] computes `P` output positions times `C` weight rows over a
//! position's [`Run`]s: for each pair of a run it loads the pair of each of the `C` rows once
//! and the pair of each of the `P` positions once, and issues `P x C` `SMLAD`s, so in the
//! 2x2 tile (the one the layer walk uses for two or more rows) each loaded weight word
//! serves two positions and each loaded input word two output channels: four loads and
//! four `SMLAD`s per eight multiply-adds, the register blocking of CMSIS-NN's int8 matrix
//! kernels with the operands already widened in RAM. Rows are taken two at a time and
//! positions two at a time (four at a time, 4x1, for a layer's odd last row, such as the
//! one-channel occupancy convolution). Each run's pair loop is unrolled by two.
//!
//! Sums are exact and wrapping in `i32` (`SMLAD`'s accumulation is modular; it only sets the
//! sticky Q flag on overflow, which nothing reads), so every result equals the portable
//! [`super::dot::block_i16_portable`]'s bit for bit whatever the tile shape
//! (`tests::tiles_equal_portable` on the host checks the same loop with a portable `smlad`).
//!
//! Why `unsafe`: stable Rust has no `SMLAD` intrinsic for these targets
//! (`core::arch::arm`'s DSP intrinsics are unstable) and LLVM forms it from scalar code only
//! for a single accumulator chain, not a register tile. The one `asm!` block below takes
//! and returns registers only (`pure, nomem, nostack`): no memory is read or written through
//! it, so it cannot break any Rust invariant.
#![cfg_attr(mvc_dsp, allow(unsafe_code))]

use super::Run;

/// `acc + x.lo * y.lo + x.hi * y.hi` (signed 16-bit halves, wrapping): one `SMLAD`.
#[cfg(mvc_dsp)]
#[inline(always)]
fn smlad(x: u32, y: u32, acc: i32) -> i32 {
    let out: i32;
    // SAFETY: register operands only; no memory access, no stack use.
    unsafe {
        core::arch::asm!(
            "smlad {o}, {x}, {y}, {a}",
            o = lateout(reg) out,
            x = in(reg) x,
            y = in(reg) y,
            a = in(reg) acc,
            options(pure, nomem, nostack),
        );
    }
    out
}

/// The portable meaning of `SMLAD` (the host test runs the tiles with it).
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn smlad(x: u32, y: u32, acc: i32) -> i32 {
    let lo = i32::from(x as u16 as i16) * i32::from(y as u16 as i16);
    let hi = i32::from((x >> 16) as u16 as i16) * i32::from((y >> 16) as u16 as i16);
    acc.wrapping_add(lo).wrapping_add(hi)
}

/// A pair of `i16` as one word, low half first (one `LDR`: the M4 loads unaligned words).
#[inline(always)]
fn word(p: &[i16; 2]) -> u32 {
    u32::from(p[0] as u16) | (u32::from(p[1] as u16) << 16)
}

/// `s[p][c] += sum_k smlad(a_p[k], w_c[k])` over whole word slices of one length (the 2x2
/// tile's inner loop: two output positions, two rows). Per pair of words: four `LDR`s and
/// four `SMLAD`s per eight multiply-adds, the loop counted once per two pairs.
#[cfg(mvc_dsp)]
#[inline(always)]
fn words22(a: [&[[i16; 2]]; 2], w: [&[[i16; 2]]; 2], s: &mut [[i32; 2]; 2]) {
    let n = a[0].len();
    if a[1].len() != n || w[0].len() != n || w[1].len() != n {
        return;
    }
    let [[mut s00, mut s01], [mut s10, mut s11]] = *s;
    let (mut p, mut q, mut u, mut v) = (a[0].as_ptr(), a[1].as_ptr(), w[0].as_ptr(), w[1].as_ptr());
    if n % 2 == 1 {
        // (The odd first pair; `n >= 1`.)
        if let (Some(x0), Some(x1), Some(y0), Some(y1)) =
            (a[0].first(), a[1].first(), w[0].first(), w[1].first())
        {
            let (x0, x1, y0, y1) = (word(x0), word(x1), word(y0), word(y1));
            s00 = smlad(x0, y0, s00);
            s10 = smlad(x1, y0, s10);
            s01 = smlad(x0, y1, s01);
            s11 = smlad(x1, y1, s11);
        }
        p = p.wrapping_add(1);
        q = q.wrapping_add(1);
        u = u.wrapping_add(1);
        v = v.wrapping_add(1);
    }
    let steps = n / 2;
    if steps > 0 {
        // SAFETY: each pointer is at pair `n % 2` of a slice of `n` pairs (4 bytes each) and
        // the loop reads `2 * steps = n - n % 2` words through it, so every read is inside
        // its slice; the Cortex-M4/M7 loads unaligned words with `LDR` (the pairs are only
        // 2-byte aligned). Nothing is written; the stack is not used.
        unsafe {
            core::arch::asm!(
                "2:",
                "ldr {x0}, [{p}], #4",
                "ldr {x1}, [{q}], #4",
                "ldr {y}, [{u}], #4",
                "smlad {s00}, {x0}, {y}, {s00}",
                "smlad {s10}, {x1}, {y}, {s10}",
                "ldr {y}, [{v}], #4",
                "smlad {s01}, {x0}, {y}, {s01}",
                "smlad {s11}, {x1}, {y}, {s11}",
                "ldr {x0}, [{p}], #4",
                "ldr {x1}, [{q}], #4",
                "ldr {y}, [{u}], #4",
                "smlad {s00}, {x0}, {y}, {s00}",
                "smlad {s10}, {x1}, {y}, {s10}",
                "ldr {y}, [{v}], #4",
                "smlad {s01}, {x0}, {y}, {s01}",
                "smlad {s11}, {x1}, {y}, {s11}",
                "subs {n}, {n}, #1",
                "bne 2b",
                p = inout(reg) p => _,
                q = inout(reg) q => _,
                u = inout(reg) u => _,
                v = inout(reg) v => _,
                n = inout(reg) steps => _,
                x0 = out(reg) _,
                x1 = out(reg) _,
                y = out(reg) _,
                s00 = inout(reg) s00,
                s01 = inout(reg) s01,
                s10 = inout(reg) s10,
                s11 = inout(reg) s11,
                options(nostack, readonly),
            );
        }
    }
    *s = [[s00, s01], [s10, s11]];
}

/// [`words22`] with the portable `smlad` (the host test's reference for the same loop).
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn words22(a: [&[[i16; 2]]; 2], w: [&[[i16; 2]]; 2], s: &mut [[i32; 2]; 2]) {
    if a[1].len() != a[0].len() || w[0].len() != a[0].len() || w[1].len() != a[0].len() {
        return;
    }
    for (((x0, x1), y0), y1) in a[0].iter().zip(a[1]).zip(w[0]).zip(w[1]) {
        let (x0, x1, y0, y1) = (word(x0), word(x1), word(y0), word(y1));
        s[0][0] = smlad(x0, y0, s[0][0]);
        s[1][0] = smlad(x1, y0, s[1][0]);
        s[0][1] = smlad(x0, y1, s[0][1]);
        s[1][1] = smlad(x1, y1, s[1][1]);
    }
}

/// `s[p] += sum_k smlad(a_p[k], w[k])` over whole word slices of one length (the 4x1 tile's
/// inner loop: four positions, one row). Per word: five `LDR`s and four `SMLAD`s per eight
/// multiply-adds.
#[cfg(mvc_dsp)]
#[inline(always)]
fn words41(a: [&[[i16; 2]]; 4], w: &[[i16; 2]], s: &mut [i32; 4]) {
    let n = w.len();
    if a.iter().any(|x| x.len() != n) || n == 0 {
        return;
    }
    let [mut s0, mut s1, mut s2, mut s3] = *s;
    // SAFETY: each pointer starts a slice of `n` pairs (4 bytes each), the loop runs `n >= 1`
    // times reading one word through each per step: every read is inside its slice
    // (unaligned `LDR`s, as in `words22`). Nothing is written; the stack is not used.
    unsafe {
        core::arch::asm!(
            "2:",
            "ldr {y}, [{u}], #4",
            "ldr {x}, [{p0}], #4",
            "smlad {s0}, {x}, {y}, {s0}",
            "ldr {x}, [{p1}], #4",
            "smlad {s1}, {x}, {y}, {s1}",
            "ldr {x}, [{p2}], #4",
            "smlad {s2}, {x}, {y}, {s2}",
            "ldr {x}, [{p3}], #4",
            "smlad {s3}, {x}, {y}, {s3}",
            "subs {n}, {n}, #1",
            "bne 2b",
            u = inout(reg) w.as_ptr() => _,
            p0 = inout(reg) a[0].as_ptr() => _,
            p1 = inout(reg) a[1].as_ptr() => _,
            p2 = inout(reg) a[2].as_ptr() => _,
            p3 = inout(reg) a[3].as_ptr() => _,
            n = inout(reg) n => _,
            x = out(reg) _,
            y = out(reg) _,
            s0 = inout(reg) s0,
            s1 = inout(reg) s1,
            s2 = inout(reg) s2,
            s3 = inout(reg) s3,
            options(nostack, readonly),
        );
    }
    *s = [s0, s1, s2, s3];
}

/// [`words41`] with the portable `smlad`.
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn words41(a: [&[[i16; 2]]; 4], w: &[[i16; 2]], s: &mut [i32; 4]) {
    if a.iter().any(|x| x.len() != w.len()) {
        return;
    }
    for (k, y) in w.iter().enumerate() {
        let y = word(y);
        for (sp, ap) in s.iter_mut().zip(a.iter()) {
            if let Some(x) = ap.get(k) {
                *sp = smlad(word(x), y, *sp);
            }
        }
    }
}

/// The pairs of a run (of even length: the tiles' fast paths) as words.
#[inline(always)]
fn pairs(x: &[i16]) -> &[[i16; 2]] {
    x.as_chunks::<2>().0
}

/// One run of one position and one row: `s + a . w` (the same length, odd or even).
#[inline(always)]
fn run11(a: &[i16], w: &[i16], s: i32) -> i32 {
    let (a2, ta) = a.as_chunks::<2>();
    let (w2, tw) = w.as_chunks::<2>();
    let mut s = s;
    for (x, y) in a2.iter().zip(w2) {
        s = smlad(word(x), word(y), s);
    }
    if let (Some(&x), Some(&y)) = (ta.first(), tw.first()) {
        s = s.wrapping_add(i32::from(x) * i32::from(y));
    }
    s
}

/// The inputs of run `r` for `P` positions `at + p * stride` along its plane, or `None` if
/// one does not fit (the run is skipped, as in [`super::dot::block_i16_portable`]).
#[inline(always)]
fn inputs<'a, const P: usize>(
    planes: &[&'a [i16]; 3],
    r: &Run,
    at: usize,
    stride: usize,
) -> Option<[&'a [i16]; P]> {
    let plane = *planes.get(r.plane)?;
    let mut a: [&[i16]; P] = [&[]; P];
    for (p, o) in a.iter_mut().enumerate() {
        let i = at + r.input + p * stride;
        *o = plane.get(i..i + r.len)?;
    }
    Some(a)
}

/// The weights of run `r` in a row (`None`: the row is too short, it gets nothing from
/// this run, as in the portable kernel).
#[inline(always)]
fn weights<'a>(row: &'a [i16], r: &Run) -> Option<&'a [i16]> {
    row.get(r.weight..r.weight + r.len)
}

/// The 2x2 tile: `out[p][c] = sum over runs of input(p) . row c` for the two positions at
/// `at` and `at + stride` (the runs shifted so) and two rows of staged `i16` weights,
/// exactly (wrapping `i32`). A run outside a plane is skipped; a run outside a row adds
/// nothing to that row (as in [`super::dot::block_i16_portable`]).
#[inline(always)]
pub fn tile22(
    planes: &[&[i16]; 3],
    runs: &[Run],
    at: usize,
    stride: usize,
    rows: [&[i16]; 2],
) -> [[i32; 2]; 2] {
    let mut s = [[0i32; 2]; 2];
    for r in runs {
        let Some([a0, a1]) = inputs::<2>(planes, r, at, stride) else {
            continue;
        };
        match (weights(rows[0], r), weights(rows[1], r)) {
            (Some(w0), Some(w1)) if r.len % 2 == 0 => {
                words22([pairs(a0), pairs(a1)], [pairs(w0), pairs(w1)], &mut s);
            }
            // (An odd run, or a row too short: never in the networks' layers, whose runs
            // are whole padded channel groups.)
            (w0, w1) => {
                for (c, w) in [w0, w1].into_iter().enumerate() {
                    if let Some(w) = w {
                        s[0][c] = run11(a0, w, s[0][c]);
                        s[1][c] = run11(a1, w, s[1][c]);
                    }
                }
            }
        }
    }
    s
}

/// The 4x1 tile: [`tile22`] for four positions `stride` apart and one row.
#[inline(always)]
pub fn tile41(
    planes: &[&[i16]; 3],
    runs: &[Run],
    at: usize,
    stride: usize,
    row: &[i16],
) -> [i32; 4] {
    let mut s = [0i32; 4];
    for r in runs {
        let (Some(a), Some(w)) = (inputs::<4>(planes, r, at, stride), weights(row, r)) else {
            continue;
        };
        if r.len % 2 == 0 {
            words41(a.map(pairs), pairs(w), &mut s);
        } else {
            for (sp, ap) in s.iter_mut().zip(a) {
                *sp = run11(ap, w, *sp);
            }
        }
    }
    s
}

/// One position and `C` rows ([`tile22`]'s rule): the edges of a row of positions and the
/// dense layers.
#[inline(always)]
pub fn tile1<const C: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    at: usize,
    rows: [&[i16]; C],
) -> [i32; C] {
    let mut s = [0i32; C];
    for r in runs {
        let Some([a]) = inputs::<1>(planes, r, at, 0) else {
            continue;
        };
        for (sc, row) in s.iter_mut().zip(rows.iter()) {
            if let Some(w) = weights(row, r) {
                *sc = run11(a, w, *sc);
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::dot::block_i16_portable;

    #[test]
    fn tiles_equal_portable() {
        for n in [0usize, 1, 2, 3, 4, 5, 7, 12, 16, 17, 24, 33] {
            let stride = 6;
            let q0: std::vec::Vec<i16> = (0..n + 40).map(|i| (i as i16 * 37) % 511 - 255).collect();
            let q1: std::vec::Vec<i16> = (0..n + 40).map(|i| (i as i16 * 11) % 511 - 255).collect();
            let wi: std::vec::Vec<std::vec::Vec<i16>> = (0..2)
                .map(|k| (0..n).map(|i| ((i * 13 + k) as i16 % 255) - 127).collect())
                .collect();
            let h = n / 2;
            let runs = [
                Run {
                    plane: 0,
                    input: 1,
                    weight: 0,
                    len: h,
                },
                Run {
                    plane: 1,
                    input: 3,
                    weight: h,
                    len: n - h,
                },
                // Outside the planes: skipped.
                Run {
                    plane: 2,
                    input: 0,
                    weight: 0,
                    len: 1,
                },
            ];
            let planes = [&q0[..], &q1[..], &[][..]];
            let w = [&wi[0][..], &wi[1][..]];
            let at = 2;
            let shifted = planes.map(|p| p.get(at..).unwrap_or(&[]));
            let want = block_i16_portable::<4, 2>(&shifted, &runs, stride, w);
            let t22 = tile22(&planes, &runs, at, stride, w);
            let t22b = tile22(&planes, &runs, at + 2 * stride, stride, w);
            let t41 = tile41(&planes, &runs, at, stride, w[1]);
            let t12 = tile1::<2>(&planes, &runs, at + 3 * stride, w);
            for p in 0..4 {
                let t = if p < 2 { t22[p] } else { t22b[p - 2] };
                assert_eq!(t, want[p], "n {n} p {p}");
                assert_eq!(t41[p], want[p][1], "n {n} p {p}");
            }
            assert_eq!(t12, want[3]);
            // A row shorter than the runs adds nothing to that row only.
            let short = [&wi[0][..], &wi[1][..h]];
            let want = block_i16_portable::<2, 2>(&shifted, &runs, stride, short);
            assert_eq!(tile22(&planes, &runs, at, stride, short), want);
        }
    }
}
