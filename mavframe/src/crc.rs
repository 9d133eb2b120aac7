//! The MAVLink checksum (CRC-16/MCRF4XX: the X.25 polynomial reflected, 0x8408, from 0xFFFF, no
//! final xor) byte-at-a-time from a table built at compile time. The `mavlink` crate's
//! `calculate_crc` gives the same value; this one is the hot path of every frame checked.

/// The checksum of `data` followed by the message's CRC_EXTRA byte, as the frame carries it.
pub fn mavlink_crc(data: &[u8], extra_crc: u8) -> u16 {
    let mut crc = 0xFFFFu16;
    for &b in data.iter().chain(std::iter::once(&extra_crc)) {
        crc = (crc >> 8) ^ TABLE[usize::from((crc as u8) ^ b)];
    }
    crc
}

const TABLE: [u16; 256] = table();

const fn table() -> [u16; 256] {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u16;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0x8408
            } else {
                c >> 1
            };
            bit += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agrees_with_the_mavlink_crate_on_any_bytes() {
        // A deterministic spread of lengths and contents (xorshift), the empty slice included.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for len in 0..300 {
            let data: Vec<u8> = (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            let extra = (len * 37) as u8;
            assert_eq!(
                mavlink_crc(&data, extra),
                mavlink::calculate_crc(&data, extra),
                "len {len}"
            );
        }
    }

    #[test]
    fn the_check_value_of_crc16_mcrf4xx() {
        // "123456789" without an extra byte is the catalogue's check value 0x6F91; with one,
        // it is the same register run over one byte more.
        let mut crc = 0xFFFFu16;
        for &b in b"123456789" {
            crc = (crc >> 8) ^ TABLE[usize::from((crc as u8) ^ b)];
        }
        assert_eq!(crc, 0x6F91);
    }
}
