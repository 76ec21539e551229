//! A training run on disk: the loop around [`Trainer::step`] with checkpoints, resume, Ctrl-C,
//! a CSV log, a progress bar, the curves plot and the weights exported as safetensors.
//!
//! The run folder holds `run.json` (every setting, and the data folder both absolute and
//! relative to the run, [`RunInfo`]), `checkpoint.safetensors` (the
//! whole state, every `checkpoint_every` iterations, at the end and on Ctrl-C, written
//! atomically), `log.csv` (one row per iteration), `curves.png` and `weights.safetensors` (both
//! networks' tensors with PyTorch-style names, `shape.encoder.0.conv.weight`, ...).

use std::fs::{self, File};
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use super::batch::TrainSet;
use super::config::TrainConfig;
use super::trainer::{RECALIBRATION_BATCHES, StepStats, Trainer};
use crate::checkpoint::{self, Checkpoint, Tensor};
use crate::data::dataset::{self, Dataset, Split};
use crate::io;
use crate::plot::{self, Series};
use crate::progress;

/// File names inside a run folder.
pub const CHECKPOINT: &str = "checkpoint.safetensors";
/// The CSV log.
pub const LOG: &str = "log.csv";
/// The run's settings.
pub const RUN_JSON: &str = "run.json";
/// The exported weights.
pub const WEIGHTS: &str = "weights.safetensors";
/// The curves plot.
pub const CURVES: &str = "curves.png";

const HEADER: &str = "iteration,total,consistency,prior,discriminator,entropy,supervised,seconds";

/// What `run.json` holds: everything `mvc train --resume RUN` and `mvc eval --run RUN` need,
/// so that they work from any folder without repeating a flag.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The dataset folder trained on: absolute (in runs made before this was so, as given on
    /// the command line).
    pub data: PathBuf,
    /// The dataset folder relative to the run folder, when both are on one file system tree
    /// (so a run and its data moved together still find each other).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data_from_run: Option<PathBuf>,
    /// Every training setting (the flags of `mvc train` but `--data`, `--out`, `--quiet`).
    pub config: TrainConfig,
}

/// `to` relative to the folder `from` (both absolute), with `..` where needed; `None` when
/// they share no root.
fn relative_path(from: &Path, to: &Path) -> Option<PathBuf> {
    let (a, b): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return None;
    }
    let mut rel = PathBuf::new();
    for _ in common..a.len() {
        rel.push("..");
    }
    for c in &b[common..] {
        rel.push(c.as_os_str());
    }
    Some(if rel.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        rel
    })
}

impl RunInfo {
    /// The record of a run in the folder `run` (which exists) trained on `data` with `config`:
    /// the data folder made absolute, and relative to the run.
    ///
    /// # Errors
    /// When either folder cannot be resolved (naming it).
    pub fn new(data: &Path, run: &Path, config: TrainConfig) -> Result<RunInfo> {
        let abs = |p: &Path| {
            fs::canonicalize(p)
                .with_context(|| format!("{}: cannot resolve this folder", p.display()))
        };
        let (data_abs, run_abs) = (abs(data)?, abs(run)?);
        Ok(RunInfo {
            data_from_run: relative_path(&run_abs, &data_abs),
            data: data_abs,
            config,
        })
    }

    /// Reads `RUN/run.json`.
    ///
    /// # Errors
    /// When it is missing or invalid (naming it).
    pub fn read(run: &Path) -> Result<RunInfo> {
        io::read_json(&run.join(RUN_JSON))
    }

    /// The dataset folder of the run in `run`: the recorded absolute path if it is there, else
    /// the path relative to the run folder, else the recorded path as it is (a relative path
    /// of an old `run.json` is then relative to the current folder).
    ///
    /// # Errors
    /// When none of them holds a `dataset.json` (the error names each place tried).
    pub fn data_dir(&self, run: &Path) -> Result<PathBuf> {
        let mut tried = Vec::new();
        let mut candidates = Vec::new();
        if self.data.is_absolute() {
            candidates.push(self.data.clone());
        }
        if let Some(rel) = &self.data_from_run {
            candidates.push(run.join(rel));
        }
        if !self.data.is_absolute() {
            candidates.push(run.join(&self.data));
            candidates.push(self.data.clone());
        }
        for c in candidates {
            if c.join("dataset.json").is_file() {
                return Ok(c);
            }
            tried.push(c.display().to_string());
        }
        bail!(
            "{}: the dataset it trained on is not at {}; pass --data",
            run.join(RUN_JSON).display(),
            tried.join(" nor at ")
        )
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Iterations done in total (including before a resume).
    pub iterations: usize,
    /// Whether Ctrl-C stopped it.
    pub interrupted: bool,
    /// The last step's statistics.
    pub last: Option<StepStats>,
    /// Wall time of this invocation, seconds.
    pub seconds: f64,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler once per process (it only raises a flag the loop checks).
fn watch_ctrl_c() {
    static INSTALLED: OnceLock<()> = OnceLock::new();
    INSTALLED.get_or_init(|| {
        if let Err(e) = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst)) {
            eprintln!("warning: cannot watch Ctrl-C ({e}); interrupting will lose progress since the last checkpoint");
        }
    });
}

