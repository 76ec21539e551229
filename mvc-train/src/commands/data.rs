//! `mvc data`: make and inspect datasets. `synth` generates the built-in benchmark, `meshes`
//! converts a folder of meshes (or ShapeNet), `photos` a pose-free multi-view photo set, and
//! `preview` draws a contact sheet. Each shows a progress bar with an ETA and ends with a
//! summary line; the work runs on a rayon pool of 4 threads per core (`--threads` to change),
//! so that the cores keep rendering while other threads wait for their files to reach the disk.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::{Args as ClapArgs, Subcommand};
use indicatif::ProgressBar;
use mvc_infer::geometry::ELEVATION_RANGE_DEG;

use crate::data::dataset::{Dataset, DepthFormat, LoadSummary, Split, WriteSummary};
use crate::data::loaders::{meshes, photos};
use crate::data::preview;
use crate::data::procedural::Category;
use crate::data::synth::{self, DEFAULT_TRANSLATION, SynthConfig, ViewConfig};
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
    /// The seed of everything.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

impl ViewArgs {
    fn config(&self) -> ViewConfig {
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
            ..ViewConfig::default()
        }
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
    /// Convert a folder of meshes (OBJ, OFF, STL, PLY; ShapeNetCore v1/v2 layouts).
    Meshes {
        /// Input folder.
        #[arg(long = "in")]
        input: PathBuf,
        /// Which axis of the input points up.
        #[arg(long, value_enum, default_value_t = meshes::UpAxis::Y)]
        up: meshes::UpAxis,
        /// Turn the objects about the up axis by this many degrees (to face +z).
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        yaw: f32,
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
}

/// Prints a conversion's skipped inputs (stderr) and its summary lines.
fn print_converted((w, s): (WriteSummary, LoadSummary), out: &std::path::Path, what: &str) {
    print_skipped(&s);
    print_written(&w, out);
    println!(
        "skipped {} of {} {what}",
        s.skipped.len(),
        s.skipped.len() + w.instances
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
                view: view.config(),
            };
            let bar = progress_bar(*instances as u64, "synth");
            let w = synth::write_dataset(&cfg, out, &bar);
            crate::progress::finish(&bar);
            print_written(&w?, out);
        }
        DataCommand::Meshes {
            input,
            up,
            yaw,
            category,
            view,
            out,
        } => {
            let cfg = meshes::ConvertConfig {
                up: *up,
                yaw_deg: *yaw,
                category: category.clone(),
                seed: view.seed,
                view: view.config(),
            };
            let bar = progress_bar(0, "meshes");
            let r = meshes::convert(input, out, &cfg, &bar);
            crate::progress::finish(&bar);
            print_converted(r?, out, "meshes");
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
