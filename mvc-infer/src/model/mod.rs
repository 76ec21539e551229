//! The `.mvc` weights format: parse and validate a blob, then read its tensors in place.
//!
//! [`Model::parse`] takes the blob as `&[u8]` (so `include_bytes!` works), copies nothing,
//! checks the CRC-32, the config, and every tensor table entry against the layer lists of
//! [`crate::arch`] (role, type, shape, offset, alignment, overlap, value ranges), and returns
//! a typed [`Error`] for each failure. It does not panic and its loops are bounded by the
//! blob's length and [`format::MAX_TENSORS`]. The byte layout is in [`format`] and
//! `docs/FORMAT.md`; the kernel layout of the weights in [`layout`].
//!
//! ```
//! use mvc_infer::model::Model;
//! assert_eq!(Model::parse(b"not a model").unwrap_err(), mvc_infer::Error::Truncated {
//!     needed: mvc_infer::model::format::TABLE_OFFSET + 4, actual: 11 });
//! ```

pub mod config;
mod crc;
pub mod format;
pub mod layout;
mod validate;

pub use config::{INPUT_SCALE, ModelConfig, PIXEL_MAX};
pub use crc::{crc32, update as crc32_update};
pub use format::{DType, Role};
pub use layout::LayerLayout;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub(crate) use validate::MAX_INT8_REDUCTION;

use crate::arch::{Activation, Layer, MAX_LAYERS};
use crate::error::Error;
use format::{ENTRY_LEN, NET_LEVEL, ROLE_COUNT, TABLE_OFFSET, TensorEntry};

/// The numeric precision of a blob's weights (one per blob).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// f32 weights and activations.
    F32,
    /// int8 weights (per output channel, symmetric) and activations (per tensor,
    /// asymmetric), int32 biases, fixed-point requantization.
    Int8,
}

impl Precision {
    /// The header code.
    pub const fn code(self) -> u16 {
        match self {
            Precision::F32 => 0,
            Precision::Int8 => 1,
        }
    }
}

/// Which of the two networks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Net {
    /// The shape network `f_s`.
    Shape,
    /// The pose network `f_p` (encoder layers, then the heads).
    Pose,
}

impl Net {
    /// The tensor table code.
    pub const fn code(self) -> u8 {
        match self {
            Net::Shape => 0,
            Net::Pose => 1,
        }
    }
}

/// Slots per network in the tensor index: layers, pose heads, and the network level.
const SLOTS_PER_NET: usize = MAX_LAYERS + 4 + 1;
/// "No tensor" in the index.
const NONE: u16 = u16::MAX;

/// A validated view of a tensor's bytes in the blob.
#[derive(Clone, Copy, Debug)]
pub struct Tensor<'a> {
    /// Element type.
    pub dtype: DType,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// The little-endian elements, `rows * cols * dtype.size()` bytes.
    pub bytes: &'a [u8],
}

impl<'a> Tensor<'a> {
    /// The bytes of row `r` (empty if out of range).
    pub fn row(&self, r: usize) -> &'a [u8] {
        let w = self.cols * self.dtype.size();
        self.bytes.get(r * w..(r + 1) * w).unwrap_or(&[])
    }

    fn word(&self, i: usize) -> [u8; 4] {
        match self.bytes.get(4 * i..4 * i + 4) {
            Some(s) => [s[0], s[1], s[2], s[3]],
            None => [0; 4],
        }
    }

    fn half(&self, i: usize) -> [u8; 2] {
        match self.bytes.get(2 * i..2 * i + 2) {
            Some(s) => [s[0], s[1]],
            None => [0; 2],
        }
    }

    /// Element `i` of an f32 tensor (0 out of range).
    pub fn f32_at(&self, i: usize) -> f32 {
        f32::from_le_bytes(self.word(i))
    }

    /// Element `i` of an i32 tensor (0 out of range).
    pub fn i32_at(&self, i: usize) -> i32 {
        le_i32(self.bytes, i)
    }

    /// Element `i` of an i8 tensor (0 out of range).
    pub fn i8_at(&self, i: usize) -> i8 {
        byte_i8(self.bytes, i)
    }

    /// Element `i` of an i16 tensor (0 out of range).
    pub fn i16_at(&self, i: usize) -> i16 {
        i16::from_le_bytes(self.half(i))
    }

    /// Element `i` of a u16 tensor (0 out of range).
    pub fn u16_at(&self, i: usize) -> u16 {
        u16::from_le_bytes(self.half(i))
    }
}

