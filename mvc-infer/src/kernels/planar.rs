//! The occupancy convolution (3x3x3, padding 1, one output channel) computed along x.
//!
//! With one output channel there is no panel of channels to share an input value, so the
//! channels-last kernels reduce 27 taps x `cp` channels per voxel into lanes and then sum
//! the lanes (a third of the f32 shape time before this module). Here the streamed ring
//! holds its slices *planar*: each row `[x][c]` of a slice is rewritten in place
//! ([`to_planar_f32`], [`to_planar_i16`]) as one line per channel (f32: `[c][x + 1]`; int8:
//! one line per channel pair, `[c / 2][x + 1][c % 2]`, the operand order of `pmaddwd`)
//! with a zero on each side, so that the inputs of `size` consecutive outputs for one tap
//! and channel are contiguous. A row of outputs is then a sum of `27 cp` scaled lines
//! ([`row_f32`], [`row_i16`]), vectorised along x with no horizontal sums.
//!
//! f32 summation order, for each output voxel: over the nine input rows `(dz, dy)` in order
//! (rows outside the volume skipped), over the channels `c`, over `dx`: `s += w * x`
//! (fused on x86-64 builds with FMA), then `bias + s`. int8 sums are exact.

/// Most values in a slice row (`size * cp`) for which slices are made planar (the in-place
/// rewrite keeps one row on the stack).
pub const ROW_MAX: usize = 512;

/// Whether a one-channel 3x3x3 convolution over `size^3 x cp` inputs runs planar: rows of
/// at most [`ROW_MAX`] values, `size` a multiple of 8 (whole vectors of outputs) and `cp`
/// even (whole channel pairs).
pub const fn usable(size: usize, cp: usize) -> bool {
    size > 0 && size.is_multiple_of(8) && cp > 0 && cp.is_multiple_of(2) && size * cp <= ROW_MAX
}

/// The values of one planar line group (a row): `cp` lines of `size + 2`.
pub const fn row_len(size: usize, cp: usize) -> usize {
    cp * (size + 2)
}

/// The values of one planar slice: `size` rows.
pub const fn slice_len(size: usize, cp: usize) -> usize {
    size * row_len(size, cp)
}

/// Rewrites the `size x size x cp` channels-last slice at the start of `slot` (which holds
/// at least [`slice_len`] values) as planar rows, `row(src, dst)` rewriting one row; the two
/// border values of every line are zero. Rows are moved last to first (a planar row is
/// longer than a channels-last one, so row `y` moves onto rows already moved) through one
/// row on the stack.
fn to_planar<T: Copy + Default>(
    slot: &mut [T],
    size: usize,
    cp: usize,
    row: impl Fn(&[T], &mut [T]),
) {
    let (len, prow) = (size * cp, row_len(size, cp));
    if !usable(size, cp) || slot.len() < slice_len(size, cp) {
        return;
    }
    let mut tmp = [T::default(); ROW_MAX];
    debug_assert!(len <= ROW_MAX, "a usable planar row fits the stack row");
    let Some(tmp) = tmp.get_mut(..len) else {
        return;
    };
    for y in (0..size).rev() {
        debug_assert!(
            (y + 1) * len.max(prow) <= slot.len(),
            "channels-last and planar rows inside the slot"
        );
        if let Some(src) = slot.get(y * len..(y + 1) * len) {
            tmp.copy_from_slice(src);
        }
        if let Some(dst) = slot.get_mut(y * prow..(y + 1) * prow) {
            row(tmp, dst);
        }
    }
}

/// The in-place planar rewrite for f32: line `c` of a row is `[0, x_0, .., x_{size-1}, 0]`.
pub fn to_planar_f32(slot: &mut [f32], size: usize, cp: usize) {
    to_planar(slot, size, cp, |src, dst| {
        for (c, line) in dst.chunks_exact_mut(size + 2).enumerate() {
            let (first, rest) = line.split_at_mut(1);
            let (mid, last) = rest.split_at_mut(size);
            first[0] = 0.0;
            last[0] = 0.0;
            for (d, px) in mid.iter_mut().zip(src.chunks_exact(cp)) {
                *d = px[c];
            }
        }
    });
}

