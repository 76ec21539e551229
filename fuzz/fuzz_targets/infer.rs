//! Inference on valid blobs (the tiny int8 and f32 seeds) with arbitrary images,
//! observations and poses: shape and pose (both precisions), the f32 and fixed-point
//! consistency scores, and pose refinement must return results or typed errors, never panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mvc_infer::consistency::{Observation, View};
use mvc_infer::consistency_fixed::{self, FixedObservation, FixedView};
use mvc_infer::geometry::{Pose, Quat, Vec3};
use mvc_infer::grid::Grid;
use mvc_infer::model::Model;
use mvc_infer::refine::{self, RefineSettings};
use mvc_infer::{pose, shape};

static INT8: &[u8] = include_bytes!("../seeds/tiny-int8.mvc");
static F32: &[u8] = include_bytes!("../seeds/tiny-f32.mvc");

/// Takes `n` bytes from the input, padding with zeros.
fn take<'a>(data: &mut &'a [u8], n: usize, buf: &'a mut Vec<u8>) -> &'a [u8] {
    let (head, rest) = data.split_at(n.min(data.len()));
    *data = rest;
    buf.clear();
    buf.extend_from_slice(head);
    buf.resize(n, 0);
    buf
}

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

fuzz_target!(|data: &[u8]| {
    let mut data = data;
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    data = rest;
    let (Ok(mq), Ok(mf)) = (Model::parse(INT8), Model::parse(F32)) else {
        return;
    };
    let size = mq.config().net.image_size;
    let mut b1 = Vec::new();
    let image = take(&mut data, size * size * 3, &mut b1).to_vec();
    // Sometimes a wrongly sized image, arena or output.
    let cut = usize::from(mode >> 6);
    let image = &image[..image.len() - cut];
    let g = 32;
    // One path per input (bits 4-5), to keep each run short.
    let mut aq = vec![0i16; mq.arena_len().saturating_sub(usize::from(mode & 1))];
    let mut occ_q = vec![0u8; g * g * g];
    let mut af = vec![0.0f32; mf.arena_len()];
    let mut occ = vec![0.0f32; g * g * g];
    match (mode >> 4) & 3 {
        0 => {
            let _ = shape::predict_int8(&mq, image, &mut aq, &mut occ_q);
            shape::occupancy_to_f32(&occ_q, &mut occ);
        }
        1 => {
            let _ = pose::predict_int8(&mq, image, &mut aq).map(|p| p.to_prediction(mq.config()));
            let _ = shape::predict_int8(&mf, image, &mut aq, &mut occ_q);
        }
        2 => {
            let _ = shape::predict_f32(&mf, image, &mut af, &mut occ);
        }
        _ => {
            let _ = pose::predict_f32(&mf, image, &mut af);
        }
    }

    let mut b2 = Vec::new();
    let pose_bytes = f32s(take(&mut data, 28, &mut b2));
    let (q, t) = (&pose_bytes[..4], &pose_bytes[4..7]);
    let Ok(rotation) = Quat::new(q[0], q[1], q[2], q[3]) else {
        return;
    };
    let pose = Pose {
        rotation,
        translation: Vec3::new(t[0], t[1], t[2]),
    };
    let k = mf.config().intrinsics;
    let mut b3 = Vec::new();
    let obs_bytes = take(&mut data, k.pixels() * 2, &mut b3).to_vec();
    let depth_q: Vec<u16> = obs_bytes
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    let mask_q: Vec<u8> = obs_bytes[..k.pixels()].to_vec();
    let depth: Vec<f32> = depth_q.iter().map(|&d| f32::from(d) / 1000.0).collect();
    let mask: Vec<f32> = mask_q.iter().map(|&m| f32::from(m) / 255.0).collect();
    let Ok(settings) = mf.config().ray_settings() else {
        return;
    };
    let Ok(grid) = Grid::new(&occ, g) else { return };
    let observation = if mode & 2 == 0 {
        Observation::Depth(&depth)
    } else {
        Observation::Mask(&mask)
    };
    let view = View {
        intrinsics: k,
        pose,
        observation,
    };
    let _ = mvc_infer::consistency::loss(&grid, &view, &settings);
    let obs = if mode & 2 == 0 {
        FixedObservation::Depth(&depth_q)
    } else {
        FixedObservation::Mask(&mask_q)
    };
    if let Ok(fv) = FixedView::new(&k, &pose, &settings) {
        let _ = consistency_fixed::loss(&occ_q, g, &fv, obs);
    }
    let _ = consistency_fixed::score(mf.config(), &occ_q, &pose, obs);
    let opts = RefineSettings {
        steps: usize::from(mode >> 2 & 1),
        ..RefineSettings::default()
    };
    let _ = refine::refine(&grid, &view, &settings, &opts);
    let _ = refine::refine_model(mf.config(), &occ_q, pose, obs, &opts);
});
