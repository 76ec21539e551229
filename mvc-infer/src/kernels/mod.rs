//! The layer kernels, f32 and int8, over channels-last activations (see
//! [`crate::model::layout`]).
//!
//! Every convolution is computed one output *plane* at a time (a row of a 2-D map, a z-slice
//! of a volume) from at most three input planes, so the decoder's last layers can stream
//! through a ring of slices ([`crate::arena`]). For one output position the reduction is a
//! handful of contiguous [`Run`]s: the input values of one tap row (`dx` taps times all
//! channels are adjacent in channels-last order) against the matching stretch of the weight
//! row. Positions of an output row whose runs are the same up to a shift (all but those
//! next to a border) are computed in blocks (up to [`BLOCK_F32`] or [`BLOCK_I16`] positions)
//! by the register-blocked microkernels in [`dot`] and, on x86-64, `x86`, reading the planes
//! in place: in f32 a panel of up to 16 output channels at a time (an outer product), in
//! int8 8-row panels on x86-64 (`pmaddwd`) and wasm32 with SIMD128, 2x2 and 4x1 `SMLAD`
//! tiles (positions x rows) on the Cortex-M4/M7 (`arm`, `cfg(mvc_dsp)`), and [`ROWS`] weight
//! rows at a time elsewhere (dot products: thumbv6m, RISC-V). The border columns are blocked down the rows (`forward::output_grid`), so
//! only corners are computed alone. [`f32`](mod@f32) and [`int8`] add the bias, the
//! requantization and the activation; [`planar`] computes the one-channel occupancy conv
//! along x; [`lut`] reads the int8 path's output nonlinearities.
//!
//! # The seam
//!
//! The layer walk (`crate::forward`) hands a backend one block of work at a time: a
//! [`Work`] (the positions: their input planes, position 0's runs, the stride between
//! positions, how many) and a [`Place`] (where their outputs go), through
//! `forward::Exec::positions` to [`f32::F32Layer::positions`] or [`int8::Int8Layer::positions`],
//! which pick the target's kernels below; `Exec::prepare` stages a block of weight rows in
//! the layout those kernels read.
//!
//! # Which backend runs where
//!
//! Chosen at compile time by the `cfg`s `mvc-infer/build.rs` sets from the target (and, for
//! the f32 512-bit kernels, at run time by the CPU); every backend computes the portable
//! kernels' exact int8 sums (checked bit for bit: [`check`], the Node and firmware digests of
//! `scripts/embed-check.sh`), so the choice changes speed, never an int8 result.
//!
//! | target | `cfg` | int8 convolutions | int8 occupancy conv | int8 dense | int8 staging | f32 |
//! |---|---|---|---|---|---|---|
//! | x86-64 (AVX2; AVX-512 at run time) | `mvc_panels`, `mvc_fma`, `mvc_wide` | 8-row `pmaddwd` panels (`x86`) | planar rows (`x86`) | panels | panels, transposed convs by parity class | 16-channel FMA panels, 512-bit where the CPU has it |
//! | wasm32 with SIMD128 | `mvc_panels` | 8-row `dot_i16x8` panels (`wasm`) | planar rows (`wasm`) | straight from the `i8` weights (`wasm::dot_i8`) | panels, by parity class | [`dot`] |
//! | thumbv7em (Cortex-M4/M7) | `mvc_dsp` | 2x2 `SMLAD` tiles; the 4-channel first layer a position's 8 channels at once (`arm`) | 4x1 `SMLAD` tiles, channels-last | straight from the `i8` weights, four rows at a time (`arm::dot_rows_i8`) | `i16` row pairs side by side (`int8::stage_pair_cols`), by parity class | [`dot`] |
//! | thumbv6m, riscv32imac, wasm32 without SIMD | none | [`ROWS`]-row dot products ([`dot`]) | the same | the same | `i16` rows, by parity class | [`dot`] |
//!
//! The memory plan follows the same two questions ([`crate::arena::COMPACT`] for wasm32,
//! [`crate::arena::INT8_PLANAR`] for the planar occupancy conv): a device's plan does not hold
//! a host's layout.

#[cfg(any(mvc_dsp, test))]
pub(crate) mod arm;
pub mod check;
pub mod dot;
pub mod f32;
pub mod int8;
pub mod lut;
pub mod planar;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub(crate) mod wasm;
#[cfg(target_arch = "x86_64")]
mod x86;
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
pub(crate) mod x86_rays;

