//! Procedural cars: a rounded body lofted through superellipse sections under a side profile,
//! a glass cabin with a roof, four wheels (tyre and hub), head and tail lights, and optional
//! spoiler or roof box. Styles: sedan, hatchback, SUV, pickup, sports car, van. The nose faces
//! +z.

use mvc_infer::geometry::Vec3;

use super::{paint, pick_colour};
use crate::data::mesh::Mesh;
use crate::data::primitives::{Cap, aabb, cylinder, loft, superellipse_ring};
use crate::data::rng::{Rng, chance, index, uniform};

const GLASS: [[f32; 3]; 3] = [[0.12, 0.16, 0.22], [0.2, 0.25, 0.3], [0.08, 0.09, 0.1]];

/// Piecewise-linear interpolation through `(x, y)` knots sorted by `x`.
fn interp(knots: &[(f32, f32)], x: f32) -> f32 {
    let Some(&(x0, y0)) = knots.first() else {
        return 0.0;
    };
    if x <= x0 {
        return y0;
    }
    for w in knots.windows(2) {
        let ((a, ya), (b, yb)) = (w[0], w[1]);
        if x <= b {
            let f = if b > a { (x - a) / (b - a) } else { 1.0 };
            return ya + (yb - ya) * f;
        }
    }
    knots.last().map_or(0.0, |k| k.1)
}

/// Lofts a solid along z through sections of width `half_width(z)` between `bottom(z)` and
/// `top(z)`, sampled at `zs`.
fn body_loft(
    m: &mut Mesh,
    part: u16,
    zs: &[f32],
    bottom: impl Fn(f32) -> f32,
    top: impl Fn(f32) -> f32,
    half_width: impl Fn(f32) -> f32,
    squareness: f32,
) {
    let rings: Vec<Vec<Vec3>> = zs
        .iter()
        .map(|&z| {
            let (b, t) = (bottom(z), top(z).max(bottom(z) + 1e-3));
            superellipse_ring(
                Vec3::new(0.0, (b + t) * 0.5, z),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
                (half_width(z), (t - b) * 0.5),
                squareness,
                24,
            )
        })
        .collect();
    loft(m, part, &rings, Cap::Flat, Cap::Flat);
}

