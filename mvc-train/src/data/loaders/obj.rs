//! Wavefront OBJ meshes, read with `tobj` (polygons triangulated as fans). Each object or group
//! becomes a part; its albedo is the diffuse colour (`Kd`) of its material when the `.mtl` file
//! is there, else a grey of the part's index, so parts stay distinguishable.

use std::path::Path;

use anyhow::{Result, anyhow};
use mvc_infer::geometry::Vec3;

use crate::data::mesh::Mesh;

/// A grey level per part for meshes without materials.
pub(crate) fn default_albedo(part: usize) -> [f32; 3] {
    const GREYS: [f32; 4] = [0.72, 0.6, 0.8, 0.5];
    [GREYS[part % GREYS.len()]; 3]
}

/// Reads an OBJ file.
///
/// # Errors
/// An error naming the file: unreadable, malformed, or a face index out of range.
pub fn read(path: &Path) -> Result<Mesh> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, materials) =
        tobj::load_obj(path, &opts).map_err(|e| anyhow!("{}: OBJ: {e}", path.display()))?;
    let materials = materials.unwrap_or_default();
    let mut mesh = Mesh::new();
    for model in &models {
        let m = &model.mesh;
        if m.indices.is_empty() {
            continue;
        }
        let albedo = m
            .material_id
            .and_then(|i| materials.get(i))
            .and_then(|mat| mat.diffuse)
            .map(|d| d.map(|c| c.clamp(0.02, 1.0)))
            .unwrap_or_else(|| default_albedo(mesh.part_albedo.len()));
        let part = mesh.add_part(albedo);
        let base = mesh.positions.len() as u32;
        mesh.positions.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        for t in m.indices.chunks_exact(3) {
            mesh.push_triangle(part, [base + t[0], base + t[1], base + t[2]]);
        }
    }
    mesh.validate()
        .map_err(|e| anyhow!("{}: OBJ: {e}", path.display()))?;
    Ok(mesh)
}