/// The in-place planar rewrite for int8: line `c / 2` of a row holds the pairs `(x_c, x_{c+1})` of
/// `x = -1 ..= size` (the first and last pairs zero).
pub fn to_planar_i16(slot: &mut [i16], size: usize, cp: usize) {
    to_planar(slot, size, cp, |src, dst| {
        // (Checked splits and reads: no panic path, the lines are whole by construction.)
        // (`max(1)`: `2 (size + 2)` is never 0 for a real size, but could wrap to it; a zero
        // chunk size would be a panic path.)
        for (q, line) in dst.chunks_exact_mut((2 * (size + 2)).max(1)).enumerate() {
            debug_assert!(line.len() == 2 * size + 4, "whole planar lines");
            let Some((first, rest)) = line.split_at_mut_checked(2) else {
                continue;
            };
            let Some((mid, last)) = rest.split_at_mut_checked(2 * size) else {
                continue;
            };
            first.fill(0);
            last.fill(0);
            for (d, px) in mid.chunks_exact_mut(2).zip(src.chunks_exact(cp.max(1))) {
                debug_assert!(2 * q + 2 <= px.len(), "channel pair inside the pixel");
                let pair = px.get(2 * q..2 * q + 2).unwrap_or(&[]);
                d.iter_mut().zip(pair).for_each(|(d, &v)| *d = v);
            }
        }
    });
}

/// Calls `$f::<N>` for the `N` (1 to 4) equal to the runtime `$n`.
macro_rules! with_chunks {
    ($n:expr, $f:ident, $($arg:expr),*) => {
        match $n {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            _ => $f::<4>($($arg),*),
        }
    };
}

/// One output row of the occupancy convolution in f32 (pre-activation, bias added): `rows[t]`
/// is the planar input row `(dz, dy)` for `t = 3 dz + dy` (empty outside the volume),
/// `weight` the layer's weight row. Writes `out[..size]`, in groups of up to 32 outputs
/// (four independent vectors of sums, to hide the latency of each chain).
pub fn row_f32(
    rows: &[&[f32]; 9],
    weight: &[u8],
    bias: f32,
    size: usize,
    cp: usize,
    out: &mut [f32],
) {
    debug_assert!(size <= out.len(), "planar f32 row inside the output");
    let Some(out) = out.get_mut(..size) else {
        return;
    };
    for (g, o) in out.chunks_mut(32).enumerate() {
        with_chunks!(
            o.len() / 8,
            group_f32,
            rows,
            weight,
            bias,
            size,
            cp,
            32 * g,
            o
        );
    }
}

/// `N` vectors of 8 outputs from `x0` of [`row_f32`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn group_f32<const N: usize>(
    rows: &[&[f32]; 9],
    weight: &[u8],
    bias: f32,
    size: usize,
    cp: usize,
    x0: usize,
    out: &mut [f32],
) {
    let line = size + 2;
    #[cfg(mvc_fma)]
    let s = super::x86::planar_group_f32::<N>(rows, weight, line, cp, x0);
    #[cfg(not(mvc_fma))]
    let s = portable_group_f32::<N>(rows, weight, line, cp, x0);
    for (o, v) in out.iter_mut().zip(s.as_flattened()) {
        *o = bias + v;
    }
}

/// One output row of the occupancy convolution in int8, as exact `i32` sums (bias not
/// added): `rows[t]` as in [`row_f32`] but in pairs ([`to_planar_i16`]), `weight` the
/// staged `i16` row. Writes `out[..size]`.
pub fn row_i16(rows: &[&[i16]; 9], weight: &[i16], size: usize, cp: usize, out: &mut [i32]) {
    debug_assert!(size <= out.len(), "planar int8 row inside the output");
    let Some(out) = out.get_mut(..size) else {
        return;
    };
    for (g, o) in out.chunks_mut(32).enumerate() {
        if cfg!(all(target_arch = "wasm32", target_feature = "simd128")) {
            // Groups of 4 vectors, the rest one at a time (each output's sum is the same in
            // any group): two group sizes of code instead of four, 1.5 KB less module.
            if o.len() == 32 {
                group_i16::<4>(rows, weight, size, cp, 32 * g, o);
            } else {
                for (h, o) in o.chunks_mut(8).enumerate() {
                    group_i16::<1>(rows, weight, size, cp, 32 * g + 8 * h, o);
                }
            }
        } else {
            with_chunks!(o.len() / 8, group_i16, rows, weight, size, cp, 32 * g, o);
        }
    }
}

/// `N` vectors of 8 outputs from `x0` of [`row_i16`].
#[inline(always)]
fn group_i16<const N: usize>(
    rows: &[&[i16]; 9],
    weight: &[i16],
    size: usize,
    cp: usize,
    x0: usize,
    out: &mut [i32],
) {
    let line = 2 * (size + 2);
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    let s = super::x86::planar_group_i16::<N>(rows, weight, line, cp, x0);
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    let s = super::wasm::planar_group_i16::<N>(rows, weight, line, cp, x0);
    #[cfg(not(any(
        all(target_arch = "x86_64", target_feature = "avx2"),
        all(target_arch = "wasm32", target_feature = "simd128")
    )))]
    let s = portable_group_i16::<N>(rows, weight, line, cp, x0);
    for (o, v) in out.iter_mut().zip(s.as_flattened()) {
        *o = *v;
    }
}

