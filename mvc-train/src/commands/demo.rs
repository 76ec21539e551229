//! `mvc demo`: the whole method in one command. Generates a small benchmark, trains the shape
//! and pose networks without shape or pose labels (multi-view, rotation unknown, depth
//! observations), evaluates as the paper does, exports int8, evaluates the int8 blob through
//! `mvc-infer` the same way, runs `mvc-infer` on a test image (with pose refinement against its
//! depth), and writes a report folder: `report.md` with the figures and a summary table.
//! `--quick` does the same at toy sizes in a couple of minutes (a smoke test).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args as ClapArgs;

use crate::commands::consistency::Kind;
use crate::commands::{eval as eval_cmd, export as export_cmd, infer as infer_cmd};
use crate::data::dataset::{Dataset, Split};
use crate::data::procedural::Category;
use crate::data::synth::{self, SynthConfig};
use crate::eval::score::Metrics;
use crate::export::Format;
use crate::io;
use crate::train::config::{NetSize, ObsKind, Supervision, TrainConfig};
use crate::train::run;

/// Arguments of `mvc demo`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// Output folder (data, run, report).
    #[arg(long, default_value = "demo")]
    pub out: PathBuf,
    /// Toy sizes (small networks, few instances and iterations): a smoke test of every stage.
    #[arg(long)]
    pub quick: bool,
    /// Object category.
    #[arg(long, value_enum, default_value = "car")]
    pub category: Category,
    /// Training iterations (default: 6000, or 300 with --quick).
    #[arg(long)]
    pub iters: Option<usize>,
    /// Instances of the benchmark (default: 600, or 80 with --quick).
    #[arg(long)]
    pub instances: Option<usize>,
    /// Seed of everything.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Wall time of each stage, seconds.
#[derive(Default)]
struct Times {
    stages: Vec<(&'static str, f64)>,
}

impl Times {
    fn run<T>(&mut self, name: &'static str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        println!("== {name}");
        let t = Instant::now();
        let r = f()?;
        self.stages.push((name, t.elapsed().as_secs_f64()));
        Ok(r)
    }
}

/// Verification views per instance in the demo: all 5 of the benchmark's.
pub const DEMO_VIEWS: usize = 5;

/// Runs `mvc demo`.
pub fn run(args: &Args) -> Result<()> {
    let out = &args.out;
    let (instances, iters, net) = if args.quick {
        (
            args.instances.unwrap_or(80),
            args.iters.unwrap_or(300),
            NetSize::Small,
        )
    } else {
        (
            args.instances.unwrap_or(600),
            args.iters.unwrap_or(6000),
            NetSize::Paper,
        )
    };
    let data = out.join("data");
    let run_dir = out.join("run");
    let model = out.join("model-int8.mvc");
    let mut times = Times::default();

    times.run("generate the benchmark", || {
        let mut cfg = SynthConfig::new(args.category, instances, args.seed);
        if args.quick {
            cfg.view.supersample = 2;
        }
        if !data.join("dataset.json").exists() {
            let bar = crate::progress::bar(instances as u64, "data");
            synth::write_dataset(&cfg, &data, &bar)?;
            crate::progress::finish(&bar);
        }
        println!(
            "{instances} {} instances, 5 views each, in {}",
            args.category.name(),
            data.display()
        );
        Ok(())
    })?;

    let config = TrainConfig {
        net,
        // Ten times the paper's rate (for the discriminator too, keeping the paper's ratio), to
        // learn within the demo's budget.
        lr: 1e-3,
        disc_lr: 1e-3,
        // Every view of an instance checks its shape, as the paper's code did (the paper says
        // 2 to 3): on the demo's cars, training seeds 1 and 2, IoU 0.788 and 0.785 against
        // 0.765 and 0.781 with 3 views (docs/RESULTS.md, "The demo").
        views: DEMO_VIEWS,
        iters,
        checkpoint_every: 1000,
        seed: args.seed,
        ..TrainConfig::new(Supervision::NoRot, ObsKind::Depth)
    };
    times.run("train (no shape or pose labels)", || {
        let resume = run_dir.join(run::CHECKPOINT).exists();
        let o = run::run(config.clone(), &data, &run_dir, resume, true)?;
        anyhow::ensure!(
            !o.interrupted,
            "interrupted; run `mvc demo` again to continue"
        );
        Ok(())
    })?;

    let eval_args = |run: Option<PathBuf>, model: Option<PathBuf>, out: PathBuf| eval_cmd::Args {
        run,
        model,
        data: Some(data.clone()),
        split: Split::Test,
        align: None,
        json: false,
        out: Some(out),
    };
    let f32_metrics = times.run("evaluate the trained networks", || {
        eval_cmd::evaluate_run(&eval_args(Some(run_dir.clone()), None, out.join("eval")))
    })?;
    times.run("export int8", || {
        export_cmd::export_run(&run_dir, Format::Int8, &model)
    })?;
    let int8_metrics = times.run("evaluate the int8 blob through mvc-infer", || {
        eval_cmd::evaluate_run(&eval_args(None, Some(model.clone()), out.join("eval-int8")))
    })?;
    let infer_dir = out.join("infer");
    times.run(
        "mvc-infer on a test image, refined against its depth",
        || {
            let (test, _) = Dataset::load(&data, Some(Split::Test))?;
            let inst = test.instances.first().context("no test instance")?;
            infer_cmd::run(&infer_cmd::Args {
                model: model.clone(),
                image: data.join(&inst.name).join("rgb_0.png"),
                observation: Some(data.join(&inst.name).join("depth_0.png")),
                kind: Kind::Depth,
                refine: 20,
                threshold: f32_metrics.threshold,
                out: infer_dir.clone(),
                json: false,
            })
        },
    )?;

    let md = report(
        args,
        &config,
        instances,
        &f32_metrics,
        &int8_metrics,
        &times,
    )?;
    io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    println!("\n{md}\nreport: {}", out.join("report.md").display());
    Ok(())
}

fn fmt(v: Option<f32>, d: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.d$}"))
}

