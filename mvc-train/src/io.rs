//! File formats people open: NPY arrays, PNG images, JSON documents, and atomic writes. Every
//! error names the file and says what is wrong with it.

use std::fs::{self, File};
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use npyz::WriterBuilder;

/// Depth PNGs store `round(depth * DEPTH_PNG_SCALE)` in 16 bits: millimetre-like steps of
/// 0.001 grid units, up to 65.535 (the background depth 20 is 20000).
pub const DEPTH_PNG_SCALE: f32 = 1000.0;

/// An n-dimensional array of `f32` in C order, as read from or written to an NPY file.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    /// The shape, outermost axis first.
    pub shape: Vec<usize>,
    /// The values in C (row-major) order.
    pub data: Vec<f32>,
}

/// What an NPY header says, as read by [`npy_header_fields`].
#[derive(Debug, PartialEq)]
struct NpyHeader<'a> {
    /// The dtype string, e.g. `<f4`.
    descr: &'a str,
    /// The shape, outermost axis first.
    shape: Vec<u64>,
}

/// The text of an NPY header checked against the grammar NumPy writes: a dict literal with
/// exactly the keys `'descr'` (a string), `'fortran_order'` (`True` or `False`) and `'shape'`
/// (a tuple of integers), in any order, with optional trailing commas and whitespace. NumPy's
/// reader refuses other keys too; structured dtypes (a list as `descr`) are not read by this
/// program. The check is one linear pass, and only a header that passes reaches `npyz`, whose
/// general Python-literal parser backtracks: a 203-byte header nesting 25 braces took over
/// 10 s, and the fuzzer's longer garbage headers slowed it to 700 files a second.
fn npy_header_fields(text: &str) -> std::result::Result<NpyHeader<'_>, String> {
    let mut p = HeaderText { s: text, at: 0 };
    p.expect('{')?;
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    loop {
        p.skip_space();
        if p.eat('}') {
            break;
        }
        let key = p.string()?;
        p.expect(':')?;
        p.skip_space();
        let repeated = match key {
            "descr" => descr.replace(p.string()?).is_some(),
            "fortran_order" => fortran.replace(p.boolean()?).is_some(),
            "shape" => shape.replace(p.tuple()?).is_some(),
            other => {
                return Err(format!(
                    "has the key '{other}'; an NPY header has only 'descr', 'fortran_order' and 'shape'"
                ));
            }
        };
        if repeated {
            return Err(format!("gives '{key}' twice"));
        }
        p.skip_space();
        if !p.eat(',') {
            p.expect('}')?;
            break;
        }
    }
    if !p.rest().trim().is_empty() {
        return Err(format!("has text after its closing brace at byte {}", p.at));
    }
    match (descr, fortran, shape) {
        (Some(descr), Some(_), Some(shape)) => Ok(NpyHeader { descr, shape }),
        _ => Err("lacks one of 'descr', 'fortran_order' and 'shape'".into()),
    }
}

/// A cursor over an NPY header's text, for [`npy_header_fields`].
struct HeaderText<'a> {
    s: &'a str,
    at: usize,
}

