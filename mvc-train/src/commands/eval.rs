//! `mvc eval`: scores a training run (or a `.mvc` blob, f32 or int8, through `mvc-infer`) on a
//! dataset split as the paper does; writes `metrics.json` and `report.md`.

use std::path::PathBuf;

use anyhow::{Result, anyhow, bail};
use clap::Args as ClapArgs;

use crate::data::dataset::{Dataset, Instance, Meta, Split};
use crate::eval::figures;
use crate::eval::predict::{BlobPredictor, CheckpointPredictor, Predictor};
use crate::eval::report;
use crate::eval::score::{self, AlignMode, EvalOptions, Metrics};
use crate::io;
use crate::train::config::{ObsKind, Supervision};
use crate::train::run::RunInfo;

/// Arguments of `mvc eval`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// Training run folder.
    #[arg(long, required_unless_present = "model", conflicts_with = "model")]
    pub run: Option<PathBuf>,
    /// A `.mvc` blob to score instead of a run (needs --data).
    #[arg(long, requires = "data")]
    pub model: Option<PathBuf>,
    /// Dataset folder (default: the one the run trained on).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Split to score.
    #[arg(long, value_enum, default_value = "test")]
    pub split: Split,
    /// Frame alignment (default: search, except for runs trained in the true frame: 3d, gt-pose).
    #[arg(long, value_enum)]
    pub align: Option<AlignMode>,
    /// Output folder (default: RUN/eval-SPLIT, or MODEL.eval-SPLIT).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the metrics (what `metrics.json` holds) as JSON on stdout, and nothing else.
    #[arg(long)]
    pub json: bool,
}

/// Scores a run or a blob; returns the metrics and writes them with the report.
pub fn evaluate_run(args: &Args) -> Result<Metrics> {
    let split = format!("eval-{:?}", args.split).to_lowercase();
    let (mut predictor, data, setting, default_out): (Box<dyn Predictor>, PathBuf, _, PathBuf) =
        match (&args.run, &args.model) {
            (Some(run), _) => {
                let info = RunInfo::read(run)?;
                let data = match &args.data {
                    Some(d) => d.clone(),
                    None => info.data_dir(run)?,
                };
                let setting = Some((info.config.supervision, info.config.obs));
                (
                    Box::new(CheckpointPredictor::open(run)?),
                    data,
                    setting,
                    run.join(&split),
                )
            }
            (None, Some(model)) => {
                let data = args
                    .data
                    .clone()
                    .ok_or_else(|| anyhow!("--model needs --data"))?;
                let out = PathBuf::from(format!("{}.{split}", model.display()));
                (Box::new(BlobPredictor::open(model)?), data, None, out)
            }
            (None, None) => bail!("give --run RUN or --model MODEL.mvc"),
        };
    let sup = setting.map(|s: (Supervision, ObsKind)| s.0);
    let supervised_frame = matches!(sup, Some(Supervision::ThreeD | Supervision::GtPose));
    let opts = EvalOptions {
        split: args.split,
        align: args.align.unwrap_or(if supervised_frame {
            AlignMode::None
        } else {
            AlignMode::Search
        }),
        score_pose: sup != Some(Supervision::ThreeD),
        ..EvalOptions::default()
    };
    let metrics = score::evaluate(predictor.as_mut(), &data, &opts)?;
    let meta: Meta = io::read_json(&data.join("dataset.json"))?;
    let out = args.out.clone().unwrap_or(default_out);
    std::fs::create_dir_all(&out)
        .map_err(|e| anyhow!("{}: cannot create folder: {e}", out.display()))?;
    io::write_json(&out.join("metrics.json"), &metrics)?;
    let (split_data, _) = Dataset::load(&data, Some(args.split))?;
    let instances: Vec<&Instance> = split_data.instances.iter().collect();
    figures::write_all(predictor.as_mut(), &instances, &metrics, &out, 6)?;
    let md = report::markdown(&metrics, setting, &meta.category);
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(metrics)
}

/// Runs `mvc eval`.
pub fn run(args: &Args) -> Result<()> {
    let m = evaluate_run(args)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&m)?);
        return Ok(());
    }
    println!(
        "IoU {:.3} (threshold {:.2}; mean-shape baseline {}); Acc_pi/6 {}; median rotation error {} deg; {} images",
        m.iou,
        m.threshold,
        m.baseline.map_or("-".into(), |b| format!("{:.3}", b.iou)),
        m.acc_pi_6.map_or("-".into(), |v| format!("{v:.3}")),
        m.median_rotation_error_deg
            .map_or("-".into(), |v| format!("{v:.1}")),
        m.images
    );
    Ok(())
}
