//! `mvc data`: make and inspect datasets. `synth` generates the built-in benchmark, `meshes`
//! converts folders of meshes (or ShapeNet) into one dataset, `merge` joins datasets, `photos` a pose-free multi-view photo set, and
//! `preview` draws a contact sheet. Each shows a progress bar with an ETA and ends with a
//! summary line; the work runs on a rayon pool of 4 threads per core (`--threads` to change),
//! so that the cores keep rendering while other threads wait for their files to reach the disk.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, Subcommand};
use indicatif::ProgressBar;
use mvc_infer::geometry::{ELEVATION_RANGE_DEG, Mat3};

use crate::data::dataset::{Dataset, DepthFormat, LoadSummary, Split, WriteSummary};
use crate::data::loaders::{meshes, photos};
use crate::data::merge;
use crate::data::orient::{self, Axis, Orient};
use crate::data::preview;
use crate::data::procedural::Category;
use crate::data::synth::{self, DEFAULT_TRANSLATION, SynthConfig, ViewConfig};
use crate::data::voxel_check::VoxelCheck;
use crate::io;

/// Arguments of `mvc data`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub command: DataCommand,
    /// Worker threads (default: 4 per core, since most of the time goes to waiting for the
    /// disk to sync each written file, while the rendering keeps every core busy).
    #[arg(long, global = true)]
    pub threads: Option<usize>,
}

