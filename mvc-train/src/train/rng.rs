//! The run's random number generator: ChaCha8, seeded, with a state that checkpoints exactly
//! (seed, stream and word position), so that a resumed run draws the same numbers.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The exact state of a [`ChaCha8Rng`], as stored in checkpoints.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngState {
    /// The 32-byte seed, hex.
    pub seed: String,
    /// The stream number.
    pub stream: u64,
    /// The word position (a u128, written in decimal: JSON numbers cannot hold it).
    pub word_pos: String,
}

/// A seeded generator for everything random in a run.
pub fn seeded(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// The generator's state.
pub fn state(rng: &ChaCha8Rng) -> RngState {
    RngState {
        seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
        stream: rng.get_stream(),
        word_pos: rng.get_word_pos().to_string(),
    }
}

/// A generator in the given state.
///
/// # Errors
/// If the seed is not 64 hex digits or the word position not a number.
pub fn restore(s: &RngState) -> anyhow::Result<ChaCha8Rng> {
    let bad = || anyhow::anyhow!("invalid RNG state {s:?}");
    if s.seed.len() != 64 {
        return Err(bad());
    }
    let mut seed = [0u8; 32];
    for (i, b) in seed.iter_mut().enumerate() {
        *b = u8::from_str_radix(s.seed.get(2 * i..2 * i + 2).ok_or_else(bad)?, 16)
            .map_err(|_| bad())?;
    }
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(s.stream);
    rng.set_word_pos(s.word_pos.parse().map_err(|_| bad())?);
    Ok(rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn restored_generator_continues_identically() {
        let mut a = seeded(7);
        for _ in 0..13 {
            let _: u32 = a.random();
        }
        let mut b = restore(&state(&a)).unwrap();
        let xs: Vec<f64> = (0..50).map(|_| a.random()).collect();
        let ys: Vec<f64> = (0..50).map(|_| b.random()).collect();
        assert_eq!(xs, ys);
        assert!(
            restore(&RngState {
                seed: "zz".into(),
                stream: 0,
                word_pos: "0".into()
            })
            .is_err()
        );
    }
}
