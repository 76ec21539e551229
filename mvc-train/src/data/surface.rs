//! The surface part of the voxelizer ([`crate::data::voxelize`]): the cells whose box around the
//! centre meets a triangle, by the separating-axis test of a triangle against a box.

use mvc_infer::geometry::Vec3;

use super::mesh::Mesh;
use super::voxelize::{cell_centre, flat};

/// Sets the cells whose cube meets a triangle.
pub(crate) fn mark_surface(mesh: &Mesh, g: usize, margin: f32, occ: &mut [f32]) {
    let h = 2.0 / (g - 1) as f32;
    let half = Vec3::new(h * margin, h * margin, h * margin);
    for t in 0..mesh.triangles.len() {
        let tri = mesh.corners(t);
        let mut lo = [usize::MAX; 3];
        let mut hi = [0usize; 3];
        let mut outside = false;
        for k in 0..3 {
            let vals = tri.map(|v| v.to_array()[k]);
            let mn = vals.iter().copied().fold(f32::MAX, f32::min);
            let mx = vals.iter().copied().fold(f32::MIN, f32::max);
            let a = ((mn + 1.0) / h - margin).ceil().max(0.0);
            let b = ((mx + 1.0) / h + margin).floor().min((g - 1) as f32);
            if a > b || a.is_nan() || b.is_nan() {
                outside = true;
                break;
            }
            lo[k] = a as usize;
            hi[k] = b as usize;
        }
        if outside {
            continue;
        }
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    let c = Vec3::new(cell_centre(x, g), cell_centre(y, g), cell_centre(z, g));
                    if triangle_meets_box(tri.map(|v| v - c), half) {
                        occ[flat([x, y, z], g)] = 1.0;
                    }
                }
            }
        }
    }
}

/// Whether the triangle `v` meets the box `[-half, half]` (separating axis test: the box's 3
/// axes, the triangle's normal and the 9 edge-axis cross products).
pub fn triangle_meets_box(v: [Vec3; 3], half: Vec3) -> bool {
    for (k, hk) in half.to_array().into_iter().enumerate() {
        let vals = v.map(|p| p.to_array()[k]);
        if vals.iter().all(|&x| x > hk) || vals.iter().all(|&x| x < -hk) {
            return false;
        }
    }
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let n = e[0].cross(e[1]);
    let radius = |a: Vec3| half.x * a.x.abs() + half.y * a.y.abs() + half.z * a.z.abs();
    if v[0].dot(n).abs() > radius(n) {
        return false;
    }
    let axes = [
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    for edge in e {
        for ax in axes {
            let a = ax.cross(edge);
            let p = v.map(|x| x.dot(a));
            let (mn, mx) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
            let r = radius(a);
            if mn > r || mx < -r {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_overlap_separates() {
        let half = Vec3::new(0.5, 0.5, 0.5);
        let t = |a: [f32; 3], b: [f32; 3], c: [f32; 3]| {
            [
                Vec3::from_array(a),
                Vec3::from_array(b),
                Vec3::from_array(c),
            ]
        };
        assert!(triangle_meets_box(
            t([0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]),
            half
        ));
        assert!(!triangle_meets_box(
            t([0.7, 0.7, 0.0], [2.0, 0.7, 0.0], [0.7, 2.0, 0.0]),
            half
        ));
        // Crosses the box's bounding planes but misses it along a diagonal.
        assert!(!triangle_meets_box(
            t([1.3, -0.2, 0.0], [-0.2, 1.3, 0.0], [1.3, 1.3, 0.0]),
            half
        ));
        assert!(triangle_meets_box(
            t([-2.0, -2.0, 0.3], [2.0, -2.0, 0.3], [0.0, 3.0, 0.3]),
            half
        ));
    }
}
