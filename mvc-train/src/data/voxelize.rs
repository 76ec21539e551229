//! Solid ground-truth occupancy of a mesh on the `G^3` grid of [`mvc_infer::grid`] (cell
//! `i` centred at `-1 + 2 i / (G - 1)`, values laid out `[z][y][x]`, 1 occupied, 0 empty).
//!
//! A cell is occupied when
//! 1. its centre is inside the solid by a vote of six winding numbers: along each axis, the
//!    column of cell centres through it is intersected with every triangle (each crossing
//!    signed by the triangle's orientation), and the winding numbers of the half-lines below
//!    and above the centre are counted; the centre is inside when at least 4 of the 6 are
//!    nonzero. For a closed, consistently oriented mesh all six agree and equal the exact
//!    winding number, so overlapping parts (a leg through a seat) are a union, not a parity
//!    xor; a hole or a flipped face disturbs only the half-lines that pass through it; or
//! 2. its cube (side `2 / (G - 1)`, centred on the cell centre) meets a triangle, like
//!    binvox's surface voxels (which ShapeNet's 32^3 ground truth uses), so parts thinner than
//!    a cell (chair legs, wing tips) are kept.
//!
//! So the result can exceed the exact solid by one layer of cells along the surface, never
//! more. Cost: each triangle is rasterised into the columns it covers on three axes plus a
//! triangle-box test per cell of its bounding box: about 2-10 ms for a few thousand triangles.

use super::mesh::Mesh;

/// The cell centre coordinate of index `i` in a grid of `g` cells a side.
pub fn cell_centre(i: usize, g: usize) -> f32 {
    -1.0 + 2.0 * i as f32 / (g - 1) as f32
}

/// The occupancy of `mesh` on a grid of `g` cells a side (`g >= 2`): `g^3` values of 0 or 1,
/// `[z][y][x]`. Parts of the mesh outside [-1, 1]^3 are ignored.
pub fn voxelize(mesh: &Mesh, g: usize) -> Vec<f32> {
    voxelize_with(mesh, g, SURFACE_MARGIN)
}

/// The default surface margin of [`voxelize_with`].
pub const SURFACE_MARGIN: f32 = 0.25;

/// [`voxelize`] with the surface test's box of half-side `margin` cells (0 turns it off).
pub fn voxelize_with(mesh: &Mesh, g: usize, margin: f32) -> Vec<f32> {
    let g = g.max(2);
    let mut votes = vec![0u8; g * g * g];
    for axis in 0..3 {
        cast_columns(mesh, g, axis, &mut votes);
    }
    let mut occ: Vec<f32> = votes.iter().map(|&v| f32::from(u8::from(v >= 4))).collect();
    if margin > 0.0 {
        super::surface::mark_surface(mesh, g, margin, &mut occ);
    }
    occ
}

/// The flat index of the cell with indices `c = [x, y, z]`.
pub(crate) fn flat(c: [usize; 3], g: usize) -> usize {
    (c[2] * g + c[1]) * g + c[0]
}

/// The 2-D orientation `(b - a) x (q - a)`, computed the same way (up to sign) for the edge
/// `a -> b` and its twin `b -> a`, with ties broken by the symbolic shift `q + (e, e^2)` so that
/// a column on a shared edge or vertex is counted by exactly one of the triangles around it.
fn edge(a: [f64; 2], b: [f64; 2], q: [f64; 2]) -> f64 {
    let (p0, p1, sign) = if (a[0], a[1]) <= (b[0], b[1]) {
        (a, b, 1.0)
    } else {
        (b, a, -1.0)
    };
    let e = (p1[0] - p0[0]) * (q[1] - p0[1]) - (p1[1] - p0[1]) * (q[0] - p0[0]);
    let e = if e != 0.0 {
        e
    } else if p1[1] != p0[1] {
        -(p1[1] - p0[1])
    } else {
        p1[0] - p0[0]
    };
    sign * e
}