/// The int8 SIMD kernels of this target (the outer-product panel, the planar group), where
/// it has them (`cfg(mvc_panels)`).
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
use wasm as simd;
#[cfg(target_arch = "x86_64")]
use x86 as simd;

/// Allows (the default) or forbids the f32 kernels' 512-bit registers on an x86-64 CPU
/// with AVX-512 (the kernels are chosen at run time, see `docs/INFERENCE.md`). Both kinds
/// give the same bits; this switch is for comparing them (tests, benches). It has no effect
/// where the build or the CPU has no 512-bit kernels. Returns whether they run now.
pub fn allow_avx512(allow: bool) -> bool {
    #[cfg(mvc_wide)]
    {
        x86::wide::allow(allow);
        x86::wide::active()
    }
    #[cfg(not(mvc_wide))]
    {
        let _ = allow;
        false
    }
}

/// Most output positions an f32 layer computes together (positions of an output row whose
/// runs are the same up to a shift); [`positions_per_panel`] of them at a time share each
/// loaded weight.
pub const BLOCK_F32: usize = 32;

/// Positions the f32 microkernels keep in registers for a weight panel of `w` channels:
/// about 8 vector accumulators (16 registers: SSE's 4 lanes, AVX's 8), leaving room for the
/// panel's weights and a broadcast input. Only the speed depends on it, never a result.
pub const fn positions_per_panel(w: usize) -> usize {
    let lanes = if cfg!(target_feature = "avx") { 8 } else { 4 };
    if w <= 1 {
        // The dot-product kernel: 8 lanes of partial sums per position.
        return 32 / lanes;
    }
    let p = if cfg!(mvc_fma) && w > lanes {
        6
    } else {
        8 / w.div_ceil(lanes)
    };
    if p == 0 {
        1
    } else if p > BLOCK_F32 {
        BLOCK_F32
    } else {
        p
    }
}

/// Most output positions an int8 layer computes together.
pub const BLOCK_I16: usize = 32;
/// Positions the int8 outer-product kernel keeps in registers (8 vector accumulators of
/// 32-bit sums for 8 channels: 2 SSE registers per position, or 1 AVX2 register).
pub const PANEL_POSITIONS_I16: usize = if cfg!(target_feature = "avx2") { 8 } else { 4 };
/// Output channels (weight rows) computed together (each loaded input serves them all).
pub const ROWS: usize = 2;

/// The seam between the layer walk and a backend: one block of work. `n` output positions
/// (at most [`BLOCK_F32`] or [`BLOCK_I16`]), position `p` reducing the runs `runs` shifted by
/// `p * stride` along `planes` ([`crate::forward`] finds the stretches whose positions share
/// their runs so).
#[derive(Clone, Copy, Debug)]
pub struct Work<'p, A> {
    /// The (up to three) input planes the runs read.
    pub planes: &'p [&'p [A]; 3],
    /// Position 0's runs.
    pub runs: &'p Runs,
    /// How far along its plane each next position's runs start.
    pub stride: usize,
    /// Positions.
    pub n: usize,
}

/// Where a block's outputs go: position `p`'s `cp` channels (padded) at `out[(o0 + p *
/// ostride) * cp..][..cp]`.
#[derive(Clone, Copy, Debug)]
pub struct Place {
    /// Position 0's output position.
    pub o0: usize,
    /// Output positions between consecutive positions of the block.
    pub ostride: usize,
    /// Channels per output position.
    pub cp: usize,
}

/// Most runs one output position reduces (a 3x3x3 convolution: one per `(dz, dy)`).
pub const MAX_RUNS: usize = 9;

/// One contiguous stretch of a reduction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Run {
    /// Which of the (up to three) input planes.
    pub plane: usize,
    /// Offset of the first value in that plane.
    pub input: usize,
    /// Offset of the first weight in the weight row.
    pub weight: usize,
    /// Number of values.
    pub len: usize,
}

/// The runs of one output position.
#[derive(Clone, Copy, Debug, Default)]
pub struct Runs {
    runs: [Run; MAX_RUNS],
    count: usize,
}

impl Runs {
    fn push(&mut self, r: Run) {
        debug_assert!(self.count < MAX_RUNS, "at most MAX_RUNS runs per position");
        if let Some(slot) = self.runs.get_mut(self.count) {
            *slot = r;
            self.count += 1;
        }
    }

    /// The runs.
    pub fn as_slice(&self) -> &[Run] {
        debug_assert!(self.count <= MAX_RUNS, "run count within the array");
        self.runs.get(..self.count).unwrap_or(&[])
    }

