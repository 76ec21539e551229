//! STL meshes (ASCII or binary), read with `stl_io`, which merges the repeated corners into
//! shared vertices. One part.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use anyhow::{Context, Result, anyhow};
use mvc_infer::geometry::Vec3;

use super::obj::default_albedo;
use crate::data::mesh::Mesh;

/// Reads an STL file.
///
/// # Errors
/// An error naming the file when it cannot be read or is not valid STL.
pub fn read(path: &Path) -> Result<Mesh> {
    let file = File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let stl = stl_io::read_stl(&mut BufReader::new(file))
        .map_err(|e| anyhow!("{}: STL: {e}", path.display()))?;
    let mut mesh = Mesh::new();
    let part = mesh.add_part(default_albedo(0));
    mesh.positions = stl
        .vertices
        .iter()
        .map(|v| Vec3::new(v[0], v[1], v[2]))
        .collect();
    for f in &stl.faces {
        let t = f.vertices;
        mesh.push_triangle(part, [t[0] as u32, t[1] as u32, t[2] as u32]);
    }
    mesh.validate()
        .map_err(|e| anyhow!("{}: STL: {e}", path.display()))?;
    Ok(mesh)
}