impl<'a> HeaderText<'a> {
    fn rest(&self) -> &'a str {
        &self.s[self.at..]
    }

    fn skip_space(&mut self) {
        let rest = self.rest();
        self.at += rest.len() - rest.trim_start().len();
    }

    /// Consumes `c` if it comes next.
    fn eat(&mut self, c: char) -> bool {
        let found = self.rest().starts_with(c);
        if found {
            self.at += c.len_utf8();
        }
        found
    }

    /// Consumes `c` after optional whitespace, or says what was found instead.
    fn expect(&mut self, c: char) -> std::result::Result<(), String> {
        self.skip_space();
        if self.eat(c) {
            return Ok(());
        }
        Err(match self.rest().chars().next() {
            Some(found) => format!("has '{found}' at byte {} where '{c}' belongs", self.at),
            None => format!("ends where '{c}' belongs"),
        })
    }

    /// A quoted string without escapes (NumPy's keys and dtype strings have none).
    fn string(&mut self) -> std::result::Result<&'a str, String> {
        let rest = self.rest();
        let quote = match rest.chars().next() {
            Some(q @ ('\'' | '"')) => q,
            _ => return Err(format!("has no quoted string at byte {}", self.at)),
        };
        let body = &rest[1..];
        match body.find([quote, '\\']) {
            Some(n) if body[n..].starts_with(quote) => {
                self.at += n + 2;
                Ok(&body[..n])
            }
            _ => Err(format!(
                "has an unterminated or escaped string at byte {}",
                self.at
            )),
        }
    }

    fn boolean(&mut self) -> std::result::Result<bool, String> {
        for (word, value) in [("True", true), ("False", false)] {
            if self.rest().starts_with(word) {
                self.at += word.len();
                return Ok(value);
            }
        }
        Err(format!("has no True or False at byte {}", self.at))
    }

    /// `()`, `(n,)`, `(a, b)` or `(a, b,)` of decimal integers.
    fn tuple(&mut self) -> std::result::Result<Vec<u64>, String> {
        self.expect('(')?;
        let mut dims = Vec::new();
        loop {
            self.skip_space();
            if self.eat(')') {
                break;
            }
            let rest = self.rest();
            let digits = rest.len() - rest.trim_start_matches(|c: char| c.is_ascii_digit()).len();
            let dim = rest[..digits].parse::<u64>().map_err(|_| {
                format!(
                    "has no dimension (a non-negative integer below 2^64) at byte {}",
                    self.at
                )
            })?;
            self.at += digits;
            dims.push(dim);
            self.skip_space();
            if self.eat(',') {
                continue;
            }
            if !self.eat(')') {
                return Err(format!(
                    "has no ',' or ')' after a dimension at byte {}",
                    self.at
                ));
            }
            if dims.len() == 1 {
                return Err("gives a one-dimensional shape without its comma: '(n,)'".into());
            }
            break;
        }
        Ok(dims)
    }
}

/// The header text of an NPY file and where its data starts, when the file has that much.
fn npy_header(bytes: &[u8]) -> Option<(&str, usize)> {
    if !bytes.starts_with(b"\x93NUMPY") {
        return None;
    }
    let (len, start): (usize, usize) = match *bytes.get(6)? {
        1 => (
            usize::from(u16::from_le_bytes([*bytes.get(8)?, *bytes.get(9)?])),
            10,
        ),
        _ => {
            let b = bytes.get(8..12)?;
            (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12)
        }
    };
    let end = start.checked_add(len)?;
    let header = std::str::from_utf8(bytes.get(start..end)?).ok()?;
    Some((header, end))
}

/// Reads an NPY file of any real or boolean dtype (`f4`, `f8`, `u1`, `i1`, `u2`, `i2`, `i4`,
/// `i8`, `b1`) into `f32`, C order. The header's shape is checked against the file's length
/// before any value is read.
pub fn read_npy(path: &Path) -> Result<Array> {
    let bytes = fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    parse_npy(&bytes, path)
}