    /// The same runs with every input offset moved by `by`.
    pub fn shifted(&self, by: usize) -> Runs {
        let mut r = *self;
        let n = r.count;
        for run in r.runs.iter_mut().take(n) {
            run.input += by;
        }
        r
    }

    /// Whether `other` is these runs with every input offset moved by `by` (two positions
    /// of an output row that can share a block).
    pub fn is_shift_of(&self, other: &Runs, by: usize) -> bool {
        self.count == other.count
            && self.as_slice().iter().zip(other.as_slice()).all(|(a, b)| {
                *a == Run {
                    input: b.input + by,
                    ..*b
                }
            })
    }

    /// One run over a whole dense input.
    pub fn dense(len: usize) -> Runs {
        let mut r = Runs::default();
        r.push(Run {
            plane: 0,
            input: 0,
            weight: 0,
            len,
        });
        r
    }
}

/// The clipped range `[lo, hi]` of `centre + offsets` inside `0..size`, with the first
/// offset's index into the tap list. `first` is the input index of tap 0.
#[inline]
fn clip(first: isize, taps: usize, size: usize) -> Option<(usize, usize, usize)> {
    let lo = first.max(0);
    let hi = (first + taps as isize - 1).min(size as isize - 1);
    (lo <= hi).then(|| (lo as usize, hi as usize, (lo - first) as usize))
}

/// The runs of output pixel `(y, x)` of a 3x3 convolution (padding 1) on a `size x size` map
/// of `cp` channels, all on plane 0 (the whole map): one run per input row inside the map.
pub fn conv2d_runs(y: usize, x: usize, size: usize, cp: usize) -> Runs {
    let mut r = Runs::default();
    conv2d_runs_into(&mut r, y, x, size, cp);
    r
}

/// [`conv2d_runs`] written over `r` (the layer walk refills one `Runs` per row of outputs:
/// made and returned per position, its array was cleared and copied each time, a tenth of
/// a small layer's instructions on a Cortex-M).
#[cfg_attr(target_arch = "x86_64", inline(always))]
pub fn conv2d_runs_into(r: &mut Runs, y: usize, x: usize, size: usize, cp: usize) {
    r.count = 0;
    if let Some((lo, hi, tap0)) = clip(x as isize - 1, 3, size) {
        for dy in 0..3 {
            let iy = y as isize + dy as isize - 1;
            if iy < 0 || iy >= size as isize {
                continue;
            }
            r.push(Run {
                plane: 0,
                input: (iy as usize * size + lo) * cp,
                weight: (dy * 3 + tap0) * cp,
                len: (hi - lo + 1) * cp,
            });
        }
    }
}

/// The runs of output voxel `(y, x)` of a 3x3x3 convolution (padding 1) on slices of
/// `size x size` voxels of `cp` channels; planes 0, 1, 2 are input slices `z - 1, z, z + 1`.
pub fn conv3d_runs(y: usize, x: usize, size: usize, cp: usize, valid: [bool; 3]) -> Runs {
    let mut r = Runs::default();
    conv3d_runs_into(&mut r, y, x, size, cp, valid);
    r
}

/// [`conv3d_runs`] written over `r` (see [`conv2d_runs_into`]).
#[cfg_attr(target_arch = "x86_64", inline(always))]
pub fn conv3d_runs_into(
    r: &mut Runs,
    y: usize,
    x: usize,
    size: usize,
    cp: usize,
    valid: [bool; 3],
) {
    r.count = 0;
    let Some((lo, hi, tap0)) = clip(x as isize - 1, 3, size) else {
        return;
    };
    for (dz, &ok) in valid.iter().enumerate() {
        if !ok {
            continue;
        }
        for dy in 0..3 {
            let iy = y as isize + dy as isize - 1;
            if iy < 0 || iy >= size as isize {
                continue;
            }
            r.push(Run {
                plane: dz,
                input: (iy as usize * size + lo) * cp,
                weight: ((dz * 3 + dy) * 3 + tap0) * cp,
                len: (hi - lo + 1) * cp,
            });
        }
    }
}

/// The input slices a transposed convolution (kernel 4, stride 2, pad 1) reads for output
/// slice `oz`: `m + pz + j - 1` for `j` in 0, 1 (`oz = 2 m + pz`), `None` outside `0..size`.
pub fn transposed_planes(oz: usize, size: usize) -> [Option<usize>; 2] {
    let (m, p) = (oz / 2, oz % 2);
    [0, 1].map(|j| {
        let i = m as isize + p as isize + j as isize - 1;
        (i >= 0 && i < size as isize).then_some(i as usize)
    })
}

