//! The byte layout of a `.mvc` blob (specified in `docs/FORMAT.md`): the fixed header, the
//! tensor table entries, the role and element-type codes. The writer (`mvc-train`'s exporter)
//! and the parser both use these definitions, so the two cannot drift apart.
//!
//! ```text
//!   0                 fixed header (HEADER_LEN bytes): magic, version, precision, counts
//!   HEADER_LEN        the architecture config (CONFIG_LEN bytes, see `model::config`)
//!   TABLE_OFFSET      tensor table: tensor_count entries of ENTRY_LEN bytes
//!   payload_offset    payload (a multiple of ALIGN from the blob start); every tensor starts
//!                     at a multiple of ALIGN
//!   end - 4           CRC-32 of every byte before it
//! ```
//! All numbers are little-endian. Values are read with `from_le_bytes`, never by casting, so
//! the blob needs no particular alignment in memory (`include_bytes!` data is 1-aligned).

use super::config::CONFIG_LEN;

/// The first four bytes of every blob.
pub const MAGIC: [u8; 4] = *b"MVCW";
/// The format version this crate writes and reads.
pub const VERSION: u16 = 3;
/// Bytes of the fixed header before the config.
pub const HEADER_LEN: usize = 32;
/// Offset of the tensor table.
pub const TABLE_OFFSET: usize = HEADER_LEN + CONFIG_LEN;
/// Bytes of one tensor table entry.
pub const ENTRY_LEN: usize = 16;
/// Alignment (from the blob start) of the payload and of every tensor in it.
pub const ALIGN: usize = 16;
/// The largest number of tensors a blob may list.
pub const MAX_TENSORS: usize = 512;
/// The `layer` value of tensors that belong to a network as a whole (its input conversion).
pub const NET_LEVEL: u8 = 255;
/// Bytes of the trailing checksum.
pub const CRC_LEN: usize = 4;

/// Offsets of the fixed header's fields.
pub mod header {
    /// `[u8; 4]`, [`super::MAGIC`].
    pub const MAGIC: usize = 0;
    /// `u16`, [`super::VERSION`].
    pub const VERSION: usize = 4;
    /// `u16`, [`super::super::Precision`] code: 0 f32, 1 int8.
    pub const PRECISION: usize = 6;
    /// `u32`, the number of tensor table entries.
    pub const TENSOR_COUNT: usize = 8;
    /// `u32`, the payload's offset from the blob start.
    pub const PAYLOAD_OFFSET: usize = 12;
    /// `u32`, the payload's length in bytes.
    pub const PAYLOAD_LEN: usize = 16;
}

/// What a tensor holds for its layer (the codes are stored in the tensor table).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Role {
    /// The weights, `[rows, reduction]` in the kernel layout of `model::layout` (f32 in
    /// panels of 16 rows, i8 row after row).
    Weight = 1,
    /// The bias, `[rows]` (f32, or i32 in units of input scale times weight scale).
    Bias = 2,
    // (Code 3 is unassigned: version 2's per-row weight scales, which int8 inference never
    // read.)
    /// Per-row requantization multipliers `M`, `[rows]` i32 in `[0, 2^31)`.
    Multiplier = 4,
    /// Per-row requantization right shifts `n` in `1..=62`, `[rows]` i8: the output is
    /// `round(acc * M / 2^n)`.
    Shift = 5,
    /// As [`Role::Multiplier`], for negative accumulators of a LeakyReLU layer (slope folded in).
    NegMultiplier = 6,
    /// As [`Role::Shift`], for negative accumulators of a LeakyReLU layer.
    NegShift = 7,
    /// The output activation's scale, `[1]` f32 (real value = `(q - zero point) * scale`).
    OutputScale = 8,
    /// The output activation's zero point, `[1]` i32 in `[-128, 127]`.
    OutputZeroPoint = 9,
    /// The output nonlinearity as a table, `[257]` u16 (see `kernels::lut`).
    Table = 10,
    /// The network's input conversion, `[3, 256]` i16: pixel value to the zero-point-free
    /// quantized input `q - zero point`, per channel.
    InputTable = 11,
    /// The network input's scale, `[1]` f32.
    InputScale = 12,
    /// The network input's zero point, `[1]` i32.
    InputZeroPoint = 13,
}

/// The number of role codes (codes are `1..=ROLE_COUNT`).
pub const ROLE_COUNT: usize = 13;

