//! The wasm32 SIMD128 kernels (`core::arch::wasm32`, compiled when the build enables
//! `simd128`: `-C target-feature=+simd128`, as `mvc-wasm/.cargo/config.toml` does): the int8
//! kernels the x86-64 build writes with `pmaddwd`, here with `i32x4.dot_i16x8_s`, the same
//! operation (eight 16-bit products summed in pairs into four 32-bit lanes).
//!
//! - [`block_i16`]: dot products of weight rows (layers staged row after row), 8 values per
//!   step, the lanes summed at the end.
//! - [`panel_i16`]: the outer product over a staged panel of 8 rows
//!   ([`super::int8::stage_panels`]): each input pair of a position is splatted and
//!   multiplied with the 8 rows' weight pairs (two vectors), accumulating 8 channels per
//!   position with no horizontal sum.
//! - [`planar_group_i16`]: the planar occupancy convolution's group ([`super::planar`]): one
//!   weight pair splatted against the input pairs of 8 consecutive outputs.
//!
//! Integer sums are exact (wrapping `i32`), so every result equals the portable kernels'
//! (`super::dot::block_i16_portable`, `super::planar`'s portable group) bit for bit;
//! `mvc-wasm`'s kernel test checks it in Node. No `unsafe`: the `wasm32` intrinsics are safe
//! functions (an instruction the engine lacks fails validation of the whole module, it is
//! never executed), and vectors are built from arrays with `i16x8` (which LLVM emits as one
//! `v128.load`) and read out lane by lane.

use super::Run;
use super::int8::RowParams;
use core::arch::wasm32::{
    i16x8, i16x8_extend_high_i8x16, i16x8_extend_low_i8x16, i16x8_extract_lane, i16x8_narrow_i32x4,
    i16x8_shuffle, i32x4_add, i32x4_dot_i16x8, i32x4_extract_lane, i32x4_max, i32x4_min, i32x4_shr,
    i32x4_shuffle, i32x4_splat, i64x2_add, i64x2_extmul_high_i32x4, i64x2_extmul_low_i32x4,
    i64x2_gt, i64x2_lt, i64x2_shuffle, i64x2_splat, i64x2_sub, u8x16, u64x2, u64x2_shr, v128,
    v128_and, v128_bitselect, v128_xor,
};

/// `for $i in 0..$n $body` written out, for a constant `$n <= 8`: each index a constant
/// whatever LLVM's unroll threshold (`mvc-wasm` builds with a low one, for size; the small loops
/// of the hot kernels must still unroll, their accumulators in locals). The body
/// must not `break` or `continue`.
macro_rules! unroll {
    ($i:ident in 0..$n:expr => $body:block) => {{
        const { assert!($n <= 8, "unroll! writes out at most 8 iterations") };
        unroll!(@ $i, $n, $body, 0 1 2 3 4 5 6 7);
    }};
    (@ $i:ident, $n:expr, $body:block, $($k:literal)*) => {{
        $(if $k < $n {
            let $i: usize = $k;
            $body
        })*
    }};
}

/// Eight `i16` as one vector.
#[inline(always)]
fn load8(x: &[i16; 8]) -> v128 {
    i16x8(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7])
}

/// `sum_k x[k] * w[k]` over the shorter of the two, `w` the `i8` weights of one row as they
/// are in the blob (no staging): 8 at a time, widened in a register, one `dot_i16x8` each.
/// Exact (wrapping) `i32`, as every int8 sum, so any order gives the same value.
pub fn dot_i8(x: &[i16], w: &[u8]) -> i32 {
    let (xs, xr) = x.as_chunks::<8>();
    let (ws, wr) = w.as_chunks::<8>();
    let mut acc = zero();
    for (x8, w8) in xs.iter().zip(ws) {
        let w = i16x8_extend_low_i8x16(i64x2_splat(i64::from_le_bytes(*w8)));
        acc = i32x4_add(acc, i32x4_dot_i16x8(load8(x8), w));
    }
    let tail = if xs.len() == ws.len() {
        xr.iter().zip(wr).fold(0i32, |s, (&x, &w)| {
            s.wrapping_add(i32::from(x) * i32::from(w as i8))
        })
    } else {
        0
    };
    lanes(acc).iter().fold(tail, |s, &v| s.wrapping_add(v))
}