/// Parses an NPY file held in memory, as [`read_npy`]; `path` names it in errors.
pub fn parse_npy(bytes: &[u8], path: &Path) -> Result<Array> {
    if let Some((text, end)) = npy_header(bytes) {
        let header = npy_header_fields(text)
            .map_err(|e| anyhow::anyhow!("{}: the NPY header {e}", path.display()))?;
        // The item size is the dtype's trailing number ('<f4': 4); 1 when it has none.
        let digits = header
            .descr
            .trim_start_matches(|c: char| !c.is_ascii_digit());
        let item_size = digits.parse::<u64>().unwrap_or(1).max(1);
        let data_bytes = bytes.len() - end;
        let needed = header
            .shape
            .iter()
            .try_fold(1u64, |n, &d| n.checked_mul(d))
            .and_then(|n| n.checked_mul(item_size));
        if needed.is_none_or(|n| n > data_bytes as u64) {
            bail!(
                "{}: the header's shape {:?} needs more than the {data_bytes} bytes of data the file holds ({item_size} bytes per value)",
                path.display(),
                header.shape
            );
        }
        // npyz multiplies the dimensions out for its strides whether or not one is 0.
        let mut nonzero = header.shape.iter().filter(|&&d| d != 0);
        if nonzero.try_fold(1u64, |n, &d| n.checked_mul(d)).is_none() {
            bail!(
                "{}: the header's shape {:?} multiplies out beyond 2^64 (with its zero dimensions left out)",
                path.display(),
                header.shape
            );
        }
    }
    let npy = npyz::NpyFile::new(bytes)
        .with_context(|| format!("{}: not a valid NPY file", path.display()))?;
    if npy.order() != npyz::Order::C {
        bail!(
            "{}: array is in Fortran order; save it in C order (numpy.ascontiguousarray)",
            path.display()
        );
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let expected: usize = shape.iter().product();
    let dtype = npy.dtype();
    let descr = match &dtype {
        npyz::DType::Plain(t) => t.to_string(),
        other => bail!(
            "{}: unsupported dtype {other:?}; expected a plain number type",
            path.display()
        ),
    };
    let bad =
        |e: std::io::Error| anyhow::anyhow!("{}: cannot decode {descr} data: {e}", path.display());
    let data: Vec<f32> = match descr.trim_start_matches(['<', '|', '=']) {
        "f4" => npy.into_vec::<f32>().map_err(bad)?,
        "f8" => npy
            .into_vec::<f64>()
            .map_err(bad)?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        "u1" => npy
            .into_vec::<u8>()
            .map_err(bad)?
            .into_iter()
            .map(f32::from)
            .collect(),
        "i1" => npy
            .into_vec::<i8>()
            .map_err(bad)?
            .into_iter()
            .map(f32::from)
            .collect(),
        "u2" => npy
            .into_vec::<u16>()
            .map_err(bad)?
            .into_iter()
            .map(f32::from)
            .collect(),
        "i2" => npy
            .into_vec::<i16>()
            .map_err(bad)?
            .into_iter()
            .map(f32::from)
            .collect(),
        "i4" => npy
            .into_vec::<i32>()
            .map_err(bad)?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        "i8" => npy
            .into_vec::<i64>()
            .map_err(bad)?
            .into_iter()
            .map(|v| v as f32)
            .collect(),
        "b1" => npy
            .into_vec::<bool>()
            .map_err(bad)?
            .into_iter()
            .map(|v| f32::from(u8::from(v)))
            .collect(),
        _ => bail!(
            "{}: unsupported dtype '{descr}'; use float32, float64, (u)int8/16/32/64 or bool",
            path.display()
        ),
    };
    if data.len() != expected {
        bail!(
            "{}: shape {shape:?} needs {expected} values but the file holds {}",
            path.display(),
            data.len()
        );
    }
    Ok(Array { shape, data })
}

/// Writes `data` with `shape` as a little-endian `float32` NPY file (C order), atomically.
pub fn write_npy(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let expected: usize = shape.iter().product();
    if expected != data.len() {
        bail!(
            "{}: shape {shape:?} needs {expected} values, got {}",
            path.display(),
            data.len()
        );
    }
    let mut buf = Vec::with_capacity(128 + 4 * data.len());
    {
        let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&shape)
            .writer(&mut buf)
            .begin_nd()
            .with_context(|| format!("{}: cannot encode NPY", path.display()))?;
        w.extend(data.iter().copied())
            .with_context(|| format!("{}: cannot encode NPY", path.display()))?;
        w.finish()
            .with_context(|| format!("{}: cannot encode NPY", path.display()))?;
    }
    write_atomic(path, &buf)
}

