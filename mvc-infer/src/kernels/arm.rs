//! The Cortex-M int8 kernels for cores with the DSP extension (`cfg(mvc_dsp)`: the
//! `thumbv7em-*` targets, Cortex-M4/M7; `build.rs`): `SMLAD`, two 16-bit multiply-adds into
//! one 32-bit accumulator per instruction, over register tiles of output positions and
//! weight rows. `Int8Layer::positions` (`super::int8`) takes this path on those targets.
//!
//! Activations are stored as `i16` (`q - z`) and the staged weights as `i16` too, so one
//! 32-bit load is one pair of either, ready for `SMLAD` with no unpacking (CMSIS-NN's
//! `arm_nn_mat_mult_kernel_s8_s16` widens its int8 weights with `SXTB16` in the loop and
//! copies the inputs into an im2col buffer; here both are read in place). Rows are staged in
//! pairs ([`super::int8::stage_pair_cols`]: the two rows' words of each value pair side by
//! side), a layer's odd last row and the first layer's rows one after another. The tiles,
//! over a position's [`Run`]s:
//! - 2x2 ([`tile22`], `Pair22::tile`): two output positions `stride` apart and a row
//!   pair; per word of input two `LDR`s, one `LDRD` of both rows' words and four `SMLAD`s (8
//!   multiply-adds): each loaded weight word serves two positions and each loaded input word
//!   two output channels. Every layer with two or more rows takes it, rows two at a time.
//! - 4x1 ([`tile41`], `Checked::tile41`): four positions, one row (five loads and four
//!   `SMLAD`s per word): a layer's odd last row, such as the one-channel occupancy
//!   convolution's.
//! - 1x2 ([`tile12`], a row pair) and 1x1 ([`tile11`], one row): the last position of an
//!   odd block.
//! - The first layer's 8 channels of one position ([`C4Block`]: its three runs checked once
//!   per block, each by [`c4_run8`]'s kernel) and the dense layers' rows from their int8
//!   weights, four rows at a time ([`dot_rows_i8`], on an input packed once: [`Packed`]).
//!
//! A block's runs are checked once (`Checked`: inside their planes for the block's last
//! position, weights inside the rows from an even offset, even lengths) and written as run
//! descriptors ([`Run22`]); the checked tiles loop over them inside the assembly (explicit
//! registers, the loop state on the stack during a run), four words a turn. Runs that fail
//! a check (none in the networks' layers) take [`tile22`] and [`tile41`], which check each
//! run and compute position by row.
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
//! comment says how) and write nothing but, in the run-looping tiles, five words of stack
//! they pop again (the loop state during a run: the loop needs all twelve registers).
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

/// One step of the 2x2 run loop ([`runs22_raw`], its registers): a word of each position
/// (`r4`, `r5` from `r0`, `r1`), the two rows' words of the same value pair in one `LDRD`
/// (`r8`, `r9` from `r2`), four `SMLAD`s (8 multiply-adds) into `r10`-`r12`, `lr`.
#[cfg(mvc_dsp)]
macro_rules! step22 {
    () => {
        concat!(
            "ldr r4, [r0], #4\n",
            "ldr r5, [r1], #4\n",
            "ldrd r8, r9, [r2], #8\n",
            "smlad r10, r4, r8, r10\n",
            "smlad r12, r5, r8, r12\n",
            "smlad r11, r4, r9, r11\n",
            "smlad lr, r5, r9, lr\n",
        )
    };
}

/// The run loop of the tiles' assembly ([`runs22_raw`], [`runs41_raw`]), one `asm!` block:
/// the loop state (`r0` next descriptor, `r1` end, `r2` at, `r3` stride, `r4` w) pushed; per
/// run the state back with one `LDM`, the run's descriptor ([`Run22`]) into `r1`, `r5`, `r8`
/// with another, the tile's pointer set-up (`$setup`), then its words in the count register
/// `$count`: the odd one, an odd pair, then turns of four steps (`$step`, a macro naming its
/// template). The accumulators are `r10`, `r11`, `r12` and `lr`. The flags the shifts set
/// survive the steps (`LDR`, `LDRD` and `SMLAD` set none).
#[cfg(mvc_dsp)]
macro_rules! run_loop {
    (
        [$first:expr, $end:expr, $at:expr, $stride:expr, $w:expr],
        [$($setup:literal),*],
        $count:literal,
        $step:ident,
        [$s0:ident, $s1:ident, $s2:ident, $s3:ident]
    ) => {
        core::arch::asm!(
            "push {{r0, r1, r2, r3, r4}}",
            "1:",
            "ldm sp, {{r0, r1, r2, r3, r4}}",
            "cmp r0, r1",
            "beq 9f",
            "ldm r0!, {{r1, r5, r8}}",
            "str r0, [sp]",
            $($setup,)*
            concat!("lsrs ", $count, ", r8, #2"),
            "bcc 2f",
            $step!(),
            "2:",
            concat!("lsrs ", $count, ", ", $count, ", #1"),
            "bcc 3f",
            $step!(),
            $step!(),
            "3:",
            "beq 1b",
            "4:",
            $step!(),
            $step!(),
            $step!(),
            $step!(),
            concat!("subs ", $count, ", ", $count, ", #1"),
            "bne 4b",
            "b 1b",
            "9:",
            "add sp, sp, #20",
            inout("r0") $first => _,
            inout("r1") $end => _,
            inout("r2") $at => _,
            inout("r3") $stride => _,
            inout("r4") $w => _,
            out("r5") _,
            out("r8") _,
            out("r9") _,
            inout("r10") $s0,
            inout("r11") $s1,
            inout("r12") $s2,
            inout("lr") $s3,
            options(readonly),
        )
    };
}

