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
//!     [ input of the streamed chain | ring of 3 output slices | ring of 3 output slices |
//!       one occupancy slice (int8) ] ... [ stage (int8) ]
//! ```
//! The kernels read their inputs in place (no gathered copy per position).
//! The streamed layers compute one output z-slice at a time from the last three slices of
//! their input, so the decoder never holds its `32^3 x 8` volume (SPEC section 8). The stage
//! holds up to four rows of int8 weights widened to `i16` ([`STAGE_MAX`] values at most).

use crate::arch::{Layer, Op};
use crate::model::{LayerLayout, ModelConfig, Net, Precision, layer_layout};

/// The largest staged weight block of the int8 path, in `i16` values (32 KiB).
pub const STAGE_MAX: usize = 16384;
/// Layers at the end of the shape network computed slice by slice.
pub const STREAMED: usize = 3;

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

/// Rows staged at once for an int8 layer: as many as fit [`STAGE_MAX`], rounded down to a
/// multiple of the x86-64 panel height when at least one panel fits (on every target, so
/// that the plan is the same everywhere).
pub fn block_rows(l: &LayerLayout) -> usize {
    use crate::kernels::int8::PANEL_I16;
    if l.reduction == 0 {
        return 0;
    }
    let fit = STAGE_MAX / l.reduction;
    if fit >= PANEL_I16 && l.rows >= PANEL_I16 {
        (fit / PANEL_I16 * PANEL_I16).min(l.rows.next_multiple_of(PANEL_I16))
    } else {
        fit.clamp(1, l.rows.max(1))
    }
}

/// For an int8 transposed convolution whose staged rows are too few for a panel: the rows
/// staged at once when the weights are staged one parity class at a time (each output
/// voxel reads only its class's eighth of every row), if that makes whole panels. (Used by
/// the x86-64 kernels; planned for on every target.)
pub fn parity_block_rows(l: &LayerLayout) -> Option<usize> {
    use crate::kernels::int8::PANEL_I16;
    let cols = l.reduction / 8;
    let split = matches!(l.layer.op, Op::ConvTranspose3d { .. })
        && block_rows(l) < PANEL_I16
        && l.reduction.is_multiple_of(16)
        && cols > 0;
    let fit = if split { STAGE_MAX / cols } else { 0 };
    (fit >= PANEL_I16)
        .then(|| (fit / PANEL_I16 * PANEL_I16).min(l.rows.next_multiple_of(PANEL_I16)))
}

/// The values of one output slice of a 3-D layer.
fn plane_len(l: &LayerLayout) -> usize {
    match l.layer.op {
        Op::ConvTranspose3d { size, .. } => l.output_len / (2 * size),
        Op::Conv3d { size, .. } => l.output_len / size,
        _ => l.output_len,
    }
}

/// Whether `l`, the shape network's last layer, is a one-channel 3x3x3 convolution whose
/// sizes let it run planar ([`crate::kernels::planar`]). The plan then gives the ring of
/// its input slices room for planar slices, on every target (so that the arena is the same
/// function of the config everywhere), whether or not the precision's kernels use them.
pub fn planar_final(l: &LayerLayout) -> bool {
    match l.layer.op {
        Op::Conv3d { size, cin, .. } => {
            l.rows == 1 && crate::kernels::planar::usable(size, crate::model::layout::padded(cin))
        }
        _ => false,
    }
}

/// The values per slot of the ring holding the final layer's input slices (`plane` values
/// each, or a planar slice when [`planar_final`]).
pub fn ring1_slot(last: &LayerLayout, plane: usize) -> usize {
    match last.layer.op {
        Op::Conv3d { size, cin, .. } if planar_final(last) => {
            crate::kernels::planar::slice_len(size, crate::model::layout::padded(cin)).max(plane)
        }
        _ => plane,
    }
}

