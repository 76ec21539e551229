//! Procedural chairs: a seat (box, rounded or round), a back (solid panel, slats, rails or a
//! rounded shell, upright or reclined), one of four bases (four legs with optional splay,
//! taper and stretchers; an office pedestal with a star foot; a solid block; a cantilever
//! frame) and optional arms. The front (the free edge of the seat) faces +z.

use mvc_infer::geometry::{Mat3, Vec3};

use super::{jittered, pick_colour};
use crate::data::mesh::Mesh;
use crate::data::primitives::{Cap, aabb, cylinder, loft, orient_ring, superellipse_ring};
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
fn rot_x(a: f32) -> Mat3 {
    let (s, c) = a.sin_cos();
    Mat3([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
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

    // Back: built upright at the rear edge, then reclined about its bottom edge.
    let bh = uniform(rng, 0.28, 0.7);
    let bt = uniform(rng, 0.02, if upholstered { 0.1 } else { 0.045 });
    let bw = w * uniform(rng, 0.75, 1.0);
    let recline = rot_x(-uniform(rng, 0.0, 0.35));
    let pivot = Vec3::new(0.0, h, -d + bt * 0.5);
    let v_start = m.positions.len();
    let bp = back;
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
                &mut m,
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
                    &mut m,
                    bp,
                    Vec3::new(x - post, 0.0, -post),
                    Vec3::new(x + post, bh, post),
                );
            }
            let rail = uniform(rng, 0.03, 0.09);
            aabb(
                &mut m,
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
                        &mut m,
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
                        &mut m,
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
            loft(&mut m, bp, &rings, Cap::Flat, Cap::Flat);
        }
    }
    for p in &mut m.positions[v_start..] {
        *p = recline.mul_vec(*p) + pivot;
    }

    // Base.
    match base_style {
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
                    cylinder(&mut m, legs, foot, top, lt * taper, lt, 12);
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
                    loft(&mut m, legs, &rings, Cap::Flat, Cap::Flat);
                }
            }
            if chance(rng, 0.4) {
                let y = uniform(rng, 0.08, 0.2);
                let r = lt * 0.5;
                let x = w - inset - lt + splay * (1.0 - y / top_y);
                let z = d - inset - lt + splay * (1.0 - y / top_y);
                for s in [-1.0, 1.0] {
                    cylinder(
                        &mut m,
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
                        &mut m,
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
                &mut m,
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
                    &mut m,
                    legs,
                    Vec3::new(0.0, foot_y, 0.0),
                    tip,
                    cr * 0.7,
                    cr * 0.45,
                    8,
                );
                cylinder(
                    &mut m,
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
                &mut m,
                legs,
                Vec3::new(-w + inset, lift, -d + inset),
                Vec3::new(w - inset, h - t + 0.001, d - inset),
            );
            if lift > 0.0 {
                let f = 0.03;
                for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let c = Vec3::new(sx * (w - inset - f), 0.0, sz * (d - inset - f));
                    aabb(
                        &mut m,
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
                    cylinder(&mut m, legs, pts[k], pts[k + 1], r, r, 8);
                }
            }
        }
    }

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
