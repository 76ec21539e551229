//! The networks of one training step at the paper's sizes (SPEC section 4, issue 4 part 8):
//! the shape net on 8 images and the pose net on 24 images (8 instances x 3 views), forward
//! (train mode) + backward, on the machine's rayon pool. Throughput is reported in FLOP
//! (criterion's "elem/s" = FLOP/s): `2 * 3 * MACs` per image (forward, and a backward of
//! twice the forward's work), about 4.4 GFLOP for the whole step.
//!
//! `cargo bench --bench nets` (add `-- step` for the combined step only).

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mvc_infer::arch::NetConfig;
use mvc_train::nets::{PoseGrad, PoseNet, ShapeNet};
use mvc_train::nn::Mode;

const SHAPE_BATCH: usize = 8;
const POSE_BATCH: usize = 24;

fn values(n: usize, seed: u32, scale: f32, offset: f32) -> Vec<f32> {
    (0..n)
        .map(|i| {
            ((i as u32 ^ seed).wrapping_mul(0x9E37_79B9) >> 8) as f32 / 16_777_216.0 * scale
                + offset
        })
        .collect()
}

struct Step {
    shape: ShapeNet,
    pose: PoseNet,
    shape_images: Vec<f32>,
    pose_images: Vec<f32>,
    d_occupancy: Vec<f32>,
    d_pose: Vec<f32>,
}

impl Step {
    fn new() -> Step {
        let cfg = NetConfig::PAPER;
        let s = cfg.image_size;
        Step {
            shape: ShapeNet::new(&cfg, 1).expect("paper config"),
            pose: PoseNet::new(&cfg, 2).expect("paper config"),
            shape_images: values(SHAPE_BATCH * 3 * s * s, 1, 1.0, 0.0),
            pose_images: values(POSE_BATCH * 3 * s * s, 2, 1.0, 0.0),
            d_occupancy: values(SHAPE_BATCH * cfg.grid_size().pow(3), 3, 2e-5, -1e-5),
            d_pose: values(POSE_BATCH * cfg.hypotheses, 4, 0.1, -0.05),
        }
    }

    fn shape(&mut self) {
        let occ = self
            .shape
            .forward(&self.shape_images, SHAPE_BATCH, Mode::Train)
            .expect("forward");
        black_box(occ);
        self.shape.weights_mut().zero_grad();
        self.shape.backward(&self.d_occupancy).expect("backward");
    }

    fn pose(&mut self) {
        let out = self
            .pose
            .forward(&self.pose_images, POSE_BATCH, Mode::Train)
            .expect("forward");
        black_box(out);
        self.pose.weights_mut().zero_grad();
        let d = &self.d_pose;
        let g = PoseGrad {
            azimuth: d,
            elevation: d,
            probabilities: d,
            translation: None,
        };
        self.pose.backward(g).expect("backward");
    }
}

fn bench(c: &mut Criterion) {
    let cfg = NetConfig::PAPER;
    let shape_flop = (6 * cfg.shape_macs() * SHAPE_BATCH) as u64;
    let pose_flop = (6 * cfg.pose_macs() * POSE_BATCH) as u64;
    println!(
        "FLOP per step: shape {:.2} G + pose {:.2} G = {:.2} G; rayon threads {}",
        shape_flop as f64 * 1e-9,
        pose_flop as f64 * 1e-9,
        (shape_flop + pose_flop) as f64 * 1e-9,
        rayon::current_num_threads()
    );
    let mut step = Step::new();
    let mut g = c.benchmark_group("nets");
    g.sample_size(20);
    g.throughput(Throughput::Elements(shape_flop + pose_flop));
    g.bench_function("step", |b| {
        b.iter(|| {
            step.shape();
            step.pose();
        })
    });
    g.throughput(Throughput::Elements(shape_flop));
    g.bench_function("shape_8", |b| b.iter(|| step.shape()));
    g.throughput(Throughput::Elements(pose_flop));
    g.bench_function("pose_24", |b| b.iter(|| step.pose()));
    g.finish();
}

/// The choice behind `mvc_train::nn::gemm` (SPEC section 10): two products of one of these
/// networks' per-image shapes, either one per core (`rayon::join`, `Par::Seq` each: what the
/// networks do with their batch shards) or one after the other with `Par::rayon(2)` inside.
fn gemm_par(c: &mut Criterion) {
    use faer::linalg::matmul::matmul;
    use faer::{Accum, MatMut, MatRef, Par};
    let product =
        |d: &mut [f32], a: &[f32], b: &[f32], (m, k, n): (usize, usize, usize), par: Par| {
            let dst = MatMut::from_column_major_slice_mut(d, n, m).transpose_mut();
            let lhs = MatRef::from_row_major_slice(a, m, k);
            let rhs = MatRef::from_row_major_slice(b, k, n);
            matmul(dst, Accum::Replace, lhs, rhs, 1.0, par);
        };
    let mut g = c.benchmark_group("gemm_par");
    g.sample_size(30);
    // (M, K, N): last transposed conv's forward slab, its d_input, the first 2-D conv.
    for shape @ (m, k, n) in [(512, 16, 1024), (16, 512, 1024), (8, 27, 4096)] {
        let (a, b) = (values(m * k, 5, 1.0, -0.5), values(k * n, 6, 1.0, -0.5));
        let (mut d1, mut d2) = (vec![0.0f32; m * n], vec![0.0f32; m * n]);
        g.throughput(Throughput::Elements((4 * m * k * n) as u64));
        g.bench_function(format!("{m}x{k}x{n}/seq_one_per_core"), |bch| {
            bch.iter(|| {
                rayon::join(
                    || product(&mut d1, &a, &b, shape, Par::Seq),
                    || product(&mut d2, &a, &b, shape, Par::Seq),
                );
            })
        });
        g.bench_function(format!("{m}x{k}x{n}/rayon2_inside"), |bch| {
            bch.iter(|| {
                product(&mut d1, &a, &b, shape, Par::rayon(2));
                product(&mut d2, &a, &b, shape, Par::rayon(2));
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, gemm_par);
criterion_main!(benches);