/// An 8-bit image: `channels` interleaved values per pixel, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image8 {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// 1 (grey), 3 (RGB) or 4 (RGBA).
    pub channels: usize,
    /// `width * height * channels` values.
    pub data: Vec<u8>,
}

/// A PNG image as read: 8 or 16 bits per channel.
#[derive(Clone, Debug, PartialEq)]
pub struct PngImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels per pixel (1 grey, 2 grey + alpha, 3 RGB, 4 RGBA).
    pub channels: usize,
    /// Samples widened to 16 bits (an 8-bit sample `s` is `s`, not `257 s`), row-major.
    pub data: Vec<u16>,
    /// Bits per sample in the file (8 or 16).
    pub bit_depth: u8,
}

/// The largest decoded PNG [`read_png`] accepts, bytes (64 MiB: a 4096 x 4096 RGBA image;
/// the datasets' images are 64 x 64 and 32 x 32). A header announcing more is refused before
/// the pixel buffer is allocated.
pub const MAX_PNG_BYTES: usize = 64 << 20;

/// Reads a PNG (grey, grey + alpha, RGB or RGBA; palettes expanded; 8 or 16 bits), at most
/// [`MAX_PNG_BYTES`] decoded.
pub fn read_png(path: &Path) -> Result<PngImage> {
    let file = File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND);
    let mut reader = decoder
        .read_info()
        .with_context(|| format!("{}: not a valid PNG", path.display()))?;
    let size = reader.output_buffer_size();
    if size.is_none_or(|n| n > MAX_PNG_BYTES) {
        let info = reader.info();
        bail!(
            "{}: the header says {}x{} pixels, more than the {MAX_PNG_BYTES} bytes decoded this program accepts (io::MAX_PNG_BYTES)",
            path.display(),
            info.width,
            info.height
        );
    }
    let mut buf = vec![0; size.unwrap_or(0)];
    let info = reader
        .next_frame(&mut buf)
        .with_context(|| format!("{}: truncated or corrupt PNG data", path.display()))?;
    let (width, height) = (info.width as usize, info.height as usize);
    let channels = info.color_type.samples();
    let bytes = &buf[..info.buffer_size()];
    let (data, bit_depth) = match info.bit_depth {
        png::BitDepth::Sixteen => (
            bytes
                .chunks_exact(2)
                .map(|c| u16::from_be_bytes([c[0], c[1]]))
                .collect(),
            16,
        ),
        png::BitDepth::Eight => (bytes.iter().map(|&b| u16::from(b)).collect(), 8),
        other => bail!("{}: unsupported bit depth {other:?}", path.display()),
    };
    Ok(PngImage {
        width,
        height,
        channels,
        data,
        bit_depth,
    })
}

impl PngImage {
    /// The image as 8-bit RGB (grey replicated, alpha composited on white).
    pub fn to_rgb8(&self) -> Image8 {
        let max = if self.bit_depth == 16 { 65535.0 } else { 255.0 };
        let mut data = Vec::with_capacity(self.width * self.height * 3);
        for px in self.data.chunks_exact(self.channels.max(1)) {
            let f = |v: u16| f32::from(v) / max;
            let (rgb, alpha) = match self.channels {
                1 => ([f(px[0]); 3], 1.0),
                2 => ([f(px[0]); 3], f(px[1])),
                3 => ([f(px[0]), f(px[1]), f(px[2])], 1.0),
                _ => ([f(px[0]), f(px[1]), f(px[2])], f(px[3])),
            };
            for c in rgb {
                let v = c * alpha + (1.0 - alpha);
                data.push((v * 255.0).round().clamp(0.0, 255.0) as u8);
            }
        }
        Image8 {
            width: self.width,
            height: self.height,
            channels: 3,
            data,
        }
    }

    /// The first channel (grey, or red) as values in [0, 1].
    pub fn to_unit_grey(&self) -> Vec<f32> {
        let max = if self.bit_depth == 16 { 65535.0 } else { 255.0 };
        self.data
            .chunks_exact(self.channels.max(1))
            .map(|px| f32::from(px[0]) / max)
            .collect()
    }
}