/// A parsed, validated model: the config and an index of its tensors into the blob.
#[derive(Clone, Debug)]
pub struct Model<'a> {
    bytes: &'a [u8],
    config: ModelConfig,
    precision: Precision,
    /// Tensor table index per (network slot, role slot), or [`NONE`].
    index: [[u16; ROLE_COUNT]; 2 * SLOTS_PER_NET],
}

impl<'a> Model<'a> {
    /// Parses and validates a blob.
    ///
    /// # Errors
    /// [`Error::Truncated`], [`Error::BadMagic`], [`Error::UnsupportedVersion`],
    /// [`Error::ChecksumMismatch`], [`Error::InvalidConfig`], [`Error::InvalidTensor`] or
    /// [`Error::MissingTensor`]: see `docs/FORMAT.md` for what each check is.
    pub fn parse(bytes: &'a [u8]) -> Result<Model<'a>, Error> {
        validate::parse(bytes)
    }

    /// The config the blob carries.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The precision of the weights.
    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The blob.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The shape network's layers (from the config).
    pub fn shape_layers(&self) -> heapless::Vec<Layer, MAX_LAYERS> {
        self.config.net.shape_layers()
    }

    /// The pose network's layers: the encoder, then the heads as dense layers.
    pub fn pose_layers(&self) -> heapless::Vec<Layer, { MAX_LAYERS + 4 }> {
        pose_list(&self.config)
    }

    /// The tensor of `role` for layer `layer` of `net` (`layer` [`format::NET_LEVEL`] for the
    /// network's input tensors), if the blob has one.
    pub fn tensor(&self, net: Net, layer: usize, role: Role) -> Option<Tensor<'a>> {
        let slot = slot(net.code(), layer)?;
        let i = *self.index.get(slot)?.get(role.slot())?;
        if i == NONE {
            return None;
        }
        let at = TABLE_OFFSET + usize::from(i) * ENTRY_LEN;
        let e = TensorEntry::from_bytes(self.bytes.get(at..)?)?;
        let dtype = DType::from_code(e.dtype)?;
        let start = e.offset as usize;
        let (rows, cols) = (e.dims[0] as usize, e.dims[1] as usize);
        // (Wrapping: [`Model::parse`] checked the product; a wrapped length could only come
        // from a blob it rejects, and the slice below is checked either way.)
        let len = rows.wrapping_mul(cols).wrapping_mul(dtype.size());
        let bytes = self.bytes.get(start..start.checked_add(len)?)?;
        Some(Tensor {
            dtype,
            rows,
            cols,
            bytes,
        })
    }

    /// As [`Model::tensor`], with an [`Error::MissingTensor`] when absent.
    ///
    /// # Errors
    /// [`Error::MissingTensor`] (never for a tensor [`Model::parse`] requires).
    // (Out of line on wasm: a layer's setup asks for up to 7 tensors, 1 KB of module each
    // time it is inlined.)
    #[cfg_attr(target_arch = "wasm32", inline(never))]
    pub fn require(&self, net: Net, layer: usize, role: Role) -> Result<Tensor<'a>, Error> {
        self.tensor(net, layer, role).ok_or(Error::MissingTensor {
            net: net.code(),
            layer: layer.min(255) as u8,
            role: role as u8,
        })
    }
}

