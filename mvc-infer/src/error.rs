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

impl Input {
    /// What the input is called in messages ("occupancy grid", "input image"...).
    pub fn name(self) -> &'static str {
        match self {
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
        }
    }
}

impl fmt::Display for Input {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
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

/// Writes `v` in decimal, or (`hex`) as `0x` and 8 hexadecimal digits (as `{v:#010x}`
/// formats a `u32`), one digit at a time. (Out of line: one copy for every number.)
#[inline(never)]
fn write_number<W: fmt::Write + ?Sized>(w: &mut W, v: u64, hex: bool) -> fmt::Result {
    const DIGITS: &str = "0123456789abcdef";
    let (base, min) = if hex {
        w.write_str("0x")?;
        (16, 8)
    } else {
        (10, 1)
    };
    let mut digits = [0u8; 20];
    let (mut n, mut v) = (0, v);
    while n < digits.len() && (v > 0 || n < min) {
        if let Some(d) = digits.get_mut(n) {
            *d = (v % base) as u8;
        }
        v /= base;
        n += 1;
    }
    for &d in digits.iter().take(n).rev() {
        let d = usize::from(d);
        w.write_str(DIGITS.get(d..d + 1).unwrap_or("?"))?;
    }
    Ok(())
}

impl Error {
    /// Writes the error's message (the text [`fmt::Display`] shows) to `w` with
    /// [`fmt::Write::write_str`] only: no formatting machinery, for products that count
    /// their bytes (the wasm module).
    ///
    /// # Errors
    /// Whatever `w` returns.
    pub fn write_message<W: fmt::Write + ?Sized>(&self, w: &mut W) -> fmt::Result {
        let dec = |w: &mut W, v: usize| write_number(w, v as u64, false);
        let hex = |w: &mut W, v: u32| write_number(w, u64::from(v), true);
        let text = match *self {
            Error::BufferSize {
                input,
                expected,
                actual,
            } => {
                w.write_str(input.name())?;
                w.write_str(" has ")?;
                dec(w, actual)?;
                w.write_str(" elements, expected ")?;
                return dec(w, expected);
            }
            Error::NonFinite { input } => {
                w.write_str(input.name())?;
                " holds a NaN or an infinity"
            }
            Error::DegenerateIntrinsics => {
                "camera intrinsics are degenerate (zero focal length or no pixels)"
            }
            Error::ZeroQuaternion => "quaternion has zero length",
            Error::EmptyDepthSamples => "depth-sample list is empty",
            Error::UnsortedDepthSamples => "depth-sample list is not strictly increasing",
            Error::TooManyDepthSamples { count } => {
                dec(w, count)?;
                w.write_str(" depth samples, at most ")?;
                dec(w, crate::consistency::MAX_DEPTH_SAMPLES)?;
                " supported"
            }
            Error::GridTooSmall { size } => {
                w.write_str("grid of ")?;
                dec(w, size)?;
                " cells a side, at least 2 needed"
            }
            Error::InvalidSetting => "a setting is outside its valid range",
            Error::BadMagic => "not an .mvc model (bad magic bytes)",
            Error::UnsupportedVersion { version } => {
                w.write_str(".mvc format version ")?;
                dec(w, usize::from(version))?;
                " is not supported"
            }
            Error::Truncated { needed, actual } => {
                w.write_str("model blob has ")?;
                dec(w, actual)?;
                w.write_str(" bytes, its header needs ")?;
                return dec(w, needed);
            }
            Error::ChecksumMismatch { stored, computed } => {
                w.write_str("model blob checksum mismatch: stored ")?;
                hex(w, stored)?;
                w.write_str(", computed ")?;
                return hex(w, computed);
            }
            Error::InvalidHeader => "model blob header is inconsistent",
            Error::InvalidConfig => "model blob holds an invalid architecture config",
            Error::InvalidTensor { index } => {
                w.write_str("model tensor table entry ")?;
                dec(w, index)?;
                " is invalid"
            }
            Error::MissingTensor { net, layer, role } => {
                w.write_str("model lacks (or repeats) tensor role ")?;
                dec(w, usize::from(role))?;
                w.write_str(" of network ")?;
                dec(w, usize::from(net))?;
                w.write_str(" layer ")?;
                return dec(w, usize::from(layer));
            }
            Error::WrongPrecision => "model precision (f32 or int8) does not match the entry point",
        };
        w.write_str(text)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write_message(f)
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

#[cfg(test)]
mod tests {
    use super::{Error, Input};
    use std::format;
    use std::string::String;

    /// The messages `write_message` builds piece by piece, against the same text made by
    /// the formatting machinery (the format strings the Display impl used to have).
    #[test]
    fn messages_equal_the_formatted_text() {
        let mut checked = 0;
        let mut same = |e: Error, want: String| {
            let mut got = String::new();
            e.write_message(&mut got).unwrap();
            assert_eq!(got, want);
            assert_eq!(format!("{e}"), want);
            checked += 1;
        };
        for (input, v, w) in [
            (Input::Arena, 0usize, 7usize),
            (Input::Image, 12288, usize::MAX),
        ] {
            same(
                Error::BufferSize {
                    input,
                    expected: v,
                    actual: w,
                },
                format!("{input} has {w} elements, expected {v}"),
            );
            same(
                Error::NonFinite { input },
                format!("{input} holds a NaN or an infinity"),
            );
            same(
                Error::Truncated {
                    needed: w,
                    actual: v,
                },
                format!("model blob has {v} bytes, its header needs {w}"),
            );
            same(
                Error::InvalidTensor { index: w },
                format!("model tensor table entry {w} is invalid"),
            );
            same(
                Error::GridTooSmall { size: v },
                format!("grid of {v} cells a side, at least 2 needed"),
            );
            same(
                Error::TooManyDepthSamples { count: w },
                format!("{w} depth samples, at most 128 supported"),
            );
        }
        for (stored, computed) in [(0u32, 0xdead_beefu32), (u32::MAX, 0x10)] {
            same(
                Error::ChecksumMismatch { stored, computed },
                format!(
                    "model blob checksum mismatch: stored {stored:#010x}, computed {computed:#010x}"
                ),
            );
        }
        for version in [0u16, 9, u16::MAX] {
            same(
                Error::UnsupportedVersion { version },
                format!(".mvc format version {version} is not supported"),
            );
        }
        same(
            Error::MissingTensor {
                net: 1,
                layer: 255,
                role: 10,
            },
            String::from("model lacks (or repeats) tensor role 10 of network 1 layer 255"),
        );
        same(
            Error::WrongPrecision,
            String::from("model precision (f32 or int8) does not match the entry point"),
        );
        same(
            Error::BadMagic,
            String::from("not an .mvc model (bad magic bytes)"),
        );
        assert_eq!(checked, 20);
    }
}
