//! Procedural chairs: a seat (box, rounded or round), a back (solid panel, slats, rails or a
//! rounded shell, upright or reclined), one of four bases (four legs with optional splay,
//! taper and stretchers; an office pedestal with a star foot; a solid block; a cantilever
//! frame) and optional arms. The front (the free edge of the seat) faces +z.

mod back;
mod base;

use mvc_infer::geometry::{Mat3, Vec3};

use super::{jittered, pick_colour};
use crate::data::mesh::Mesh;
use crate::data::primitives::{Cap, aabb, cylinder, loft, superellipse_ring};
use crate::data::rng::{Rng, chance, index, uniform};

const WOOD: [[f32; 3]; 4] = [
    [0.55, 0.36, 0.2],
    [0.72, 0.53, 0.33],
    [0.35, 0.22, 0.12],
    [0.85, 0.72, 0.52],
];
const FABRIC: [[f32; 3]; 7] = [
    [0.7, 0.15, 0.12],
    [0.15, 0.3, 0.6],
    [0.2, 0.5, 0.3],
    [0.85, 0.82, 0.75],
    [0.25, 0.25, 0.28],
    [0.9, 0.6, 0.15],
    [0.5, 0.35, 0.55],
];
const METAL: [[f32; 3]; 3] = [[0.75, 0.75, 0.78], [0.15, 0.15, 0.16], [0.45, 0.45, 0.48]];

/// The rotation about x by `a` radians.
pub(super) fn rot_x(a: f32) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
}

/// The seat's half-width `w` (x), half-depth `d` (z), thickness `t` and top height `h`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Seat {
    w: f32,
    d: f32,
    t: f32,
    h: f32,
}

/// A chair in its own units (seat about 0.5 wide), not yet normalised.
pub fn build(rng: &mut Rng) -> Mesh {
    let mut m = Mesh::new();
    let soft = pick_colour(rng, &FABRIC, 0.08);
    let wood = pick_colour(rng, &WOOD, 0.06);
    let metal = pick_colour(rng, &METAL, 0.04);
    let upholstered = chance(rng, 0.5);
    let seat_colour = if upholstered { soft } else { wood };
    let back_colour = if chance(rng, 0.8) {
        seat_colour
    } else {
        jittered(rng, seat_colour, 0.2)
    };
    let base_style = [0, 0, 0, 0, 1, 1, 2, 3][index(rng, 8)];
    let leg_colour = match base_style {
        1 | 3 => metal,
        2 => seat_colour,
        _ if chance(rng, 0.3) => metal,
        _ => wood,
    };
    let seat = m.add_part(seat_colour);
    let back = m.add_part(back_colour);
    let legs = m.add_part(leg_colour);
    let arms = m.add_part(if chance(rng, 0.5) {
        leg_colour
    } else {
        seat_colour
    });

    let sofa = base_style == 2 && chance(rng, 0.6);
    let w = if sofa {
        uniform(rng, 0.7, 1.3)
    } else {
        uniform(rng, 0.38, 0.62)
    } * 0.5;
    let d = uniform(rng, 0.38, 0.62) * 0.5;
    let t = if upholstered {
        uniform(rng, 0.05, 0.14)
    } else {
        uniform(rng, 0.025, 0.06)
    };
    let h = uniform(rng, 0.36, 0.52);

    // Seat.
    match index(rng, 3) {
        0 if !sofa => {
            let ring = superellipse_ring(
                Vec3::new(0.0, h - t, 0.0),
                Vec3::new(0.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, 0.0),
                (d, w),
                uniform(rng, 2.0, 5.0),
                32,
            );
            let top: Vec<Vec3> = ring.iter().map(|&p| p + Vec3::new(0.0, t, 0.0)).collect();
            loft(&mut m, seat, &[ring, top], Cap::Flat, Cap::Flat);
        }
        _ => aabb(&mut m, seat, Vec3::new(-w, h - t, -d), Vec3::new(w, h, d)),
    }

    let dims = Seat { w, d, t, h };
    back::add(&mut m, rng, back, &dims, upholstered);
    base::add(&mut m, rng, legs, base_style, &dims);

    // Arms.
    if chance(rng, 0.35) || sofa {
        let ah = uniform(rng, 0.16, 0.28);
        if base_style == 2 {
            let aw = uniform(rng, 0.05, 0.14);
            for s in [-1.0, 1.0] {
                let (x0, x1) = if s < 0.0 {
                    (-w - aw, -w + 0.001)
                } else {
                    (w - 0.001, w + aw)
                };
                aabb(
                    &mut m,
                    arms,
                    Vec3::new(x0, 0.0, -d),
                    Vec3::new(x1, h + ah, d),
                );
            }
        } else {
            let aw = uniform(rng, 0.02, 0.04);
            let ar = uniform(rng, 0.012, 0.025);
            for s in [-1.0, 1.0] {
                let x = s * (w - aw);
                aabb(
                    &mut m,
                    arms,
                    Vec3::new(x - aw, h + ah - 0.03, -d),
                    Vec3::new(x + aw, h + ah, d * 0.95),
                );
                cylinder(
                    &mut m,
                    arms,
                    Vec3::new(x, h - t, d * 0.8),
                    Vec3::new(x, h + ah - 0.02, d * 0.8),
                    ar,
                    ar,
                    8,
                );
            }
        }
    }
    m
}
