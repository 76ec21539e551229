//! Arena planning: where each activation lives in the caller's scratch arena, and how big the
//! arena must be ([`arena_len`], a pure function of the config).
//!
//! The arena is typed: `&mut [f32]` for the f32 path and `&mut [i16]` for the int8 path
//! (which stores `q - zero point` per value, see [`crate::kernels::int8`]): this crate has no
//! `unsafe`, so it cannot reinterpret a byte buffer as numbers, and the 16-bit storage is what
//! lets the inner loops use dual 16-bit multiply-adds. [`arena_bytes`] gives the size in bytes.
//!
//! Layout, in elements:
//! ```text
//!   phase 1 (encoder, dense layers, first transposed convs):
//!     [ B: every other layer's output | A: the image and the others | stage (int8) ]
//!   phase 2 (shape only: the last two transposed convs and the occupancy conv, streamed):
//!     [ input of the streamed chain (compact int8: as i8, then 2 slices widened) |
//!       ring of 2 output slices | ring of 3 output slices |
//!       one occupancy slice (int8) ] ... [ stage (int8) ]
//! ```
//! The kernels read their inputs in place (no gathered copy per position).
//! The streamed layers compute one output z-slice at a time from the last two or three
//! slices of their input, so the decoder never holds its `32^3 x 8` volume (SPEC section
//! 8). The stage holds blocks of int8 weight rows widened to `i16` ([`STAGE_MAX`] values at
//! most).
//!
//! The compact int8 plan ([`COMPACT`]: every target but wasm32, where code size matters
//! more than the arena's) trades some code for RAM in two places. 8-bit storage: every
//! int8 activation fits `i8` once its zero point is added back, and two such bytes fit one
//! arena element ([`crate::kernels::int8::narrow_i8`], little-endian). The kernels read
//! `i16` values; the plan stores narrow what a small widened copy can stand in for: the
//! streamed chain's input ([`chain_input`]). And in the int8 encoder a convolution and the
//! 2x2 pooling after it run in bands of rows ([`fused_pool`]), so the convolution's
//! full-size output is never held: the pooled rows overwrite the input. The wide plan
//! (wasm32) holds every int8 activation as `i16` and each layer's whole output.

use crate::arch::{ENCODER_LAYERS, Op, SHAPE_LAYERS};
use crate::model::{LayerLayout, ModelConfig, Net, Precision, layer_layout};

/// The largest staged weight block of the int8 path, in `i16` values (24 KiB). The
/// transposed convolutions whose rows do not fit it a panel at a time are staged one parity
/// class at a time ([`parity_block_rows`]); at the paper's sizes this size costs no
/// instructions on the Cortex-M4 against 32 KiB (`scripts/embed-check.sh`, docs/EMBEDDING.md).
pub const STAGE_MAX: usize = 12288;
/// Layers at the end of the shape network computed slice by slice.
pub const STREAMED: usize = 3;

/// The memory plan of this target: whether the int8 plan is the compact one, which holds
/// the streamed chain's input as `i8` ([`chain_input`]) and runs each encoder convolution
/// with its pooling in bands ([`fused_pool`]), or the wide one, which holds every
/// activation as `i16` and each layer's whole output. The one decision point: the plan
/// ([`plan`]), and so [`arena_len`], and the layer walk both follow it, and the path a
/// target does not take is compiled out.
///
/// Compact on every target but wasm32: on a device (Cortex-M, RISC-V) RAM is the scarce
/// resource (the paper-size int8 arena is 16 KiB smaller), and the x86-64 host runs the
/// devices' plan, so that the tests check it. In a browser or Node the arena is a few
/// pages of a growable memory, while the module's size is what the page downloads: the
/// compact plan's code (about 3 KB of a 71 KB module) is left out there. The outputs are
/// the same bits either way (the same products and sums, in the same order).
pub const COMPACT: bool = !cfg!(target_arch = "wasm32");

/// Where a network's activations live in the arena (offsets and lengths in elements).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Plan {
    /// Offset of buffer A (buffer B is at 0).
    pub a: usize,
    /// Offset of the int8 weight stage.
    pub stage: usize,
    /// Length of the int8 weight stage (0 for f32).
    pub stage_len: usize,
    /// Offsets of the two slice rings and the occupancy slice (shape network only).
    pub rings: [usize; 3],
    /// Values per slice of each ring, and of the occupancy slice.
    pub ring_planes: [usize; 3],
    /// Total elements.
    pub total: usize,
}

