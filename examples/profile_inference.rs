//! Runs shape or pose inference in a loop for profiling (`perf record`, `valgrind
//! --tool=callgrind --toggle-collect=profile_inference::infer`), and prints a digest of the
//! outputs (FNV-1a over the int8 occupancy bytes, the f32 occupancy bits, the pose fields) so
//! that two builds can be checked to compute the same results:
//! `cargo run --release --example profile_inference -- shape int8 20`. `MVC_NO_AVX512=1`
//! selects the 256-bit f32 kernels on a CPU with AVX-512; `MVC_PROFILE_BLOB=path` runs a
//! saved blob; `MVC_PROFILE_LAYERS=1` times each layer.

use mvc_infer::arch::NetConfig;
use mvc_infer::model::{Model, ModelConfig, Net};
use mvc_infer::{pose, shape};
use mvc_train::export::{self, Format};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;

fn fnv(h: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *h = (*h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
    }
}

/// One inference; returns the digest of its outputs. Out of line, so that a profiler can
/// count it alone.
#[inline(never)]
fn infer(m: &Model<'_>, net: &str, int8: bool, image: &[u8]) -> Result<u64> {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    match (net, int8) {
        ("shape", false) => {
            let mut a = vec![0.0f32; m.arena_len()];
            let mut o = vec![0.0f32; 32768];
            shape::predict_f32(m, image, &mut a, &mut o)?;
            o.iter().for_each(|v| fnv(&mut h, &v.to_le_bytes()));
        }
        ("shape", true) => {
            let mut a = vec![0i16; m.arena_len()];
            let mut o = vec![0u8; 32768];
            shape::predict_int8(m, image, &mut a, &mut o)?;
            fnv(&mut h, &o);
        }
        (_, false) => {
            let mut a = vec![0.0f32; m.arena_len()];
            let p = pose::predict_f32(m, image, &mut a)?;
            for x in &p.hypotheses {
                for v in [x.azimuth, x.elevation, x.probability] {
                    fnv(&mut h, &v.to_le_bytes());
                }
            }
        }
        (_, true) => {
            let mut a = vec![0i16; m.arena_len()];
            let p = pose::predict_int8(m, image, &mut a)?.to_prediction(m.config());
            for x in &p.hypotheses {
                for v in [x.azimuth, x.elevation, x.probability] {
                    fnv(&mut h, &v.to_le_bytes());
                }
            }
        }
    }
    Ok(h)
}

/// Attributes the time since the previous report to the layer being reported (streamed
/// layers report slice by slice, each after computing it).
struct Timer {
    last: std::time::Instant,
    per_layer: std::collections::BTreeMap<usize, f64>,
}

impl Timer {
    fn tick(&mut self, layer: usize) {
        let now = std::time::Instant::now();
        *self.per_layer.entry(layer).or_default() += (now - self.last).as_secs_f64();
        self.last = now;
    }
}

impl mvc_infer::forward::Observer for Timer {
    fn f32(&mut self, _: Net, layer: usize, _: usize, _: &[f32]) {
        self.tick(layer);
    }
    fn int8(&mut self, _: Net, layer: usize, _: usize, _: &[i16]) {
        self.tick(layer);
    }
}

/// `MVC_PROFILE_LAYERS=1`: the mean time of each layer over `n` inferences (the input
/// conversion is counted in the first layer, the output function in none).
fn layer_times(m: &Model<'_>, net: &str, int8: bool, image: &[u8], n: usize) -> Result<()> {
    let mut timer = Timer {
        last: std::time::Instant::now(),
        per_layer: Default::default(),
    };
    let (mut af, mut ai) = (vec![0.0f32; m.arena_len()], vec![0i16; m.arena_len()]);
    let (mut of, mut oi) = (vec![0.0f32; 32768], vec![0u8; 32768]);
    for _ in 0..n {
        timer.last = std::time::Instant::now();
        match (net, int8) {
            ("shape", false) => {
                shape::predict_f32_observed(m, image, &mut af, &mut of, &mut timer)?
            }
            ("shape", true) => {
                shape::predict_int8_observed(m, image, &mut ai, &mut oi, &mut timer)?
            }
            (_, false) => drop(pose::predict_f32_observed(m, image, &mut af, &mut timer)?),
            (_, true) => drop(pose::predict_int8_observed(m, image, &mut ai, &mut timer)?),
        }
    }
    let layers = match net {
        "shape" => m.config().net.shape_layers(),
        _ => m.config().net.pose_layers(),
    };
    let total: f64 = timer.per_layer.values().sum();
    for (i, t) in &timer.per_layer {
        let name = layers
            .get(*i)
            .map_or_else(|| "?".to_string(), |l| format!("{:?}", l.op));
        println!("{i:>3} {:>8.3} ms  {name}", t * 1e3 / n.max(1) as f64);
    }
    println!("    {:>8.3} ms  total", total * 1e3 / n.max(1) as f64);
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let net = args.get(1).map_or("shape", String::as_str);
    let int8 = args.get(2).is_some_and(|a| a == "int8");
    let n: usize = args.get(3).and_then(|a| a.parse().ok()).unwrap_or(20);
    let config = ModelConfig::new(NetConfig::PAPER);
    let s = export::random_net(&config, Net::Shape, 1);
    let p = export::random_net(&config, Net::Pose, 1);
    let images = export::synthetic_images(64, 2, 2);
    let format = if int8 { Format::Int8 } else { Format::F32 };
    let (mut blob, _) = export::write_model(&config, &s, &p, format, &images, 0.5)?;
    // MVC_PROFILE_BLOB=path: run the blob saved there (written on the first run), to check
    // that another build's kernels compute the same outputs from the very same blob (an int8
    // export's calibration runs the f32 kernels, whose last bits depend on their summation
    // order). A saved int8 blob of an older format version with the same int8 layout is
    // read with its version field updated.
    if let Ok(path) = std::env::var("MVC_PROFILE_BLOB") {
        match std::fs::read(&path) {
            Ok(mut saved) if saved.len() > 8 => {
                let v = mvc_infer::model::format::VERSION.to_le_bytes();
                saved[4..6].copy_from_slice(&v);
                let n = saved.len() - 4;
                let crc = mvc_infer::model::crc32(&saved[..n]);
                saved[n..].copy_from_slice(&crc.to_le_bytes());
                blob = saved;
            }
            _ => std::fs::write(&path, &blob)?,
        }
    }
    let m = Model::parse(&blob)?;
    // MVC_NO_AVX512=1: the 256-bit f32 kernels even where the CPU has AVX-512 (the same
    // digest is expected).
    let wide = mvc_infer::kernels::allow_avx512(std::env::var("MVC_NO_AVX512").is_err());
    eprintln!(
        "f32 kernels: {}",
        if wide {
            "512-bit (AVX-512)"
        } else {
            "256-bit or narrower"
        }
    );
    if std::env::var("MVC_PROFILE_LAYERS").is_ok() {
        return layer_times(&m, net, int8, &images[0], n);
    }
    let t = std::time::Instant::now();
    let mut digest = 0;
    for _ in 0..n {
        digest = infer(&m, net, int8, &images[0])?;
    }
    println!(
        "{net} {}: {:.3} ms per inference, digest {digest:016x}",
        if int8 { "int8" } else { "f32" },
        t.elapsed().as_secs_f64() * 1e3 / n.max(1) as f64
    );
    Ok(())
}
