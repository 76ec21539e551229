//! The pose network's K hypotheses: sampling one from the predicted distribution, and the
//! REINFORCE gradient on the hypothesis logits with a running baseline (SPEC section 5).
//!
//! Each pose image's "reward" `r` is a cost (its consistency loss plus its prior loss). The
//! gradient of `E[r]` is `(r - b) d log p_chosen`: on the chosen probability `(r - b) / p_chosen`,
//! which through the softmax is `(r - b) (1[j = chosen] - p_j)` on logit `j`, scaled by one over
//! the number of pose images. The baseline `b` follows `b <- m b + (1 - m) mean(r)`, starting at
//! the first batch's mean (so the first advantages are centred rather than all positive).

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// Draws an index from the distribution `p` (non-negative, summing to about 1).
pub fn sample(p: &[f32], rng: &mut impl Rng) -> usize {
    let u: f32 = rng.random();
    let mut acc = 0.0;
    for (k, &pk) in p.iter().enumerate() {
        acc += pk;
        if u < acc {
            return k;
        }
    }
    // Rounding left the total a little below u: take the last hypothesis with mass.
    p.iter().rposition(|&pk| pk > 0.0).unwrap_or(0)
}

/// The index of the most probable hypothesis (the first on ties).
pub fn most_probable(p: &[f32]) -> usize {
    p.iter()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (k, &v)| {
            if v > best.1 { (k, v) } else { best }
        })
        .0
}

/// The entropy `-sum p log p` (nats).
pub fn entropy(p: &[f32]) -> f32 {
    p.iter().filter(|&&v| v > 0.0).map(|&v| -v * v.ln()).sum()
}

/// The REINFORCE baseline.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Baseline {
    /// The current value, `None` before the first batch.
    pub value: Option<f32>,
    /// The momentum `m`.
    pub momentum: f32,
}

impl Baseline {
    /// A baseline with momentum `m` and no value yet.
    pub fn new(momentum: f32) -> Baseline {
        Baseline {
            value: None,
            momentum,
        }
    }

    /// The advantages `r - b` of a batch of rewards (with `b` the baseline before this batch,
    /// or the batch mean for the first one), then updates the baseline with the batch mean.
    pub fn advantages(&mut self, rewards: &[f32]) -> Vec<f32> {
        let mean = rewards.iter().sum::<f32>() / rewards.len().max(1) as f32;
        let b = self.value.unwrap_or(mean);
        self.value = Some(self.momentum * b + (1.0 - self.momentum) * mean);
        rewards.iter().map(|r| r - b).collect()
    }
}

/// Adds the REINFORCE gradient for one pose image to `d_logits`: the hypothesis `chosen` of
/// distribution `p` got advantage `advantage`; `scale` is one over the number of pose images.
pub fn reinforce_logits(
    p: &[f32],
    chosen: usize,
    advantage: f32,
    scale: f32,
    d_logits: &mut [f32],
) {
    for (j, (d, &pj)) in d_logits.iter_mut().zip(p).enumerate() {
        let indicator = if j == chosen { 1.0 } else { 0.0 };
        *d += advantage * scale * (indicator - pj);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn softmax(z: &[f32]) -> Vec<f32> {
        let m = z.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
        let e: Vec<f32> = z.iter().map(|v| (v - m).exp()).collect();
        let s: f32 = e.iter().sum();
        e.iter().map(|v| v / s).collect()
    }

    #[test]
    fn logit_gradient_is_the_score_function() {
        // d/dz_j of (advantage * log p_chosen) equals advantage * (1[j = c] - p_j): check by
        // central differences of log softmax.
        let z = [0.3f32, -1.0, 0.8, 0.1];
        let (c, adv) = (2, 0.7f32);
        let mut d = [0.0f32; 4];
        reinforce_logits(&softmax(&z), c, adv, 1.0, &mut d);
        for j in 0..4 {
            let h = 1e-3;
            let (mut a, mut b) = (z, z);
            a[j] += h;
            b[j] -= h;
            let fd = adv * (softmax(&a)[c].ln() - softmax(&b)[c].ln()) / (2.0 * h);
            assert!((fd - d[j]).abs() < 1e-3, "{j}: {fd} vs {}", d[j]);
        }
    }

    #[test]
    fn sampling_follows_the_distribution() {
        let mut rng = crate::train::rng::seeded(3);
        let p = [0.1f32, 0.0, 0.6, 0.3];
        let mut counts = [0usize; 4];
        for _ in 0..20_000 {
            counts[sample(&p, &mut rng)] += 1;
        }
        assert_eq!(counts[1], 0);
        for k in [0, 2, 3] {
            let f = counts[k] as f32 / 20_000.0;
            assert!((f - p[k]).abs() < 0.015, "{k}: {f}");
        }
        assert_eq!(most_probable(&p), 2);
        assert!((entropy(&[0.5, 0.5]) - std::f32::consts::LN_2).abs() < 1e-6);
    }

    #[test]
    fn baseline_tracks_the_mean() {
        let mut b = Baseline::new(0.95);
        let a = b.advantages(&[1.0, 3.0]);
        assert_eq!(a, vec![-1.0, 1.0]);
        assert_eq!(b.value, Some(2.0));
        let a = b.advantages(&[4.0, 4.0]);
        assert_eq!(a, vec![2.0, 2.0]);
        assert!((b.value.unwrap() - (0.95 * 2.0 + 0.05 * 4.0)).abs() < 1e-6);
    }
}