/// One run of a tile as [`runs22_raw`] and [`runs41_raw`] read it ([`Checked`] makes them
/// once per block): position 0's input address, the run's weight offset in a staged row in
/// bytes (`2 weight`; twice that in a row pair), its length in values (even, not 0).
#[cfg(mvc_dsp)]
pub type Run22 = [usize; 3];

/// `s[p][c] += a_p . w_c` over all the runs of a 2x2 tile, run after run inside the
/// assembly: `runs` the block's runs ([`Run22`]), `at` the tile's first position's offset
/// from the block's (bytes), `stride` the positions' distance (bytes), `w` the row pair as
/// staged ([`super::int8::stage_pair_cols`]). Per word of input: two `LDR`s, one `LDRD` and
/// four `SMLAD`s (8 multiply-adds), four words a turn after the `len / 2 mod 4` first ones;
/// per run 14 instructions (its descriptor and the loop state from the stack with two `LDM`s,
/// three additions for the pointers, the count's shifts). Registers are explicit: the run
/// state lives in `r0`-`r5` between runs and on the stack during one.
///
/// # Safety
/// For every run `[a, wo, len]` of `runs`: `a + at` and `a + at + stride` must each start
/// `len` readable `i16` values and `w + 2 wo` `2 len`; `w + 2 wo` must be word-aligned
/// (`LDRD`); `len` must be even and not 0.
#[cfg(mvc_dsp)]
#[inline(always)]
unsafe fn runs22_raw(
    runs: &[Run22],
    at: usize,
    stride: usize,
    w: *const i16,
    s: &mut [[i32; 2]; 2],
) {
    let [[mut s00, mut s01], [mut s10, mut s11]] = *s;
    let (first, end) = (runs.as_ptr(), runs.as_ptr().wrapping_add(runs.len()));
    // SAFETY: each run's steps read `len / 2` words from `a + at` and `a + at + stride` and
    // `len / 2` double words from `w + 2 wo`, each pointer advancing past what it read: inside
    // what the caller vouches for (the inputs' `LDR`s may be unaligned, which the
    // Cortex-M4/M7 allows for `LDR`; `LDRD`'s address is word-aligned, as the caller
    // checked). The descriptors are read inside `runs`. The five words pushed are popped
    // before the end (`sp` restored); nothing else is written. The flags the shifts set
    // survive the steps (`LDR`, `LDRD` and `SMLAD` set none).
    unsafe {
        run_loop!(
            [first, end, at, stride, w],
            ["add r0, r1, r2", "add r1, r0, r3", "add r2, r4, r5, lsl #1"],
            "r3",
            step22,
            [s00, s01, s10, s11]
        );
    }
    *s = [[s00, s01], [s10, s11]];
}

/// One step of the 4x1 run loop ([`runs41_raw`], its registers): the row's word (`r9` from
/// `r4`), then each position's word (`r8` from `r0`-`r3`) and its `SMLAD` into `r10`-`r12`,
/// `lr` (8 multiply-adds).
#[cfg(mvc_dsp)]
macro_rules! step41 {
    () => {
        concat!(
            "ldr r9, [r4], #4\n",
            "ldr r8, [r0], #4\n",
            "smlad r10, r8, r9, r10\n",
            "ldr r8, [r1], #4\n",
            "smlad r11, r8, r9, r11\n",
            "ldr r8, [r2], #4\n",
            "smlad r12, r8, r9, r12\n",
            "ldr r8, [r3], #4\n",
            "smlad lr, r8, r9, lr\n",
        )
    };
}

/// `s[p] += a_p . w` over all the runs of a 4x1 tile (four positions `stride` bytes apart, one
/// row staged row after row), run after run inside the assembly as [`runs22_raw`]: per word
/// of input five `LDR`s and four `SMLAD`s, four words a turn after the `len / 2 mod 4`
/// first ones; per run 16 instructions.
///
/// # Safety
/// For every run `[a, wo, len]` of `runs`: `a + at + k stride` for `k` in `0..4` must each
/// start `len` readable `i16` values and `w + wo` `len`; `len` must be even and not 0.
#[cfg(mvc_dsp)]
#[inline(always)]
unsafe fn runs41_raw(runs: &[Run22], at: usize, stride: usize, w: *const i16, s: &mut [i32; 4]) {
    let [mut s0, mut s1, mut s2, mut s3] = *s;
    let (first, end) = (runs.as_ptr(), runs.as_ptr().wrapping_add(runs.len()));
    // SAFETY: each run's steps read `len / 2` words from each position's `a + at + k stride`
    // and from `w + wo`, each pointer advancing past what it read: inside what the caller
    // vouches for (unaligned `LDR`s, which the Cortex-M4/M7 allows). The descriptors are read
    // inside `runs`; the five words pushed are popped before the end; nothing else is
    // written. The shifts' flags survive the steps.
    unsafe {
        run_loop!(
            [first, end, at, stride, w],
            [
                "add r0, r1, r2",
                "add r1, r0, r3",
                "add r2, r1, r3",
                "add r3, r2, r3",
                "add r4, r4, r5"
            ],
            "r5",
            step41,
            [s0, s1, s2, s3]
        );
    }
    *s = [s0, s1, s2, s3];
}

