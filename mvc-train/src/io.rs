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

/// The deepest bracket nesting an NPY header may have: a plain array's header is a dict
/// holding a tuple (2); structured dtypes, which [`read_npy`] refuses anyway, nest deeper.
/// The header parser of `npyz` slows down sharply with nested brackets (a 203-byte file
/// nesting 25 braces ran past the fuzzer's 10 s timeout), so deeper headers are refused
/// before it runs.
pub const MAX_NPY_HEADER_DEPTH: usize = 4;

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

/// The deepest nesting of `(`, `[` and `{` in `text` (closing brackets end one level, whichever
/// kind they are).
fn bracket_depth(text: &str) -> usize {
    let (mut depth, mut deepest) = (0usize, 0usize);
    for c in text.chars() {
        match c {
            '(' | '[' | '{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            ')' | ']' | '}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    deepest
}

/// The shape an NPY header announces and the bytes after the header, when the header can be
/// read this far (otherwise the NPY reader reports what is wrong).
fn npy_shape(bytes: &[u8]) -> Option<(Vec<u64>, usize, usize)> {
    let (header, end) = npy_header(bytes)?;
    let item = |key: &str| {
        let at = header.find(key)? + key.len();
        Some(header[at..].trim_start_matches([' ', '\'', '"', ':']))
    };
    let dims = item("shape")?.strip_prefix('(')?;
    let dims = &dims[..dims.find(')')?];
    let shape = dims
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
        .map(|d| d.trim_end_matches('L').parse::<u64>().ok())
        .collect::<Option<Vec<u64>>>()?;
    // The item size is the dtype's trailing number ('<f4': 4); 1 when it has none.
    let descr = item("descr")?;
    let descr = &descr[..descr.find(['\'', '"']).unwrap_or(descr.len())];
    let digits = descr.trim_start_matches(|c: char| !c.is_ascii_digit());
    let item_size = digits.parse::<usize>().unwrap_or(1).max(1);
    Some((shape, item_size, bytes.len() - end))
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
    if let Some((header, _)) = npy_header(bytes) {
        let depth = bracket_depth(header);
        if depth > MAX_NPY_HEADER_DEPTH {
            bail!(
                "{}: the NPY header nests brackets {depth} deep, more than the {MAX_NPY_HEADER_DEPTH} this program reads (io::MAX_NPY_HEADER_DEPTH; a plain array needs 2)",
                path.display()
            );
        }
    }
    if let Some((shape, item_size, data_bytes)) = npy_shape(bytes) {
        let needed = shape
            .iter()
            .try_fold(1u64, |n, &d| n.checked_mul(d))
            .and_then(|n| n.checked_mul(item_size as u64));
        if needed.is_none_or(|n| n > data_bytes as u64) {
            bail!(
                "{}: the header's shape {shape:?} needs more than the {data_bytes} bytes of data the file holds ({item_size} bytes per value)",
                path.display()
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
    #[test]
    fn deeply_nested_npy_headers_are_refused_at_once() {
        // The fuzzer's input (fuzz/seeds/npy/nested-braces): 25 levels of braces. npyz's
        // header parser ran past the fuzzer's 10 s timeout on it; 5 to 2000 levels are refused.
        let found: &[u8] = include_bytes!("../../fuzz/seeds/npy/nested-braces");
        let start = std::time::Instant::now();
        let e = format!("{:#}", parse_npy(found, Path::new("x.npy")).unwrap_err());
        assert!(
            e.contains("x.npy: the NPY header nests brackets 25 deep"),
            "{e}"
        );
        for depth in [5, 2000] {
            let mut h = "{".repeat(depth - 1);
            h.push_str("'descr': '<f4', 'fortran_order': False, 'shape': (1,), }");
            let mut b = b"\x93NUMPY\x01\x00".to_vec();
            b.extend((h.len() as u16).to_le_bytes());
            b.extend(h.as_bytes());
            b.extend(1.0f32.to_le_bytes());
            let e = format!("{:#}", parse_npy(&b, Path::new("x.npy")).unwrap_err());
            assert!(e.contains(&format!("nests brackets {depth} deep")), "{e}");
        }
        assert!(start.elapsed().as_secs_f32() < 1.0, "{:?}", start.elapsed());
        // A plain header nests 2 deep; up to MAX_NPY_HEADER_DEPTH reaches npyz's own checks.
        let h = "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), 'x': [[1]]}";
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend((h.len() as u16).to_le_bytes());
        b.extend(h.as_bytes());
        b.extend(1.0f32.to_le_bytes());
        let r = parse_npy(&b, Path::new("x.npy"));
        assert!(r.as_ref().is_ok_and(|a| a.data == [1.0]), "{r:?}");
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