/// Removes the temporary files that writes killed midway left in the run folder `out`
/// (`.checkpoint.safetensors.tmp<PID>` and the like, see [`io::write_atomic`]); returns how
/// many there were.
///
/// # Errors
/// When one cannot be removed (naming it).
pub fn remove_stale_temporaries(out: &Path) -> Result<usize> {
    let Ok(entries) = fs::read_dir(out) else {
        return Ok(0);
    };
    let prefixes = [CHECKPOINT, LOG, RUN_JSON, WEIGHTS, CURVES].map(|n| format!(".{n}.tmp"));
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if prefixes.iter().any(|p| name.starts_with(p.as_str())) {
            let path = entry.path();
            fs::remove_file(&path).with_context(|| {
                format!(
                    "{}: cannot remove this temporary file of an interrupted write",
                    path.display()
                )
            })?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Saves the trainer's checkpoint to `path` unless a tensor holds a non-finite value (then
/// the checkpoint on disk, the last finite one, is kept and the error says so).
fn save_finite(trainer: &Trainer, path: &Path, last_saved: Option<usize>) -> Result<()> {
    let ck = trainer.checkpoint()?;
    if let Some(t) = ck
        .tensors
        .iter()
        .find(|t| t.data.iter().any(|v| !v.is_finite()))
    {
        bail!(
            "training stopped: tensor `{}` is not finite at iteration {}; {}",
            t.name,
            trainer.iteration(),
            kept_checkpoint(path, last_saved)
        );
    }
    checkpoint::save(path, &ck)
}

/// Where the last finite checkpoint is, for an error that stops a run.
fn kept_checkpoint(path: &Path, last_saved: Option<usize>) -> String {
    match last_saved {
        Some(it) => format!(
            "the last finite checkpoint (iteration {it}) is {}",
            path.display()
        ),
        None => format!(
            "no finite checkpoint was written, so there is none in {}",
            path.display()
        ),
    }
}

/// Trains `config` on the dataset in `data`, in the run folder `out` (created; with `resume`,
/// continued from its checkpoint up to `config.iters`). The depth of background pixels is the
/// dataset's (`background_depth` of its `dataset.json`). Temporary files of writes killed
/// midway in an earlier invocation are removed at the start.
///
/// # Errors
/// Bad data or settings ([`TrainConfig::validate`], checked before anything is written), a run
/// folder that exists without `resume` (or is missing with it), a non-finite loss or weight
/// (the last finite checkpoint stays on disk, and the error says where it is or that none was
/// written), or an I/O failure.
pub fn run(
    config: TrainConfig,
    data: &Path,
    out: &Path,
    resume: bool,
    show_progress: bool,
) -> Result<Outcome> {
    run_until(config, data, out, resume, show_progress, None)
}

/// [`run`], stopped with a checkpoint after iteration `stop` when given and below
/// `config.iters` (the run's schedule stays that of `config.iters`; a resume continues it).
///
/// # Errors
/// As [`run`].
pub fn run_until(
    mut config: TrainConfig,
    data: &Path,
    out: &Path,
    resume: bool,
    show_progress: bool,
    stop: Option<usize>,
) -> Result<Outcome> {
    let start = Instant::now();
    config.validate()?;
    let meta = dataset::read_meta(data)?;
    config.background_depth = meta.background_depth;
    config.validate().with_context(|| {
        format!(
            "{}: background_depth {} cannot be used",
            data.join("dataset.json").display(),
            meta.background_depth
        )
    })?;
    let ck_path = out.join(CHECKPOINT);
    let mut trainer = if resume {
        let ck = checkpoint::load(&ck_path)?;
        let mut t = Trainer::from_checkpoint(&ck, &ck_path)?;
        let mut want = config.clone();
        want.iters = t.config().iters;
        if &want != t.config() {
            bail!(
                "{}: the checkpoint was made with other settings; resume takes only --iters (saved: {:?})",
                ck_path.display(),
                t.config()
            );
        }
        t.set_iters(config.iters);
        t
    } else {
        if ck_path.exists() {
            bail!(
                "{}: a run is already there; pass --resume to continue it, or choose another --out",
                out.display()
            );
        }
        fs::create_dir_all(out)
            .with_context(|| format!("{}: cannot create folder", out.display()))?;
        Trainer::new(config.clone())?
    };
    let removed = remove_stale_temporaries(out)?;
    if removed > 0 {
        eprintln!(
            "removed {removed} temporary file(s) of interrupted writes from {}",
            out.display()
        );
    }
    io::write_json(
        &out.join(RUN_JSON),
        &RunInfo::new(data, out, trainer.config().clone())?,
    )?;
    let (dataset, summary) = Dataset::load(data, Some(Split::Train))?;
    if !summary.skipped.is_empty() {
        eprintln!("{summary}");
    }
    let set = TrainSet::new(&dataset, trainer.config(), &data.display().to_string())?;
    let mut log = open_log(&out.join(LOG), trainer.iteration())?;

    let total = trainer.config().iters;
    let bar = if show_progress {
        progress::bar(total as u64, "train")
    } else {
        ProgressBar::hidden()
    };
    bar.set_position(trainer.iteration() as u64);
    watch_ctrl_c();
    INTERRUPTED.store(false, Ordering::SeqCst);
    let every = trainer.config().checkpoint_every.max(1);
    let mut last = None;
    let mut interrupted = false;
    // The iteration of the checkpoint on disk, if any (a resume starts from one).
    let mut last_saved = resume.then(|| trainer.iteration());
    let stop = stop.map_or(total, |s| s.min(total));
    while trainer.iteration() < stop {
        let stats = match trainer.step(&set) {
            Ok(s) => s,
            Err(e) => {
                bar.abandon();
                log.flush().ok();
                return Err(e.context(format!(
                    "training stopped at iteration {}; {}",
                    trainer.iteration(),
                    kept_checkpoint(&ck_path, last_saved)
                )));
            }
        };
        writeln!(
            log,
            "{},{},{},{},{},{},{},{:.3}",
            stats.iteration,
            stats.total,
            stats.consistency,
            stats.prior,
            stats.discriminator,
            stats.entropy,
            stats.supervised,
            start.elapsed().as_secs_f64()
        )
        .with_context(|| format!("{}: cannot write", out.join(LOG).display()))?;
        last = Some(stats);
        bar.set_position(trainer.iteration() as u64);
        bar.set_message(loss_message(&stats));
        let done = trainer.iteration();
        interrupted = INTERRUPTED.load(Ordering::SeqCst);
        if done % every == 0 || done == stop || interrupted {
            log.flush()
                .with_context(|| format!("{}: cannot write", out.join(LOG).display()))?;
            save_finite(&trainer, &ck_path, last_saved)?;
            last_saved = Some(done);
        }
        if interrupted {
            bar.abandon_with_message(format!(
                "interrupted; checkpoint at iteration {done} in {}",
                ck_path.display()
            ));
            break;
        }
    }
    log.flush().ok();
    if trainer.iteration() >= total && !interrupted {
        bar.finish_with_message(format!("loss {:.4}", last.map_or(f32::NAN, |s| s.total)));
        // The running statistics for the final weights (see `Trainer::recalibrate`). It
        // draws from its own RNG stream and leaves the weights alone, so an interrupted and
        // resumed run still ends bit-identical to an uninterrupted one. A resume with nothing
        // left to do recalibrates again (to the same values) and leaves a complete run folder.
        trainer.recalibrate(&set, RECALIBRATION_BATCHES)?;
        save_finite(&trainer, &ck_path, last_saved)?;
        export_weights(&trainer, &out.join(WEIGHTS))?;
        plot_log(&out.join(LOG), &out.join(CURVES))?;
    }
    Ok(Outcome {
        iterations: trainer.iteration(),
        interrupted,
        last,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The progress message of a step: the total loss and its nonzero parts.
fn loss_message(s: &StepStats) -> String {
    let mut m = format!("loss {:.4}", s.total);
    let parts = [
        ("consistency", s.consistency),
        ("prior", s.prior),
        ("supervised", s.supervised),
    ];
    let shown: Vec<String> = parts
        .iter()
        .filter(|p| p.1 != 0.0)
        .map(|(n, v)| format!("{n} {v:.4}"))
        .collect();
    if !shown.is_empty() {
        m.push_str(&format!(" ({})", shown.join(", ")));
    }
    m
}

/// Opens the CSV log to append after iteration `done - 1`: rows past it (written after the
/// checkpoint a resume starts from) are dropped.
fn open_log(path: &Path, done: usize) -> Result<BufWriter<File>> {
    let mut kept = vec![HEADER.to_string()];
    if done > 0 {
        let f = File::open(path)
            .with_context(|| format!("{}: cannot read the log to resume", path.display()))?;
        for line in BufReader::new(f).lines().skip(1) {
            let line = line.with_context(|| format!("{}: cannot read", path.display()))?;
            let it: usize = line
                .split(',')
                .next()
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| anyhow!("{}: bad row `{line}`", path.display()))?;
            if it < done {
                kept.push(line);
            }
        }
    }
    let mut text = kept.join("\n");
    text.push('\n');
    io::write_atomic(path, text.as_bytes())?;
    let f = fs::OpenOptions::new()
        .append(true)
        .open(path)
        .with_context(|| format!("{}: cannot open", path.display()))?;
    Ok(BufWriter::new(f))
}

/// Both networks' tensors with PyTorch-style names (`shape.` and `pose.` prefixes), as
/// safetensors.
pub fn export_weights(trainer: &Trainer, path: &Path) -> Result<()> {
    let mut tensors = Vec::new();
    for (prefix, w) in [
        ("shape", trainer.shape_net().weights()),
        ("pose", trainer.pose_net().weights()),
    ] {
        for (spec, data) in w.named() {
            tensors.push(Tensor {
                name: format!("{prefix}.{}", spec.name),
                shape: spec.shape.clone(),
                data: data.to_vec(),
            });
        }
    }
    let meta = serde_json::json!({ "config": trainer.config(), "iteration": trainer.iteration() });
    checkpoint::save(path, &Checkpoint { meta, tensors })
}

/// One column of the log: its name and its `(iteration, value)` points.
pub type Column = (String, Vec<(f32, f32)>);

/// The log's rows as columns.
pub fn read_log(path: &Path) -> Result<Vec<Column>> {
    let text =
        fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .ok_or_else(|| anyhow!("{}: empty log", path.display()))?
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols: Vec<Vec<(f32, f32)>> = vec![Vec::new(); names.len()];
    for line in lines {
        let v: Vec<f32> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f32::NAN))
            .collect();
        let x = v.first().copied().unwrap_or(f32::NAN);
        for (c, &y) in cols.iter_mut().zip(&v) {
            c.push((x, y));
        }
    }
    Ok(names.into_iter().zip(cols).collect())
}

/// Smooths a curve with a centred running mean over `w` points (noisy per-batch losses).
fn smooth(points: &[(f32, f32)], w: usize) -> Vec<(f32, f32)> {
    let h = w / 2;
    (0..points.len())
        .map(|i| {
            let s = &points[i.saturating_sub(h)..(i + h + 1).min(points.len())];
            (
                points[i].0,
                s.iter().map(|p| p.1).sum::<f32>() / s.len() as f32,
            )
        })
        .collect()
}

/// Plots the log's curves (smoothed over about 1% of the run) to a PNG.
pub fn plot_log(log: &Path, png: &Path) -> Result<()> {
    let cols = read_log(log)?;
    let get = |name: &str| {
        cols.iter()
            .find(|c| c.0 == name)
            .map(|c| c.1.clone())
            .unwrap_or_default()
    };
    let n = get("total").len();
    let w = (n / 100).max(1);
    let series = |name: &'static str| Series {
        label: name,
        points: smooth(&get(name), w),
    };
    let active = |name: &str| get(name).iter().any(|p| p.1 != 0.0);
    let mut panels = vec![("loss", vec![series("total"), series("consistency")])];
    if active("supervised") {
        panels.push(("supervised loss", vec![series("supervised")]));
    }
    if active("prior") {
        panels.push(("prior", vec![series("prior"), series("discriminator")]));
    }
    if active("entropy") {
        panels.push(("entropy (nats)", vec![series("entropy")]));
    }
    plot::line_panels(
        png,
        "training curves",
        "iteration",
        &panels,
        (900, 250 * panels.len() as u32 + 50),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_to_the_common_folder() {
        let rel = |a: &str, b: &str| relative_path(Path::new(a), Path::new(b));
        assert_eq!(
            rel("/w/p/runs/r", "/w/p/data"),
            Some(PathBuf::from("../../data"))
        );
        assert_eq!(
            rel("/w/p", "/w/p/data/car"),
            Some(PathBuf::from("data/car"))
        );
        assert_eq!(rel("/w/p", "/w/p"), Some(PathBuf::from(".")));
        assert_eq!(rel("/a/b", "/c"), Some(PathBuf::from("../../c")));
        assert_eq!(rel("a", "b"), None);
    }
}
