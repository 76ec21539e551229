//! `mvc table1`: the paper's Table 1 on the built-in benchmark: the supervision settings (3d,
//! gt-pose, no-rot, no-rot-trans) times the observations (mask, depth) for one category, each
//! trained and evaluated as `mvc train` and `mvc eval` do, written as a table beside the paper's
//! numbers (`table1.md`, `table1.json`). Resumable: finished cells are kept, unfinished ones
//! continue from their checkpoints.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use clap::Args as ClapArgs;
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use crate::commands::eval as eval_cmd;
use crate::data::dataset::{Dataset, Split};
use crate::data::procedural::Category;
use crate::data::synth::{self, DEFAULT_TRANSLATION, SynthConfig};
use crate::eval::{baseline, paper};
use crate::io;
use crate::train::config::{NetSize, ObsKind, Supervision, TrainConfig};
use crate::train::{run, starts};

/// Arguments of `mvc table1`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// The object category.
    #[arg(long, value_enum, default_value = "car")]
    pub category: Category,
    /// Training iterations per cell.
    #[arg(long, default_value_t = 10_000)]
    pub iters: usize,
    /// Instances of the generated benchmark.
    #[arg(long, default_value_t = 1000)]
    pub instances: usize,
    /// Seed of the data and of every run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Learning rate of every run.
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f32,
    /// Network sizes.
    #[arg(long, value_enum, default_value = "paper")]
    pub config: NetSize,
    /// Output folder (data, runs, table).
    #[arg(long, default_value = "table1")]
    pub out: PathBuf,
    /// Hide the progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Train nothing: write the table of the cells finished so far (the others listed as not
    /// yet trained), as for a table that spans sessions.
    #[arg(long)]
    pub table_only: bool,
    /// Train only these cells (comma-separated folder names: `3d`, `gt-pose-mask`,
    /// `gt-pose-depth`, `no-rot-mask`, `no-rot-depth`, `no-rot-trans-mask`,
    /// `no-rot-trans-depth`); the others are kept if finished and listed as not yet trained
    /// if not, as for a table that spans sessions and takes its most wanted cells first.
    #[arg(long, value_delimiter = ',')]
    pub cells: Vec<String>,
    /// Independent starts of each cell without pose supervision (no-rot, no-rot-trans), each
    /// a quarter of --iters long, the run going on with the lowest consistency loss
    /// (`mvc train --starts`, docs/TRAINING.md); 1: one start.
    #[arg(long, default_value_t = 1)]
    pub starts: usize,
}

/// Checks `--cells`: each name must be one of [`CELLS`]' folder names.
fn check_selection(names: &[String]) -> Result<()> {
    let known: Vec<String> = CELLS.iter().map(|&(s, o)| cell_name(s, o)).collect();
    for n in names {
        if !known.contains(n) {
            anyhow::bail!(
                "--cells: no cell named {n:?}; the cells are {}",
                known.join(", ")
            );
        }
    }
    Ok(())
}

/// One row of the table: a setting and observation, our scores and the run's cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Supervision setting.
    pub supervision: Supervision,
    /// Observation.
    pub obs: ObsKind,
    /// Iterations trained.
    pub iterations: usize,
    /// Training wall time, seconds (summed over resumed invocations).
    pub train_seconds: f64,
    /// Test IoU.
    pub iou: f32,
    /// Test Acc_pi/6.
    pub acc_pi_6: Option<f32>,
    /// Test median rotation error, degrees.
    pub median_rotation_error_deg: Option<f32>,
    /// Test mean translation error.
    pub mean_translation_error: Option<f32>,
    /// Test IoU of the mean-shape baseline on the cell's data (absent in records written
    /// before it existed; the table computes it from the data then).
    #[serde(default)]
    pub baseline_iou: Option<f32>,
}

/// The cells, in the paper's column order (3-D supervision has one column; it is trained on
/// the voxels, with no observation).
pub const CELLS: [(Supervision, ObsKind); 7] = [
    (Supervision::ThreeD, ObsKind::Depth),
    (Supervision::GtPose, ObsKind::Mask),
    (Supervision::GtPose, ObsKind::Depth),
    (Supervision::NoRot, ObsKind::Mask),
    (Supervision::NoRot, ObsKind::Depth),
    (Supervision::NoRotTrans, ObsKind::Mask),
    (Supervision::NoRotTrans, ObsKind::Depth),
];

/// A cell's folder name.
pub fn cell_name(sup: Supervision, obs: ObsKind) -> String {
    let s = serde_json::to_value(sup)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    if sup == Supervision::ThreeD {
        s
    } else {
        format!("{s}-{obs:?}").to_lowercase()
    }
}

