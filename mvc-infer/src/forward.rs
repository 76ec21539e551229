//! The layer walk shared by both precisions: convolutions plane by plane, dense layers, max
//! pooling, and the streamed decoder tail (the last two transposed convolutions and the
//! occupancy convolution, one z-slice at a time through rings of three slices). Which numbers
//! are computed is the business of an `Exec` (f32 or int8); where they live is the
//! [`crate::arena::Plan`]'s.

use crate::arch::{Activation, Op};
use crate::arena::{Plan, block_rows, fused_pool, parity_block_rows, planar_final, ring1_slot};
use crate::error::{Error, Input};
use crate::kernels::f32::F32Layer;
use crate::kernels::int8::{Int8Layer, Requant, stage_cols, stage_panel_cols, uses_panels};
use crate::kernels::{self, Place, Runs, Work, planar};

use crate::model::format::NET_LEVEL;
use crate::model::{LayerLayout, Model, Net, Precision, Role, is_final, layer_layout};

/// Sees every layer's output as it is computed: after the activation for hidden layers,
/// before the output function for final layers (the occupancy conv's and the pose heads'
/// pre-activations). `offset` is where `values` start in the layer's whole output (the
/// streamed layers report one slice at a time). Layouts are those of
/// [`crate::model::layout`]; int8 values are `q - zero point` (final layers: the 16-bit
/// pre-activation), to be multiplied by the layer's [`Role::OutputScale`].
pub trait Observer {
    /// An f32 layer output.
    fn f32(&mut self, net: Net, layer: usize, offset: usize, values: &[f32]) {
        let _ = (net, layer, offset, values);
    }
    /// An int8 layer output.
    fn int8(&mut self, net: Net, layer: usize, offset: usize, values: &[i16]) {
        let _ = (net, layer, offset, values);
    }
}

/// An [`Observer`] that ignores everything.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoObserver;

impl Observer for NoObserver {}

/// How one layer computes an output position, for one precision.
pub(crate) trait Exec<'a>: Sized {
    /// The activation element.
    type A: Copy + Default + PartialOrd;
    /// Positions computed together.
    const BLOCK: usize;
    /// The layer `index` of `net`, whose layout is `layout` (`layer_layout`'s, which the
    /// walk has already made).
    fn new(model: &Model<'a>, net: Net, index: usize, layout: &LayerLayout) -> Result<Self, Error>;
    /// Weight-row blocks the layer is computed in.
    fn blocks(&self) -> usize;
    /// The parity class (`4 pz + 2 py + px`) of the outputs block `block` of a transposed
    /// convolution is for, when its blocks are staged one class at a time; the walk then
    /// gives the block's runs with weight offsets relative to the class's columns.
    fn parity(&self, block: usize) -> Option<usize> {
        let _ = block;
        None
    }
    /// Stages block `block`'s weights.
    fn prepare(&self, block: usize, stage: &mut [i16]);
    /// A dense layer on `x` straight from its weights, with no staging, where the backend
    /// does so (int8 on wasm32 with SIMD128 and on the Cortex-M DSP path, which may use
    /// `stage` for its copy of `x`: a dense layer's weights serve one position, so staging
    /// them cost as much as the products); `false` where it does not.
    fn dense(&self, x: &[Self::A], out: &mut [Self::A], stage: &mut [i16]) -> bool {
        let _ = (x, out, stage);
        false
    }
    /// Computes block `block`'s channels of the positions of `work`, writing them where
    /// `place` says (see [`crate::kernels::f32::F32Layer::positions`]).
    fn positions(
        &self,
        block: usize,
        stage: &[i16],
        work: Work<'_, Self::A>,
        out: &mut [Self::A],
        place: Place,
    );
    /// Reports an output to an observer.
    fn observe(obs: &mut dyn Observer, net: Net, layer: usize, offset: usize, values: &[Self::A]);
    /// Whether this precision runs the compact plan ([`crate::arena::COMPACT`]): the
    /// streamed chain's input stored narrowed ([`Exec::narrow`]) and widened two slices at
    /// a time ([`crate::arena::chain_input`]), and the encoder's convolutions fused with
    /// their pooling ([`fused_pool`]). A constant, so the path not taken is compiled out.
    const NARROW: bool;
    /// The output zero point of layer `index` of `net` (0 where [`Exec::NARROW`] is false).
    fn out_zero(model: &Model<'a>, net: Net, index: usize) -> Result<i32, Error>;
    /// Narrows a layer's output in place; returns the elements it then takes.
    fn narrow(buf: &mut [Self::A], zero: i32) -> usize;
    /// Widens values `from..from + out.len()` of a narrowed output into `out`.
    fn widen(stored: &[Self::A], from: usize, zero: i32, out: &mut [Self::A]);
    /// Whether the one-channel occupancy conv runs on planar slices ([`planar`]) when the
    /// sizes allow it ([`planar::usable`]).
    const PLANAR: bool;
    /// Rewrites a channels-last slice of `size^2 x cp` values as planar rows.
    fn to_planar(slot: &mut [Self::A], size: usize, cp: usize);
    /// One output row of the one-channel 3x3x3 conv from planar input rows (`rows[3 dz +
    /// dy]`, empty outside the volume), with its weights staged.
    fn planar_row(
        &self,
        stage: &[i16],
        rows: &[&[Self::A]; 9],
        size: usize,
        cp: usize,
        out: &mut [Self::A],
    );
}

/// The f32 [`Exec`].
pub(crate) struct F32Exec<'a>(pub F32Layer<'a>);

