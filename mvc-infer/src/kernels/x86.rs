//! The x86-64 kernels: int8 with `pmaddwd` (`_mm_madd_epi16`: eight 16-bit products summed
//! in pairs into four 32-bit lanes, `vpmaddwd` on 256-bit vectors when the build enables
//! AVX2, `-C target-cpu=x86-64-v3`), and f32 with fused multiply-adds when it enables FMA.
//!
//! Why intrinsics: LLVM does not form `pmaddwd` from safe scalar code for a register-blocked
//! loop (it widens to 32 bits and multiplies with `pmulld`, or zero-interleaves), and the
//! blocked `pmaddwd` loop measured 33 GMAC/s against 9.5 for the best scalar formulation on
//! this machine's default target (docs/INFERENCE.md); Rust never fuses `a * b + c`, and
//! `core` has no `mul_add`. Integer sums are exact, so the int8 results are the same as the
//! portable kernels' on every target.
//!
//! The kernels: [`block_i16`] (dot products of weight rows, for layers staged row after
//! row); [`panel_i16`] (an outer product: a broadcast input pair times the weight pairs of 8
//! output channels, for layers staged in panels by [`super::int8::stage_panels`], with
//! `stage_panel` doing that staging as 8x8 transposes); `requant8` (8 channels'
//! requantization at once, exactly the scalar rule); the f32 outer products with fused
//! multiply-adds: `panel_f32_fma` (one panel), `panels_f32_fma` (several panels for blocks
//! of one to three positions), `panel_f32_rgb` (the RGB layer, skipping its zero channel)
//! and `panel_narrow` (a last panel of fewer than 8 channels); the 512-bit f32 kernels in
//! [`wide`], chosen at run time; and the planar occupancy conv's groups
//! (`planar_group_f32`, `planar_group_i16`). Every f32 kernel computes each output as one
//! chain of fused multiply-adds in reduction order, so they all give the same bits.
//!
//! Why `unsafe`: calling a `#[target_feature]` function is `unsafe` unless the caller has
//! the feature in its own attribute; the feature being enabled for the whole build does not
//! count. Each call below is compiled only under `cfg(target_feature = ...)` (or the
//! `mvc_fma` / `mvc_wide` names `build.rs` gives those sets) for the feature it enables, so
//! the CPU running the code has it; the 512-bit kernels are called only with a
//! [`wide::Avx512`] token, which exists only where `cpuid` and `xgetbv` said so. Loads read
//! one vector from a reference to an array of exactly the vector's size
//! (`_mm_loadu_si128`, `_mm256_loadu_si256`, `_mm256_loadu_ps`, `_mm512_loadu_ps`: unaligned
//! loads, and the reference makes every byte valid to read); no other pointer is used. Sums
//! are read out by `transmute` of a vector into an array of the same size (every bit
//! pattern valid).
#![allow(unsafe_code)]

use super::Run;
use core::arch::x86_64::{
    __m128i, _mm_add_epi32, _mm_cvtsi128_si32, _mm_loadu_si128, _mm_madd_epi16, _mm_setzero_si128,
    _mm_shuffle_epi32,
};

#[target_feature(enable = "sse2")]
#[inline]
fn load8(x: &[i16; 8]) -> __m128i {
    // Safety: `x` is 16 readable bytes; the load needs no alignment.
    unsafe { _mm_loadu_si128(x.as_ptr().cast()) }
}

/// Sixteen `i16` in one load.
#[cfg(target_feature = "avx2")]
#[inline(always)]
fn load16(x: &[i16; 16]) -> core::arch::x86_64::__m256i {
    // Safety: the build enables AVX (implied by AVX2); `x` is 32 readable bytes and the
    // load needs no alignment.
    unsafe { core::arch::x86_64::_mm256_loadu_si256(x.as_ptr().cast()) }
}

#[target_feature(enable = "sse2")]
#[inline]
fn hsum(v: __m128i) -> i32 {
    let v = _mm_add_epi32(v, _mm_shuffle_epi32::<0b01_00_11_10>(v));
    let v = _mm_add_epi32(v, _mm_shuffle_epi32::<0b10_11_00_01>(v));
    _mm_cvtsi128_si32(v)
}

/// The run's inputs for `P` positions and weights for `C` rows, or `None` if one is out of
/// range.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn operands<'a, const P: usize, const C: usize>(
    planes: &[&'a [i16]; 3],
    r: &Run,
    stride: usize,
    rows: &[&'a [i16]; C],
) -> Option<([&'a [i16]; P], [&'a [i16]; C])> {
    let a = super::dot::inputs::<i16, P>(planes, r, stride)?;
    let mut w: [&[i16]; C] = [&[]; C];
    for (o, row) in w.iter_mut().zip(rows.iter()) {
        *o = row.get(r.weight..r.weight + r.len)?;
    }
    Some((a, w))
}

/// The scalar tail of a run, values `from..`.
#[inline(always)]
fn tail<const P: usize, const C: usize>(
    a: &[&[i16]; P],
    w: &[&[i16]; C],
    from: usize,
    t: &mut [[i32; C]; P],
) {
    for p in 0..P {
        for c in 0..C {
            debug_assert!(
                from <= a[p].len() && from <= w[c].len(),
                "run tail inside its inputs and weights"
            );
            let (x, y) = (
                a[p].get(from..).unwrap_or(&[]),
                w[c].get(from..).unwrap_or(&[]),
            );
            for (&u, &v) in x.iter().zip(y.iter()) {
                t[p][c] = t[p][c].wrapping_add(i32::from(u) * i32::from(v));
            }
        }
    }
}

#[cfg(not(target_feature = "avx2"))]
#[target_feature(enable = "sse2")]
fn block_sse2<const P: usize, const C: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    rows: [&[i16]; C],
) -> [[i32; C]; P] {
    let mut s = [[_mm_setzero_si128(); C]; P];
    let mut t = [[0i32; C]; P];
    for r in runs {
        let Some((a, w)) = operands::<P, C>(planes, r, stride, &rows) else {
            debug_assert!(
                false,
                "int8 operands: run inside its plane for every position (forward::runs_fit)"
            );
            continue;
        };
        let n = r.len / 8;
        let a8: [&[[i16; 8]]; P] = a.map(|x| x.as_chunks::<8>().0);
        let w8: [&[[i16; 8]]; C] = w.map(|x| x.as_chunks::<8>().0);
        if a8.iter().any(|x| x.len() != n) || w8.iter().any(|x| x.len() != n) {
            continue;
        }
        for i in 0..n {
            let wv: [__m128i; C] = core::array::from_fn(|c| load8(&w8[c][i]));
            for p in 0..P {
                let x = load8(&a8[p][i]);
                for c in 0..C {
                    s[p][c] = _mm_add_epi32(s[p][c], _mm_madd_epi16(x, wv[c]));
                }
            }
        }
        tail(&a, &w, 8 * n, &mut t);
    }
    core::array::from_fn(|p| core::array::from_fn(|c| hsum(s[p][c]).wrapping_add(t[p][c])))
}

#[cfg(target_feature = "avx2")]
#[target_feature(enable = "avx2")]
fn block_avx2<const P: usize, const C: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    rows: [&[i16]; C],
) -> [[i32; C]; P] {
    use core::arch::x86_64::{
        __m256i, _mm256_add_epi32, _mm256_castsi256_si128, _mm256_extracti128_si256,
        _mm256_madd_epi16, _mm256_setzero_si256,
    };
    let mut s = [[_mm256_setzero_si256(); C]; P];
    let mut h = [[_mm_setzero_si128(); C]; P];
    let mut t = [[0i32; C]; P];
    for r in runs {
        let Some((a, w)) = operands::<P, C>(planes, r, stride, &rows) else {
            debug_assert!(
                false,
                "int8 operands: run inside its plane for every position (forward::runs_fit)"
            );
            continue;
        };
        let n = r.len / 16;
        let a16: [&[[i16; 16]]; P] = a.map(|x| x.as_chunks::<16>().0);
        let w16: [&[[i16; 16]]; C] = w.map(|x| x.as_chunks::<16>().0);
        if a16.iter().any(|x| x.len() != n) || w16.iter().any(|x| x.len() != n) {
            continue;
        }
        for i in 0..n {
            let wv: [__m256i; C] = core::array::from_fn(|c| load16(&w16[c][i]));
            for p in 0..P {
                let x = load16(&a16[p][i]);
                for c in 0..C {
                    s[p][c] = _mm256_add_epi32(s[p][c], _mm256_madd_epi16(x, wv[c]));
                }
            }
        }
        let mut done = 16 * n;
        if r.len - done >= 8 {
            let a8: [Option<&[i16; 8]>; P] =
                a.map(|x| x.get(done..done + 8).and_then(|s| s.try_into().ok()));
            let w8: [Option<&[i16; 8]>; C] =
                w.map(|x| x.get(done..done + 8).and_then(|s| s.try_into().ok()));
            for p in 0..P {
                for c in 0..C {
                    if let (Some(x), Some(y)) = (a8[p], w8[c]) {
                        h[p][c] = _mm_add_epi32(h[p][c], _mm_madd_epi16(load8(x), load8(y)));
                    }
                }
            }
            done += 8;
        }
        tail(&a, &w, done, &mut t);
    }
    core::array::from_fn(|p| {
        core::array::from_fn(|c| {
            let v = s[p][c];
            let v = _mm_add_epi32(
                _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v)),
                h[p][c],
            );
            hsum(v).wrapping_add(t[p][c])
        })
    })
}