/// [`runs22_raw`]'s loop for one run with the portable `smlad` on slices (the host test's
/// reference): `a` holds position 0's run at its start and position 1's at `stride` (`a.len()
/// == stride + len`), `w` the pair's `2 len` staged weights.
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn words22p(a: &[i16], stride: usize, w: &[i16], s: &mut [[i32; 2]; 2]) {
    let len = w.len() / 2;
    if w.len() != 2 * len || a.len() != stride.wrapping_add(len) || !len.is_multiple_of(2) {
        return;
    }
    let (a0, a1) = (
        pairs(a.get(..len).unwrap_or(&[])),
        pairs(a.get(stride..).unwrap_or(&[])),
    );
    for ((x0, x1), y) in a0.iter().zip(a1).zip(w.as_chunks::<4>().0) {
        let (x0, x1) = (word(x0), word(x1));
        let (y0, y1) = (word(&[y[0], y[1]]), word(&[y[2], y[3]]));
        s[0][0] = smlad(x0, y0, s[0][0]);
        s[1][0] = smlad(x1, y0, s[1][0]);
        s[0][1] = smlad(x0, y1, s[0][1]);
        s[1][1] = smlad(x1, y1, s[1][1]);
    }
}

/// `s[c] += a . w_c` for one position and a staged row pair (`w`: `2 a.len()` values as
/// [`runs22_raw`] reads them): the last position of an odd block. On the device, for a
/// word-aligned `w`: per two words of input two `LDR`s, two `LDRD`s and four `SMLAD`s (the
/// loop unrolled by two, an odd word first).
#[inline(always)]
fn words12p(a: &[[i16; 2]], w: &[[i16; 4]], s: &mut [i32; 2]) {
    if w.len() != a.len() {
        return;
    }
    #[cfg(mvc_dsp)]
    if !a.is_empty() && (w.as_ptr() as usize).is_multiple_of(4) {
        let [mut s0, mut s1] = *s;
        // SAFETY: `a` holds `n` words and `w` `n` double words (`n = a.len()`, not 0), `w`
        // word-aligned (`LDRD`); the loop reads `n` of each, advancing past them
        // (unaligned `LDR`s of `a`, which the Cortex-M4/M7 allows). The shift's flags survive
        // the steps. No writes, no stack.
        unsafe {
            core::arch::asm!(
                "lsrs {c}, {c}, #1",
                "bcc 2f",
                "ldr {x}, [{p}], #4",
                "ldrd {y0}, {y1}, [{w}], #8",
                "smlad {s0}, {x}, {y0}, {s0}",
                "smlad {s1}, {x}, {y1}, {s1}",
                "2:",
                "beq 9f",
                "3:",
                "ldr {x}, [{p}], #4",
                "ldrd {y0}, {y1}, [{w}], #8",
                "smlad {s0}, {x}, {y0}, {s0}",
                "smlad {s1}, {x}, {y1}, {s1}",
                "ldr {x}, [{p}], #4",
                "ldrd {y0}, {y1}, [{w}], #8",
                "smlad {s0}, {x}, {y0}, {s0}",
                "smlad {s1}, {x}, {y1}, {s1}",
                "subs {c}, {c}, #1",
                "bne 3b",
                "9:",
                p = inout(reg) a.as_ptr() => _,
                w = inout(reg) w.as_ptr() => _,
                c = inout(reg) a.len() => _,
                x = out(reg) _,
                y0 = out(reg) _,
                y1 = out(reg) _,
                s0 = inout(reg) s0,
                s1 = inout(reg) s1,
                options(nostack, readonly),
            );
        }
        *s = [s0, s1];
        return;
    }
    for (x, y) in a.iter().zip(w) {
        let x = word(x);
        s[0] = smlad(x, word(&[y[0], y[1]]), s[0]);
        s[1] = smlad(x, word(&[y[2], y[3]]), s[1]);
    }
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

/// Widens the int8 rows `a` and `b` (of one length) into `dst` in the row-pair layout of
/// `int8::stage_pair_cols`, `[a_k, a_k+1, b_k, b_k+1]` per value pair, four values of each
/// row a turn: per row one `LDR` of four weights, two `SXTB16`s (`(w0, w2)`, `(w1, w3)`) and
/// `PKHBT`/`PKHTB` back into `(w0, w1)`, `(w2, w3)`, then two `STRD`s for both rows (14
/// instructions per 8 weights; the byte-by-byte loop took 19). Returns the values of each
/// row done (a multiple of 4; 0 unless `dst` is word-aligned and holds `2 a.len()` values:
/// the caller stages the rest).
#[cfg(mvc_dsp)]
pub fn stage_pair_quads(a: &[u8], b: &[u8], dst: &mut [i16]) -> usize {
    let quads = a.len().min(b.len()) / 4;
    if quads == 0 || dst.len() < 8 * quads || !(dst.as_ptr() as usize).is_multiple_of(4) {
        return 0;
    }
    // SAFETY: the loop reads `quads` words of `a` and of `b` (4 quads bytes each, inside them:
    // `quads <= len / 4`) and writes `quads` times 16 bytes from `dst`, word-aligned
    // (`STRD` needs it) and holding `8 quads` values, all checked above; unaligned `LDR`s
    // (the Cortex-M4/M7 load unaligned words). The stack is not used.
    unsafe {
        core::arch::asm!(
            "2:",
            "ldr {x}, [{pa}], #4",
            "ldr {y}, [{pb}], #4",
            "sxtb16 {e}, {x}",
            "sxtb16 {x}, {x}, ror #8",
            "pkhbt {t}, {e}, {x}, lsl #16",
            "pkhtb {x}, {x}, {e}, asr #16",
            "sxtb16 {e}, {y}",
            "sxtb16 {y}, {y}, ror #8",
            "pkhbt {u}, {e}, {y}, lsl #16",
            "pkhtb {y}, {y}, {e}, asr #16",
            "strd {t}, {u}, [{d}], #8",
            "strd {x}, {y}, [{d}], #8",
            "subs {n}, {n}, #1",
            "bne 2b",
            pa = inout(reg) a.as_ptr() => _,
            pb = inout(reg) b.as_ptr() => _,
            d = inout(reg) dst.as_mut_ptr() => _,
            n = inout(reg) quads => _,
            x = out(reg) _,
            y = out(reg) _,
            e = out(reg) _,
            t = out(reg) _,
            u = out(reg) _,
            options(nostack),
        );
    }
    4 * quads
}

/// A dense layer's input in the order [`dot_rows_i8`] reads it: per group of four inputs
/// `[x0, x2, x1, x3]` (the pairs `(x0, x2)` and `(x1, x3)` that `SXTB16` makes of four int8
/// weights), word-aligned so that one `LDRD` loads a group, and the last `x.len() % 4`
/// inputs as they are. Made once per layer ([`Packed::new`]), read by every group of rows.
#[derive(Clone, Copy, Debug)]
pub struct Packed<'b> {
    groups: &'b [[i16; 4]],
    tail: &'b [i16],
}