/// Element `i` of `i8` bytes, 0 out of range ([`Tensor::i8_at`] on a tensor's bytes, for
/// the kernels that keep only those).
#[inline(always)]
pub(crate) fn byte_i8(bytes: &[u8], i: usize) -> i8 {
    bytes.get(i).map_or(0, |&b| b as i8)
}

/// Element `i` of little-endian `i32` bytes, 0 out of range ([`Tensor::i32_at`] on a
/// tensor's bytes, for the kernels that keep only those).
#[inline(always)]
pub(crate) fn le_i32(bytes: &[u8], i: usize) -> i32 {
    match bytes.get(4 * i..4 * i + 4) {
        Some(s) => i32::from_le_bytes([s[0], s[1], s[2], s[3]]),
        None => 0,
    }
}

/// The pose network's layers as one list: the encoder, then the heads.
pub(crate) fn pose_list(config: &ModelConfig) -> heapless::Vec<Layer, { MAX_LAYERS + 4 }> {
    let mut list = heapless::Vec::new();
    for &l in config.net.pose_list().as_slice() {
        let _ = list.push(l);
    }
    list
}

/// The kernel layout of layer `index` of `net` (pose: encoder layers, then the heads).
/// A `const fn`, so that the arena plan ([`crate::arena`]) is one too.
pub const fn layer_layout(config: &ModelConfig, net: Net, index: usize) -> Option<LayerLayout> {
    match net {
        Net::Shape => LayerLayout::of(config.net.shape_list().as_slice(), index),
        Net::Pose if index < crate::arch::ENCODER_LAYERS => {
            LayerLayout::of(config.net.pose_list().as_slice(), index)
        }
        // (A head from its own definition: building the whole list cost a device more than
        // a head's 800 multiply-adds.)
        Net::Pose => match config.net.pose_head(index - crate::arch::ENCODER_LAYERS) {
            Some((_, l)) => Some(LayerLayout::head(l)),
            None => None,
        },
    }
}

/// Whether a layer ends its network with a nonlinearity read through a table (int8: it
/// requantizes to 16 bits and has a [`Role::Table`]). The layer counts are the same for every
/// config ([`crate::arch::SHAPE_LAYERS`], [`crate::arch::ENCODER_LAYERS`]); `_config` stays
/// for the callers.
pub const fn is_final(net: Net, index: usize, _config: &ModelConfig) -> bool {
    match net {
        Net::Shape => index + 1 == crate::arch::SHAPE_LAYERS,
        Net::Pose => index >= crate::arch::ENCODER_LAYERS,
    }
}

/// The index slot of a (network code, layer) pair.
fn slot(net: u8, layer: usize) -> Option<usize> {
    let l = if layer == usize::from(NET_LEVEL) {
        SLOTS_PER_NET - 1
    } else if layer < SLOTS_PER_NET - 1 {
        layer
    } else {
        return None;
    };
    (net < 2).then_some(usize::from(net) * SLOTS_PER_NET + l)
}

/// The roles a layer needs, for a precision.
pub(crate) fn required_roles(
    layer: &Layer,
    final_layer: bool,
    precision: Precision,
) -> heapless::Vec<Role, ROLE_COUNT> {
    let mut r = heapless::Vec::new();
    if matches!(layer.op, crate::arch::Op::MaxPool2d { .. }) {
        return r;
    }
    let mut add = |role| {
        let _ = r.push(role);
    };
    add(Role::Weight);
    add(Role::Bias);
    if precision == Precision::Int8 {
        add(Role::Multiplier);
        add(Role::Shift);
        if layer.activation == Activation::LeakyRelu && !final_layer {
            add(Role::NegMultiplier);
            add(Role::NegShift);
        }
        add(Role::OutputScale);
        if final_layer {
            add(Role::Table);
        } else {
            add(Role::OutputZeroPoint);
        }
    }
    r
}