/// [`super::dot::block_i16`] on x86-64.
#[inline(always)]
pub fn block_i16<const P: usize, const C: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    rows: [&[i16]; C],
) -> [[i32; C]; P] {
    #[cfg(target_feature = "avx2")]
    {
        // Safety: compiled only when the whole build enables AVX2 (the cfg above), so the
        // CPU executing this has it.
        unsafe { block_avx2::<P, C>(planes, runs, stride, rows) }
    }
    #[cfg(not(target_feature = "avx2"))]
    {
        // Safety: SSE2 is part of the x86-64 baseline, enabled in every x86-64 build.
        unsafe { block_sse2::<P, C>(planes, runs, stride, rows) }
    }
}

/// The 32-bit value holding the input pair `(a[0], a[1])` (low half first), broadcast by
/// the outer-product kernel.
#[inline(always)]
fn pair(a: &[i16; 2]) -> i32 {
    (i32::from(a[1]) << 16) | i32::from(a[0] as u16)
}

/// The int8 outer-product kernel: `out[p][j] = sum over runs, k of input(p)[k] *
/// w[j][run.weight + k]` for `P` positions `stride` apart and the 8 rows of one staged panel
/// (`[k / 2][j][k % 2]`, [`super::int8::stage_panels`]). For each input pair it broadcasts
/// the pair of each position and multiplies it with `pmaddwd` by the 8 rows' weight pairs,
/// accumulating 8 channels per position in 32-bit lanes: no horizontal sums, each weight
/// vector serves `P` positions. Exact (wrapping) `i32` sums, so the same result as the
/// dot-product kernels. Runs outside a plane or the panel, or of odd length, are skipped
/// (activations have an even channel count, so every run is whole pairs).
#[inline(always)]
pub fn panel_i16<const P: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[i16],
) -> [[i32; 8]; P] {
    #[cfg(target_feature = "avx2")]
    {
        // Safety: compiled only when the whole build enables AVX2 (the cfg above).
        unsafe { panel_avx2::<P>(planes, runs, stride, panel) }
    }
    #[cfg(not(target_feature = "avx2"))]
    {
        // Safety: SSE2 is part of the x86-64 baseline.
        unsafe { panel_sse2::<P>(planes, runs, stride, panel) }
    }
}

/// The run's inputs for `P` positions as pairs and the panel's weight pairs, `None` if one
/// is out of range or the run has odd length.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn pair_operands<'a, const P: usize>(
    planes: &[&'a [i16]; 3],
    r: &Run,
    stride: usize,
    panel: &'a [i16],
) -> Option<([&'a [[i16; 2]]; P], &'a [[i16; 16]])> {
    if !r.len.is_multiple_of(2) || !r.weight.is_multiple_of(2) {
        return None;
    }
    let n = r.len / 2;
    let a = super::dot::inputs::<i16, P>(planes, r, stride)?.map(|x| x.as_chunks::<2>().0);
    let w = panel
        .get(8 * r.weight..8 * (r.weight + r.len))?
        .as_chunks::<16>()
        .0;
    (w.len() == n && a.iter().all(|x| x.len() == n)).then_some((a, w))
}

#[cfg(not(target_feature = "avx2"))]
#[target_feature(enable = "sse2")]
fn panel_sse2<const P: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[i16],
) -> [[i32; 8]; P] {
    use core::arch::x86_64::_mm_set1_epi32;
    let mut s = [[_mm_setzero_si128(); 2]; P];
    for r in runs {
        let Some((a, w)) = pair_operands::<P>(planes, r, stride, panel) else {
            debug_assert!(false, "int8 pair operands: even run inside plane and panel");
            continue;
        };
        for (k, wk) in w.iter().enumerate() {
            let (lo, hi) = wk.split_at(8);
            let (Ok(lo), Ok(hi)) = (<&[i16; 8]>::try_from(lo), <&[i16; 8]>::try_from(hi)) else {
                debug_assert!(false, "a weight pair row is two 8-lane halves");
                continue;
            };
            let (w0, w1) = (load8(lo), load8(hi));
            for p in 0..P {
                let x = _mm_set1_epi32(pair(&a[p][k]));
                s[p][0] = _mm_add_epi32(s[p][0], _mm_madd_epi16(x, w0));
                s[p][1] = _mm_add_epi32(s[p][1], _mm_madd_epi16(x, w1));
            }
        }
    }
    // Safety: `__m128i` and `[i32; 4]` have the same size and every bit pattern is valid.
    s.map(|v| {
        let (lo, hi) = unsafe {
            (
                core::mem::transmute::<__m128i, [i32; 4]>(v[0]),
                core::mem::transmute::<__m128i, [i32; 4]>(v[1]),
            )
        };
        [lo[0], lo[1], lo[2], lo[3], hi[0], hi[1], hi[2], hi[3]]
    })
}

#[cfg(target_feature = "avx2")]
#[target_feature(enable = "avx2")]
fn panel_avx2<const P: usize>(
    planes: &[&[i16]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[i16],
) -> [[i32; 8]; P] {
    use core::arch::x86_64::{
        __m256i, _mm256_add_epi32, _mm256_madd_epi16, _mm256_set1_epi32, _mm256_setzero_si256,
    };
    let mut s = [_mm256_setzero_si256(); P];
    // With one or two positions, four sums per position over alternating pairs keep the
    // adds independent (integer sums: the order changes nothing).
    let mut t = [[_mm256_setzero_si256(); 3]; P];
    for r in runs {
        let Some((a, w)) = pair_operands::<P>(planes, r, stride, panel) else {
            debug_assert!(false, "int8 pair operands: even run inside plane and panel");
            continue;
        };
        let mut k0 = 0;
        if P <= 2 {
            let (w4, _) = w.as_chunks::<4>();
            for (i, w4) in w4.iter().enumerate() {
                let wv: [__m256i; 4] = core::array::from_fn(|u| load16(&w4[u]));
                for p in 0..P {
                    let Some(a4) = a[p].get(4 * i..4 * i + 4) else {
                        debug_assert!(false, "four input pairs per weight quad");
                        continue;
                    };
                    let m: [__m256i; 4] = core::array::from_fn(|u| {
                        _mm256_madd_epi16(_mm256_set1_epi32(pair(&a4[u])), wv[u])
                    });
                    s[p] = _mm256_add_epi32(s[p], m[0]);
                    for u in 0..3 {
                        t[p][u] = _mm256_add_epi32(t[p][u], m[u + 1]);
                    }
                }
            }
            k0 = 4 * w4.len();
        }
        for (k, wk) in w.iter().enumerate().skip(k0) {
            let wv: __m256i = load16(wk);
            for p in 0..P {
                let x = _mm256_set1_epi32(pair(&a[p][k]));
                s[p] = _mm256_add_epi32(s[p], _mm256_madd_epi16(x, wv));
            }
        }
    }
    for (s, t) in s.iter_mut().zip(t) {
        *s = _mm256_add_epi32(_mm256_add_epi32(*s, t[0]), _mm256_add_epi32(t[1], t[2]));
    }
    // Safety: `__m256i` and `[i32; 8]` have the same size and every bit pattern is valid.
    s.map(|v| unsafe { core::mem::transmute::<__m256i, [i32; 8]>(v) })
}

/// Safe wrappers of the AVX and FMA intrinsics the f32 kernel uses, for a build that
/// enables both (the `cfg` on each; x86-64-v3 does).
#[cfg(mvc_fma)]
mod avx {
    use core::arch::x86_64::{
        __m256, _mm256_fmadd_ps, _mm256_loadu_ps, _mm256_set1_ps, _mm256_setzero_ps,
    };

    /// Eight little-endian f32 from 32 bytes, in one load.
    #[inline(always)]
    pub fn load(b: &[u8; 32]) -> __m256 {
        // Safety: the build enables AVX (the module's cfg), so the CPU running this has it;
        // `b` is 32 readable bytes (little-endian f32, as x86 stores them), and the load
        // needs no alignment.
        unsafe { _mm256_loadu_ps(b.as_ptr().cast()) }
    }

    /// Eight f32, in one load.
    #[inline(always)]
    pub fn from(a: &[f32; 8]) -> __m256 {
        // Safety: as in `load`.
        unsafe { _mm256_loadu_ps(a.as_ptr()) }
    }

    /// `x` in every lane.
    #[inline(always)]
    pub fn splat(x: f32) -> __m256 {
        // Safety: as in `load`.
        unsafe { _mm256_set1_ps(x) }
    }

    /// Zero in every lane.
    #[inline(always)]
    pub fn zero() -> __m256 {
        // Safety: as in `load`.
        unsafe { _mm256_setzero_ps() }
    }

    /// `a * b + c` in every lane, rounded once.
    #[inline(always)]
    pub fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
        // Safety: the build enables FMA (the module's cfg).
        unsafe { _mm256_fmadd_ps(a, b, c) }
    }

    /// The lanes.
    #[inline(always)]
    pub fn lanes(v: __m256) -> [f32; 8] {
        // Safety: `__m256` and `[f32; 8]` have the same size and every bit pattern is valid.
        unsafe { core::mem::transmute::<__m256, [f32; 8]>(v) }
    }
}