impl<'b> Packed<'b> {
    /// `x` packed into `buf` (which needs `x.len() + 1` values: one may be skipped to
    /// align the groups); `None` if `buf` is shorter.
    pub fn new(x: &'b [i16], buf: &'b mut [i16]) -> Option<Packed<'b>> {
        let (quads, tail) = x.as_chunks::<4>();
        let skip = (buf.as_ptr() as usize >> 1) & 1;
        let dst = buf.get_mut(skip..skip + 4 * quads.len())?;
        let (dst, _) = dst.as_chunks_mut::<4>();
        debug_assert!(
            (dst.as_ptr() as usize).is_multiple_of(4),
            "the packed groups start word-aligned"
        );
        pack_groups(quads, dst);
        Some(Packed { groups: dst, tail })
    }

    /// The number of inputs.
    pub fn len(&self) -> usize {
        4 * self.groups.len() + self.tail.len()
    }
}

/// One group of [`pack_groups`]: two `LDR`s of `[q0, q1]`, `[q2, q3]`, `PKHBT`/`PKHTB` into
/// `[q0, q2]`, `[q1, q3]`, one `STRD`.
#[cfg(mvc_dsp)]
macro_rules! pack_group {
    () => {
        concat!(
            "ldr {a}, [{s}], #4\n",
            "ldr {b}, [{s}], #4\n",
            "pkhbt {t}, {a}, {b}, lsl #16\n",
            "pkhtb {b}, {b}, {a}, asr #16\n",
            "strd {t}, {b}, [{d}], #8\n",
        )
    };
}

/// `dst[g] = [q0, q2, q1, q3]` for `q = quads[g]` (as many as both hold), as words: per
/// group two `LDR`s (the input need not be word-aligned: the M4 loads unaligned words),
/// `PKHBT`, `PKHTB` and one `STRD` (`dst` word-aligned, as [`Packed::new`] places it), the
/// loop unrolled by two. (LLVM moved the values one by one: 9 instructions a group, a
/// tenth of a pose head's.)
#[cfg(mvc_dsp)]
fn pack_groups(quads: &[[i16; 4]], dst: &mut [[i16; 4]]) {
    let n = quads.len().min(dst.len());
    if n == 0 || !(dst.as_ptr() as usize).is_multiple_of(4) {
        return;
    }
    // SAFETY: the loop reads `n` groups of `quads` (8 bytes each, two unaligned `LDR`s) and
    // writes `n` groups of `dst` (one `STRD` each, word-aligned: checked above), `n` at most
    // both lengths and at least 1. The stack is not used.
    unsafe {
        core::arch::asm!(
            // Unrolled by two: an odd count enters at the second half.
            "lsrs {n}, {n}, #1",
            "bcs 3f",
            "2:",
            pack_group!(),
            "subs {n}, {n}, #1",
            "3:",
            pack_group!(),
            // (The flags of the `SUBS`, or of the `LSRS` on entry: none of the above sets any.)
            "bne 2b",
            s = inout(reg) quads.as_ptr() => _,
            d = inout(reg) dst.as_mut_ptr() => _,
            n = inout(reg) n => _,
            a = out(reg) _,
            b = out(reg) _,
            t = out(reg) _,
            options(nostack),
        );
    }
}

/// [`pack_groups`] in Rust (the host test checks the packing with it).
#[cfg(not(mvc_dsp))]
fn pack_groups(quads: &[[i16; 4]], dst: &mut [[i16; 4]]) {
    for (d, q) in dst.iter_mut().zip(quads) {
        let (a, b) = (word(&[q[0], q[1]]), word(&[q[2], q[3]]));
        let (lo, hi) = ((a & 0xFFFF) | (b << 16), (a >> 16) | (b & 0xFFFF_0000));
        *d = [lo as i16, (lo >> 16) as i16, hi as i16, (hi >> 16) as i16];
    }
}