/// Row `j`'s part of staged panel pairs ([`super::int8::stage_panel_cols`]): `out[k][2 j..2
/// j + 2]` is the row's `k`-th byte pair widened to `i16`, for whole chunks of 8 pairs (one
/// 16-byte load, two sign extensions, eight 32-bit lane stores); returns how many pairs it
/// wrote.
pub fn stage_row(row: &[u8], j: usize, out: &mut [[i16; 16]]) -> usize {
    let (src, _) = row.as_chunks::<16>();
    let (dst, _) = out.as_chunks_mut::<8>();
    for (s, d) in src.iter().zip(dst.iter_mut()) {
        let v = u8x16(
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13],
            s[14], s[15],
        );
        let halves = [i16x8_extend_low_i8x16(v), i16x8_extend_high_i8x16(v)];
        for (h, d4) in halves.iter().zip(d.as_chunks_mut::<4>().0) {
            let [a, b, c, e] = lanes(*h);
            for (o, x) in d4.iter_mut().zip([a, b, c, e]) {
                let pair = o.as_chunks_mut::<2>().0;
                if let Some(o) = pair.get_mut(j & 7) {
                    *o = [x as i16, (x >> 16) as i16];
                }
            }
        }
    }
    8 * src.len().min(dst.len())
}

/// The zero vector.
#[inline(always)]
fn zero() -> v128 {
    u64x2(0, 0)
}

/// The four lanes of a vector.
#[inline(always)]
fn lanes(v: v128) -> [i32; 4] {
    [
        i32x4_extract_lane::<0>(v),
        i32x4_extract_lane::<1>(v),
        i32x4_extract_lane::<2>(v),
        i32x4_extract_lane::<3>(v),
    ]
}

/// The wrapping sum of a vector's four lanes.
#[inline(always)]
fn hsum(v: v128) -> i32 {
    let [a, b, c, d] = lanes(v);
    a.wrapping_add(b).wrapping_add(c.wrapping_add(d))
}

/// `s + dot(a, b)`: the pairwise 16-bit products of `a` and `b` added to `s`'s four lanes.
#[inline(always)]
fn madd(s: v128, a: v128, b: v128) -> v128 {
    i32x4_add(s, i32x4_dot_i16x8(a, b))
}

/// [`super::dot::block_i16`] with SIMD128: `out[p][c] = sum over runs of input(p) . row c`,
/// exactly (wrapping `i32`), 8 values per step and the last `len % 8` one by one. Runs
/// outside a plane or a row are skipped.
#[inline(always)]
pub fn block_i16<const P: usize, const C: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    rows: [&[i16]; C],
) -> [[i32; C]; P] {
    let mut s = [[zero(); C]; P];
    let mut t = [[0i32; C]; P];
    for r in runs {
        let Some(a) = super::dot::inputs::<i16, P>(planes, r, stride) else {
            debug_assert!(
                false,
                "int8 block: run inside its plane for every position (forward::runs_fit)"
            );
            continue;
        };
        let mut w: [&[i16]; C] = [&[]; C];
        if w.iter_mut().zip(rows.iter()).any(|(o, row)| {
            *o = row.get(r.weight..r.weight + r.len).unwrap_or(&[]);
            o.len() != r.len
        }) {
            debug_assert!(false, "int8 block: run inside every weight row");
            continue;
        }
        let n = r.len / 8;
        let a8: [&[[i16; 8]]; P] = a.map(|x| x.as_chunks::<8>().0);
        let w8: [&[[i16; 8]]; C] = w.map(|x| x.as_chunks::<8>().0);
        if a8.iter().any(|x| x.len() != n) || w8.iter().any(|x| x.len() != n) {
            continue;
        }
        for i in 0..n {
            let wv: [v128; C] = core::array::from_fn(|c| load8(&w8[c][i]));
            for p in 0..P {
                let x = load8(&a8[p][i]);
                for c in 0..C {
                    s[p][c] = madd(s[p][c], x, wv[c]);
                }
            }
        }
        for p in 0..P {
            for c in 0..C {
                debug_assert!(
                    8 * n <= a[p].len() && 8 * n <= w[c].len(),
                    "run tail inside its inputs and weights"
                );
                let (x, y) = (
                    a[p].get(8 * n..).unwrap_or(&[]),
                    w[c].get(8 * n..).unwrap_or(&[]),
                );
                for (&u, &v) in x.iter().zip(y.iter()) {
                    t[p][c] = t[p][c].wrapping_add(i32::from(u) * i32::from(v));
                }
            }
        }
    }
    core::array::from_fn(|p| core::array::from_fn(|c| hsum(s[p][c]).wrapping_add(t[p][c])))
}

