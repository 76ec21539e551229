//! Lifting surfaces for the airplanes: symmetric NACA 4-digit sections (the standard thickness
//! polynomial) lofted along a span with taper and sweep, for wings, stabilisers and fins.

use mvc_infer::geometry::Vec3;

use crate::data::mesh::Mesh;
use crate::data::primitives::{Cap, loft, orient_ring};

/// Half-thickness of a symmetric 4-digit NACA section of relative thickness `t` at chord
/// fraction `x` in [0, 1].
pub(crate) fn naca_half_thickness(t: f32, x: f32) -> f32 {
    5.0 * t
        * (0.2969 * x.sqrt() - 0.126 * x - 0.3516 * x * x + 0.2843 * x * x * x
            - 0.1036 * x * x * x * x)
}

/// An airfoil ring: leading edge at `le`, chord `chord` along -z (toward the tail),
/// thickness along `normal`, 2 * `half` points.
pub(crate) fn airfoil(
    le: Vec3,
    chord: f32,
    thickness: f32,
    normal: Vec3,
    half: usize,
) -> Vec<Vec3> {
    let at = |k: usize| {
        let beta = std::f32::consts::PI * k as f32 / half as f32;
        (1.0 - beta.cos()) * 0.5
    };
    let mut ring = Vec::with_capacity(2 * half);
    for k in 0..half {
        let x = at(k);
        ring.push(
            le + Vec3::new(0.0, 0.0, -x * chord)
                + normal * (chord * naca_half_thickness(thickness, x).max(0.002)),
        );
    }
    for k in (1..=half).rev() {
        let x = at(k);
        ring.push(
            le + Vec3::new(0.0, 0.0, -x * chord)
                - normal * (chord * naca_half_thickness(thickness, x).max(0.002)),
        );
    }
    ring
}

/// A lifting surface from `root` (its leading edge) outward along `span_dir`: chord tapering
/// from `root_chord` to `tip_chord`, leading edge swept back by `sweep` per unit span, and
/// thickness along `normal`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn surface(
    m: &mut Mesh,
    part: u16,
    root: Vec3,
    span_dir: Vec3,
    normal: Vec3,
    span: f32,
    root_chord: f32,
    tip_chord: f32,
    sweep: f32,
    thickness: f32,
) {
    let stations = 4;
    let rings: Vec<Vec<Vec3>> = (0..=stations)
        .map(|i| {
            let f = i as f32 / stations as f32;
            let le = root + span_dir * (span * f) + Vec3::new(0.0, 0.0, -sweep * span * f);
            let chord = root_chord + (tip_chord - root_chord) * f;
            orient_ring(airfoil(le, chord, thickness, normal, 10), span_dir)
        })
        .collect();
    loft(m, part, &rings, Cap::Flat, Cap::Flat);
}

/// The unit vector along `(x, y, 0)`.
pub(crate) fn dir_xy(x: f32, y: f32) -> Vec3 {
    let n = (x * x + y * y).sqrt();
    Vec3::new(x / n, y / n, 0.0)
}

#[cfg(test)]
mod tests {
    #[test]
    fn naca_section_is_thickest_near_a_third_of_the_chord() {
        let t = |x| super::naca_half_thickness(0.12, x);
        assert!(t(0.3) > t(0.1) && t(0.3) > t(0.6));
        assert!((t(0.3) - 0.06).abs() < 0.002);
        assert!(t(1.0).abs() < 0.002);
    }
}