/// `acc[r] = x . w_r` for the int8 weight rows stored one after another in `w` (`acc.len()`
/// rows of `x.len()` bytes; `false` otherwise), read in place (no staged `i16` copy: a
/// dense layer's weights serve one position, so staging them cost more than the products).
/// Per four inputs: one `LDRD` of the packed pairs `(x0, x2)` and `(x1, x3)` ([`Packed`]),
/// and per row one `LDR` of four weights sign-extended by two `SXTB16`s into the same pairs
/// `(w0, w2)` and `(w1, w3)`, then two `SMLAD`s (CMSIS-NN's reordering, done once on the
/// inputs). Four rows at a time, so each input group is loaded once for four rows: 21
/// instructions per 16 multiply-adds, the loop unrolled by two (two rows at a time took 22,
/// and twice the loop's). The last one to three rows run the same loop with some rows
/// repeated (rows `0, 1, 1, 2` for three, `0, 1, 0, 1` for two, row 0 for one). Exact
/// (wrapping `i32`), as every tile.
#[inline]
pub fn dot_rows_i8(x: &Packed<'_>, w: &[u8], acc: &mut [i32]) -> bool {
    let n = x.len();
    if n == 0 || acc.len().checked_mul(n) != Some(w.len()) {
        return false;
    }
    let groups = x.groups.len();
    if groups == 0 {
        acc.fill(0);
    } else {
        for (rows, s) in w.chunks(n.saturating_mul(4)).zip(acc.chunks_mut(4)) {
            // The loop's rows 0 and 2 start at `rows` and `rows + far`, rows 1 and 3 `near`
            // further (all inside `rows`: `far + near + 4 groups <= m n`): `(2 n, n)` for
            // four rows, `(n, n)` for three, `(0, n)` for two, `(0, 0)` for one.
            // (Arithmetic, not a `match`: LLVM gave each arm its own copy of the loop.)
            let m = s.len();
            let (far, near) = (n * m.saturating_sub(2), n * m.saturating_sub(1).min(1));
            let mut v = quads4_i8(x.groups, rows, far, near, groups);
            if m == 3 {
                v[2] = v[3];
            }
            for (s, v) in s.iter_mut().zip(v) {
                *s = v;
            }
        }
    }
    // The last `x.len() % 4` inputs, row by row.
    if !x.tail.is_empty() {
        let k = 4 * groups;
        for (row, a) in w.chunks(n).zip(acc.iter_mut()) {
            for (&xv, &wv) in x.tail.iter().zip(row.get(k..).unwrap_or(&[])) {
                *a = a.wrapping_add(i32::from(xv) * i32::from(wv as i8));
            }
        }
    }
    true
}

/// One group of four inputs of [`quads4_i8`]: one `LDRD` of the packed pairs, then per row
/// one `LDR` of four weights (rows 1 and 3 at the offset `k`, [`quads4_i8`]'s `near`, from
/// rows 0 and 2, which advance), two `SXTB16`s and two `SMLAD`s.
#[cfg(mvc_dsp)]
macro_rules! quad4_i8 {
    () => {
        concat!(
            "ldrd {e}, {b}, [{p}], #8\n",
            "ldr {y}, [{u}, {k}]\n",
            "sxtb16 {a}, {y}\n",
            "sxtb16 {y}, {y}, ror #8\n",
            "smlad {s1}, {e}, {a}, {s1}\n",
            "smlad {s1}, {b}, {y}, {s1}\n",
            "ldr {y}, [{u}], #4\n",
            "sxtb16 {a}, {y}\n",
            "sxtb16 {y}, {y}, ror #8\n",
            "smlad {s0}, {e}, {a}, {s0}\n",
            "smlad {s0}, {b}, {y}, {s0}\n",
            "ldr {y}, [{v}, {k}]\n",
            "sxtb16 {a}, {y}\n",
            "sxtb16 {y}, {y}, ror #8\n",
            "smlad {s3}, {e}, {a}, {s3}\n",
            "smlad {s3}, {b}, {y}, {s3}\n",
            "ldr {y}, [{v}], #4\n",
            "sxtb16 {a}, {y}\n",
            "sxtb16 {y}, {y}, ror #8\n",
            "smlad {s2}, {e}, {a}, {s2}\n",
            "smlad {s2}, {b}, {y}, {s2}\n",
        )
    };
}

/// [`dot_rows_i8`]'s first `4 groups` values of the loop's rows (at `w`, `w + near`, `w + far`
/// and `w + far + near`; `groups >= 1`, `groups <= x.len()`, every row `4 groups` bytes
/// inside `w`: checked by the caller).
#[cfg(mvc_dsp)]
#[inline(always)]
fn quads4_i8(x: &[[i16; 4]], w: &[u8], far: usize, near: usize, groups: usize) -> [i32; 4] {
    let [mut s0, mut s1, mut s2, mut s3] = [0i32; 4];
    // SAFETY: the loop reads `groups` groups of `x` (8 bytes each, word-aligned as
    // `Packed::new` placed them: `LDRD` needs it) and per group one word of each row, rows
    // 0 and 2 from `w` and `w + far`, advancing, rows 1 and 3 `near` bytes further; the
    // rows `dot_rows_i8` picks are whole rows of `w` of at least `4 groups` bytes, so every
    // word is inside `w`. Unaligned `LDR`s of the rows (the Cortex-M4/M7 load unaligned words).
    // Nothing is written; the stack is not used.
    unsafe {
        core::arch::asm!(
            // Unrolled by two: an odd count enters at the second half.
            "subs {c}, {c}, #1",
            "lsrs {c}, {c}, #1",
            "bcc 3f",
            "2:",
            quad4_i8!(),
            "3:",
            quad4_i8!(),
            "subs {c}, {c}, #1",
            "bpl 2b",
            p = inout(reg) x.as_ptr() => _,
            u = inout(reg) w.as_ptr() => _,
            v = inout(reg) w.as_ptr().wrapping_add(far) => _,
            k = in(reg) near,
            c = inout(reg) groups => _,
            a = out(reg) _,
            b = out(reg) _,
            e = out(reg) _,
            y = out(reg) _,
            s0 = inout(reg) s0,
            s1 = inout(reg) s1,
            s2 = inout(reg) s2,
            s3 = inout(reg) s3,
            options(nostack, readonly),
        );
    }
    [s0, s1, s2, s3]
}

