//! Several independent starts, one run: seeds `seed`, `seed + 1`, ... each train
//! `start_iters` iterations of the full run's schedule, and the run goes on with the start
//! whose consistency loss was lowest over the last quarter of those iterations.
//!
//! Why: without pose labels, a start can settle early on a frame in which part of the
//! instances are seen front to back (docs/RESULTS.md, "One seed's bad start"); such a run
//! never recovers, and its consistency loss stays above a good start's from the first
//! thousand iterations on. The choice uses the training loss alone, no label.
//!
//! On disk: `out/starts/seed-S/` holds each start's run folder (resumable like any run),
//! `out/starts.json` the losses and the choice ([`Choice`]), and `out` the chosen start,
//! copied there and continued: training is deterministic, so the result equals a single run
//! with the chosen seed. `mvc train --resume out` picks up wherever an interruption left it.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use serde::{Deserialize, Serialize};

use super::config::TrainConfig;
use super::run::{self, CHECKPOINT, LOG, Outcome, RUN_JSON, RunInfo};
use crate::io;

/// The folder of the starts inside a run folder.
pub const STARTS_DIR: &str = "starts";
/// The record of the starts' losses and the choice.
pub const STARTS_JSON: &str = "starts.json";

/// What `starts.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Choice {
    /// The starts' seeds.
    pub seeds: Vec<u64>,
    /// Each start's mean consistency loss over its last `window` iterations.
    pub losses: Vec<f32>,
    /// Iterations the means are over.
    pub window: usize,
    /// The seed the run goes on with.
    pub chosen: u64,
}

/// The folder of the start with `seed` in the run folder `out`.
pub fn start_dir(out: &Path, seed: u64) -> PathBuf {
    out.join(STARTS_DIR).join(format!("seed-{seed}"))
}

/// Trains `config` in `out` ([`run::run`]), through [`TrainConfig::starts`] starts when
/// that is above 1 (see the module docs).
///
/// # Errors
/// As [`run::run`], for any start or the continued run; an unreadable start log.
pub fn run(
    config: TrainConfig,
    data: &Path,
    out: &Path,
    resume: bool,
    show_progress: bool,
) -> Result<Outcome> {
    if config.starts <= 1 {
        return run::run(config, data, out, resume, show_progress);
    }
    if out.join(CHECKPOINT).exists() {
        // The chosen start already goes on in `out`: with its seed.
        let path = out.join(STARTS_JSON);
        let text = fs::read_to_string(&path)
            .with_context(|| format!("{}: cannot read the choice of start", path.display()))?;
        let choice: Choice = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a record of starts", path.display()))?;
        let cfg = TrainConfig {
            seed: choice.chosen,
            ..config
        };
        return run::run(cfg, data, out, resume, show_progress);
    }
    config.validate()?;
    if !resume && out.join(STARTS_DIR).exists() {
        bail!(
            "{}: starts of a run are already there; pass --resume to continue it, or choose another --out",
            out.join(STARTS_DIR).display()
        );
    }
    fs::create_dir_all(out).with_context(|| format!("{}: cannot create folder", out.display()))?;
    io::write_json(
        &out.join(RUN_JSON),
        &RunInfo::new(data, out, config.clone())?,
    )?;
    let window = (config.start_iters / 4).max(1);
    let mut choice = Choice {
        seeds: Vec::new(),
        losses: Vec::new(),
        window,
        chosen: config.seed,
    };
    for k in 0..config.starts as u64 {
        let seed = config.seed + k;
        let dir = start_dir(out, seed);
        let cfg = TrainConfig {
            seed,
            ..config.clone()
        };
        let again = dir.join(CHECKPOINT).exists();
        if show_progress {
            eprintln!("start {} of {} (seed {seed})", k + 1, config.starts);
        }
        let o = run::run_until(
            cfg,
            data,
            &dir,
            again,
            show_progress,
            Some(config.start_iters),
        )?;
        if o.interrupted {
            return Ok(o);
        }
        choice.seeds.push(seed);
        choice
            .losses
            .push(mean_consistency(&dir.join(LOG), window)?);
    }
    let best = (0..choice.losses.len())
        .min_by(|&a, &b| choice.losses[a].total_cmp(&choice.losses[b]))
        .ok_or_else(|| anyhow!("no start was trained"))?;
    choice.chosen = choice.seeds[best];
    io::write_json(&out.join(STARTS_JSON), &choice)?;
    if show_progress {
        eprintln!(
            "starts: consistency {:?} over their last {window} iterations; going on with seed {}",
            choice.losses, choice.chosen
        );
    }
    let from = start_dir(out, choice.chosen);
    for name in [LOG, CHECKPOINT] {
        let bytes = fs::read(from.join(name))
            .with_context(|| format!("{}: cannot read", from.join(name).display()))?;
        io::write_atomic(&out.join(name), &bytes)?;
    }
    let cfg = TrainConfig {
        seed: choice.chosen,
        ..config
    };
    run::run(cfg, data, out, true, show_progress)
}

/// The mean of the `consistency` column over the last `window` rows of a run's log.
///
/// # Errors
/// An unreadable log, or one without a row.
pub fn mean_consistency(log: &Path, window: usize) -> Result<f32> {
    let text =
        fs::read_to_string(log).with_context(|| format!("{}: cannot read", log.display()))?;
    let values: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|line| {
            line.split(',')
                .nth(2)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| anyhow!("{}: bad row `{line}`", log.display()))
        })
        .collect::<Result<_>>()?;
    let tail = &values[values.len().saturating_sub(window)..];
    if tail.is_empty() {
        bail!("{}: the log has no iteration", log.display());
    }
    Ok((tail.iter().sum::<f64>() / tail.len() as f64) as f32)
}
