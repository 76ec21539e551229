//! [`Model::parse`]: every check a blob must pass before inference reads it. Each loop is
//! bounded by the tensor count (at most [`MAX_TENSORS`]) or a tensor's length.

use super::config::ModelConfig;
use super::format::{
    ALIGN, CRC_LEN, DType, ENTRY_LEN, HEADER_LEN, MAGIC, MAX_TENSORS, NET_LEVEL, ROLE_COUNT, Role,
    TABLE_OFFSET, TensorEntry, VERSION, header, read_u16, read_u32,
};
use super::{
    Model, NONE, Net, Precision, SLOTS_PER_NET, is_final, layer_layout, required_roles, slot,
};
use crate::arch::{ENCODER_LAYERS, SHAPE_LAYERS};
use crate::error::Error;

/// The largest reduction an int8 layer may have: `65536 * 255 * 127 < 2^31`, so the i32
/// accumulator cannot overflow.
pub const MAX_INT8_REDUCTION: usize = 65536;

/// (Not inlined: on a device its frame, the tensor table's checks, is gone before the
/// networks run: 2.9 KB less peak stack in the plain firmware.)
#[inline(never)]
pub(super) fn parse(bytes: &[u8]) -> Result<Model<'_>, Error> {
    let len = bytes.len();
    let min = TABLE_OFFSET + CRC_LEN;
    if len < min {
        return Err(Error::Truncated {
            needed: min,
            actual: len,
        });
    }
    if bytes.get(..4) != Some(&MAGIC[..]) {
        return Err(Error::BadMagic);
    }
    let u32_at = |at| read_u32(bytes, at).map(|v| v as usize).unwrap_or(0);
    let version = read_u16(bytes, header::VERSION).unwrap_or(0);
    if version != VERSION {
        return Err(Error::UnsupportedVersion { version });
    }
    let precision = match read_u16(bytes, header::PRECISION) {
        Some(0) => Precision::F32,
        Some(1) => Precision::Int8,
        _ => return Err(Error::InvalidHeader),
    };
    let count = u32_at(header::TENSOR_COUNT);
    let payload_offset = u32_at(header::PAYLOAD_OFFSET);
    let payload_len = u32_at(header::PAYLOAD_LEN);
    let needed = payload_offset
        .saturating_add(payload_len)
        .saturating_add(CRC_LEN);
    if needed != len {
        return Err(Error::Truncated {
            needed,
            actual: len,
        });
    }
    let reserved = bytes
        .get(header::PAYLOAD_LEN + 4..HEADER_LEN)
        .unwrap_or(&[]);
    let table_end = TABLE_OFFSET + count.min(MAX_TENSORS) * ENTRY_LEN;
    if count > MAX_TENSORS
        || payload_offset % ALIGN != 0
        || payload_offset < table_end
        || reserved.iter().any(|&b| b != 0)
    {
        return Err(Error::InvalidHeader);
    }
    let body = bytes.get(..len - CRC_LEN).unwrap_or(&[]);
    let stored = read_u32(bytes, len - CRC_LEN).unwrap_or(0);
    let computed = super::crc32(body);
    if stored != computed {
        return Err(Error::ChecksumMismatch { stored, computed });
    }
    let config = ModelConfig::from_bytes(bytes.get(HEADER_LEN..).unwrap_or(&[]))?;
    let mut model = Model {
        bytes,
        config,
        precision,
        index: [[NONE; ROLE_COUNT]; 2 * SLOTS_PER_NET],
    };
    index_entries(
        &mut model,
        count,
        payload_offset,
        payload_offset + payload_len,
    )?;
    check_layers(&model)?;
    Ok(model)
}