/// The arena plan of one network.
pub fn plan(config: &ModelConfig, precision: Precision, net: Net) -> Plan {
    let list: heapless::Vec<Layer, { crate::arch::MAX_LAYERS + 4 }> = match net {
        Net::Shape => config.net.shape_layers().iter().copied().collect(),
        Net::Pose => crate::model::pose_list(config),
    };
    let streamed = if net == Net::Shape {
        STREAMED.min(list.len())
    } else {
        0
    };
    let encoder = config.net.pose_layers().len();
    let int8 = precision == Precision::Int8;
    let image = config.net.image_size * config.net.image_size * 4;
    // Lengths held by each buffer, and which holds the current activation (true = A).
    let (mut a_len, mut b_len, mut in_a) = (image, 0usize, true);
    let mut stage_len = 0;
    let mut heads = 0;
    for i in 0..list.len() {
        let Some(l) = layer_layout(config, net, i) else {
            continue;
        };
        if int8 {
            stage_len = stage_len.max(block_rows(&l) * l.reduction);
            if let Some(rows) = parity_block_rows(&l) {
                stage_len = stage_len.max(rows * l.reduction / 8);
            }
        }
        if i + streamed >= list.len() {
            continue;
        }
        if net == Net::Pose && i >= encoder {
            // Heads all read the feature and write side by side into the other buffer.
            heads += l.output_len;
            if in_a {
                b_len = b_len.max(heads);
            } else {
                a_len = a_len.max(heads);
            }
            continue;
        }
        if in_a {
            b_len = b_len.max(l.output_len);
        } else {
            a_len = a_len.max(l.output_len);
        }
        in_a = !in_a;
    }
    let mut p = Plan {
        a: b_len,
        stage_len,
        ..Plan::default()
    };
    let mut end = b_len + a_len;
    if streamed == STREAMED {
        let n = list.len();
        let ls = [n - 3, n - 2, n - 1].map(|i| layer_layout(config, net, i));
        if let [Some(l0), Some(l1), Some(l2)] = ls {
            let rings = [
                3 * plane_len(&l0),
                3 * ring1_slot(&l2, plane_len(&l1)),
                if int8 { plane_len(&l2) } else { 0 },
            ];
            let total: usize = rings.iter().sum();
            let start = if !in_a {
                l0.input_len
            } else if total <= b_len {
                0
            } else {
                b_len + l0.input_len
            };
            p.rings = [start, start + rings[0], start + rings[0] + rings[1]];
            p.ring_planes = [plane_len(&l0), plane_len(&l1), plane_len(&l2)];
            end = end.max(start + total);
        }
    }
    p.stage = end;
    p.total = end + stage_len;
    p
}

/// Elements of arena the network needs (`f32` values for [`Precision::F32`], `i16` values
/// for [`Precision::Int8`]).
pub fn arena_len(config: &ModelConfig, precision: Precision, net: Net) -> usize {
    plan(config, precision, net).total
}

/// Bytes of arena the network needs.
pub fn arena_bytes(config: &ModelConfig, precision: Precision, net: Net) -> usize {
    let size = match precision {
        Precision::F32 => 4,
        Precision::Int8 => 2,
    };
    arena_len(config, precision, net) * size
}

impl crate::model::Model<'_> {
    /// Elements of arena that both networks of this model need (`f32` for an f32 model,
    /// `i16` for an int8 one): the larger of [`arena_len`] for the shape and pose networks.
    pub fn arena_len(&self) -> usize {
        let (c, p) = (self.config(), self.precision());
        arena_len(c, p, Net::Shape).max(arena_len(c, p, Net::Pose))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::NetConfig;

    #[test]
    fn paper_int8_shape_fits_160_kib() {
        let c = ModelConfig::new(NetConfig::PAPER);
        let int8 = arena_bytes(&c, Precision::Int8, Net::Shape);
        assert!(int8 <= 160 * 1024, "{int8}");
        let p = plan(&c, Precision::Int8, Net::Shape);
        // The rings do not overlap the streamed chain's input (16^3 x 32... at offset 0).
        assert!(p.rings[0] >= 8 * 8 * 8 * 32);
        assert!(
            arena_len(&c, Precision::F32, Net::Pose) <= arena_len(&c, Precision::F32, Net::Shape)
        );
    }
}
