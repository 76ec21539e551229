//! `mvc train`: trains the shape and pose networks on a dataset folder (see `docs/TRAINING.md`).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args as ClapArgs;

use crate::train::config::{
    DEFAULT_HYPOTHESIS_GRADIENT, HypothesisGradient, NetSize, ObsKind, Supervision, TrainConfig,
};
use crate::train::run::{self, RunInfo};
use crate::train::starts;
use clap::Parser as _;

/// Arguments of `mvc train`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// Dataset folder (made by `mvc data ...`; with --resume: default the run's).
    #[arg(long, required_unless_present = "resume")]
    pub data: Option<PathBuf>,
    /// Observation the consistency loss checks against.
    #[arg(long, value_enum, default_value = "depth")]
    pub obs: ObsKind,
    /// Supervision setting (the paper's Table 1).
    #[arg(long, value_enum, default_value = "no-rot")]
    pub supervision: Supervision,
    /// Iterations to train to (default 10000; with --resume: the new total, default the
    /// run's).
    #[arg(long)]
    pub iters: Option<usize>,
    /// Run folder (checkpoints, log, plot, weights).
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Network sizes.
    #[arg(long, value_enum, default_value = "paper")]
    pub config: NetSize,
    /// Verification views per instance.
    #[arg(long, default_value_t = 3)]
    pub views: usize,
    /// Instances per batch.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Continue the run RUN (or --out) from its checkpoint, with the data folder and every
    /// setting of its `run.json`: only --iters, --data and --quiet may be given beside it.
    #[arg(long, value_name = "RUN")]
    pub resume: Option<Option<PathBuf>>,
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
    /// scored and the exact gradient of the expected cost (docs/TRAINING.md says why exact
    /// is the default).
    #[arg(long, value_enum, default_value_t = DEFAULT_HYPOTHESIS_GRADIENT)]
    pub hypothesis_gradient: HypothesisGradient,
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
    /// Independent starts (seeds --seed, --seed + 1, ...): each trains --start-iters
    /// iterations and the run goes on with the one whose consistency loss is lowest
    /// (docs/TRAINING.md, "Several starts").
    #[arg(long, default_value_t = 1)]
    pub starts: usize,
    /// Iterations of each start with --starts above 1 (default: a quarter of --iters).
    #[arg(long)]
    pub start_iters: Option<usize>,
}

/// The iterations of a run when --iters is not given.
pub const DEFAULT_ITERS: usize = 10_000;

/// Only to parse the defaults of [`Args`].
#[derive(clap::Parser)]
struct Defaults {
    #[command(flatten)]
    args: Args,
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
            iters: self.iters.unwrap_or(DEFAULT_ITERS),
            checkpoint_every: self.checkpoint_every,
            known_rotation: self.known_rotation,
            translation_prior_weight: self.translation_prior,
            shape_translation_prior_weight: self.shape_translation_prior,
            scale_priors: self.scale_priors,
            lr_final: self.lr_final,
            hypothesis_gradient: self.hypothesis_gradient,
            starts: self.starts,
            start_iters: match (self.starts, self.start_iters) {
                (1, _) => 0,
                (_, Some(n)) => n,
                (_, None) => self.iters.unwrap_or(DEFAULT_ITERS) / 4,
            },
            ..TrainConfig::new(self.supervision, self.obs)
        }
    }
}

/// What a `mvc train` invocation trains: the settings, the data folder, the run folder and
/// whether it resumes. With `--resume`, the settings and the data folder come from the run's
/// `run.json` (so it works from any folder), `--iters` may raise the total, and any other
/// training flag given must agree with the run's.
///
/// # Errors
/// A missing or unreadable `run.json`, a data folder that cannot be found, or a flag that
/// disagrees with the run being resumed.
pub fn plan(args: &Args) -> Result<(TrainConfig, PathBuf, PathBuf, bool)> {
    let Some(resume) = &args.resume else {
        let (Some(data), Some(out)) = (&args.data, &args.out) else {
            bail!("mvc train needs --data and --out (or --resume RUN)");
        };
        return Ok((args.config(), data.clone(), out.clone(), false));
    };
    let out = match (resume, &args.out) {
        (Some(r), Some(o)) if r != o => {
            bail!(
                "--resume {} and --out {} name different runs; give one",
                r.display(),
                o.display()
            )
        }
        (Some(r), _) => r.clone(),
        (None, Some(o)) => o.clone(),
        (None, None) => bail!("--resume needs the run folder: --resume RUN"),
    };
    let info = RunInfo::read(&out)?;
    let data = match &args.data {
        Some(d) => d.clone(),
        None => info.data_dir(&out)?,
    };
    let mut config = info.config.clone();
    if let Some(it) = args.iters {
        config.iters = it;
    }
    // Flags left at their defaults say nothing; flags given must match the run.
    let comparable = |mut c: TrainConfig| {
        c.iters = config.iters;
        c.background_depth = config.background_depth;
        c
    };
    let given = serde_json::to_value(comparable(args.config()))?;
    let defaults =
        Defaults::try_parse_from(["mvc-train", "--resume"]).map_err(|e| anyhow::anyhow!("{e}"))?;
    let defaults = serde_json::to_value(comparable(defaults.args.config()))?;
    let saved = serde_json::to_value(&config)?;
    let conflicts: Vec<String> = given
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(k, v)| defaults.get(k.as_str()) != Some(v) && saved.get(k.as_str()) != Some(v))
        .map(|(k, v)| {
            format!(
                "{k} {v} (the run's: {})",
                saved.get(k.as_str()).unwrap_or(&serde_json::Value::Null)
            )
        })
        .collect();
    if !conflicts.is_empty() {
        bail!(
            "{}: --resume continues the run with its own settings; give only --iters (and --data, --quiet) beside it; these flags disagree with the run: {}",
            out.join(run::RUN_JSON).display(),
            conflicts.join(", ")
        );
    }
    Ok((config, data, out, true))
}

/// Runs `mvc train`.
pub fn run(args: &Args) -> Result<()> {
    let (config, data, out, resume) = plan(args)?;
    let outcome = starts::run(config, &data, &out, resume, !args.quiet)?;
    let last = outcome
        .last
        .map_or(String::from("-"), |s| format!("{:.4}", s.total));
    if outcome.interrupted {
        bail!(
            "interrupted at iteration {}; resume with `mvc train --resume {}`",
            outcome.iterations,
            out.display()
        );
    }
    println!(
        "trained {} iterations in {:.1} s; last loss {last}; run in {}",
        outcome.iterations,
        outcome.seconds,
        out.display()
    );
    Ok(())
}