/// [`quads4_i8`]'s steps in portable form (the host test's check of the lane pairing and
/// the rows' offsets).
#[cfg(not(mvc_dsp))]
#[inline(always)]
fn quads4_i8(x: &[[i16; 4]], w: &[u8], far: usize, near: usize, groups: usize) -> [i32; 4] {
    let sxtb16 =
        |y: u32| u32::from(y as u8 as i8 as u16) | (u32::from((y >> 16) as u8 as i8 as u16) << 16);
    let mut s = [0i32; 4];
    let starts = [0, near, far, far + near];
    for (g, xq) in x.iter().enumerate().take(groups) {
        let (e, b) = (word(&[xq[0], xq[1]]), word(&[xq[2], xq[3]]));
        for (sr, &at) in s.iter_mut().zip(&starts) {
            let Some(wq) = w.get(at + 4 * g..at + 4 * g + 4) else {
                continue;
            };
            let y = u32::from_le_bytes([wq[0], wq[1], wq[2], wq[3]]);
            *sr = smlad(e, sxtb16(y), *sr);
            *sr = smlad(b, sxtb16(y.rotate_right(8)), *sr);
        }
    }
    s
}

/// The reduction of the first layer's kernel ([`C4_RUN`] values per kernel row, three rows):
/// a 3x3 convolution of a 4-channel (RGB + padding) input.
pub const C4_REDUCTION: usize = 36;

/// One kernel row of the first layer: 3 pixels x 4 channels.
pub const C4_RUN: usize = 12;

/// One word (two input channels) of [`c4_run8_raw`]: one `LDR` of the input, then per row one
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
/// (The portable form, on the host: the device reads through pointers, [`C4Block`].)
#[cfg(not(mvc_dsp))]
#[inline(always)]
pub fn c4_run8(a: &[i16], w: &[i16], s: &mut [i32; 8]) -> Option<()> {
    let a = a.get(..C4_RUN)?;
    let w = w.get(..7 * C4_REDUCTION + C4_RUN)?;
    c4_run8_checked(a, w, s);
    Some(())
}

/// A block of the first layer's positions, each three whole runs ([`C4_RUN`] values, one
/// per kernel row, their weights one after another from the row's start), `stride` values
/// apart: checked once ([`C4Block::new`]), so that a position's sums ([`C4Block::sums`])
/// read through pointers with no bounds check per run (it cost about 80 instructions a
/// position, a seventh of the layer).
pub struct C4Block<'a> {
    inputs: [&'a [i16]; 3],
    w: &'a [i16],
    stride: usize,
    n: usize,
}

impl<'a> C4Block<'a> {
    /// `n` positions whose kernel rows start at `inputs` (`None` unless each holds `(n - 1)
    /// stride + C4_RUN` values and `w` the 8 staged rows, `8 C4_REDUCTION` values).
    pub fn new(
        inputs: [&'a [i16]; 3],
        stride: usize,
        n: usize,
        w: &'a [i16],
    ) -> Option<C4Block<'a>> {
        let need = n.checked_sub(1)?.checked_mul(stride)?.checked_add(C4_RUN)?;
        if inputs.iter().any(|a| a.len() < need) {
            return None;
        }
        let w = w.get(..8 * C4_REDUCTION)?;
        Some(C4Block {
            inputs,
            w,
            stride,
            n,
        })
    }

    /// The 8 rows' sums of position `p` (`None` unless `p < n`).
    #[inline(always)]
    pub fn sums(&self, p: usize) -> Option<[i32; 8]> {
        if p >= self.n {
            return None;
        }
        let mut s = [0i32; 8];
        for (j, a) in self.inputs.iter().enumerate() {
            #[cfg(mvc_dsp)]
            // SAFETY: `p < n`, so `p stride + C4_RUN <= a.len()` (`new` checked), and the
            // weights from `j C4_RUN` (`j < 3`) hold `8 C4_REDUCTION - j C4_RUN >= 7
            // C4_REDUCTION + C4_RUN` values.
            unsafe {
                c4_run8_raw(
                    a.as_ptr().wrapping_add(p * self.stride),
                    self.w.as_ptr().wrapping_add(j * C4_RUN),
                    &mut s,
                )
            };
            #[cfg(not(mvc_dsp))]
            c4_run8(a.get(p * self.stride..)?, self.w.get(j * C4_RUN..)?, &mut s)?;
        }
        Some(s)
    }
}