/// A car in its own units (length 2 along z), not yet normalised.
pub fn build(rng: &mut Rng) -> Mesh {
    let mut m = Mesh::new();
    let colour = paint(rng);
    let body = m.add_part(colour);
    let glass = m.add_part(pick_colour(rng, &GLASS, 0.03));
    let roof = m.add_part(if chance(rng, 0.2) {
        pick_colour(rng, &[[0.1; 3], [0.9; 3]], 0.03)
    } else {
        colour
    });
    let tyre = m.add_part([0.07, 0.07, 0.08]);
    let hub = m.add_part(pick_colour(
        rng,
        &[[0.75, 0.75, 0.78], [0.3, 0.3, 0.32]],
        0.05,
    ));
    let head = m.add_part([0.95, 0.93, 0.75]);
    let tail = m.add_part([0.8, 0.08, 0.06]);

    // Style: (clearance, beltline, roof, hood length, rear deck length). Real cars are not
    // front/back symmetric, and neither are these: the hood is longer than the rear deck, so the
    // cabin sits rearward, and the body is a wedge (the nose drops, the tail stays high). A
    // half turn about the vertical axis therefore changes the shape (and its depth), which is
    // what lets multi-view consistency tell the front from the back (docs/RESULTS.md).
    let style = index(rng, 6);
    let (hl, hw) = (1.0, uniform(rng, 0.33, 0.5));
    let (clear, belt, roof_h, hood, deck) = match style {
        0 => (0.1, 0.45, 0.7, 0.7, 0.3),     // sedan
        1 => (0.1, 0.45, 0.74, 0.62, 0.1),   // hatchback
        2 => (0.18, 0.6, 0.92, 0.52, 0.08),  // SUV
        3 => (0.18, 0.55, 0.86, 0.58, 0.8),  // pickup (long bed)
        4 => (0.07, 0.34, 0.54, 0.86, 0.2),  // sports car
        _ => (0.12, 0.55, 0.98, 0.32, 0.04), // van
    };
    let j = |rng: &mut Rng, v: f32, f: f32| v * uniform(rng, 1.0 - f, 1.0 + f);
    let clear = j(rng, clear, 0.2);
    let belt = j(rng, belt, 0.12);
    let roof_h = j(rng, roof_h, 0.1);
    let hood = j(rng, hood, 0.12).min(0.95);
    let deck = j(rng, deck, 0.25).min(0.9);
    let nose_drop = uniform(rng, 0.12, 0.24);
    let wheel_r = uniform(rng, 0.16, 0.21) * if style == 2 || style == 3 { 1.2 } else { 1.0 };
    let wheel_w = uniform(rng, 0.1, 0.16);

    // Body: the side profile's top line, rounded at both ends.
    let nose_top = (belt - nose_drop * 1.3).max(clear + 0.14);
    let top_knots = [
        (-hl, belt - 0.04),
        (-hl + 0.08, belt),
        (hl - hood, belt - 0.02),
        (hl - 0.1, (belt - nose_drop * 0.8).max(nose_top)),
        (hl, nose_top),
    ];
    let n = 18;
    let zs: Vec<f32> = (0..=n)
        .map(|i| -hl + 2.0 * hl * i as f32 / n as f32)
        .collect();
    // The nose is rounded over a longer stretch than the tail.
    let end_round = |z: f32| {
        let r = if z > 0.0 { 0.3 } else { 0.1 };
        let e = ((hl - z.abs()) / r).clamp(0.0, 1.0);
        0.55 + 0.45 * (e * (2.0 - e)).sqrt()
    };
    let squareness = uniform(rng, 4.0, 9.0);
    body_loft(
        &mut m,
        body,
        &zs,
        |z| clear + (1.0 - end_round(z)) * 0.1,
        |z| interp(&top_knots, z),
        |z| hw * (0.8 + 0.2 * end_round(z)),
        squareness,
    );

    // Cabin: from the windshield base to the end of the rear window.
    let z_front = hl - hood;
    let z_back = -hl + deck;
    if z_front - z_back > 0.3 {
        let len = z_front - z_back;
        let ws = len * uniform(rng, 0.2, 0.35);
        let rw = len
            * if style == 1 || style == 2 || style == 5 {
                uniform(rng, 0.03, 0.1)
            } else {
                uniform(rng, 0.15, 0.35)
            };
        let cabin_knots = [
            (z_back, belt + 0.02),
            (z_back + rw, roof_h),
            (z_front - ws, roof_h),
            (z_front, belt + 0.02),
        ];
        let cw = hw * uniform(rng, 0.78, 0.92);
        let zs: Vec<f32> = (0..=12).map(|i| z_back + len * i as f32 / 12.0).collect();
        body_loft(
            &mut m,
            glass,
            &zs,
            |_| belt - 0.05,
            |z| interp(&cabin_knots, z),
            |_| cw,
            6.0,
        );
        // Roof panel over the flat part of the cabin.
        let (r0, r1) = (z_back + rw * 0.8, z_front - ws * 0.85);
        if r1 > r0 {
            aabb(
                &mut m,
                roof,
                Vec3::new(-cw * 0.97, roof_h - 0.01, r0),
                Vec3::new(cw * 0.97, roof_h + 0.025, r1),
            );
        }
        // Pillars in the body colour frame the windows: A along the windshield, B in the
        // middle, C along the rear window.
        let pr = 0.018;
        for sx in [-1.0, 1.0] {
            let x = sx * cw * 0.97;
            let p = |y: f32, z: f32| Vec3::new(x, y, z);
            cylinder(
                &mut m,
                roof,
                p(belt, z_front - 0.01),
                p(roof_h, z_front - ws),
                pr,
                pr,
                6,
            );
            cylinder(
                &mut m,
                roof,
                p(belt, z_back + 0.01),
                p(roof_h, z_back + rw),
                pr,
                pr,
                6,
            );
            let zb = (r0 + r1) * 0.5 + uniform(rng, -0.05, 0.05);
            aabb(
                &mut m,
                roof,
                Vec3::new(x - 0.012, belt - 0.01, zb - 0.025),
                Vec3::new(x + 0.012, roof_h, zb + 0.025),
            );
        }
        if style == 2 && chance(rng, 0.4) {
            aabb(
                &mut m,
                roof,
                Vec3::new(-cw * 0.6, roof_h + 0.025, r0 + 0.05),
                Vec3::new(cw * 0.6, roof_h + 0.09, r1 - 0.05),
            );
        }
    }
    if style == 3 {
        // Pickup bed walls.
        let z0 = -hl + 0.03;
        let z1 = z_back - 0.02;
        if z1 > z0 {
            for s in [-1.0, 1.0] {
                let x = s * hw * 0.92;
                aabb(
                    &mut m,
                    body,
                    Vec3::new(x - 0.03, belt - 0.02, z0),
                    Vec3::new(x + 0.03, belt + 0.1, z1),
                );
            }
            aabb(
                &mut m,
                body,
                Vec3::new(-hw * 0.92, belt - 0.02, z0),
                Vec3::new(hw * 0.92, belt + 0.1, z0 + 0.05),
            );
        }
    }
    if (style == 4 || style == 0) && chance(rng, 0.35) {
        // Rear spoiler on two posts.
        let z = -hl + 0.1;
        aabb(
            &mut m,
            body,
            Vec3::new(-hw * 0.85, belt + 0.08, z - 0.06),
            Vec3::new(hw * 0.85, belt + 0.11, z + 0.06),
        );
        for s in [-0.6, 0.6] {
            aabb(
                &mut m,
                body,
                Vec3::new(s * hw - 0.015, belt - 0.03, z - 0.02),
                Vec3::new(s * hw + 0.015, belt + 0.09, z + 0.02),
            );
        }
    }

    // Lights: a pair at each end.
    let lw = hw * uniform(rng, 0.15, 0.3);
    let (head_y, tail_y) = (nose_top - 0.06, belt - 0.1);
    for s in [-1.0, 1.0] {
        let x = s * hw * 0.6;
        aabb(
            &mut m,
            head,
            Vec3::new(x - lw, head_y - 0.035, hl - 0.09),
            Vec3::new(x + lw, head_y + 0.035, hl - 0.02),
        );
        aabb(
            &mut m,
            tail,
            Vec3::new(x - lw, tail_y - 0.03, -hl + 0.02),
            Vec3::new(x + lw, tail_y + 0.04, -hl + 0.09),
        );
    }

    // Wheels.
    let axle = hl - uniform(rng, 0.28, 0.4);
    let rear_axle = -hl + uniform(rng, 0.28, 0.4);
    for z in [axle, rear_axle] {
        for s in [-1.0f32, 1.0] {
            let outer = s * (hw + 0.01);
            let inner = s * (hw + 0.01 - wheel_w);
            let c = |x: f32| Vec3::new(x, wheel_r, z);
            cylinder(&mut m, tyre, c(inner), c(outer), wheel_r, wheel_r, 20);
            cylinder(
                &mut m,
                hub,
                c(outer - s * 0.02),
                c(outer + s * 0.008),
                wheel_r * 0.55,
                wheel_r * 0.55,
                14,
            );
        }
    }
    m
}

#[cfg(test)]
mod tests {
    #[test]
    fn interp_is_piecewise_linear() {
        let k = [(0.0, 1.0), (1.0, 3.0), (2.0, 3.0)];
        assert_eq!(super::interp(&k, -1.0), 1.0);
        assert_eq!(super::interp(&k, 0.5), 2.0);
        assert_eq!(super::interp(&k, 5.0), 3.0);
    }
}
