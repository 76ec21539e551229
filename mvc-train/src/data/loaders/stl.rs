//! STL meshes (ASCII or binary), read with `stl_io`, which merges the repeated corners into
//! shared vertices. One part.

use std::io::Cursor;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use mvc_infer::geometry::Vec3;

use super::obj::default_albedo;
use crate::data::mesh::Mesh;

/// The header of a binary STL file: 80 bytes of text, then the triangle count (u32).
pub const BINARY_HEADER_BYTES: usize = 84;
/// The bytes of one triangle of a binary STL file (normal, 3 corners, attribute count).
pub const BINARY_TRIANGLE_BYTES: usize = 50;

/// Checks a binary STL's triangle count against the file's length before any triangle is
/// read (an ASCII file, starting with `solid `, has no count to check).
fn check_binary_count(bytes: &[u8], path: &Path) -> Result<()> {
    if bytes.starts_with(b"solid ") {
        return Ok(());
    }
    let Some(count) = bytes.get(80..BINARY_HEADER_BYTES) else {
        bail!(
            "{}: STL: a binary STL starts with an {BINARY_HEADER_BYTES}-byte header, but the file has {} bytes (and an ASCII one with \"solid \")",
            path.display(),
            bytes.len()
        );
    };
    let count = u32::from_le_bytes([count[0], count[1], count[2], count[3]]) as usize;
    let most = (bytes.len() - BINARY_HEADER_BYTES) / BINARY_TRIANGLE_BYTES;
    if count > most {
        bail!(
            "{}: STL: the header claims {count} triangles, but the file's {} bytes hold at most {most} ({BINARY_TRIANGLE_BYTES} bytes each after the {BINARY_HEADER_BYTES}-byte header)",
            path.display(),
            bytes.len()
        );
    }
    Ok(())
}

/// Parses STL bytes; `path` names the source in errors.
///
/// # Errors
/// An error naming the file when it is not valid STL, or when a binary file's triangle count
/// is more than its length holds.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh> {
    check_binary_count(bytes, path)?;
    let stl = stl_io::read_stl(&mut Cursor::new(bytes))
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

/// Reads an STL file.
///
/// # Errors
/// As [`parse`], or when the file cannot be read.
pub fn read(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    parse(&bytes, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A binary STL of `n` copies of one triangle, announcing `claimed` triangles.
    fn binary(n: usize, claimed: u32) -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b.extend(claimed.to_le_bytes());
        for _ in 0..n {
            for v in [
                0.0f32, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ] {
                b.extend(v.to_le_bytes());
            }
            b.extend([0, 0]);
        }
        b
    }

    /// The triangle count of a binary file is checked against its length, and the error says
    /// the bound (it said "failed to fill whole buffer").
    #[test]
    fn binary_counts_beyond_the_file_length_are_refused() {
        let ok = binary(2, 2);
        assert_eq!(parse(&ok, Path::new("ok.stl")).unwrap().positions.len(), 3);
        let e = parse(&binary(2, u32::MAX), Path::new("huge.stl"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("huge.stl") && e.contains("4294967295 triangles") && e.contains("at most 2"),
            "{e}"
        );
        let e = parse(&[0u8; 30], Path::new("short.stl"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("short.stl") && e.contains("84-byte header"),
            "{e}"
        );
    }
}
