//! Closed solid primitives added to a [`Mesh`] as parts: boxes, lofts through cross-section
//! rings (the general tool: tubes, fuselages, car bodies, wings), cylinders and ellipsoids.
//!
//! Every primitive is a closed surface with outward normals (triangles counter-clockwise seen
//! from outside), so the voxelizer's winding numbers count it exactly even where parts overlap.

use mvc_infer::geometry::{Mat3, Vec3};

use super::mesh::{Mesh, unit};

/// How a loft's end is closed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cap {
    /// A flat fan from the ring's centroid (the ring must be star-shaped around it).
    Flat,
    /// A cone to the given apex.
    Point(Vec3),
}

/// Adds a box of `part` with centre `centre`, half-extents `half` along its local axes, and
/// orientation `rotation` (its columns are the local x, y, z axes in the shape frame).
pub fn cuboid(mesh: &mut Mesh, part: u16, centre: Vec3, half: Vec3, rotation: &Mat3) {
    let corner = |sx: f32, sy: f32, sz: f32| {
        centre + rotation.mul_vec(Vec3::new(sx * half.x, sy * half.y, sz * half.z))
    };
    // A box is a loft of two square rings along local z.
    let ring = |sz: f32| {
        vec![
            corner(-1.0, -1.0, sz),
            corner(1.0, -1.0, sz),
            corner(1.0, 1.0, sz),
            corner(-1.0, 1.0, sz),
        ]
    };
    loft(mesh, part, &[ring(-1.0), ring(1.0)], Cap::Flat, Cap::Flat);
}

/// An axis-aligned box from its two opposite corners.
pub fn aabb(mesh: &mut Mesh, part: u16, lo: Vec3, hi: Vec3) {
    cuboid(
        mesh,
        part,
        (lo + hi) * 0.5,
        (hi - lo) * 0.5,
        &Mat3::IDENTITY,
    );
}

/// Adds a tube through `rings` (each the same number of points, at least 3, counter-clockwise
/// about the direction from the first ring to the last), closed at both ends.
pub fn loft(mesh: &mut Mesh, part: u16, rings: &[Vec<Vec3>], start: Cap, end: Cap) {
    let Some(n) = rings.first().map(Vec::len) else {
        return;
    };
    if n < 3 || rings.iter().any(|r| r.len() != n) {
        return;
    }
    let base = mesh.positions.len() as u32;
    for r in rings {
        mesh.positions.extend_from_slice(r);
    }
    let at = |i: usize, j: usize| base + (i * n + j % n) as u32;
    for i in 0..rings.len() - 1 {
        for j in 0..n {
            let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j));
            mesh.push_triangle(part, [a, b, c]);
            mesh.push_triangle(part, [a, c, d]);
        }
    }
    let last = rings.len() - 1;
    for (ring, cap, flip) in [(0, start, true), (last, end, false)] {
        let apex = match cap {
            Cap::Flat => {
                let sum = rings[ring].iter().fold(Vec3::ZERO, |s, &p| s + p);
                sum * (1.0 / n as f32)
            }
            Cap::Point(p) => p,
        };
        let c = mesh.push_vertex(apex);
        for j in 0..n {
            let (a, b) = (at(ring, j), at(ring, j + 1));
            mesh.push_triangle(part, if flip { [c, b, a] } else { [c, a, b] });
        }
    }
}

/// A ring of `n` points on a superellipse around `centre` in the plane of the unit vectors
/// `u` and `v`: `centre + u ru c(t) + v rv s(t)` with `c, s` the superellipse's cosine and
/// sine of exponent `squareness` (2 an ellipse, larger values boxier). The ring runs
/// counter-clockwise about `u x v`.
pub fn superellipse_ring(
    centre: Vec3,
    u: Vec3,
    v: Vec3,
    radii: (f32, f32),
    squareness: f32,
    n: usize,
) -> Vec<Vec3> {
    let e = 2.0 / squareness.max(1.0);
    (0..n)
        .map(|j| {
            let t = std::f32::consts::TAU * (j as f32 + 0.5) / n as f32;
            let (s, c) = t.sin_cos();
            let cs = c.signum() * c.abs().powf(e);
            let sn = s.signum() * s.abs().powf(e);
            centre + u * (radii.0 * cs) + v * (radii.1 * sn)
        })
        .collect()
}

/// Two unit vectors `(u, v)` with `u x v = unit(d)`, both orthogonal to `d`.
pub fn frame_around(d: Vec3) -> (Vec3, Vec3) {
    let w = unit(d);
    let helper = if w.y.abs() < 0.9 {
        Vec3::new(0.0, 1.0, 0.0)
    } else {
        Vec3::new(1.0, 0.0, 0.0)
    };
    let u = unit(helper.cross(w));
    (u, w.cross(u))
}

