//! The pose prior's samples: "real" rotations drawn from the prior distribution (azimuth
//! uniform in [0, 360), elevation uniform in a configurable range) and the random sign flips
//! that teach the discriminator that `q` and `-q` are one rotation.

use mvc_infer::geometry::Quat;
use rand::{Rng, RngExt};

/// A rotation from the prior: azimuth uniform in `[0, 2 pi)`, elevation uniform in
/// `[el_min, el_max]` (degrees), as the camera quaternion `[w, x, y, z]`.
pub fn sample_prior(elevation_deg: (f32, f32), rng: &mut impl Rng) -> [f32; 4] {
    let a = rng.random::<f32>() * std::f32::consts::TAU;
    let (lo, hi) = elevation_deg;
    let e = (lo + (hi - lo) * rng.random::<f32>()).to_radians();
    Quat::from_azimuth_elevation(a, e).to_array()
}

/// `q` or `-q`, with equal probability; returns the sign used (so gradients can be flipped
/// back).
pub fn random_sign(q: &mut [f32; 4], rng: &mut impl Rng) -> f32 {
    let s = if rng.random::<bool>() { 1.0 } else { -1.0 };
    q.iter_mut().for_each(|v| *v *= s);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prior_samples_cover_the_range() {
        let mut rng = crate::train::rng::seeded(1);
        let (mut lo, mut hi, mut az_hi) = (f32::MAX, f32::MIN, 0.0f32);
        for _ in 0..5000 {
            let q = sample_prior((-20.0, 40.0), &mut rng);
            let (a, e) = Quat::new(q[0], q[1], q[2], q[3])
                .unwrap()
                .azimuth_elevation();
            lo = lo.min(e.to_degrees());
            hi = hi.max(e.to_degrees());
            az_hi = az_hi.max(a.to_degrees());
        }
        assert!(
            lo > -20.01 && lo < -19.5 && hi < 40.01 && hi > 39.5,
            "{lo} {hi}"
        );
        assert!(az_hi > 359.0);
    }
}
