//! CRC-32 (IEEE 802.3, the one of zlib, PNG and gzip: reflected polynomial `0xEDB88320`,
//! initial value and final XOR `0xFFFFFFFF`), table-driven one byte at a time. The table is
//! built at compile time, so the crate needs no dependency and no runtime initialisation.

/// The 256-entry table of the reflected polynomial.
const TABLE: [u32; 256] = make_table();

const fn make_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut n = 0;
    while n < 256 {
        let mut c = n as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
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
    for &b in bytes {
        crc = TABLE[((crc ^ u32::from(b)) & 0xFF) as usize] ^ (crc >> 8);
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