/// The runs of output voxel `(oy, ox)` of output slice parity `pz` of a transposed
/// convolution from slices of `size x size` voxels of `cp` channels; planes 0, 1 are the two
/// input slices of [`transposed_planes`] (`valid` says which exist).
pub fn transposed_runs(
    pz: usize,
    oy: usize,
    ox: usize,
    size: usize,
    cp: usize,
    valid: [bool; 2],
) -> Runs {
    let mut r = Runs::default();
    transposed_runs_into(&mut r, pz, oy, ox, size, cp, valid, false);
    r
}

/// [`transposed_runs`] written over `r` (see [`conv2d_runs_into`]); with `classed` the
/// weight offsets are relative to the output's parity class (its `8 cp` columns: for
/// weights staged one class at a time), not to the whole row.
#[cfg_attr(target_arch = "x86_64", inline(always))]
#[allow(clippy::too_many_arguments)]
pub fn transposed_runs_into(
    r: &mut Runs,
    pz: usize,
    oy: usize,
    ox: usize,
    size: usize,
    cp: usize,
    valid: [bool; 2],
    classed: bool,
) {
    r.count = 0;
    let (my, py) = (oy / 2, oy % 2);
    let (mx, px) = (ox / 2, ox % 2);
    let parity = if classed { 0 } else { pz * 4 + py * 2 + px };
    let Some((lo, hi, jx0)) = clip(mx as isize + px as isize - 1, 2, size) else {
        return;
    };
    for (jz, &ok) in valid.iter().enumerate() {
        if !ok {
            continue;
        }
        for jy in 0..2 {
            let iy = my as isize + py as isize + jy as isize - 1;
            if iy < 0 || iy >= size as isize {
                continue;
            }
            r.push(Run {
                plane: jz,
                input: (iy as usize * size + lo) * cp,
                weight: (parity * 8 + jz * 4 + jy * 2 + jx0) * cp,
                len: (hi - lo + 1) * cp,
            });
        }
    }
}

/// 2x2 max pooling, stride 2, of a `(size, size, cp)` map into `(size / 2, size / 2, cp)`.
/// Each output is the first of its four inputs (`(y, x)`, `(y, x + 1)`, `(y + 1, x)`,
/// `(y + 1, x + 1)`) that is greater than those before it. Only whole output rows whose
/// inputs are in `input` and which fit in `out` are written.
pub fn maxpool2d<T: Copy + PartialOrd>(input: &[T], size: usize, cp: usize, out: &mut [T]) {
    maxpool2d_rows(input, size, size, cp, out);
}

/// [`maxpool2d`] of the first `rows` rows of a map `size` pixels wide (`rows / 2` output
/// rows): a band of a map, as the int8 layer walk pools a convolution's output two rows at
/// a time.
pub fn maxpool2d_rows<T: Copy + PartialOrd>(
    input: &[T],
    rows: usize,
    size: usize,
    cp: usize,
    out: &mut [T],
) {
    let half = size / 2;
    let (row, orow) = (size * cp, half * cp);
    if cp == 0 {
        return;
    }
    debug_assert!(
        input.len() >= rows * row && out.len() >= rows / 2 * orow,
        "maxpool input and output hold the whole map"
    );
    let max = |m: T, v: T| if v > m { v } else { m };
    // Saturating: a chunk size that cannot wrap to 0 (no panic path).
    let pairs_of_rows = input.chunks_exact(row.max(1).saturating_mul(2));
    let rows_out = rows / 2;
    // Halves by `len() / 2` (provably in bounds, no panic path): `two` is `2 * row` long
    // (`size >= 1` whenever a row is taken), `t` and `b` are `2 * cp`.
    for (o, two) in out
        .chunks_exact_mut(orow.max(1))
        .take(rows_out)
        .zip(pairs_of_rows)
    {
        let (top, bottom) = two.split_at(two.len() / 2);
        let pair = cp.saturating_mul(2);
        let pairs = top.chunks_exact(pair).zip(bottom.chunks_exact(pair));
        for (o, (t, b)) in o.chunks_exact_mut(cp).zip(pairs) {
            let (t0, t1) = t.split_at(t.len() / 2);
            let (b0, b1) = b.split_at(b.len() / 2);
            #[cfg(target_arch = "x86_64")]
            pool8(o, [t0, t1, b0, b1], max);
            #[cfg(not(target_arch = "x86_64"))]
            for (o, ((&a, &b), (&c, &d))) in o
                .iter_mut()
                .zip(t0.iter().zip(t1.iter()).zip(b0.iter().zip(b1.iter())))
            {
                *o = max(max(max(a, b), c), d);
            }
        }
    }
}