impl Role {
    /// The role of a code, if any.
    pub const fn from_code(code: u8) -> Option<Role> {
        Some(match code {
            1 => Role::Weight,
            2 => Role::Bias,
            4 => Role::Multiplier,
            5 => Role::Shift,
            6 => Role::NegMultiplier,
            7 => Role::NegShift,
            8 => Role::OutputScale,
            9 => Role::OutputZeroPoint,
            10 => Role::Table,
            11 => Role::InputTable,
            12 => Role::InputScale,
            13 => Role::InputZeroPoint,
            _ => return None,
        })
    }

    /// The slot of the role in a per-layer index (`code - 1`).
    pub const fn slot(self) -> usize {
        self as usize - 1
    }
}

/// The element type of a tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum DType {
    /// Signed 8-bit.
    I8 = 1,
    /// Signed 16-bit.
    I16 = 2,
    /// Signed 32-bit.
    I32 = 3,
    /// IEEE-754 single precision.
    F32 = 4,
    /// Unsigned 16-bit.
    U16 = 5,
}

impl DType {
    /// The type of a code, if any.
    pub const fn from_code(code: u8) -> Option<DType> {
        Some(match code {
            1 => DType::I8,
            2 => DType::I16,
            3 => DType::I32,
            4 => DType::F32,
            5 => DType::U16,
            _ => return None,
        })
    }

    /// Bytes per element.
    pub const fn size(self) -> usize {
        match self {
            DType::I8 => 1,
            DType::I16 | DType::U16 => 2,
            DType::I32 | DType::F32 => 4,
        }
    }
}

/// One tensor table entry, as stored (16 bytes; the tensor's length is `dims[0] * dims[1] *
/// dtype size`):
///
/// | bytes | field |
/// |---|---|
/// | 0 | `net`: 0 shape, 1 pose |
/// | 1 | `layer`: index in the network's layer list (pose heads follow the encoder), or [`NET_LEVEL`] |
/// | 2 | `role`: [`Role`] code |
/// | 3 | `dtype`: [`DType`] code |
/// | 4..12 | `dims`: two u32, rows then columns (a vector is `[n, 1]`) |
/// | 12..16 | `offset`: u32, from the blob start, a multiple of [`ALIGN`] |
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TensorEntry {
    /// The network (0 shape, 1 pose).
    pub net: u8,
    /// The layer, or [`NET_LEVEL`].
    pub layer: u8,
    /// The role code.
    pub role: u8,
    /// The element type code.
    pub dtype: u8,
    /// Rows and columns.
    pub dims: [u32; 2],
    /// Offset from the blob start.
    pub offset: u32,
}

impl TensorEntry {
    /// The entry's 16 bytes.
    pub fn to_bytes(&self) -> [u8; ENTRY_LEN] {
        let mut b = [0u8; ENTRY_LEN];
        b[0] = self.net;
        b[1] = self.layer;
        b[2] = self.role;
        b[3] = self.dtype;
        b[4..8].copy_from_slice(&self.dims[0].to_le_bytes());
        b[8..12].copy_from_slice(&self.dims[1].to_le_bytes());
        b[12..16].copy_from_slice(&self.offset.to_le_bytes());
        b
    }

    /// Decodes an entry from its bytes (`None` if fewer than [`ENTRY_LEN`]); the fields are
    /// not validated here.
    pub fn from_bytes(b: &[u8]) -> Option<TensorEntry> {
        let b = b.get(..ENTRY_LEN)?;
        Some(TensorEntry {
            net: b[0],
            layer: b[1],
            role: b[2],
            dtype: b[3],
            dims: [read_u32(b, 4)?, read_u32(b, 8)?],
            offset: read_u32(b, 12)?,
        })
    }

    /// The tensor's length in bytes for its dims and type, if the type is known and the
    /// product fits `usize`.
    pub fn byte_len(&self) -> Option<usize> {
        let size = DType::from_code(self.dtype)?.size();
        (self.dims[0] as usize)
            .checked_mul(self.dims[1] as usize)?
            .checked_mul(size)
    }
}

/// The little-endian `u16` at `at`, if in range.
pub fn read_u16(b: &[u8], at: usize) -> Option<u16> {
    let s = b.get(at..at.checked_add(2)?)?;
    Some(u16::from_le_bytes([s[0], s[1]]))
}

/// The little-endian `u32` at `at`, if in range.
pub fn read_u32(b: &[u8], at: usize) -> Option<u32> {
    let s = b.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

/// Rounds `n` up to a multiple of [`ALIGN`].
pub const fn align_up(n: usize) -> usize {
    n.div_ceil(ALIGN) * ALIGN
}