/// The larger of two sizes (`Ord::max` is not a `const fn`).
const fn max(a: usize, b: usize) -> usize {
    if a > b { a } else { b }
}

/// The smaller of two sizes.
const fn min(a: usize, b: usize) -> usize {
    if a < b { a } else { b }
}

/// Rows staged at once for an int8 layer: as many as fit [`STAGE_MAX`], rounded down to a
/// multiple of the x86-64 panel height when at least one panel fits (on every target, so
/// that the plan is the same everywhere).
pub const fn block_rows(l: &LayerLayout) -> usize {
    use crate::kernels::int8::PANEL_I16;
    if l.reduction == 0 {
        return 0;
    }
    let fit = STAGE_MAX / l.reduction;
    if fit >= PANEL_I16 && l.rows >= PANEL_I16 {
        min(
            fit / PANEL_I16 * PANEL_I16,
            l.rows.next_multiple_of(PANEL_I16),
        )
    } else {
        // `fit` clamped to `1..=max(rows, 1)`.
        min(max(fit, 1), max(l.rows, 1))
    }
}

/// For an int8 transposed convolution whose staged rows are too few for a panel: the rows
/// staged at once when the weights are staged one parity class at a time (each output
/// voxel reads only its class's eighth of every row), if that makes whole panels. Every
/// target's kernels use it (on the devices it keeps the Cortex-M tiles' two rows a block).
pub const fn parity_block_rows(l: &LayerLayout) -> Option<usize> {
    use crate::kernels::int8::PANEL_I16;
    let cols = l.reduction / 8;
    let split = matches!(l.layer.op, Op::ConvTranspose3d { .. })
        && block_rows(l) < PANEL_I16
        && l.reduction.is_multiple_of(16)
        && cols > 0;
    let fit = if split { STAGE_MAX / cols } else { 0 };
    if fit >= PANEL_I16 {
        Some(min(
            fit / PANEL_I16 * PANEL_I16,
            l.rows.next_multiple_of(PANEL_I16),
        ))
    } else {
        None
    }
}

/// The values of one output slice of a 3-D layer.
const fn plane_len(l: &LayerLayout) -> usize {
    match l.layer.op {
        // `checked_div`: sizes are never 0 in a valid config; no division-by-zero panic path.
        Op::ConvTranspose3d { size, .. } => match l.output_len.checked_div(2 * size) {
            Some(v) => v,
            None => 0,
        },
        Op::Conv3d { size, .. } => match l.output_len.checked_div(size) {
            Some(v) => v,
            None => 0,
        },
        _ => l.output_len,
    }
}

/// Whether `l`, the shape network's last layer, is a one-channel 3x3x3 convolution whose
/// sizes let it run planar ([`crate::kernels::planar`]). The plan then gives the ring of
/// its input slices room for planar slices, on every target (so that the arena is the same
/// function of the config everywhere), whether or not the precision's kernels use them.
pub const fn planar_final(l: &LayerLayout) -> bool {
    match l.layer.op {
        Op::Conv3d { size, cin, .. } => {
            l.rows == 1 && crate::kernels::planar::usable(size, crate::model::layout::padded(cin))
        }
        _ => false,
    }
}

/// Whether this target's int8 kernels run the final layer planar when [`planar_final`]
/// allows (the outer-product hosts: x86-64, wasm32 with SIMD128); the f32 kernels always
/// do. Where they do not (the devices: Cortex-M, RISC-V), the plan gives the ring of the
/// final layer's input no planar room ([`ring1_slot`]): a device's plan does not pay for a
/// host's layout (3,072 B at the paper's sizes).
pub const INT8_PLANAR: bool = cfg!(mvc_panels);

/// The values per slot of the ring holding the final layer's input slices (`plane` values
/// each, or a planar slice when the kernels run it `planar` and [`planar_final`] allows).
pub const fn ring1_slot(last: &LayerLayout, plane: usize, planar: bool) -> usize {
    match last.layer.op {
        Op::Conv3d { size, cin, .. } if planar && planar_final(last) => max(
            crate::kernels::planar::slice_len(size, crate::model::layout::padded(cin)),
            plane,
        ),
        _ => plane,
    }
}

