//! The int8 kernels this build selects against the portable ones, bit for bit, on
//! pseudo-random inputs: runnable on any target (`cargo test -p mvc-infer --lib kernels`
//! natively; in Node through `mvc-wasm`'s `kernel-check` feature, `mvc-wasm/test/`), with no
//! allocation (the operands are stack arrays).

use super::dot::{block_i16, block_i16_portable};
use super::{Run, planar};

/// A xorshift32 stream.
struct Rng(u32);

impl Rng {
    fn next(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }

    /// A value in `lo..=hi`, the ends more often than chance (the extreme products).
    fn in_range(&mut self, lo: i16, hi: i16) -> i16 {
        let r = self.next();
        match r % 16 {
            0 => lo,
            1 => hi,
            _ => {
                let span = (i32::from(hi) - i32::from(lo) + 1) as u32;
                (i32::from(lo) + ((r >> 4) % span) as i32) as i16
            }
        }
    }
}

/// Activation planes (values `q - z` in `-255..=255`) of this many values each.
const PLANE: usize = 720;
/// Weight values per row (`-128..=127`).
const RED: usize = 160;
/// Positions per block.
const P: usize = 4;
/// The positions' input stride.
const STRIDE: usize = 24;

/// Compares, for `rounds` pseudo-random cases from `seed`: the dot-product block
/// (`dot::block_i16`, the kernel of layers staged row after row) against
/// `dot::block_i16_portable` for runs of every length from 0 to 68 (odd ones included); the
/// outer-product panel kernel (where the build has it, `cfg(mvc_panels)`) against the same
/// sums from the portable block; and the planar occupancy row (`planar::row_i16`) against its
/// portable group. Returns the number of differing outputs (0 when every kernel equals the
/// portable one).
pub fn simd_mismatches(seed: u32, rounds: u32) -> usize {
    let mut rng = Rng(seed | 1);
    let mut bad = 0;
    for round in 0..rounds {
        let mut planes = [[0i16; PLANE]; 3];
        for v in planes.iter_mut().flatten() {
            *v = rng.in_range(-255, 255);
        }
        let mut rows = [[0i16; RED]; 8];
        for v in rows.iter_mut().flatten() {
            *v = rng.in_range(-128, 127);
        }
        let pl = [&planes[0][..], &planes[1][..], &planes[2][..]];
        // Up to three runs; lengths cover every remainder mod 8 and mod 16.
        let len = |r: &mut Rng, even: bool| {
            let l = (r.next() % 69) as usize;
            if even { l & !1 } else { l }
        };
        for even in [false, true] {
            let mut runs = [Run::default(); 3];
            let mut w0 = 0;
            for (i, run) in runs.iter_mut().enumerate() {
                let l = if i == 0 && !even {
                    (round as usize) % 69
                } else {
                    len(&mut rng, even)
                };
                let input = (rng.next() as usize % 100) & if even { !1 } else { !0 };
                *run = Run {
                    plane: i,
                    input,
                    weight: w0,
                    len: l.min(RED - w0),
                };
                w0 += run.len;
            }
            let r8: [&[i16]; 8] = core::array::from_fn(|j| &rows[j][..]);
            let want = block_i16_portable::<P, 8>(&pl, &runs, STRIDE, r8);
            let got = block_i16::<P, 8>(&pl, &runs, STRIDE, r8);
            bad += count(&want, &got);
            let got2 = block_i16::<P, 2>(&pl, &runs, STRIDE, [r8[3], r8[5]]);
            let want2 = block_i16_portable::<P, 2>(&pl, &runs, STRIDE, [r8[3], r8[5]]);
            bad += count(&want2, &got2);
            #[cfg(mvc_panels)]
            if even {
                // The panel layout of the 8 rows: [k / 2][row][k % 2].
                let mut panel = [0i16; 8 * RED];
                for (k2, d) in panel.chunks_exact_mut(16).enumerate() {
                    for (j, row) in rows.iter().enumerate() {
                        d[2 * j] = row[2 * k2];
                        d[2 * j + 1] = row[2 * k2 + 1];
                    }
                }
                bad += count(
                    &want,
                    &super::simd::panel_i16::<P>(&pl, &runs, STRIDE, &panel),
                );
                let one = super::simd::panel_i16::<1>(&pl, &runs, STRIDE, &panel);
                bad += count(&want[..1], &one);
                bad += staging_mismatches(&rows, round);
            }
        }
        bad += planar_mismatches(&mut rng);
        #[cfg(all(target_arch = "wasm32", mvc_panels))]
        {
            bad += requant_mismatches(&mut rng, round);
        }
    }
    bad
}

