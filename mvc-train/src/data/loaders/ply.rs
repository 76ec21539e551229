//! PLY meshes (Stanford polygon format) in all three encodings: `ascii`,
//! `binary_little_endian` and `binary_big_endian`. Reads the `vertex` element's `x`, `y`, `z`
//! and the `face` element's `vertex_indices` (or `vertex_index`) list, triangulated as fans;
//! every other element and property is parsed and skipped. One part.

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use mvc_infer::geometry::Vec3;

use super::obj::default_albedo;
use crate::data::mesh::Mesh;

/// A scalar type of the PLY header.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

/// A property: a scalar, or a list with its count type and item type.
#[derive(Clone, Debug)]
struct Property {
    name: String,
    list_count: Option<Scalar>,
    ty: Scalar,
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

/// Reads numbers one at a time from the body in its encoding.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: Encoding,
}

impl Body<'_> {
    fn next(&mut self, ty: Scalar) -> Result<f64> {
        if self.encoding == Encoding::Ascii {
            while self.pos < self.bytes.len() && self.bytes[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            let start = self.pos;
            while self.pos < self.bytes.len() && !self.bytes[self.pos].is_ascii_whitespace() {
                self.pos += 1;
            }
            if start == self.pos {
                bail!("the data ends early");
            }
            let tok = std::str::from_utf8(&self.bytes[start..self.pos]).unwrap_or("?");
            return tok
                .parse::<f64>()
                .map_err(|_| anyhow!("bad number '{tok}'"));
        }
        let n = ty.size();
        let Some(b) = self.bytes.get(self.pos..self.pos + n) else {
            bail!(
                "the data ends early (byte {} of {})",
                self.pos,
                self.bytes.len()
            );
        };
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.encoding == Encoding::Big {
            a[..n].reverse();
        }
        Ok(match ty {
            Scalar::I8 => f64::from(a[0] as i8),
            Scalar::U8 => f64::from(a[0]),
            Scalar::I16 => f64::from(i16::from_le_bytes([a[0], a[1]])),
            Scalar::U16 => f64::from(u16::from_le_bytes([a[0], a[1]])),
            Scalar::I32 => f64::from(i32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::U32 => f64::from(u32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F32 => f64::from(f32::from_le_bytes([a[0], a[1], a[2], a[3]])),
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }
}

/// Parses the header; returns the elements, the encoding and the body's offset.
fn header(bytes: &[u8]) -> Result<(Vec<Element>, Encoding, usize)> {
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| anyhow!("no end_header line"))?;
    let mut body = end + 10;
    // The header ends with "\n" (or "\r\n").
    while body < bytes.len() && (bytes[body] == b'\r' || bytes[body] == b' ') {
        body += 1;
    }
    if bytes.get(body) == Some(&b'\n') {
        body += 1;
    }
    let text = std::str::from_utf8(&bytes[..end]).map_err(|_| anyhow!("the header is not text"))?;
    let mut lines = text.lines().map(str::trim);
    if lines.next() != Some("ply") {
        bail!("not a PLY file (the first line is not 'ply')");
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for line in lines {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["format", f, ..] => {
                encoding = Some(match *f {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Little,
                    "binary_big_endian" => Encoding::Big,
                    other => bail!("unknown format '{other}'"),
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count
                    .parse()
                    .map_err(|_| anyhow!("bad element count '{count}'"))?,
                properties: Vec::new(),
            }),
            ["property", "list", c, ty, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| anyhow!("a property before any element"))?;
                let (c, ty) = (Scalar::parse(c), Scalar::parse(ty));
                let (Some(c), Some(ty)) = (c, ty) else {
                    bail!("bad list property '{line}'")
                };
                e.properties.push(Property {
                    name: name.to_string(),
                    list_count: Some(c),
                    ty,
                });
            }
            ["property", ty, name] => {
                let e = elements
                    .last_mut()
                    .ok_or_else(|| anyhow!("a property before any element"))?;
                let ty = Scalar::parse(ty)
                    .ok_or_else(|| anyhow!("unknown property type in '{line}'"))?;
                e.properties.push(Property {
                    name: name.to_string(),
                    list_count: None,
                    ty,
                });
            }
            ["comment", ..] | ["obj_info", ..] | [] => {}
            _ => bail!("unexpected header line '{line}'"),
        }
    }
    Ok((
        elements,
        encoding.ok_or_else(|| anyhow!("no format line"))?,
        body,
    ))
}

/// The fewest bytes one row of an element takes: in binary the sizes of its scalars and of
/// its lists' counts (a list may be empty); in ASCII two per number (a digit and a separator).
fn min_row_bytes(e: &Element, encoding: Encoding) -> usize {
    e.properties
        .iter()
        .map(|p| match encoding {
            Encoding::Ascii => 2,
            _ => p.list_count.unwrap_or(p.ty).size(),
        })
        .sum()
}

/// Checks that the elements' row counts fit in the `body_len` bytes after the header before
/// any row is read (the last ASCII number may lack its separator).
fn check_counts(elements: &[Element], encoding: Encoding, body_len: usize) -> Result<()> {
    let mut needed = 0usize;
    for e in elements {
        let row = min_row_bytes(e, encoding);
        let total = e.count.checked_mul(row).and_then(|b| b.checked_add(needed));
        match total {
            Some(t) if t <= body_len + 1 => needed = t,
            _ => bail!(
                "element '{}' claims {} rows of at least {row} bytes each, more than the {body_len} bytes after the header can hold",
                e.name,
                e.count
            ),
        }
    }
    Ok(())
}

/// Parses PLY bytes; `path` names the source in errors.
///
/// # Errors
/// An error naming the file: a bad header, data that ends early, or a face index out of range.
pub fn parse(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let bad = |e: anyhow::Error| anyhow!("{}: PLY: {e:#}", path.display());
    let (elements, encoding, offset) = header(bytes).map_err(bad)?;
    let mut body = Body {
        bytes: &bytes[offset..],
        pos: 0,
        encoding,
    };
    check_counts(&elements, encoding, body.bytes.len()).map_err(bad)?;
    let mut mesh = Mesh::new();
    let part = mesh.add_part(default_albedo(0));
    let mut faces: Vec<Vec<u32>> = Vec::new();
    for e in &elements {
        if e.properties.is_empty() {
            // Rows of nothing: no data to read, whatever the count says.
            if e.name == "vertex" && e.count > 0 {
                return Err(bad(anyhow!("the vertex element lacks x, y or z")));
            }
            continue;
        }
        let xyz = ["x", "y", "z"].map(|n| {
            e.properties
                .iter()
                .position(|p| p.name == n && p.list_count.is_none())
        });
        let idx = e.properties.iter().position(|p| {
            p.list_count.is_some() && (p.name == "vertex_indices" || p.name == "vertex_index")
        });
        for row in 0..e.count {
            let mut p = [0.0f64; 3];
            for (pi, prop) in e.properties.iter().enumerate() {
                let context = || format!("element '{}' row {row} property '{}'", e.name, prop.name);
                if let Some(c) = prop.list_count {
                    let n = body.next(c).with_context(context).map_err(bad)?;
                    if !(0.0..=1e6).contains(&n) {
                        return Err(bad(anyhow!("{}: bad list length {n}", context())));
                    }
                    let remaining = body.bytes.len().saturating_sub(body.pos);
                    let mut items = Vec::with_capacity((n as usize).min(remaining));
                    for _ in 0..n as usize {
                        items.push(body.next(prop.ty).with_context(context).map_err(bad)?);
                    }
                    if e.name == "face" && Some(pi) == idx {
                        if let Some(v) = items.iter().find(|&&v| v < 0.0 || v.fract() != 0.0) {
                            return Err(bad(anyhow!("{}: bad vertex index {v}", context())));
                        }
                        faces.push(items.iter().map(|&v| v as u32).collect());
                    }
                } else {
                    let v = body.next(prop.ty).with_context(context).map_err(bad)?;
                    if let Some(k) = xyz.iter().position(|&q| q == Some(pi)) {
                        p[k] = v;
                    }
                }
            }
            if e.name == "vertex" {
                if xyz.iter().any(Option::is_none) {
                    return Err(bad(anyhow!("the vertex element lacks x, y or z")));
                }
                mesh.push_vertex(Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
            }
        }
    }
    let nv = mesh.positions.len();
    for (fi, f) in faces.iter().enumerate() {
        if let Some(&i) = f.iter().find(|&&i| i as usize >= nv) {
            return Err(bad(anyhow!(
                "face {fi} refers to vertex {i}, but there are only {nv} vertices"
            )));
        }
        for j in 1..f.len().saturating_sub(1) {
            mesh.push_triangle(part, [f[0], f[j], f[j + 1]]);
        }
    }
    mesh.validate().map_err(bad)?;
    Ok(mesh)
}

/// Reads a PLY file.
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

    const HEADER: &str = "element vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";

    #[test]
    fn ascii_and_both_binary_encodings_agree() {
        let ascii = format!(
            "ply\nformat ascii 1.0\ncomment hi\n{HEADER}0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n4 0 1 2 3\n"
        );
        let a = parse(ascii.as_bytes(), Path::new("a.ply")).unwrap();
        assert_eq!(a.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        for (name, big) in [("binary_little_endian", false), ("binary_big_endian", true)] {
            let mut b = format!("ply\nformat {name} 1.0\n{HEADER}").into_bytes();
            for v in [
                [0.0f32, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
            ] {
                for c in v {
                    b.extend(if big {
                        c.to_be_bytes()
                    } else {
                        c.to_le_bytes()
                    });
                }
                b.push(9);
            }
            b.push(4);
            for i in [0i32, 1, 2, 3] {
                b.extend(if big {
                    i.to_be_bytes()
                } else {
                    i.to_le_bytes()
                });
            }
            let m = parse(&b, Path::new("b.ply")).unwrap();
            assert_eq!(m, a, "{name}");
            let e = parse(&b[..b.len() - 3], Path::new("cut.ply"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("cut.ply") && e.contains("ends early"), "{e}");
        }
        let bad = ascii.replace("4 0 1 2 3", "3 0 1 8");
        let e = parse(bad.as_bytes(), Path::new("c.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("vertex 8"), "{e}");
    }

    /// Element counts beyond what the file's length can hold are refused before any row is
    /// read, and an element without properties is not looped over (1e18 empty rows hung).
    #[test]
    fn counts_beyond_the_file_length_are_refused() {
        for (format, body) in [("ascii", "0 0 0\n"), ("binary_little_endian", "")] {
            let text = format!(
                "ply\nformat {format} 1.0\nelement vertex 3000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n{body}"
            );
            let e = parse(text.as_bytes(), Path::new("huge.ply"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("huge.ply") && e.contains("3000000000 rows") && e.contains("can hold"),
                "{e}"
            );
        }
        let empty = format!(
            "ply\nformat ascii 1.0\nelement junk 1000000000000000000\n{HEADER}0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n4 0 1 2 3\n"
        );
        let m = parse(empty.as_bytes(), Path::new("empty_rows.ply")).unwrap();
        assert_eq!(m.triangles.len(), 2);
        let overflow = "ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\nproperty double x\nproperty double y\nproperty double z\nend_header\n";
        let e = parse(overflow.as_bytes(), Path::new("o.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("o.ply") && e.contains("can hold"), "{e}");
    }
}
