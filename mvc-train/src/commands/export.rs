//! `mvc export`: writes a `.mvc` model blob (f32 or int8) and its quantization report
//! (`<out>.report.json`: per-layer error, and IoU and rotation agreement of int8 with f32). The
//! networks come from a training run (`--run RUN`, calibrated and compared on the RGB images of
//! the run's validation split, 2 per object) or from `--random-init SEED` (randomly initialised,
//! for tests, benches and firmware builds; calibrated on the PNG images of `--calibration DIR`,
//! or on deterministic synthetic images when none is given).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, ValueEnum};
use mvc_infer::arch::NetConfig;
use mvc_infer::model::{ModelConfig, Net};

use crate::export::{self, FloatNet, Format};
use crate::io;

/// The precision to write.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// int8 weights and activations.
    Int8,
    /// f32 weights.
    F32,
}

/// Network sizes for `--random-init`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SizeArg {
    /// The paper's sizes.
    Paper,
    /// `NetConfig::SMALL`.
    Small,
    /// `NetConfig::TINY`: the smallest network (32x32 images, 2 channels everywhere).
    Tiny,
}

/// Arguments of `mvc export`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// The training run to export (its checkpoint).
    #[arg(
        long,
        conflicts_with = "random_init",
        required_unless_present = "random_init"
    )]
    pub run: Option<PathBuf>,
    /// Export randomly initialised networks made from this seed instead.
    #[arg(long)]
    pub random_init: Option<u64>,
    /// Network sizes of the random networks.
    #[arg(long, value_enum, default_value_t = SizeArg::Paper)]
    pub size: SizeArg,
    /// The pose network also predicts a translation.
    #[arg(long)]
    pub predict_translation: bool,
    /// int8 or f32.
    #[arg(long, value_enum)]
    pub format: FormatArg,
    /// The blob to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Folder of PNG images (the config's image size, RGB) to calibrate int8 activations on.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Number of synthetic calibration images when no folder is given.
    #[arg(long, default_value_t = 16)]
    pub calibration_count: usize,
}

/// Reads every PNG of a folder as interleaved RGB8 of `size x size` pixels, in name order.
pub fn read_images(dir: &Path, size: usize) -> Result<Vec<Vec<u8>>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    paths.sort();
    if paths.is_empty() {
        bail!("{}: no PNG images", dir.display());
    }
    paths.iter().map(|p| read_rgb(p, size)).collect()
}

/// Reads one PNG as interleaved RGB8 of `size x size` pixels.
pub fn read_rgb(path: &Path, size: usize) -> Result<Vec<u8>> {
    let img = io::read_png(path)?.to_rgb8();
    if (img.width, img.height) != (size, size) {
        bail!(
            "{}: image is {}x{}, the model needs {size}x{size}",
            path.display(),
            img.width,
            img.height
        );
    }
    Ok(img.data)
}

/// Writes a blob and its report from networks and calibration images (int8 and f32 shapes
/// compared at `threshold`).
pub fn write(
    config: &ModelConfig,
    nets: (&FloatNet, &FloatNet),
    format: Format,
    images: &[Vec<u8>],
    threshold: f32,
    out: &Path,
) -> Result<()> {
    let (blob, report) = export::write_model(config, nets.0, nets.1, format, images, threshold)?;
    io::write_atomic(out, &blob)?;
    let report_path = PathBuf::from(format!("{}.report.json", out.display()));
    io::write_json(&report_path, &report)?;
    println!(
        "wrote {} ({} bytes) and {}",
        out.display(),
        blob.len(),
        report_path.display()
    );
    if let Some(a) = &report.agreement {
        println!(
            "int8 vs f32 on {} calibration images: mean IoU {:.4} at {:.2} (min {:.4}), median rotation error {:.2} deg, {:.0}% within 5 deg",
            a.images,
            a.mean_iou,
            a.threshold,
            a.min_iou,
            a.median_rotation_error_deg,
            100.0 * a.fraction_within_5_deg
        );
    }
    Ok(())
}

/// The validation split's RGB images of a run's dataset, 2 per object, as calibration images.
pub fn validation_images(data: &Path) -> Result<(Vec<Vec<u8>>, mvc_infer::geometry::Intrinsics)> {
    let (d, _) = crate::data::dataset::Dataset::load(data, Some(crate::data::dataset::Split::Val))?;
    let k = d
        .meta
        .intrinsics
        .to_intrinsics(&data.join("dataset.json"))?;
    let images: Vec<Vec<u8>> = d
        .instances
        .iter()
        .flat_map(|i| i.views.iter().take(2).map(|v| v.rgb.clone()))
        .collect();
    if images.is_empty() {
        bail!("{}: no validation images to calibrate on", data.display());
    }
    Ok((images, k))
}

/// Exports a training run's networks. The int8 and f32 shapes are compared at the threshold
/// the evaluation uses: the f32 model's best on the validation split (after the frame
/// alignment for runs that learned their own frame).
pub fn export_run(run: &Path, format: Format, out: &Path) -> Result<()> {
    use crate::eval::score::{self, AlignMode, EvalOptions};
    use crate::train::config::Supervision;
    let mut predictor = crate::eval::predict::CheckpointPredictor::open(run)?;
    let info = crate::train::run::RunInfo::read(run)?;
    let data = info.data_dir(run)?;
    let (images, k) = validation_images(&data)?;
    let threshold = if format == Format::Int8 {
        let own_frame = matches!(
            info.config.supervision,
            Supervision::NoRot | Supervision::NoRotTrans
        );
        let opts = EvalOptions {
            split: crate::data::dataset::Split::Val,
            align: if own_frame {
                AlignMode::Search
            } else {
                AlignMode::None
            },
            score_pose: false,
            ..EvalOptions::default()
        };
        score::evaluate(&mut predictor, &data, &opts)?.threshold
    } else {
        0.5
    };
    let trainer = predictor.trainer();
    let config = crate::export::trained::model_config(trainer, k);
    let (shape, pose) = crate::export::trained::float_nets(trainer);
    write(&config, (&shape, &pose), format, &images, threshold, out)
}

/// Runs `mvc export`.
pub fn run(args: &Args) -> Result<()> {
    let format = match args.format {
        FormatArg::Int8 => Format::Int8,
        FormatArg::F32 => Format::F32,
    };
    let seed = match (&args.run, args.random_init) {
        (Some(run), _) => return export_run(run, format, &args.out),
        (None, Some(seed)) => seed,
        (None, None) => bail!("give --run RUN or --random-init SEED"),
    };
    let net = match args.size {
        SizeArg::Paper => NetConfig::PAPER,
        SizeArg::Small => NetConfig::SMALL,
        SizeArg::Tiny => NetConfig::TINY,
    };
    let config = ModelConfig::new(NetConfig {
        predict_translation: args.predict_translation,
        ..net
    });
    let shape = export::random_net(&config, Net::Shape, seed);
    let pose = export::random_net(&config, Net::Pose, seed);
    let images = match &args.calibration {
        Some(dir) => read_images(dir, net.image_size)?,
        None => export::synthetic_images(net.image_size, args.calibration_count.max(1), seed),
    };
    write(&config, (&shape, &pose), format, &images, 0.5, &args.out)
}