impl<'a> Exec<'a> for F32Exec<'a> {
    type A = f32;
    const BLOCK: usize = kernels::BLOCK_F32;
    fn new(model: &Model<'a>, net: Net, index: usize, l: &LayerLayout) -> Result<Self, Error> {
        if model.precision() != Precision::F32 {
            return Err(Error::WrongPrecision);
        }
        Ok(F32Exec(F32Layer {
            weight: model.require(net, index, Role::Weight)?,
            bias: model.require(net, index, Role::Bias)?,
            activation: l.layer.activation,
            final_layer: is_final(net, index, model.config()),
            rgb_input: index == 0 && matches!(l.layer.op, Op::Conv2d { cin: 3, .. }),
        }))
    }
    fn blocks(&self) -> usize {
        1
    }
    fn prepare(&self, _: usize, _: &mut [i16]) {}
    fn positions(&self, _: usize, _: &[i16], work: Work<'_, f32>, out: &mut [f32], place: Place) {
        self.0.positions(work, out, place);
    }
    fn observe(obs: &mut dyn Observer, net: Net, layer: usize, offset: usize, values: &[f32]) {
        obs.f32(net, layer, offset, values);
    }
    const NARROW: bool = false;
    fn out_zero(_: &Model<'a>, _: Net, _: usize) -> Result<i32, Error> {
        Ok(0)
    }
    fn narrow(buf: &mut [f32], _: i32) -> usize {
        buf.len()
    }
    fn widen(stored: &[f32], from: usize, _: i32, out: &mut [f32]) {
        let src = stored.get(from..).unwrap_or(&[]);
        for (o, &v) in out.iter_mut().zip(src) {
            *o = v;
        }
    }
    const PLANAR: bool = true;
    fn to_planar(slot: &mut [f32], size: usize, cp: usize) {
        planar::to_planar_f32(slot, size, cp);
    }
    fn planar_row(&self, _: &[i16], rows: &[&[f32]; 9], size: usize, cp: usize, out: &mut [f32]) {
        let bias = self.0.bias.f32_at(0);
        planar::row_f32(rows, self.0.weight.bytes, bias, size, cp, out);
    }
}

/// The int8 [`Exec`].
pub(crate) struct Int8Exec<'a> {
    weight: crate::model::Tensor<'a>,
    layout: LayerLayout,
    block_rows: usize,
    /// Staged one parity class at a time ([`crate::arena::parity_block_rows`]).
    by_parity: bool,
    requant: Requant<'a>,
    #[cfg(any(
        all(target_arch = "x86_64", target_feature = "avx2"),
        all(target_arch = "wasm32", target_feature = "simd128")
    ))]
    lanes: crate::kernels::int8::Lanes,
}

impl Int8Exec<'_> {
    /// Block `block`'s rows, its staged columns and whether they are staged in panels.
    fn block_of(&self, block: usize) -> (usize, usize, core::ops::Range<usize>, bool) {
        let red = self.layout.reduction;
        let (rb, cols) = if self.by_parity {
            let per = red / 8;
            (block / 8, (block % 8) * per..(block % 8 + 1) * per)
        } else {
            (block, 0..red)
        };
        let r0 = rb * self.block_rows;
        let r1 = (r0 + self.block_rows).min(self.layout.rows);
        let panels = uses_panels(self.block_rows, cols.len());
        (r0, r1, cols, panels)
    }
}

