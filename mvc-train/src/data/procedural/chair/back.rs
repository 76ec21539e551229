//! Chair backs: a solid panel (square or rounded top), posts with vertical slats or horizontal
//! rails, or a shell curved around the seat; built upright at the seat's rear edge, then
//! reclined about its bottom edge.

use mvc_infer::geometry::Vec3;

use super::{Seat, rot_x};
use crate::data::mesh::Mesh;
use crate::data::primitives::{Cap, aabb, loft, orient_ring, superellipse_ring};
use crate::data::rng::{Rng, chance, index, uniform};

/// Adds a back of `part` behind `seat`.
pub(super) fn add(m: &mut Mesh, rng: &mut Rng, part: u16, seat: &Seat, upholstered: bool) {
    let Seat { w, d, h, .. } = *seat;
    // Back: built upright at the rear edge, then reclined about its bottom edge.
    let bh = uniform(rng, 0.28, 0.7);
    let bt = uniform(rng, 0.02, if upholstered { 0.1 } else { 0.045 });
    let bw = w * uniform(rng, 0.75, 1.0);
    let recline = rot_x(-uniform(rng, 0.0, 0.35));
    let pivot = Vec3::new(0.0, h, -d + bt * 0.5);
    let v_start = m.positions.len();
    let bp = part;
    let style = index(rng, 4);
    let post = uniform(rng, 0.018, 0.035);
    match style {
        0 => {
            // Solid panel, square or with a rounded top.
            let sq = if chance(rng, 0.5) {
                12.0
            } else {
                uniform(rng, 2.0, 4.0)
            };
            let centre = Vec3::new(0.0, bh * 0.5, 0.0);
            let ring = |z: f32| {
                superellipse_ring(
                    centre + Vec3::new(0.0, 0.0, z),
                    Vec3::new(1.0, 0.0, 0.0),
                    Vec3::new(0.0, 1.0, 0.0),
                    (bw, bh * 0.5),
                    sq,
                    40,
                )
            };
            loft(
                m,
                bp,
                &[ring(-bt * 0.5), ring(bt * 0.5)],
                Cap::Flat,
                Cap::Flat,
            );
        }
        1 | 2 => {
            // Two posts and a top rail, with vertical slats (1) or horizontal rails (2).
            for sx in [-1.0, 1.0] {
                let x = sx * (bw - post);
                aabb(
                    m,
                    bp,
                    Vec3::new(x - post, 0.0, -post),
                    Vec3::new(x + post, bh, post),
                );
            }
            let rail = uniform(rng, 0.03, 0.09);
            aabb(
                m,
                bp,
                Vec3::new(-bw, bh - rail, -bt * 0.5),
                Vec3::new(bw, bh, bt * 0.5),
            );
            let n = 2 + index(rng, 4);
            if style == 1 {
                let sw = (bw - 2.0 * post) / (n as f32 * 2.0) * uniform(rng, 0.3, 0.8);
                for k in 0..n {
                    let x =
                        -bw + 2.0 * post + (2.0 * bw - 4.0 * post) * (k as f32 + 0.5) / n as f32;
                    aabb(
                        m,
                        bp,
                        Vec3::new(x - sw, 0.0, -bt * 0.3),
                        Vec3::new(x + sw, bh, bt * 0.3),
                    );
                }
            } else {
                let rh = uniform(rng, 0.015, 0.04);
                for k in 0..n {
                    let y = bh * (k as f32 + 0.6) / (n as f32 + 0.6);
                    aabb(
                        m,
                        bp,
                        Vec3::new(-bw, y - rh, -bt * 0.3),
                        Vec3::new(bw, y + rh, bt * 0.3),
                    );
                }
            }
        }
        _ => {
            // A shell curved around the seat: a loft of arcs up the back.
            let curve = uniform(rng, 0.15, 0.5) * d;
            let segs = 12;
            let rings: Vec<Vec<Vec3>> = [0.0, 0.5, 1.0]
                .iter()
                .map(|&f| {
                    let y = bh * f;
                    let wide = bw * (1.0 - 0.15 * f);
                    let mut ring = Vec::new();
                    for k in 0..=segs {
                        let s = -1.0 + 2.0 * k as f32 / segs as f32;
                        ring.push(Vec3::new(wide * s, y, curve * s * s - bt * 0.5));
                    }
                    for k in (0..=segs).rev() {
                        let s = -1.0 + 2.0 * k as f32 / segs as f32;
                        ring.push(Vec3::new(wide * s, y, curve * s * s + bt * 0.5));
                    }
                    ring
                })
                .collect();
            let rings: Vec<Vec<Vec3>> = rings
                .into_iter()
                .map(|r| orient_ring(r, Vec3::new(0.0, 1.0, 0.0)))
                .collect();
            loft(m, bp, &rings, Cap::Flat, Cap::Flat);
        }
    }
    for p in &mut m.positions[v_start..] {
        *p = recline.mul_vec(*p) + pivot;
    }
}