/// [`c4_run8`] through pointers.
///
/// # Safety
/// `a` must point to [`C4_RUN`] readable values and `w` to `7 * C4_REDUCTION + C4_RUN`.
#[cfg(mvc_dsp)]
#[inline(always)]
unsafe fn c4_run8_raw(a: *const i16, w: *const i16, s: &mut [i32; 8]) {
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
    // SAFETY: reads the 12 values from `a` (6 words, advancing `p`) and for each of the 8
    // rows the 12 values from `w + 36 r` (the `q` loads: `q` advances by one word per input
    // word, the other rows at `72 r - 4` bytes past it), which the caller vouches for.
    // Unaligned `LDR`s (the Cortex-M4/M7 load unaligned words). Nothing is written; the
    // stack is not used.
    unsafe {
        core::arch::asm!(
            c4_word!(),
            c4_word!(),
            c4_word!(),
            c4_word!(),
            c4_word!(),
            c4_word!(),
            p = inout(reg) a => _,
            q = inout(reg) w => _,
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

/// [`c4_run8`]'s sums with the portable `smlad` (the host test's check of its offsets).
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
/// `at` and `at + stride` (the runs shifted so) and a row pair staged as
/// [`super::int8::stage_pair_cols`] does (`w`: value `k` of row `c` at `4 (k / 2) + 2 c + k
/// % 2`), exactly (wrapping `i32`). A run outside a plane is skipped; a run outside the pair
/// adds nothing (as in [`super::dot::block_i16_portable`] for rows too short).
#[inline(always)]
pub fn tile22(
    planes: &[&[i16]; 3],
    runs: &[Run],
    at: usize,
    stride: usize,
    w: &[i16],
) -> [[i32; 2]; 2] {
    let mut s = [[0i32; 2]; 2];
    for r in runs {
        // Both positions' inputs in one span: position 1's fitting implies position 0's.
        let i = at + r.input;
        let (Some(a), Some(wr)) = (
            planes
                .get(r.plane)
                .and_then(|p| p.get(i..i + stride + r.len)),
            pair_weights(w, r),
        ) else {
            continue;
        };
        #[cfg(not(mvc_dsp))]
        if r.len.is_multiple_of(2) {
            words22p(a, stride, wr, &mut s);
            continue;
        }
        // (An odd run: never in the networks' layers, whose runs are whole padded channel
        // groups; and on the device the checked tile's loop.)
        debug_assert!(
            r.len <= a.len() && stride <= a.len(),
            "both positions in the span"
        );
        for (p, sp) in s.iter_mut().enumerate() {
            let ap = a.get(p * stride..p * stride + r.len).unwrap_or(&[]);
            for (k, &x) in ap.iter().enumerate() {
                for (c, sc) in sp.iter_mut().enumerate() {
                    let y = wr.get(4 * (k / 2) + 2 * c + k % 2).copied().unwrap_or(0);
                    *sc = sc.wrapping_add(i32::from(x) * i32::from(y));
                }
            }
        }
    }
    s
}

/// Run `r`'s weights in a staged row pair: `2 len` values from `2 weight` (`len` rounded up
/// to even: an odd run's last value sits in a pair), `None` if the pair is too short or the
/// run starts at an odd value (the pair's words hold value pairs).
#[inline(always)]
fn pair_weights<'a>(w: &'a [i16], r: &Run) -> Option<&'a [i16]> {
    if !r.weight.is_multiple_of(2) {
        return None;
    }
    w.get(2 * r.weight..2 * (r.weight + r.len + r.len % 2))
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

/// One position and a staged row pair ([`tile22`]'s rule): the last position of an odd
/// block.
#[inline(always)]
pub fn tile12(planes: &[&[i16]; 3], runs: &[Run], at: usize, w: &[i16]) -> [i32; 2] {
    let mut s = [0i32; 2];
    for r in runs {
        let (Some([a]), Some(wr)) = (inputs::<1>(planes, r, at, 0), pair_weights(w, r)) else {
            continue;
        };
        if r.len.is_multiple_of(2) {
            words12p(pairs(a), wr.as_chunks::<4>().0, &mut s);
            continue;
        }
        for (k, &x) in a.iter().enumerate() {
            for (c, sc) in s.iter_mut().enumerate() {
                let y = wr.get(4 * (k / 2) + 2 * c + k % 2).copied().unwrap_or(0);
                *sc = sc.wrapping_add(i32::from(x) * i32::from(y));
            }
        }
    }
    s
}

/// One position and one row staged row after row (a layer's odd last row, or the first
/// layer's rows: [`super::int8::dsp_pairs`]).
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
/// empty, inside its plane for the last position, its weights inside rows of `red` values
/// from an even offset), and written as the assembly's run descriptors ([`Run22`]),
/// so that the block's tiles ([`Pair22::tile`], [`Checked::tile41`]) need no per-run
/// checks. Where a check fails (never in the networks' layers) the layer walk uses the
/// checked tiles [`tile22`] and [`tile41`] (position by row there).
#[cfg(mvc_dsp)]
pub struct Checked<'a> {
    runs: &'a [Run],
    n: usize,
    stride: usize,
    red: usize,
    /// Whether every run passed.
    pub ok: bool,
    /// The runs as [`runs22_raw`] reads them (when `ok`).
    runs22: [Run22; super::MAX_RUNS],
}

/// A block's checked runs and one staged row pair ([`Checked::pair22`]).
#[cfg(mvc_dsp)]
pub struct Pair22<'w> {
    runs: &'w [Run22],
    n: usize,
    stride: usize,
    w: &'w [i16],
}

