//! A shaded render of an occupancy grid, for `mvc infer` and evaluation figures: each pixel's
//! ray (the camera and pose conventions of `mvc_infer::geometry`) is marched through the cube
//! in steps of a tenth of a cell until the trilinear occupancy reaches a threshold; the hit is
//! shaded by a Lambert term with the light at the camera, using the occupancy gradient as the
//! surface normal. Rays that hit nothing are white.

use mvc_infer::geometry::{Intrinsics, Pose};
use mvc_infer::grid::Grid;

use crate::io::Image8;

/// Renders the surface `occupancy = threshold` of `grid` seen by a camera at `pose`.
pub fn render(grid: &Grid<'_>, intrinsics: &Intrinsics, pose: &Pose, threshold: f32) -> Image8 {
    let (w, h) = (intrinsics.width, intrinsics.height);
    let r = pose.rotation.to_matrix();
    let origin = pose.camera_centre();
    let g = grid.size().max(2) as f32;
    let step = 0.2 / (g - 1.0);
    let mut data = vec![255u8; w * h * 3];
    // The cube [-1, 1]^3 (plus a cell of zero padding) lies within this distance of the
    // origin; march only the part of each ray near it.
    let radius = 3f32.sqrt() * (1.0 + 2.0 / (g - 1.0));
    let dist = origin.norm();
    let (near, far) = ((dist - radius).max(0.0), dist + radius);
    for v in 0..h {
        for u in 0..w {
            let ray = intrinsics.ray(u, v);
            let dir = r.mul_vec(ray) * (1.0 / ray.norm());
            let mut t = near;
            while t < far {
                let p = origin + dir * t;
                let s = grid.sample(p);
                if s.value >= threshold {
                    let n = s.gradient * -1.0;
                    let len = n.norm();
                    let lambert = if len > 0.0 {
                        (n.dot(dir * -1.0) / len).max(0.0)
                    } else {
                        1.0
                    };
                    let shade = 0.25 + 0.75 * lambert;
                    let base = [0.45f32, 0.6, 0.85];
                    for (c, b) in base.iter().enumerate() {
                        data[(v * w + u) * 3 + c] =
                            (255.0 * b * shade).round().clamp(0.0, 255.0) as u8;
                    }
                    break;
                }
                t += step;
            }
        }
    }
    Image8 {
        width: w,
        height: h,
        channels: 3,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ball_renders_as_a_shaded_disc() {
        let g = 16;
        let mut occ = vec![0.0f32; g * g * g];
        for (n, o) in occ.iter_mut().enumerate() {
            let c = |i: usize| -1.0 + 2.0 * i as f32 / (g - 1) as f32;
            let (x, y, z) = (c(n % g), c((n / g) % g), c(n / (g * g)));
            *o = if x * x + y * y + z * z < 0.36 {
                1.0
            } else {
                0.0
            };
        }
        let grid = Grid::new(&occ, g).unwrap();
        let k = Intrinsics::DEFAULT;
        let img = render(&grid, &k, &Pose::look_at(0.3, 0.2, 4.0), 0.5);
        let px = |u: usize, v: usize| &img.data[(v * 32 + u) * 3..(v * 32 + u) * 3 + 3];
        assert_ne!(px(16, 16), &[255, 255, 255]);
        assert_eq!(px(0, 0), &[255, 255, 255]);
        // The centre faces the camera: brighter than the rim.
        assert!(
            px(16, 16)[2] > px(16, 11)[2],
            "{:?} {:?}",
            px(16, 16),
            px(16, 11)
        );
    }
}