/// The streamed chain's input (the output of the layer before the streamed transposed
/// convolution `l0`) as held in phase 2: `(stored, wide)` elements. The f32 path and the
/// wide int8 plan keep it as it is (`(input_len, 0)`); the compact int8 plan (`narrow`:
/// [`COMPACT`]) narrows it to `i8`, two values per element
/// ([`crate::kernels::int8::narrow_i8`]), followed by `wide` elements holding two of its
/// z-slices widened back to `i16` (`l0` reads two consecutive input slices per output
/// slice, in increasing order, so each slice is widened once).
pub const fn chain_input(l0: &LayerLayout, narrow: bool) -> (usize, usize) {
    let slice = match l0.layer.op {
        Op::ConvTranspose3d { size, .. } => match l0.input_len.checked_div(size) {
            Some(v) => v,
            None => 0,
        },
        _ => 0,
    };
    if narrow && slice > 0 {
        (l0.input_len.div_ceil(2), 2 * slice)
    } else {
        (l0.input_len, 0)
    }
}

/// Whether the compact int8 plan ([`COMPACT`]) computes the 3x3 convolution `conv` and the
/// 2x2 max pooling `pool` after it together, [`fused_rows`] convolution output rows at a
/// time (a band of [`fused_band`] elements, in the buffer the input is not in), each band's
/// pooled rows written over the convolution's input in place: when the weights are staged in one block
/// (a block per band would restage them), the pooling halves the convolution's map, and a
/// pooled row is no longer than an input row (so pooled rows `0..m` end before input row
/// `2 m - 1`, the first that the next band reads).
pub const fn fused_pool(conv: &LayerLayout, pool: &LayerLayout) -> bool {
    match (conv.layer.op, pool.layer.op) {
        (Op::Conv2d { size, cin, cout }, Op::MaxPool2d { size: s, channels }) => {
            use crate::model::layout::padded;
            let (cin, cout) = (padded(cin), padded(cout));
            s == size
                && size >= 2
                && size.is_multiple_of(2)
                && padded(channels) == cout
                && size / 2 * cout <= size * cin
                && block_rows(conv) >= conv.rows
        }
        _ => false,
    }
}

/// The convolution rows of one band of a fused convolution ([`fused_pool`]): 8 where they
/// divide the map (fewer bands: the border columns are blocked down a band's rows), else 4
/// or 2.
pub const fn fused_rows(conv: &LayerLayout) -> usize {
    match conv.layer.op {
        Op::Conv2d { size, .. } if size.is_multiple_of(8) => 8,
        Op::Conv2d { size, .. } if size.is_multiple_of(4) => 4,
        _ => 2,
    }
}

/// The elements of one band of a fused convolution ([`fused_pool`], [`fused_rows`]).
pub const fn fused_band(conv: &LayerLayout) -> usize {
    match conv.layer.op {
        Op::Conv2d { size, cout, .. } => {
            fused_rows(conv) * size * crate::model::layout::padded(cout)
        }
        _ => 0,
    }
}

/// The arena plan of one network. A `const fn` of the network sizes (`config.net`; no other
/// field of the config matters) and the precision, so that a firmware can size a static
/// arena at compile time (see [`crate::arch::NetConfig::arena_len`]).
pub const fn plan(config: &ModelConfig, precision: Precision, net: Net) -> Plan {
    plan_of(config, precision, net, COMPACT, INT8_PLANAR)
}