/// The 32-bit value holding the input pair `(a[0], a[1])` (low half first), splatted by the
/// outer-product kernels.
#[inline(always)]
fn pair(a: &[i16; 2]) -> i32 {
    (i32::from(a[1]) << 16) | i32::from(a[0] as u16)
}

/// The int8 outer-product kernel (the x86-64 `panel_i16`'s contract): `out[p][j] = sum over
/// runs, k of input(p)[k] * w[j][run.weight + k]` for `P` positions `stride` apart and the 8
/// rows of one staged panel (`[k / 2][j][k % 2]`). Exact (wrapping) `i32` sums. Runs outside
/// a plane or the panel, or of odd length, are skipped (activations have an even channel
/// count, so every run is whole pairs).
#[inline(always)]
pub fn panel_i16<const P: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[i16],
) -> [[i32; 8]; P] {
    panel_sums::<P>(planes, runs, stride, panel).map(|v| {
        let (lo, hi) = (lanes(v[0]), lanes(v[1]));
        [lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]]
    })
}

/// [`panel_i16`]'s sums as vectors: position `p`'s channels 0-3 and 4-7.
#[inline(always)]
pub fn panel_sums<const P: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[i16],
) -> [[v128; 2]; P] {
    let mut s = [[zero(); 2]; P];
    for r in runs {
        if !r.len.is_multiple_of(2) || !r.weight.is_multiple_of(2) {
            continue;
        }
        let n = r.len / 2;
        let Some(a) = super::dot::inputs::<i16, P>(planes, r, stride) else {
            debug_assert!(
                false,
                "int8 panel: run inside its plane for every position (forward::runs_fit)"
            );
            continue;
        };
        let a = a.map(|x| x.as_chunks::<2>().0);
        let Some(w) = panel.get(8 * r.weight..8 * (r.weight + r.len)) else {
            debug_assert!(false, "int8 panel: run inside the weight panel");
            continue;
        };
        let w = w.as_chunks::<8>().0;
        if w.len() != 2 * n || a.iter().any(|x| x.len() != n) {
            continue;
        }
        // Two pairs at a time: each of a position's two input pairs splatted from memory
        // (`v128.load32_splat`: one instruction, where a 64-bit load and two lane shuffles
        // compile to four lane inserts and two shuffles); then the last pair (odd `n`).
        let (w2, _) = w.as_chunks::<4>();
        for (i, w2) in w2.iter().enumerate() {
            let wv: [v128; 4] = core::array::from_fn(|u| load8(&w2[u]));
            unroll!(p in 0..P => {
                if let Some(x) = a[p].get(2 * i..2 * i + 2) {
                    let b0 = i32x4_splat(pair(&x[0]));
                    let b1 = i32x4_splat(pair(&x[1]));
                    s[p][0] = madd(madd(s[p][0], b0, wv[0]), b1, wv[2]);
                    s[p][1] = madd(madd(s[p][1], b0, wv[1]), b1, wv[3]);
                } else {
                    debug_assert!(false, "two input pairs per two weight pairs");
                }
            });
        }
        for (k, wk) in w.chunks_exact(2).enumerate().skip(2 * w2.len()) {
            let (w0, w1) = (load8(&wk[0]), load8(&wk[1]));
            unroll!(p in 0..P => {
                if let Some(x) = a[p].get(k) {
                    let x = i32x4_splat(pair(x));
                    s[p][0] = madd(s[p][0], x, w0);
                    s[p][1] = madd(s[p][1], x, w1);
                } else {
                    debug_assert!(false, "an input pair per weight pair");
                }
            });
        }
    }
    s
}

