//! A z-buffer rasterizer with the camera model of [`mvc_infer::geometry`]: the depth and mask
//! observations sampled exactly at pixel centres, and anti-aliased, shaded RGB.
//!
//! - **Depth and mask** (32 x 32 with [`Intrinsics::DEFAULT`]): pixel `(u, v)` is sampled on
//!   the ray through its centre, [`Intrinsics::ray`]; the depth is the camera-frame z of the
//!   nearest surface on that ray (perspective-correct: `1/z` is interpolated linearly in the
//!   image, which is exact for a plane), or the background depth where the ray hits nothing;
//!   the mask is 1 where it hits, 0 elsewhere. So these images are exactly what the
//!   consistency loss's rays see.
//! - **RGB** (64 x 64, the same camera at twice the resolution): drawn at `supersample` times
//!   the resolution and box-filtered, Lambertian shading of the flat triangle normal (two
//!   sided) with an ambient term and one directional light, per-part albedo, composited on
//!   white.
//!
//! Triangles with a vertex closer than [`NEAR`] to the camera plane are skipped (the objects sit
//! about 4 units away, so this never happens in the datasets).

use mvc_infer::geometry::{Intrinsics, Pose, Vec3};

use super::mesh::{Mesh, unit};

/// The nearest camera-frame depth drawn.
pub const NEAR: f32 = 0.05;

/// One directional light plus ambient light, in the camera frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Unit vector from the surface toward the light, camera frame (x right, y down, z forward).
    pub direction: Vec3,
    /// Ambient intensity.
    pub ambient: f32,
    /// Directional intensity.
    pub diffuse: f32,
}

/// The z-buffer of one image: nearest depth and triangle per pixel centre.
struct ZBuffer {
    /// `(H, W)` camera-frame depth of the nearest hit, `f32::INFINITY` where none.
    depth: Vec<f32>,
    /// `(H, W)` index of the nearest triangle, `u32::MAX` where none.
    triangle: Vec<u32>,
}

/// Rasterizes `mesh` seen from `pose` with camera `k`, sampling every pixel at its centre.
fn rasterize(mesh: &Mesh, pose: &Pose, k: &Intrinsics) -> ZBuffer {
    let (w, h) = (k.width, k.height);
    let mut zb = ZBuffer {
        depth: vec![f32::INFINITY; w * h],
        triangle: vec![u32::MAX; w * h],
    };
    let rt = pose.rotation.to_matrix().transpose();
    let cam: Vec<Vec3> = mesh
        .positions
        .iter()
        .map(|&p| rt.mul_vec(p) + pose.translation)
        .collect();
    for (ti, tri) in mesh.triangles.iter().enumerate() {
        let p = tri.map(|i| cam[i as usize]);
        if p.iter().any(|v| v.z <= NEAR || v.z.is_nan()) {
            continue;
        }
        let s = p.map(|v| [k.fu * v.x / v.z + k.u0, k.fv * v.y / v.z + k.v0]);
        let area =
            (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let inv_z = p.map(|v| 1.0 / v.z);
        let (min_x, max_x) = (
            s[0][0].min(s[1][0]).min(s[2][0]),
            s[0][0].max(s[1][0]).max(s[2][0]),
        );
        let (min_y, max_y) = (
            s[0][1].min(s[1][1]).min(s[2][1]),
            s[0][1].max(s[1][1]).max(s[2][1]),
        );
        let u0 = (min_x - 0.5).ceil().max(0.0);
        let u1 = (max_x - 0.5).floor().min(w as f32 - 1.0);
        let v0 = (min_y - 0.5).ceil().max(0.0);
        let v1 = (max_y - 0.5).floor().min(h as f32 - 1.0);
        if u0 > u1 || v0 > v1 {
            continue;
        }
        let inv_area = 1.0 / area;
        let edge = |a: [f32; 2], b: [f32; 2], x: f32, y: f32| {
            (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])
        };
        for v in v0 as usize..=v1 as usize {
            let y = v as f32 + 0.5;
            for u in u0 as usize..=u1 as usize {
                let x = u as f32 + 0.5;
                let b0 = edge(s[1], s[2], x, y) * inv_area;
                let b1 = edge(s[2], s[0], x, y) * inv_area;
                let b2 = edge(s[0], s[1], x, y) * inv_area;
                if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                    continue;
                }
                let z = 1.0 / (b0 * inv_z[0] + b1 * inv_z[1] + b2 * inv_z[2]);
                let i = v * w + u;
                if z < zb.depth[i] {
                    zb.depth[i] = z;
                    zb.triangle[i] = ti as u32;
                }
            }
        }
    }
    zb
}