/// Adds a (possibly tapered) closed cylinder from `a` (radius `ra`) to `b` (radius `rb`) with
/// `n` sides.
pub fn cylinder(mesh: &mut Mesh, part: u16, a: Vec3, b: Vec3, ra: f32, rb: f32, n: usize) {
    let (u, v) = frame_around(b - a);
    let rings = [
        superellipse_ring(a, u, v, (ra, ra), 2.0, n),
        superellipse_ring(b, u, v, (rb, rb), 2.0, n),
    ];
    loft(mesh, part, &rings, Cap::Flat, Cap::Flat);
}

/// Adds an ellipsoid with centre `centre`, semi-axes `radii` along the local axes of
/// `rotation`, from `stacks` rings of `n` points.
pub fn ellipsoid(
    mesh: &mut Mesh,
    part: u16,
    centre: Vec3,
    radii: Vec3,
    rotation: &Mat3,
    stacks: usize,
    n: usize,
) {
    let (x, y, z) = (rotation.col(0), rotation.col(1), rotation.col(2));
    let rings: Vec<Vec<Vec3>> = (1..stacks.max(2))
        .map(|i| {
            let phi = std::f32::consts::PI * i as f32 / stacks.max(2) as f32;
            let c = centre + z * (-radii.z * phi.cos());
            superellipse_ring(c, x, y, (radii.x * phi.sin(), radii.y * phi.sin()), 2.0, n)
        })
        .collect();
    let south = Cap::Point(centre + z * (-radii.z));
    let north = Cap::Point(centre + z * radii.z);
    loft(mesh, part, &rings, south, north);
}

/// `ring` reversed if needed so that it runs counter-clockwise about `direction` (by the
/// sign of its Newell normal), as [`loft`] wants.
pub fn orient_ring(mut ring: Vec<Vec3>, direction: Vec3) -> Vec<Vec3> {
    let n = ring.len();
    let normal = (0..n).fold(Vec3::ZERO, |s, j| s + ring[j].cross(ring[(j + 1) % n]));
    if normal.dot(direction) < 0.0 {
        ring.reverse();
    }
    ring
}

/// The rotation whose columns are `x`, `y` and their cross product (given orthonormal).
pub fn basis(x: Vec3, y: Vec3) -> Mat3 {
    Mat3::from_cols(x, y, x.cross(y))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every edge is used exactly twice, in opposite directions: the surface is closed and
    /// consistently oriented.
    fn assert_closed(m: &Mesh) {
        let mut edges = std::collections::HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        for (&(a, b), &c) in &edges {
            assert_eq!(c, 1, "edge {a}-{b} used {c} times");
            assert_eq!(edges.get(&(b, a)), Some(&1), "edge {a}-{b} has no twin");
        }
    }

    #[test]
    fn primitives_are_closed_with_outward_normals() {
        let r = basis(
            unit(Vec3::new(1.0, 1.0, 0.0)),
            unit(Vec3::new(-1.0, 1.0, 0.0)),
        );
        let mut m = Mesh::new();
        let p = m.add_part([0.5; 3]);
        cuboid(
            &mut m,
            p,
            Vec3::new(0.1, 0.2, 0.3),
            Vec3::new(0.5, 0.25, 1.0),
            &r,
        );
        assert_closed(&m);
        assert!(
            (m.signed_volume() - 1.0).abs() < 1e-4,
            "{}",
            m.signed_volume()
        );

        let mut c = Mesh::new();
        let p = c.add_part([0.5; 3]);
        cylinder(
            &mut c,
            p,
            Vec3::new(0.0, -1.0, 0.2),
            Vec3::new(0.3, 1.0, 0.0),
            0.4,
            0.4,
            64,
        );
        assert_closed(&c);
        let h = (Vec3::new(0.3, 2.0, -0.2)).norm();
        let exact = std::f32::consts::PI * 0.16 * h;
        assert!(
            (c.signed_volume() - exact).abs() < 0.01 * exact,
            "{}",
            c.signed_volume()
        );

        let mut e = Mesh::new();
        let p = e.add_part([0.5; 3]);
        ellipsoid(&mut e, p, Vec3::ZERO, Vec3::new(0.5, 0.7, 0.9), &r, 32, 48);
        assert_closed(&e);
        let exact = 4.0 / 3.0 * std::f32::consts::PI * 0.5 * 0.7 * 0.9;
        assert!((e.signed_volume() - exact).abs() < 0.02 * exact);
    }

    #[test]
    fn frames_are_right_handed() {
        for d in [Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, -2.0, 0.5)] {
            let (u, v) = frame_around(d);
            assert!((u.cross(v) - unit(d)).norm() < 1e-5);
        }
    }
}