/// The f32 outer-product kernel ([`super::dot::panel_f32`]) with fused multiply-adds: for
/// `P` positions and a panel of `w <= 8 V` channels (rows of `w` weights per reduction index,
/// zero-filled to `8 V` lanes), `out[p][j]` is the chain `s = fma(input(p)[k], w[k][j], s)`
/// over the runs and `k` in order, starting from 0: the same bits whatever `P` and `V`.
/// Runs outside a plane or the panel are skipped.
#[cfg(mvc_fma)]
#[inline(always)]
fn panel_fma<const P: usize, const V: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[u8],
    w: usize,
) -> [[[f32; 8]; V]; P] {
    use core::arch::x86_64::__m256;
    let mut s = [[avx::zero(); V]; P];
    let full = w == 8 * V;
    for r in runs {
        let Some(a) = super::dot::inputs::<f32, P>(planes, r, stride) else {
            debug_assert!(
                false,
                "f32 panel: run inside its plane for every position (forward::runs_fit)"
            );
            continue;
        };
        let Some(wb) = panel.get(4 * w * r.weight..4 * w * (r.weight + r.len)) else {
            debug_assert!(
                false,
                "f32 panel: run inside the weight panel (the layout's reduction)"
            );
            continue;
        };
        if full {
            let (rows, _) = wb.as_chunks::<32>();
            let (rows, _) = rows.as_chunks::<V>();
            // (Always true; stated so that the loop has no bounds checks.)
            if rows.len() != r.len || a.iter().any(|x| x.len() != r.len) {
                continue;
            }
            for (k, row) in rows.iter().enumerate() {
                let wv: [__m256; V] = core::array::from_fn(|v| avx::load(&row[v]));
                for p in 0..P {
                    let x = avx::splat(a[p][k]);
                    for v in 0..V {
                        s[p][v] = avx::fma(x, wv[v], s[p][v]);
                    }
                }
            }
        } else {
            for (k, row) in wb.chunks_exact(4 * w.max(1)).enumerate() {
                let mut lanes = [[0u8; 32]; V];
                for (d, &b) in lanes.as_flattened_mut().iter_mut().zip(row) {
                    *d = b;
                }
                let wv: [__m256; V] = core::array::from_fn(|v| avx::load(&lanes[v]));
                for p in 0..P {
                    debug_assert!(k < a[p].len(), "f32 narrow panel: input as long as the run");
                    let x = avx::splat(a[p].get(k).copied().unwrap_or(0.0));
                    for v in 0..V {
                        s[p][v] = avx::fma(x, wv[v], s[p][v]);
                    }
                }
            }
        }
    }
    s.map(|p| p.map(avx::lanes))
}

/// [`panel_fma`] for a narrow panel of `N < 8` channels (a layer's last panel when its
/// channel count is not a multiple of 8: the dense layers' 100 outputs, the pose heads):
/// each reduction index's `N` weights go into the low lanes of one vector (the others
/// zero), with no copy of the row. The same chains, so the same bits.
#[cfg(mvc_fma)]
#[inline(always)]
fn panel_narrow<const P: usize, const N: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[u8],
) -> [[f32; 8]; P] {
    let mut s = [avx::zero(); P];
    for r in runs {
        let Some(a) = super::dot::inputs::<f32, P>(planes, r, stride) else {
            debug_assert!(
                false,
                "f32 panel: run inside its plane for every position (forward::runs_fit)"
            );
            continue;
        };
        let Some(wb) = panel.get(4 * N * r.weight..4 * N * (r.weight + r.len)) else {
            debug_assert!(
                false,
                "f32 panel: run inside the weight panel (the layout's reduction)"
            );
            continue;
        };
        let (w4, _) = wb.as_chunks::<4>();
        let (rows, _) = w4.as_chunks::<N>();
        // (Always true; stated so that the loop has no bounds checks.)
        if rows.len() != r.len || a.iter().any(|x| x.len() != r.len) {
            continue;
        }
        for (k, row) in rows.iter().enumerate() {
            let mut lanes = [0.0f32; 8];
            for (l, b) in lanes.iter_mut().zip(row) {
                *l = f32::from_le_bytes(*b);
            }
            let wv = avx::from(&lanes);
            for p in 0..P {
                s[p] = avx::fma(avx::splat(a[p][k]), wv, s[p]);
            }
        }
    }
    s.map(avx::lanes)
}

/// [`super::dot::panel_f32`] with fused multiply-adds, for a panel of `W` (8 or 16)
/// channels, or of `w < W` channels when `W` is 16 (the narrow last panel).
#[cfg(mvc_fma)]
#[inline(always)]
pub fn panel_f32_fma<const P: usize, const W: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[u8],
    w: usize,
) -> [[f32; W]; P] {
    let mut out = [[0.0f32; W]; P];
    if (1..8).contains(&w) {
        let d = match w {
            1 => panel_narrow::<P, 1>(planes, runs, stride, panel),
            2 => panel_narrow::<P, 2>(planes, runs, stride, panel),
            3 => panel_narrow::<P, 3>(planes, runs, stride, panel),
            4 => panel_narrow::<P, 4>(planes, runs, stride, panel),
            5 => panel_narrow::<P, 5>(planes, runs, stride, panel),
            6 => panel_narrow::<P, 6>(planes, runs, stride, panel),
            _ => panel_narrow::<P, 7>(planes, runs, stride, panel),
        };
        for (o, d) in out.iter_mut().zip(d.iter()) {
            o.iter_mut().zip(d.iter()).for_each(|(o, &v)| *o = v);
        }
    } else if W <= 8 {
        let d = panel_fma::<P, 1>(planes, runs, stride, panel, w.min(8));
        for (o, d) in out.iter_mut().zip(d.iter()) {
            o.iter_mut().zip(d[0].iter()).for_each(|(o, &v)| *o = v);
        }
    } else {
        let d = panel_fma::<P, 2>(planes, runs, stride, panel, w.min(16));
        for (o, d) in out.iter_mut().zip(d.iter()) {
            o.iter_mut()
                .zip(d.as_flattened().iter())
                .for_each(|(o, &v)| *o = v);
        }
    }
    out
}

/// The 512-bit f32 kernels, chosen at run time: a build for x86-64-v3 runs on CPUs without
/// AVX-512, so [`wide::Avx512::get`] asks the CPU (`cpuid`, `xgetbv`) once and the kernels
/// take its token as the proof that calling them is sound. They compute the same chains as
/// the 256-bit kernels (a fused multiply-add per input value, in reduction order; the
/// vector width does not change a lane's rounding), so the results have the same bits.
#[cfg(mvc_wide)]
pub mod wide {
    use super::Run;
    use core::arch::x86_64::{__m512, _mm512_fmadd_ps, _mm512_loadu_ps, _mm512_set1_ps};
    use core::sync::atomic::{AtomicBool, AtomicU8, Ordering};

    /// Proof that the CPU running this has AVX-512F enabled by the OS, and is not one whose
    /// 512-bit operations are two 256-bit halves (AMD family 0x19, Zen 4: there these kernels
    /// give no more throughput, and an earlier 16-lane kernel measured slower).
    #[derive(Clone, Copy, Debug)]
    pub struct Avx512(());

