//! The triangle mesh every part of the data pipeline shares: the procedural generators and the
//! mesh loaders make one, the voxelizer and the renderer read it.
//!
//! Triangles are counter-clockwise seen from outside (outward normals by the right-hand rule);
//! each triangle belongs to a *part* (seat, leg, wheel, ...) with its own albedo, so the
//! renderer can colour parts differently. Positions are in the shape frame of
//! [`mvc_infer::geometry`] (y up, the front facing +z) once [`Mesh::normalize`] has run.

use anyhow::{Result, bail};
use mvc_infer::geometry::{Mat3, Vec3};

/// A triangle mesh with per-part albedo.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Vertex indices of each triangle, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// The part of each triangle (an index into `part_albedo`), one per triangle.
    pub triangle_parts: Vec<u16>,
    /// Linear RGB albedo in [0, 1] of each part.
    pub part_albedo: Vec<[f32; 3]>,
}

/// `v / |v|`, or zero for a zero vector.
pub fn unit(v: Vec3) -> Vec3 {
    let n = v.norm();
    if n > 0.0 { v * (1.0 / n) } else { Vec3::ZERO }
}

impl Mesh {
    /// An empty mesh.
    pub fn new() -> Mesh {
        Mesh::default()
    }

    /// Adds a part with the given albedo and returns its index.
    pub fn add_part(&mut self, albedo: [f32; 3]) -> u16 {
        self.part_albedo.push(albedo);
        (self.part_albedo.len() - 1) as u16
    }

    /// Adds a vertex and returns its index.
    pub fn push_vertex(&mut self, p: Vec3) -> u32 {
        self.positions.push(p);
        (self.positions.len() - 1) as u32
    }

    /// Adds a triangle of `part` (vertex indices counter-clockwise seen from outside).
    pub fn push_triangle(&mut self, part: u16, tri: [u32; 3]) {
        self.triangles.push(tri);
        self.triangle_parts.push(part);
    }

    /// Appends another mesh, keeping its parts as new parts of this one.
    pub fn append(&mut self, other: &Mesh) {
        let v0 = self.positions.len() as u32;
        let p0 = self.part_albedo.len() as u16;
        self.positions.extend_from_slice(&other.positions);
        self.part_albedo.extend_from_slice(&other.part_albedo);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + v0)));
        self.triangle_parts
            .extend(other.triangle_parts.iter().map(|p| p + p0));
    }

    /// The three corners of triangle `i`.
    pub fn corners(&self, i: usize) -> [Vec3; 3] {
        self.triangles[i].map(|v| self.positions[v as usize])
    }

    /// The axis-aligned bounding box `(min, max)` of the vertices used by some triangle, or
    /// `None` for a mesh without triangles.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self
            .triangles
            .iter()
            .flatten()
            .map(|&i| self.positions[i as usize]);
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| {
            (
                Vec3::new(lo.x.min(p.x), lo.y.min(p.y), lo.z.min(p.z)),
                Vec3::new(hi.x.max(p.x), hi.y.max(p.y), hi.z.max(p.z)),
            )
        }))
    }

    /// Applies `f` to every vertex.
    pub fn map_positions(&mut self, f: impl Fn(Vec3) -> Vec3) {
        self.positions.iter_mut().for_each(|p| *p = f(*p));
    }

    /// Rotates every vertex by `r` (`p -> r p`).
    pub fn rotate(&mut self, r: &Mat3) {
        self.map_positions(|p| r.mul_vec(p));
    }

    /// Checks the mesh: at least one triangle, indices in range, finite positions, one part
    /// per triangle and an albedo for every part.
    ///
    /// # Errors
    /// A message saying what is wrong (the caller adds the file name).
    pub fn validate(&self) -> Result<()> {
        if self.triangles.is_empty() {
            bail!("the mesh has no triangles");
        }
        let n = self.positions.len();
        if let Some((i, t)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&v| v as usize >= n))
        {
            bail!("triangle {i} refers to vertex {t:?}, but there are only {n} vertices");
        }
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            bail!("vertex {i} is not finite");
        }
        if self.triangle_parts.len() != self.triangles.len() {
            bail!(
                "{} part indices for {} triangles",
                self.triangle_parts.len(),
                self.triangles.len()
            );
        }
        if self
            .triangle_parts
            .iter()
            .any(|&p| p as usize >= self.part_albedo.len())
        {
            bail!("a triangle refers to a part without an albedo");
        }
        Ok(())
    }

    /// Normalises ShapeNet-style: moves the bounding-box centre to the origin and scales the
    /// bounding-box diagonal to 2, so the object fits in the unit sphere and in [-1, 1]^3.
    ///
    /// # Errors
    /// When the mesh is invalid ([`Mesh::validate`]) or all its vertices coincide.
    pub fn normalize(&mut self) -> Result<()> {
        self.validate()?;
        let Some((lo, hi)) = self.bounds() else {
            bail!("the mesh has no triangles");
        };
        let diagonal = (hi - lo).norm();
        if !(diagonal > 0.0 && diagonal.is_finite()) {
            bail!("the mesh is degenerate (its bounding box has diagonal {diagonal})");
        }
        let centre = (lo + hi) * 0.5;
        let s = 2.0 / diagonal;
        self.map_positions(|p| (p - centre) * s);
        Ok(())
    }

    /// The signed volume enclosed (positive for closed meshes with outward normals).
    pub fn signed_volume(&self) -> f32 {
        (0..self.triangles.len())
            .map(|i| {
                let [a, b, c] = self.corners(i);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> Mesh {
        let mut m = Mesh::new();
        let p = m.add_part([1.0, 0.0, 0.0]);
        for v in [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(3.0, 0.0, 0.0),
            Vec3::new(0.0, 3.0, 0.0),
            Vec3::new(0.0, 0.0, 3.0),
        ] {
            m.push_vertex(v);
        }
        for t in [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]] {
            m.push_triangle(p, t);
        }
        m
    }

    #[test]
    fn normalize_centres_and_scales() {
        let mut m = tetra();
        assert!((m.signed_volume() - 4.5).abs() < 1e-4);
        m.normalize().unwrap();
        let (lo, hi) = m.bounds().unwrap();
        assert!(((hi - lo).norm() - 2.0).abs() < 1e-5);
        assert!((lo + hi).norm() < 1e-5);
        assert!(m.signed_volume() > 0.0);
    }

    #[test]
    fn bad_meshes_are_errors() {
        let mut m = tetra();
        m.triangles[1] = [0, 1, 9];
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("triangle 1") && e.contains("4 vertices"), "{e}");
        let mut flat = tetra();
        flat.map_positions(|_| Vec3::new(1.0, 1.0, 1.0));
        assert!(flat.normalize().is_err());
        assert!(Mesh::new().normalize().is_err());
    }

    #[test]
    fn append_keeps_parts() {
        let mut a = tetra();
        a.append(&tetra());
        assert_eq!(a.part_albedo.len(), 2);
        assert_eq!(a.triangles[4], [4, 6, 5]);
        assert_eq!(a.triangle_parts[4], 1);
        a.validate().unwrap();
    }
}