impl<'a> Exec<'a> for Int8Exec<'a> {
    type A = i16;
    const BLOCK: usize = kernels::BLOCK_I16;
    fn new(model: &Model<'a>, net: Net, index: usize, l: &LayerLayout) -> Result<Self, Error> {
        if model.precision() != Precision::Int8 {
            return Err(Error::WrongPrecision);
        }
        let layout = *l;
        let final_layer = is_final(net, index, model.config());
        let negative = if layout.layer.activation == Activation::LeakyRelu && !final_layer {
            Some((
                model.require(net, index, Role::NegMultiplier)?.bytes,
                model.require(net, index, Role::NegShift)?.bytes,
            ))
        } else {
            None
        };
        let zero_point = if final_layer {
            0
        } else {
            model.require(net, index, Role::OutputZeroPoint)?.i32_at(0)
        };
        let requant = Requant {
            bias: model.require(net, index, Role::Bias)?.bytes,
            multiplier: model.require(net, index, Role::Multiplier)?.bytes,
            shift: model.require(net, index, Role::Shift)?.bytes,
            negative,
            zero_point,
            activation: layout.layer.activation,
            final_layer,
        };
        let parity_rows = parity_block_rows(&layout);
        Ok(Int8Exec {
            weight: model.require(net, index, Role::Weight)?,
            layout,
            block_rows: parity_rows.unwrap_or(block_rows(&layout)).max(1),
            by_parity: parity_rows.is_some(),
            requant,
            #[cfg(any(
                all(target_arch = "x86_64", target_feature = "avx2"),
                all(target_arch = "wasm32", target_feature = "simd128")
            ))]
            lanes: crate::kernels::int8::lanes(&requant, layout.rows),
        })
    }
    fn blocks(&self) -> usize {
        // `block_rows >= 1` (set so above); `max(1)` again keeps a division-by-zero panic out.
        let rows = self.layout.rows.div_ceil(self.block_rows.max(1));
        if self.by_parity { 8 * rows } else { rows }
    }
    fn parity(&self, block: usize) -> Option<usize> {
        self.by_parity.then_some(block % 8)
    }
    /// On the Cortex-M DSP path: four rows at a time from their int8 weights in place
    /// (`kernels::arm::dot_rows_i8`) on the input packed once into `stage`; `false` (the staged
    /// path) unless the weights are `rows x x.len()` bytes and `stage` holds the packing.
    #[cfg(mvc_dsp)]
    #[inline(never)]
    fn dense(&self, x: &[i16], out: &mut [i16], stage: &mut [i16]) -> bool {
        let (rows, n) = (self.layout.rows, x.len());
        // (`out` holding every row also makes the pairs and the odd last row below the
        // rows they are.)
        if self.weight.dtype != crate::model::format::DType::I8
            || self.weight.cols != n
            || n == 0
            || out.len() < rows
        {
            return false;
        }
        let w = rows
            .checked_mul(n)
            .and_then(|len| self.weight.bytes.get(..len));
        let (Some(w), Some(x)) = (w, crate::kernels::arm::Packed::new(x, stage)) else {
            return false;
        };
        // Sixteen rows' accumulators at a time, then their outputs in one pass.
        const ROWS: usize = 16;
        let mut accs = [0i32; ROWS];
        let mut r = 0;
        while r < rows {
            let k = (rows - r).min(ROWS);
            let (Some(rows_w), Some(acc), Some(o)) = (
                w.get(r * n..(r + k) * n),
                accs.get_mut(..k),
                out.get_mut(r..r + k),
            ) else {
                return false;
            };
            if !crate::kernels::arm::dot_rows_i8(&x, rows_w, acc) {
                return false;
            }
            self.requant.apply_rows(r, acc, o);
            r += k;
        }
        out.iter_mut().skip(r).for_each(|o| *o = 0);
        true
    }
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    fn dense(&self, x: &[i16], out: &mut [i16], _: &mut [i16]) -> bool {
        let rows = self.layout.rows;
        for (r, o) in out.iter_mut().enumerate() {
            *o = if r < rows {
                let acc = crate::kernels::wasm::dot_i8(x, self.weight.row(r));
                self.requant.apply(r, acc)
            } else {
                0
            };
        }
        true
    }
    fn prepare(&self, block: usize, stage_buf: &mut [i16]) {
        let (r0, r1, cols, panels) = self.block_of(block);
        #[cfg(mvc_dsp)]
        if crate::kernels::int8::dsp_pairs(self.layout.rows, cols.len(), r0, r1) {
            return crate::kernels::int8::stage_pair_cols(&self.weight, r0, r1, cols, stage_buf);
        }
        if panels {
            stage_panel_cols(&self.weight, r0, r1, cols, stage_buf);
        } else {
            stage_cols(&self.weight, r0, r1, cols, stage_buf);
        }
    }
    fn positions(
        &self,
        block: usize,
        staged: &[i16],
        work: Work<'_, i16>,
        out: &mut [i16],
        place: Place,
    ) {
        let (r0, r1, cols, panels) = self.block_of(block);
        let layer = Int8Layer {
            staged,
            r0,
            r1,
            rows: self.layout.rows,
            reduction: cols.len(),
            requant: self.requant,
            panels,
            #[cfg(any(
                all(target_arch = "x86_64", target_feature = "avx2"),
                all(target_arch = "wasm32", target_feature = "simd128")
            ))]
            lanes: &self.lanes,
        };
        // (A block of one parity class gets its runs relative to the class's columns:
        // `Exec::parity`.)
        layer.positions(work, out, place);
    }
    fn observe(obs: &mut dyn Observer, net: Net, layer: usize, offset: usize, values: &[i16]) {
        obs.int8(net, layer, offset, values);
    }
    /// int8 activations fit `i8` (two per arena element): the streamed chain's input, the
    /// largest buffer of the shape network's last phase, is held so, on the targets with
    /// the compact plan (all but wasm32).
    const NARROW: bool = crate::arena::COMPACT;
    fn out_zero(model: &Model<'a>, net: Net, index: usize) -> Result<i32, Error> {
        Ok(model.require(net, index, Role::OutputZeroPoint)?.i32_at(0))
    }
    fn narrow(buf: &mut [i16], zero: i32) -> usize {
        crate::kernels::int8::narrow_i8(buf, zero)
    }
    fn widen(stored: &[i16], from: usize, zero: i32, out: &mut [i16]) {
        crate::kernels::int8::widen_i8(stored, from, zero, out);
    }
    /// Only with the int8 SIMD kernels (`pmaddwd` on x86-64, `dot_i16x8` on wasm32 with
    /// SIMD128); the Cortex-M path keeps its dot-product kernel.
    const PLANAR: bool = crate::arena::INT8_PLANAR;
    fn to_planar(slot: &mut [i16], size: usize, cp: usize) {
        planar::to_planar_i16(slot, size, cp);
    }
    fn planar_row(
        &self,
        stage: &[i16],
        rows: &[&[i16]; 9],
        size: usize,
        cp: usize,
        out: &mut [i16],
    ) {
        let mut acc = [0i32; planar::ROW_MAX / 2];
        debug_assert!(
            size <= acc.len() && size <= out.len(),
            "planar row within the accumulator and the output slice"
        );
        let (Some(acc), Some(out)) = (acc.get_mut(..size), out.get_mut(..size)) else {
            return;
        };
        debug_assert!(
            self.layout.reduction <= stage.len(),
            "staged planar weights fit the stage"
        );
        let weight = stage.get(..self.layout.reduction).unwrap_or(&[]);
        planar::row_i16(rows, weight, size, cp, acc);
        let rp = self.requant.row(0);
        for (o, &a) in out.iter_mut().zip(acc.iter()) {
            *o = self.requant.apply_row(&rp, a);
        }
    }
}

/// Whether every run of `r` is inside its plane for each of `m` positions `stride` apart: the
/// layer walk's invariant (the kernels skip a run outside its plane, which would hide a bug).
fn runs_fit<T>(planes: &[&[T]; 3], r: &Runs, stride: usize, m: usize) -> bool {
    r.as_slice().iter().all(|run| {
        planes
            .get(run.plane)
            .is_some_and(|p| run.input + m.saturating_sub(1) * stride + run.len <= p.len())
    })
}

