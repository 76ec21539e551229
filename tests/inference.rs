//! The f32 blob through `mvc-infer` against the plain f64 reference forward of `mvc-ref`
//! (PyTorch semantics, BatchNorm unfolded), int8 against f32, and the arena's measured peak.

use mvc_infer::arch::NetConfig;
use mvc_infer::model::{Model, ModelConfig, Net, Precision};
use mvc_infer::{arena, pose, shape};
use mvc_ref::nets::{self, RefBatchNorm, RefLayer};
use mvc_train::export::{self, FloatNet, Format};

fn to_ref(net: &FloatNet) -> Vec<RefLayer> {
    let f = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>();
    net.layers
        .iter()
        .map(|l| RefLayer {
            weight: f(&l.weight),
            bias: f(&l.bias),
            bn: l.bn.as_ref().map(|b| RefBatchNorm {
                gamma: f(&b.gamma),
                beta: f(&b.beta),
                mean: f(&b.mean),
                var: f(&b.var),
                eps: f64::from(b.eps),
            }),
        })
        .collect()
}

/// max |a - b| / max |b|.
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn check_f32_against_reference(net: NetConfig, images: usize) {
    let config = ModelConfig::new(net);
    let shape_net = export::random_net(&config, Net::Shape, 7);
    let pose_net = export::random_net(&config, Net::Pose, 7);
    let imgs = export::synthetic_images(net.image_size, images, 11);
    let (blob, _) =
        export::write_model(&config, &shape_net, &pose_net, Format::F32, &imgs, 0.5).unwrap();
    let model = Model::parse(&blob).unwrap();
    let mut arena = vec![0.0f32; model.arena_len()];
    let g = net.grid_size();
    let (rs, rp) = (to_ref(&shape_net), to_ref(&pose_net));
    let scale = config.input_scale.map(f64::from);
    let offset = config.input_offset.map(f64::from);
    for img in &imgs {
        let mut occ = vec![0.0f32; g * g * g];
        shape::predict_f32(&model, img, &mut arena, &mut occ).unwrap();
        let x = nets::input(img, net.image_size, scale, offset);
        let want = nets::shape(&net, &rs, x.clone());
        let got: Vec<f64> = occ.iter().map(|&v| f64::from(v)).collect();
        let e = rel_err(&got, &want);
        eprintln!(
            "{:?}: occupancy relative error {e:.2e}",
            net.encoder_channels
        );
        assert!(e < 1e-4, "occupancy relative error {e}");

        let p = pose::predict_f32(&model, img, &mut arena).unwrap();
        let want = nets::pose(&net, &rp, x);
        let get = |f: fn(&pose::Hypothesis) -> f32| {
            p.hypotheses
                .iter()
                .map(|h| f64::from(f(h)))
                .collect::<Vec<_>>()
        };
        for (name, got, want) in [
            ("azimuth", get(|h| h.azimuth), &want.azimuth),
            ("elevation", get(|h| h.elevation), &want.elevation),
            ("probability", get(|h| h.probability), &want.probability),
        ] {
            let e = rel_err(&got, want);
            assert!(e < 1e-4, "{name}: relative error {e}: {got:?} vs {want:?}");
        }
        let t = p.translation.to_array().map(f64::from);
        assert!(
            rel_err(&t, &want.translation) < 1e-4,
            "{t:?} vs {:?}",
            want.translation
        );
    }
}

#[test]
fn f32_blob_matches_the_f64_reference_small_with_translation() {
    check_f32_against_reference(
        NetConfig {
            predict_translation: true,
            ..NetConfig::SMALL
        },
        3,
    );
}

#[test]
fn f32_blob_matches_the_f64_reference_paper_sizes() {
    check_f32_against_reference(NetConfig::PAPER, 1);
}

/// On a CPU with AVX-512 the f32 kernels run in 512-bit registers; forbidding them selects
/// the 256-bit kernels. Both must give every output bit for bit, at the paper's sizes (every
/// block shape the layer walk forms) and at the small sizes (narrow last panels).
#[test]
fn f32_kernels_give_the_same_bits_with_and_without_avx512() {
    for net in [
        NetConfig::PAPER,
        NetConfig {
            predict_translation: true,
            ..NetConfig::SMALL
        },
    ] {
        let config = ModelConfig::new(net);
        let s = export::random_net(&config, Net::Shape, 5);
        let p = export::random_net(&config, Net::Pose, 5);
        let imgs = export::synthetic_images(net.image_size, 2, 9);
        let (blob, _) = export::write_model(&config, &s, &p, Format::F32, &imgs, 0.5).unwrap();
        let model = Model::parse(&blob).unwrap();
        let mut arena = vec![0.0f32; model.arena_len()];
        let g = net.grid_size();
        let run = |arena: &mut [f32]| {
            let mut bits = Vec::new();
            for img in &imgs {
                let mut occ = vec![0.0f32; g * g * g];
                shape::predict_f32(&model, img, arena, &mut occ).unwrap();
                let p = pose::predict_f32(&model, img, arena).unwrap();
                bits.extend(occ.iter().map(|v| v.to_bits()));
                for h in &p.hypotheses {
                    bits.extend([h.azimuth, h.elevation, h.probability].map(f32::to_bits));
                }
                bits.extend(p.translation.to_array().map(f32::to_bits));
            }
            bits
        };
        let wide = mvc_infer::kernels::allow_avx512(true);
        let a = run(&mut arena);
        mvc_infer::kernels::allow_avx512(false);
        let b = run(&mut arena);
        mvc_infer::kernels::allow_avx512(true);
        eprintln!("512-bit kernels on this CPU: {wide}");
        assert!(a == b, "the 512-bit and 256-bit kernels differ");
    }
}