    impl Avx512 {
        /// The token, if this CPU should run the 512-bit kernels (detected once) and they
        /// are allowed ([`allow`]).
        #[inline]
        pub fn get() -> Option<Avx512> {
            static STATE: AtomicU8 = AtomicU8::new(0);
            if !ALLOWED.load(Ordering::Relaxed) {
                return None;
            }
            let on = match STATE.load(Ordering::Relaxed) {
                1 => false,
                2 => true,
                _ => {
                    let on = detect();
                    STATE.store(if on { 2 } else { 1 }, Ordering::Relaxed);
                    on
                }
            };
            on.then_some(Avx512(()))
        }
    }

    /// Whether the 512-bit kernels may be used ([`allow`]).
    static ALLOWED: AtomicBool = AtomicBool::new(true);

    /// Allows (the default) or forbids the 512-bit kernels; forbidden, the 256-bit ones run.
    pub fn allow(on: bool) {
        ALLOWED.store(on, Ordering::Relaxed);
    }

    /// Whether the 512-bit kernels run on this CPU now.
    pub fn active() -> bool {
        Avx512::get().is_some()
    }

    /// AVX-512F in `cpuid` leaf 7, `xgetbv` showing the OS saves the opmask and all 512-bit
    /// registers, and not AMD family 0x19.
    fn detect() -> bool {
        use core::arch::x86_64::{__cpuid, __cpuid_count, _xgetbv};
        let id = __cpuid(0);
        if id.eax < 7 {
            return false;
        }
        let one = __cpuid(1);
        let osxsave = one.ecx & (1 << 27) != 0;
        let avx512f = __cpuid_count(7, 0).ebx & (1 << 16) != 0;
        if !osxsave || !avx512f {
            return false;
        }
        // Safety: OSXSAVE says the OS enabled `xgetbv`; the build enables XSAVE (the cfg).
        let xcr0 = unsafe { _xgetbv(0) };
        // SSE, AVX, opmask, upper halves of ZMM0-15, ZMM16-31.
        if xcr0 & 0xE6 != 0xE6 {
            return false;
        }
        // "AuthenticAMD" in ebx, edx, ecx.
        let amd = (id.ebx, id.edx, id.ecx) == (0x6874_7541, 0x6974_6e65, 0x444d_4163);
        let base = (one.eax >> 8) & 0xF;
        let family = if base == 0xF {
            base + ((one.eax >> 20) & 0xFF)
        } else {
            base
        };
        !(amd && family == 0x19)
    }

    /// Sixteen little-endian f32 from 64 bytes, in one load.
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn load(b: &[u8; 64]) -> __m512 {
        // Safety: `b` is 64 readable bytes (little-endian f32, as x86 stores them); the load
        // needs no alignment.
        unsafe { _mm512_loadu_ps(b.as_ptr().cast()) }
    }

    // (One panel is `panels16_zmm::<P, 1>` in arithmetic, but written alone: that form
    // measured 4% slower on a whole pose, `cargo bench --bench inference`.)
    #[target_feature(enable = "avx512f")]
    fn panel16_zmm<const P: usize>(
        planes: &[&[f32]; 3],
        runs: &[Run],
        stride: usize,
        panel: &[u8],
    ) -> [[f32; 16]; P] {
        let mut s = [core::arch::x86_64::_mm512_setzero_ps(); P];
        for r in runs {
            let Some(a) = super::super::dot::inputs::<f32, P>(planes, r, stride) else {
                debug_assert!(
                    false,
                    "f32 wide panel: run inside its plane for every position (forward::runs_fit)"
                );
                continue;
            };
            let Some(wb) = panel.get(64 * r.weight..64 * (r.weight + r.len)) else {
                debug_assert!(
                    false,
                    "f32 wide panel: run inside the weight panel (the layout's reduction)"
                );
                continue;
            };
            let (rows, _) = wb.as_chunks::<64>();
            // (Always true; stated so that the loop has no bounds checks. Plain loops here
            // and below: a closure is a call that does not inline into this function.)
            let mut fits = rows.len() == r.len;
            for x in &a {
                fits &= x.len() == r.len;
            }
            if !fits {
                continue;
            }
            for (k, row) in rows.iter().enumerate() {
                let w = load(row);
                for p in 0..P {
                    s[p] = _mm512_fmadd_ps(_mm512_set1_ps(a[p][k]), w, s[p]);
                }
            }
        }
        let mut out = [[0.0f32; 16]; P];
        for p in 0..P {
            // Safety: `__m512` and `[f32; 16]` have the same size and every bit pattern is
            // valid.
            out[p] = unsafe { core::mem::transmute::<__m512, [f32; 16]>(s[p]) };
        }
        out
    }

    #[target_feature(enable = "avx512f")]
    fn panels16_zmm<const P: usize, const Q: usize>(
        planes: &[&[f32]; 3],
        runs: &[Run],
        stride: usize,
        panels: [&[u8]; Q],
    ) -> [[[f32; 16]; P]; Q] {
        let mut s = [[core::arch::x86_64::_mm512_setzero_ps(); Q]; P];
        for r in runs {
            let Some(a) = super::super::dot::inputs::<f32, P>(planes, r, stride) else {
                debug_assert!(
                    false,
                    "f32 wide panels: run inside its plane for every position (forward::runs_fit)"
                );
                continue;
            };
            let mut rows: [&[[u8; 64]]; Q] = [&[]; Q];
            let mut fits = true;
            for q in 0..Q {
                let b = panels[q].get(64 * r.weight..64 * (r.weight + r.len));
                rows[q] = b.unwrap_or(&[]).as_chunks::<64>().0;
                fits &= rows[q].len() == r.len;
            }
            for x in &a {
                fits &= x.len() == r.len;
            }
            if !fits {
                debug_assert!(false, "f32 wide panels: run inside every weight panel");
                continue;
            }
            for k in 0..r.len {
                let mut w = [core::arch::x86_64::_mm512_setzero_ps(); Q];
                for q in 0..Q {
                    w[q] = load(&rows[q][k]);
                }
                for p in 0..P {
                    let x = _mm512_set1_ps(a[p][k]);
                    for q in 0..Q {
                        s[p][q] = _mm512_fmadd_ps(x, w[q], s[p][q]);
                    }
                }
            }
        }
        let mut out = [[[0.0f32; 16]; P]; Q];
        for q in 0..Q {
            for p in 0..P {
                // Safety: `__m512` and `[f32; 16]` have the same size and every bit pattern
                // is valid.
                out[q][p] = unsafe { core::mem::transmute::<__m512, [f32; 16]>(s[p][q]) };
            }
        }
        out
    }

    /// [`super::panels_f32_fma`] in 512-bit registers, for `Q` full panels (up to 12
    /// sums in registers): the same bits.
    #[inline(always)]
    pub fn panels16<const P: usize, const Q: usize>(
        _: Avx512,
        planes: &[&[f32]; 3],
        runs: &[Run],
        stride: usize,
        panels: [&[u8]; Q],
    ) -> [[[f32; 16]; P]; Q] {
        // Safety: the token exists only where the CPU has AVX-512F ([`Avx512::get`]).
        unsafe { panels16_zmm::<P, Q>(planes, runs, stride, panels) }
    }

    /// A 512-bit register of two 8-lane halves, each eight little-endian f32 from 32 bytes
    /// or zero.
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn halves(lo: Option<&[u8; 32]>, hi: Option<&[u8; 32]>) -> __m512 {
        use core::arch::x86_64::{
            __m256, _mm256_castps_pd, _mm256_loadu_ps, _mm256_setzero_ps, _mm512_castpd_ps,
            _mm512_castps_pd, _mm512_insertf64x4, _mm512_zextps256_ps512,
        };
        let mut v: [__m256; 2] = [_mm256_setzero_ps(); 2];
        for (v, b) in v.iter_mut().zip([lo, hi]) {
            if let Some(b) = b {
                // Safety: `b` is 32 readable bytes; the load needs no alignment.
                *v = unsafe { _mm256_loadu_ps(b.as_ptr().cast()) };
            }
        }
        let [l, h] = v;
        _mm512_castpd_ps(_mm512_insertf64x4::<1>(
            _mm512_castps_pd(_mm512_zextps256_ps512(l)),
            _mm256_castps_pd(h),
        ))
    }

    /// The weights of pixel `t` of a pair, channel `c` (`rows` holds `T` taps of `CP`): the
    /// first position's tap `t` in the low half, the second's tap `t - 1` in the high half,
    /// zero where the tap does not exist. (A function, not a closure: a closure is a call
    /// that does not inline into a `#[target_feature]` function.)
    #[target_feature(enable = "avx512f")]
    #[inline]
    fn pair_weight<const T: usize, const CP: usize>(
        rows: &[[u8; 32]],
        t: usize,
        c: usize,
    ) -> __m512 {
        let lo = if t < T { rows.get(CP * t + c) } else { None };
        let hi = if t > 0 {
            rows.get(CP * (t - 1) + c)
        } else {
            None
        };
        halves(lo, hi)
    }

