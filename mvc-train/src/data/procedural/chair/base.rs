//! Chair bases: four legs (square or round, straight, splayed or tapered, optional
//! stretchers), an office pedestal with a star foot and casters, a solid block (armchairs and
//! sofas), or a cantilever tube frame.

use mvc_infer::geometry::Vec3;

use super::Seat;
use crate::data::mesh::Mesh;
use crate::data::primitives::{Cap, aabb, cylinder, loft, orient_ring};
use crate::data::rng::{Rng, chance, uniform};

/// Adds a base of `style` (0 legs, 1 pedestal, 2 block, 3 cantilever) of `part` under `seat`.
pub(super) fn add(m: &mut Mesh, rng: &mut Rng, part: u16, style: usize, seat: &Seat) {
    let Seat { w, d, t, h } = *seat;
    let legs = part;
    // Base.
    match style {
        0 => {
            let lt = uniform(rng, 0.018, 0.045);
            let round = chance(rng, 0.5);
            let splay = if chance(rng, 0.4) {
                uniform(rng, 0.0, 0.08)
            } else {
                0.0
            };
            let taper = if chance(rng, 0.4) {
                uniform(rng, 0.5, 0.9)
            } else {
                1.0
            };
            let inset = uniform(rng, 0.0, 0.04);
            let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
            let top_y = h - t;
            for &(sx, sz) in &corners {
                let top = Vec3::new(sx * (w - inset - lt), top_y, sz * (d - inset - lt));
                let foot = Vec3::new(
                    sx * (w - inset - lt + splay),
                    0.0,
                    sz * (d - inset - lt + splay),
                );
                if round {
                    cylinder(m, legs, foot, top, lt * taper, lt, 12);
                } else {
                    let square = |c: Vec3, r: f32| {
                        let ring = vec![
                            c + Vec3::new(-r, 0.0, -r),
                            c + Vec3::new(r, 0.0, -r),
                            c + Vec3::new(r, 0.0, r),
                            c + Vec3::new(-r, 0.0, r),
                        ];
                        orient_ring(ring, Vec3::new(0.0, 1.0, 0.0))
                    };
                    let rings = [square(foot, lt * taper), square(top, lt)];
                    loft(m, legs, &rings, Cap::Flat, Cap::Flat);
                }
            }
            if chance(rng, 0.4) {
                let y = uniform(rng, 0.08, 0.2);
                let r = lt * 0.5;
                let x = w - inset - lt + splay * (1.0 - y / top_y);
                let z = d - inset - lt + splay * (1.0 - y / top_y);
                for s in [-1.0, 1.0] {
                    cylinder(
                        m,
                        legs,
                        Vec3::new(s * x, y, -z),
                        Vec3::new(s * x, y, z),
                        r,
                        r,
                        8,
                    );
                }
                if chance(rng, 0.5) {
                    cylinder(
                        m,
                        legs,
                        Vec3::new(-x, y, 0.0),
                        Vec3::new(x, y, 0.0),
                        r,
                        r,
                        8,
                    );
                }
            }
        }
        1 => {
            // Office pedestal: column, star foot, casters.
            let cr = uniform(rng, 0.025, 0.045);
            let foot_y = uniform(rng, 0.04, 0.07);
            cylinder(
                m,
                legs,
                Vec3::new(0.0, foot_y, 0.0),
                Vec3::new(0.0, h - t, 0.0),
                cr,
                cr,
                16,
            );
            let arms_n = if chance(rng, 0.8) { 5 } else { 4 };
            let reach = uniform(rng, 0.22, 0.32).max(w.max(d) * 0.9);
            let phase = uniform(rng, 0.0, 1.0);
            for k in 0..arms_n {
                let a = std::f32::consts::TAU * (k as f32 + phase) / arms_n as f32;
                let tip = Vec3::new(reach * a.sin(), foot_y * 0.6, reach * a.cos());
                cylinder(
                    m,
                    legs,
                    Vec3::new(0.0, foot_y, 0.0),
                    tip,
                    cr * 0.7,
                    cr * 0.45,
                    8,
                );
                cylinder(
                    m,
                    legs,
                    tip - Vec3::new(0.0, foot_y * 0.6, 0.0),
                    tip,
                    cr * 0.6,
                    cr * 0.6,
                    8,
                );
            }
        }
        2 => {
            // A solid block under the seat (armchair, sofa), slightly inset.
            let inset = uniform(rng, 0.0, 0.05);
            let lift = if chance(rng, 0.5) {
                uniform(rng, 0.02, 0.08)
            } else {
                0.0
            };
            aabb(
                m,
                legs,
                Vec3::new(-w + inset, lift, -d + inset),
                Vec3::new(w - inset, h - t + 0.001, d - inset),
            );
            if lift > 0.0 {
                let f = 0.03;
                for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let c = Vec3::new(sx * (w - inset - f), 0.0, sz * (d - inset - f));
                    aabb(
                        m,
                        legs,
                        c - Vec3::new(f, 0.0, f),
                        c + Vec3::new(f, lift + 0.01, f),
                    );
                }
            }
        }
        _ => {
            // Cantilever: tubes along the floor and up the front, on both sides.
            let r = uniform(rng, 0.012, 0.022);
            for s in [-1.0, 1.0] {
                let x = s * (w - r);
                let pts = [
                    Vec3::new(x, r, -d),
                    Vec3::new(x, r, d * 0.9),
                    Vec3::new(x, h - t, d * 0.7),
                    Vec3::new(x, h - t, -d * 0.8),
                ];
                for k in 0..3 {
                    cylinder(m, legs, pts[k], pts[k + 1], r, r, 8);
                }
            }
        }
    }
}