fn report(
    args: &Args,
    config: &TrainConfig,
    instances: usize,
    f: &Metrics,
    q: &Metrics,
    times: &Times,
) -> Result<String> {
    let rel = |p: &str| p.to_string();
    let mut s = format!(
        "# mvc demo\n\nShape and pose learned from multi-view depth alone (no shape or pose labels): {instances} procedural {}s, 5 views each; `{:?}` networks trained {} iterations (no-rot, depth, lr {}, {} verification views per instance); evaluated on the {} test images (2 per test object) as the paper does.\n\n",
        args.category.name(),
        config.net,
        config.iters,
        config.lr,
        config.views,
        f.images
    );
    s.push_str("| model | IoU | Acc_pi/6 | median rotation error (deg) |\n|---|---|---|---|\n");
    for (name, m) in [
        ("trained networks (f32)", f),
        ("int8 blob through mvc-infer", q),
    ] {
        s.push_str(&format!(
            "| {name} | {:.3} | {} | {} |\n",
            m.iou,
            fmt(m.acc_pi_6, 3),
            fmt(m.median_rotation_error_deg, 1)
        ));
    }
    if let Some(b) = f.baseline {
        s.push_str(&format!(
            "| mean-shape baseline (the training shapes' mean for every image) | {:.3} | - | - |\n",
            b.iou
        ));
    }
    s.push_str("\n| stage | wall time |\n|---|---|\n");
    for (name, t) in &times.stages {
        s.push_str(&format!("| {name} | {t:.0} s |\n"));
    }
    let total: f64 = times.stages.iter().map(|t| t.1).sum();
    s.push_str(&format!("| total | {:.1} min |\n\n", total / 60.0));
    s.push_str(&format!(
        "## Figures\n\n![training curves]({})\n\n![shapes and poses]({})\n\nPer row, one test image: the input; the true voxels and the predicted voxels (after the frame alignment) from a fixed view; the true voxels seen from the predicted pose and from the true pose.\n\n![pose distribution]({})\n\nTrue and predicted camera positions of every test image.\n\n`mvc-infer` on one test image ({}): ![voxels]({})\n",
        rel("run/curves.png"),
        rel("eval/shapes.png"),
        rel("eval/poses.png"),
        rel("infer/pose.json"),
        rel("infer/render.png"),
    ));
    Ok(s)
}