/// The SIMD128 panel requantization (`wasm::requant_panel`, 2-4 positions) against
/// [`super::int8::RowParams::apply`] on the panel sums of pseudo-random inputs, with
/// pseudo-random and extreme biases, multipliers and shifts (both sides of a LeakyReLU,
/// shifts outside `1..=62`, saturating bias adds of the largest sums; every fourth round the multipliers and
/// shifts of valid blobs, which take the 32-bit rounding) and the output ranges of a hidden
/// layer (with and without ReLU) and a final layer.
#[cfg(all(target_arch = "wasm32", mvc_panels))]
fn requant_mismatches(rng: &mut Rng, round: u32) -> usize {
    use super::int8::RowParams;
    const EDGES: [i32; 8] = [0, 1, -1, i32::MAX, i32::MIN, 1 << 30, -(1 << 30), 12345];
    let value = |r: &mut Rng, wide: bool| -> i32 {
        let v = r.next();
        if v % 4 == 0 {
            EDGES[(v / 4) as usize % EDGES.len()]
        } else if wide {
            r.next() as i32
        } else {
            (r.next() as i32) >> 12
        }
    };
    // Every fourth round the parameters of valid blobs (multipliers in `[0, 2^31)`, shifts of
    // 32 and more: the 32-bit rounding), the others any pair.
    let valid = round % 4 == 1;
    let pair = |r: &mut Rng| {
        if valid {
            let m = match r.next() % 4 {
                0 => EDGES[(r.next() % 4) as usize].max(0) | ((r.next() % 2) as i32) << 30,
                _ => (r.next() >> 1) as i32,
            };
            (m.max(0), 32 + (r.next() % 35) as i32)
        } else {
            (value(r, true), (r.next() % 70) as i32 - 4)
        }
    };
    let params: [RowParams; 8] = core::array::from_fn(|_| {
        let neg = (round % 2 == 0 || valid && round % 8 == 1).then(|| pair(rng));
        RowParams::new(value(rng, round % 3 == 0), pair(rng), neg)
    });
    let (lo, hi) = match round % 3 {
        0 => (-32768, 32767),
        1 => (-128 - 5, 127 - 5),
        _ => (0, 127 + 9),
    };
    // Sums as a layer's can be (within `±ACC_BOUND`), the extremes included.
    let bound = super::simd::ACC_BOUND;
    let sums: [[i32; 8]; 4] = core::array::from_fn(|_| {
        core::array::from_fn(|_| value(rng, round % 5 != 0).clamp(-bound, bound))
    });
    let v = sums.map(|s| {
        [
            core::arch::wasm32::i32x4(s[0], s[1], s[2], s[3]),
            core::arch::wasm32::i32x4(s[4], s[5], s[6], s[7]),
        ]
    });
    let q = super::simd::PanelRequant::new(&params, (lo, hi));
    let mut bad = 0;
    let mut one = |got: &[[i16; 8]]| {
        for (s, g) in sums.iter().zip(got.iter()) {
            for ((rp, &a), &q) in params.iter().zip(s.iter()).zip(g.iter()) {
                bad += usize::from(rp.apply(a, lo, hi) != q);
            }
        }
    };
    one(&super::simd::requant_panel::<4>(&v, &q));
    let v3 = [v[0], v[1], v[2]];
    one(&super::simd::requant_panel::<3>(&v3, &q));
    let v2 = [v[0], v[1]];
    one(&super::simd::requant_panel::<2>(&v2, &q));
    bad
}

/// The panel staging of this build (`int8::stage_panel_cols`, SIMD128 on wasm, AVX2 on
/// x86-64) of the 8 `rows` as `i8` weights, with 5-8 of them present and a column range that
/// starts and ends at varying even columns, against the layout written out: `[k / 2][row][k %
/// 2]`, rows past the last present zero.
#[cfg(mvc_panels)]
fn staging_mismatches(rows: &[[i16; RED]; 8], round: u32) -> usize {
    use crate::model::{DType, Tensor};
    let mut bytes = [0u8; 8 * RED];
    for (b, &v) in bytes.iter_mut().zip(rows.iter().flatten()) {
        *b = v as i8 as u8;
    }
    let weight = Tensor {
        dtype: DType::I8,
        rows: 8,
        cols: RED,
        bytes: &bytes,
    };
    let present = 5 + round as usize % 4;
    let cols = 2 * (round as usize % 3)..RED - 2 * (round as usize % 7);
    let mut got = [0i16; 8 * RED];
    super::int8::stage_panel_cols(&weight, 0, present, cols.clone(), &mut got);
    let mut bad = 0;
    for (k2, d) in got.chunks_exact(16).take(cols.len() / 2).enumerate() {
        for (j, row) in rows.iter().enumerate() {
            for h in 0..2 {
                let want = if j < present {
                    row[cols.start + 2 * k2 + h]
                } else {
                    0
                };
                bad += usize::from(d[2 * j + h] != want);
            }
        }
    }
    bad
}

/// Outputs that differ between two blocks of sums.
fn count<const C: usize>(want: &[[i32; C]], got: &[[i32; C]]) -> usize {
    want.iter()
        .flatten()
        .zip(got.iter().flatten())
        .filter(|(a, b)| a != b)
        .count()
}

/// One planar row of 32 outputs over 8 channels (some input rows empty, as at a border).
fn planar_mismatches(rng: &mut Rng) -> usize {
    const SIZE: usize = 32;
    const CP: usize = 8;
    const ROW: usize = planar::row_len(SIZE, CP);
    let mut lines = [[0i16; ROW]; 9];
    for v in lines.iter_mut().flatten() {
        *v = rng.in_range(-255, 255);
    }
    let mut weight = [0i16; 27 * CP];
    for v in weight.iter_mut() {
        *v = rng.in_range(-128, 127);
    }
    let skip = rng.next() as usize % 9;
    let rows: [&[i16]; 9] =
        core::array::from_fn(|t| if t == skip { &[][..] } else { &lines[t][..] });
    let (mut want, mut got) = ([0i32; SIZE], [0i32; SIZE]);
    planar::row_i16_portable(&rows, &weight, SIZE, CP, &mut want);
    planar::row_i16(&rows, &weight, SIZE, CP, &mut got);
    want.iter().zip(got.iter()).filter(|(a, b)| a != b).count()
}

#[cfg(test)]
mod tests {
    #[test]
    fn selected_kernels_equal_the_portable_ones() {
        assert_eq!(super::simd_mismatches(7, 200), 0);
    }
}
