//! The `mvc` command line: one subcommand per job (see `mvc --help`).

use clap::{Parser, Subcommand};
use mvc_train::commands;

/// mvc: learn single-view shape and pose from multi-view consistency, and run it anywhere.
#[derive(Debug, Parser)]
#[command(name = "mvc", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The whole method in one command: data, training, evaluation, int8 export, inference.
    Demo(commands::demo::Args),
    /// Loss and gradients of a voxel grid and a pose against a depth or mask image.
    Consistency(commands::consistency::Args),
    /// Write a .mvc model blob (f32 or int8) and its quantization report.
    Export(commands::export::Args),
    /// Bring weights trained elsewhere (PyTorch, safetensors) into a run folder.
    Import(commands::import::Args),
    /// Run a .mvc model on an image: voxels, pose, a render; score and refine against an observation.
    Infer(commands::infer::Args),
    /// Make and inspect datasets: synth, meshes, photos, preview.
    Data(commands::data::Args),
    /// Train the shape and pose networks on a dataset.
    Train(commands::train::Args),
    /// Score a training run on a dataset split as the paper does.
    Eval(commands::eval::Args),
    /// The device self-test on the host: expected digests and outputs for firmware and wasm.
    Selftest(commands::selftest::Args),
    /// The paper's Table 1 on the built-in benchmark (every supervision setting x observation).
    Table1(commands::table1::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Demo(a) => commands::demo::run(a),
        Command::Consistency(a) => commands::consistency::run(a),
        Command::Export(a) => commands::export::run(a),
        Command::Import(a) => commands::import::run(a),
        Command::Infer(a) => commands::infer::run(a),
        Command::Data(a) => commands::data::run(a),
        Command::Train(a) => commands::train::run(a),
        Command::Eval(a) => commands::eval::run(a),
        Command::Selftest(a) => commands::selftest::run(a),
        Command::Table1(a) => commands::table1::run(a),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
