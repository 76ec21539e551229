//! The training settings (the `mvc train` flags), saved with every run and checkpoint.

use anyhow::{Result, bail};
use clap::ValueEnum;
use mvc_infer::arch::NetConfig;
use serde::{Deserialize, Serialize};

/// What supervises the training: the settings of the paper's Table 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Supervision {
    /// 3-D supervision: the shape network against ground-truth voxels (cross-entropy).
    #[value(name = "3d")]
    #[serde(rename = "3d")]
    ThreeD,
    /// Multi-view with ground-truth pose: the consistency loss under the true poses for the
    /// shape network; the pose network regresses the true rotation separately.
    GtPose,
    /// Multi-view, rotation unknown, translation known (objects at the origin).
    NoRot,
    /// Multi-view, rotation and translation unknown (objects randomly translated).
    NoRotTrans,
}

impl Supervision {
    /// Whether the pose network predicts a translation.
    pub fn predicts_translation(self) -> bool {
        self == Supervision::NoRotTrans
    }

    /// Whether the shape and pose networks learn jointly from the consistency loss alone.
    pub fn is_unsupervised(self) -> bool {
        matches!(self, Supervision::NoRot | Supervision::NoRotTrans)
    }
}

/// The observation the consistency loss checks against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ObsKind {
    /// Depth images.
    Depth,
    /// Foreground masks.
    Mask,
}

/// How the hypothesis probabilities learn (SPEC section 5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum HypothesisGradient {
    /// The paper's: REINFORCE on the sampled hypothesis, `(cost - baseline) / p_chosen`.
    #[default]
    Reinforce,
    /// Every hypothesis scored each step (on a quarter of the rays) and the exact gradient of
    /// the expected cost `sum_k p_k c_k` ([`crate::train::scoring`]).
    Exact,
}

/// The default hypothesis gradient, with depth and with masks: exact scoring. Measured
/// (docs/RESULTS.md, "What we learned"): on cars with depth it took Acc_pi/6 from 0.57
/// (REINFORCE) to 0.96; with masks at 6000 iterations it raised the mean IoU of the six
/// no-rot and no-rot-trans cells of Table 1 by 0.023 and took every cell's Acc_pi/6 to 0.43 or
/// more (REINFORCE: airplane no-rot-trans 0.26), car no-rot masks from 0.680 / 0.558 to
/// 0.757 / 0.975. (Runs whose `run.json` lacks the field read as REINFORCE, what they were
/// trained with.)
pub const DEFAULT_HYPOTHESIS_GRADIENT: HypothesisGradient = HypothesisGradient::Exact;

/// The default weight of the translation prior ([`TrainConfig::translation_prior_weight`]).
pub const DEFAULT_TRANSLATION_PRIOR: f32 = 1.0;
/// The default weight of the shape-frame translation prior
/// ([`TrainConfig::shape_translation_prior_weight`]).
pub const DEFAULT_SHAPE_TRANSLATION_PRIOR: f32 = 0.0;
/// The default final learning-rate fraction ([`TrainConfig::lr_final`]).
pub const DEFAULT_LR_FINAL: f32 = 0.05;
/// The largest `--batch` accepted (the paper trains with 8 to 32; each instance of a batch
/// holds its views' activations, so a batch from a typo such as 80000000000 would try to
/// allocate them all).
pub const MAX_BATCH: usize = 1024;

/// Network sizes by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum NetSize {
    /// The paper's sizes ([`NetConfig::PAPER`]).
    Paper,
    /// A small network for tests and quick runs ([`NetConfig::SMALL`]).
    Small,
}