/// The 4x4 transpose of the `i32` lanes of `r` (row `i` is vector `i`).
#[inline(always)]
fn transpose4(r: [v128; 4]) -> [v128; 4] {
    let t0 = i32x4_shuffle::<0, 4, 1, 5>(r[0], r[1]);
    let t1 = i32x4_shuffle::<2, 6, 3, 7>(r[0], r[1]);
    let t2 = i32x4_shuffle::<0, 4, 1, 5>(r[2], r[3]);
    let t3 = i32x4_shuffle::<2, 6, 3, 7>(r[2], r[3]);
    [
        i64x2_shuffle::<0, 2>(t0, t2),
        i64x2_shuffle::<1, 3>(t0, t2),
        i64x2_shuffle::<0, 2>(t1, t3),
        i64x2_shuffle::<1, 3>(t1, t3),
    ]
}

/// One panel's requantization parameters as vectors ([`requant_panel`]), made once per panel
/// from its 8 channels' [`RowParams`] and the output range: per side (0 for `x >= 0`, 1 for
/// `x < 0`) and channel the multiplier and the shift. With every shift at least 32 and no
/// multiplier negative (valid blobs: multipliers about `2^30`, scales below one) the
/// rounding is [`super::int8::requantize_shifted`]'s, in 32-bit lanes: one shift per side of
/// the product's word `x m >> 31`. Otherwise the rounding shift `(p + 2^(n-1)) >> n` is
/// rewritten as the x86-64 kernel does, `((p + 2^62 + 2^(n-1)) >>> n) - 2^(62-n)` (the sum is
/// in `[0, 2^64)`, so the logical shift of it is the floor: engines have no 64-bit arithmetic
/// shift on x86-64 before AVX-512).
#[derive(Clone, Copy, Debug)]
pub struct PanelRequant {
    /// The channels' parameters (the scalar requantization of single positions).
    pub rows: [RowParams; 8],
    bias: [v128; 8],
    m: [[v128; 8]; 2],
    add: [[v128; 8]; 2],
    sub: [[v128; 8]; 2],
    shift: [[u32; 8]; 2],
    /// The range as 64-bit lanes, and as 32-bit lanes when it fits.
    lo: v128,
    hi: v128,
    lo32: v128,
    hi32: v128,
    /// Some channel's negative side differs from its positive one (LeakyReLU).
    sided: bool,
    /// Every shift is at least 32 and no multiplier negative, and the range fits `i32`: the
    /// rounding in 32-bit lanes ([`requant_lanes`]).
    short: bool,
    /// Every bias is small enough that no accumulator ([`ACC_BOUND`]) plus it overflows: the
    /// bias add needs no saturation.
    small_bias: bool,
    /// The range fits `i16`: the results narrow to 16 bits exactly.
    fits16: bool,
}

impl PanelRequant {
    /// From the panel's channels' parameters and the output range `lo..=hi`
    /// ([`super::int8::Requant::range`]); `n` is clamped to `1..=62` as the scalar path does.
    pub fn new(params: &[RowParams; 8], (lo, hi): (i64, i64)) -> PanelRequant {
        let mut r = PanelRequant {
            rows: *params,
            bias: [zero(); 8],
            m: [[zero(); 8]; 2],
            add: [[zero(); 8]; 2],
            sub: [[zero(); 8]; 2],
            shift: [[0; 8]; 2],
            lo: i64x2_splat(lo),
            hi: i64x2_splat(hi),
            lo32: i32x4_splat(lo as i32),
            hi32: i32x4_splat(hi as i32),
            sided: false,
            small_bias: true,
            short: i32::try_from(lo).is_ok() && i32::try_from(hi).is_ok(),
            fits16: i16::try_from(lo).is_ok() && i16::try_from(hi).is_ok(),
        };
        for (j, rp) in params.iter().enumerate() {
            let neg = rp.neg.unwrap_or(rp.pos);
            r.sided |= neg != rp.pos;
            r.bias[j] = i32x4_splat(rp.bias);
            r.small_bias &= rp.bias.unsigned_abs() <= (i32::MAX - ACC_BOUND) as u32;
            for (side, (m, n)) in [rp.pos, neg].into_iter().enumerate() {
                let n = n.clamp(1, 62) as u32;
                r.m[side][j] = i32x4_splat(m);
                r.add[side][j] = i64x2_splat((1i64 << 62).wrapping_add(1i64 << (n - 1)));
                r.sub[side][j] = i64x2_splat(1i64 << (62 - n));
                r.shift[side][j] = n;
                r.short &= n >= 32 && m >= 0;
            }
        }
        r
    }
}