/// The channels (padded) of a layer's input and output.
fn channels(op: Op) -> (usize, usize) {
    use crate::model::layout::padded;
    match op {
        Op::Conv2d { cin, cout, .. }
        | Op::ConvTranspose3d { cin, cout, .. }
        | Op::Conv3d { cin, cout, .. } => (padded(cin), padded(cout)),
        Op::MaxPool2d { channels, .. } => (padded(channels), padded(channels)),
        Op::Dense { .. } => (0, 0),
    }
}

/// The per-call scratch of the layer walk: the int8 weight stage (empty for f32).
pub(crate) struct Scratch<'x> {
    /// Staged weights.
    pub stage: &'x mut [i16],
}

/// Computes the `count` positions of one output row in blocks of up to `E::BLOCK` where their
/// runs allow it: position `i` has the runs `runs_of(i, ..)` writes, its input offsets
/// `stride` after position `i - 1`'s, and its `cp` channels at `out[(o0 + i * ostride) *
/// cp..]`. Runs are clipped
/// only at the ends of a row, so a block whose first and last positions have the same runs
/// up to the shift has it for every position; `uniform` says that every position has them
/// (nothing to check).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn output_row<'a, E: Exec<'a>>(
    e: &E,
    b: usize,
    stage: &[i16],
    planes: &[&[E::A]; 3],
    count: usize,
    stride: usize,
    runs_of: &dyn Fn(usize, &mut Runs),
    uniform: bool,
    out: &mut [E::A],
    o0: usize,
    ostride: usize,
    cp: usize,
    scratch: &mut [Runs; 2],
) {
    let mut i = 0;
    // (Two `Runs` refilled for every position: not one made and copied per position, nor
    // cleared per row.)
    let [r, other] = scratch;
    while i < count {
        runs_of(i, r);
        // The longest stretch from `i` whose positions have `r` shifted: runs change only
        // near the ends of a row, so a stretch whose last position has them has them all,
        // and it is found from the row's end down (a position whose runs differ from its
        // neighbour's is computed alone).
        let mut ends = |n: usize| {
            runs_of(i + n - 1, other);
            other.is_shift_of(r, (n - 1) * stride)
        };
        let mut n = count - i;
        if uniform {
            // (Every position has `r` shifted.)
        } else if n > 1 && !ends(2) {
            n = 1;
        }
        while n > 2 && !ends(n) {
            n -= 1;
        }
        // The stretch in blocks of E::BLOCK: the same runs on planes shifted to each block.
        let mut j = 0;
        while j < n {
            let m = (n - j).min(E::BLOCK);
            let shifted = planes.map(|p| {
                debug_assert!(
                    p.is_empty() || j * stride <= p.len(),
                    "block inside its plane"
                );
                p.get(j * stride..).unwrap_or(&[])
            });
            debug_assert!(
                runs_fit(&shifted, r, stride, m),
                "every run of the block inside its plane"
            );
            e.positions(
                b,
                stage,
                Work {
                    planes: &shifted,
                    runs: r,
                    stride,
                    n: m,
                },
                out,
                Place {
                    o0: o0 + (i + j) * ostride,
                    ostride,
                    cp,
                },
            );
            j += m;
        }
        i += n;
    }
}

/// Where a grid of output positions reads and writes: position `(r, c)` reads its runs
/// shifted by `r * in_row + c * in_col` from those of `(0, 0)` (where the runs allow) and
/// writes its `cp` channels at `out[(o0 + r * orow + c * ocol) * cp..]`.
#[derive(Clone, Copy)]
struct Grid {
    rows: usize,
    cols: usize,
    in_row: usize,
    in_col: usize,
    o0: usize,
    orow: usize,
    ocol: usize,
    cp: usize,
}

impl Grid {
    /// A `size x size` map of `cin`-channel inputs and `cout`-channel outputs, read and
    /// written in place.
    fn square(size: usize, cin: usize, cout: usize) -> Grid {
        Grid {
            rows: size,
            cols: size,
            in_row: size * cin,
            in_col: cin,
            o0: 0,
            orow: size,
            ocol: 1,
            cp: cout,
        }
    }
}

/// Computes a grid of output positions: the interior columns row by row, then the first
/// and last columns down the rows. Clipped runs occur only in the border rows and columns,
/// so the border columns form blocks too (positions one input row apart), and only the
/// corners are computed alone.
fn output_grid<'a, E: Exec<'a>>(
    e: &E,
    b: usize,
    stage: &[i16],
    planes: &[&[E::A]; 3],
    g: Grid,
    runs_of: &dyn Fn(usize, usize, &mut Runs),
    out: &mut [E::A],
) {
    let inner = if g.cols > 2 { 1..g.cols - 1 } else { 0..0 };
    let mut scratch = [Runs::default(); 2];
    for r in 0..g.rows {
        let o0 = g.o0 + r * g.orow + inner.start * g.ocol;
        let runs = |i, into: &mut Runs| runs_of(r, inner.start + i, into);
        output_row(
            e,
            b,
            stage,
            planes,
            inner.len(),
            g.in_col,
            &runs,
            true,
            out,
            o0,
            g.ocol,
            g.cp,
            &mut scratch,
        );
    }
    for c in 0..g.cols {
        if inner.contains(&c) {
            continue;
        }
        let runs = |i, into: &mut Runs| runs_of(i, c, into);
        let o0 = g.o0 + c * g.ocol;
        output_row(
            e,
            b,
            stage,
            planes,
            g.rows,
            g.in_row,
            &runs,
            false,
            out,
            o0,
            g.orow,
            g.cp,
            &mut scratch,
        );
    }
}

