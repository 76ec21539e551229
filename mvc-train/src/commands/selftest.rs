//! `mvc selftest`: the device self-test ([`mvc_selftest`]) on the host, which makes the
//! expected outputs that a firmware (in QEMU) and the wasm module (in Node) must reproduce
//! bit for bit. It reads a test-vector folder ([`mvc_selftest::vectors`]: the int8 blob
//! `model.mvc`, and with `--make-inputs SEED` first renders its image and depth observation:
//! a procedural chair from a random view, at the model's sizes), runs every stage, and writes
//! the host's occupancy, pose and report (`expected.txt`) into the folder. It also times the
//! int8 shape network natively (`native.txt`), the figure the wasm test compares Node with.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args as ClapArgs;
use mvc_infer::model::Model;
use mvc_infer::shape;
use mvc_selftest::report;
use mvc_selftest::run::{self, Clock, Inputs, Occupancy, Options};
use mvc_selftest::vectors;

use crate::data::procedural::Category;
use crate::data::render;
use crate::data::rng::{self, Purpose};
use crate::data::synth::{self, ViewConfig};
use crate::io;

/// Arguments of `mvc selftest`.
#[derive(Clone, Debug, ClapArgs)]
pub struct Args {
    /// The test-vector folder (holds `model.mvc`; receives the outputs).
    #[arg(long)]
    pub vectors: PathBuf,
    /// Render the input image and depth observation from this seed first (else read them).
    #[arg(long)]
    pub make_inputs: Option<u64>,
    /// Timed runs of each network natively (their medians go to `native.txt`).
    #[arg(long, default_value_t = 10)]
    pub repeat: usize,
}

/// Nanoseconds since the run started.
struct Nanos(Instant);

impl Clock for Nanos {
    fn now(&mut self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
}

fn read(dir: &Path, name: &str) -> Result<Vec<u8>> {
    let path = dir.join(name);
    std::fs::read(&path).with_context(|| format!("{}: cannot read", path.display()))
}

fn le_bytes<const N: usize, T: Copy>(values: &[T], f: fn(T) -> [u8; N]) -> Vec<u8> {
    values.iter().flat_map(|&v| f(v)).collect()
}

/// Renders the input image (the model's image size) and depth observation (its intrinsics,
/// in [`mvc_selftest::DEPTH_SCALE`] units) of a procedural chair from a random view.
pub fn make_inputs(model: &Model<'_>, seed: u64) -> Result<(Vec<u8>, Vec<u16>)> {
    let c = model.config();
    let mesh = synth::mesh(Category::Chair, seed, 0)?;
    let view = ViewConfig::default();
    let (pose, light) = synth::sample_view(&mut rng::stream(seed, Purpose::Views, 0), &view);
    let k = c.intrinsics;
    let rgb_k = k.scaled(c.net.image_size as f32 / k.width as f32);
    let image = render::rgb(&mesh, &pose, &rgb_k, &light, view.supersample);
    let (depth, _) = render::depth_and_mask(&mesh, &pose, &k, c.background_depth);
    let depth = depth
        .iter()
        .map(|&d| (d * mvc_selftest::DEPTH_SCALE).round().clamp(0.0, 65535.0) as u16)
        .collect();
    Ok((image, depth))
}

/// Runs `mvc selftest`.
pub fn run(args: &Args) -> Result<()> {
    let dir = &args.vectors;
    let blob = read(dir, vectors::MODEL)?;
    let model_path = dir.join(vectors::MODEL);
    let model =
        Model::parse(&blob).map_err(|e| anyhow!("{}: not a model: {e}", model_path.display()))?;
    let (image, depth) = match args.make_inputs {
        Some(seed) => {
            let (image, depth) = make_inputs(&model, seed)?;
            io::write_atomic(&dir.join(vectors::IMAGE), &image)?;
            io::write_atomic(
                &dir.join(vectors::DEPTH),
                &le_bytes(&depth, u16::to_le_bytes),
            )?;
            (image, depth)
        }
        None => {
            let image = read(dir, vectors::IMAGE)?;
            let depth = read(dir, vectors::DEPTH)?
                .chunks_exact(2)
                .map(|b| u16::from_le_bytes([b[0], b[1]]))
                .collect();
            (image, depth)
        }
    };
    let c = *model.config();
    let g = c.net.grid_size();
    let mut occupancy = vec![0u8; g * g * g];
    let mut arena = vec![0i16; model.arena_len()];
    let inputs = Inputs {
        model: &blob,
        image: &image,
        depth: &depth,
    };
    let report = run::run(
        &inputs,
        &mut arena,
        Occupancy::Predict(&mut occupancy),
        &Options { refine: true },
        &mut Nanos(Instant::now()),
    )
    .map_err(|f| anyhow!("{}: {f}", dir.display()))?;
    let mut text = String::new();
    report::write(&mut text, &report, "ns")?;
    io::write_atomic(&dir.join(vectors::OCCUPANCY), &occupancy)?;
    let pose = mvc_infer::pose::predict_int8(&model, &image, &mut arena)
        .map_err(|e| anyhow!("pose: {e}"))?
        .to_prediction(&c);
    let mut floats = vec![0.0f32; vectors::pose_len(pose.hypotheses.len())];
    let n = vectors::pose_floats(&pose, &mut floats);
    io::write_atomic(
        &dir.join(vectors::POSE),
        &le_bytes(&floats[..n], f32::to_le_bytes),
    )?;
    io::write_atomic(&dir.join(vectors::EXPECTED), text.as_bytes())?;
    print!("{text}");

    if args.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let mut out = vec![0u8; g * g * g];
    shape::predict_int8(&model, &image, &mut arena, &mut out).map_err(|e| anyhow!("shape: {e}"))?;
    // Medians of `repeat` timed calls (robust on a shared machine; the Node tests take the
    // median too).
    let median = |mut f: Box<dyn FnMut() -> Result<()> + '_>| -> Result<f64> {
        let mut ms = Vec::with_capacity(args.repeat);
        for _ in 0..args.repeat {
            let t = Instant::now();
            f()?;
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ms.sort_by(f64::total_cmp);
        Ok(ms[ms.len() / 2])
    };
    let ms = median(Box::new(|| {
        shape::predict_int8(&model, &image, &mut arena, &mut out)
            .map(|_| ())
            .map_err(|e| anyhow!("shape: {e}"))
    }))?;
    let pose_ms = median(Box::new(|| {
        mvc_infer::pose::predict_int8(&model, &image, &mut arena)
            .map(|_| ())
            .map_err(|e| anyhow!("pose: {e}"))
    }))?;
    let native = format!("shape_int8_ms {ms:.3}\npose_int8_ms {pose_ms:.3}\n");
    io::write_atomic(&dir.join(vectors::NATIVE), native.as_bytes())?;
    println!(
        "native shape int8: {ms:.3} ms per image, pose int8: {pose_ms:.3} ms (medians of {})",
        args.repeat
    );
    println!("wrote {} (expected outputs)", dir.display());
    Ok(())
}
