//! The pose heads' decode, defined once: how the activated outputs of the pose network's
//! dense heads ([`crate::arch::NetConfig::pose_heads`]) become angles and a translation. The
//! trainer (`mvc-train`'s pose network, forward and backward), the f32 inference and the
//! int8 inference (in integers, [`azimuth_fixed`]) all call these functions.
//!
//! - azimuth of hypothesis `k` of `K`: `2 pi s + 2 pi k / K` (radians; `s` the sigmoid
//!   output), so hypothesis `k` covers `[2 pi k / K, 2 pi (k / K + 1)]`;
//! - elevation: `elevation_min + elevation_range s`;
//! - translation (when predicted): `(0, 0, DEFAULT_DISTANCE) + TRANSLATION_RANGE tanh(z)`.
//!
//! Each map is affine in the activation; its slope ([`AZIMUTH_GAIN`], [`elevation_gain`],
//! [`TRANSLATION_GAIN`]) is what the trainer's backward multiplies by.

use core::f32::consts::TAU;

use crate::arch::{NetConfig, TRANSLATION_RANGE};
use crate::geometry::{DEFAULT_DISTANCE, Vec3};

/// `d azimuth / d s`: radians per unit of the azimuth head's sigmoid output.
pub const AZIMUTH_GAIN: f32 = TAU;
/// `d translation / d tanh`: grid units per unit of the translation head's tanh output.
pub const TRANSLATION_GAIN: f32 = TRANSLATION_RANGE;

/// The azimuth (radians) of hypothesis `k` of `hypotheses` from its sigmoid output `s`:
/// `2 pi s + 2 pi k / K`, in `[0, 4 pi)` for `s` in `[0, 1]` (not wrapped: the trainer's
/// value; [`wrap_azimuth`] brings it into `[0, 2 pi)`).
#[inline]
pub fn azimuth(s: f32, k: usize, hypotheses: usize) -> f32 {
    AZIMUTH_GAIN * s + TAU * k as f32 / hypotheses as f32
}

/// An azimuth of [`azimuth`] (below `4 pi`) in `[0, 2 pi)`, by one subtraction.
#[inline]
pub fn wrap_azimuth(a: f32) -> f32 {
    if a >= TAU { a - TAU } else { a }
}

/// The elevation (radians) from the elevation head's sigmoid output `s`.
#[inline]
pub fn elevation(s: f32, net: &NetConfig) -> f32 {
    net.elevation_min + net.elevation_range * s
}

/// `d elevation / d s`: the config's elevation range.
#[inline]
pub fn elevation_gain(net: &NetConfig) -> f32 {
    net.elevation_range
}

/// Component `axis` (0 = x, 1 = y, 2 = z) of the translation from the translation head's
/// tanh output `t`: `TRANSLATION_RANGE t`, plus [`DEFAULT_DISTANCE`] on z.
#[inline]
pub fn translation_axis(axis: usize, t: f32) -> f32 {
    let base = if axis == 2 { DEFAULT_DISTANCE } else { 0.0 };
    base + TRANSLATION_GAIN * t
}

/// The translation from the translation head's three tanh outputs.
#[inline]
pub fn translation(t: [f32; 3]) -> Vec3 {
    Vec3::new(
        translation_axis(0, t[0]),
        translation_axis(1, t[1]),
        translation_axis(2, t[2]),
    )
}

/// The translation of a model that does not predict one: `(0, 0, DEFAULT_DISTANCE)`.
pub const DEFAULT_TRANSLATION: Vec3 = Vec3::new(0.0, 0.0, DEFAULT_DISTANCE);

/// [`azimuth`] in integers: the sigmoid output `s` in Q16 (`65535` = 1) to the wrapped
/// azimuth in 1/65536 of a turn (rounded), plus `k / K` of a turn, modulo a turn.
#[inline]
pub fn azimuth_fixed(s: u16, k: usize, hypotheses: usize) -> u16 {
    let turns = (u32::from(s) * 65536 + 32767) / 65535;
    let offset = (k as u32 * 65536) / hypotheses.max(1) as u32;
    ((turns + offset) & 0xFFFF) as u16
}