/// Adds the inside votes of the columns along `axis` (0 x, 1 y, 2 z).
fn cast_columns(mesh: &Mesh, g: usize, axis: usize, votes: &mut [u8]) {
    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
    let h = 2.0 / (g - 1) as f64;
    let centre = |i: usize| -1.0 + h * i as f64;
    // (column, crossing coordinate along the axis, +1 entering / -1 leaving along +axis).
    let mut hits: Vec<(u32, f32, i8)> = Vec::new();
    for t in 0..mesh.triangles.len() {
        let p = mesh.corners(t).map(|v| v.to_array().map(f64::from));
        let q = p.map(|v| [v[b], v[c]]);
        let area =
            (q[1][0] - q[0][0]) * (q[2][1] - q[0][1]) - (q[1][1] - q[0][1]) * (q[2][0] - q[0][0]);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let range = |k: usize| {
            let lo = q.iter().map(|v| v[k]).fold(f64::MAX, f64::min);
            let hi = q.iter().map(|v| v[k]).fold(f64::MIN, f64::max);
            let i0 = ((lo + 1.0) / h).ceil().max(0.0) as usize;
            let i1 = ((hi + 1.0) / h).floor().min((g - 1) as f64);
            (i0, if i1 < 0.0 { None } else { Some(i1 as usize) })
        };
        let ((j0, j1), (k0, k1)) = (range(0), range(1));
        let (Some(j1), Some(k1)) = (j1, k1) else {
            continue;
        };
        let s = area.signum();
        for k in k0..=k1 {
            for j in j0..=j1 {
                let pt = [centre(j), centre(k)];
                let e0 = edge(q[1], q[2], pt);
                let e1 = edge(q[2], q[0], pt);
                let e2 = edge(q[0], q[1], pt);
                if e0 * s > 0.0 && e1 * s > 0.0 && e2 * s > 0.0 {
                    let depth = (e0 * p[0][axis] + e1 * p[1][axis] + e2 * p[2][axis]) / area;
                    // Outward normal along -axis: the +axis ray enters here.
                    let dir = if s < 0.0 { 1 } else { -1 };
                    hits.push(((k * g + j) as u32, depth as f32, dir));
                }
            }
        }
    }
    hits.sort_unstable_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
    let mut start = 0;
    while start < hits.len() {
        let col = hits[start].0;
        let end = start + hits[start..].iter().take_while(|x| x.0 == col).count();
        let column = &hits[start..end];
        let total: i32 = column.iter().map(|x| i32::from(x.2)).sum();
        let (j, k) = (col as usize % g, col as usize / g);
        let (mut below, mut next) = (0i32, 0usize);
        for i in 0..g {
            let x = centre(i) as f32;
            while next < column.len() && column[next].1 <= x {
                below += i32::from(column[next].2);
                next += 1;
            }
            // Half-line above: entering along -axis is a leaving crossing along +axis.
            let above = below - total;
            let mut cell = [0usize; 3];
            cell[axis] = i;
            cell[b] = j;
            cell[c] = k;
            votes[flat(cell, g)] += u8::from(below != 0) + u8::from(above != 0);
        }
        start = end;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::primitives::{aabb, ellipsoid};
    use mvc_infer::geometry::{Mat3, Vec3};

    const G: usize = 32;

    /// Checks that `occ` equals the analytic solid (signed distance `sdf`, negative inside)
    /// wherever the cell centre is more than one cell from the surface.
    fn within_one_layer(occ: &[f32], strict_inside: bool, sdf: impl Fn(Vec3) -> f32) -> usize {
        let h = 2.0 / (G - 1) as f32;
        let mut disagree_near = 0;
        for z in 0..G {
            for y in 0..G {
                for x in 0..G {
                    let p = Vec3::new(cell_centre(x, G), cell_centre(y, G), cell_centre(z, G));
                    let d = sdf(p);
                    let o = occ[flat([x, y, z], G)];
                    if d < if strict_inside { -1e-6 } else { -h } {
                        assert_eq!(o, 1.0, "inside cell {x} {y} {z} (sdf {d}) is empty");
                    } else if d > h {
                        assert_eq!(o, 0.0, "cell {x} {y} {z} at distance {d} is occupied");
                    } else if (o == 1.0) != (d < 0.0) {
                        disagree_near += 1;
                    }
                }
            }
        }
        disagree_near
    }

    fn cube(half: f32) -> Mesh {
        let mut m = Mesh::new();
        let p = m.add_part([1.0; 3]);
        aabb(
            &mut m,
            p,
            Vec3::new(-half, -half * 0.8, -half),
            Vec3::new(half, half * 0.8, half * 0.9),
        );
        m
    }

    #[test]
    fn cube_and_sphere_match_the_analytic_solid() {
        let occ = voxelize(&cube(0.61), G);
        let sdf = |p: Vec3| {
            let (hx, hy) = (0.61, 0.61 * 0.8);
            let dz = if p.z > 0.0 {
                p.z - 0.61 * 0.9
            } else {
                -p.z - 0.61
            };
            (p.x.abs() - hx).max(p.y.abs() - hy).max(dz)
        };
        let near = within_one_layer(&occ, true, sdf);
        assert!(near > 0, "surface voxels expected");

        let mut s = Mesh::new();
        let p = s.add_part([1.0; 3]);
        ellipsoid(
            &mut s,
            p,
            Vec3::new(0.05, -0.02, 0.0),
            Vec3::new(0.7, 0.7, 0.7),
            &Mat3::IDENTITY,
            48,
            64,
        );
        let occ = voxelize(&s, G);
        // The polygonal sphere lies within 0.005 of the true one.
        within_one_layer(&occ, true, |p| {
            (p - Vec3::new(0.05, -0.02, 0.0)).norm() - 0.7 + 0.005
        });
    }

    #[test]
    fn overlapping_parts_are_a_union() {
        let mut m = Mesh::new();
        let p = m.add_part([1.0; 3]);
        aabb(
            &mut m,
            p,
            Vec3::new(-0.5, -0.5, -0.5),
            Vec3::new(0.3, 0.3, 0.3),
        );
        aabb(
            &mut m,
            p,
            Vec3::new(-0.3, -0.3, -0.3),
            Vec3::new(0.5, 0.5, 0.5),
        );
        let occ = voxelize(&m, G);
        let centre = flat([15, 15, 15], G);
        assert_eq!(occ[centre], 1.0, "the overlap must be solid");
    }

    #[test]
    fn a_mesh_with_a_hole_still_voxelizes_solid() {
        let mut s = Mesh::new();
        let p = s.add_part([1.0; 3]);
        ellipsoid(
            &mut s,
            p,
            Vec3::ZERO,
            Vec3::new(0.8, 0.8, 0.8),
            &Mat3::IDENTITY,
            24,
            32,
        );
        let closed = voxelize(&s, G);
        // Punch a hole: drop the triangles of a cap and of a band on the side.
        let mut holed = s.clone();
        let keep: Vec<bool> = (0..s.triangles.len())
            .map(|t| {
                let c = s.corners(t);
                let m = (c[0] + c[1] + c[2]) * (1.0 / 3.0);
                !(m.z > 0.74 || (m.x > 0.7 && m.y.abs() < 0.2 && m.z.abs() < 0.2))
            })
            .collect();
        holed.triangles = s
            .triangles
            .iter()
            .zip(&keep)
            .filter(|x| *x.1)
            .map(|x| *x.0)
            .collect();
        holed.triangle_parts = vec![p; holed.triangles.len()];
        assert!(holed.triangles.len() < s.triangles.len() - 40);
        let occ = voxelize(&holed, G);
        let inside = |o: &[f32]| o.iter().filter(|&&v| v == 1.0).count();
        let differ = closed.iter().zip(&occ).filter(|(a, b)| a != b).count();
        assert!(
            differ * 50 < inside(&closed),
            "{differ} of {} cells differ",
            inside(&closed)
        );
        within_one_layer(&occ, false, |p| p.norm() - 0.8 + 0.01);
        // And a flipped copy (inside-out mesh) is still solid.
        let mut flipped = s.clone();
        flipped.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert_eq!(voxelize(&flipped, G), closed);
    }

    #[test]
    fn shared_edges_on_cell_centres_count_once() {
        // A box whose faces, edges and corners lie exactly on columns of cell centres: a
        // crossing counted twice or not at all would spoil whole columns outside the box.
        let (lo, hi) = ([10, 12, 8], [19, 21, 14]);
        let c = |i: [usize; 3]| {
            Vec3::new(
                cell_centre(i[0], G),
                cell_centre(i[1], G),
                cell_centre(i[2], G),
            )
        };
        let mut m = Mesh::new();
        let p = m.add_part([1.0; 3]);
        aabb(&mut m, p, c(lo), c(hi));
        let occ = voxelize_with(&m, G, 0.0);
        for z in 0..G {
            for y in 0..G {
                for x in 0..G {
                    let i = [x, y, z];
                    let inside = (0..3).all(|k| i[k] > lo[k] && i[k] < hi[k]);
                    let outside = (0..3).any(|k| i[k] < lo[k] || i[k] > hi[k]);
                    let o = occ[flat(i, G)];
                    assert!(!(inside && o == 0.0), "inside cell {i:?} empty");
                    assert!(!(outside && o == 1.0), "outside cell {i:?} occupied");
                }
            }
        }
        // With the surface test every boundary cell is occupied too.
        let n = voxelize(&m, G).iter().filter(|&&v| v == 1.0).count();
        assert_eq!(n, 10 * 10 * 7);
    }
}
