//! Wavefront OBJ meshes, read with `tobj` (polygons triangulated as fans). Each object or group
//! becomes a part; its albedo is the diffuse colour (`Kd`) of its material when the `.mtl` file
//! is there, else a grey of the part's index, so parts stay distinguishable.

use std::fs;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use mvc_infer::geometry::Vec3;

use crate::data::mesh::Mesh;

/// A grey level per part for meshes without materials.
pub(crate) fn default_albedo(part: usize) -> [f32; 3] {
    const GREYS: [f32; 4] = [0.72, 0.6, 0.8, 0.5];
    [GREYS[part % GREYS.len()]; 3]
}

/// Reads an OBJ file, and its `.mtl` materials (named relative to the file) when they are there.
///
/// # Errors
/// An error naming the file: unreadable, malformed, or a face index out of range.
pub fn read(path: &Path) -> Result<Mesh> {
    let bytes = fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    parse_with(&bytes, path, |mtl| tobj::load_mtl(dir.join(mtl)))
}

/// Parses an OBJ file held in memory; `path` names it in errors. Materials are not loaded
/// (there is no folder to find the `.mtl` in), so each part gets the grey of its index.
///
/// # Errors
/// As [`read`].
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh> {
    parse_with(bytes, path, |_| Err(tobj::LoadError::OpenFileFailed))
}

/// Checks every face index of an OBJ text before `tobj` sees it: an index must be a number
/// between 1 and the count of its kind (`v`, `vt`, `vn`) in the file, or a relative index
/// between -1 and minus the count read so far. `tobj` 4 computes `2 * index + 1` and
/// `3 * index + 2` on unchecked indices, which overflows (a panic in debug builds, a wrong
/// vertex in release) on a normal index such as 7000000000000000000, or on a relative index
/// reaching before the first texture coordinate or normal (`-5` after one).
fn check_face_indices(text: &str, path: &Path) -> Result<()> {
    let mut totals = [0usize; 3];
    for line in text.lines() {
        match line.split_whitespace().next() {
            Some("v") => totals[0] += 1,
            Some("vt") => totals[1] += 1,
            Some("vn") => totals[2] += 1,
            _ => {}
        }
    }
    let mut seen = [0usize; 3];
    for (n, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => seen[0] += 1,
            Some("vt") => seen[1] += 1,
            Some("vn") => seen[2] += 1,
            Some("f" | "l" | "p") => {
                for word in words {
                    for (kind, index) in word.split('/').enumerate().take(3) {
                        if index.is_empty() {
                            continue;
                        }
                        let ok = match index.parse::<i64>() {
                            Ok(i) if i > 0 => i.unsigned_abs() <= totals[kind] as u64,
                            Ok(i) if i < 0 => i.unsigned_abs() <= seen[kind] as u64,
                            _ => false,
                        };
                        if !ok {
                            let name = ["vertex", "texture coordinate", "normal"][kind];
                            bail!(
                                "{}: OBJ line {}: {name} index '{index}' is out of range (the file has {} before this line, {} in all)",
                                path.display(),
                                n + 1,
                                seen[kind],
                                totals[kind]
                            );
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

fn parse_with(
    bytes: &[u8],
    path: &Path,
    materials: impl Fn(&Path) -> tobj::MTLLoadResult,
) -> Result<Mesh> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| anyhow!("{}: OBJ: not UTF-8 text ({e})", path.display()))?;
    check_face_indices(text, path)?;
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, materials) = tobj::load_obj_buf(&mut text.as_bytes(), &opts, materials)
        .map_err(|e| anyhow!("{}: OBJ: {e}", path.display()))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    const TRIANGLE: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";

    #[test]
    fn hostile_face_indices_are_errors_not_overflows() {
        // The first three overflowed inside tobj (a panic in debug builds) before the check.
        for (face, kind) in [
            ("f 1//7000000000000000000 2//1 3//1", "normal"),
            ("f 1/-5 2/1 3/1", "texture coordinate"),
            ("f 1//-9 2//1 3//1", "normal"),
            ("f 1/4611686018427387905 2/1 3/1", "texture coordinate"),
            ("f 1 2 -4", "vertex"),
            ("f 0 1 2", "vertex"),
            ("f 1 2 99999999999999999999", "vertex"),
        ] {
            let text = format!("{TRIANGLE}{face}\n");
            let e = parse(text.as_bytes(), Path::new("x.obj")).unwrap_err();
            let msg = format!("{e:#}");
            assert!(
                msg.contains("x.obj: OBJ line 6") && msg.contains(&format!("{kind} index")),
                "{face}: {msg}"
            );
        }
    }

    #[test]
    fn absolute_and_relative_faces_load() {
        for face in [
            "f 1/1/1 2/1/1 3/1/1",
            "f -3/-1/-1 -2/-1/-1 -1/-1/-1",
            "f 1 2 3",
        ] {
            let text = format!("{TRIANGLE}{face}\n");
            let mesh = parse(text.as_bytes(), Path::new("x.obj")).unwrap();
            assert_eq!(
                (mesh.positions.len(), mesh.triangles.len()),
                (3, 1),
                "{face}"
            );
        }
        let e = parse(b"v 0 0 \xff\n", Path::new("x.obj")).unwrap_err();
        assert!(format!("{e:#}").contains("not UTF-8"));
    }
}