/// An azimuth of [`azimuth_fixed`] (1/65536 of a turn) in radians.
#[inline]
pub fn azimuth_from_fixed(a: u16) -> f32 {
    f32::from(a) / 65536.0 * TAU
}

/// [`elevation`] of a Q16 sigmoid output (`65535` = 1).
#[inline]
pub fn elevation_from_fixed(s: u16, net: &NetConfig) -> f32 {
    net.elevation_min + net.elevation_range * f32::from(s) / 65535.0
}

/// [`translation`] of the Q16 values of `(tanh + 1) / 2` per axis (`65535` = 1).
#[inline]
pub fn translation_from_fixed(t: [u16; 3]) -> Vec3 {
    let tanh = |v: u16| 2.0 * f32::from(v) / 65535.0 - 1.0;
    translation([tanh(t[0]), tanh(t[1]), tanh(t[2])])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hypotheses_tile_the_circle() {
        let k = 8;
        for h in 0..k {
            let lo = azimuth(0.0, h, k);
            let hi = azimuth(1.0, h, k);
            assert!((lo - TAU * h as f32 / k as f32).abs() < 1e-6);
            assert!((hi - lo - TAU).abs() < 1e-5);
            assert!(hi < 2.0 * TAU);
            for s in [0.0, 0.3, 0.999] {
                let w = wrap_azimuth(azimuth(s, h, k));
                assert!((0.0..TAU).contains(&w), "{w}");
            }
        }
        // The slope is the gain, so the trainer's backward is the decode's derivative.
        let e = 1e-3;
        let d = (azimuth(0.5 + e, 3, 8) - azimuth(0.5 - e, 3, 8)) / (2.0 * e);
        assert!((d - AZIMUTH_GAIN).abs() < 1e-2, "{d}");
    }

    #[test]
    fn elevation_and_translation_are_affine_with_their_gains() {
        let net = NetConfig::PAPER;
        assert_eq!(elevation(0.0, &net), net.elevation_min);
        let top = elevation(1.0, &net);
        assert!((top - net.elevation_min - elevation_gain(&net)).abs() < 1e-6);
        assert_eq!(translation([0.0; 3]), DEFAULT_TRANSLATION);
        let t = translation([1.0, -1.0, 0.5]);
        assert_eq!(
            t.to_array(),
            [
                TRANSLATION_GAIN,
                -TRANSLATION_GAIN,
                DEFAULT_DISTANCE + 0.5 * TRANSLATION_GAIN
            ]
        );
    }

    #[test]
    fn fixed_point_matches_the_floats() {
        let net = NetConfig::PAPER;
        for k in [1usize, 3, 8, 64] {
            for h in 0..k {
                for s in [0u16, 1, 1000, 32768, 65534, 65535] {
                    let f = wrap_azimuth(azimuth(f32::from(s) / 65535.0, h, k));
                    let q = azimuth_from_fixed(azimuth_fixed(s, h, k));
                    // Within one step of the 1/65536-turn grid, modulo a turn.
                    let d = (f - q).abs().min(TAU - (f - q).abs());
                    assert!(d < 2.0 * TAU / 65536.0, "k {k} h {h} s {s}: {f} vs {q}");
                }
            }
        }
        for s in [0u16, 12345, 65535] {
            let f = elevation(f32::from(s) / 65535.0, &net);
            assert!((elevation_from_fixed(s, &net) - f).abs() < 1e-6);
        }
        assert_eq!(
            translation_from_fixed([0, 65535, 65535]).to_array()[0],
            -0.25
        );
        assert!((translation_from_fixed([32768; 3]).z - DEFAULT_DISTANCE).abs() < 1e-4);
        // Zero hypotheses cannot divide by zero.
        let _ = azimuth_fixed(100, 0, 0);
    }
}
