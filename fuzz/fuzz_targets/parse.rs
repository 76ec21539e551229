//! The `.mvc` parser on arbitrary bytes: it must return a model or a typed error, never
//! panic or hang. Each input is parsed as is, and again with its CRC-32 recomputed (so the
//! mutations reach the checks behind the checksum); a model that parses is then read through
//! its accessors and its arena size.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mvc_infer::model::format::{CRC_LEN, ROLE_COUNT};
use mvc_infer::model::{Model, Net, Role, crc32};

fn exercise(bytes: &[u8]) {
    if let Ok(m) = Model::parse(bytes) {
        let _ = m.arena_len();
        for net in [Net::Shape, Net::Pose] {
            for layer in 0..=255usize {
                for code in 1..=ROLE_COUNT as u8 {
                    if let Some(role) = Role::from_code(code) {
                        if let Some(t) = m.tensor(net, layer, role) {
                            let _ = (t.f32_at(t.rows), t.row(t.rows / 2).len());
                        }
                    }
                }
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    exercise(data);
    if data.len() >= CRC_LEN {
        let mut fixed = data.to_vec();
        let n = fixed.len() - CRC_LEN;
        let crc = crc32(&fixed[..n]);
        fixed[n..].copy_from_slice(&crc.to_le_bytes());
        exercise(&fixed);
    }
});
