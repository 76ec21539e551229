//! The Cortex-M int8 kernels for cores with the DSP extension (`cfg(mvc_dsp)`: the
//! `thumbv7em-*` targets, Cortex-M4/M7; `build.rs`): `SMLAD`, two 16-bit multiply-adds into
//! one 32-bit accumulator per instruction, over register tiles of output positions and
//! weight rows. `Int8Layer::positions` (`super::int8`) takes this path on those targets.
//!
//! Activations are stored as `i16` (`q - z`) and the staged weight rows as `i16` too
//! ([`super::int8::stage`]), so one 32-bit load is one pair of either, ready for `SMLAD`
//! with no unpacking (CMSIS-NN's `arm_nn_mat_mult_kernel_s8_s16` widens its int8 weights
//! with `SXTB16` in the loop and copies the inputs into an im2col buffer; here both are
//! read in place). The tiles, over a position's [`Run`]s:
//! - 2x2 ([`tile22`], `Checked::tile22`): two output positions `stride` apart and two
//!   weight rows; per pair of words four `LDR`s and four `SMLAD`s (8 multiply-adds): each
//!   loaded weight word serves two positions and each loaded input word two output
//!   channels. Every layer with two or more rows takes it, rows two at a time.
//! - 4x1 ([`tile41`], `Checked::tile41`): four positions, one row (five loads and four
//!   `SMLAD`s per pair): a layer's odd last row, such as the one-channel occupancy
//!   convolution's.
//! - 1x2 ([`tile12`]) and 1x1 ([`tile11`]): the last position of an odd block, the dense
//!   layers.
//!
//! The inner loops are inline assembly, unrolled by two (an odd pair count enters the loop
//! at its second half); a block's runs are checked once (`Checked`: inside their planes for
//! the block's last position, weights inside the rows, even lengths), so a tile goes from
//! run to run with no further checks. Runs that fail a check (none in the networks' layers)
//! take [`tile22`] and [`tile41`], which check each run and compute position by row.
//!
//! Sums are exact and wrapping in `i32` (`SMLAD`'s accumulation is modular; it only sets the
//! sticky Q flag on overflow, which nothing reads), so every result equals the portable
//! [`super::dot::block_i16_portable`]'s bit for bit whatever the tile shape. Checked on the
//! device: `scripts/embed-check.sh` runs the M4 self-test in QEMU and compares every digest
//! with the host's; on the host, `tests::tiles_equal_portable` runs the same tile loops
//! with a portable `smlad` against the portable kernel.
//!
//! Why `unsafe`: stable Rust has no `SMLAD` intrinsic for these targets
//! (`core::arch::arm`'s DSP intrinsics are unstable), and LLVM forms it from scalar code only
//! for a single accumulator chain: for a register tile it spills the accumulators and checks
//! bounds inside the loop (about 2 instructions per MAC, measured). The `asm!` blocks read
//! memory only through pointers to values their callers have checked (each block's SAFETY
//! comment says how), write nothing and use no stack.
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

