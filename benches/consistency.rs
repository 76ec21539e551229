//! The consistency loss at the paper's sizes: one view of 32 x 32 pixels, 80 depth samples per
//! ray, a 32^3 grid (81,920 sample points). Loss alone (one ray at a time, and eight over a
//! padded grid: `consistency_lanes`) and loss + gradients on one thread, and
//! loss + gradients of 8 views on both cores (one gradient buffer per view, as the trainer does).
//! Throughput is reported in sample points per second.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mvc_infer::consistency::{self, DepthSamples, Observation, RaySettings, View};
use mvc_infer::consistency_lanes;
use mvc_infer::geometry::{Intrinsics, Pose};
use mvc_infer::grid::Grid;
use rayon::prelude::*;

const G: usize = 32;

/// A soft blob like a network's prediction: a squashed sphere with a smooth boundary and a
/// faint background, never exactly 0 or 1.
fn blob() -> Vec<f32> {
    let c = |i: usize| -1.0 + 2.0 * i as f32 / (G - 1) as f32;
    (0..G * G * G)
        .map(|n| {
            let (x, y, z) = (c(n % G), c((n / G) % G), c(n / (G * G)));
            let r = (x * x / 0.5 + y * y / 0.3 + z * z / 0.7).sqrt();
            1.0 / (1.0 + (12.0 * (r - 0.8)).exp())
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let voxels = blob();
    let grid = Grid::new(&voxels, G).unwrap();
    let mut buf = [0.0f32; 80];
    let settings = RaySettings::with_defaults(DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap());
    let k = Intrinsics::DEFAULT;
    // Observations: the blob's expected depth from poses a little off the evaluated ones.
    let poses: Vec<Pose> = (0..8)
        .map(|i| Pose::look_at(0.7 * i as f32, 0.1 * (i % 4) as f32, 4.0))
        .collect();
    let depths: Vec<Vec<f32>> = poses
        .iter()
        .map(|p| {
            let off = Pose::look_at(0.05, 0.02, 4.0).rotation * p.rotation;
            let mut d = vec![0.0; k.pixels()];
            let pose = Pose {
                rotation: off,
                ..*p
            };
            consistency::expected_images(&grid, &k, &pose, &settings, &mut d, &mut []).unwrap();
            d
        })
        .collect();
    let views: Vec<View> = poses
        .iter()
        .zip(&depths)
        .map(|(&pose, d)| View {
            intrinsics: k,
            pose,
            observation: Observation::Depth(d),
        })
        .collect();
    let points = (k.pixels() * settings.depths().len()) as u64;

    let mut g = c.benchmark_group("consistency");
    g.throughput(Throughput::Elements(points));
    g.bench_function("1 view loss, 1 thread", |b| {
        b.iter(|| consistency::loss(&grid, black_box(&views[0]), &settings).unwrap())
    });
    let mut padded_buf = vec![0.0f32; consistency_lanes::padded_len(G).unwrap()];
    let padded = consistency_lanes::PaddedGrid::new(&grid, &mut padded_buf).unwrap();
    g.bench_function("1 view loss, 8 rays at a time, 1 thread", |b| {
        b.iter(|| consistency_lanes::loss(&padded, black_box(&views[0]), &settings).unwrap())
    });
    let mut grad = vec![0.0f32; G * G * G];
    g.bench_function("1 view loss+grad, 1 thread", |b| {
        b.iter(|| {
            consistency::loss_and_gradient(&grid, black_box(&views[0]), &settings, &mut grad)
                .unwrap()
        })
    });
    let mut padded_grad = vec![0.0f32; consistency_lanes::padded_len(G).unwrap()];
    g.bench_function("1 view loss+grad, 8 rays at a time, 1 thread", |b| {
        b.iter(|| {
            consistency_lanes::loss_and_gradient(
                &padded,
                black_box(&views[0]),
                &settings,
                &mut padded_grad,
            )
            .unwrap()
        })
    });
    g.throughput(Throughput::Elements(8 * points));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let mut grads = vec![vec![0.0f32; G * G * G]; 8];
    g.bench_function("8 views loss+grad, 2 threads", |b| {
        b.iter(|| {
            pool.install(|| {
                views
                    .par_iter()
                    .zip(grads.par_iter_mut())
                    .map(|(v, gr)| {
                        consistency::loss_and_gradient(&grid, v, &settings, gr)
                            .unwrap()
                            .0
                    })
                    .sum::<f32>()
            })
        })
    });
    let mut padded_grads = vec![vec![0.0f32; consistency_lanes::padded_len(G).unwrap()]; 8];
    g.bench_function("8 views loss+grad, 8 rays at a time, 2 threads", |b| {
        b.iter(|| {
            pool.install(|| {
                views
                    .par_iter()
                    .zip(padded_grads.par_iter_mut())
                    .map(|(v, gr)| {
                        consistency_lanes::loss_and_gradient(&padded, v, &settings, gr)
                            .unwrap()
                            .0
                    })
                    .sum::<f32>()
            })
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
