//! Confidence intervals of the evaluation's measures by a bootstrap over objects: the scored
//! objects are drawn with replacement [`RESAMPLES`] times (from a fixed seed, so a report is
//! reproducible), each draw keeps all the images of the objects it picked, and the measure is
//! recomputed on it; the interval is the 2.5th and 97.5th percentiles of the draws (the
//! percentile bootstrap at [`LEVEL`]). Objects, not images, are resampled because the images
//! of one object are not independent: a test set of 16 objects knows little, however many
//! views each has.

use rand::{RngExt as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::score::ImageScore;
use crate::metrics;

/// Bootstrap draws.
pub const RESAMPLES: usize = 1000;
/// Coverage of the intervals.
pub const LEVEL: f32 = 0.95;
/// Seed of the draws.
pub const SEED: u64 = 0x6d76_635f_626f_6f74;

/// A confidence interval `[lo, hi]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Lower end.
    pub lo: f32,
    /// Upper end.
    pub hi: f32,
}

/// The intervals of an evaluation (`metrics.json`'s `intervals`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intervals {
    /// Coverage, e.g. 0.95.
    pub level: f32,
    /// Bootstrap draws.
    pub resamples: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Objects resampled.
    pub objects: usize,
    /// Mean IoU.
    pub iou: Interval,
    /// Acc_pi/6, when the rotation is scored.
    pub acc_pi_6: Option<Interval>,
    /// Median rotation error, degrees, when the rotation is scored.
    pub median_rotation_error_deg: Option<Interval>,
}

/// The `q`-quantile (0..=1) of sorted values, by linear interpolation.
fn quantile(sorted: &[f32], q: f32) -> f32 {
    if sorted.is_empty() {
        return f32::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f32;
    let (i, f) = (pos.floor() as usize, pos.fract());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] + (sorted[j] - sorted[i]) * f
}

fn interval(mut draws: Vec<f32>, level: f32) -> Interval {
    draws.retain(|v| v.is_finite());
    draws.sort_by(f32::total_cmp);
    let tail = (1.0 - level) / 2.0;
    Interval {
        lo: quantile(&draws, tail),
        hi: quantile(&draws, 1.0 - tail),
    }
}

/// The intervals of the measures of `per_image`, resampling its objects (`instance` names)
/// `resamples` times from `seed`; `None` without images.
pub fn intervals(
    per_image: &[ImageScore],
    resamples: usize,
    level: f32,
    seed: u64,
) -> Option<Intervals> {
    // The images of each object, in first-seen order.
    let mut objects: Vec<(&str, Vec<&ImageScore>)> = Vec::new();
    for s in per_image {
        match objects.iter_mut().find(|o| o.0 == s.instance) {
            Some(o) => o.1.push(s),
            None => objects.push((&s.instance, vec![s])),
        }
    }
    if objects.is_empty() || resamples == 0 {
        return None;
    }
    let rotated = per_image.iter().any(|s| s.rotation_error_deg.is_some());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut iou, mut acc, mut med) = (Vec::new(), Vec::new(), Vec::new());
    let n = objects.len();
    for _ in 0..resamples {
        let (mut sum, mut count, mut errors) = (0.0f32, 0usize, Vec::new());
        for _ in 0..n {
            let (_, imgs) = &objects[rng.random_range(0..n)];
            for s in imgs {
                sum += s.iou;
                count += 1;
                errors.extend(s.rotation_error_deg);
            }
        }
        iou.push(sum / count.max(1) as f32);
        if !errors.is_empty() {
            acc.push(metrics::accuracy_pi_6(&errors));
            med.push(metrics::median(&errors));
        }
    }
    Some(Intervals {
        level,
        resamples,
        seed,
        objects: n,
        iou: interval(iou, level),
        acc_pi_6: rotated.then(|| interval(acc.clone(), level)),
        median_rotation_error_deg: rotated.then(|| interval(med, level)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(instance: usize, iou: f32, rot: f32) -> ImageScore {
        ImageScore {
            instance: format!("o{instance}"),
            view: 0,
            iou,
            rotation_error_deg: Some(rot),
            translation_error: None,
            true_azimuth_elevation_deg: None,
            predicted_azimuth_elevation_deg: None,
        }
    }

    #[test]
    fn intervals_cover_the_estimate_and_shrink_with_more_objects() {
        // Objects of IoU 0.2..0.8 and rotation errors spread over 0..180 degrees.
        let set = |n: usize| -> Vec<ImageScore> {
            (0..n)
                .flat_map(|i| {
                    let f = (i * 7 % n) as f32 / n as f32;
                    [
                        image(i, 0.2 + 0.6 * f, 180.0 * f),
                        image(i, 0.25 + 0.6 * f, 170.0 * f),
                    ]
                })
                .collect()
        };
        let small = intervals(&set(16), RESAMPLES, LEVEL, SEED).unwrap();
        let big = intervals(&set(400), RESAMPLES, LEVEL, SEED).unwrap();
        let mean = |s: &[ImageScore]| s.iter().map(|x| x.iou).sum::<f32>() / s.len() as f32;
        for (iv, s) in [(&small, set(16)), (&big, set(400))] {
            let m = mean(&s);
            assert!(iv.iou.lo < m && m < iv.iou.hi, "{iv:?} {m}");
            let errors: Vec<f32> = s.iter().filter_map(|x| x.rotation_error_deg).collect();
            let acc = metrics::accuracy_pi_6(&errors);
            let a = iv.acc_pi_6.unwrap();
            assert!(a.lo <= acc && acc <= a.hi, "{a:?} {acc}");
            let med = iv.median_rotation_error_deg.unwrap();
            assert!(
                med.lo < med.hi && med.lo >= 0.0 && med.hi <= 180.0,
                "{med:?}"
            );
        }
        let width = |i: &Interval| i.hi - i.lo;
        // The width falls like 1/sqrt(objects): 5x narrower for 25x the objects.
        let ratio = width(&small.iou) / width(&big.iou);
        assert!(ratio > 3.0 && ratio < 8.0, "{ratio} {small:?} {big:?}");
        assert_eq!((small.objects, big.objects), (16, 400));
        // Fixed seed: the same intervals again; another seed: other ones.
        assert_eq!(intervals(&set(16), RESAMPLES, LEVEL, SEED).unwrap(), small);
        assert_ne!(intervals(&set(16), RESAMPLES, LEVEL, 1).unwrap(), small);
    }

    #[test]
    fn identical_objects_give_a_point_and_no_images_none() {
        let same: Vec<ImageScore> = (0..5).map(|i| image(i, 0.5, 10.0)).collect();
        let iv = intervals(&same, 200, 0.9, 3).unwrap();
        assert!((iv.iou.lo - 0.5).abs() < 1e-6 && (iv.iou.hi - 0.5).abs() < 1e-6);
        assert_eq!(iv.acc_pi_6, Some(Interval { lo: 1.0, hi: 1.0 }));
        assert!(intervals(&[], 200, 0.9, 3).is_none());
        let mut no_pose = same.clone();
        no_pose.iter_mut().for_each(|s| s.rotation_error_deg = None);
        let iv = intervals(&no_pose, 200, 0.9, 3).unwrap();
        assert!(iv.acc_pi_6.is_none() && iv.median_rotation_error_deg.is_none());
    }

    #[test]
    fn quantiles_interpolate() {
        assert_eq!(quantile(&[0.0, 1.0, 2.0, 3.0], 0.5), 1.5);
        assert_eq!(quantile(&[4.0], 0.975), 4.0);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
