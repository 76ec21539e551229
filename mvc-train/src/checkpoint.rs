//! Checkpoints: named `f32` tensors (weights, BatchNorm statistics, optimiser moments) and a
//! JSON document (iteration, baseline, RNG state, settings), in one safetensors file, written
//! atomically (temporary file, fsync, rename). A CRC-32 over the JSON and every tensor's bytes,
//! kept in the file's metadata, makes a damaged checkpoint a clear error instead of a silently
//! different run. Any safetensors reader can open the file.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::io::write_atomic;

/// The metadata key of the JSON document.
const META_KEY: &str = "mvc";
/// The metadata key of the checksum.
const CRC_KEY: &str = "mvc_crc32";

/// One named tensor.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Its name (PyTorch style, e.g. `shape.encoder.0.conv.weight`).
    pub name: String,
    /// Its shape.
    pub shape: Vec<usize>,
    /// Its values, C order.
    pub data: Vec<f32>,
}

/// What a checkpoint holds: tensors and a JSON document.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The JSON document (the trainer's state other than tensors).
    pub meta: serde_json::Value,
    /// The tensors (a loaded checkpoint lists them sorted by name).
    pub tensors: Vec<Tensor>,
}

impl Checkpoint {
    /// The tensor called `name`.
    ///
    /// # Errors
    /// If there is none; the message names `source`.
    pub fn tensor(&self, name: &str, source: &Path) -> Result<&Tensor> {
        self.tensors
            .iter()
            .find(|t| t.name == name)
            .ok_or_else(|| anyhow!("{}: checkpoint has no tensor `{name}`", source.display()))
    }
}

/// CRC-32 of the JSON and of the tensors in name order (names, shapes and bytes).
fn checksum(meta: &str, tensors: &[(String, Vec<usize>, Vec<u8>)]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(meta.as_bytes());
    let mut order: Vec<&(String, Vec<usize>, Vec<u8>)> = tensors.iter().collect();
    order.sort_by(|a, b| a.0.cmp(&b.0));
    for (name, shape, bytes) in order {
        h.update(name.as_bytes());
        for s in shape {
            h.update(&(*s as u64).to_le_bytes());
        }
        h.update(bytes);
    }
    h.finalize()
}

/// Writes a checkpoint atomically.
///
/// # Errors
/// On a shape that does not match a tensor's length, or an I/O failure (naming `path`).
pub fn save(path: &Path, ckpt: &Checkpoint) -> Result<()> {
    let meta = serde_json::to_string(&ckpt.meta)?;
    let mut raw = Vec::with_capacity(ckpt.tensors.len());
    for t in &ckpt.tensors {
        if t.shape.iter().product::<usize>() != t.data.len() {
            bail!(
                "{}: tensor `{}` has shape {:?} but {} values",
                path.display(),
                t.name,
                t.shape,
                t.data.len()
            );
        }
        let bytes: Vec<u8> = t.data.iter().flat_map(|v| v.to_le_bytes()).collect();
        raw.push((t.name.clone(), t.shape.clone(), bytes));
    }
    let crc = checksum(&meta, &raw);
    let views = raw
        .iter()
        .map(|(n, s, b)| Ok((n.clone(), TensorView::new(Dtype::F32, s.clone(), b)?)))
        .collect::<std::result::Result<Vec<_>, safetensors::SafeTensorError>>()
        .with_context(|| format!("{}: cannot encode tensors", path.display()))?;
    let info = HashMap::from([
        (META_KEY.to_string(), meta),
        (CRC_KEY.to_string(), format!("{crc:08x}")),
    ]);
    let bytes = safetensors::serialize(views, Some(info))
        .with_context(|| format!("{}: cannot encode checkpoint", path.display()))?;
    write_atomic(path, &bytes)
}

/// Reads and verifies a checkpoint.
///
/// # Errors
/// If the file cannot be read, is not a safetensors file, lacks the trainer's metadata, holds a
/// tensor that is not f32, or fails its checksum; every message names the file.
pub fn load(path: &Path) -> Result<Checkpoint> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let corrupt = |what: String| anyhow!("{}: corrupt or not a checkpoint: {what}", path.display());
    let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| corrupt(format!("{e}")))?;
    let info = header
        .metadata()
        .as_ref()
        .ok_or_else(|| corrupt("no metadata".into()))?;
    let meta_text = info
        .get(META_KEY)
        .ok_or_else(|| corrupt("no trainer metadata".into()))?
        .clone();
    let want = info
        .get(CRC_KEY)
        .and_then(|c| u32::from_str_radix(c, 16).ok())
        .ok_or_else(|| corrupt("no checksum".into()))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| corrupt(format!("{e}")))?;
    let mut named: Vec<(String, TensorView<'_>)> = st.tensors();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let mut raw = Vec::with_capacity(named.len());
    for (name, view) in named {
        if view.dtype() != Dtype::F32 {
            return Err(corrupt(format!(
                "tensor `{name}` is {:?}, not F32",
                view.dtype()
            )));
        }
        raw.push((name, view.shape().to_vec(), view.data().to_vec()));
    }
    let got = checksum(&meta_text, &raw);
    if got != want {
        return Err(corrupt(format!(
            "checksum mismatch (stored {want:08x}, computed {got:08x})"
        )));
    }
    let meta = serde_json::from_str(&meta_text).map_err(|e| corrupt(format!("metadata: {e}")))?;
    let tensors = raw
        .into_iter()
        .map(|(name, shape, bytes)| Tensor {
            name,
            shape,
            data: bytes
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
        })
        .collect();
    Ok(Checkpoint { meta, tensors })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            meta: serde_json::json!({"iteration": 12, "baseline": 0.5}),
            tensors: vec![
                Tensor {
                    name: "b".into(),
                    shape: vec![2, 2],
                    data: vec![1.0, -2.0, 3.5, f32::MIN_POSITIVE],
                },
                Tensor {
                    name: "a".into(),
                    shape: vec![3],
                    data: vec![0.25; 3],
                },
            ],
        }
    }

    #[test]
    fn round_trip_keeps_every_bit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.safetensors");
        save(&p, &sample()).unwrap();
        let mut want = sample();
        want.tensors.sort_by(|a, b| a.name.cmp(&b.name));
        assert_eq!(load(&p).unwrap(), want);
    }

    #[test]
    fn damage_is_refused_with_the_file_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.safetensors");
        save(&p, &sample()).unwrap();
        let good = std::fs::read(&p).unwrap();
        // A flipped bit in the last tensor's data: the checksum catches it.
        let mut bad = good.clone();
        let n = bad.len();
        bad[n - 3] ^= 0x10;
        std::fs::write(&p, &bad).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("c.safetensors") && e.contains("checksum"), "{e}");
        // Truncation: the container is refused.
        std::fs::write(&p, &good[..good.len() / 2]).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("corrupt"), "{e}");
        std::fs::write(&p, b"garbage").unwrap();
        assert!(load(&p).is_err());
    }
}
