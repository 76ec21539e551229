//! Procedural airplanes: a fuselage lofted through circular sections (pointed nose, raised
//! tapering tail), swept and tapered wings with dihedral (airliner, straight-wing propeller
//! plane, delta-wing fighter, glider), horizontal stabilisers (low or T-tail), one or two tail
//! fins, and optional engines (under-wing nacelles, rear-mounted pods, or propellers). The nose
//! faces +z, the wings span x.

use mvc_infer::geometry::Vec3;

use super::airfoil::{dir_xy, surface};
use super::{jittered, paint, pick_colour};
use crate::data::mesh::Mesh;
use crate::data::primitives::{Cap, basis, cuboid, cylinder, loft, superellipse_ring};
use crate::data::rng::{Rng, chance, index, uniform};

const HULL: [[f32; 3]; 5] = [
    [0.92, 0.92, 0.93],
    [0.75, 0.77, 0.8],
    [0.55, 0.58, 0.6],
    [0.42, 0.47, 0.35],
    [0.85, 0.85, 0.7],
];

/// An airplane in its own units (fuselage length 2 along z), not yet normalised.
pub fn build(rng: &mut Rng) -> Mesh {
    let mut m = Mesh::new();
    let hull_colour = pick_colour(rng, &HULL, 0.04);
    let hull = m.add_part(hull_colour);
    let wing = m.add_part(if chance(rng, 0.7) {
        hull_colour
    } else {
        jittered(rng, hull_colour, 0.12)
    });
    let tail = m.add_part(if chance(rng, 0.6) {
        paint(rng)
    } else {
        hull_colour
    });
    let engine = m.add_part(pick_colour(
        rng,
        &[[0.5, 0.52, 0.55], [0.3, 0.3, 0.32], [0.8, 0.8, 0.82]],
        0.04,
    ));

    // Style: 0 airliner, 1 propeller plane, 2 fighter, 3 glider.
    let style = [0, 0, 0, 1, 1, 2, 2, 3][index(rng, 8)];
    let half_len = 1.0;
    let radius = match style {
        0 => uniform(rng, 0.08, 0.12),
        1 => uniform(rng, 0.07, 0.11),
        2 => uniform(rng, 0.07, 0.1),
        _ => uniform(rng, 0.05, 0.07),
    };
    let nose_len = uniform(rng, 0.15, 0.35) * if style == 2 { 1.6 } else { 1.0 };
    let tail_len = uniform(rng, 0.45, 0.7);
    let tail_rise = radius * uniform(rng, 0.2, 0.8);

    // Fuselage.
    let n = 24;
    let mut rings = Vec::new();
    for i in 0..=n {
        let z = -half_len + 2.0 * half_len * i as f32 / n as f32;
        let (r, y) = if z > half_len - nose_len {
            let f = (z - (half_len - nose_len)) / nose_len;
            (radius * (1.0 - f * f).max(0.0).sqrt().max(0.06), 0.0)
        } else if z < -half_len + tail_len {
            let f = (-half_len + tail_len - z) / tail_len;
            (radius * (1.0 - 0.8 * f), tail_rise * f)
        } else {
            (radius, 0.0)
        };
        if i == n {
            break;
        }
        rings.push(superellipse_ring(
            Vec3::new(0.0, y, z),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            (r, r * uniform(rng, 1.0, 1.04)),
            2.0,
            18,
        ));
    }
    loft(
        &mut m,
        hull,
        &rings,
        Cap::Flat,
        Cap::Point(Vec3::new(0.0, 0.0, half_len)),
    );

    // Main wings.
    let (semi_span, root_chord, taper, sweep, thick) = match style {
        0 => (
            uniform(rng, 0.8, 1.1),
            uniform(rng, 0.35, 0.5),
            uniform(rng, 0.25, 0.45),
            uniform(rng, 0.4, 0.8),
            0.12,
        ),
        1 => (
            uniform(rng, 0.8, 1.1),
            uniform(rng, 0.25, 0.35),
            uniform(rng, 0.6, 1.0),
            uniform(rng, -0.05, 0.12),
            0.14,
        ),
        2 => (
            uniform(rng, 0.45, 0.65),
            uniform(rng, 0.7, 1.0),
            uniform(rng, 0.08, 0.25),
            uniform(rng, 0.8, 1.4),
            0.07,
        ),
        _ => (
            uniform(rng, 1.3, 1.8),
            uniform(rng, 0.18, 0.25),
            uniform(rng, 0.35, 0.6),
            uniform(rng, 0.0, 0.1),
            0.12,
        ),
    };
    let wing_y = match index(rng, 3) {
        0 => -radius * 0.55,
        1 => 0.0,
        _ => radius * 0.6,
    };
    let dihedral = uniform(rng, -0.03, 0.12);
    let wing_z = uniform(rng, -0.1, 0.2) + root_chord * 0.5 - if style == 2 { 0.3 } else { 0.0 };
    for s in [-1.0, 1.0] {
        let span_dir = dir_xy(s, dihedral);
        let root = Vec3::new(0.0, wing_y, wing_z);
        surface(
            &mut m,
            wing,
            root,
            span_dir,
            Vec3::new(0.0, 1.0, 0.0),
            semi_span,
            root_chord,
            root_chord * taper,
            sweep,
            thick,
        );
    }

    // Tail: fin(s) and stabilisers.
    let fin_h = uniform(rng, 0.22, 0.4) * if style == 3 { 0.8 } else { 1.0 };
    let fin_chord = uniform(rng, 0.25, 0.4);
    let fin_sweep = uniform(rng, 0.3, 1.0);
    let tail_z = -half_len + fin_chord * uniform(rng, 1.0, 1.2);
    let twin = style == 2 && chance(rng, 0.5);
    let fin_root_y = tail_rise * 0.7;
    if twin {
        for s in [-1.0, 1.0] {
            let root = Vec3::new(s * radius * 0.5, fin_root_y, tail_z);
            surface(
                &mut m,
                tail,
                root,
                dir_xy(s * 0.25, 1.0),
                Vec3::new(1.0, 0.0, 0.0),
                fin_h,
                fin_chord,
                fin_chord * 0.45,
                fin_sweep,
                0.08,
            );
        }
    } else {
        let root = Vec3::new(0.0, fin_root_y, tail_z);
        surface(
            &mut m,
            tail,
            root,
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            fin_h,
            fin_chord,
            fin_chord * uniform(rng, 0.35, 0.7),
            fin_sweep,
            0.09,
        );
    }
    let t_tail = !twin && chance(rng, 0.25);
    let stab_span = semi_span * uniform(rng, 0.3, 0.45);
    let stab_chord = fin_chord * uniform(rng, 0.6, 0.9);
    let (stab_y, stab_z) = if t_tail {
        (fin_root_y + fin_h * 0.95, tail_z - fin_sweep * fin_h * 0.95)
    } else {
        (tail_rise * 0.8, tail_z + 0.02)
    };
    for s in [-1.0, 1.0] {
        let root = Vec3::new(0.0, stab_y, stab_z);
        let colour = if t_tail { tail } else { wing };
        surface(
            &mut m,
            colour,
            root,
            dir_xy(s, uniform(rng, 0.0, 0.12)),
            Vec3::new(0.0, 1.0, 0.0),
            stab_span,
            stab_chord,
            stab_chord * 0.5,
            uniform(rng, 0.2, 0.7),
            0.09,
        );
    }

    // Engines.
    match style {
        0 => {
            let rear = chance(rng, 0.2);
            let er = radius * uniform(rng, 0.35, 0.55);
            let el = uniform(rng, 0.25, 0.4);
            if rear {
                for s in [-1.0, 1.0] {
                    let c = Vec3::new(
                        s * (radius + er * 0.9),
                        tail_rise * 0.4 + radius * 0.3,
                        -half_len + tail_len * 0.8,
                    );
                    cylinder(
                        &mut m,
                        engine,
                        c - Vec3::new(0.0, 0.0, el * 0.5),
                        c + Vec3::new(0.0, 0.0, el * 0.5),
                        er * 0.8,
                        er,
                        16,
                    );
                }
            } else {
                let spots: &[f32] = if chance(rng, 0.3) {
                    &[0.3, 0.6]
                } else {
                    &[0.35]
                };
                for s in [-1.0f32, 1.0] {
                    for &f in spots {
                        let x = s * semi_span * f;
                        let y = wing_y + dihedral * semi_span * f - er * 1.1;
                        let z = wing_z - sweep * semi_span * f + el * 0.45;
                        cylinder(
                            &mut m,
                            engine,
                            Vec3::new(x, y, z - el),
                            Vec3::new(x, y, z),
                            er * 0.75,
                            er,
                            16,
                        );
                        cylinder(
                            &mut m,
                            engine,
                            Vec3::new(x, y + er * 0.5, z - el * 0.7),
                            Vec3::new(x, y + er * 1.3, z - el * 0.3),
                            er * 0.2,
                            er * 0.2,
                            6,
                        );
                    }
                }
            }
        }
        1 => {
            // Propellers: at the nose, or one nacelle per wing.
            let blade = radius * uniform(rng, 1.3, 2.0);
            let blades = 2 + index(rng, 3);
            let phase = uniform(rng, 0.0, 1.0);
            let hub_at = |m: &mut Mesh, c: Vec3| {
                // A spinner and thin blades in the plane facing forward.
                cylinder(
                    m,
                    engine,
                    c - Vec3::new(0.0, 0.0, 0.03),
                    c + Vec3::new(0.0, 0.0, 0.02),
                    blade * 0.18,
                    blade * 0.08,
                    12,
                );
                for k in 0..blades {
                    let a = std::f32::consts::TAU * (k as f32 + phase) / blades as f32;
                    let (sa, ca) = a.sin_cos();
                    let dir = Vec3::new(ca, sa, 0.0);
                    let side = Vec3::new(-sa, ca, 0.0);
                    let r = basis(dir, side);
                    cuboid(
                        m,
                        engine,
                        c + dir * (blade * 0.5),
                        Vec3::new(blade * 0.5, blade * 0.07, 0.006),
                        &r,
                    );
                }
            };
            if chance(rng, 0.5) {
                hub_at(&mut m, Vec3::new(0.0, 0.0, half_len - 0.02));
            } else {
                for s in [-1.0, 1.0] {
                    let f = 0.33;
                    let x = s * semi_span * f;
                    let y = wing_y + dihedral * semi_span * f;
                    let z = wing_z - sweep * semi_span * f;
                    let er = radius * 0.45;
                    cylinder(
                        &mut m,
                        engine,
                        Vec3::new(x, y, z - root_chord * 0.8),
                        Vec3::new(x, y, z + 0.12),
                        er * 0.6,
                        er,
                        12,
                    );
                    hub_at(&mut m, Vec3::new(x, y, z + 0.13));
                }
            }
        }
        _ => {}
    }
    m
}