    // (The loops index inputs at `2 j + t`, weights by tap and channel, and sums by pair:
    // ranges say it more plainly than zipped iterators.)
    #[allow(clippy::needless_range_loop)]
    #[target_feature(enable = "avx512f")]
    fn pairs_zmm<const N: usize, const T: usize, const CP: usize, const C: usize>(
        planes: &[&[f32]; 3],
        runs: &[Run],
        panel: &[u8],
    ) -> [[f32; 16]; N] {
        use core::arch::x86_64::_mm512_setzero_ps;
        let mut s = [_mm512_setzero_ps(); N];
        for r in runs {
            let plane = planes.get(r.plane).copied().unwrap_or(&[]);
            // The run's pixels for 2N positions: pair j reads pixels 2j..2j + T + 1.
            let Some(x) = plane.get(r.input..r.input + CP * (2 * N + T - 1)) else {
                debug_assert!(
                    false,
                    "f32 pairs: run inside its plane for every position (forward::runs_fit)"
                );
                continue;
            };
            let Some(wb) = panel.get(32 * r.weight..32 * (r.weight + T * CP)) else {
                debug_assert!(
                    false,
                    "f32 pairs: run inside the weight panel (the layout's reduction)"
                );
                continue;
            };
            let (rows, _) = wb.as_chunks::<32>();
            let (px, _) = x.as_chunks::<CP>();
            if r.len != T * CP || rows.len() != T * CP || px.len() != 2 * N + T - 1 {
                continue;
            }
            // Pixel t of a pair, channel c: the first position's tap t in the low half, the
            // second's tap t - 1 in the high half, zero where the tap does not exist.
            if T <= 3 && C <= 4 {
                // Few enough to hold in registers: made once, then pair after pair.
                let mut pw = [[_mm512_setzero_ps(); 4]; 4];
                for (t, pt) in pw.iter_mut().enumerate().take(T + 1) {
                    for (c, w) in pt.iter_mut().enumerate().take(C) {
                        *w = pair_weight::<T, CP>(rows, t, c);
                    }
                }
                for j in 0..N {
                    for t in 0..T + 1 {
                        for c in 0..C {
                            s[j] =
                                _mm512_fmadd_ps(_mm512_set1_ps(px[2 * j + t][c]), pw[t][c], s[j]);
                        }
                    }
                }
            } else {
                // Made as they are needed, each serving every pair.
                for t in 0..T + 1 {
                    for c in 0..C {
                        let w = pair_weight::<T, CP>(rows, t, c);
                        for j in 0..N {
                            s[j] = _mm512_fmadd_ps(_mm512_set1_ps(px[2 * j + t][c]), w, s[j]);
                        }
                    }
                }
            }
        }
        let mut out = [[0.0f32; 16]; N];
        for j in 0..N {
            // Safety: `__m512` and `[f32; 16]` have the same size and every bit pattern is
            // valid.
            out[j] = unsafe { core::mem::transmute::<__m512, [f32; 16]>(s[j]) };
        }
        out
    }

    /// An 8-channel panel's kernel for `2 N` adjacent positions (input stride `CP`, one
    /// pixel) whose runs are `T` whole pixels of `CP` values, of which the first `C` are
    /// summed (`C < CP` only for the RGB layer, whose fourth channel is zero), in pairs: one
    /// 512-bit register holds a pair's 8 channels for both positions, and each input value,
    /// broadcast once, is multiplied by the first position's weights of its tap in the low
    /// half and the second position's (one tap less) in the high half. Each half sees its
    /// taps in order (plus exact zeros), so the bits are those of [`super::panel_f32_fma`]
    /// (and [`super::panel_f32_rgb`]); `(T + 1) C` steps per pair and run instead of
    /// `2 T C`. `out[j]` holds positions `2 j` (lanes 0-7) and `2 j + 1`. Runs of another
    /// length are skipped (the caller checks them).
    #[inline(always)]
    pub fn pairs<const N: usize, const T: usize, const CP: usize, const C: usize>(
        _: Avx512,
        planes: &[&[f32]; 3],
        runs: &[Run],
        panel: &[u8],
    ) -> [[f32; 16]; N] {
        // Safety: the token exists only where the CPU has AVX-512F ([`Avx512::get`]).
        unsafe { pairs_zmm::<N, T, CP, C>(planes, runs, panel) }
    }

    /// [`super::panel_f32_fma`] for a full 16-channel panel, one 512-bit register per
    /// position: the same bits.
    #[inline(always)]
    pub fn panel16<const P: usize>(
        _: Avx512,
        planes: &[&[f32]; 3],
        runs: &[Run],
        stride: usize,
        panel: &[u8],
    ) -> [[f32; 16]; P] {
        // Safety: the token exists only where the CPU has AVX-512F ([`Avx512::get`]).
        unsafe { panel16_zmm::<P>(planes, runs, stride, panel) }
    }
}

/// [`panel_f32_fma`] for an 8-channel panel over the RGB image (`(H, W, 4)`, its fourth
/// channel the zero padding): for adjacent positions (stride 4; others go to
/// [`panel_f32_fma`]) every run is whole pixels, and the kernel skips each pixel's fourth
/// value. With finite weights their products are zero (a zero input), and adding a
/// zero never changes a sum that starts at +0 (such a sum is never -0), so the bits are
/// those of [`panel_f32_fma`], for a quarter fewer steps.
#[cfg(mvc_fma)]
#[inline(always)]
pub fn panel_f32_rgb<const P: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    panel: &[u8],
) -> [[f32; 8]; P] {
    if stride != 4 {
        // Positions a row apart (the border columns): the general kernel, the same bits.
        return panel_f32_fma::<P, 8>(planes, runs, stride, panel, 8);
    }
    let mut s = [avx::zero(); P];
    for r in runs {
        let Some(wb) = panel.get(32 * r.weight..32 * (r.weight + r.len)) else {
            debug_assert!(
                false,
                "f32 rgb: run inside the weight panel (the layout's reduction)"
            );
            continue;
        };
        let (rows, _) = wb.as_chunks::<32>();
        let (pixels, _) = rows.as_chunks::<4>();
        if !r.len.is_multiple_of(4) || pixels.len() != r.len / 4 {
            continue;
        }
        // Adjacent positions (a row's interior): one window of pixels, read at fixed offsets
        // from one base.
        let plane = planes.get(r.plane).copied().unwrap_or(&[]);
        let Some(x) = plane.get(r.input..r.input + r.len + 4 * (P - 1)) else {
            debug_assert!(false, "f32 rgb: window inside its plane");
            continue;
        };
        let (x4, _) = x.as_chunks::<4>();
        for (i, px) in pixels.iter().enumerate() {
            let Some(win) = x4.get(i..i + P) else {
                debug_assert!(false, "f32 rgb: pixel window inside the run");
                continue;
            };
            for c in 0..3 {
                let wv = avx::load(&px[c]);
                for p in 0..P {
                    s[p] = avx::fma(avx::splat(win[p][c]), wv, s[p]);
                }
            }
        }
    }
    s.map(avx::lanes)
}

/// [`panel_f32_fma`] for `Q` full 16-channel panels at once (`panels[q]` is one panel's
/// bytes, `[k][16]`), for blocks of one to three positions: one panel alone would give them
/// only two to six independent sums, too few to cover the FMA latency, where `Q` panels
/// give `2 P Q`. The sums come out panel by panel. Every output is the same chain as in
/// [`panel_f32_fma`], so the same bits.
#[cfg(mvc_fma)]
#[inline(always)]
pub fn panels_f32_fma<const P: usize, const Q: usize>(
    planes: &[&[f32]; 3],
    runs: &[Run],
    stride: usize,
    panels: [&[u8]; Q],
) -> [[[f32; 16]; P]; Q] {
    use core::arch::x86_64::__m256;
    let mut s = [[[avx::zero(); 2]; Q]; P];
    for r in runs {
        let Some(a) = super::dot::inputs::<f32, P>(planes, r, stride) else {
            debug_assert!(
                false,
                "f32 panels: run inside its plane for every position (forward::runs_fit)"
            );
            continue;
        };
        let mut rows: [&[[[u8; 32]; 2]]; Q] = [&[]; Q];
        let fits = rows.iter_mut().zip(panels).all(|(o, p)| {
            let b = p.get(64 * r.weight..64 * (r.weight + r.len)).unwrap_or(&[]);
            *o = b.as_chunks::<32>().0.as_chunks::<2>().0;
            o.len() == r.len
        });
        debug_assert!(fits, "f32 panels: run inside every weight panel");
        // (The input lengths always match; stated so that the loop has no bounds checks.)
        if !fits || a.iter().any(|x| x.len() != r.len) {
            continue;
        }
        for k in 0..r.len {
            let wv: [[__m256; 2]; Q] =
                core::array::from_fn(|q| [avx::load(&rows[q][k][0]), avx::load(&rows[q][k][1])]);
            for p in 0..P {
                let x = avx::splat(a[p][k]);
                for q in 0..Q {
                    for v in 0..2 {
                        s[p][q][v] = avx::fma(x, wv[q][v], s[p][q][v]);
                    }
                }
            }
        }
    }
    core::array::from_fn(|q| {
        core::array::from_fn(|p| {
            let (lo, hi) = (avx::lanes(s[p][q][0]), avx::lanes(s[p][q][1]));
            core::array::from_fn(|j| if j < 8 { lo[j] } else { hi[j - 8] })
        })
    })
}

