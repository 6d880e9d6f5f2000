//! CRC-16/CCITT-FALSE: polynomial `0x1021` (x¹⁶ + x¹² + x⁵ + 1), initial value `0xFFFF`,
//! input and output not reflected, no final XOR. Its check value (the CRC of the ASCII
//! bytes `"123456789"`) is `0x29B1`. It detects every error of one, two or three bits and
//! every odd number of flipped bits in a frame of this protocol's size, and every burst
//! of at most 16 bits; any other corruption passes with probability 2⁻¹⁶.

/// Lookup table, one entry per leading byte, built at compile time.
const TABLE: [u16; 256] = {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// CRC-16/CCITT-FALSE of `data`.
///
/// ```
/// assert_eq!(dmpc_hw::crc::crc16_ccitt_false(b"123456789"), 0x29B1);
/// ```
#[must_use]
pub fn crc16_ccitt_false(data: &[u8]) -> u16 {
    data.iter().fold(0xFFFF, |crc, &byte| {
        (crc << 8) ^ TABLE[usize::from((crc >> 8) as u8 ^ byte)]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-by-bit reference, straight from the definition.
    fn reference(data: &[u8]) -> u16 {
        let mut crc: u16 = 0xFFFF;
        for &byte in data {
            crc ^= u16::from(byte) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 {
                    (crc << 1) ^ 0x1021
                } else {
                    crc << 1
                };
            }
        }
        crc
    }

    #[test]
    fn check_value() {
        assert_eq!(crc16_ccitt_false(b"123456789"), 0x29B1);
        assert_eq!(crc16_ccitt_false(b""), 0xFFFF);
    }

    #[test]
    fn table_matches_the_bitwise_definition() {
        let data: Vec<u8> = (0..=255u8).chain((0..=255u8).rev()).collect();
        for end in [1, 2, 7, 100, data.len()] {
            assert_eq!(crc16_ccitt_false(&data[..end]), reference(&data[..end]));
        }
    }

    #[test]
    fn every_single_and_double_bit_flip_is_detected() {
        // A SET_TILT body: type, seq, len, pitch, roll.
        let body = [0x01, 0x2A, 0x04, 0xA0, 0x0F, 0x90, 0xE8];
        let good = crc16_ccitt_false(&body);
        let bits = body.len() * 8;
        for i in 0..bits {
            for j in i..bits {
                let mut bad = body;
                bad[i / 8] ^= 1 << (i % 8);
                if j != i {
                    bad[j / 8] ^= 1 << (j % 8);
                }
                assert_ne!(crc16_ccitt_false(&bad), good, "flips {i}, {j}");
            }
        }
    }
}
