//! CRC-32 (IEEE 802.3, the one of zlib, PNG and gzip: reflected polynomial `0xEDB88320`,
//! initial value and final XOR `0xFFFFFFFF`), table-driven one byte at a time. The table is
//! built at compile time, so the crate needs no dependency and no runtime initialisation;
//! on wasm32 it is built on the stack by each [`update`] instead (2,048 shifts, a few
//! microseconds against the milliseconds of a model blob's bytes): 1 KB less module.

/// The reflected polynomial.
const POLY: u32 = 0xEDB8_8320;

/// The 256-entry table of the reflected polynomial.
#[cfg(not(target_arch = "wasm32"))]
const TABLE: [u32; 256] = table_of(POLY);

/// The table of the reflected polynomial `poly`.
const fn table_of(poly: u32) -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { poly ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        table[n] = c;
        n += 1;
    }
    table
}

/// Continues a CRC-32 over more bytes: `update(update(!0, a), b)` then `!` equals
/// [`crc32`]`(a ++ b)`. Start from `0xFFFF_FFFF` and invert the result.
pub fn update(mut crc: u32, bytes: &[u8]) -> u32 {
    // (`black_box`: else LLVM folds the loop back into a table in the module.)
    #[cfg(target_arch = "wasm32")]
    let table = &table_of(core::hint::black_box(POLY));
    #[cfg(not(target_arch = "wasm32"))]
    let table = &TABLE;
    for &b in bytes {
        crc = table[((crc ^ u32::from(b)) & 0xFF) as usize] ^ (crc >> 8);
    }
    crc
}

/// The CRC-32 of `bytes`.
///
/// ```
/// assert_eq!(mvc_infer::model::crc32(b"123456789"), 0xCBF4_3926);
/// ```
pub fn crc32(bytes: &[u8]) -> u32 {
    !update(0xFFFF_FFFF, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_vectors() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"a"), 0xE8B7_BE43);
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
        let (a, b) = b"123456789".split_at(4);
        assert_eq!(!update(update(0xFFFF_FFFF, a), b), 0xCBF4_3926);
    }
}
