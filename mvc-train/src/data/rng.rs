//! Deterministic random numbers: every instance, view and split draws from its own ChaCha8
//! stream seeded from the user's seed and the item's index, so a dataset is the same file for
//! file whatever the number of threads and the order in which they run.

use rand::{RngExt as _, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The generator used throughout the data pipeline.
pub type Rng = ChaCha8Rng;

/// What a stream is used for (each purpose gets independent numbers).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// The shape of a procedural object.
    Shape = 1,
    /// The cameras and lights of an instance's views.
    Views = 2,
    /// The assignment of instances to splits.
    Split = 3,
}

/// SplitMix64's finaliser: a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator for item `index` of `purpose` under `seed`.
pub fn stream(seed: u64, purpose: Purpose, index: u64) -> Rng {
    let key = mix(mix(seed) ^ mix((purpose as u64) << 56 ^ index));
    ChaCha8Rng::seed_from_u64(key)
}

/// A uniform number in `[lo, hi)` (or `lo` when the range is empty).
pub fn uniform(rng: &mut Rng, lo: f32, hi: f32) -> f32 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

/// True with probability `p`.
pub fn chance(rng: &mut Rng, p: f32) -> bool {
    rng.random::<f32>() < p
}

/// A uniformly chosen index below `n` (0 for `n = 0`).
pub fn index(rng: &mut Rng, n: usize) -> usize {
    if n == 0 { 0 } else { rng.random_range(0..n) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f32> = (0..4)
            .map(|_| uniform(&mut stream(7, Purpose::Shape, 3), 0.0, 1.0))
            .collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let x = uniform(&mut stream(7, Purpose::Shape, 3), 0.0, 1.0);
        let y = uniform(&mut stream(7, Purpose::Shape, 4), 0.0, 1.0);
        let z = uniform(&mut stream(7, Purpose::Views, 3), 0.0, 1.0);
        let w = uniform(&mut stream(8, Purpose::Shape, 3), 0.0, 1.0);
        assert!(x != y && x != z && x != w);
        assert_eq!(uniform(&mut stream(1, Purpose::Split, 0), 2.0, 2.0), 2.0);
    }
}
