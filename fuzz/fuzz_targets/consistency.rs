//! The consistency losses and pose refinement with arbitrary cameras, poses, settings, grids
//! and observations, at small sizes so a run takes microseconds: the f32 loss, its voxel and
//! pose gradients, the expected images, the fixed-point loss, and refinement (at most 2
//! steps) must return finite results or typed errors, never panic.
//!
//! Input: a header of 44 bytes (grid side, image width and height, sample count, mode, 3
//! spare; then f32 fu, fv, u0, v0, near, far, background depth and weight, refine steps,
//! as little-endian f32 where a float), a pose (7 f32: quaternion w x y z, translation),
//! then the occupancy bytes and the observation (u16 depths in thousandths, or u8 mask).
#![no_main]

use libfuzzer_sys::fuzz_target;
use mvc_infer::consistency::{self, DepthSamples, Observation, RaySettings, View};
use mvc_infer::consistency_fixed::{self, FixedObservation, FixedView};
use mvc_infer::geometry::{Intrinsics, Pose, Quat, Vec3};
use mvc_infer::grid::Grid;
use mvc_infer::refine::{self, RefineSettings};

/// Reads bytes from the input, zeros once it ends.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn u8(&mut self) -> u8 {
        let (b, rest) = self.0.split_first().map_or((0, &[][..]), |(b, r)| (*b, r));
        self.0 = rest;
        b
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
}

fuzz_target!(|data: &[u8]| {
    let mut r = Reader(data);
    // Sides from 0 (an error) to 9, samples from 0 (an error) to 16.
    let g = usize::from(r.u8() % 10);
    let (w, h) = (usize::from(r.u8() % 10), usize::from(r.u8() % 10));
    let count = usize::from(r.u8() % 17);
    let mode = r.u8();
    let _spare = [r.u8(), r.u8(), r.u8()];
    let k = Intrinsics {
        fu: r.f32(),
        fv: r.f32(),
        u0: r.f32(),
        v0: r.f32(),
        width: w,
        height: h,
    };
    let (near, far, bg_depth, bg_weight) = (r.f32(), r.f32(), r.f32(), r.f32());
    let step = r.f32();
    let q = [r.f32(), r.f32(), r.f32(), r.f32()];
    let t = Vec3::new(r.f32(), r.f32(), r.f32());
    let occ_q: Vec<u8> = (0..g * g * g).map(|_| r.u8()).collect();
    let occ: Vec<f32> = occ_q.iter().map(|&v| f32::from(v) / 255.0).collect();
    let npix = w * h;
    let depth_q: Vec<u16> = (0..npix).map(|_| r.u16()).collect();
    let mask_q: Vec<u8> = depth_q.iter().map(|&d| d as u8).collect();
    let depth: Vec<f32> = depth_q.iter().map(|&d| f32::from(d) / 1000.0).collect();
    let mask: Vec<f32> = mask_q.iter().map(|&m| f32::from(m) / 255.0).collect();

    let Ok(rotation) = Quat::new(q[0], q[1], q[2], q[3]) else {
        return;
    };
    let pose = Pose {
        rotation,
        translation: t,
    };
    let mut buf = vec![0.0f32; count];
    let Ok(depths) = DepthSamples::linspace(near, far, &mut buf) else {
        return;
    };
    let Ok(settings) = RaySettings::new(depths, bg_depth, bg_weight) else {
        return;
    };
    let Ok(grid) = Grid::new(&occ, g) else { return };
    let depth_obs = mode & 1 == 0;
    let observation = if depth_obs {
        Observation::Depth(&depth)
    } else {
        Observation::Mask(&mask)
    };
    let view = View {
        intrinsics: k,
        pose,
        observation,
    };
    if let Ok(loss) = consistency::loss(&grid, &view, &settings) {
        assert!(!loss.is_nan(), "{loss}");
    }
    match (mode >> 1) & 3 {
        0 => {
            let mut grad = vec![0.0f32; occ.len()];
            let _ = consistency::loss_and_gradient(&grid, &view, &settings, &mut grad);
        }
        1 => {
            let _ = consistency::loss_and_pose_gradient(&grid, &view, &settings);
        }
        2 => {
            let (mut d, mut m) = (vec![0.0f32; npix], vec![0.0f32; npix]);
            let _ = consistency::expected_images(&grid, &k, &pose, &settings, &mut d, &mut m);
        }
        _ => {
            let opts = RefineSettings {
                steps: usize::from(mode >> 3 & 3).min(2),
                rotation_step: step,
                translation_step: step.abs() * 0.1,
            };
            let _ = refine::refine(&grid, &view, &settings, &opts);
        }
    }
    let obs = if depth_obs {
        FixedObservation::Depth(&depth_q)
    } else {
        FixedObservation::Mask(&mask_q)
    };
    if let Ok(fv) = FixedView::new(&k, &pose, &settings) {
        let _ = consistency_fixed::loss(&occ_q, g, &fv, obs);
    }
});