/// The planar occupancy kernel's group of `N` vectors of 8 outputs in f32
/// ([`super::planar`]): the same sums as its portable form, in registers.
#[cfg(mvc_fma)]
#[inline(always)]
pub fn planar_group_f32<const N: usize>(
    rows: &[&[f32]; 9],
    weight: &[u8],
    line: usize,
    cp: usize,
    x0: usize,
) -> [[f32; 8]; N] {
    let mut s = [avx::zero(); N];
    super::planar::taps_f32::<N>(rows, weight, line, cp, x0, |w, x| {
        let w = avx::splat(w);
        for (s, x) in s.iter_mut().zip(x.as_chunks::<8>().0) {
            *s = avx::fma(w, avx::from(x), *s);
        }
    });
    s.map(avx::lanes)
}

/// The planar occupancy kernel's group of `N` vectors of 8 outputs in int8
/// ([`super::planar`]): exact `i32` sums with one `vpmaddwd` per channel pair and tap.
#[cfg(target_feature = "avx2")]
#[inline(always)]
pub fn planar_group_i16<const N: usize>(
    rows: &[&[i16]; 9],
    weight: &[i16],
    line: usize,
    cp: usize,
    x0: usize,
) -> [[i32; 8]; N] {
    use core::arch::x86_64::{
        __m256i, _mm256_add_epi32, _mm256_madd_epi16, _mm256_set1_epi32, _mm256_setzero_si256,
    };
    // Safety: compiled only when the whole build enables AVX2; the transmute is between
    // `__m256i` and `[i32; 8]` (same size, every bit pattern valid).
    unsafe {
        let mut s = [_mm256_setzero_si256(); N];
        super::planar::taps_i16::<N>(rows, weight, line, cp, x0, |w, x| {
            let w = _mm256_set1_epi32(pair(&w));
            for (s, x) in s.iter_mut().zip(x.as_chunks::<16>().0) {
                *s = _mm256_add_epi32(*s, _mm256_madd_epi16(load16(x), w));
            }
        });
        s.map(|v| core::mem::transmute::<__m256i, [i32; 8]>(v))
    }
}

/// The requantization parameters of 8 output channels, laid out for [`requant8`]: one
/// [`super::int8::RowParams`] per lane, with the rounding and shift of
/// [`super::int8::requantize`] rewritten for a logical shift.
#[cfg(target_feature = "avx2")]
#[derive(Clone, Copy, Debug)]
pub struct Requant8 {
    bias: [i32; 8],
    /// Multipliers for `x >= 0` and `x < 0` (equal unless LeakyReLU).
    m: [[i32; 8]; 2],
    /// Per side and lane: `2^62 + 2^(n-1)`, `2^(62-n)` and `n`, lanes in the order
    /// `0, 2, 4, 6, 1, 3, 5, 7` (the even and odd halves of `pmuldq`).
    add: [[i64; 8]; 2],
    sub: [[i64; 8]; 2],
    shift: [[i64; 8]; 2],
    lo: i64,
    hi: i64,
    /// Every shift is at least 31 and no multiplier is `i32::MIN`, so every rounded product
    /// fits in `i32` (`|x m| <= 2^31 (2^31 - 1)`) and the clamp can follow the narrowing.
    narrow: bool,
    /// Some lane has a negative side (LeakyReLU) that differs from its positive one.
    sided: bool,
}

/// One lane's `(bias, (m, n), negative (m, n))`.
#[cfg(target_feature = "avx2")]
pub type LaneParams = (i32, (i32, i32), Option<(i32, i32)>);

#[cfg(target_feature = "avx2")]
impl Requant8 {
    /// From each lane's `(bias, (m, n), negative (m, n))` and the output range `lo..=hi`
    /// (`n` is clamped to `1..=62` as the scalar path does).
    pub fn new(rows: [LaneParams; 8], lo: i64, hi: i64) -> Requant8 {
        const ORDER: [usize; 8] = [0, 2, 4, 6, 1, 3, 5, 7];
        let mut r = Requant8 {
            bias: [0; 8],
            m: [[0; 8]; 2],
            add: [[0; 8]; 2],
            sub: [[0; 8]; 2],
            shift: [[0; 8]; 2],
            lo,
            hi,
            narrow: true,
            sided: false,
        };
        for (j, &(bias, pos, neg)) in rows.iter().enumerate() {
            r.bias[j] = bias;
            r.m[0][j] = pos.0;
            r.m[1][j] = neg.unwrap_or(pos).0;
            r.sided |= neg.is_some_and(|n| n != pos);
        }
        for (i, &j) in ORDER.iter().enumerate() {
            let (_, pos, neg) = rows[j];
            for (s, (m, n)) in [pos, neg.unwrap_or(pos)].into_iter().enumerate() {
                let n = n.clamp(1, 62) as u32;
                r.add[s][i] = (1i64 << 62).wrapping_add(1i64 << (n - 1));
                r.sub[s][i] = 1i64 << (62 - n);
                r.shift[s][i] = i64::from(n);
                r.narrow &= n >= 31 && m != i32::MIN;
            }
        }
        r
    }
}

/// One half (`h` 0: lanes 0, 2, 4, 6; 1: the odd lanes) of [`requant8`]: the rounding
/// shift of the 64-bit products `prod` with the side `mask` picks, then the clamp.
#[cfg(target_feature = "avx2")]
#[inline(always)]
fn requant_half(
    prod: core::arch::x86_64::__m256i,
    mask: core::arch::x86_64::__m256i,
    h: usize,
    p: &Requant8,
    lo: core::arch::x86_64::__m256i,
    hi: core::arch::x86_64::__m256i,
) -> core::arch::x86_64::__m256i {
    use core::arch::x86_64::{
        __m256i, _mm256_add_epi64, _mm256_blendv_epi8, _mm256_cmpgt_epi64, _mm256_srlv_epi64,
        _mm256_sub_epi64,
    };
    // Safety: compiled only when the whole build enables AVX2; the transmute is between
    // `[i64; 4]` and `__m256i` (same size, every bit pattern valid).
    unsafe {
        let half = |a: &[i64; 8]| {
            core::mem::transmute::<[i64; 4], __m256i>([
                a[4 * h],
                a[4 * h + 1],
                a[4 * h + 2],
                a[4 * h + 3],
            ])
        };
        let pick = |a: &[[i64; 8]; 2]| {
            if p.sided {
                _mm256_blendv_epi8(half(&a[0]), half(&a[1]), mask)
            } else {
                half(&a[0])
            }
        };
        let v = _mm256_add_epi64(prod, pick(&p.add));
        let q = _mm256_sub_epi64(_mm256_srlv_epi64(v, pick(&p.shift)), pick(&p.sub));
        if p.narrow {
            return q;
        }
        let q = _mm256_blendv_epi8(q, lo, _mm256_cmpgt_epi64(lo, q));
        _mm256_blendv_epi8(q, hi, _mm256_cmpgt_epi64(q, hi))
    }
}

