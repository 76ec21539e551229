//! Shape and pose inference at the paper's sizes, f32 and int8, one thread, on randomly
//! initialised networks (the cost does not depend on the weights' values). Targets on this
//! machine (issue 5): shape f32 <= 3.0 ms, shape int8 <= 2.5 ms, pose f32 <= 0.15 ms. The
//! f32 benches use the 512-bit kernels where the CPU has AVX-512; the two "256-bit kernels"
//! benches run the same networks without them.

use criterion::{Criterion, criterion_group, criterion_main};
use mvc_infer::arch::NetConfig;
use mvc_infer::model::{Model, ModelConfig, Net};
use mvc_infer::{pose, shape};
use mvc_train::export::{self, Format};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let config = ModelConfig::new(NetConfig::PAPER);
    let s = export::random_net(&config, Net::Shape, 1);
    let p = export::random_net(&config, Net::Pose, 1);
    let images = export::synthetic_images(64, 4, 2);
    let (f32_blob, _) =
        export::write_model(&config, &s, &p, Format::F32, &images, 0.5).expect("f32 export");
    let (int8_blob, _) =
        export::write_model(&config, &s, &p, Format::Int8, &images, 0.5).expect("int8 export");
    let mf = Model::parse(&f32_blob).expect("f32 blob");
    let mq = Model::parse(&int8_blob).expect("int8 blob");
    let img = &images[0];
    let mut af = vec![0.0f32; mf.arena_len()];
    let mut aq = vec![0i16; mq.arena_len()];
    let mut occ_f = vec![0.0f32; 32 * 32 * 32];
    let mut occ_q = vec![0u8; 32 * 32 * 32];
    c.bench_function("shape f32", |b| {
        b.iter(|| shape::predict_f32(&mf, black_box(img), &mut af, &mut occ_f).expect("shape"))
    });
    c.bench_function("shape int8", |b| {
        b.iter(|| shape::predict_int8(&mq, black_box(img), &mut aq, &mut occ_q).expect("shape"))
    });
    c.bench_function("pose f32", |b| {
        b.iter(|| pose::predict_f32(&mf, black_box(img), &mut af).expect("pose"))
    });
    c.bench_function("pose int8", |b| {
        b.iter(|| pose::predict_int8(&mq, black_box(img), &mut aq).expect("pose"))
    });
    // Where the CPU has AVX-512 the f32 kernels run in 512-bit registers; the same networks
    // with the 256-bit kernels (the same bits), for comparison.
    assert!(
        !mvc_infer::kernels::allow_avx512(false),
        "the 512-bit kernels still run"
    );
    c.bench_function("shape f32, 256-bit kernels", |b| {
        b.iter(|| shape::predict_f32(&mf, black_box(img), &mut af, &mut occ_f).expect("shape"))
    });
    c.bench_function("pose f32, 256-bit kernels", |b| {
        b.iter(|| pose::predict_f32(&mf, black_box(img), &mut af).expect("pose"))
    });
    mvc_infer::kernels::allow_avx512(true);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
