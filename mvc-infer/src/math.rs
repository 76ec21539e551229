//! The f32 path's transcendental functions (and the square root). `tanh`, `exp` and the sigmoid are `libm`'s
//! (within an ulp or two) and run a few times per pose. The occupancy, `(tanh(x) + 1) / 2`,
//! runs on every voxel (32^3 per shape), so it is computed as `1 / (1 + exp(-2 x))` with an
//! `exp` of this module ([`exp_poly`]) written without branches, so that LLVM vectorises the
//! loop over a slice ([`occupancy_slice`]). Both forms are exact in real arithmetic; the
//! sigmoid form also avoids the cancellation of `tanh(x) + 1` for negative `x`.

/// `sqrt(x)`, correctly rounded (IEEE 754) on every target: on wasm32 with SIMD128 lane 0 of
/// `f32x4.sqrt` (`libm`'s software square root is 0.3 KB of module there, and the scalar
/// `f32.sqrt` intrinsic is not stable), `libm`'s elsewhere.
#[inline]
pub fn sqrtf(x: f32) -> f32 {
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    {
        use core::arch::wasm32::{f32x4_extract_lane, f32x4_splat, f32x4_sqrt};
        f32x4_extract_lane::<0>(f32x4_sqrt(f32x4_splat(x)))
    }
    #[cfg(not(all(target_arch = "wasm32", target_feature = "simd128")))]
    {
        libm::sqrtf(x)
    }
}

/// `tanh(x)`.
#[inline]
pub fn tanhf(x: f32) -> f32 {
    libm::tanhf(x)
}

/// `exp(x)`.
#[inline]
pub fn expf(x: f32) -> f32 {
    libm::expf(x)
}

/// `1 / (1 + exp(-x))`.
#[inline]
pub fn sigmoidf(x: f32) -> f32 {
    1.0 / (1.0 + expf(-x))
}

/// `exp(x)` for `x` clamped to `[-87, 88]` (so the result and its scale are normal), to
/// about 2 ulp: `x = n ln 2 + r` (Cody-Waite, `|r| <= ln 2 / 2`), a degree-6 polynomial for
/// `exp(r)` (Cephes' `expf` coefficients), times `2^n` built in the exponent bits. Callers
/// pass finite sums (a NaN gives an unspecified value).
#[inline(always)]
pub fn exp_poly(x: f32) -> f32 {
    const LOG2E: f32 = core::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    // Adding and subtracting 1.5 * 2^23 rounds to the nearest integer (|v| < 2^22).
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.987_569_2e-4;
    let p = p * r + 1.398_2e-3;
    let p = p * r + 8.333_452e-3;
    let p = p * r + 4.166_579_6e-2;
    let p = p * r + 1.666_666_5e-1;
    let p = p * r + 0.5;
    let e = p * (r * r) + r + 1.0;
    e * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// The occupancy `(tanh(x) + 1) / 2 = 1 / (1 + exp(-2 x))` of a pre-activation.
#[inline]
pub fn occupancy(x: f32) -> f32 {
    1.0 / (1.0 + exp_poly(-2.0 * x))
}

/// [`occupancy`] of every value, in place.
pub fn occupancy_slice(values: &mut [f32]) {
    for v in values.iter_mut() {
        *v = occupancy(*v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_polynomial_exp_and_occupancy_match_libm() {
        let mut worst_exp = 0.0f64;
        let mut worst_occ = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 4.35e-4; // [-87, 87]
            let e = f64::from(exp_poly(x));
            let want = f64::from(x).exp();
            worst_exp = worst_exp.max((e - want).abs() / want);
            let y = i as f32 * 1e-4; // [-20, 20]
            let o = f64::from(occupancy(y));
            // (f64's tanh(y) + 1 cancels for negative y: the sigmoid form is the reference.)
            let want = 1.0 / (1.0 + (-2.0 * f64::from(y)).exp());
            worst_occ = worst_occ.max((o - want).abs() / want);
        }
        assert!(worst_exp < 3e-7, "exp relative error {worst_exp:e}");
        assert!(worst_occ < 5e-7, "occupancy relative error {worst_occ:e}");
        assert_eq!(occupancy(1e4), 1.0);
        assert!(occupancy(-1e4) < 1e-37);
        assert_eq!(occupancy(0.0), 0.5);
    }
}