/// One whole non-streamed layer from `input` into `out`.
pub(crate) fn layer<'a, E: Exec<'a>>(
    e: &E,
    l: &LayerLayout,
    input: &[E::A],
    out: &mut [E::A],
    s: &mut Scratch<'_>,
) {
    let (cin, cout) = channels(l.layer.op);
    match l.layer.op {
        Op::MaxPool2d { size, .. } => kernels::maxpool2d(input, size, cin, out),
        Op::Dense { .. } => {
            debug_assert!(
                l.reduction <= input.len(),
                "dense input holds the reduction"
            );
            let x = input.get(..l.reduction).unwrap_or(input);
            let planes: [&[E::A]; 3] = [x, &[], &[]];
            let cp = out.len();
            if e.dense(x, out, s.stage) {
                return;
            }
            for b in 0..e.blocks() {
                e.prepare(b, s.stage);
                let runs = Runs::dense(x.len());
                let work = Work {
                    planes: &planes,
                    runs: &runs,
                    stride: 0,
                    n: 1,
                };
                let place = Place {
                    o0: 0,
                    ostride: 0,
                    cp,
                };
                e.positions(b, s.stage, work, out, place);
            }
        }
        Op::Conv2d { size, .. } => {
            let planes: [&[E::A]; 3] = [input, &[], &[]];
            let g = Grid::square(size, cin, cout);
            for b in 0..e.blocks() {
                e.prepare(b, s.stage);
                let runs_of = |y, x, r: &mut Runs| kernels::conv2d_runs_into(r, y, x, size, cin);
                output_grid(e, b, s.stage, &planes, g, &runs_of, out);
            }
        }
        Op::ConvTranspose3d { size, .. } => {
            let slice = size * size * cin;
            let out_plane = 4 * size * size * cout;
            for b in 0..e.blocks() {
                e.prepare(b, s.stage);
                let class = e.parity(b);
                for oz in 0..2 * size {
                    if class.is_some_and(|c| c / 4 != oz % 2) {
                        continue;
                    }
                    let idx = kernels::transposed_planes(oz, size);
                    let planes = idx.map(|i| i.and_then(|i| input.get(i * slice..(i + 1) * slice)));
                    debug_assert!(
                        planes
                            .iter()
                            .zip(idx)
                            .all(|(p, i)| p.is_some() == i.is_some()),
                        "transposed input slices inside the layer's input"
                    );
                    debug_assert!(
                        (oz + 1) * out_plane <= out.len(),
                        "transposed output slice inside the layer's output"
                    );
                    let o = out
                        .get_mut(oz * out_plane..(oz + 1) * out_plane)
                        .unwrap_or(&mut []);
                    transposed_plane(e, b, s, planes, oz, size, cin, cout, o, class);
                }
            }
        }
        Op::Conv3d { size, .. } => {
            let slice = size * size * cin;
            let out_plane = l.output_len / size.max(1);
            for b in 0..e.blocks() {
                e.prepare(b, s.stage);
                for z in 0..size {
                    let planes = neighbours(input, z, size, slice, |j| j);
                    debug_assert!(
                        (z + 1) * out_plane <= out.len(),
                        "conv3d output slice inside the layer's output"
                    );
                    let o = out
                        .get_mut(z * out_plane..(z + 1) * out_plane)
                        .unwrap_or(&mut []);
                    let c = out_plane / (size * size).max(1);
                    conv3d_plane(e, b, s, planes, size, cin, c, o);
                }
            }
        }
    }
}

/// One output slice (block `b`) of a transposed convolution from its two input slices.
#[allow(clippy::too_many_arguments)]
fn transposed_plane<'a, E: Exec<'a>>(
    e: &E,
    b: usize,
    s: &mut Scratch<'_>,
    planes: [Option<&[E::A]>; 2],
    oz: usize,
    size: usize,
    cin: usize,
    cout: usize,
    out: &mut [E::A],
    class: Option<usize>,
) {
    let valid = planes.map(|p| p.is_some());
    let p = [planes[0].unwrap_or(&[]), planes[1].unwrap_or(&[]), &[]];
    let side = 2 * size;
    for py in 0..2 {
        for px in 0..2 {
            if class.is_some_and(|c| c % 4 != 2 * py + px) {
                continue;
            }
            // Outputs (2 j + py, 2 m + px) of one parity: inputs one pixel or row apart.
            let g = Grid {
                rows: size,
                cols: size,
                in_row: size * cin,
                in_col: cin,
                o0: py * side + px,
                orow: 2 * side,
                ocol: 2,
                cp: cout,
            };
            let runs_of = |j, m, r: &mut Runs| {
                let (y, x) = (2 * j + py, 2 * m + px);
                kernels::transposed_runs_into(r, oz % 2, y, x, size, cin, valid, class.is_some())
            };
            output_grid(e, b, s.stage, &p, g, &runs_of, out);
        }
    }
}

/// Rows or slices `i - 1`, `i` and `i + 1` of `count`, each the `len` values of `data` at
/// `slot(j) * len`: `None` outside `0..count` (the zero padding of a 3-wide kernel) or past
/// the end of `data`.
fn neighbours<T>(
    data: &[T],
    i: usize,
    count: usize,
    len: usize,
    slot: impl Fn(usize) -> usize,
) -> [Option<&[T]>; 3] {
    core::array::from_fn(|k| {
        let j = (i + k).checked_sub(1).filter(|&j| j < count)?;
        let at = slot(j) * len;
        // (The assert reads only `s`: a new capture would change the release closure.)
        let s = data.get(at..at + len);
        debug_assert!(s.is_some(), "neighbour slice inside its buffer");
        s
    })
}

