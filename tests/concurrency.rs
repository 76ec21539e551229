//! One parsed `mvc-infer` [`Model`] shared by several threads, with one shared set of inputs:
//! every thread's outputs (both networks in f32 and int8, the consistency loss and its
//! gradients, pose refinement) are bit-identical to one thread's. The model and its inputs are
//! only read; each thread brings its own arena and output buffers.

use mvc_infer::arch::NetConfig;
use mvc_infer::consistency::{self, Observation, View};
use mvc_infer::grid::Grid;
use mvc_infer::model::{Model, ModelConfig, Net};
use mvc_infer::refine::{self, RefineSettings};
use mvc_infer::{pose, shape};
use mvc_train::export::{self, Format};

const THREADS: usize = 4;
const ROUNDS: usize = 3;

/// Everything one pass over the images computes, as bits.
fn outputs(model: &Model<'_>, images: &[Vec<u8>], depth: &[f32]) -> Vec<u32> {
    let config = *model.config();
    let g = config.net.grid_size();
    let mut arena_f32 = vec![0.0f32; model.arena_len()];
    let mut arena_i16 = vec![0i16; model.arena_len()];
    let mut bits = Vec::new();
    for img in images {
        let mut occ = vec![0.0f32; g * g * g];
        let p = match model.precision() {
            mvc_infer::model::Precision::F32 => {
                shape::predict_f32(model, img, &mut arena_f32, &mut occ).unwrap();
                pose::predict_f32(model, img, &mut arena_f32).unwrap()
            }
            mvc_infer::model::Precision::Int8 => {
                let mut bytes = vec![0u8; g * g * g];
                shape::predict_int8(model, img, &mut arena_i16, &mut bytes).unwrap();
                bits.extend(bytes.iter().map(|&b| u32::from(b)));
                shape::occupancy_to_f32(&bytes, &mut occ);
                pose::predict_int8(model, img, &mut arena_i16)
                    .unwrap()
                    .to_prediction(&config)
            }
        };
        bits.extend(occ.iter().map(|v| v.to_bits()));
        for h in &p.hypotheses {
            bits.extend([h.azimuth, h.elevation, h.probability].map(f32::to_bits));
        }
        bits.extend(p.translation.to_array().map(f32::to_bits));

        // The consistency loss of the predicted shape seen from the predicted pose.
        let grid = Grid::new(&occ, g).unwrap();
        let view = View {
            intrinsics: config.intrinsics,
            pose: p.pose(),
            observation: Observation::Depth(depth),
        };
        let settings = config.ray_settings().unwrap();
        let mut grad = vec![0.0f32; occ.len()];
        let (loss, d_pose) =
            consistency::loss_and_gradient(&grid, &view, &settings, &mut grad).unwrap();
        bits.push(loss.to_bits());
        bits.extend(grad.iter().map(|v| v.to_bits()));
        bits.extend(d_pose.rotation.0.iter().flatten().map(|v| v.to_bits()));
        bits.extend(d_pose.translation.to_array().map(f32::to_bits));

        let opts = RefineSettings {
            steps: 3,
            ..RefineSettings::default()
        };
        let r = refine::refine_model(&config, &occ, p.pose(), Observation::Depth(depth), &opts)
            .unwrap();
        bits.extend(r.pose.rotation.to_array().map(f32::to_bits));
        bits.extend(r.pose.translation.to_array().map(f32::to_bits));
        bits.extend([r.initial_loss.to_bits(), r.loss.to_bits()]);
    }
    bits
}

#[test]
fn threads_sharing_one_model_match_one_thread_bit_for_bit() {
    let net = NetConfig {
        predict_translation: true,
        ..NetConfig::SMALL
    };
    let config = ModelConfig::new(net);
    let s = export::random_net(&config, Net::Shape, 21);
    let p = export::random_net(&config, Net::Pose, 21);
    let images = export::synthetic_images(net.image_size, 3, 13);
    let k = config.intrinsics;
    // A depth image: a disc of depth 4 on the background.
    let depth: Vec<f32> = (0..k.pixels())
        .map(|i| {
            let (u, v) = ((i % k.width) as f32, (i / k.width) as f32);
            let r = (u - k.u0).hypot(v - k.v0);
            if r < k.width as f32 * 0.25 {
                4.0
            } else {
                consistency::DEFAULT_BACKGROUND_DEPTH
            }
        })
        .collect();
    for format in [Format::F32, Format::Int8] {
        let (blob, _) = export::write_model(&config, &s, &p, format, &images, 0.5).unwrap();
        let model = Model::parse(&blob).unwrap();
        let alone = outputs(&model, &images, &depth);
        assert!(!alone.is_empty());
        let shared: Vec<Vec<Vec<u32>>> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..THREADS)
                .map(|_| {
                    scope.spawn(|| {
                        (0..ROUNDS)
                            .map(|_| outputs(&model, &images, &depth))
                            .collect()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        for (t, rounds) in shared.iter().enumerate() {
            for (r, bits) in rounds.iter().enumerate() {
                assert!(
                    *bits == alone,
                    "{format:?}: thread {t}, round {r} differs from the single thread"
                );
            }
        }
    }
}