/// Every setting of a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Network sizes.
    pub net: NetSize,
    /// Supervision setting.
    pub supervision: Supervision,
    /// Observation kind.
    pub obs: ObsKind,
    /// Instances per batch (one shape image each).
    pub batch: usize,
    /// Verification views per instance (pose images and observations).
    pub views: usize,
    /// Adam learning rate of the shape and pose networks.
    pub lr: f32,
    /// Adam beta1.
    pub beta1: f32,
    /// Adam beta2.
    pub beta2: f32,
    /// Adam learning rate of the pose prior's discriminator.
    pub disc_lr: f32,
    /// Weight of the adversarial pose prior in the pose network's loss (0 disables it).
    pub prior_weight: f32,
    /// Elevation range of the prior's "real" poses, degrees (azimuth is uniform in [0, 360)).
    pub prior_elevation_deg: (f32, f32),
    /// Drop the prior after this many iterations (the paper's wrong-prior experiment).
    pub drop_prior_after: Option<usize>,
    /// Momentum of the REINFORCE baseline.
    pub baseline_momentum: f32,
    /// Depth samples per ray.
    pub depth_samples: usize,
    /// Nearest and farthest depth sample.
    pub depth_range: (f32, f32),
    /// Depth of background pixels.
    pub background_depth: f32,
    /// Weight of background pixels in the consistency loss.
    pub background_weight: f32,
    /// Seed of the initialisation and of every random choice.
    pub seed: u64,
    /// Iterations to train.
    pub iters: usize,
    /// Write a checkpoint every this many iterations (and at the end).
    pub checkpoint_every: usize,
    /// A control experiment of the unknown-translation setting: the rotation is the true one
    /// and only the translation is predicted (and learned from the consistency loss).
    #[serde(default)]
    pub known_rotation: bool,
    /// How the hypothesis probabilities learn.
    #[serde(default)]
    pub hypothesis_gradient: HypothesisGradient,
    /// Weight of the translation prior (unknown translation only): the squared batch mean of
    /// the predicted offsets from `(0, 0, DEFAULT_DISTANCE)`, which the data's offsets have
    /// zero on average. It pins what the consistency loss leaves free: the shape's height in
    /// its grid against the cameras' heights, and its size against their distance.
    #[serde(default)]
    pub translation_prior_weight: f32,
    /// Weight of the translation prior in the shape frame (unknown translation only): the
    /// squared batch mean of the offsets turned into the shape frame by each view's rotation,
    /// `R_j (t_j - t0)`, which the data's offsets (independent of the rotation) also have zero
    /// on average. It pins the shape's place in its grid along the horizontal axes, which the
    /// camera-frame prior cannot see: a shape moved by `s` is rendered the same with
    /// translations `t_j - R_j^T s`, whose camera-frame mean over azimuths is about 0.
    #[serde(default)]
    pub shape_translation_prior_weight: f32,
    /// Whether the priors' weights are relative to the observation's cost scale: a silhouette
    /// error costs `background_depth - DEFAULT_DISTANCE` (16) with depth and 1 with a mask, so
    /// with masks the priors are weighted 1/16 as much ([`TrainConfig::prior_scale`]).
    #[serde(default)]
    pub scale_priors: bool,
    /// The networks' learning rate at the last iteration as a fraction of `lr`: a cosine decay
    /// from `lr` over the run (1 keeps it constant, the paper's schedule).
    #[serde(default = "one")]
    pub lr_final: f32,
    /// Independent starts: with more than 1, seeds `seed`, `seed + 1`, ... each train
    /// `start_iters` iterations and the run goes on with the one whose consistency loss is
    /// lowest ([`crate::train::starts`]).
    #[serde(default = "one_start")]
    pub starts: usize,
    /// Iterations of each start when `starts > 1`.
    #[serde(default)]
    pub start_iters: usize,
}

fn one() -> f32 {
    1.0
}

fn one_start() -> usize {
    1
}

impl TrainConfig {
    /// The defaults of the paper (and of its original code where the paper is silent).
    pub fn new(supervision: Supervision, obs: ObsKind) -> TrainConfig {
        TrainConfig {
            net: NetSize::Paper,
            supervision,
            obs,
            batch: 8,
            views: 3,
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            disc_lr: 1e-4,
            prior_weight: 1.0,
            prior_elevation_deg: mvc_infer::geometry::ELEVATION_RANGE_DEG,
            drop_prior_after: None,
            baseline_momentum: 0.95,
            depth_samples: mvc_infer::consistency::DEFAULT_DEPTH_SAMPLE_COUNT,
            depth_range: mvc_infer::consistency::DEFAULT_DEPTH_RANGE,
            background_depth: mvc_infer::consistency::DEFAULT_BACKGROUND_DEPTH,
            background_weight: mvc_infer::consistency::DEFAULT_BACKGROUND_WEIGHT,
            seed: 0,
            iters: 10_000,
            checkpoint_every: 1000,
            known_rotation: false,
            hypothesis_gradient: DEFAULT_HYPOTHESIS_GRADIENT,
            translation_prior_weight: DEFAULT_TRANSLATION_PRIOR,
            shape_translation_prior_weight: DEFAULT_SHAPE_TRANSLATION_PRIOR,
            scale_priors: true,
            lr_final: DEFAULT_LR_FINAL,
            starts: 1,
            start_iters: 0,
        }
    }

