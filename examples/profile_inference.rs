//! Runs shape or pose inference in a loop for profiling (`perf record`, `valgrind
//! --tool=callgrind`): `cargo run --release --example profile_inference -- shape int8 20`.

use mvc_infer::arch::NetConfig;
use mvc_infer::model::{Model, ModelConfig, Net};
use mvc_infer::{pose, shape};
use mvc_train::export::{self, Format};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;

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
    let (blob, _) = export::write_model(&config, &s, &p, format, &images, 0.5)?;
    let m = Model::parse(&blob)?;
    let t = std::time::Instant::now();
    for _ in 0..n {
        match (net, int8) {
            ("shape", false) => {
                let mut a = vec![0.0f32; m.arena_len()];
                let mut o = vec![0.0f32; 32768];
                shape::predict_f32(&m, &images[0], &mut a, &mut o)?;
            }
            ("shape", true) => {
                let mut a = vec![0i16; m.arena_len()];
                let mut o = vec![0u8; 32768];
                shape::predict_int8(&m, &images[0], &mut a, &mut o)?;
            }
            (_, false) => {
                let mut a = vec![0.0f32; m.arena_len()];
                pose::predict_f32(&m, &images[0], &mut a)?;
            }
            (_, true) => {
                let mut a = vec![0i16; m.arena_len()];
                pose::predict_int8(&m, &images[0], &mut a)?;
            }
        }
    }
    println!(
        "{net} {}: {:.3} ms per inference",
        if int8 { "int8" } else { "f32" },
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    );
    Ok(())
}
