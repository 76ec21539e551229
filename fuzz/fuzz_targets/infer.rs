//! The networks on valid blobs (the tiny int8 and f32 seeds, parsed once) with arbitrary
//! images: shape and pose prediction at both precisions must return results or typed errors,
//! never panic, and the int8 shape network's streamed slices must be its grid's bytes. One path per input, chosen by its first byte (bits 4-5), so each run is one
//! forward pass; bit 0 gives a wrongly sized arena and bits 6-7 a wrongly sized image. The
//! consistency losses and refinement are fuzzed by the `consistency` target.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use mvc_infer::model::Model;
use mvc_infer::{pose, shape};

static INT8: &[u8] = include_bytes!("../seeds/tiny-int8.mvc");
static F32: &[u8] = include_bytes!("../seeds/tiny-f32.mvc");

/// The two models, parsed on the first run.
fn models() -> &'static (Model<'static>, Model<'static>) {
    static MODELS: OnceLock<(Model<'static>, Model<'static>)> = OnceLock::new();
    MODELS.get_or_init(|| {
        (
            Model::parse(INT8).expect("tiny int8 seed"),
            Model::parse(F32).expect("tiny f32 seed"),
        )
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let (mq, mf) = models();
    let size = mq.config().net.image_size;
    let mut image = rest.to_vec();
    image.resize(size * size * 3, 0);
    // Sometimes a wrongly sized image or arena.
    let image = &image[..image.len() - usize::from(mode >> 6)];
    let short = usize::from(mode & 1);
    let g = mq.config().net.grid_size();
    let mut occ_q = vec![0u8; g * g * g];
    match (mode >> 4) & 3 {
        0 => {
            let mut arena = vec![0i16; mq.arena_len().saturating_sub(short)];
            let grid = shape::predict_int8(mq, image, &mut arena, &mut occ_q);
            // The streamed slices: the grid's bytes in order, or the same error.
            let mut streamed = Vec::with_capacity(occ_q.len());
            let slices = shape::predict_int8_slices(mq, image, &mut arena, &mut |z, bytes| {
                assert_eq!(z * g * g, streamed.len());
                streamed.extend_from_slice(bytes);
            });
            assert_eq!(grid, slices);
            if grid.is_ok() {
                assert!(streamed == occ_q);
                let mut occ = vec![0.0f32; occ_q.len()];
                shape::occupancy_to_f32(&occ_q, &mut occ);
                assert!(occ.iter().all(|v| (0.0..=1.0).contains(v)));
            }
        }
        1 => {
            let mut arena = vec![0i16; mq.arena_len().saturating_sub(short)];
            if let Ok(p) = pose::predict_int8(mq, image, &mut arena) {
                let _ = p.to_prediction(mq.config()).pose();
            }
            // An f32 model through the int8 path: a typed error.
            let _ = shape::predict_int8(mf, image, &mut arena, &mut occ_q);
        }
        2 => {
            let mut arena = vec![0.0f32; mf.arena_len().saturating_sub(short)];
            let mut occ = vec![0.0f32; mf.config().net.grid_size().pow(3)];
            if shape::predict_f32(mf, image, &mut arena, &mut occ).is_ok() {
                assert!(occ.iter().all(|v| (0.0..=1.0).contains(v)));
            }
        }
        _ => {
            let mut arena = vec![0.0f32; mf.arena_len().saturating_sub(short)];
            if let Ok(p) = pose::predict_f32(mf, image, &mut arena) {
                let _ = p.pose();
            }
        }
    }
});