/// Writes an 8-bit grey, RGB or RGBA image as PNG, atomically.
pub fn write_png(path: &Path, image: &Image8) -> Result<()> {
    let color = match image.channels {
        1 => png::ColorType::Grayscale,
        3 => png::ColorType::Rgb,
        4 => png::ColorType::Rgba,
        c => bail!("{}: cannot write an image of {c} channels", path.display()),
    };
    if image.data.len() != image.width * image.height * image.channels {
        bail!("{}: image buffer has the wrong size", path.display());
    }
    encode_png(
        path,
        image.width,
        image.height,
        color,
        png::BitDepth::Eight,
        &image.data,
    )
}

/// Writes a 16-bit greyscale PNG, atomically.
pub fn write_png16(path: &Path, width: usize, height: usize, data: &[u16]) -> Result<()> {
    if data.len() != width * height {
        bail!("{}: image buffer has the wrong size", path.display());
    }
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_be_bytes()).collect();
    encode_png(
        path,
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        &bytes,
    )
}

fn encode_png(
    path: &Path,
    width: usize,
    height: usize,
    color: png::ColorType,
    depth: png::BitDepth,
    bytes: &[u8],
) -> Result<()> {
    let mut buf = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut buf, width as u32, height as u32);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut w = enc
            .write_header()
            .with_context(|| format!("{}: cannot encode PNG", path.display()))?;
        w.write_image_data(bytes)
            .with_context(|| format!("{}: cannot encode PNG", path.display()))?;
    }
    write_atomic(path, &buf)
}

/// Reads and parses a JSON document.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    parse_json(&bytes, path)
}

/// Parses a JSON document held in memory; `path` names it in errors.
pub fn parse_json<T: serde::de::DeserializeOwned>(bytes: &[u8], path: &Path) -> Result<T> {
    serde_json::from_slice(bytes)
        .with_context(|| format!("{}: invalid JSON document", path.display()))
}

/// Writes a value as pretty JSON, atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)
        .with_context(|| format!("{}: cannot encode JSON", path.display()))?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Writes `bytes` to `path` atomically: to a temporary file beside it, flushed and synced,
