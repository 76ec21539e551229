//! Object File Format (`.off`, also `COFF`/`NOFF` headers): a header line, the counts
//! `vertices faces edges`, the vertices (extra columns such as colours ignored), then faces as
//! `n i_1 ... i_n [colour]`, triangulated as fans. `#` starts a comment.

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use mvc_infer::geometry::Vec3;

use super::obj::default_albedo;
use crate::data::mesh::Mesh;

/// The fewest bytes a vertex line of an OFF file takes (`0 0 0` and its line end).
pub const MIN_VERTEX_BYTES: usize = 6;
/// The fewest bytes a face line of an OFF file takes (`3 0 1 2` and its line end).
pub const MIN_FACE_BYTES: usize = 8;

/// Parses OFF text; `path` names the source in errors.
///
/// # Errors
/// An error naming the file and line: a missing header, bad counts (among them counts more
/// than the text's length can hold, checked before anything is allocated), a malformed
/// vertex or face, or a face index out of range.
pub fn parse(text: &str, path: &Path) -> Result<Mesh> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let (n, header) = lines
        .next()
        .ok_or_else(|| anyhow!("{}: OFF: the file is empty", path.display()))?;
    let mut tokens: Vec<&str> = header.split_whitespace().collect();
    let first = tokens.first().copied().unwrap_or("");
    if !first.ends_with("OFF") {
        bail!(
            "{}: line {n}: expected an OFF header, found '{first}'",
            path.display()
        );
    }
    tokens.remove(0);
    let counts_line = if tokens.is_empty() {
        let (n, l) = lines
            .next()
            .ok_or_else(|| anyhow!("{}: OFF: no counts line", path.display()))?;
        (n, l.split_whitespace().collect::<Vec<_>>())
    } else {
        (n, tokens)
    };
    let parse_count = |s: Option<&&str>| -> Result<usize> {
        s.ok_or_else(|| anyhow!("missing"))?
            .parse::<usize>()
            .map_err(|e| anyhow!("{e}"))
    };
    let nv = parse_count(counts_line.1.first()).with_context(|| {
        format!(
            "{}: line {}: bad vertex count",
            path.display(),
            counts_line.0
        )
    })?;
    let nf = parse_count(counts_line.1.get(1))
        .with_context(|| format!("{}: line {}: bad face count", path.display(), counts_line.0))?;
    // Bound the counts by what the file can hold before reserving anything: a vertex takes at
    // least 6 bytes ("0 0 0" and its line end), a face at least 8 ("3 0 1 2" and its line
    // end; the last line may lack its end).
    let needed = nv.checked_mul(MIN_VERTEX_BYTES).and_then(|v| {
        nf.checked_mul(MIN_FACE_BYTES)
            .and_then(|f| v.checked_add(f))
    });
    if needed.is_none_or(|b| b > text.len() + 1) {
        bail!(
            "{}: line {}: the header claims {nv} vertices and {nf} faces, more than the file's {} bytes can hold (a vertex takes at least {MIN_VERTEX_BYTES} bytes, a face {MIN_FACE_BYTES})",
            path.display(),
            counts_line.0,
            text.len()
        );
    }
    let mut mesh = Mesh::new();
    let part = mesh.add_part(default_albedo(0));
    mesh.positions.reserve(nv);
    for _ in 0..nv {
        let (n, l) = lines.next().ok_or_else(|| {
            anyhow!(
                "{}: OFF: the file ends before vertex {} of {nv}",
                path.display(),
                mesh.positions.len()
            )
        })?;
        let v: Vec<f32> = l
            .split_whitespace()
            .take(3)
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow!("{}: line {n}: bad vertex: {e}", path.display()))?;
        if v.len() < 3 {
            bail!("{}: line {n}: a vertex needs 3 coordinates", path.display());
        }
        mesh.push_vertex(Vec3::new(v[0], v[1], v[2]));
    }
    for f in 0..nf {
        let (n, l) = lines.next().ok_or_else(|| {
            anyhow!(
                "{}: OFF: the file ends before face {f} of {nf}",
                path.display()
            )
        })?;
        let mut it = l.split_whitespace();
        let k: usize = it
            .next()
            .unwrap_or("")
            .parse()
            .map_err(|e| anyhow!("{}: line {n}: bad face size: {e}", path.display()))?;
        let idx: Vec<u32> = it
            .take(k)
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow!("{}: line {n}: bad face index: {e}", path.display()))?;
        if idx.len() < k || k < 3 {
            bail!(
                "{}: line {n}: a face needs at least 3 indices and as many as it announces",
                path.display()
            );
        }
        if let Some(&bad) = idx.iter().find(|&&i| i as usize >= nv) {
            bail!(
                "{}: line {n}: face index {bad} is out of range ({nv} vertices)",
                path.display()
            );
        }
        for j in 1..k - 1 {
            mesh.push_triangle(part, [idx[0], idx[j], idx[j + 1]]);
        }
    }
    mesh.validate()
        .map_err(|e| anyhow!("{}: OFF: {e}", path.display()))?;
    Ok(mesh)
}

/// Reads an OFF file.
///
/// # Errors
/// As [`parse`], or when the file cannot be read.
pub fn read(path: &Path) -> Result<Mesh> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    parse(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_quads_comments_and_inline_counts() {
        let text = "OFF 4 2 0\n# a square\n0 0 0\n1 0 0\n1 1 0 255 0 0\n0 1 0\n4 0 1 2 3\n3 0 2 3 # again\n";
        let m = parse(text, Path::new("sq.off")).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
        let e = parse(
            "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
            Path::new("bad.off"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("bad.off") && e.contains("line 6") && e.contains("out of range"),
            "{e}"
        );
        assert!(parse("PLY\n", Path::new("x.off")).is_err());
        assert!(
            parse("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n", Path::new("short.off"))
                .unwrap_err()
                .to_string()
                .contains("ends before")
        );
    }

    /// A 30-byte file claiming 3e9 or 1e18 vertices is refused before anything is reserved
    /// (it aborted on a 48 GB allocation, or panicked with "capacity overflow").
    #[test]
    fn counts_beyond_the_file_length_are_refused_before_allocating() {
        for header in [
            "OFF\n3000000000 1 0\n0 0 0\n",
            "OFF 1000000000000000000 0 0\n",
        ] {
            let e = parse(header, Path::new("huge.off"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("huge.off")
                    && e.contains("more than the file's")
                    && e.contains("bytes can hold"),
                "{e}"
            );
        }
        let e = parse("OFF\n3 18446744073709551615 0\n", Path::new("faces.off"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("faces.off") && e.contains("can hold"), "{e}");
        // A file exactly as long as its counts need still parses (no final line end).
        let tight = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2";
        assert_eq!(parse(tight, Path::new("t.off")).unwrap().triangles.len(), 1);
    }
}