/// The depth (camera-frame z, `background` where nothing is hit) and mask (1 object, 0
/// background) images of `mesh` from `pose`, one value per pixel of `k`, row-major.
pub fn depth_and_mask(
    mesh: &Mesh,
    pose: &Pose,
    k: &Intrinsics,
    background: f32,
) -> (Vec<f32>, Vec<f32>) {
    let zb = rasterize(mesh, pose, k);
    let mask: Vec<f32> = zb
        .triangle
        .iter()
        .map(|&t| f32::from(u8::from(t != u32::MAX)))
        .collect();
    let depth = zb
        .depth
        .iter()
        .map(|&d| if d.is_finite() { d } else { background })
        .collect();
    (depth, mask)
}

/// The mask of `mesh` from `pose` as the fraction of each pixel of `k` the object covers,
/// estimated on `n x n` sub-pixel samples (the point-sampled mask of [`depth_and_mask`] when
/// `n` is 1): a part thinner than a pixel gets a fraction instead of 0 or 1.
pub fn coverage_mask(mesh: &Mesh, pose: &Pose, k: &Intrinsics, n: usize) -> Vec<f32> {
    let n = n.max(1);
    let fine = rasterize(mesh, pose, &k.scaled(n as f32));
    let (w, fw) = (k.width, k.width * n);
    let mut mask = vec![0.0f32; k.width * k.height];
    for (i, &t) in fine.triangle.iter().enumerate() {
        if t != u32::MAX {
            let (fx, fy) = (i % fw, i / fw);
            mask[(fy / n) * w + fx / n] += 1.0;
        }
    }
    let per = 1.0 / (n * n) as f32;
    mask.iter_mut().for_each(|m| *m *= per);
    mask
}

