//! Assembles a `.mvc` blob: the fixed header, the config, the tensor table, the payload with
//! every tensor at a multiple of 16 bytes, and the CRC-32, all from
//! [`mvc_infer::model::format`] (so the writer and the parser share one definition).

use anyhow::{Result, bail};
use mvc_infer::model::format::{
    ALIGN, CRC_LEN, DType, HEADER_LEN, MAGIC, MAX_TENSORS, Role, TABLE_OFFSET, TensorEntry,
    VERSION, align_up, header,
};
use mvc_infer::model::{ModelConfig, Net, Precision, crc32};

/// One tensor to write.
#[derive(Clone, Debug)]
pub struct TensorOut {
    /// Network.
    pub net: Net,
    /// Layer index, or [`mvc_infer::model::format::NET_LEVEL`].
    pub layer: u8,
    /// Role.
    pub role: Role,
    /// Element type.
    pub dtype: DType,
    /// Rows and columns.
    pub dims: [u32; 2],
    /// Little-endian bytes.
    pub bytes: Vec<u8>,
}

impl TensorOut {
    /// An f32 tensor.
    pub fn f32(net: Net, layer: usize, role: Role, dims: [usize; 2], v: &[f32]) -> TensorOut {
        Self::new(
            net,
            layer,
            role,
            DType::F32,
            dims,
            v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        )
    }

    /// An i32 tensor.
    pub fn i32(net: Net, layer: usize, role: Role, dims: [usize; 2], v: &[i32]) -> TensorOut {
        Self::new(
            net,
            layer,
            role,
            DType::I32,
            dims,
            v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        )
    }

    /// An i16 tensor.
    pub fn i16(net: Net, layer: usize, role: Role, dims: [usize; 2], v: &[i16]) -> TensorOut {
        Self::new(
            net,
            layer,
            role,
            DType::I16,
            dims,
            v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        )
    }

    /// A u16 tensor.
    pub fn u16(net: Net, layer: usize, role: Role, dims: [usize; 2], v: &[u16]) -> TensorOut {
        Self::new(
            net,
            layer,
            role,
            DType::U16,
            dims,
            v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        )
    }

    /// An i8 tensor.
    pub fn i8(net: Net, layer: usize, role: Role, dims: [usize; 2], v: &[i8]) -> TensorOut {
        Self::new(
            net,
            layer,
            role,
            DType::I8,
            dims,
            v.iter().map(|&x| x as u8).collect(),
        )
    }

    fn new(
        net: Net,
        layer: usize,
        role: Role,
        dtype: DType,
        dims: [usize; 2],
        bytes: Vec<u8>,
    ) -> TensorOut {
        TensorOut {
            net,
            layer: layer.min(255) as u8,
            role,
            dtype,
            dims: dims.map(|d| d as u32),
            bytes,
        }
    }
}

/// The blob of a config and its tensors.
///
/// # Errors
/// When there are more than [`MAX_TENSORS`] tensors or the blob would exceed 4 GiB.
pub fn write_blob(
    config: &ModelConfig,
    precision: Precision,
    tensors: &[TensorOut],
) -> Result<Vec<u8>> {
    if tensors.len() > MAX_TENSORS {
        bail!(
            "{} tensors, the format holds at most {MAX_TENSORS}",
            tensors.len()
        );
    }
    let table_end = TABLE_OFFSET + tensors.len() * mvc_infer::model::format::ENTRY_LEN;
    let payload_offset = align_up(table_end);
    let mut payload = Vec::new();
    let mut entries = Vec::new();
    for t in tensors {
        let offset = payload_offset + payload.len();
        entries.push(TensorEntry {
            net: t.net.code(),
            layer: t.layer,
            role: t.role as u8,
            dtype: t.dtype as u8,
            dims: t.dims,
            offset: u32::try_from(offset)?,
        });
        debug_assert_eq!(
            entries.last().and_then(|e| e.byte_len()),
            Some(t.bytes.len())
        );
        payload.extend_from_slice(&t.bytes);
        payload.resize(align_up(payload.len()), 0);
    }
    let mut b = vec![0u8; payload_offset];
    b[header::MAGIC..header::MAGIC + 4].copy_from_slice(&MAGIC);
    b[header::VERSION..header::VERSION + 2].copy_from_slice(&VERSION.to_le_bytes());
    b[header::PRECISION..header::PRECISION + 2].copy_from_slice(&precision.code().to_le_bytes());
    let put = |b: &mut Vec<u8>, at: usize, v: usize| -> Result<()> {
        b[at..at + 4].copy_from_slice(&u32::try_from(v)?.to_le_bytes());
        Ok(())
    };
    put(&mut b, header::TENSOR_COUNT, tensors.len())?;
    put(&mut b, header::PAYLOAD_OFFSET, payload_offset)?;
    put(&mut b, header::PAYLOAD_LEN, payload.len())?;
    b[HEADER_LEN..TABLE_OFFSET].copy_from_slice(&config.to_bytes());
    for (i, e) in entries.iter().enumerate() {
        let at = TABLE_OFFSET + i * mvc_infer::model::format::ENTRY_LEN;
        b[at..at + mvc_infer::model::format::ENTRY_LEN].copy_from_slice(&e.to_bytes());
    }
    debug_assert_eq!(payload_offset % ALIGN, 0);
    b.extend_from_slice(&payload);
    let crc = crc32(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    debug_assert_eq!(CRC_LEN, 4);
    Ok(b)
}