    /// Checks the settings a user gives (the `mvc train` flags), before anything is
    /// allocated or written: learning rates finite and above 0, weights finite and not
    /// negative, a batch of 2 to [`MAX_BATCH`], at least 1 view, 2 to
    /// [`mvc_infer::consistency::MAX_DEPTH_SAMPLES`] depth samples over a range with
    /// `near < far`, and a finite prior elevation range.
    ///
    /// # Errors
    /// The first bad setting, naming its flag, its value and the allowed range.
    pub fn validate(&self) -> Result<()> {
        for (flag, v) in [("--lr", self.lr), ("--disc-lr", self.disc_lr)] {
            if !(v.is_finite() && v > 0.0) {
                bail!("{flag} {v}: a learning rate must be a finite number above 0");
            }
        }
        for (flag, v) in [
            ("--prior-weight", self.prior_weight),
            ("--translation-prior", self.translation_prior_weight),
            (
                "--shape-translation-prior",
                self.shape_translation_prior_weight,
            ),
            ("--background-weight", self.background_weight),
            ("--lr-final", self.lr_final),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{flag} {v}: must be a finite number, 0 or more");
            }
        }
        let (lo, hi) = self.prior_elevation_deg;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            bail!("--prior-elevation {lo},{hi}: must be finite, MIN below MAX");
        }
        if !(2..=MAX_BATCH).contains(&self.batch) {
            bail!(
                "--batch {}: must be 2 to {MAX_BATCH} (at least 2 for BatchNorm; train::config::MAX_BATCH)",
                self.batch
            );
        }
        if self.views < 1 {
            bail!("--views must be at least 1");
        }
        if self.starts < 1 {
            bail!("--starts must be at least 1");
        }
        if self.starts > 1 && !(1..self.iters).contains(&self.start_iters) {
            bail!(
                "--start-iters {}: with --starts {} each start trains 1 to --iters - 1 ({}) iterations",
                self.start_iters,
                self.starts,
                self.iters.saturating_sub(1)
            );
        }
        let most = mvc_infer::consistency::MAX_DEPTH_SAMPLES;
        if !(2..=most).contains(&self.depth_samples) {
            bail!(
                "--samples {}: must be 2 to {most} (mvc_infer::consistency::MAX_DEPTH_SAMPLES)",
                self.depth_samples
            );
        }
        let (near, far) = self.depth_range;
        if !(near.is_finite() && far.is_finite() && near < far) {
            bail!("depth range {near}..{far}: must be finite with near < far");
        }
        if !(self.background_depth.is_finite() && self.background_depth > far) {
            bail!(
                "background depth {}: must be finite and beyond the farthest depth sample ({far})",
                self.background_depth
            );
        }
        Ok(())
    }

    /// The networks' sizes for this run (the translation head only where it is unknown).
    pub fn net_config(&self) -> NetConfig {
        let base = match self.net {
            NetSize::Paper => NetConfig::PAPER,
            NetSize::Small => NetConfig::SMALL,
        };
        NetConfig {
            predict_translation: self.supervision.predicts_translation(),
            ..base
        }
    }

    /// The factor of both priors' weights: 1, or with [`TrainConfig::scale_priors`] the mask
    /// cost's scale relative to depth's, `1 / (background_depth - DEFAULT_DISTANCE)`.
    pub fn prior_scale(&self) -> f32 {
        match (self.scale_priors, self.obs) {
            (true, ObsKind::Mask) => {
                1.0 / (self.background_depth - mvc_infer::geometry::DEFAULT_DISTANCE).max(1.0)
            }
            _ => 1.0,
        }
    }

    /// The networks' learning rate at iteration `it`: `lr` decayed by a half cosine to
    /// `lr * lr_final` at the last iteration.
    pub fn lr_at(&self, it: usize) -> f32 {
        if self.lr_final == 1.0 || self.iters <= 1 {
            return self.lr;
        }
        let f = (it.min(self.iters - 1) as f64 / (self.iters - 1) as f64) * core::f64::consts::PI;
        let c = 0.5 * (1.0 + f.cos());
        (f64::from(self.lr) * (f64::from(self.lr_final) + (1.0 - f64::from(self.lr_final)) * c))
            as f32
    }

    /// Whether the prior is active at iteration `it`.
    pub fn prior_active(&self, it: usize) -> bool {
        self.prior_weight > 0.0 && self.drop_prior_after.is_none_or(|n| it < n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learning_rate_decays_by_a_half_cosine() {
        let cfg = TrainConfig {
            lr: 1e-3,
            lr_final: 0.05,
            iters: 101,
            ..TrainConfig::new(Supervision::NoRot, ObsKind::Depth)
        };
        assert_eq!(cfg.lr_at(0), 1e-3);
        assert!((cfg.lr_at(100) - 5e-5).abs() < 1e-9);
        assert!((cfg.lr_at(50) - 0.525e-3).abs() < 1e-8);
        assert!((1..101).all(|i| cfg.lr_at(i) < cfg.lr_at(i - 1)));
        // Past the end (a resumed run with more iterations) it stays at the final rate.
        assert_eq!(cfg.lr_at(500), cfg.lr_at(100));
        let constant = TrainConfig {
            lr_final: 1.0,
            ..cfg
        };
        assert!((0..200).all(|i| constant.lr_at(i) == 1e-3));
    }
}