/// [`plan`] with the compact plan (`compact`, for int8 only) or the wide one, whichever
/// the target runs ([`COMPACT`]), and int8 kernels that run the final layer planar or not
/// ([`INT8_PLANAR`]): for the tests of every target's plan on one host.
pub(crate) const fn plan_of(
    config: &ModelConfig,
    precision: Precision,
    net: Net,
    compact: bool,
    int8_planar: bool,
) -> Plan {
    let shape = matches!(net, Net::Shape);
    let n = if shape {
        SHAPE_LAYERS
    } else {
        ENCODER_LAYERS + config.net.pose_head_count()
    };
    let streamed = if shape { min(STREAMED, n) } else { 0 };
    let encoder = ENCODER_LAYERS;
    let int8 = matches!(precision, Precision::Int8);
    let compact = int8 && compact;
    let image = config.net.image_size * config.net.image_size * 4;
    // Lengths held by each buffer, and which holds the current activation (true = A).
    let (mut a_len, mut b_len, mut in_a) = (image, 0usize, true);
    let mut stage_len = 0;
    let mut heads = 0;
    let mut i = 0;
    while i < n {
        let Some(l) = layer_layout(config, net, i) else {
            i += 1;
            continue;
        };
        if int8 {
            stage_len = max(stage_len, block_rows(&l) * l.reduction);
            if let Some(rows) = parity_block_rows(&l) {
                stage_len = max(stage_len, rows * l.reduction / 8);
            }
        }
        let fused = if compact && i + 1 + streamed < n && i + 1 < encoder {
            match layer_layout(config, net, i + 1) {
                Some(pool) => fused_pool(&l, &pool),
                None => false,
            }
        } else {
            false
        };
        if fused {
            // The band in the other buffer; the pooled output over the input.
            if in_a {
                b_len = max(b_len, fused_band(&l));
            } else {
                a_len = max(a_len, fused_band(&l));
            }
            i += 2;
            continue;
        }
        if i + streamed >= n {
            // Streamed: planned below.
        } else if !shape && i >= encoder {
            // Heads all read the feature and write side by side into the other buffer.
            heads += l.output_len;
            if in_a {
                b_len = max(b_len, heads);
            } else {
                a_len = max(a_len, heads);
            }
        } else {
            if in_a {
                b_len = max(b_len, l.output_len);
            } else {
                a_len = max(a_len, l.output_len);
            }
            in_a = !in_a;
        }
        i += 1;
    }
    let mut p = Plan {
        a: b_len,
        stage: 0,
        stage_len,
        rings: [0; 3],
        ring_planes: [0; 3],
        total: 0,
    };
    let mut end = b_len + a_len;
    if streamed == STREAMED {
        let ls = (
            layer_layout(config, net, n - 3),
            layer_layout(config, net, n - 2),
            layer_layout(config, net, n - 1),
        );
        if let (Some(l0), Some(l1), Some(l2)) = ls {
            let (stored, wide) = chain_input(&l0, compact);
            let chain = stored + wide;
            // Ring 0 holds two slices: each output slice of the second streamed layer reads
            // two consecutive ones, in increasing order.
            let rings = [
                2 * plane_len(&l0),
                3 * ring1_slot(&l2, plane_len(&l1), !int8 || int8_planar),
                if int8 { plane_len(&l2) } else { 0 },
            ];
            let total = rings[0] + rings[1] + rings[2];
            let start = if !in_a {
                chain
            } else if total <= b_len {
                0
            } else {
                b_len + chain
            };
            p.rings = [start, start + rings[0], start + rings[0] + rings[1]];
            p.ring_planes = [plane_len(&l0), plane_len(&l1), plane_len(&l2)];
            end = max(end, start + total);
            if in_a {
                end = max(end, b_len + chain);
            }
        }
    }
    p.stage = end;
    p.total = end + stage_len;
    p
}

/// Elements of arena one network needs (`f32` values for [`Precision::F32`], `i16` values
/// for [`Precision::Int8`]). A `const fn` of `config.net` and the precision.
pub const fn arena_len(config: &ModelConfig, precision: Precision, net: Net) -> usize {
    plan(config, precision, net).total
}

/// Bytes of arena one network needs. A `const fn`, as [`arena_len`].
pub const fn arena_bytes(config: &ModelConfig, precision: Precision, net: Net) -> usize {
    let size = match precision {
        Precision::F32 => 4,
        Precision::Int8 => 2,
    };
    arena_len(config, precision, net) * size
}