/// Decodes every entry, checks it on its own, and records it in the index.
fn index_entries(
    model: &mut Model<'_>,
    count: usize,
    start: usize,
    end: usize,
) -> Result<(), Error> {
    let mut prev_end = start;
    for i in 0..count {
        let at = TABLE_OFFSET + i * ENTRY_LEN;
        let raw = model.bytes.get(at..at + ENTRY_LEN).unwrap_or(&[]);
        let bad = Error::InvalidTensor { index: i };
        let e = TensorEntry::from_bytes(raw).ok_or(bad)?;
        // (`byte_len` is `None` for an unknown type.)
        let (Some(role), Some(n)) = (Role::from_code(e.role), e.byte_len()) else {
            return Err(bad);
        };
        let offset = e.offset as usize;
        let ok = offset.is_multiple_of(ALIGN)
            && offset >= prev_end
            && offset.checked_add(n).is_some_and(|x| x <= end);
        if !ok {
            return Err(bad);
        }
        prev_end = offset + n;
        let s = slot(e.net, usize::from(e.layer)).ok_or(bad)?;
        let cell = model
            .index
            .get_mut(s)
            .and_then(|r| r.get_mut(role.slot()))
            .ok_or(bad)?;
        if *cell != NONE {
            return Err(Error::MissingTensor {
                net: e.net,
                layer: e.layer,
                role: e.role,
            });
        }
        *cell = i as u16;
    }
    Ok(())
}

/// What one tensor must look like: its type, its dims, and whether its values must be
/// checked against a range.
struct Expect {
    dtype: DType,
    dims: [usize; 2],
    range: Option<(i64, i64)>,
}

/// Checks that every layer has exactly the tensors it needs, of the right type, shape and
/// values, and that no tensor belongs to nothing.
fn check_layers(model: &Model<'_>) -> Result<(), Error> {
    let int8 = model.precision == Precision::Int8;
    let mut used = [[false; ROLE_COUNT]; 2 * SLOTS_PER_NET];
    for net in [Net::Shape, Net::Pose] {
        let list_len = match net {
            Net::Shape => SHAPE_LAYERS,
            Net::Pose => ENCODER_LAYERS + model.config.net.pose_head_count(),
        };
        for i in 0..list_len {
            let Some(l) = layer_layout(&model.config, net, i) else {
                return Err(Error::InvalidConfig);
            };
            if int8 && l.reduction > MAX_INT8_REDUCTION {
                return Err(Error::InvalidConfig);
            }
            let final_layer = is_final(net, i, &model.config);
            for role in required_roles(&l.layer, final_layer, model.precision) {
                let (rows, real) = (l.rows, if int8 { DType::I32 } else { DType::F32 });
                let e = match role {
                    Role::Weight => Expect {
                        dtype: if int8 { DType::I8 } else { DType::F32 },
                        dims: [rows, l.reduction],
                        range: None,
                    },
                    Role::Bias => vector(real, rows, None),
                    Role::Multiplier | Role::NegMultiplier => {
                        vector(DType::I32, rows, Some((0, i64::from(i32::MAX))))
                    }
                    Role::Shift | Role::NegShift => vector(DType::I8, rows, Some((1, 62))),
                    Role::OutputScale => vector(DType::F32, 1, None),
                    Role::OutputZeroPoint => vector(DType::I32, 1, Some((-128, 127))),
                    Role::Table => vector(DType::U16, 257, None),
                    _ => return Err(Error::InvalidConfig),
                };
                check_tensor(model, net, i, role, &e)?;
                mark(&mut used, net, i, role);
            }
        }
        if int8 {
            let level = usize::from(NET_LEVEL);
            let table = Expect {
                dtype: DType::I16,
                dims: [3, 256],
                range: Some((-255, 255)),
            };
            check_tensor(model, net, level, Role::InputTable, &table)?;
            check_tensor(
                model,
                net,
                level,
                Role::InputScale,
                &vector(DType::F32, 1, None),
            )?;
            let zp = vector(DType::I32, 1, Some((-128, 127)));
            check_tensor(model, net, level, Role::InputZeroPoint, &zp)?;
            for role in [Role::InputTable, Role::InputScale, Role::InputZeroPoint] {
                mark(&mut used, net, level, role);
            }
        }
    }
    for (s, row) in model.index.iter().enumerate() {
        for (r, &i) in row.iter().enumerate() {
            if i != NONE && !used.get(s).and_then(|u| u.get(r)).copied().unwrap_or(false) {
                return Err(Error::InvalidTensor {
                    index: usize::from(i),
                });
            }
        }
    }
    Ok(())
}

