//! `mvc import`: weights trained elsewhere (a PyTorch `state_dict()` saved as safetensors,
//! with the tensor names `mvc train` writes to `weights.safetensors`: `python/mvc_nets.py`)
//! into a run folder that `mvc eval --run`, `mvc export --run` and `mvc train --resume`
//! accept: `run.json`, `checkpoint.safetensors` (the imported weights and BatchNorm
//! statistics, fresh optimiser states, iteration 0) and `weights.safetensors`.
//!
//! Every tensor the networks of `--config` (and `--supervision`: the translation head) need
//! must be there, as F32 of the right shape, finite; any other tensor is an error, except
//! PyTorch's BatchNorm counters (`*.bn.num_batches_tracked`), which carry nothing the
//! networks use. All problems are reported at once, each naming its tensor.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use clap::Args as ClapArgs;
use safetensors::SafeTensors;
use safetensors::tensor::Dtype;

use crate::io;
use crate::nets::{Buffer, Weights};
use crate::train::config::{NetSize, ObsKind, Supervision, TrainConfig};
use crate::train::run::{self, CHECKPOINT, RUN_JSON, RunInfo, WEIGHTS};
use crate::train::trainer::Trainer;

/// Arguments of `mvc import`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// The weights: a safetensors file with `mvc train`'s tensor names
    /// (`shape.encoder.0.conv.weight`, ..., `pose.azimuth.bias`, ...), all F32.
    #[arg(long)]
    pub weights: PathBuf,
    /// The dataset the run refers to (`mvc eval`'s default data, `mvc export`'s calibration
    /// images, what `mvc train --resume` trains on).
    #[arg(long)]
    pub data: PathBuf,
    /// The run folder to create.
    #[arg(long)]
    pub out: PathBuf,
    /// Network sizes the weights are for.
    #[arg(long, value_enum, default_value = "paper")]
    pub config: NetSize,
    /// Supervision setting of the run (`no-rot-trans` has the translation head).
    #[arg(long, value_enum, default_value = "no-rot")]
    pub supervision: Supervision,
    /// Observation of the run's consistency loss.
    #[arg(long, value_enum, default_value = "depth")]
    pub obs: ObsKind,
    /// Seed of the run's later training (`mvc train --resume`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

impl Args {
    /// The run's settings: `mvc train`'s defaults with these flags, 0 iterations (so that
    /// `mvc train --resume` with the same flags and any `--iters` continues it).
    pub fn config(&self) -> TrainConfig {
        TrainConfig {
            net: self.config,
            seed: self.seed,
            iters: 0,
            ..TrainConfig::new(self.supervision, self.obs)
        }
    }
}

/// One tensor of the file.
struct FileTensor {
    dtype: Dtype,
    shape: Vec<usize>,
    data: Vec<u8>,
}

/// Reads every tensor of a safetensors file.
fn read_tensors(path: &Path) -> Result<BTreeMap<String, FileTensor>> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let st = SafeTensors::deserialize(&bytes)
        .map_err(|e| anyhow!("{}: not a safetensors file: {e}", path.display()))?;
    Ok(st
        .tensors()
        .into_iter()
        .map(|(name, view)| {
            let t = FileTensor {
                dtype: view.dtype(),
                shape: view.shape().to_vec(),
                data: view.data().to_vec(),
            };
            (name, t)
        })
        .collect())
}

/// Fills one network's parameters and statistics from the file's tensors under `prefix`,
/// taking the tensors it uses out of `file`; returns the problems found.
fn fill(
    weights: &mut Weights,
    prefix: &str,
    file: &mut BTreeMap<String, FileTensor>,
) -> Vec<String> {
    let mut problems = Vec::new();
    let specs = weights.tensors().to_vec();
    for spec in specs {
        let name = format!("{prefix}.{}", spec.name);
        let Some(t) = file.remove(&name) else {
            problems.push(format!("missing tensor `{name}` (shape {:?})", spec.shape));
            continue;
        };
        if t.dtype != Dtype::F32 {
            problems.push(format!(
                "tensor `{name}` is {:?}, not F32 (save it with `.float()`)",
                t.dtype
            ));
            continue;
        }
        if t.shape != spec.shape {
            problems.push(format!(
                "tensor `{name}` has shape {:?}, expected {:?}",
                t.shape, spec.shape
            ));
            continue;
        }
        let values: Vec<f32> = t
            .data
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            problems.push(format!("tensor `{name}`: value {i} is {}", values[i]));
            continue;
        }
        let buffer = match spec.buffer {
            Buffer::Params => weights.params_mut(),
            Buffer::Stats => weights.stats_mut(),
        };
        buffer[spec.range.clone()].copy_from_slice(&values);
        // PyTorch's BatchNorm counter beside the running mean: carries nothing we use.
        if let Some(bn) = name.strip_suffix(".running_mean") {
            file.remove(&format!("{bn}.num_batches_tracked"));
        }
    }
    problems
}