/// The RGB image of `mesh` from `pose` with camera `k` (`k.width * k.height * 3` bytes, rows top
/// to bottom, RGB interleaved), drawn at `supersample` times the resolution and averaged.
pub fn rgb(mesh: &Mesh, pose: &Pose, k: &Intrinsics, light: &Light, supersample: usize) -> Vec<u8> {
    let ss = supersample.max(1);
    let big = k.scaled(ss as f32);
    let zb = rasterize(mesh, pose, &big);
    // Each triangle's shaded colour.
    let rt = pose.rotation.to_matrix().transpose();
    let colours: Vec<[f32; 3]> = (0..mesh.triangles.len())
        .map(|t| {
            let c = mesh.corners(t).map(|p| rt.mul_vec(p) + pose.translation);
            let mut n = unit((c[1] - c[0]).cross(c[2] - c[0]));
            // Two-sided: the normal facing the camera.
            if n.dot(c[0]) > 0.0 {
                n = -n;
            }
            let shade = light.ambient + light.diffuse * n.dot(light.direction).max(0.0);
            let albedo = mesh
                .part_albedo
                .get(usize::from(
                    mesh.triangle_parts.get(t).copied().unwrap_or(0),
                ))
                .copied()
                .unwrap_or([0.7; 3]);
            albedo.map(|a| a * shade)
        })
        .collect();
    let (w, h) = (k.width, k.height);
    let mut out = vec![0u8; w * h * 3];
    let weight = 1.0 / (ss * ss) as f32;
    for v in 0..h {
        for u in 0..w {
            let mut acc = [0.0f32; 3];
            for dv in 0..ss {
                for du in 0..ss {
                    let t = zb.triangle[(v * ss + dv) * big.width + u * ss + du];
                    let c = colours.get(t as usize).copied().unwrap_or([1.0; 3]);
                    for (a, c) in acc.iter_mut().zip(c) {
                        *a += c;
                    }
                }
            }
            for (ch, a) in acc.iter().enumerate() {
                out[(v * w + u) * 3 + ch] = (a * weight * 255.0).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::primitives::aabb;
    use mvc_infer::consistency::DEFAULT_BACKGROUND_DEPTH;

    fn slab() -> Mesh {
        let mut m = Mesh::new();
        let p = m.add_part([0.8, 0.2, 0.2]);
        aabb(
            &mut m,
            p,
            Vec3::new(-0.6, -0.5, -0.3),
            Vec3::new(0.6, 0.5, 0.3),
        );
        m
    }

    #[test]
    fn depth_is_the_ray_plane_intersection_at_pixel_centres() {
        let m = slab();
        let pose = Pose::look_at(0.4, 0.25, 4.0);
        let k = Intrinsics::DEFAULT;
        let (depth, mask) = depth_and_mask(&m, &pose, &k, DEFAULT_BACKGROUND_DEPTH);
        let r = pose.rotation.to_matrix();
        let origin = pose.camera_centre();
        let mut hits = 0;
        for v in 0..k.height {
            for u in 0..k.width {
                // Slab method on the pixel-centre ray, in the shape frame.
                let dir = r.mul_vec(k.ray(u, v));
                let (o, d) = (origin.to_array(), dir.to_array());
                let (lo, hi) = ([-0.6, -0.5, -0.3], [0.6, 0.5, 0.3]);
                let (mut t0, mut t1) = (0.0f32, f32::MAX);
                for a in 0..3 {
                    let (ta, tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
                let i = v * k.width + u;
                if t0 < t1 - 1e-4 {
                    hits += 1;
                    assert_eq!(mask[i], 1.0, "pixel {u},{v}");
                    // dir has unit camera z, so the ray parameter is the depth.
                    assert!(
                        (depth[i] - t0).abs() < 1e-4,
                        "pixel {u},{v}: {} vs {t0}",
                        depth[i]
                    );
                } else if t0 > t1 + 1e-4 {
                    assert_eq!(mask[i], 0.0);
                    assert_eq!(depth[i], DEFAULT_BACKGROUND_DEPTH);
                }
            }
        }
        assert!(hits > 100, "{hits}");
    }

    #[test]
    fn coverage_masks_are_fractions_that_agree_with_the_point_mask() {
        let m = slab();
        let pose = Pose::look_at(0.7, 0.3, 4.0);
        let k = Intrinsics::DEFAULT;
        let (_, point) = depth_and_mask(&m, &pose, &k, DEFAULT_BACKGROUND_DEPTH);
        assert_eq!(coverage_mask(&m, &pose, &k, 1), point);
        let soft = coverage_mask(&m, &pose, &k, 4);
        let partial = soft.iter().filter(|&&c| c > 0.0 && c < 1.0).count();
        // The slab's edges cross pixels: some are partly covered, by sixteenths.
        assert!(partial > 10, "{partial}");
        assert!(
            soft.iter()
                .all(|&c| (c * 16.0 - (c * 16.0).round()).abs() < 1e-4)
        );
        // The covered area agrees with the point-sampled one to within the edge pixels.
        let (a, b) = (soft.iter().sum::<f32>(), point.iter().sum::<f32>());
        assert!((a - b).abs() < partial as f32, "{a} vs {b}");
        // Pixels wholly covered or wholly missed are so at their centres too (the slab's
        // image is convex and larger than a pixel).
        for (i, (&c, &p)) in soft.iter().zip(&point).enumerate() {
            if c == 1.0 || c == 0.0 {
                assert_eq!(c, p, "pixel {i}");
            }
        }
    }

    #[test]
    fn rgb_is_shaded_antialiased_and_on_white() {
        let m = slab();
        let pose = Pose::look_at(0.7, 0.3, 4.0);
        let k = Intrinsics::DEFAULT.scaled(2.0);
        let light = Light {
            direction: unit(Vec3::new(0.3, -0.5, -1.0)),
            ambient: 0.3,
            diffuse: 0.7,
        };
        let img = rgb(&m, &pose, &k, &light, 4);
        assert_eq!(img.len(), 64 * 64 * 3);
        assert_eq!(&img[..3], &[255, 255, 255], "corner is background");
        let px = |u: usize, v: usize| &img[(v * 64 + u) * 3..(v * 64 + u) * 3 + 3];
        let centre = px(32, 32);
        assert!(
            centre[0] > centre[1] && centre[0] > centre[2],
            "red albedo: {centre:?}"
        );
        // Partly covered edge pixels blend with the white background.
        let (_, mask) = depth_and_mask(&m, &pose, &k, 20.0);
        let blended = (0..64 * 64)
            .filter(|&i| mask[i] == 0.0 && img[i * 3 + 1] < 250 && img[i * 3 + 1] > 60)
            .count();
        assert!(blended > 10, "{blended}");
        // Faces at different angles to the light get different shades.
        let mut shades: Vec<u8> = (0..64 * 64)
            .filter(|&i| mask[i] == 1.0)
            .map(|i| img[i * 3])
            .collect();
        shades.sort_unstable();
        shades.dedup();
        assert!(shades.len() >= 2);
    }
}