/// then renamed over `path` (a reader sees the old file or the new one, never a mix).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(dir).with_context(|| format!("{}: cannot create folder", dir.display()))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp: PathBuf = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = BufWriter::new(File::create(&tmp)?);
        f.write_all(bytes)?;
        let f = f.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        // Make the rename itself durable.
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.with_context(|| format!("{}: cannot write", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        write_npy(&p, &[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        let a = read_npy(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.data[5], 6.0);
        let bad = dir.path().join("bad.npy");
        fs::write(&bad, b"\x93NUMPY garbage").unwrap();
        let e = read_npy(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.npy"), "{e}");
        let e = read_npy(&dir.path().join("missing.npy"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.npy"), "{e}");
    }

    /// A header whose shape is larger than the file (or whose element count overflows) is
    /// refused before anything is read or allocated (an overflowing shape panicked).
    /// A version 1.0 NPY file with header text `h` and one `<f4` value 1.0.
    fn npy_with_header(h: &str) -> Vec<u8> {
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((h.len() as u16).to_le_bytes());
        b.extend(h.as_bytes());
        b.extend(1.0f32.to_le_bytes());
        b
    }

    #[test]
    fn deeply_nested_npy_headers_are_refused_at_once() {
        // The fuzzer's input (fuzz/seeds/npy/nested-braces): 25 levels of braces. npyz's
        // header parser ran past the fuzzer's 10 s timeout on it; 5 to 2000 levels are refused.
        let found: &[u8] = include_bytes!("../../fuzz/seeds/npy/nested-braces");
        let start = std::time::Instant::now();
        let e = format!("{:#}", parse_npy(found, Path::new("x.npy")).unwrap_err());
        assert!(
            e.contains("x.npy: the NPY header has no quoted string at byte 1"),
            "{e}"
        );
        for depth in [5, 2000] {
            let mut h = "{".repeat(depth - 1);
            h.push_str("'descr': '<f4', 'fortran_order': False, 'shape': (1,), }");
            let e = format!(
                "{:#}",
                parse_npy(&npy_with_header(&h), Path::new("x.npy")).unwrap_err()
            );
            assert!(e.contains("has no quoted string at byte 1"), "{e}");
        }
        assert!(start.elapsed().as_secs_f32() < 1.0, "{:?}", start.elapsed());
    }

    /// Every header NumPy writes (and its variants: either quotes, any key order, no trailing
    /// comma, a 0-d shape, a version 2.0 header) reads; anything else is refused
    /// by the grammar check before `npyz` sees it, in linear time.
    #[test]
    fn npy_headers_are_checked_against_numpys_grammar() {
        for h in [
            "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), }          \n",
            "{\"shape\": (1,), \"descr\": \"<f4\", \"fortran_order\": False}",
            "{'fortran_order':False,'shape':(1, 1),'descr':'<f4'}",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (), }",
        ] {
            let r = parse_npy(&npy_with_header(h), Path::new("x.npy"));
            assert!(r.as_ref().is_ok_and(|a| a.data == [1.0]), "{h}: {r:?}");
        }
        let h = "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), }\n";
        let mut v2 = b"\x93NUMPY\x02\x00".to_vec();
        v2.extend((h.len() as u32).to_le_bytes());
        v2.extend(h.as_bytes());
        v2.extend(2.0f32.to_le_bytes());
        assert_eq!(parse_npy(&v2, Path::new("x.npy")).unwrap().data, [2.0]);
        for (h, why) in [
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), 'x': [[1]]}",
                "has the key 'x'",
            ),
            (
                "{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,)}",
                "no quoted string at byte 10",
            ),
            (
                "{'descr': '<f4', 'fortran_order': 0, 'shape': (1,)}",
                "no True or False",
            ),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1)}",
                "without its comma",
            ),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (-1,)}",
                "has no dimension",
            ),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1L,)}",
                "no ',' or ')' after a dimension at byte 52",
            ),
            ("{'descr': '<f4', 'fortran_order': False}", "lacks one of"),
            (
                "{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (1,)}",
                "gives 'descr' twice",
            ),
            (
                "{'descr': '<f\\4', 'fortran_order': False, 'shape': (1,)}",
                "escaped string",
            ),
            (
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1,)} x",
                "text after its closing brace",
            ),
            (
                "{'descr': '<f4' 'fortran_order': False, 'shape': (1,)}",
                "where '}' belongs",
            ),
        ] {
            let e = format!(
                "{:#}",
                parse_npy(&npy_with_header(h), Path::new("x.npy")).unwrap_err()
            );
            assert!(
                e.starts_with("x.npy: the NPY header ") && e.contains(why),
                "{h}: {e}"
            );
        }
        // The fuzzer's input (fuzz/seeds/npy/zero-dim-overflow): an empty array whose other
        // dimensions overflow u64 when multiplied, which panicked inside npyz's strides.
        let found: &[u8] = include_bytes!("../../fuzz/seeds/npy/zero-dim-overflow");
        let e = format!("{:#}", parse_npy(found, Path::new("x.npy")).unwrap_err());
        assert!(e.contains("multiplies out beyond 2^64"), "{e}");
        let h = "{'descr': '<f4', 'fortran_order': False, 'shape': (0, 3), }";
        let r = parse_npy(&npy_with_header(h), Path::new("x.npy"));
        assert!(
            r.as_ref()
                .is_ok_and(|a| a.data.is_empty() && a.shape == [0, 3]),
            "{r:?}"
        );
        // Long headers of brackets, quotes and separators: refused at once.
        let start = std::time::Instant::now();
        for unit in ["{'", "('(", "[{(", "'descr': (", "{'shape': (1,"] {
            let h = unit.repeat(60_000 / unit.len());
            assert!(parse_npy(&npy_with_header(&h), Path::new("x.npy")).is_err());
        }
        assert!(start.elapsed().as_secs_f32() < 1.0, "{:?}", start.elapsed());
    }

    #[test]
    fn npy_shapes_beyond_the_file_length_are_refused() {
        /// A version 1.0 NPY file of `<f4` values with the header's shape text `shape`.
        fn npy(shape: &str, data: &[u8]) -> Vec<u8> {
            let mut h = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
            while !(10 + h.len() + 1).is_multiple_of(64) {
                h.push(' ');
            }
            h.push('\n');
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend((h.len() as u16).to_le_bytes());
            b.extend(h.as_bytes());
            b.extend(data);
            b
        }
        let dir = tempfile::tempdir().unwrap();
        let data: Vec<u8> = [1.0f32; 6].iter().flat_map(|v| v.to_le_bytes()).collect();
        let ok = dir.path().join("ok.npy");
        fs::write(&ok, npy("(2, 3)", &data)).unwrap();
        assert_eq!(read_npy(&ok).unwrap().shape, vec![2, 3]);
        for (name, shape) in [
            ("big.npy", "(1000000000000,)"),
            (
                "overflow.npy",
                "(1099511627776, 1099511627776, 1099511627776)",
            ),
            ("short.npy", "(2, 4)"),
        ] {
            let bad = dir.path().join(name);
            fs::write(&bad, npy(shape, &data)).unwrap();
            let e = read_npy(&bad).unwrap_err().to_string();
            assert!(
                e.contains(name) && e.contains("needs more than the 24 bytes"),
                "{name}: {e}"
            );
        }
    }

    #[test]
    fn png_round_trip_and_truncation() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        let img = Image8 {
            width: 4,
            height: 2,
            channels: 3,
            data: (0..24).collect(),
        };
        write_png(&p, &img).unwrap();
        let back = read_png(&p).unwrap().to_rgb8();
        assert_eq!(back, img);
        let p16 = dir.path().join("d.png");
        write_png16(&p16, 2, 1, &[1000, 65535]).unwrap();
        let d = read_png(&p16).unwrap();
        assert_eq!((d.bit_depth, d.data.clone()), (16, vec![1000, 65535]));
        let bytes = fs::read(&p).unwrap();
        let cut = dir.path().join("cut.png");
        fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_png(&cut).unwrap_err().to_string();
        assert!(e.contains("cut.png"), "{e}");
    }

    /// A PNG whose header claims 65535 x 65535 RGBA pixels at 16 bits (34 GB) is refused
    /// before the pixel buffer is allocated (it was allocated from the header).
    #[test]
    fn png_sizes_beyond_the_limit_are_refused_before_allocating() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("small.png");
        write_png16(&p, 2, 1, &[1000, 65535]).unwrap();
        let mut bytes = fs::read(&p).unwrap();
        // IHDR: length (4), "IHDR" (4), width, height, bit depth, colour type, ..., CRC.
        let ihdr = 8;
        assert_eq!(&bytes[ihdr + 4..ihdr + 8], b"IHDR");
        bytes[ihdr + 8..ihdr + 12].copy_from_slice(&65535u32.to_be_bytes());
        bytes[ihdr + 12..ihdr + 16].copy_from_slice(&65535u32.to_be_bytes());
        bytes[ihdr + 17] = 6; // RGBA
        let crc = crc32fast::hash(&bytes[ihdr + 4..ihdr + 21]);
        bytes[ihdr + 21..ihdr + 25].copy_from_slice(&crc.to_be_bytes());
        let huge = dir.path().join("huge.png");
        fs::write(&huge, &bytes).unwrap();
        let e = read_png(&huge).unwrap_err().to_string();
        assert!(
            e.contains("huge.png") && e.contains("65535x65535") && e.contains("bytes decoded"),
            "{e}"
        );
    }
}