/// One output slice (block `b`) of a 3x3x3 convolution from input slices `z - 1, z, z + 1`.
#[allow(clippy::too_many_arguments)]
fn conv3d_plane<'a, E: Exec<'a>>(
    e: &E,
    b: usize,
    s: &mut Scratch<'_>,
    planes: [Option<&[E::A]>; 3],
    size: usize,
    cin: usize,
    cout: usize,
    out: &mut [E::A],
) {
    let valid = planes.map(|p| p.is_some());
    let p = planes.map(|p| p.unwrap_or(&[]));
    let g = Grid::square(size, cin, cout);
    let runs_of = |y, x, r: &mut Runs| kernels::conv3d_runs_into(r, y, x, size, cin, valid);
    output_grid(e, b, s.stage, &p, g, &runs_of, out);
}

/// Splits the arena into the plan's regions: (B, A, stage).
fn regions<'x, A>(arena: &'x mut [A], plan: &Plan) -> (&'x mut [A], &'x mut [A], &'x mut [A]) {
    let (b, rest) = arena.split_at_mut(plan.a.min(arena.len()));
    let a_len = plan.stage.saturating_sub(plan.a).min(rest.len());
    let (a, rest) = rest.split_at_mut(a_len);
    (b, a, rest)
}

/// Runs the non-streamed layers `0..end` of `net` on the converted input already in buffer A,
/// reporting to `obs`; returns whether the last output is in A. The pose heads (layers from
/// `heads_from`) all read the feature and write side by side.
#[allow(clippy::too_many_arguments)]
pub(crate) fn walk<'a, E: Exec<'a>>(
    model: &Model<'a>,
    net: Net,
    end: usize,
    heads_from: usize,
    plan: &Plan,
    arena: &mut [E::A],
    s: &mut Scratch<'_>,
    obs: &mut dyn Observer,
) -> Result<bool, Error> {
    let actual = arena.len();
    let (b_buf, a_buf, _) = regions(arena, plan);
    let plan = &Plan {
        total: actual,
        ..*plan
    };
    let mut in_a = true;
    let mut head_offset = 0;
    let mut i = 0;
    while i < end {
        let l = layer_layout(model.config(), net, i).ok_or(Error::InvalidConfig)?;
        // A convolution and its pooling together, as the plan has them (`fused_pool`).
        let pool = if E::NARROW && i + 1 < end && i + 1 < crate::arch::ENCODER_LAYERS {
            layer_layout(model.config(), net, i + 1).filter(|p| fused_pool(&l, p))
        } else {
            None
        };
        if let Some(pool) = pool {
            let (buf, band) = if in_a {
                (&mut *a_buf, &mut *b_buf)
            } else {
                (&mut *b_buf, &mut *a_buf)
            };
            let e = E::new(model, net, i, &l)?;
            conv_pool(
                &e,
                (net, i),
                &l,
                &pool,
                buf,
                band,
                s,
                obs,
                arena_error(plan),
            )?;
            i += 2;
            continue;
        }
        let (src, dst) = if in_a {
            (&*a_buf, &mut *b_buf)
        } else {
            (&*b_buf, &mut *a_buf)
        };
        let src = src.get(..l.input_len).ok_or(arena_error(plan))?;
        let dst = if i >= heads_from {
            let d = dst.get_mut(head_offset..head_offset + l.output_len);
            head_offset += l.output_len;
            d
        } else {
            dst.get_mut(..l.output_len)
        }
        .ok_or(arena_error(plan))?;
        if let Op::MaxPool2d { channels, size } = l.layer.op {
            kernels::maxpool2d(src, size, crate::model::layout::padded(channels), dst);
        } else {
            // (Borrowed from the result, not moved out of it: the move copied the layer's
            // 180 bytes, a tenth of a pose head's instructions on a Cortex-M4.)
            let made = E::new(model, net, i, &l);
            let e = match &made {
                Ok(e) => e,
                Err(err) => return Err(*err),
            };
            layer(e, &l, src, dst, s);
        }
        E::observe(obs, net, i, 0, dst);
        if i < heads_from {
            in_a = !in_a;
        }
        i += 1;
    }
    Ok(in_a)
}

/// A 3x3 convolution (layer `index`, run by `e`) and the 2x2 max pooling after it
/// ([`fused_pool`]), [`crate::arena::fused_rows`] convolution rows at a time: each band
/// goes to `band`, is pooled, and its pooled rows are written over the input in `buf` (rows
/// the later bands no longer read). Both layers' outputs are reported band by band.
#[allow(clippy::too_many_arguments)]
fn conv_pool<'a, E: Exec<'a>>(
    e: &E,
    (net, index): (Net, usize),
    l: &LayerLayout,
    pool: &LayerLayout,
    buf: &mut [E::A],
    band: &mut [E::A],
    s: &mut Scratch<'_>,
    obs: &mut dyn Observer,
    err: Error,
) -> Result<(), Error> {
    let Op::Conv2d { size, .. } = l.layer.op else {
        return Err(Error::InvalidConfig);
    };
    let (cin, cout) = channels(l.layer.op);
    let band = band.get_mut(..crate::arena::fused_band(l)).ok_or(err)?;
    let k = crate::arena::fused_rows(l);
    let orow = size / 2 * cout;
    // Pooled values per band.
    let opool = k / 2 * orow;
    debug_assert!(
        pool.output_len == size / 2 * orow && l.input_len <= buf.len() && size % k == 0,
        "whole bands, the pooled map and the input inside the buffer"
    );
    let g = Grid {
        rows: k,
        ..Grid::square(size, cin, cout)
    };
    // One block of rows (the plan's condition): staged once for every band.
    let blocks = e.blocks();
    if blocks == 1 {
        e.prepare(0, s.stage);
    }
    // (`checked_div`: `k >= 2` (`fused_rows`), said so that no division-by-zero panic path
    // is left for the compiler to prove away.)
    for r in 0..size.checked_div(k).unwrap_or(0) {
        let input = buf.get(..l.input_len).ok_or(err)?;
        let planes: [&[E::A]; 3] = [input, &[], &[]];
        let runs_of =
            |j, x, runs: &mut Runs| kernels::conv2d_runs_into(runs, k * r + j, x, size, cin);
        for b in 0..blocks {
            if blocks > 1 {
                e.prepare(b, s.stage);
            }
            output_grid(e, b, s.stage, &planes, g, &runs_of, band);
        }
        E::observe(obs, net, index, r * band.len(), band);
        let o = buf.get_mut(r * opool..(r + 1) * opool).ok_or(err)?;
        kernels::maxpool2d_rows(band, k, size, cout, o);
        E::observe(obs, net, index + 1, r * opool, o);
    }
    Ok(())
}