/// Requantizes 8 accumulators at once, with the scalar path's exact result
/// ([`super::int8::Requant::apply_row`]): `x = acc + bias` (saturating), the side's
/// multiplier, `(x m + 2^(n-1)) >> n` computed as `((x m + 2^62 + 2^(n-1)) >>> n) - 2^(62-n)`
/// (the sum is in `[0, 2^64)`, so a logical shift of it is the floor), then clamped.
#[cfg(target_feature = "avx2")]
#[inline(always)]
pub fn requant8(acc: [i32; 8], p: &Requant8) -> [i32; 8] {
    use core::arch::x86_64::{
        __m256i, _mm256_add_epi32, _mm256_and_si256, _mm256_blend_epi32, _mm256_blendv_epi8,
        _mm256_cmpgt_epi32, _mm256_max_epi32, _mm256_min_epi32, _mm256_mul_epi32,
        _mm256_set1_epi32, _mm256_set1_epi64x, _mm256_setzero_si256, _mm256_shuffle_epi32,
        _mm256_slli_epi64, _mm256_srai_epi32, _mm256_srli_epi64, _mm256_xor_si256,
    };
    // Safety: compiled only when the whole build enables AVX2; the transmutes are between
    // `__m256i` and arrays of the same size (every bit pattern valid).
    unsafe {
        let v32 = |a: &[i32; 8]| core::mem::transmute::<[i32; 8], __m256i>(*a);
        let (a, b) = (v32(&acc), v32(&p.bias));
        // Saturating add: on overflow (a and b of one sign, the sum of the other) the bound
        // of a's sign.
        let s = _mm256_add_epi32(a, b);
        let over = _mm256_and_si256(_mm256_xor_si256(s, a), _mm256_xor_si256(s, b));
        let bound = _mm256_xor_si256(_mm256_srai_epi32::<31>(a), _mm256_set1_epi32(i32::MAX));
        let x = _mm256_blendv_epi8(s, bound, _mm256_srai_epi32::<31>(over));
        let neg = _mm256_cmpgt_epi32(_mm256_setzero_si256(), x);
        let m = if p.sided {
            _mm256_blendv_epi8(v32(&p.m[0]), v32(&p.m[1]), neg)
        } else {
            v32(&p.m[0])
        };
        // Even lanes (0, 2, 4, 6) and odd lanes, as 64-bit products with 64-bit side masks.
        let lanes = [
            (
                _mm256_mul_epi32(x, m),
                _mm256_shuffle_epi32::<0b10_10_00_00>(neg),
            ),
            (
                _mm256_mul_epi32(_mm256_srli_epi64::<32>(x), _mm256_srli_epi64::<32>(m)),
                _mm256_shuffle_epi32::<0b11_11_01_01>(neg),
            ),
        ];
        let (lo, hi) = (_mm256_set1_epi64x(p.lo), _mm256_set1_epi64x(p.hi));
        let q0 = requant_half(lanes[0].0, lanes[0].1, 0, p, lo, hi);
        let q1 = requant_half(lanes[1].0, lanes[1].1, 1, p, lo, hi);
        // Low halves back in lane order: even results in the even lanes, odd ones shifted in.
        let r = _mm256_blend_epi32::<0b1010_1010>(q0, _mm256_slli_epi64::<32>(q1));
        let r = if p.narrow {
            // (lo and hi are within i32: the stored ranges are at most 16 bits.)
            let (lo, hi) = (p.lo as i32, p.hi as i32);
            _mm256_min_epi32(
                _mm256_max_epi32(r, _mm256_set1_epi32(lo)),
                _mm256_set1_epi32(hi),
            )
        } else {
            r
        };
        core::mem::transmute::<__m256i, [i32; 8]>(r)
    }
}

#[cfg(all(test, target_feature = "avx2"))]
mod tests {
    use super::*;

    /// The 8-lane requantization equals the scalar one on edge and random inputs.
    #[test]
    fn requant8_equals_the_scalar_requantization() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let mut narrow = 0usize;
        let edges = [
            0,
            1,
            -1,
            i32::MAX,
            i32::MIN,
            1 << 30,
            -(1 << 30),
            12345,
            -54321,
        ];
        for case in 0..20_000 {
            let pick = |v: u64, wide: bool| -> i32 {
                if v.is_multiple_of(4) {
                    edges[(v / 4) as usize % edges.len()]
                } else if wide {
                    v as i32
                } else {
                    (v as i32) >> 12
                }
            };
            let rows: [LaneParams; 8] = core::array::from_fn(|_| {
                // Every fourth case has only shifts of 31 or more (the narrow path, unless a
                // multiplier is i32::MIN).
                let shift = |v: u64| {
                    if case % 4 == 1 {
                        31 + (v % 32) as i32
                    } else {
                        (v % 70) as i32 - 4
                    }
                };
                let n = shift(next());
                let (m_neg, n_neg) = (pick(next(), true), shift(next()));
                let neg = (case % 2 == 0).then_some((m_neg, n_neg));
                (pick(next(), case % 3 == 0), (pick(next(), true), n), neg)
            });
            let acc: [i32; 8] = core::array::from_fn(|_| pick(next(), case % 5 != 0));
            let (lo, hi) = if case % 7 == 0 {
                (-32768, 32767)
            } else {
                (-128 - 5, 127 - 5)
            };
            let params = Requant8::new(rows, lo, hi);
            narrow += usize::from(params.narrow);
            let got = requant8(acc, &params);
            for j in 0..8 {
                let (bias, pos, neg) = rows[j];
                let x = acc[j].saturating_add(bias);
                let (m, n) = match neg {
                    Some(mn) if x < 0 => mn,
                    _ => pos,
                };
                let r = super::super::int8::requantize(x, m, n.clamp(1, 62) as u32);
                assert_eq!(i64::from(got[j]), r.clamp(lo, hi), "case {case} lane {j}");
            }
        }
        assert!(narrow > 2000, "only {narrow} cases took the narrow path");
    }
}

/// Stages one full panel ([`super::int8::stage_panel_cols`]): `out[k]` is the `k`-th byte
/// pair of each of the 8 `rows`, widened to `i16` (pairs `8 c ..` of all rows are an 8x8
/// transpose of 16-bit units, then a sign extension). Only whole chunks of 8 pairs are
/// written; returns how many pairs were.
#[cfg(target_feature = "avx2")]
pub fn stage_panel(rows: &[&[u8]; 8], out: &mut [[i16; 16]]) -> usize {
    use core::arch::x86_64::{
        __m128i, __m256i, _mm_unpackhi_epi16, _mm_unpackhi_epi32, _mm_unpackhi_epi64,
        _mm_unpacklo_epi16, _mm_unpacklo_epi32, _mm_unpacklo_epi64, _mm256_cvtepi8_epi16,
        _mm256_storeu_si256,
    };
    let pairs = rows
        .iter()
        .map(|r| r.len() / 2)
        .min()
        .unwrap_or(0)
        .min(out.len());
    let chunks = pairs / 8;
    for c in 0..chunks {
        let Some(dst) = out.get_mut(8 * c..8 * c + 8) else {
            debug_assert!(false, "staged chunk inside the panel");
            break;
        };
        // Safety: compiled only when the whole build enables AVX2. Each load reads the 16
        // bytes of a `&[u8; 16]` and each store writes the 32 bytes of a `&mut [i16; 16]`
        // (no alignment needed).
        unsafe {
            let r: [__m128i; 8] = core::array::from_fn(|j| {
                let b: &[u8; 16] = match rows[j].get(16 * c..16 * c + 16) {
                    Some(b) => b.try_into().unwrap_or(&[0; 16]),
                    None => &[0; 16],
                };
                _mm_loadu_si128(b.as_ptr().cast())
            });
            let t = [
                _mm_unpacklo_epi16(r[0], r[1]),
                _mm_unpackhi_epi16(r[0], r[1]),
                _mm_unpacklo_epi16(r[2], r[3]),
                _mm_unpackhi_epi16(r[2], r[3]),
                _mm_unpacklo_epi16(r[4], r[5]),
                _mm_unpackhi_epi16(r[4], r[5]),
                _mm_unpacklo_epi16(r[6], r[7]),
                _mm_unpackhi_epi16(r[6], r[7]),
            ];
            let u = [
                _mm_unpacklo_epi32(t[0], t[2]),
                _mm_unpackhi_epi32(t[0], t[2]),
                _mm_unpacklo_epi32(t[1], t[3]),
                _mm_unpackhi_epi32(t[1], t[3]),
                _mm_unpacklo_epi32(t[4], t[6]),
                _mm_unpackhi_epi32(t[4], t[6]),
                _mm_unpacklo_epi32(t[5], t[7]),
                _mm_unpackhi_epi32(t[5], t[7]),
            ];
            let v = [
                _mm_unpacklo_epi64(u[0], u[4]),
                _mm_unpackhi_epi64(u[0], u[4]),
                _mm_unpacklo_epi64(u[1], u[5]),
                _mm_unpackhi_epi64(u[1], u[5]),
                _mm_unpacklo_epi64(u[2], u[6]),
                _mm_unpackhi_epi64(u[2], u[6]),
                _mm_unpacklo_epi64(u[3], u[7]),
                _mm_unpackhi_epi64(u[3], u[7]),
            ];
            for (d, v) in dst.iter_mut().zip(v) {
                let w: __m256i = _mm256_cvtepi8_epi16(v);
                _mm256_storeu_si256(d.as_mut_ptr().cast(), w);
            }
        }
    }
    8 * chunks
}

