//! CRC-32 checksums: IEEE (bundles, map fingerprints) and Castagnoli (TensorBoard's record
//! framing).

/// The lookup table of the reflected CRC-32 of polynomial `poly`.
const fn table(poly: u32) -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { poly ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

/// CRC-32 (IEEE 802.3, the one of zip and PNG) lookup table.
const CRC_TABLE: [u32; 256] = table(0xEDB8_8320);
/// CRC-32C (Castagnoli, the one of TFRecord files) lookup table.
const CRC32C_TABLE: [u32; 256] = table(0x82F6_3B78);

fn checksum(table: &[u32; 256], bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c = table[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

/// CRC-32 (IEEE) of `bytes`; `crc32(b"123456789") == 0xCBF4_3926`.
pub fn crc32(bytes: &[u8]) -> u32 {
    checksum(&CRC_TABLE, bytes)
}

/// CRC-32C (Castagnoli) of `bytes`; `crc32c(b"123456789") == 0xE306_9283`.
pub fn crc32c(bytes: &[u8]) -> u32 {
    checksum(&CRC32C_TABLE, bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_values_of_both_polynomials() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
    }
}
