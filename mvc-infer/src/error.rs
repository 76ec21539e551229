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