#[cfg(all(test, mvc_fma))]
mod f32_tests {
    use super::*;

    /// Values in -1..1 from a seed.
    fn values(n: usize, seed: u32) -> std::vec::Vec<f32> {
        let mut x = seed.wrapping_mul(2_654_435_761) | 1;
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                (x as f32 / u32::MAX as f32) * 2.0 - 1.0
            })
            .collect()
    }

    fn bytes(v: &[f32]) -> std::vec::Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    /// Several panels at once give the bits of one panel at a time.
    #[test]
    fn multi_panel_sums_equal_single_panel_sums() {
        let (red, stride) = (37, 5);
        let runs = [
            Run {
                plane: 0,
                input: 2,
                weight: 0,
                len: 20,
            },
            Run {
                plane: 1,
                input: 0,
                weight: 20,
                len: 17,
            },
        ];
        let p0 = values(60, 1);
        let p1 = values(60, 2);
        let planes = [&p0[..], &p1[..], &[][..]];
        fn check<const P: usize, const Q: usize>(
            planes: &[&[f32]; 3],
            runs: &[Run],
            stride: usize,
            panel: &dyn Fn(usize) -> &'static [u8],
        ) {
            let multi = panels_f32_fma::<P, Q>(planes, runs, stride, core::array::from_fn(panel));
            for (q, mq) in multi.iter().enumerate() {
                let one = panel_f32_fma::<P, 16>(planes, runs, stride, panel(q), 16);
                for (m, o) in mq.iter().zip(one.iter()) {
                    assert_eq!(m.map(f32::to_bits), o.map(f32::to_bits));
                }
            }
        }
        let w: &'static [u8] = std::vec::Vec::leak(bytes(&values(4 * 16 * red, 3)));
        let panel = move |q: usize| &w[64 * red * q..64 * red * (q + 1)];
        check::<1, 2>(&planes, &runs, stride, &panel);
        check::<1, 3>(&planes, &runs, stride, &panel);
        check::<1, 4>(&planes, &runs, stride, &panel);
        check::<2, 2>(&planes, &runs, stride, &panel);
        check::<2, 1>(&planes, &runs, stride, &panel);
    }

    /// The RGB kernel, which skips the zero fourth channel, gives the bits of the full sums,
    /// for adjacent positions and for positions a row apart.
    #[test]
    fn rgb_sums_skip_the_padding_channel_exactly() {
        // (Long enough that every position's runs are inside it, as the layer walk
        // guarantees and the kernels debug_assert.)
        let mut img = values(4 * 400, 4);
        img.iter_mut().skip(3).step_by(4).for_each(|v| *v = 0.0);
        let planes = [&img[..], &[][..], &[][..]];
        let w = bytes(&values(8 * 36, 5));
        let runs: std::vec::Vec<Run> = (0..3)
            .map(|dy| Run {
                plane: 0,
                input: 4 * 40 * dy,
                weight: 12 * dy,
                len: 12,
            })
            .chain([Run {
                plane: 0,
                input: 8,
                weight: 0,
                len: 8,
            }])
            .collect();
        for stride in [4, 160] {
            let a = panel_f32_rgb::<8>(&planes, &runs[..3], stride, &w);
            let b = panel_f32_fma::<8, 8>(&planes, &runs[..3], stride, &w, 8);
            assert_eq!(
                a.map(|p| p.map(f32::to_bits)),
                b.map(|p| p.map(f32::to_bits))
            );
            let a = panel_f32_rgb::<3>(&planes, &runs[3..], stride, &w);
            let b = panel_f32_fma::<3, 8>(&planes, &runs[3..], stride, &w, 8);
            assert_eq!(
                a.map(|p| p.map(f32::to_bits)),
                b.map(|p| p.map(f32::to_bits))
            );
            assert!(a.iter().flatten().any(|&v| v != 0.0));
        }
    }

    /// The 512-bit kernels give the 256-bit kernels' bits (where the CPU has them).
    #[cfg(mvc_wide)]
    #[test]
    fn wide_sums_equal_256_bit_sums() {
        let Some(t) = wide::Avx512::get() else {
            // No AVX-512 on this CPU: nothing to compare.
            return;
        };
        let (red, stride) = (29, 7);
        let runs = [
            Run {
                plane: 0,
                input: 1,
                weight: 0,
                len: 13,
            },
            Run {
                plane: 2,
                input: 4,
                weight: 13,
                len: 16,
            },
        ];
        let (p0, p2) = (values(120, 6), values(120, 7));
        let planes = [&p0[..], &[][..], &p2[..]];
        let w = bytes(&values(8 * 16 * red, 8));
        let panel = |q: usize| &w[64 * red * q..64 * red * (q + 1)];
        let bits = |v: &[[f32; 16]]| {
            v.iter()
                .flatten()
                .map(|x| x.to_bits())
                .collect::<std::vec::Vec<_>>()
        };
        let a = wide::panel16::<12>(t, &planes, &runs, stride, panel(0));
        let b = panel_f32_fma::<12, 16>(&planes, &runs, stride, panel(0), 16);
        assert_eq!(bits(&a), bits(&b));
        let a = wide::panels16::<2, 4>(t, &planes, &runs, stride, core::array::from_fn(panel));
        for (q, aq) in a.iter().enumerate() {
            let b = panel_f32_fma::<2, 16>(&planes, &runs, stride, panel(q), 16);
            assert_eq!(bits(aq), bits(&b));
        }
    }

    /// A narrow panel's kernel gives the bits of the general (copying) one.
    #[test]
    fn narrow_panel_sums_equal_the_general_kernel() {
        let runs = [Run {
            plane: 0,
            input: 3,
            weight: 0,
            len: 21,
        }];
        let x = values(80, 9);
        let planes = [&x[..], &[][..], &[][..]];
        for n in 1..8 {
            let w = bytes(&values(21 * n, 10 + n as u32));
            let a = panel_f32_fma::<3, 16>(&planes, &runs, 11, &w, n);
            let b = panel_fma::<3, 1>(&planes, &runs, 11, &w, n);
            for (a, b) in a.iter().zip(b.iter()) {
                let b = &b[0][..n];
                assert_eq!(
                    a[..n]
                        .iter()
                        .map(|v| v.to_bits())
                        .collect::<std::vec::Vec<_>>(),
                    b.iter().map(|v| v.to_bits()).collect::<std::vec::Vec<_>>()
                );
                assert!(a[n..].iter().all(|&v| v == 0.0));
            }
        }
    }

    /// The 512-bit pair kernel gives the bits of the 256-bit kernels: for the RGB layer
    /// (three pixels of 4 values, the fourth zero and skipped) and for a transposed conv's
    /// runs (two pixels of 16 channels).
    #[cfg(mvc_wide)]
    #[test]
    fn pairs_equal_single_positions() {
        let Some(t) = wide::Avx512::get() else {
            // No AVX-512 on this CPU: nothing to compare.
            return;
        };
        fn check<const T: usize, const CP: usize, const C: usize>(t: wide::Avx512, rgb: bool) {
            let mut img = values(CP * 40 * 3, 11);
            if rgb {
                img.iter_mut().skip(3).step_by(4).for_each(|v| *v = 0.0);
            }
            let planes = [&img[..], &[][..], &[][..]];
            let w = bytes(&values(8 * 3 * T * CP, 12));
            let runs: std::vec::Vec<Run> = (0..3)
                .map(|dy| Run {
                    plane: 0,
                    input: CP * (40 * dy + 1),
                    weight: T * CP * dy,
                    len: T * CP,
                })
                .collect();
            let pairs = wide::pairs::<8, T, CP, C>(t, &planes, &runs, &w);
            for half in 0..2 {
                let shifted = planes.map(|p| p.get(8 * CP * half..).unwrap_or(&[]));
                let one = if rgb {
                    panel_f32_rgb::<8>(&shifted, &runs, CP, &w)
                } else {
                    panel_f32_fma::<8, 8>(&shifted, &runs, CP, &w, 8)
                };
                for (i, o) in one.iter().enumerate() {
                    let q = 8 * half + i;
                    let got = &pairs[q / 2][8 * (q % 2)..8 * (q % 2) + 8];
                    assert_eq!(
                        got.iter()
                            .map(|v| v.to_bits())
                            .collect::<std::vec::Vec<_>>(),
                        o.iter().map(|v| v.to_bits()).collect::<std::vec::Vec<_>>()
                    );
                    assert!(o.iter().any(|&v| v != 0.0));
                }
            }
        }
        check::<3, 4, 3>(t, true);
        check::<2, 16, 16>(t, false);
        check::<3, 8, 8>(t, false);
    }
}
