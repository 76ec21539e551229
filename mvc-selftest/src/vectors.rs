//! A test-vector folder, as the host tool (`mvc selftest`) writes it and the firmware build,
//! the wasm test and the checks read it: raw little-endian files, no header, sized by the
//! model's config.
//!
//! | file | content |
//! |---|---|
//! | [`MODEL`] | the int8 blob (`mvc export --format int8`) |
//! | [`IMAGE`] | the RGB image, interleaved bytes, `image_size^2 * 3` |
//! | [`DEPTH`] | the depth observation, `u16` in [`crate::DEPTH_SCALE`] units, one per pixel of the config's intrinsics |
//! | [`OCCUPANCY`] | the host's shape output, `G^3` bytes `[z][y][x]` |
//! | [`POSE`] | the host's pose as `f32`: per hypothesis azimuth, elevation, probability, then the translation ([`pose_floats`]) |
//! | [`EXPECTED`] | the host's report ([`crate::report`]) |
//! | [`NATIVE`] | the host's native int8 shape and pose times, `shape_int8_ms <median>` and `pose_int8_ms <median>` lines |

use mvc_infer::pose::PosePrediction;

/// The model blob.
pub const MODEL: &str = "model.mvc";
/// The input image.
pub const IMAGE: &str = "image.rgb";
/// The depth observation.
pub const DEPTH: &str = "depth.u16";
/// The host's occupancy grid.
pub const OCCUPANCY: &str = "occupancy.u8";
/// The host's pose, as floats.
pub const POSE: &str = "pose.f32";
/// The host's report.
pub const EXPECTED: &str = "expected.txt";

/// The host's native timing.
pub const NATIVE: &str = "native.txt";

/// Floats of [`pose_floats`] for `k` hypotheses.
pub const fn pose_len(k: usize) -> usize {
    3 * k + 3
}

/// Writes a pose prediction as floats into `out` (per hypothesis azimuth, elevation and
/// probability, then the translation); returns how many were written (at most
/// [`pose_len`] of the hypotheses, fewer if `out` is short).
pub fn pose_floats(p: &PosePrediction, out: &mut [f32]) -> usize {
    let values = p
        .hypotheses
        .iter()
        .flat_map(|h| [h.azimuth, h.elevation, h.probability])
        .chain(p.translation.to_array());
    let mut n = 0;
    for (o, v) in out.iter_mut().zip(values) {
        *o = v;
        n += 1;
    }
    n
}