fn ensure_data(cfg: &SynthConfig, dir: &Path, quiet: bool) -> Result<()> {
    if dir.join("dataset.json").exists() {
        return Ok(());
    }
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        crate::progress::bar(cfg.instances as u64, "data")
    };
    synth::write_dataset(cfg, dir, &bar)?;
    crate::progress::finish(&bar);
    Ok(())
}

/// Runs (or continues) every cell, then writes the table.
pub fn run(args: &Args) -> Result<()> {
    check_selection(&args.cells)?;
    let out = &args.out;
    let base = SynthConfig::new(args.category, args.instances, args.seed);
    let mut translated = base.clone();
    translated.view.translation_range = DEFAULT_TRANSLATION;
    let (centred_dir, translated_dir) = (out.join("data"), out.join("data-translated"));
    ensure_data(&base, &centred_dir, args.quiet)?;
    ensure_data(&translated, &translated_dir, args.quiet)?;
    // Each dataset's baseline, loaded only for finished cells whose records predate it (a
    // cell evaluated now gets it from its evaluation).
    let mut baselines: [Option<Option<f32>>; 2] = [None, None];
    let mut cells = Vec::new();
    for (sup, obs) in CELLS {
        let name = cell_name(sup, obs);
        let dir = out.join("runs").join(&name);
        let record = dir.join("table1-cell.json");
        let (data, which) = if sup == Supervision::NoRotTrans {
            (&translated_dir, 1)
        } else {
            (&centred_dir, 0)
        };
        let mut cell: Option<Cell> = io::read_json(&record).ok();
        if let Some(c) = cell.as_mut().filter(|c| c.iterations >= args.iters) {
            println!("{name}: done");
            if c.baseline_iou.is_none() {
                let b = match baselines[which] {
                    Some(b) => b,
                    None => {
                        let (d, _) = Dataset::load(data, None)?;
                        let b =
                            baseline::mean_shape_baseline(&d.instances, Split::Test).map(|b| b.iou);
                        *baselines[which].insert(b)
                    }
                };
                c.baseline_iou = b;
                io::write_json(&record, c)?;
            }
            cells.extend(cell);
            continue;
        }
        if args.table_only || !(args.cells.is_empty() || args.cells.contains(&name)) {
            println!("{name}: not yet trained");
            continue;
        }
        let cfg = TrainConfig {
            net: args.config,
            lr: args.lr,
            disc_lr: args.lr,
            seed: args.seed,
            iters: args.iters,
            ..TrainConfig::new(sup, obs)
        };
        let cfg = if sup.is_unsupervised() && args.starts > 1 {
            TrainConfig {
                starts: args.starts,
                start_iters: args.iters / 4,
                ..cfg
            }
        } else {
            cfg
        };
        println!(
            "{name}: training {} iterations on {}",
            args.iters,
            data.display()
        );
        let resume = dir.join(run::CHECKPOINT).exists() || dir.join(starts::STARTS_DIR).exists();
        let start = Instant::now();
        let outcome = starts::run(cfg, data, &dir, resume, !args.quiet)?;
        let seconds =
            cell.as_ref().map_or(0.0, |c| c.train_seconds) + start.elapsed().as_secs_f64();
        if outcome.interrupted {
            anyhow::bail!("interrupted in {name}; run the same command again to continue");
        }
        let m = eval_cmd::evaluate_run(&eval_cmd::Args {
            run: Some(dir.clone()),
            model: None,
            data: None,
            split: Split::Test,
            align: None,
            json: false,
            out: None,
        })?;
        let c = Cell {
            supervision: sup,
            obs,
            iterations: outcome.iterations,
            train_seconds: seconds,
            iou: m.iou,
            acc_pi_6: m.acc_pi_6,
            median_rotation_error_deg: m.median_rotation_error_deg,
            mean_translation_error: m.mean_translation_error,
            baseline_iou: m.baseline.map(|b| b.iou),
        };
        io::write_json(&record, &c)?;
        println!(
            "{name}: IoU {:.3}, Acc_pi/6 {:?}, median {:?}",
            c.iou, c.acc_pi_6, c.median_rotation_error_deg
        );
        cell = Some(c);
        cells.extend(cell);
    }
    if cells.len() < CELLS.len() && !args.table_only && args.cells.is_empty() {
        anyhow::bail!("{}: some cells are missing", out.display());
    }
    io::write_json(&out.join("table1.json"), &cells)?;
    let md = markdown(&cells, args);
    io::write_atomic(&out.join("table1.md"), md.as_bytes())?;
    println!("{md}");
    Ok(())
}