#[cfg(mvc_dsp)]
impl Pair22<'_> {
    /// [`tile22`] for positions `p` and `p + 1` of the block (`None` unless `p + 1 < n`).
    #[inline(always)]
    pub fn tile(&self, p: usize) -> Option<[[i32; 2]; 2]> {
        if p + 1 >= self.n {
            return None;
        }
        let mut s = [[0i32; 2]; 2];
        // SAFETY: `Checked::new` checked, for every run, `input + (n - 1) stride + len <=
        // plane.len()`, and `p + 1 <= n - 1`, so both positions' `len` values from `a + at`
        // are in the plane; `weight + len <= red` with `weight` even, so the run's `2 len`
        // pair values from `4 weight` bytes are inside `w` (`2 red` values, as `pair22`
        // checked), and start word-aligned as `w` does; `len` is even and not 0.
        unsafe {
            runs22_raw(
                self.runs,
                2 * p * self.stride,
                2 * self.stride,
                self.w.as_ptr(),
                &mut s,
            );
        }
        Some(s)
    }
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
        let ok = runs.len() <= super::MAX_RUNS
            && runs
                .iter()
                .all(|r| fits(r).is_some() && r.weight.is_multiple_of(2));
        let runs22 = core::array::from_fn(|i| match runs.get(i) {
            Some(r) if ok => {
                let a = planes.get(r.plane).map_or(0, |p| p.as_ptr() as usize);
                [a.wrapping_add(2 * r.input), 2 * r.weight, r.len]
            }
            _ => [0; 3],
        });
        Checked {
            runs,
            n,
            stride,
            red,
            ok,
            runs22,
        }
    }

    /// The block's 2x2 tiles for one row pair `w` (`None` unless the runs passed, and `w`
    /// holds `2 red` values and starts word-aligned): checked once per row pair.
    #[inline(always)]
    pub fn pair22<'w>(&'w self, w: &'w [i16]) -> Option<Pair22<'w>> {
        if !self.ok || w.len() < 2 * self.red || !(w.as_ptr() as usize).is_multiple_of(4) {
            return None;
        }
        Some(Pair22 {
            runs: self.runs22.get(..self.runs.len())?,
            n: self.n,
            stride: self.stride,
            w,
        })
    }

    /// [`tile41`] for positions `p..p + 4` of the block (`None` unless the runs passed,
    /// `p + 3 < n` and the row has at least `red` values).
    #[inline(always)]
    pub fn tile41(&self, p: usize, row: &[i16]) -> Option<[i32; 4]> {
        if !self.ok || p + 3 >= self.n || row.len() < self.red {
            return None;
        }
        let runs = self.runs22.get(..self.runs.len())?;
        let mut s = [0i32; 4];
        // SAFETY: as in `tile22`, with `p + 3 <= n - 1`: the four positions' `len` values
        // from `a + at` are in the plane, and `weight + len <= red <= row.len()`.
        unsafe {
            runs41_raw(
                runs,
                2 * p * self.stride,
                2 * self.stride,
                row.as_ptr(),
                &mut s,
            )
        };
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
            let w: std::vec::Vec<std::vec::Vec<u8>> = (0..4)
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
            // Both alignments of the packing buffer.
            for skip in 0..2 {
                let mut buf = std::vec![0i16; n + 2];
                let packed = Packed::new(&x, &mut buf[skip..]).unwrap();
                for m in 0..=4 {
                    let mut got = [7i32; 4];
                    let ok = dot_rows_i8(&packed, &w[..m].concat(), &mut got[..m]);
                    assert_eq!(ok, n > 0, "n {n} rows {m}");
                    if ok {
                        assert_eq!(got[..m], want[..m], "n {n} skip {skip} rows {m}");
                    }
                }
            }
        }
        let mut buf = [0i16; 4];
        let packed = Packed::new(&[1, 2], &mut buf).unwrap();
        assert!(!dot_rows_i8(&packed, &[0; 7], &mut [0; 3]));
        assert!(!dot_rows_i8(&packed, &[0; 4], &mut [0; 3]));
        assert!(Packed::new(&[1, 2, 3, 4], &mut [0; 3]).is_none());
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
    fn first_layer_blocks_sum_each_position_s_three_runs() {
        let (n, stride) = (5, 4);
        let plane: std::vec::Vec<i16> = (0..400).map(|i| (i as i16 * 53) % 255 - 127).collect();
        let w: std::vec::Vec<i16> = (0..8 * C4_REDUCTION)
            .map(|i| (i as i16 * 29) % 255 - 127)
            .collect();
        let starts = [3, 103, 203];
        let inputs = starts.map(|s| &plane[s..]);
        let block = C4Block::new(inputs, stride, n, &w).unwrap();
        for p in 0..n {
            let s = block.sums(p).unwrap();
            for (r, &v) in s.iter().enumerate() {
                let want: i32 = starts
                    .iter()
                    .enumerate()
                    .map(|(j, &st)| {
                        (0..C4_RUN)
                            .map(|k| {
                                i32::from(plane[st + p * stride + k])
                                    * i32::from(w[r * C4_REDUCTION + j * C4_RUN + k])
                            })
                            .sum::<i32>()
                    })
                    .sum();
                assert_eq!(v, want, "position {p} row {r}");
            }
        }
        assert_eq!(block.sums(n), None);
        // Inputs one value short of the last position, or too few weights: refused.
        let short = (n - 1) * stride + C4_RUN - 1;
        let cut = [&plane[3..3 + short], inputs[1], inputs[2]];
        assert!(C4Block::new(cut, stride, n, &w).is_none());
        assert!(C4Block::new(inputs, stride, n, &w[..8 * C4_REDUCTION - 1]).is_none());
        assert!(C4Block::new(inputs, stride, 0, &w).is_none());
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
            // (Run 1's weights start at an even value, as a row pair's must.)
            let h = (n / 2) & !1;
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
            let pair = staged_pair(w);
            let at = 2;
            let shifted = planes.map(|p| p.get(at..).unwrap_or(&[]));
            let want = block_i16_portable::<4, 2>(&shifted, &runs, stride, w);
            let t22 = tile22(&planes, &runs, at, stride, &pair);
            let t22b = tile22(&planes, &runs, at + 2 * stride, stride, &pair);
            let t41 = tile41(&planes, &runs, at, stride, w[1]);
            let t12 = tile12(&planes, &runs, at + 3 * stride, &pair);
            let t11 = tile11(&planes, &runs, at + 3 * stride, w[1]);
            for p in 0..4 {
                let t = if p < 2 { t22[p] } else { t22b[p - 2] };
                assert_eq!(t, want[p], "n {n} p {p}");
                assert_eq!(t41[p], want[p][1], "n {n} p {p}");
            }
            assert_eq!(t12, want[3]);
            assert_eq!(t11, want[3][1]);
            // A pair shorter than a run adds nothing from that run.
            let want = block_i16_portable::<2, 2>(&shifted, &runs[..1], stride, w);
            let short = &pair[..2 * h];
            assert_eq!(tile22(&planes, &runs, at, stride, short), want);
        }
    }

    /// Two rows as `int8::stage_pair_cols` stages them (`[k / 2][row][k % 2]`, an odd last
    /// value padded with zeros).
    fn staged_pair(w: [&[i16]; 2]) -> std::vec::Vec<i16> {
        let n = w[0].len().next_multiple_of(2);
        let mut out = std::vec![0i16; 2 * n];
        for (c, row) in w.iter().enumerate() {
            for (k, &v) in row.iter().enumerate() {
                out[4 * (k / 2) + 2 * c + k % 2] = v;
            }
        }
        out
    }
}