/// One output pixel of [`maxpool2d`] from its four input pixels, 8 channels at a time (whole
/// vectors on x86-64), then the rest one by one. (Elsewhere the plain channel loop is kept:
/// it is smaller code for the Cortex-M flash budget.)
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn pool8<T: Copy>(o: &mut [T], four: [&[T]; 4], max: impl Fn(T, T) -> T) {
    let (o8, o1) = o.as_chunks_mut::<8>();
    let n8 = 8 * o8.len();
    let split = four.map(|v| v.split_at(n8.min(v.len())));
    let in8 = split.map(|(v, _)| v.as_chunks::<8>().0);
    debug_assert!(
        in8.iter().all(|v| v.len() == o8.len()),
        "four pooled inputs as long as the output pixel"
    );
    for (j, o) in o8.iter_mut().enumerate() {
        let (Some(a), Some(b), Some(c), Some(d)) =
            (in8[0].get(j), in8[1].get(j), in8[2].get(j), in8[3].get(j))
        else {
            continue;
        };
        *o = core::array::from_fn(|l| max(max(max(a[l], b[l]), c[l]), d[l]));
    }
    for (c, o) in o1.iter_mut().enumerate() {
        let at = |k: usize| split[k].1.get(c).copied();
        if let (Some(a), Some(b), Some(c), Some(d)) = (at(0), at(1), at(2), at(3)) {
            *o = max(max(max(a, b), c), d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_clip_at_borders() {
        let r = conv2d_runs(0, 0, 5, 4);
        assert_eq!(r.as_slice().len(), 2);
        assert_eq!(
            r.as_slice()[0],
            Run {
                plane: 0,
                input: 0,
                weight: 16,
                len: 8
            }
        );
        assert_eq!(conv2d_runs(2, 4, 5, 4).as_slice()[2].input, (3 * 5 + 3) * 4);
        let r = conv3d_runs(2, 4, 5, 2, [true; 3]);
        assert_eq!(r.as_slice().len(), 9);
        assert!(r.as_slice().iter().all(|r| r.len == 4));
        assert_eq!(transposed_planes(0, 4), [None, Some(0)]);
        assert_eq!(transposed_planes(7, 4), [Some(3), None]);
        let r = transposed_runs(1, 0, 7, 4, 2, [true, false]);
        // oy = 0 (py 0): input rows -1 (skipped), 0; ox = 7 (px 1, mx 3): inputs 3, 4 -> 3.
        assert_eq!(
            r.as_slice(),
            &[Run {
                plane: 0,
                input: 6,
                weight: (5 * 8 + 2) * 2,
                len: 2
            }]
        );
        // Relative to the parity class's columns (class 5: 8 taps of 2 channels before it).
        let mut classed = Runs::default();
        transposed_runs_into(&mut classed, 1, 0, 7, 4, 2, [true, false], true);
        assert_eq!(classed.as_slice()[0].weight, 2 * 2);
        assert_eq!(classed.as_slice()[0].input, 6);
        let mut out = [0i16; 4];
        maxpool2d(
            &[1i16, 5, 2, 3, 0, 0, 9, 1, 4, 4, 4, 4, 4, 4, 4, 4],
            2,
            4,
            &mut out,
        );
        assert_eq!(out, [4, 5, 9, 4]);
        // Against the definition on a bigger map.
        let input: std::vec::Vec<f32> = (0..6 * 6 * 3).map(|i| ((i * 37) % 23) as f32).collect();
        let mut a = [0.0f32; 27];
        maxpool2d(&input, 6, 3, &mut a);
        for (i, &v) in a.iter().enumerate() {
            let (y, x, c) = (2 * (i / 9), 2 * ((i / 3) % 3), i % 3);
            let at = |yy: usize, xx: usize| input[(yy * 6 + xx) * 3 + c];
            let want = [at(y, x + 1), at(y + 1, x), at(y + 1, x + 1)]
                .into_iter()
                .fold(at(y, x), |m, v| if v > m { v } else { m });
            assert_eq!(v, want);
        }
    }
}