/// Camera and rendering options shared by `synth` and `meshes`.
#[derive(Clone, Debug, ClapArgs)]
pub struct ViewArgs {
    /// Views per instance.
    #[arg(long, default_value_t = 5)]
    pub views: usize,
    /// Randomly translate the object (the unknown-translation setting).
    #[arg(long)]
    pub translate: bool,
    /// Half-range of the random translation per axis, with --translate.
    #[arg(long, default_value_t = DEFAULT_TRANSLATION)]
    pub translation_range: f32,
    /// Lowest camera elevation, degrees.
    #[arg(long, default_value_t = ELEVATION_RANGE_DEG.0, allow_hyphen_values = true)]
    pub elevation_min: f32,
    /// Highest camera elevation, degrees.
    #[arg(long, default_value_t = ELEVATION_RANGE_DEG.1, allow_hyphen_values = true)]
    pub elevation_max: f32,
    /// RGB supersampling per axis (anti-aliasing).
    #[arg(long, default_value_t = 4)]
    pub supersample: usize,
    /// Depth file format.
    #[arg(long, value_enum, default_value_t = DepthFormat::Png)]
    pub depth_format: DepthFormat,
    /// Side of the depth and mask images, pixels (even, 8 to 128; the field of view and the
    /// 64 x 64 RGB images stay the same).
    #[arg(long, default_value_t = 32)]
    pub obs_size: usize,
    /// Masks as the fraction of each pixel the object covers, on N x N sub-samples (1: each
    /// pixel sampled at its centre, as the depth).
    #[arg(long, default_value_t = 1)]
    pub mask_supersample: usize,
    /// The seed of everything.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

impl ViewArgs {
    fn config(&self) -> Result<ViewConfig> {
        ViewConfig {
            views: self.views,
            elevation_deg: (self.elevation_min, self.elevation_max),
            translation_range: if self.translate {
                self.translation_range
            } else {
                0.0
            },
            supersample: self.supersample,
            depth_format: self.depth_format,
            mask_supersample: self.mask_supersample,
            ..ViewConfig::default()
        }
        .with_observation_size(self.obs_size)
    }
}

/// The `mvc data` subcommands.
#[derive(Clone, Debug, Subcommand)]
pub enum DataCommand {
    /// Generate the built-in benchmark of procedural objects.
    Synth {
        /// Object category.
        #[arg(long, value_enum)]
        category: Category,
        /// Number of instances.
        #[arg(long, default_value_t = 1000)]
        instances: usize,
        /// Cameras and rendering.
        #[command(flatten)]
        view: ViewArgs,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Convert folders of meshes (OBJ, OFF, STL, PLY; ShapeNetCore v1/v2 layouts) into one
    /// dataset. Each orientation flag is given once (for every --in) or once per --in, in
    /// order; `default` leaves one source at its default.
    Meshes {
        /// Input folder (repeat for several sources).
        #[arg(long = "in", required = true)]
        input: Vec<PathBuf>,
        /// The sources' up axis: +x, -x, +y, -y, +z or -z (default +y; ShapeNet files: +y).
        #[arg(long, allow_hyphen_values = true)]
        up: Vec<AxisArg>,
        /// The axis the sources' fronts face (default +z; for --up +z: -y; for -z: +y;
        /// ShapeNet files: -z).
        #[arg(long, allow_hyphen_values = true)]
        front: Vec<AxisArg>,
        /// A rotation instead of --up and --front: turns about axes by signed degrees, the first
        /// applied first (e.g. x-90,y180).
        #[arg(long, allow_hyphen_values = true)]
        rotate: Vec<RotateArg>,
        /// Then turn the objects about the up axis by this many degrees.
        #[arg(long, allow_hyphen_values = true)]
        yaw: Vec<f32>,
        /// What to do with objects whose voxels are hollow or far from their silhouettes.
        #[arg(long, value_enum, default_value_t = VoxelCheck::Warn)]
        voxel_check: VoxelCheck,
        /// Category name for dataset.json (default: the input folder's name).
        #[arg(long)]
        category: Option<String>,
        /// Cameras and rendering.
        #[command(flatten)]
        view: ViewArgs,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Merge datasets into one (each instance keeps its files, split and provenance).
    Merge {
        /// The datasets (two or more; also as --in).
        #[arg(num_args = 0..)]
        datasets: Vec<PathBuf>,
        /// More datasets.
        #[arg(long = "in")]
        input: Vec<PathBuf>,
        /// Category name (default: the inputs' common one, else their names joined by +).
        #[arg(long)]
        category: Option<String>,
        /// Draw the splits again over all instances with this seed.
        #[arg(long)]
        resplit: Option<u64>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Convert a pose-free multi-view photo set (instance folders of images and masks).
    Photos {
        /// Input folder.
        #[arg(long = "in")]
        input: PathBuf,
        /// Category name for dataset.json (default: the input folder's name).
        #[arg(long)]
        category: Option<String>,
        /// Seed of the split assignment.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Draw a contact sheet of a dataset.
    Preview {
        /// Dataset folder.
        dir: PathBuf,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// Number of instances (rows).
        #[arg(long, default_value_t = 8)]
        rows: usize,
        /// Only this split.
        #[arg(long, value_enum)]
        split: Option<Split>,
    },
}

/// A signed axis, or `default` (`--up`, `--front`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisArg(pub Option<Axis>);

impl std::str::FromStr for AxisArg {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim() == "default" {
            return Ok(AxisArg(None));
        }
        s.parse().map(|a| AxisArg(Some(a)))
    }
}

/// A rotation, or `default` (`--rotate`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotateArg(pub Option<Mat3>);

impl std::str::FromStr for RotateArg {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim() == "default" {
            return Ok(RotateArg(None));
        }
        orient::parse_rotation(s).map(|r| RotateArg(Some(r)))
    }
}

/// The value of a per-source flag for source `i` of `n`: none, one for all, or one each.
fn per_source<T: Copy>(flag: &str, values: &[T], i: usize, n: usize) -> Result<Option<T>> {
    match values.len() {
        0 => Ok(None),
        1 => Ok(Some(values[0])),
        m if m == n => Ok(Some(values[i])),
        m => bail!(
            "{flag} is given {m} times for {n} --in folders; give it once (for all) or once per --in"
        ),
    }
}

/// The orientation of each `--in` from the per-source flags.
fn source_specs(
    input: &[PathBuf],
    up: &[AxisArg],
    front: &[AxisArg],
    rotate: &[RotateArg],
    yaw: &[f32],
) -> Result<Vec<meshes::SourceSpec>> {
    let n = input.len();
    input
        .iter()
        .enumerate()
        .map(|(i, dir)| {
            Ok(meshes::SourceSpec {
                input: dir.clone(),
                orient: Orient {
                    up: per_source("--up", up, i, n)?.and_then(|a| a.0),
                    front: per_source("--front", front, i, n)?.and_then(|a| a.0),
                    rotate: per_source("--rotate", rotate, i, n)?.and_then(|r| r.0),
                    yaw_deg: per_source("--yaw", yaw, i, n)?.unwrap_or(0.0),
                },
            })
        })
        .collect()
}

/// A progress bar with an ETA ([`crate::progress::bar`]: lines on stdout in a log).
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = crate::progress::bar(len, what);
    bar.enable_steady_tick(Duration::from_millis(200));
    bar
}

fn print_written(w: &WriteSummary, out: &std::path::Path) {
    println!(
        "wrote {} instances ({} train / {} val / {} test), {} views to {} in {:.1} s",
        w.instances,
        w.split_counts[0],
        w.split_counts[1],
        w.split_counts[2],
        w.views,
        out.display(),
        w.seconds
    );
}

fn print_skipped(s: &LoadSummary) {
    for k in &s.skipped {
        eprintln!("skipped {}: {}", k.path.display(), k.reason);
    }
    for k in &s.warnings {
        eprintln!("warning: {}: {}", k.path.display(), k.reason);
    }
}

/// Prints a conversion's skipped inputs (stderr) and its summary lines.
fn print_converted((w, s): (WriteSummary, LoadSummary), out: &std::path::Path, what: &str) {
    print_skipped(&s);
    print_written(&w, out);
    println!(
        "skipped {} of {} {what}; {} warnings",
        s.skipped.len(),
        s.skipped.len() + w.instances,
        s.warnings.len()
    );
}

/// Runs `mvc data`.
pub fn run(args: &Args) -> Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = args.threads.unwrap_or(4 * cores).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the worker threads")?;
    pool.install(|| run_command(&args.command))
}

fn run_command(cmd: &DataCommand) -> Result<()> {
    match cmd {
        DataCommand::Synth {
            category,
            instances,
            view,
            out,
        } => {
            let cfg = SynthConfig {
                category: *category,
                instances: *instances,
                seed: view.seed,
                view: view.config()?,
            };
            let bar = progress_bar(*instances as u64, "synth");
            let w = synth::write_dataset(&cfg, out, &bar);
            crate::progress::finish(&bar);
            print_written(&w?, out);
        }
        DataCommand::Meshes {
            input,
            up,
            front,
            rotate,
            yaw,
            voxel_check,
            category,
            view,
            out,
        } => {
            let specs = source_specs(input, up, front, rotate, yaw)?;
            let cfg = meshes::ConvertConfig {
                orient: Orient::default(),
                category: category.clone(),
                seed: view.seed,
                view: view.config()?,
                voxel_check: *voxel_check,
            };
            let bar = progress_bar(0, "meshes");
            let r = meshes::convert_sources(&specs, out, &cfg, &bar);
            crate::progress::finish(&bar);
            print_converted(r?, out, "meshes");
        }
        DataCommand::Merge {
            datasets,
            input,
            category,
            resplit,
            out,
        } => {
            let all: Vec<PathBuf> = datasets.iter().chain(input).cloned().collect();
            let cfg = merge::MergeConfig {
                category: category.clone(),
                resplit: *resplit,
            };
            let bar = progress_bar(0, "merge");
            let r = merge::merge(&all, out, &cfg, &bar);
            crate::progress::finish(&bar);
            print_converted(r?, out, "instances");
        }
        DataCommand::Photos {
            input,
            category,
            seed,
            out,
        } => {
            let bar = progress_bar(0, "photos");
            let r = photos::convert(input, out, category.as_deref(), *seed, &bar);
            crate::progress::finish(&bar);
            print_converted(r?, out, "instances");
        }
        DataCommand::Preview {
            dir,
            out,
            rows,
            split,
        } => {
            let start = Instant::now();
            let (data, summary) = Dataset::load(dir, *split)?;
            print_skipped(&summary);
            let sheet = preview::contact_sheet(&data, *rows)?;
            io::write_png(out, &sheet)?;
            println!(
                "loaded {summary}; contact sheet of {} rows ({}x{}) written to {} in {:.1} s",
                rows.min(&data.instances.len()),
                sheet.width,
                sheet.height,
                out.display(),
                start.elapsed().as_secs_f64()
            );
        }
    }
    Ok(())
}