impl crate::arch::NetConfig {
    /// Elements of arena that both networks of a model with these sizes and `precision` need
    /// (`f32` values for [`Precision::F32`], `i16` for [`Precision::Int8`]): the larger of
    /// [`arena_len`] for the shape and pose networks. [`Model::arena_len`] of every such
    /// model is this value (it calls this function), so a firmware that knows its model's
    /// sizes at compile time can size a static arena without a build script:
    ///
    /// ```
    /// use mvc_infer::arch::NetConfig;
    /// use mvc_infer::model::{Model, Precision};
    /// use mvc_infer::{arena, shape};
    ///
    /// /// The arena of an int8 model of the `TINY` sizes, in `i16` values.
    /// const ARENA_I16: usize = NetConfig::TINY.arena_len(Precision::Int8);
    /// /// The firmware's RAM: a type whose size is known at compile time, to put in a
    /// /// `static` (behind the firmware's own cell or mutex) or on the stack.
    /// struct Memory {
    ///     arena: [i16; ARENA_I16],
    ///     occupancy: [u8; 32 * 32 * 32],
    /// }
    /// // One network's arena, also in const context.
    /// const POSE_I16: usize = arena::arena_len(
    ///     &mvc_infer::model::ModelConfig::new(NetConfig::TINY),
    ///     Precision::Int8,
    ///     mvc_infer::model::Net::Pose,
    /// );
    /// const _: () = assert!(POSE_I16 <= ARENA_I16);
    ///
    /// fn run(blob: &[u8], image: &[u8], mem: &mut Memory) -> Result<(), mvc_infer::Error> {
    ///     let model = Model::parse(blob)?;
    ///     // A blob of the TINY sizes needs exactly `ARENA_I16` values; a larger model gets
    ///     // `Error::BufferSize` for the arena from the predict calls.
    ///     debug_assert!(model.config().net != NetConfig::TINY || model.arena_len() == ARENA_I16);
    ///     shape::predict_int8(&model, image, &mut mem.arena, &mut mem.occupancy)
    /// }
    /// # let _ = run;
    /// ```
    ///
    /// [`Model::arena_len`]: crate::model::Model::arena_len
    pub const fn arena_len(&self, precision: Precision) -> usize {
        let config = ModelConfig::new(*self);
        max(
            arena_len(&config, precision, Net::Shape),
            arena_len(&config, precision, Net::Pose),
        )
    }
}