/// The paper's name of a setting.
fn label(sup: Supervision) -> &'static str {
    match sup {
        Supervision::ThreeD => "3-D supervision",
        Supervision::GtPose => "multi-view + GT pose",
        Supervision::NoRot => "multi-view, no rotation",
        Supervision::NoRotTrans => "multi-view, no rotation, no translation",
    }
}

/// The observation column: none for 3-D supervision.
fn obs_label(sup: Supervision, obs: ObsKind) -> String {
    if sup == Supervision::ThreeD {
        "-".to_string()
    } else {
        format!("{obs:?}").to_lowercase()
    }
}

/// The table as Markdown, ours beside the paper's (a row per cell of [`CELLS`]; the cells not
/// in `cells` are listed as not yet trained).
pub fn markdown(cells: &[Cell], args: &Args) -> String {
    let cat = args.category.name();
    let f = |v: Option<f32>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    let mut s = format!(
        "Table 1 on the built-in benchmark, category **{cat}** ({} instances, 5 views each, seed {}; {} iterations per cell at lr {}, `--config {:?}`).\n\n",
        args.instances, args.seed, args.iters, args.lr, args.config
    );
    s.push_str("| setting | obs | IoU (ours) | mean-shape baseline IoU | IoU (paper) | Acc_pi/6 (ours) | Acc_pi/6 (paper) | median err deg (ours) | median err (paper) | mean translation err | train time |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (sup, obs) in CELLS {
        let p = paper::cell(cat, sup, obs);
        let Some(c) = cells.iter().find(|c| (c.supervision, c.obs) == (sup, obs)) else {
            let pp = p.and_then(|p| p.pose);
            s.push_str(&format!(
                "| {} | {} | not yet trained | | {} | | {} | | {} | | |\n",
                label(sup),
                obs_label(sup, obs),
                f(p.map(|p| p.iou), 2),
                f(pp.map(|x| x.0), 2),
                f(pp.map(|x| x.1), 1),
            ));
            continue;
        };
        let pp = p.and_then(|p| p.pose);
        s.push_str(&format!(
            "| {} | {} | {:.3} | {} | {} | {} | {} | {} | {} | {} | {:.0} min |\n",
            label(c.supervision),
            obs_label(c.supervision, c.obs),
            c.iou,
            f(c.baseline_iou, 3),
            f(p.map(|p| p.iou), 2),
            f(c.acc_pi_6, 3),
            f(pp.map(|x| x.0), 2),
            f(c.median_rotation_error_deg, 1),
            f(pp.map(|x| x.1), 1),
            f(c.mean_translation_error, 3),
            c.train_seconds / 60.0
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn a_partial_table_lists_every_cell_with_the_missing_ones_marked() {
        let args = Cli::parse_from(["table1", "--category", "chair", "--table-only"]).args;
        let done = Cell {
            supervision: Supervision::NoRot,
            obs: ObsKind::Depth,
            iterations: 10,
            train_seconds: 60.0,
            iou: 0.4,
            acc_pi_6: Some(0.8),
            median_rotation_error_deg: Some(9.0),
            mean_translation_error: None,
            baseline_iou: Some(0.3),
        };
        let md = markdown(&[done], &args);
        let rows: Vec<&str> = md
            .lines()
            .filter(|l| l.starts_with("| multi") || l.starts_with("| 3-D"))
            .collect();
        assert_eq!(rows.len(), CELLS.len(), "{md}");
        assert_eq!(
            md.matches("not yet trained").count(),
            CELLS.len() - 1,
            "{md}"
        );
        let row = rows.iter().find(|r| r.contains("0.400")).unwrap();
        assert!(
            row.contains("| 0.300 |") && row.contains("| 0.43 |"),
            "ours, baseline, paper: {row}"
        );
        for r in &rows {
            assert_eq!(r.matches('|').count(), 12, "11 columns: {r}");
        }
    }

    #[test]
    fn a_cell_selection_names_known_cells_only() {
        let args = Cli::parse_from(["table1", "--cells", "no-rot-mask,3d"]).args;
        assert_eq!(args.cells, ["no-rot-mask", "3d"]);
        assert!(check_selection(&args.cells).is_ok());
        let err = check_selection(&["no-rot".to_string()])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("\"no-rot\"") && err.contains("no-rot-trans-depth"),
            "{err}"
        );
    }
}