/// Side `side`'s rounding shift of channel `j`'s products `p` (lanes 0-1 and 2-3 of `x m`),
/// clamped to the range, as `i32` lanes.
#[inline(always)]
fn round_shift(p: [v128; 2], q: &PanelRequant, side: usize, j: usize) -> v128 {
    let (add, sub, n) = (q.add[side][j], q.sub[side][j], q.shift[side][j]);
    let [a, b] = p.map(|p| i64x2_sub(u64x2_shr(i64x2_add(p, add), n), sub));
    let clamp = |v: v128| {
        let v = v128_bitselect(q.lo, v, i64x2_lt(v, q.lo));
        v128_bitselect(q.hi, v, i64x2_gt(v, q.hi))
    };
    i32x4_shuffle::<0, 2, 4, 6>(clamp(a), clamp(b))
}

/// Channel `j`'s requantization ([`RowParams::apply`]) of four accumulators: the saturating
/// bias add, the side's multiplier per lane, the exact 64-bit products
/// (`i64x2.extmul_*_i32x4_s`), each side's rounding shift (one shift for all lanes: the
/// channel's), the lanes picked by side. In the short case ([`PanelRequant`]) the shifts
/// are of the four words `q = x m >> 31` (the high words of `2 x m`, which fits: `m >= 0`),
/// and the rounding `(q >> s >> 1) + (q >> s & 1)`, as [`super::int8::requantize_shifted`].
#[inline(always)]
fn requant_lanes(acc: v128, q: &PanelRequant, j: usize) -> v128 {
    let b = q.bias[j];
    let s = i32x4_add(acc, b);
    // Saturating add: on overflow (acc and bias of one sign, the sum of the other) the bound
    // of acc's sign.
    let x = if q.small_bias {
        s
    } else {
        let over = i32x4_shr(v128_and(v128_xor(s, acc), v128_xor(s, b)), 31);
        let bound = v128_xor(i32x4_shr(acc, 31), i32x4_splat(i32::MAX));
        v128_bitselect(bound, s, over)
    };
    let negative = i32x4_shr(x, 31);
    let m = if q.sided {
        v128_bitselect(q.m[1][j], q.m[0][j], negative)
    } else {
        q.m[0][j]
    };
    let p = [i64x2_extmul_low_i32x4(x, m), i64x2_extmul_high_i32x4(x, m)];
    if q.short {
        let [a, b] = p.map(|p| i64x2_add(p, p));
        let w = i32x4_shuffle::<1, 3, 5, 7>(a, b);
        let shift = |side: usize| i32x4_shr(w, q.shift[side][j] - 32);
        let v = if q.sided {
            v128_bitselect(shift(1), shift(0), negative)
        } else {
            shift(0)
        };
        let r = i32x4_add(i32x4_shr(v, 1), v128_and(v, i32x4_splat(1)));
        return i32x4_min(i32x4_max(r, q.lo32), q.hi32);
    }
    let pos = round_shift(p, q, 0, j);
    if q.sided {
        v128_bitselect(round_shift(p, q, 1, j), pos, negative)
    } else {
        pos
    }
}

/// The largest accumulator of an int8 layer in magnitude: at most 65,536 products (the
/// parser's limit on an int8 layer's reduction) of inputs `|q - z| <= 255` and weights
/// `|w| <= 128`.
pub(crate) const ACC_BOUND: i32 = (crate::model::MAX_INT8_REDUCTION * 255 * 128) as i32;

/// The requantized outputs (`q - z`, or a final layer's 16-bit values) of `P <= 4` positions'
/// panel sums ([`panel_sums`], each within `±ACC_BOUND`) for the panel's 8 channels:
/// [`RowParams::apply`] of every sum, through [`requant4`] (positions past 4 are left zero).
#[inline(always)]
pub fn requant_panel<const P: usize>(sums: &[[v128; 2]; P], q: &PanelRequant) -> [[i16; 8]; P] {
    let padded = core::array::from_fn(|p| sums.get(p).copied().unwrap_or([zero(); 2]));
    let r = requant4(&padded, q);
    core::array::from_fn(|p| r.get(p).copied().unwrap_or_default())
}

