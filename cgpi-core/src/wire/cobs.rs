//! Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999).
//!
//! Owns: encoding a byte string without zeros and decoding it in place.
//! Must not touch: framing policy (the 0x00 delimiter is added by `frame`).

/// Largest encoding of `len` bytes: one code byte per started 254-byte block.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encodes `src` into `dst` (no trailing delimiter); `None` if `dst` is too short.
pub fn encode(src: &[u8], dst: &mut [u8]) -> Option<usize> {
    let mut code_at = 0usize;
    let mut out = 1usize;
    let mut code = 1u8;
    for &b in src {
        if b == 0 {
            *dst.get_mut(code_at)? = code;
            code_at = out;
            out += 1;
            code = 1;
        } else {
            *dst.get_mut(out)? = b;
            out += 1;
            code += 1;
            if code == 0xFF {
                *dst.get_mut(code_at)? = code;
                code_at = out;
                out += 1;
                code = 1;
            }
        }
    }
    *dst.get_mut(code_at)? = code;
    Some(out)
}

/// Decodes a COBS block (without delimiter) in place; returns the decoded
/// length, or `None` if the block is not a valid encoding (a zero byte, or a
/// code pointing past the end).
pub fn decode_in_place(buf: &mut [u8]) -> Option<usize> {
    let len = buf.len();
    let mut read = 0usize;
    let mut write = 0usize;
    while read < len {
        let code = usize::from(*buf.get(read)?);
        if code == 0 || read + code > len {
            return None;
        }
        read += 1;
        for _ in 1..code {
            let b = *buf.get(read)?;
            if b == 0 {
                return None;
            }
            *buf.get_mut(write)? = b;
            write += 1;
            read += 1;
        }
        if code < 0xFF && read < len {
            *buf.get_mut(write)? = 0;
            write += 1;
        }
    }
    Some(write)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(src: &[u8], expect: &[u8]) {
        let mut enc = [0u8; 600];
        let n = encode(src, &mut enc);
        assert!(n.is_some(), "encode failed");
        let n = n.unwrap_or(0);
        assert_eq!(&enc[..n], expect);
        assert!(n <= max_encoded_len(src.len()));
        let mut dec = enc;
        let m = decode_in_place(&mut dec[..n]);
        assert_eq!(m.map(|m| &dec[..m]), Some(src));
    }

    #[test]
    fn published_examples() {
        // The examples of the COBS paper / Wikipedia.
        round_trip(&[0x00], &[0x01, 0x01]);
        round_trip(&[0x00, 0x00], &[0x01, 0x01, 0x01]);
        round_trip(&[0x00, 0x11, 0x00], &[0x01, 0x02, 0x11, 0x01]);
        round_trip(&[0x11, 0x22, 0x00, 0x33], &[0x03, 0x11, 0x22, 0x02, 0x33]);
        round_trip(&[0x11, 0x22, 0x33, 0x44], &[0x05, 0x11, 0x22, 0x33, 0x44]);
        round_trip(&[0x11, 0x00, 0x00, 0x00], &[0x02, 0x11, 0x01, 0x01, 0x01]);
        round_trip(&[], &[0x01]);
    }

    #[test]
    fn long_runs() {
        let ones: [u8; 254] = [1; 254];
        let mut expect = [1u8; 256];
        expect[0] = 0xFF;
        expect[255] = 0x01;
        round_trip(&ones, &expect);
        let mut src = [7u8; 520];
        src[300] = 0;
        let mut enc = [0u8; 600];
        let n = encode(&src, &mut enc).unwrap_or(0);
        assert!(n > 0 && !enc[..n].contains(&0));
        let m = decode_in_place(&mut enc[..n]);
        assert_eq!(m.map(|m| &enc[..m]), Some(&src[..]));
    }

    #[test]
    fn rejects_bad_blocks() {
        assert_eq!(decode_in_place(&mut [0x05, 0x11]), None);
        assert_eq!(decode_in_place(&mut [0x03, 0x00, 0x11]), None);
        assert_eq!(decode_in_place(&mut [0x00]), None);
        let mut short = [0u8; 2];
        assert_eq!(encode(&[1, 2, 3], &mut short), None);
    }
}