/// [`row_i16`] through the portable group only (what the SIMD groups must equal bit for bit;
/// [`super::check`]).
pub(super) fn row_i16_portable(
    rows: &[&[i16]; 9],
    weight: &[i16],
    size: usize,
    cp: usize,
    out: &mut [i32],
) {
    debug_assert!(size <= out.len(), "planar int8 row inside the output");
    let Some(out) = out.get_mut(..size) else {
        return;
    };
    for (g, o) in out.chunks_mut(32).enumerate() {
        with_chunks!(
            o.len() / 8,
            portable_row_group,
            rows,
            weight,
            size,
            cp,
            32 * g,
            o
        );
    }
}

/// `N` vectors of 8 outputs from `x0` of [`row_i16_portable`].
#[inline(always)]
fn portable_row_group<const N: usize>(
    rows: &[&[i16]; 9],
    weight: &[i16],
    size: usize,
    cp: usize,
    x0: usize,
    out: &mut [i32],
) {
    let s = portable_group_i16::<N>(rows, weight, 2 * (size + 2), cp, x0);
    for (o, v) in out.iter_mut().zip(s.as_flattened()) {
        *o = *v;
    }
}

/// The order of an f32 group's sums: for each of the nine input rows `t = 3 dz + dy` (empty
/// rows skipped), each channel `c` and each tap `dx`, `step(w, x)` with the tap's weight and
/// the `8 N` inputs under the group's outputs (vector `n`'s are `x[8 n..8 n + 8]`).
#[inline(always)]
pub(super) fn taps_f32<const N: usize>(
    rows: &[&[f32]; 9],
    weight: &[u8],
    line: usize,
    cp: usize,
    x0: usize,
    mut step: impl FnMut(f32, &[f32]),
) {
    for (t, row) in rows.iter().enumerate() {
        debug_assert!(
            row.is_empty() || cp * line <= row.len(),
            "a planar f32 input row is empty or whole"
        );
        let Some(row) = row.get(..cp * line) else {
            continue;
        };
        for (c, l) in row.chunks_exact(line).enumerate() {
            debug_assert!(
                x0 + 8 * N + 2 <= l.len(),
                "f32 output group inside the line"
            );
            let Some(l) = l.get(x0..x0 + 8 * N + 2) else {
                continue;
            };
            for dx in 0..3 {
                let i = 4 * ((t * 3 + dx) * cp + c);
                debug_assert!(i + 4 <= weight.len(), "f32 planar tap inside the weights");
                if let Some(&[b0, b1, b2, b3]) = weight.get(i..i + 4) {
                    step(f32::from_le_bytes([b0, b1, b2, b3]), &l[dx..dx + 8 * N]);
                }
            }
        }
    }
}

/// [`taps_f32`] for int8: each channel pair `q` and tap `dx`, `step(w, x)` with the tap's
/// weight pair and the `8 N` input pairs under the group's outputs (vector `n`'s are
/// `x[16 n..16 n + 16]`).
#[inline(always)]
pub(super) fn taps_i16<const N: usize>(
    rows: &[&[i16]; 9],
    weight: &[i16],
    line: usize,
    cp: usize,
    x0: usize,
    mut step: impl FnMut([i16; 2], &[i16]),
) {
    for (t, row) in rows.iter().enumerate() {
        debug_assert!(
            row.is_empty() || cp / 2 * line <= row.len(),
            "a planar int8 input row is empty or whole"
        );
        let Some(row) = row.get(..cp / 2 * line) else {
            continue;
        };
        for (q, l) in row.chunks_exact(line).enumerate() {
            debug_assert!(
                2 * x0 + 16 * N + 4 <= l.len(),
                "int8 output group inside the line"
            );
            let Some(l) = l.get(2 * x0..2 * x0 + 16 * N + 4) else {
                continue;
            };
            for dx in 0..3 {
                let i = (t * 3 + dx) * cp + 2 * q;
                debug_assert!(i + 2 <= weight.len(), "int8 planar tap inside the weights");
                if let Some(&[w0, w1]) = weight.get(i..i + 2) {
                    step([w0, w1], &l[2 * dx..2 * dx + 16 * N]);
                }
            }
        }
    }
}

/// The portable form of the f32 group: `s += w x` per lane, in [`taps_f32`]'s order.
#[cfg(not(mvc_fma))]
#[inline(always)]
fn portable_group_f32<const N: usize>(
    rows: &[&[f32]; 9],
    weight: &[u8],
    line: usize,
    cp: usize,
    x0: usize,
) -> [[f32; 8]; N] {
    let mut s = [[0.0f32; 8]; N];
    taps_f32::<N>(rows, weight, line, cp, x0, |w, x| {
        for (s, &x) in s.as_flattened_mut().iter_mut().zip(x) {
            *s += w * x;
        }
    });
    s
}