/// `s[p][c] += a_p . w_c` for the two positions of the 2x2 tile: `a` holds position 0's
/// run at its start and position 1's at `stride` (`a.len() == stride + len`), `w` the run's
/// weights in the two rows (`len` each), `len` even (the tile's inner loop). Per pair of
/// words: four `LDR`s and four `SMLAD`s per eight multiply-adds; the loop is unrolled by two
/// (an odd pair count enters at its second half) and costs two instructions per two pairs.
/// [`words22`]'s loop on pointers.
///
/// # Safety
/// `a[0]`, `a[1]`, `w[0]` and `w[1]` must each start `len` readable `i16` values, and `len`
/// must be even and not 0.
#[cfg(mvc_dsp)]
#[inline(always)]
unsafe fn words22_raw(a: [*const i16; 2], w: [*const i16; 2], len: usize, s: &mut [[i32; 2]; 2]) {
    let [[mut s00, mut s01], [mut s10, mut s11]] = *s;
    // SAFETY: the loop reads `len / 2` words through each pointer, advancing by one word
    // per read: every read is inside the `len` values the caller vouches for (unaligned
    // `LDR`s: the Cortex-M4/M7 loads unaligned words, and the values are only 2-byte
    // aligned). Nothing is written; the stack is not used.
    unsafe {
        core::arch::asm!(
            "subs {c}, {c}, #1",
            "lsrs {c}, {c}, #1",
            "bcc 3f",
            "2:",
            "ldr {x0}, [{p}], #4",
            "ldr {x1}, [{q}], #4",
            "ldr {y}, [{u}], #4",
            "smlad {s00}, {x0}, {y}, {s00}",
            "smlad {s10}, {x1}, {y}, {s10}",
            "ldr {y}, [{v}], #4",
            "smlad {s01}, {x0}, {y}, {s01}",
            "smlad {s11}, {x1}, {y}, {s11}",
            "3:",
            "ldr {x0}, [{p}], #4",
            "ldr {x1}, [{q}], #4",
            "ldr {y}, [{u}], #4",
            "smlad {s00}, {x0}, {y}, {s00}",
            "smlad {s10}, {x1}, {y}, {s10}",
            "ldr {y}, [{v}], #4",
            "smlad {s01}, {x0}, {y}, {s01}",
            "smlad {s11}, {x1}, {y}, {s11}",
            "subs {c}, {c}, #1",
            "bpl 2b",
            p = inout(reg) a[0] => _,
            q = inout(reg) a[1] => _,
            u = inout(reg) w[0] => _,
            v = inout(reg) w[1] => _,
            c = inout(reg) len / 2 => _,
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
    *s = [[s00, s01], [s10, s11]];
}

/// [`words22`] with the portable `smlad` (the host test's reference for the same loop).
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn words22(a: &[i16], stride: usize, w: [&[i16]; 2], s: &mut [[i32; 2]; 2]) {
    let len = w[0].len();
    if w[1].len() != len || a.len() != stride.wrapping_add(len) || !len.is_multiple_of(2) {
        return;
    }
    debug_assert!(
        len <= a.len() && stride <= a.len(),
        "both positions inside the span"
    );
    let (a0, a1) = (
        pairs(a.get(..len).unwrap_or(&[])),
        pairs(a.get(stride..).unwrap_or(&[])),
    );
    for (((x0, x1), y0), y1) in a0.iter().zip(a1).zip(pairs(w[0])).zip(pairs(w[1])) {
        let (x0, x1, y0, y1) = (word(x0), word(x1), word(y0), word(y1));
        s[0][0] = smlad(x0, y0, s[0][0]);
        s[1][0] = smlad(x1, y0, s[1][0]);
        s[0][1] = smlad(x0, y1, s[0][1]);
        s[1][1] = smlad(x1, y1, s[1][1]);
    }
}

/// `s[c] += sum_k smlad(a[k], w_c[k])` over whole word slices of one length (one position,
/// two rows: the last position of an odd block, the dense layers). Per two pairs of words:
/// six `LDR`s and four `SMLAD`s per eight multiply-adds.
#[cfg(mvc_dsp)]
#[inline(always)]
fn words12(a: &[[i16; 2]], w: [&[[i16; 2]]; 2], s: &mut [i32; 2]) {
    let n = a.len();
    if w[0].len() != n || w[1].len() != n {
        return;
    }
    let [mut s0, mut s1] = *s;
    let (mut p, mut u, mut v) = (a.as_ptr(), w[0].as_ptr(), w[1].as_ptr());
    if let (true, Some(x), Some(y0), Some(y1)) =
        (!n.is_multiple_of(2), a.first(), w[0].first(), w[1].first())
    {
        let x = word(x);
        s0 = smlad(x, word(y0), s0);
        s1 = smlad(x, word(y1), s1);
        p = p.wrapping_add(1);
        u = u.wrapping_add(1);
        v = v.wrapping_add(1);
    }
    let steps = n / 2;
    if steps > 0 {
        // SAFETY: as in `words22`: each pointer is at pair `n % 2` of a slice of `n` pairs
        // and the loop reads the `n - n % 2` words after it; unaligned `LDR`s; no writes,
        // no stack.
        unsafe {
            core::arch::asm!(
                "2:",
                "ldr {x}, [{p}], #4",
                "ldr {y}, [{u}], #4",
                "smlad {s0}, {x}, {y}, {s0}",
                "ldr {y}, [{v}], #4",
                "smlad {s1}, {x}, {y}, {s1}",
                "ldr {x}, [{p}], #4",
                "ldr {y}, [{u}], #4",
                "smlad {s0}, {x}, {y}, {s0}",
                "ldr {y}, [{v}], #4",
                "smlad {s1}, {x}, {y}, {s1}",
                "subs {n}, {n}, #1",
                "bne 2b",
                p = inout(reg) p => _,
                u = inout(reg) u => _,
                v = inout(reg) v => _,
                n = inout(reg) steps => _,
                x = out(reg) _,
                y = out(reg) _,
                s0 = inout(reg) s0,
                s1 = inout(reg) s1,
                options(nostack, readonly),
            );
        }
    }
    *s = [s0, s1];
}

/// [`words12`] with the portable `smlad`.
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn words12(a: &[[i16; 2]], w: [&[[i16; 2]]; 2], s: &mut [i32; 2]) {
    if w[0].len() != a.len() || w[1].len() != a.len() {
        return;
    }
    for ((x, y0), y1) in a.iter().zip(w[0]).zip(w[1]) {
        s[0] = smlad(word(x), word(y0), s[0]);
        s[1] = smlad(word(x), word(y1), s[1]);
    }
}

/// `s[p] += a_p . w` for the four positions of the 4x1 tile: `a` holds position `p`'s run
/// at `p * stride` (`a.len() == 3 stride + len`), `w` the run's weights (`len`, even). Per
/// two pairs of words: ten `LDR`s and eight `SMLAD`s per sixteen multiply-adds (the loop
/// unrolled by two as in [`words22`]).
/// [`words41`]'s loop on pointers.
///
/// # Safety
/// `a + k stride` for `k` in `0..4` and `w` must each start `len` readable `i16` values,
/// and `len` must be even and not 0.
#[cfg(mvc_dsp)]
#[inline(always)]
unsafe fn words41_raw(p: *const i16, stride: usize, w: *const i16, len: usize, s: &mut [i32; 4]) {
    let [mut s0, mut s1, mut s2, mut s3] = *s;
    // SAFETY: the loop reads `len / 2` words through each pointer, one word per read:
    // every read is inside the values the caller vouches for (unaligned `LDR`s, as in
    // `words22_raw`). Nothing is written; the stack is not used.
    unsafe {
        core::arch::asm!(
            "subs {c}, {c}, #1",
            "lsrs {c}, {c}, #1",
            "bcc 3f",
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
            "3:",
            "ldr {y}, [{u}], #4",
            "ldr {x}, [{p0}], #4",
            "smlad {s0}, {x}, {y}, {s0}",
            "ldr {x}, [{p1}], #4",
            "smlad {s1}, {x}, {y}, {s1}",
            "ldr {x}, [{p2}], #4",
            "smlad {s2}, {x}, {y}, {s2}",
            "ldr {x}, [{p3}], #4",
            "smlad {s3}, {x}, {y}, {s3}",
            "subs {c}, {c}, #1",
            "bpl 2b",
            u = inout(reg) w => _,
            p0 = inout(reg) p => _,
            p1 = inout(reg) p.wrapping_add(stride) => _,
            p2 = inout(reg) p.wrapping_add(2 * stride) => _,
            p3 = inout(reg) p.wrapping_add(3 * stride) => _,
            c = inout(reg) len / 2 => _,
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
fn words41(a: &[i16], stride: usize, w: &[i16], s: &mut [i32; 4]) {
    let len = w.len();
    if a.len() != 3 * stride + len || !len.is_multiple_of(2) {
        return;
    }
    for (k, sp) in s.iter_mut().enumerate() {
        debug_assert!(
            k * stride + len <= a.len(),
            "four positions inside the span"
        );
        let ap = a.get(k * stride..k * stride + len).unwrap_or(&[]);
        for (x, y) in pairs(ap).iter().zip(pairs(w)) {
            *sp = smlad(word(x), word(y), *sp);
        }
    }
}

/// `[x . w0, x . w1]` for two int8 weight rows read in place (no staged `i16` copy: a
/// dense layer's weights serve one position, so staging them cost more than the products),
/// `x` the `i16` inputs, all three of one length (`None` otherwise). Per four inputs: two
/// `LDR`s of `x` repacked by `PKHBT`/`PKHTB` into the pairs `(x0, x2)` and `(x1, x3)`, and
/// per row one `LDR` of four weights sign-extended by two `SXTB16`s into the same pairs
/// `(w0, w2)` and `(w1, w3)`, then two `SMLAD`s (CMSIS-NN's reordering, done on the
/// inputs): 15 instructions per 8 multiply-adds, the loop unrolled by two. Exact (wrapping `i32`), as every tile.
#[inline]
pub fn dot2_i8(x: &[i16], w: [&[u8]; 2]) -> Option<[i32; 2]> {
    let n = x.len();
    if w[0].len() != n || w[1].len() != n {
        return None;
    }
    let groups = n / 4;
    let mut s = [0i32; 2];
    if groups > 0 {
        s = quads2_i8(x, w, groups);
    }
    let mut k = 4 * groups;
    while let (Some(&xv), Some(&a), Some(&b)) = (x.get(k), w[0].get(k), w[1].get(k)) {
        s[0] = s[0].wrapping_add(i32::from(xv) * i32::from(a as i8));
        s[1] = s[1].wrapping_add(i32::from(xv) * i32::from(b as i8));
        k += 1;
    }
    Some(s)
}

/// One group of four inputs of [`quads2_i8`]: two `LDR`s of `x` repacked into `(x0, x2)` and
/// `(x1, x3)`, then per row one `LDR` of four weights, two `SXTB16`s and two `SMLAD`s.
#[cfg(mvc_dsp)]
macro_rules! quad2_i8 {
    () => {
        concat!(
            "ldr {a}, [{p}], #4\n",
            "ldr {b}, [{p}], #4\n",
            "pkhbt {e}, {a}, {b}, lsl #16\n",
            "pkhtb {b}, {b}, {a}, asr #16\n",
            "ldr {y}, [{u}], #4\n",
            "sxtb16 {a}, {y}\n",
            "sxtb16 {y}, {y}, ror #8\n",
            "smlad {s0}, {e}, {a}, {s0}\n",
            "smlad {s0}, {b}, {y}, {s0}\n",
            "ldr {y}, [{v}], #4\n",
            "sxtb16 {a}, {y}\n",
            "sxtb16 {y}, {y}, ror #8\n",
            "smlad {s1}, {e}, {a}, {s1}\n",
            "smlad {s1}, {b}, {y}, {s1}\n",
        )
    };
}

/// [`dot2_i8`]'s first `4 groups` values (`groups >= 1`, `4 groups <= x.len()`, and the
/// rows as long as `x`: checked by the caller).
#[cfg(mvc_dsp)]
#[inline(always)]
fn quads2_i8(x: &[i16], w: [&[u8]; 2], groups: usize) -> [i32; 2] {
    let (mut s0, mut s1) = (0i32, 0i32);
    // SAFETY: the loop reads `groups` times two words of `x` (8 bytes) and one word of each
    // row (4 bytes), advancing past what it read: `8 groups <= 2 x.len()` bytes and
    // `4 groups <= w[c].len()` bytes, which `dot2_i8` checked. Unaligned `LDR`s (the
    // Cortex-M4/M7 load unaligned words). Nothing is written; the stack is not used.
    unsafe {
        core::arch::asm!(
            // Unrolled by two: an odd count enters at the second half (as `words22_raw`).
            "subs {n}, {n}, #1",
            "lsrs {n}, {n}, #1",
            "bcc 3f",
            "2:",
            quad2_i8!(),
            "3:",
            quad2_i8!(),
            "subs {n}, {n}, #1",
            "bpl 2b",
            p = inout(reg) x.as_ptr() => _,
            u = inout(reg) w[0].as_ptr() => _,
            v = inout(reg) w[1].as_ptr() => _,
            n = inout(reg) groups => _,
            a = out(reg) _,
            b = out(reg) _,
            e = out(reg) _,
            y = out(reg) _,
            s0 = inout(reg) s0,
            s1 = inout(reg) s1,
            options(nostack, readonly),
        );
    }
    [s0, s1]
}

/// [`quads2_i8`]'s steps in portable form (the host test's check of the lane pairing).
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn quads2_i8(x: &[i16], w: [&[u8]; 2], groups: usize) -> [i32; 2] {
    let pkhbt = |a: u32, b: u32| (a & 0xFFFF) | (b << 16);
    let pkhtb = |b: u32, a: u32| (b & 0xFFFF_0000) | (a >> 16);
    let sxtb16 =
        |y: u32| u32::from(y as u8 as i8 as u16) | (u32::from((y >> 16) as u8 as i8 as u16) << 16);
    let mut s = [0i32; 2];
    for g in 0..groups {
        let (Some(xq), Some(w0), Some(w1)) = (
            x.get(4 * g..4 * g + 4),
            w[0].get(4 * g..4 * g + 4),
            w[1].get(4 * g..4 * g + 4),
        ) else {
            break;
        };
        let a = word(&[xq[0], xq[1]]);
        let b = word(&[xq[2], xq[3]]);
        let (e, b) = (pkhbt(a, b), pkhtb(b, a));
        for (sc, wq) in s.iter_mut().zip([w0, w1]) {
            let y = u32::from_le_bytes([wq[0], wq[1], wq[2], wq[3]]);
            *sc = smlad(e, sxtb16(y), *sc);
            *sc = smlad(b, sxtb16(y.rotate_right(8)), *sc);
        }
    }
    s
}

/// The reduction of the first layer's kernel ([`C4_RUN`] values per kernel row, three rows):
/// a 3x3 convolution of a 4-channel (RGB + padding) input.
pub const C4_REDUCTION: usize = 36;

/// One kernel row of the first layer: 3 pixels x 4 channels.
pub const C4_RUN: usize = 12;

/// One word (two input channels) of [`c4_run8`]: one `LDR` of the input, then per row one
/// `LDR` of its weight pair ([`C4_REDUCTION`] values apart: 72 bytes, less the 4 the first
/// load advanced) and one `SMLAD`.
#[cfg(mvc_dsp)]
macro_rules! c4_word {
    () => {
        concat!(
            "ldr {x}, [{p}], #4\n",
            "ldr {w}, [{q}], #4\n",
            "smlad {s0}, {x}, {w}, {s0}\n",
            "ldr {w}, [{q}, #68]\n",
            "smlad {s1}, {x}, {w}, {s1}\n",
            "ldr {w}, [{q}, #140]\n",
            "smlad {s2}, {x}, {w}, {s2}\n",
            "ldr {w}, [{q}, #212]\n",
            "smlad {s3}, {x}, {w}, {s3}\n",
            "ldr {w}, [{q}, #284]\n",
            "smlad {s4}, {x}, {w}, {s4}\n",
            "ldr {w}, [{q}, #356]\n",
            "smlad {s5}, {x}, {w}, {s5}\n",
            "ldr {w}, [{q}, #428]\n",
            "smlad {s6}, {x}, {w}, {s6}\n",
            "ldr {w}, [{q}, #500]\n",
            "smlad {s7}, {x}, {w}, {s7}\n",
        )
    };
}

/// `s[c] += a . w_c` for one position and all 8 rows of the first layer (8 output channels
/// from a 4-channel input): `a` one kernel row's [`C4_RUN`] inputs, `w` the staged weights
/// of row 0 at this kernel row's offset, the other rows [`C4_REDUCTION`] values apart. Per
/// word of input: one `LDR` of it and eight `LDR`s and `SMLAD`s, written out for the run's
/// 6 words (no loop, no run bookkeeping: the layer's 27-value reductions are too short for
/// the tiles' per-run cost). `None` unless `a` holds a run and `w` the 8 rows from it.
#[inline(always)]
pub fn c4_run8(a: &[i16], w: &[i16], s: &mut [i32; 8]) -> Option<()> {
    let a = a.get(..C4_RUN)?;
    let w = w.get(..7 * C4_REDUCTION + C4_RUN)?;
    c4_run8_checked(a, w, s);
    Some(())
}

#[cfg(mvc_dsp)]
#[inline(always)]
fn c4_run8_checked(a: &[i16], w: &[i16], s: &mut [i32; 8]) {
    let [
        mut s0,
        mut s1,
        mut s2,
        mut s3,
        mut s4,
        mut s5,
        mut s6,
        mut s7,
    ] = *s;
    // SAFETY: reads the 12 values of `a` (6 words, advancing `p`) and for each of the 8 rows
    // the 12 values from `w + 36 r` (the `q` loads: `q` advances by one word per input word,
    // the other rows at `72 r - 4` bytes past it): `w` holds `7 * 36 + 12` values and `a`
    // 12, as `c4_run8` checked. Unaligned `LDR`s (the Cortex-M4/M7 load unaligned words).
    // Nothing is written; the stack is not used.
    unsafe {
        core::arch::asm!(
            c4_word!(),
            c4_word!(),
            c4_word!(),
            c4_word!(),
            c4_word!(),
            c4_word!(),
            p = inout(reg) a.as_ptr() => _,
            q = inout(reg) w.as_ptr() => _,
            x = out(reg) _,
            w = out(reg) _,
            s0 = inout(reg) s0,
            s1 = inout(reg) s1,
            s2 = inout(reg) s2,
            s3 = inout(reg) s3,
            s4 = inout(reg) s4,
            s5 = inout(reg) s5,
            s6 = inout(reg) s6,
            s7 = inout(reg) s7,
            options(nostack, readonly),
        );
    }
    *s = [s0, s1, s2, s3, s4, s5, s6, s7];
}

/// [`c4_run8_checked`] with the portable `smlad` (the host test's check of its offsets).
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn c4_run8_checked(a: &[i16], w: &[i16], s: &mut [i32; 8]) {
    for (r, sr) in s.iter_mut().enumerate() {
        let row = w
            .get(r * C4_REDUCTION..r * C4_REDUCTION + C4_RUN)
            .unwrap_or(&[]);
        for (x, y) in pairs(a).iter().zip(pairs(row)) {
            *sr = smlad(word(x), word(y), *sr);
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
        // Both positions' inputs in one span: position 1's fitting implies position 0's.
        let i = at + r.input;
        let Some(a) = planes
            .get(r.plane)
            .and_then(|p| p.get(i..i + stride + r.len))
        else {
            continue;
        };
        match (weights(rows[0], r), weights(rows[1], r)) {
            #[cfg(not(mvc_dsp))]
            (Some(w0), Some(w1)) if r.len.is_multiple_of(2) => words22(a, stride, [w0, w1], &mut s),
            // (An odd run, or a row too short: never in the networks' layers, whose runs
            // are whole padded channel groups.)
            (w0, w1) => {
                debug_assert!(
                    r.len <= a.len() && stride <= a.len(),
                    "both positions in the span"
                );
                let a0 = a.get(..r.len).unwrap_or(&[]);
                let a1 = a.get(stride..).unwrap_or(&[]);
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
        // The four positions' inputs in one span (the last fitting implies the others).
        let i = at + r.input;
        let span = planes
            .get(r.plane)
            .and_then(|p| p.get(i..i + 3 * stride + r.len));
        let (Some(a), Some(w)) = (span, weights(row, r)) else {
            continue;
        };
        #[cfg(not(mvc_dsp))]
        if r.len.is_multiple_of(2) {
            words41(a, stride, w, &mut s);
            continue;
        }
        for (k, sp) in s.iter_mut().enumerate() {
            debug_assert!(
                k * stride + r.len <= a.len(),
                "four positions inside the span"
            );
            let ap = a.get(k * stride..k * stride + r.len).unwrap_or(&[]);
            *sp = run11(ap, w, *sp);
        }
    }
    s
}

/// One position and two rows ([`tile22`]'s rule): the last position of an odd block and
/// the dense layers.
#[inline(always)]
pub fn tile12(planes: &[&[i16]; 3], runs: &[Run], at: usize, rows: [&[i16]; 2]) -> [i32; 2] {
    let mut s = [0i32; 2];
    for r in runs {
        let Some([a]) = inputs::<1>(planes, r, at, 0) else {
            continue;
        };
        match (weights(rows[0], r), weights(rows[1], r)) {
            (Some(w0), Some(w1)) if r.len.is_multiple_of(2) => {
                words12(pairs(a), [pairs(w0), pairs(w1)], &mut s);
            }
            (w0, w1) => {
                for (sc, w) in s.iter_mut().zip([w0, w1]) {
                    if let Some(w) = w {
                        *sc = run11(a, w, *sc);
                    }
                }
            }
        }
    }
    s
}

/// One position and one row ([`tile22`]'s rule).
#[inline(always)]
pub fn tile11(planes: &[&[i16]; 3], runs: &[Run], at: usize, row: &[i16]) -> i32 {
    let mut s = 0;
    for r in runs {
        if let (Some([a]), Some(w)) = (inputs::<1>(planes, r, at, 0), weights(row, r)) {
            s = run11(a, w, s);
        }
    }
    s
}

/// The runs of a block of `n` positions `stride` apart, checked once (every run even and not
/// empty, inside its plane for the last position, its weights inside rows of `red` values),
/// so that the block's tiles ([`Checked::tile22`], [`Checked::tile41`]) need no per-run
/// checks. Where a check fails (never in the networks' layers) the layer walk uses the
/// checked tiles [`tile22`] and [`tile41`] (position by row there).
#[cfg(mvc_dsp)]
pub struct Checked<'a> {
    planes: &'a [&'a [i16]; 3],
    runs: &'a [Run],
    n: usize,
    stride: usize,
    red: usize,
    /// Whether every run passed.
    pub ok: bool,
}

#[cfg(mvc_dsp)]
impl<'a> Checked<'a> {
    /// Checks `runs` for `n` positions.
    #[inline(always)]
    pub fn new(
        planes: &'a [&'a [i16]; 3],
        runs: &'a [Run],
        stride: usize,
        n: usize,
        red: usize,
    ) -> Checked<'a> {
        let fits = |r: &Run| {
            let last = n.checked_sub(1)?.checked_mul(stride)?;
            let end = r.input.checked_add(last)?.checked_add(r.len)?;
            let plane = planes.get(r.plane)?;
            let wend = r.weight.checked_add(r.len)?;
            (end <= plane.len() && wend <= red && r.len.is_multiple_of(2) && r.len > 0)
                .then_some(())
        };
        let ok = runs.iter().all(|r| fits(r).is_some());
        Checked {
            planes,
            runs,
            n,
            stride,
            red,
            ok,
        }
    }

    /// [`tile22`] for positions `p` and `p + 1` of the block (`None` unless the runs passed,
    /// `p + 1 < n` and both rows have at least `red` values).
    #[inline(always)]
    pub fn tile22(&self, p: usize, rows: [&[i16]; 2]) -> Option<[[i32; 2]; 2]> {
        if !self.ok || p + 1 >= self.n || rows.iter().any(|r| r.len() < self.red) {
            return None;
        }
        let mut s = [[0i32; 2]; 2];
        let at = p * self.stride;
        for r in self.runs {
            let Some(plane) = self.planes.get(r.plane) else {
                debug_assert!(false, "a checked run's plane exists");
                continue;
            };
            let a0 = plane.as_ptr().wrapping_add(r.input + at);
            // SAFETY: `new` checked `input + (n - 1) stride + len <= plane.len()` for this
            // run, and `p + 1 <= n - 1`, so both positions' `len` values are in the plane;
            // `weight + len <= red <= rows[c].len()`; `len` is even and not 0.
            unsafe {
                words22_raw(
                    [a0, a0.wrapping_add(self.stride)],
                    rows.map(|w| w.as_ptr().wrapping_add(r.weight)),
                    r.len,
                    &mut s,
                );
            }
        }
        Some(s)
    }

    /// [`tile41`] for positions `p..p + 4` of the block (`None` unless the runs passed,
    /// `p + 3 < n` and the row has at least `red` values).
    #[inline(always)]
    pub fn tile41(&self, p: usize, row: &[i16]) -> Option<[i32; 4]> {
        if !self.ok || p + 3 >= self.n || row.len() < self.red {
            return None;
        }
        let mut s = [0i32; 4];
        let at = p * self.stride;
        for r in self.runs {
            let Some(plane) = self.planes.get(r.plane) else {
                debug_assert!(false, "a checked run's plane exists");
                continue;
            };
            let a0 = plane.as_ptr().wrapping_add(r.input + at);
            let w = row.as_ptr().wrapping_add(r.weight);
            // SAFETY: as in `tile22`, with `p + 3 <= n - 1`.
            unsafe { words41_raw(a0, self.stride, w, r.len, &mut s) };
        }
        Some(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::dot::block_i16_portable;

    #[test]
    fn int8_rows_in_place_equal_the_plain_dot() {
        for n in [0usize, 1, 3, 4, 5, 8, 100, 103, 512] {
            let x: std::vec::Vec<i16> = (0..n).map(|i| ((i * 37) % 511) as i16 - 255).collect();
            let w: std::vec::Vec<std::vec::Vec<u8>> = (0..2)
                .map(|k| (0..n).map(|i| ((i * 13 + 7 * k) % 256) as u8).collect())
                .collect();
            let want: std::vec::Vec<i32> = w
                .iter()
                .map(|r| {
                    x.iter()
                        .zip(r)
                        .map(|(&a, &b)| i32::from(a) * i32::from(b as i8))
                        .sum()
                })
                .collect();
            assert_eq!(
                dot2_i8(&x, [&w[0], &w[1]]),
                Some([want[0], want[1]]),
                "n {n}"
            );
        }
        assert_eq!(dot2_i8(&[1, 2], [&[1, 2], &[1]]), None);
    }

    #[test]
    fn first_layer_rows_equal_the_plain_dot() {
        let a: std::vec::Vec<i16> = (0..C4_RUN).map(|i| (i as i16 * 41) % 255 - 120).collect();
        let w: std::vec::Vec<i16> = (0..8 * C4_REDUCTION)
            .map(|i| (i as i16 * 29) % 255 - 127)
            .collect();
        for run in 0..3 {
            let at = run * C4_RUN;
            let mut s = [5i32; 8];
            c4_run8(&a, &w[at..], &mut s).unwrap();
            for (r, &v) in s.iter().enumerate() {
                let row = &w[r * C4_REDUCTION + at..r * C4_REDUCTION + at + C4_RUN];
                let want: i32 = 5 + a
                    .iter()
                    .zip(row)
                    .map(|(&x, &y)| i32::from(x) * i32::from(y))
                    .sum::<i32>();
                assert_eq!(v, want, "run {run} row {r}");
            }
        }
        let mut s = [0; 8];
        assert_eq!(c4_run8(&a[..11], &w, &mut s), None);
        assert_eq!(c4_run8(&a, &w[..7 * C4_REDUCTION + 11], &mut s), None);
    }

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
            let t12 = tile12(&planes, &runs, at + 3 * stride, w);
            let t11 = tile11(&planes, &runs, at + 3 * stride, w[1]);
            for p in 0..4 {
                let t = if p < 2 { t22[p] } else { t22b[p - 2] };
                assert_eq!(t, want[p], "n {n} p {p}");
                assert_eq!(t41[p], want[p][1], "n {n} p {p}");
            }
            assert_eq!(t12, want[3]);
            assert_eq!(t11, want[3][1]);
            // A row shorter than the runs adds nothing to that row only.
            let short = [&wi[0][..], &wi[1][..h]];
            let want = block_i16_portable::<2, 2>(&shifted, &runs, stride, short);
            assert_eq!(tile22(&planes, &runs, at, stride, short), want);
        }
    }
}
