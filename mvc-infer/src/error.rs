//! The crate's one error type. Every fallible function returns [`Error`]; nothing in this crate
//! panics on any input.

use core::fmt;

/// Which caller-provided buffer or input an [`Error`] is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Input {
    /// The occupancy grid.
    Grid,
    /// The gradient buffer for the occupancy grid.
    GridGradient,
    /// The observed depth or mask image.
    Observation,
    /// An output image (expected depth, expected mask).
    Output,
    /// The list of depth samples along each ray.
    DepthSamples,
    /// A per-event buffer (event probabilities of one ray).
    Events,
    /// Camera intrinsics.
    Intrinsics,
    /// A rotation (quaternion, matrix, or angles).
    Rotation,
    /// A translation.
    Translation,
    /// A scalar setting (background depth, background weight, step size...).
    Setting,
    /// The input RGB image of a network.
    Image,
    /// The caller's scratch arena.
    Arena,
    /// A network output buffer (occupancy grid).
    Prediction,
}

impl fmt::Display for Input {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Input::Grid => "occupancy grid",
            Input::GridGradient => "grid gradient buffer",
            Input::Observation => "observation image",
            Input::Output => "output image",
            Input::DepthSamples => "depth samples",
            Input::Events => "event buffer",
            Input::Intrinsics => "camera intrinsics",
            Input::Rotation => "rotation",
            Input::Translation => "translation",
            Input::Setting => "setting",
            Input::Image => "input image",
            Input::Arena => "scratch arena",
            Input::Prediction => "prediction buffer",
        })
    }
}

/// Everything that can go wrong in `mvc-infer`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Error {
    /// A buffer has the wrong number of elements.
    BufferSize {
        /// Which buffer.
        input: Input,
        /// The number of elements it must have.
        expected: usize,
        /// The number it has.
        actual: usize,
    },
    /// An input holds a NaN or an infinity.
    NonFinite {
        /// Which input.
        input: Input,
    },
    /// A focal length is zero (or the image has no pixels).
    DegenerateIntrinsics,
    /// A quaternion of zero length cannot be normalised into a rotation.
    ZeroQuaternion,
    /// The depth-sample list is empty.
    EmptyDepthSamples,
    /// The depth-sample list is not strictly increasing.
    UnsortedDepthSamples,
    /// The depth-sample list is longer than [`crate::consistency::MAX_DEPTH_SAMPLES`].
    TooManyDepthSamples {
        /// The number given.
        count: usize,
    },
    /// A grid must have at least 2 cells a side.
    GridTooSmall {
        /// The size given.
        size: usize,
    },
    /// A setting is outside its valid range (e.g. a negative background weight).
    InvalidSetting,
    /// A model blob does not start with the `.mvc` magic bytes.
    BadMagic,
    /// A model blob has a format version this crate does not read.
    UnsupportedVersion {
        /// The version in the blob.
        version: u16,
    },
    /// A model blob is shorter than its header says, or a length field does not fit the blob.
    Truncated {
        /// The length the header implies, bytes (saturated).
        needed: usize,
        /// The blob's length, bytes.
        actual: usize,
    },
    /// The CRC-32 stored at the end of a model blob does not match its contents.
    ChecksumMismatch {
        /// The stored checksum.
        stored: u32,
        /// The checksum of the bytes.
        computed: u32,
    },
    /// A model blob's fixed header is inconsistent (unknown precision, a misplaced payload,
    /// nonzero reserved bytes, too many tensors).
    InvalidHeader,
    /// A model blob's architecture config is invalid (a size out of range, a bad float...).
    InvalidConfig,
    /// A model blob's tensor table entry `index` is malformed (unknown role or type, wrong
    /// size, misaligned, overlapping, outside the payload, or with invalid values).
    InvalidTensor {
        /// Index of the entry in the tensor table.
        index: usize,
    },
    /// A layer of a model blob lacks a tensor it needs, or has one twice.
    MissingTensor {
        /// Which network (0 shape, 1 pose).
        net: u8,
        /// Layer index in that network (255 for the network's input tensors).
        layer: u8,
        /// Role code of the tensor (see `model::format::Role`).
        role: u8,
    },
    /// The model holds weights of another precision than the entry point needs (an f32 blob
    /// given to the int8 path or the reverse).
    WrongPrecision,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::BufferSize {
                input,
                expected,
                actual,
            } => write!(f, "{input} has {actual} elements, expected {expected}"),
            Error::NonFinite { input } => write!(f, "{input} holds a NaN or an infinity"),
            Error::DegenerateIntrinsics => {
                f.write_str("camera intrinsics are degenerate (zero focal length or no pixels)")
            }
            Error::ZeroQuaternion => f.write_str("quaternion has zero length"),
            Error::EmptyDepthSamples => f.write_str("depth-sample list is empty"),
            Error::UnsortedDepthSamples => {
                f.write_str("depth-sample list is not strictly increasing")
            }
            Error::TooManyDepthSamples { count } => write!(
                f,
                "{count} depth samples, at most {} supported",
                crate::consistency::MAX_DEPTH_SAMPLES
            ),
            Error::GridTooSmall { size } => {
                write!(f, "grid of {size} cells a side, at least 2 needed")
            }
            Error::InvalidSetting => f.write_str("a setting is outside its valid range"),
            Error::BadMagic => f.write_str("not an .mvc model (bad magic bytes)"),
            Error::UnsupportedVersion { version } => {
                write!(f, ".mvc format version {version} is not supported")
            }
            Error::Truncated { needed, actual } => {
                write!(
                    f,
                    "model blob has {actual} bytes, its header needs {needed}"
                )
            }
            Error::ChecksumMismatch { stored, computed } => write!(
                f,
                "model blob checksum mismatch: stored {stored:#010x}, computed {computed:#010x}"
            ),
            Error::InvalidHeader => f.write_str("model blob header is inconsistent"),
            Error::InvalidConfig => f.write_str("model blob holds an invalid architecture config"),
            Error::InvalidTensor { index } => {
                write!(f, "model tensor table entry {index} is invalid")
            }
            Error::MissingTensor { net, layer, role } => write!(
                f,
                "model lacks (or repeats) tensor role {role} of network {net} layer {layer}"
            ),
            Error::WrongPrecision => {
                f.write_str("model precision (f32 or int8) does not match the entry point")
            }
        }
    }
}

impl core::error::Error for Error {}

/// Checks that `values` holds only finite numbers.
pub(crate) fn check_finite(values: &[f32], input: Input) -> Result<(), Error> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite { input })
    }
}

/// Checks that a buffer has `expected` elements.
pub(crate) fn check_len(actual: usize, expected: usize, input: Input) -> Result<(), Error> {
    if actual == expected {
        Ok(())
    } else {
        Err(Error::BufferSize {
            input,
            expected,
            actual,
        })
    }
}