/// The portable form of the int8 group: exact pair products per lane.
#[inline(always)]
fn portable_group_i16<const N: usize>(
    rows: &[&[i16]; 9],
    weight: &[i16],
    line: usize,
    cp: usize,
    x0: usize,
) -> [[i32; 8]; N] {
    let mut s = [[0i32; 8]; N];
    taps_i16::<N>(rows, weight, line, cp, x0, |[w0, w1], x| {
        for (s, x) in s.as_flattened_mut().iter_mut().zip(x.chunks_exact(2)) {
            let p = i32::from(x[0]) * i32::from(w0) + i32::from(x[1]) * i32::from(w1);
            *s = s.wrapping_add(p);
        }
    });
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    /// The planar rows of `slices` (channels-last `[z][y][x][c]`), made by the in-place
    /// rewrite, and a direct 3x3x3 convolution to check the row kernels against.
    #[test]
    fn planar_rows_equal_a_direct_convolution() {
        let (size, cp) = (8usize, 4usize);
        let vol: Vec<f32> = (0..size * size * size * cp)
            .map(|i| ((i * 7919) % 101) as f32 / 50.0 - 1.0)
            .collect();
        let w: Vec<f32> = (0..27 * cp)
            .map(|i| ((i * 31) % 17) as f32 / 8.0 - 1.0)
            .collect();
        let wb: Vec<u8> = w.iter().flat_map(|v| v.to_le_bytes()).collect();
        let plane = size * size * cp;
        let planar: Vec<Vec<f32>> = (0..size)
            .map(|z| {
                let mut s = vol[z * plane..(z + 1) * plane].to_vec();
                s.resize(slice_len(size, cp), 7.0);
                to_planar_f32(&mut s, size, cp);
                s
            })
            .collect();
        let qvol: Vec<i16> = vol.iter().map(|&v| (v * 100.0) as i16).collect();
        let qw: Vec<i16> = w.iter().map(|&v| (v * 8.0) as i16).collect();
        let qplanar: Vec<Vec<i16>> = (0..size)
            .map(|z| {
                let mut s = qvol[z * plane..(z + 1) * plane].to_vec();
                s.resize(slice_len(size, cp), 7);
                to_planar_i16(&mut s, size, cp);
                s
            })
            .collect();
        let prow = row_len(size, cp);
        let at = |z: isize, y: isize, x: isize, c: usize| -> Option<usize> {
            let ok = |v: isize| v >= 0 && v < size as isize;
            (ok(z) && ok(y) && ok(x))
                .then(|| ((z as usize * size + y as usize) * size + x as usize) * cp + c)
        };
        for z in 0..size {
            for y in 0..size {
                let rows = |t: usize| -> Option<(usize, usize)> {
                    let (iz, iy) = (
                        z as isize + (t / 3) as isize - 1,
                        y as isize + (t % 3) as isize - 1,
                    );
                    (iz >= 0 && iy >= 0 && iz < size as isize && iy < size as isize)
                        .then_some((iz as usize, iy as usize))
                };
                let frows: [&[f32]; 9] = core::array::from_fn(|t| match rows(t) {
                    Some((iz, iy)) => &planar[iz][iy * prow..(iy + 1) * prow],
                    None => &[],
                });
                let qrows: [&[i16]; 9] = core::array::from_fn(|t| match rows(t) {
                    Some((iz, iy)) => &qplanar[iz][iy * prow..(iy + 1) * prow],
                    None => &[],
                });
                let mut got = [0.0f32; 8];
                row_f32(&frows, &wb, 0.5, size, cp, &mut got);
                let mut qgot = [0i32; 8];
                row_i16(&qrows, &qw, size, cp, &mut qgot);
                for x in 0..size {
                    let (mut want, mut qwant) = (0.5f64, 0i32);
                    for k in 0..27 {
                        let (dz, dy, dx) = (k / 9, (k / 3) % 3, k % 3);
                        for c in 0..cp {
                            let p = at(
                                z as isize + dz as isize - 1,
                                y as isize + dy as isize - 1,
                                x as isize + dx as isize - 1,
                                c,
                            );
                            if let Some(p) = p {
                                want += f64::from(w[k * cp + c]) * f64::from(vol[p]);
                                qwant += i32::from(qw[k * cp + c]) * i32::from(qvol[p]);
                            }
                        }
                    }
                    assert!((f64::from(got[x]) - want).abs() < 1e-4, "{z} {y} {x}");
                    assert_eq!(qgot[x], qwant, "{z} {y} {x}");
                }
            }
        }
    }
}