impl crate::model::Model<'_> {
    /// Elements of arena that both networks of this model need (`f32` for an f32 model,
    /// `i16` for an int8 one): [`crate::arch::NetConfig::arena_len`] of its network sizes
    /// (the larger of [`arena_len`] for the shape and pose networks), which is a `const fn`.
    pub fn arena_len(&self) -> usize {
        self.config().net.arena_len(self.precision())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::NetConfig;

    /// Both networks' int8 arena per preset, evaluated in const context (`docs/EMBEDDING.md`
    /// gives these figures).
    const PAPER_I16: usize = NetConfig::PAPER.arena_len(Precision::Int8);
    const SMALL_I16: usize = NetConfig::SMALL.arena_len(Precision::Int8);
    const TINY_I16: usize = NetConfig::TINY.arena_len(Precision::Int8);
    /// A static sized by the const fn (the compiler evaluates the whole plan).
    static TINY_ARENA: [i16; TINY_I16] = [0; TINY_I16];
    /// One network's plan in const context.
    const TINY_POSE: Plan = plan(
        &ModelConfig::new(NetConfig::TINY),
        Precision::Int8,
        Net::Pose,
    );

    #[test]
    fn const_sizes_are_the_runtime_sizes() {
        assert_eq!(
            [PAPER_I16, SMALL_I16, TINY_I16, TINY_ARENA.len()],
            [59904, 28672, 9600, 9600]
        );
        let tiny = ModelConfig::new(NetConfig::TINY);
        assert_eq!(TINY_POSE, plan(&tiny, Precision::Int8, Net::Pose));
        // The host runs the compact plan (the devices'); wasm32 the wide one, whose sizes
        // the host checks here with `plan_of` (main's before the two-slice ring 0: 72192,
        // 40960, 10368).
        let paper = ModelConfig::new(NetConfig::PAPER);
        let shape = |compact| plan_of(&paper, Precision::Int8, Net::Shape, compact, true);
        assert_eq!(plan(&paper, Precision::Int8, Net::Shape), shape(true));
        assert_ne!(shape(true), shape(false));
        let wide = |net| {
            let c = ModelConfig::new(net);
            let len = |n| plan_of(&c, Precision::Int8, n, false, true).total;
            len(Net::Shape).max(len(Net::Pose))
        };
        assert_eq!(
            [NetConfig::PAPER, NetConfig::SMALL, NetConfig::TINY].map(wide),
            [64000, 40960, 9856]
        );
        for net in [NetConfig::PAPER, NetConfig::SMALL, NetConfig::TINY] {
            for predict_translation in [false, true] {
                let net = NetConfig {
                    predict_translation,
                    ..net
                };
                // Only the network sizes matter, not the camera or loss settings.
                let c = ModelConfig {
                    depth_count: 7,
                    background_depth: 9.0,
                    ..ModelConfig::new(net)
                };
                for p in [Precision::F32, Precision::Int8] {
                    let both = arena_len(&c, p, Net::Shape).max(arena_len(&c, p, Net::Pose));
                    assert_eq!(net.arena_len(p), both, "{net:?} {p:?}");
                    for n in [Net::Shape, Net::Pose] {
                        let (compact, wide) = (
                            plan_of(&c, p, n, true, true),
                            plan_of(&c, p, n, false, true),
                        );
                        assert_eq!(plan(&c, p, n), plan_of(&c, p, n, COMPACT, INT8_PLANAR));
                        // The compact plan never needs more; f32 has one plan.
                        assert!(compact.total <= wide.total, "{net:?} {p:?} {n:?}");
                        if p == Precision::F32 {
                            assert_eq!(compact, wide);
                        }
                    }
                    let size = if p == Precision::Int8 { 2 } else { 4 };
                    assert_eq!(
                        arena_bytes(&c, p, Net::Pose),
                        size * arena_len(&c, p, Net::Pose)
                    );
                }
            }
        }
    }

    #[test]
    fn parsed_models_need_the_const_size() {
        // The fuzz seeds: models of the TINY sizes, int8 without the translation head, f32
        // with it.
        const F32_NET: NetConfig = NetConfig {
            predict_translation: true,
            ..NetConfig::TINY
        };
        const F32: usize = F32_NET.arena_len(Precision::F32);
        const INT8_POSE: usize = arena_len(
            &ModelConfig::new(NetConfig::TINY),
            Precision::Int8,
            Net::Pose,
        );
        let image = std::vec![100u8; 32 * 32 * 3];

        let m =
            crate::model::Model::parse(include_bytes!("../../fuzz/seeds/tiny-int8.mvc")).unwrap();
        assert_eq!(
            (m.config().net, m.precision()),
            (NetConfig::TINY, Precision::Int8)
        );
        assert_eq!(m.arena_len(), TINY_I16);
        // The const size is enough to run; one value less for the pose network is not.
        let mut arena = [0i16; TINY_I16];
        crate::pose::predict_int8(&m, &image, &mut arena).unwrap();
        let short = &mut arena[..INT8_POSE - 1];
        assert!(crate::pose::predict_int8(&m, &image, short).is_err());

        let m =
            crate::model::Model::parse(include_bytes!("../../fuzz/seeds/tiny-f32.mvc")).unwrap();
        assert_eq!((m.config().net, m.precision()), (F32_NET, Precision::F32));
        assert_eq!(m.arena_len(), F32);
        let mut arena = [0.0f32; F32];
        crate::pose::predict_f32(&m, &image, &mut arena).unwrap();
    }

    #[test]
    fn paper_int8_shape_fits_160_kib() {
        let c = ModelConfig::new(NetConfig::PAPER);
        let int8 = arena_bytes(&c, Precision::Int8, Net::Shape);
        assert!(int8 <= 160 * 1024, "{int8}");
        let p = plan(&c, Precision::Int8, Net::Shape);
        // The rings do not overlap the streamed chain's input (8^3 x 32 values at offset 0,
        // narrowed to 8^3 x 16 elements, then two widened slices of 8^2 x 32; in the wide
        // plan as they are).
        assert_eq!(p.rings[0], 8 * 8 * 8 * 16 + 2 * 8 * 8 * 32);
        let wide = plan_of(&c, Precision::Int8, Net::Shape, false, true);
        assert_eq!(wide.rings[0], 8 * 8 * 8 * 32);
        // The wide plan's arenas (docs/INFERENCE.md, "Memory").
        let wide_pose = plan_of(&c, Precision::Int8, Net::Pose, false, true);
        assert_eq!([wide.total, wide_pose.total], [64000, 61440]);
        // The devices' plan (compact, no planar room in the final layer's ring): three
        // slots of `32^2 x 8` values instead of `32 x 8 x 34` (docs/EMBEDDING.md).
        let device = plan_of(&c, Precision::Int8, Net::Shape, true, false);
        assert_eq!(device.total, 58368);
        assert_eq!(device.rings[2] - device.rings[1], 3 * 32 * 32 * 8);
        assert!(
            arena_len(&c, Precision::F32, Net::Pose) <= arena_len(&c, Precision::F32, Net::Shape)
        );
    }
}