/// Which of the named sizes the file's tensors fit exactly, for a hint.
fn fitting_sizes(path: &Path, supervision: Supervision, obs: ObsKind) -> Vec<&'static str> {
    [(NetSize::Paper, "paper"), (NetSize::Small, "small")]
        .into_iter()
        .filter(|&(net, _)| {
            let config = TrainConfig {
                net,
                iters: 0,
                ..TrainConfig::new(supervision, obs)
            };
            match (read_tensors(path), Trainer::new(config)) {
                (Ok(mut file), Ok(mut t)) => {
                    fill(t.shape_net_mut().weights_mut(), "shape", &mut file).is_empty()
                        && fill(t.pose_net_mut().weights_mut(), "pose", &mut file).is_empty()
                        && file.is_empty()
                }
                _ => false,
            }
        })
        .map(|(_, name)| name)
        .collect()
}

/// A trainer for `args`' settings holding the weights of `args.weights`.
///
/// # Errors
/// If the file cannot be read or is not safetensors, or lists every missing, extra,
/// mis-typed, mis-shaped or non-finite tensor (naming the file and the tensors).
pub fn load(args: &Args) -> Result<Trainer> {
    let path = &args.weights;
    let mut file = read_tensors(path)?;
    let mut trainer = Trainer::new(args.config())?;
    let mut problems = fill(trainer.shape_net_mut().weights_mut(), "shape", &mut file);
    problems.extend(fill(
        trainer.pose_net_mut().weights_mut(),
        "pose",
        &mut file,
    ));
    for name in file.keys() {
        let hint = if name.starts_with("module.") {
            " (a DistributedDataParallel wrapper's prefix: save `model.module.state_dict()`)"
        } else if name.starts_with("pose.translation.") {
            " (the translation head: --supervision no-rot-trans)"
        } else {
            ""
        };
        problems.push(format!("unexpected tensor `{name}`{hint}"));
    }
    if problems.is_empty() {
        return Ok(trainer);
    }
    let fits = fitting_sizes(path, args.supervision, args.obs);
    let hint = if fits.is_empty() {
        String::new()
    } else {
        format!("\n  (the tensors fit --config {})", fits.join(" or "))
    };
    bail!(
        "{}: {} problem{} with the networks of --config {:?} --supervision {:?}:\n  {}{hint}",
        path.display(),
        problems.len(),
        if problems.len() == 1 { "" } else { "s" },
        args.config,
        args.supervision,
        problems.join("\n  ")
    )
}

/// Imports the weights into a new run folder.
///
/// # Errors
/// As [`load`]; a run folder that already holds a run; a dataset folder without
/// `dataset.json`; an I/O failure.
pub fn import(args: &Args) -> Result<Trainer> {
    let trainer = load(args)?;
    if !args.data.join("dataset.json").exists() {
        bail!(
            "{}: not a dataset (no dataset.json); make one with `mvc data`",
            args.data.display()
        );
    }
    let ck = args.out.join(CHECKPOINT);
    if ck.exists() {
        bail!(
            "{}: a run is already there; choose another --out",
            args.out.display()
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("{}: cannot create folder", args.out.display()))?;
    io::write_json(
        &args.out.join(RUN_JSON),
        &RunInfo::new(&args.data, &args.out, trainer.config().clone())?,
    )?;
    crate::checkpoint::save(&ck, &trainer.checkpoint()?)?;
    run::export_weights(&trainer, &args.out.join(WEIGHTS))?;
    Ok(trainer)
}

/// Runs `mvc import`.
pub fn run(args: &Args) -> Result<()> {
    let t = import(args)?;
    println!(
        "imported {} shape and {} pose parameters from {} into {} (evaluate with `mvc eval --run {}`)",
        t.shape_net().weights().len(),
        t.pose_net().weights().len(),
        args.weights.display(),
        args.out.display(),
        args.out.display()
    );
    Ok(())
}