/// The 8 `i16` lanes of a vector.
#[inline(always)]
fn lanes16(v: v128) -> [i16; 8] {
    [
        i16x8_extract_lane::<0>(v),
        i16x8_extract_lane::<1>(v),
        i16x8_extract_lane::<2>(v),
        i16x8_extract_lane::<3>(v),
        i16x8_extract_lane::<4>(v),
        i16x8_extract_lane::<5>(v),
        i16x8_extract_lane::<6>(v),
        i16x8_extract_lane::<7>(v),
    ]
}

/// [`requant_panel`] of 4 positions: each channel's accumulators across the positions in one
/// vector (a transpose), requantized with the channel's one shift ([`requant_lanes`]), then
/// back to 8 channels per position, narrowed to 16 bits (exact: the range fits; otherwise
/// the scalar path's `as i16`, lane by lane). (Out of line: one copy for the blocks of 2 and
/// 4 positions.)
#[inline(never)]
fn requant4(sums: &[[v128; 2]; 4], q: &PanelRequant) -> [[i16; 8]; 4] {
    let c03 = transpose4(sums.map(|s| s[0]));
    let c47 = transpose4(sums.map(|s| s[1]));
    let r: [v128; 8] = core::array::from_fn(|j| {
        let acc = if j < 4 { c03[j % 4] } else { c47[j % 4] };
        requant_lanes(acc, q, j)
    });
    if q.fits16 {
        // Channel pairs narrowed (channel 2 k in lanes 0-3, 2 k + 1 in 4-7, by position),
        // then each position's 8 channels gathered.
        // (Written out: as a `map` over `0..4` LLVM's low unroll threshold keeps a loop.)
        let [a, b, c, d] = [
            i16x8_narrow_i32x4(r[0], r[1]),
            i16x8_narrow_i32x4(r[2], r[3]),
            i16x8_narrow_i32x4(r[4], r[5]),
            i16x8_narrow_i32x4(r[6], r[7]),
        ];
        let t0 = i16x8_shuffle::<0, 4, 8, 12, 1, 5, 9, 13>(a, b);
        let t1 = i16x8_shuffle::<2, 6, 10, 14, 3, 7, 11, 15>(a, b);
        let u0 = i16x8_shuffle::<0, 4, 8, 12, 1, 5, 9, 13>(c, d);
        let u1 = i16x8_shuffle::<2, 6, 10, 14, 3, 7, 11, 15>(c, d);
        return [
            i64x2_shuffle::<0, 2>(t0, u0),
            i64x2_shuffle::<1, 3>(t0, u0),
            i64x2_shuffle::<0, 2>(t1, u1),
            i64x2_shuffle::<1, 3>(t1, u1),
        ]
        .map(lanes16);
    }
    let mut out = [[0i16; 8]; 4];
    for (j, &v) in r.iter().enumerate() {
        for (o, &x) in out.iter_mut().zip(lanes(v).iter()) {
            if let Some(o) = o.get_mut(j) {
                *o = x as i16;
            }
        }
    }
    out
}

/// The planar occupancy kernel's group of `N` vectors of 8 outputs in int8
/// ([`super::planar`]): exact `i32` sums, one weight pair splatted and multiplied with the
/// input pairs of 8 outputs (two `dot_i16x8`s) per channel pair and tap.
#[inline(always)]
pub fn planar_group_i16<const N: usize>(
    rows: &[&[i16]; 9],
    weight: &[i16],
    line: usize,
    cp: usize,
    x0: usize,
) -> [[i32; 8]; N] {
    let mut s = [[zero(); 2]; N];
    super::planar::taps_i16::<N>(rows, weight, line, cp, x0, |w, x| {
        let w = i32x4_splat(pair(&w));
        let x = x.as_chunks::<8>().0;
        unroll!(n in 0..N => {
            if let Some([x0, x1]) = x.get(2 * n..2 * n + 2) {
                s[n][0] = madd(s[n][0], load8(x0), w);
                s[n][1] = madd(s[n][1], load8(x1), w);
            }
        });
    });
    s.map(|v| {
        let (lo, hi) = (lanes(v[0]), lanes(v[1]));
        [lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]]
    })
}
