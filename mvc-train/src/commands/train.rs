//! `mvc train`: trains the shape and pose networks on a dataset folder (see `docs/TRAINING.md`).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args as ClapArgs;

use crate::train::config::{HypothesisGradient, NetSize, ObsKind, Supervision, TrainConfig};
use crate::train::run;

/// Arguments of `mvc train`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// Dataset folder (made by `mvc data ...`).
    #[arg(long)]
    pub data: PathBuf,
    /// Observation the consistency loss checks against.
    #[arg(long, value_enum, default_value = "depth")]
    pub obs: ObsKind,
    /// Supervision setting (the paper's Table 1).
    #[arg(long, value_enum, default_value = "no-rot")]
    pub supervision: Supervision,
    /// Iterations to train to (with --resume: the new total).
    #[arg(long, default_value_t = 10_000)]
    pub iters: usize,
    /// Run folder (checkpoints, log, plot, weights).
    #[arg(long)]
    pub out: PathBuf,
    /// Network sizes.
    #[arg(long, value_enum, default_value = "paper")]
    pub config: NetSize,
    /// Verification views per instance.
    #[arg(long, default_value_t = 3)]
    pub views: usize,
    /// Instances per batch.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Seed of the initialisation and of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Adam learning rate of both networks.
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f32,
    /// Adam learning rate of the prior's discriminator (default: --lr, the paper's ratio).
    #[arg(long)]
    pub disc_lr: Option<f32>,
    /// Write a checkpoint every this many iterations.
    #[arg(long, default_value_t = 1000)]
    pub checkpoint_every: usize,
    /// Weight of the adversarial pose prior (0 disables it).
    #[arg(long, default_value_t = 1.0)]
    pub prior_weight: f32,
    /// Elevation range of the prior, degrees, as MIN,MAX.
    #[arg(long, default_value = "-20,40", value_parser = parse_range)]
    pub prior_elevation: (f32, f32),
    /// Drop the prior after this many iterations.
    #[arg(long)]
    pub drop_prior_after: Option<usize>,
    /// Weight of background pixels in the consistency loss (1 = unweighted).
    #[arg(long, default_value_t = mvc_infer::consistency::DEFAULT_BACKGROUND_WEIGHT)]
    pub background_weight: f32,
    /// Depth samples per ray.
    #[arg(long, default_value_t = mvc_infer::consistency::DEFAULT_DEPTH_SAMPLE_COUNT)]
    pub samples: usize,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Control experiment (with `--supervision no-rot-trans`): the true rotation, only the
    /// translation predicted.
    #[arg(long)]
    pub known_rotation: bool,
    /// How the hypothesis probabilities learn: the paper's REINFORCE, or every hypothesis
    /// scored and the exact gradient of the expected cost (default: exact with depth,
    /// REINFORCE with masks; docs/TRAINING.md says why).
    #[arg(long, value_enum)]
    pub hypothesis_gradient: Option<HypothesisGradient>,
    /// Weight of the translation prior (unknown translation): the batch mean of the
    /// predicted offsets is pulled to zero.
    #[arg(long, default_value_t = crate::train::config::DEFAULT_TRANSLATION_PRIOR)]
    pub translation_prior: f32,
    /// Weight of the shape-frame translation prior (unknown translation): the batch mean of
    /// the offsets turned by each view's rotation into the shape frame is pulled to zero,
    /// which keeps the shape centred in its grid (docs/TRAINING.md).
    #[arg(long, default_value_t = crate::train::config::DEFAULT_SHAPE_TRANSLATION_PRIOR)]
    pub shape_translation_prior: f32,
    /// Weight the priors relative to the observation's cost scale (1/16 with masks).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pub scale_priors: bool,
    /// The learning rate at the last iteration as a fraction of --lr (a cosine decay; 1 keeps
    /// it constant).
    #[arg(long, default_value_t = crate::train::config::DEFAULT_LR_FINAL)]
    pub lr_final: f32,
}

fn parse_range(s: &str) -> Result<(f32, f32), String> {
    let (a, b) = s.split_once(',').ok_or("expected MIN,MAX")?;
    let a: f32 = a.trim().parse().map_err(|e| format!("{e}"))?;
    let b: f32 = b.trim().parse().map_err(|e| format!("{e}"))?;
    if a < b {
        Ok((a, b))
    } else {
        Err("MIN must be below MAX".into())
    }
}

impl Args {
    /// The training settings these flags describe.
    pub fn config(&self) -> TrainConfig {
        TrainConfig {
            net: self.config,
            batch: self.batch,
            views: self.views,
            lr: self.lr,
            disc_lr: self.disc_lr.unwrap_or(self.lr),
            prior_weight: self.prior_weight,
            prior_elevation_deg: self.prior_elevation,
            drop_prior_after: self.drop_prior_after,
            background_weight: self.background_weight,
            depth_samples: self.samples,
            seed: self.seed,
            iters: self.iters,
            checkpoint_every: self.checkpoint_every,
            known_rotation: self.known_rotation,
            translation_prior_weight: self.translation_prior,
            shape_translation_prior_weight: self.shape_translation_prior,
            scale_priors: self.scale_priors,
            lr_final: self.lr_final,
            hypothesis_gradient: self
                .hypothesis_gradient
                .unwrap_or_else(|| HypothesisGradient::default_for(self.obs)),
            ..TrainConfig::new(self.supervision, self.obs)
        }
    }
}

/// Runs `mvc train`.
pub fn run(args: &Args) -> Result<()> {
    let outcome = run::run(
        args.config(),
        &args.data,
        &args.out,
        args.resume,
        !args.quiet,
    )?;
    let last = outcome
        .last
        .map_or(String::from("-"), |s| format!("{:.4}", s.total));
    if outcome.interrupted {
        bail!(
            "interrupted at iteration {}; resume with --resume (checkpoint in {})",
            outcome.iterations,
            args.out.display()
        );
    }
    println!(
        "trained {} iterations in {:.1} s; last loss {last}; run in {}",
        outcome.iterations,
        outcome.seconds,
        args.out.display()
    );
    Ok(())
}