fn vector(dtype: DType, n: usize, range: Option<(i64, i64)>) -> Expect {
    Expect {
        dtype,
        dims: [n, 1],
        range,
    }
}

fn mark(used: &mut [[bool; ROLE_COUNT]; 2 * SLOTS_PER_NET], net: Net, layer: usize, role: Role) {
    if let Some(cell) = slot(net.code(), layer)
        .and_then(|s| used.get_mut(s))
        .and_then(|r| r.get_mut(role.slot()))
    {
        *cell = true;
    }
}

fn check_tensor(
    model: &Model<'_>,
    net: Net,
    layer: usize,
    role: Role,
    e: &Expect,
) -> Result<(), Error> {
    let missing = Error::MissingTensor {
        net: net.code(),
        layer: layer.min(255) as u8,
        role: role as u8,
    };
    let t = model.tensor(net, layer, role).ok_or(missing)?;
    let index = slot(net.code(), layer)
        .and_then(|s| model.index.get(s))
        .and_then(|r| r.get(role.slot()))
        .map_or(0, |&i| usize::from(i));
    let bad = Error::InvalidTensor { index };
    if t.dtype != e.dtype || [t.rows, t.cols] != e.dims {
        return Err(bad);
    }
    let n = t.rows * t.cols;
    match t.dtype {
        DType::F32 => {
            if !(0..n).all(|i| super::config::finite(t.f32_at(i))) {
                return Err(bad);
            }
        }
        DType::I32 | DType::I16 | DType::I8 => {
            if let Some((lo, hi)) = e.range {
                let v = |i: usize| match t.dtype {
                    DType::I32 => i64::from(t.i32_at(i)),
                    DType::I16 => i64::from(t.i16_at(i)),
                    _ => i64::from(t.i8_at(i)),
                };
                if !(0..n).all(|i| (lo..=hi).contains(&v(i))) {
                    return Err(bad);
                }
            }
        }
        DType::U16 => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY_INT8: &[u8] = include_bytes!("../../../fuzz/seeds/tiny-int8.mvc");

    /// `b` with its CRC made right again.
    fn fixed(mut b: std::vec::Vec<u8>) -> std::vec::Vec<u8> {
        let n = b.len() - CRC_LEN;
        let crc = super::super::crc32(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// The table entries of `b`, with their byte offsets.
    fn entries(b: &[u8]) -> std::vec::Vec<(usize, TensorEntry)> {
        let count = read_u32(b, header::TENSOR_COUNT).unwrap() as usize;
        (0..count)
            .map(|i| {
                let at = TABLE_OFFSET + i * ENTRY_LEN;
                (at, TensorEntry::from_bytes(&b[at..]).unwrap())
            })
            .collect()
    }

    #[test]
    fn shifts_are_bytes_in_range_and_role_3_is_gone() {
        assert!(Model::parse(TINY_INT8).is_ok());
        let shifts: std::vec::Vec<_> = entries(TINY_INT8)
            .into_iter()
            .filter(|(_, e)| e.role == Role::Shift as u8 || e.role == Role::NegShift as u8)
            .collect();
        assert!(!shifts.is_empty());
        for (_, e) in &shifts {
            assert_eq!(e.dtype, DType::I8 as u8);
            assert_eq!(e.byte_len(), Some(e.dims[0] as usize));
        }
        let (_, e) = shifts[0];
        let at = e.offset as usize;
        for (v, ok) in [
            (1u8, true),
            (62, true),
            (0, false),
            (63, false),
            (0xFF, false),
        ] {
            let mut b = TINY_INT8.to_vec();
            b[at] = v;
            let b = fixed(b);
            let r = Model::parse(&b);
            assert_eq!(r.is_ok(), ok, "shift {v}: {:?}", r.as_ref().err());
            if !ok {
                assert!(matches!(r, Err(Error::InvalidTensor { .. })));
            }
        }
        // Version 2's weight scales (role 3) are no longer a role.
        let (entry_at, _) = entries(TINY_INT8)[0];
        let mut b = TINY_INT8.to_vec();
        b[entry_at + 2] = 3;
        assert!(matches!(
            Model::parse(&fixed(b)),
            Err(Error::InvalidTensor { index: 0 })
        ));
    }
}