/// The highest arena element a run wrote, from a sentinel fill.
fn touched<T: PartialEq + Copy>(arena: &[T], sentinel: T) -> usize {
    arena
        .iter()
        .rposition(|&v| v != sentinel)
        .map_or(0, |i| i + 1)
}

#[test]
fn paper_int8_agrees_with_f32_within_the_planned_arena() {
    let config = ModelConfig::new(NetConfig::PAPER);
    let shape_net = export::random_net(&config, Net::Shape, 3);
    let pose_net = export::random_net(&config, Net::Pose, 3);
    let imgs = export::synthetic_images(64, 8, 5);
    let (blob, report) =
        export::write_model(&config, &shape_net, &pose_net, Format::Int8, &imgs, 0.5).unwrap();
    let a = report.agreement.as_ref().unwrap();
    eprintln!(
        "PAPER random init, int8 vs f32 on {} images: mean IoU {:.4}, min IoU {:.4}, max occupancy error {:.4}, median rotation error {:.3} deg, within 5 deg {:.2}, same best hypothesis {:.2}, max probability error {:.4}",
        a.images,
        a.mean_iou,
        a.min_iou,
        a.max_occupancy_error,
        a.median_rotation_error_deg,
        a.fraction_within_5_deg,
        a.same_best_hypothesis,
        a.max_probability_error
    );
    assert!(a.mean_iou > 0.9 && a.fraction_within_5_deg >= 0.75, "{a:?}");

    let model = Model::parse(&blob).unwrap();
    let planned = model.arena_len();
    let bytes = arena::arena_bytes(&config, Precision::Int8, Net::Shape);
    assert!(bytes <= 160 * 1024, "int8 shape arena {bytes} bytes");
    let sentinel = 0x7A5Ai16;
    let mut ar = vec![sentinel; planned];
    let mut occ = vec![0u8; 32 * 32 * 32];
    shape::predict_int8(&model, &imgs[0], &mut ar, &mut occ).unwrap();
    let used = touched(&ar, sentinel);
    eprintln!(
        "int8 shape arena: planned {} B, touched {} B",
        2 * arena::arena_len(&config, Precision::Int8, Net::Shape),
        2 * used
    );
    let mut ar = vec![sentinel; planned];
    pose::predict_int8(&model, &imgs[0], &mut ar).unwrap();
    eprintln!(
        "int8 pose arena: planned {} B, touched {} B",
        2 * arena::arena_len(&config, Precision::Int8, Net::Pose),
        2 * touched(&ar, sentinel)
    );
    let mut short = vec![0i16; arena::arena_len(&config, Precision::Int8, Net::Shape) - 1];
    assert!(matches!(
        shape::predict_int8(&model, &imgs[0], &mut short, &mut occ),
        Err(mvc_infer::Error::BufferSize { .. })
    ));
    // The streamed slices are the grid's, in order, for every image.
    for img in &imgs[..3] {
        shape::predict_int8(&model, img, &mut ar, &mut occ).unwrap();
        let mut streamed = Vec::new();
        let mut next = 0;
        shape::predict_int8_slices(&model, img, &mut ar, &mut |z, bytes| {
            assert_eq!((z, bytes.len()), (next, 32 * 32));
            next += 1;
            streamed.extend_from_slice(bytes);
        })
        .unwrap();
        assert!(streamed == occ, "streamed slices differ from the grid");
    }
    let mut called = false;
    assert!(matches!(
        shape::predict_int8_slices(&model, &imgs[0], &mut short, &mut |_, _| called = true),
        Err(mvc_infer::Error::BufferSize { .. })
    ));
    assert!(!called, "no slice before the arena is checked");
    // f32 peak.
    let (fblob, _) =
        export::write_model(&config, &shape_net, &pose_net, Format::F32, &imgs, 0.5).unwrap();
    let fm = Model::parse(&fblob).unwrap();
    let sentinel = f32::from_bits(0x7FC0_1234);
    let mut ar = vec![sentinel; fm.arena_len()];
    let mut occ = vec![0.0f32; 32 * 32 * 32];
    shape::predict_f32(&fm, &imgs[0], &mut ar, &mut occ).unwrap();
    let used = ar
        .iter()
        .rposition(|v| v.to_bits() != sentinel.to_bits())
        .map_or(0, |i| i + 1);
    eprintln!(
        "f32 shape arena: planned {} B, touched {} B",
        4 * arena::arena_len(&config, Precision::F32, Net::Shape),
        4 * used
    );
    let mut ar = vec![sentinel; fm.arena_len()];
    pose::predict_f32(&fm, &imgs[0], &mut ar).unwrap();
    let used = ar
        .iter()
        .rposition(|v| v.to_bits() != sentinel.to_bits())
        .map_or(0, |i| i + 1);
    eprintln!(
        "f32 pose arena: planned {} B, touched {} B",
        4 * arena::arena_len(&config, Precision::F32, Net::Pose),
        4 * used
    );
    assert!(matches!(
        shape::predict_int8(&fm, &imgs[0], &mut vec![0i16; planned], &mut [0u8; 32768]),
        Err(mvc_infer::Error::WrongPrecision)
    ));
    assert!(matches!(
        shape::predict_int8_slices(&fm, &imgs[0], &mut vec![0i16; planned], &mut |_, _| ()),
        Err(mvc_infer::Error::WrongPrecision)
    ));
}