/// The error of an arena region that does not fit (`plan.total` holds the arena's length).
pub(crate) fn arena_error(plan: &Plan) -> Error {
    Error::BufferSize {
        input: Input::Arena,
        expected: plan.stage + plan.stage_len,
        actual: plan.total,
    }
}

/// Splits an arena into the plan's (activations, stage) regions.
pub(crate) fn split<'x, A>(arena: &'x mut [A], plan: &Plan) -> (&'x mut [A], &'x mut [A]) {
    let (main, rest) = arena.split_at_mut(plan.stage.min(arena.len()));
    let (stage, _) = rest.split_at_mut(plan.stage_len.min(rest.len()));
    (main, stage)
}

/// Checks the arena's length against the plan.
///
/// # Errors
/// [`Error::BufferSize`] for a short arena.
pub(crate) fn check_arena(len: usize, plan: &Plan) -> Result<(), Error> {
    if len < plan.total {
        Err(Error::BufferSize {
            input: Input::Arena,
            expected: plan.total,
            actual: len,
        })
    } else {
        Ok(())
    }
}

/// Disjoint mutable regions `(offset, len)` of `arena`, or `None` if two overlap or one
/// does not fit.
pub(crate) fn carve<'x, A, const N: usize>(
    mut arena: &'x mut [A],
    regions: [(usize, usize); N],
) -> Option<[&'x mut [A]; N]> {
    let mut order: [usize; N] = core::array::from_fn(|i| i);
    order.sort_unstable_by_key(|&i| regions.get(i).map_or(0, |r| r.0));
    let mut out: [&'x mut [A]; N] = core::array::from_fn(|_| Default::default());
    let mut pos = 0;
    // `get`, not indexing: `order` holds `0..N`, but the compiler cannot see it (no panic
    // path in the firmware).
    for &i in &order {
        let &(off, len) = regions.get(i)?;
        let gap = off.checked_sub(pos)?;
        let tmp = core::mem::take(&mut arena);
        let (_, rest) = tmp.split_at_mut_checked(gap)?;
        let (r, rest) = rest.split_at_mut_checked(len)?;
        *out.get_mut(i)? = r;
        arena = rest;
        pos = off + len;
    }
    Some(out)
}

/// The streamed tail of the shape network: its last three layers (two transposed convs and
/// the occupancy conv) one z-slice at a time. The chain's input is in buffer A (`in_a`) or B.
/// Each occupancy pre-activation slice goes to `sink(z, slice)`; it is written into
/// `final_out`'s slice `z` when `final_out` is not empty, else into the arena's slice region.
#[allow(clippy::too_many_arguments)]
pub(crate) fn stream_tail<'a, E: Exec<'a>, F: FnMut(usize, &mut [E::A])>(
    model: &Model<'a>,
    plan: &Plan,
    arena: &mut [E::A],
    in_a: bool,
    s: &mut Scratch<'_>,
    obs: &mut dyn Observer,
    final_out: &mut [E::A],
    mut sink: F,
) -> Result<(), Error> {
    let config = model.config();
    let n = crate::arch::SHAPE_LAYERS;
    let bad = Error::InvalidConfig;
    let (Some(n3), Some(n2), Some(n1)) = (n.checked_sub(3), n.checked_sub(2), n.checked_sub(1))
    else {
        return Err(bad);
    };
    let lay = |i| layer_layout(config, Net::Shape, i).ok_or(bad);
    let (la, lb, lc) = (lay(n3)?, lay(n2)?, lay(n1)?);
    let (
        Op::ConvTranspose3d { size: s1, .. },
        Op::ConvTranspose3d { size: s2, .. },
        Op::Conv3d { size: g, .. },
    ) = (la.layer.op, lb.layer.op, lc.layer.op)
    else {
        return Err(bad);
    };
    let (cin1, cout1) = channels(la.layer.op);
    let (cin2, cout2) = channels(lb.layer.op);
    let (cin3, _) = channels(lc.layer.op);
    let (ta, tb, tc) = (
        E::new(model, Net::Shape, n3, &la)?,
        E::new(model, Net::Shape, n2, &lb)?,
        E::new(model, Net::Shape, n1, &lc)?,
    );
    let [p0, p1, p2] = plan.ring_planes;
    let slot1 = ring1_slot(&lc, p1, E::PLANAR);
    let planar = E::PLANAR && planar_final(&lc);
    let in_off = if in_a { plan.a } else { 0 };
    let total = arena.len();
    let err = arena_error(&Plan { total, ..*plan });
    // The chain's input, narrowed in place where the precision stores it narrow.
    let (stored, wide_len) = crate::arena::chain_input(&la, E::NARROW);
    let zero = if E::NARROW {
        let z = E::out_zero(model, Net::Shape, n3.checked_sub(1).ok_or(bad)?)?;
        let whole = arena.get_mut(in_off..in_off + la.input_len).ok_or(err)?;
        let n = E::narrow(whole, z);
        debug_assert!(n == stored, "the plan's narrowed length");
        z
    } else {
        0
    };
    // (The input and its widened slices carved as one region and split: one region fewer
    // for `carve`, whose code grows with their number.)
    let [input, ring0, ring1, plane] = carve(
        arena,
        [
            (in_off, stored + wide_len),
            (plan.rings[0], 2 * p0),
            (plan.rings[1], 3 * slot1),
            (
                plan.rings[2],
                plan.ring_planes[2].min(if final_out.is_empty() { p2 } else { 0 }),
            ),
        ],
    )
    .ok_or(err)?;
    let (input, wide) = if E::NARROW {
        input.split_at_mut_checked(stored).ok_or(err)?
    } else {
        (input, &mut [][..])
    };
    let slice_in = s1 * s1 * cin1;
    let (mut made0, mut made1, mut widened) = (0usize, 0usize, 0usize);
    for z in 0..g {
        let need1 = (z + 1).min(g - 1);
        while made1 <= need1 {
            let oz1 = made1;
            let idx1 = kernels::transposed_planes(oz1, s2);
            if let Some(need0) = idx1.iter().flatten().max().copied() {
                while made0 <= need0 {
                    let oz0 = made0;
                    let idx0 = kernels::transposed_planes(oz0, s1);
                    let planes = if E::NARROW {
                        // Widen the input slices not yet widened (at most one per output
                        // slice after the first) into the two-slice ring.
                        let last = idx0.iter().flatten().max().copied().unwrap_or(0);
                        while widened <= last {
                            let k = widened % 2;
                            let to = wide.get_mut(k * slice_in..(k + 1) * slice_in).ok_or(err)?;
                            E::widen(input, widened * slice_in, zero, to);
                            widened += 1;
                        }
                        let wide = &*wide;
                        idx0.map(|i| {
                            i.and_then(|i| wide.get((i % 2) * slice_in..(i % 2 + 1) * slice_in))
                        })
                    } else {
                        idx0.map(|i| i.and_then(|i| input.get(i * slice_in..(i + 1) * slice_in)))
                    };
                    let slot = ring0
                        .get_mut((oz0 % 2) * p0..(oz0 % 2 + 1) * p0)
                        .ok_or(err)?;
                    for b in 0..ta.blocks() {
                        // (Staged only for the slices of its parity class: half the staging.)
                        let class = ta.parity(b);
                        if class.is_none_or(|c| c / 4 == oz0 % 2) {
                            ta.prepare(b, s.stage);
                            transposed_plane(&ta, b, s, planes, oz0, s1, cin1, cout1, slot, class);
                        }
                    }
                    E::observe(obs, Net::Shape, n3, oz0 * p0, slot);
                    made0 += 1;
                }
            }
            let planes = idx1.map(|i| i.and_then(|i| ring0.get((i % 2) * p0..(i % 2 + 1) * p0)));
            let slot = ring1
                .get_mut((oz1 % 3) * slot1..(oz1 % 3 + 1) * slot1)
                .ok_or(err)?;
            let (values, _) = slot.split_at_mut(p1.min(slot1));
            for b in 0..tb.blocks() {
                let class = tb.parity(b);
                if class.is_none_or(|c| c / 4 == oz1 % 2) {
                    tb.prepare(b, s.stage);
                    transposed_plane(&tb, b, s, planes, oz1, s2, cin2, cout2, values, class);
                }
            }
            E::observe(obs, Net::Shape, n2, oz1 * p1, values);
            if planar {
                E::to_planar(slot, g, cin3);
            }
            made1 += 1;
        }
        let planes = neighbours(ring1, z, g, slot1, |j| j % 3);
        let out = if final_out.is_empty() {
            plane.get_mut(..p2)
        } else {
            final_out.get_mut(z * p2..(z + 1) * p2)
        }
        .ok_or(err)?;
        if planar {
            tc.prepare(0, s.stage);
            let row = planar::row_len(g, cin3);
            // `max(1)`: `g >= 1` here (inside `0..g`), but said so that no panic path is
            // left for the compiler to prove away.
            for (y, o) in out.chunks_exact_mut(g.max(1)).enumerate() {
                let rows: [&[E::A]; 9] = core::array::from_fn(|t| {
                    let iy = (y + t % 3).checked_sub(1).filter(|&iy| iy < g);
                    match (planes[t / 3], iy) {
                        (Some(p), Some(iy)) => {
                            debug_assert!((iy + 1) * row <= p.len(), "planar row inside its slice");
                            p.get(iy * row..(iy + 1) * row).unwrap_or(&[])
                        }
                        _ => &[],
                    }
                });
                tc.planar_row(s.stage, &rows, g, cin3, o);
            }
        } else {
            for b in 0..tc.blocks() {
                tc.prepare(b, s.stage);
                conv3d_plane(&tc, b, s, planes, g, cin3, lc.rows, out);
            }
        }
        E::observe(obs, Net::Shape, n1, z * p2, out);
        sink(z, out);
    }
    Ok(())
}

/// The network-level input tensors' layer index.
pub(crate) const INPUT_LAYER: usize = NET_LEVEL as usize;
