//! Framing: `COBS(postcard(message) ++ CRC-32(message), le) ++ 0x00`.
//!
//! Owns: encoding a message into a frame, [`FrameAccumulator`] (partial
//! reads, resynchronisation on the next 0x00, oversize detection) and
//! decoding a frame's payload with its CRC checked *before* the message is
//! parsed. Must not touch: what the messages mean.

use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

use super::cobs;
use super::LinkError;

/// CRC-32/ISO-HDLC (the zlib / Ethernet CRC-32: poly 0x04C11DB7, reflected,
/// init and xorout 0xFFFFFFFF), written little-endian after the payload.
pub const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Frame delimiter.
pub const DELIMITER: u8 = 0x00;

/// Bytes of a frame (with delimiter) that carries at most `payload` bytes of postcard.
pub const fn frame_len(payload: usize) -> usize {
    cobs::max_encoded_len(payload + 4) + 1
}

/// The largest frame a message type can produce.
pub const fn max_frame_len<T: MaxSize>() -> usize {
    frame_len(T::POSTCARD_MAX_SIZE)
}

/// Encodes `msg` as a complete frame into `out` using `scratch` for the raw
/// payload; returns the frame (delimiter included).
pub fn encode<'o, T: Serialize>(
    msg: &T,
    scratch: &mut [u8],
    out: &'o mut [u8],
) -> Result<&'o [u8], LinkError> {
    let used = postcard::to_slice(msg, scratch)
        .map_err(|_| LinkError::Oversize)?
        .len();
    let crc = CRC.checksum(scratch.get(..used).ok_or(LinkError::Oversize)?);
    scratch
        .get_mut(used..used + 4)
        .ok_or(LinkError::Oversize)?
        .copy_from_slice(&crc.to_le_bytes());
    let payload = scratch.get(..used + 4).ok_or(LinkError::Oversize)?;
    let n = cobs::encode(payload, out).ok_or(LinkError::Oversize)?;
    *out.get_mut(n).ok_or(LinkError::Oversize)? = DELIMITER;
    out.get(..n + 1).ok_or(LinkError::Oversize)
}

/// Checks the CRC of a COBS-decoded frame and returns the postcard bytes.
pub fn check_crc(decoded: &[u8]) -> Result<&[u8], LinkError> {
    if decoded.len() < 5 {
        return Err(LinkError::TooShort);
    }
    let (body, tail) = decoded.split_at(decoded.len() - 4);
    let mut le = [0u8; 4];
    le.copy_from_slice(tail);
    if CRC.checksum(body) == u32::from_le_bytes(le) {
        Ok(body)
    } else {
        Err(LinkError::Crc)
    }
}

/// Decodes a CRC-checked payload into a message; bytes after the message
/// are an error (`DeserializeBadEncoding`), not silently ignored.
pub fn decode<'a, T: Deserialize<'a>>(body: &'a [u8]) -> Result<T, postcard::Error> {
    let (msg, rest) = postcard::take_from_bytes(body)?;
    if rest.is_empty() {
        Ok(msg)
    } else {
        Err(postcard::Error::DeserializeBadEncoding)
    }
}

/// What the accumulator made of the bytes up to a delimiter.
#[derive(Debug, PartialEq, Eq)]
pub enum Frame<'a> {
    /// A CRC-checked postcard payload.
    Payload(&'a [u8]),
    /// A frame that failed at the link layer. For `Oversize` the first
    /// bytes of the frame (COBS-decoded as far as they go) are kept in
    /// `prefix`, for diagnostics only: no CRC has verified them, so they
    /// must never name a request (its `seq`) in an answer.
    Bad { error: LinkError, prefix: &'a [u8] },
}

/// Collects serial bytes into frames of at most `B` encoded bytes.
///
/// Feed it any chunking of the byte stream. Empty frames (two delimiters in
/// a row) are skipped, so a sender may start with a 0x00 to resynchronise.
/// After a frame that is too long, everything up to the next 0x00 is dropped.
#[derive(Debug)]
pub struct FrameAccumulator<const B: usize> {
    buf: [u8; B],
    len: usize,
    overflowed: bool,
}

impl<const B: usize> Default for FrameAccumulator<B> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const B: usize> FrameAccumulator<B> {
    pub const fn new() -> Self {
        FrameAccumulator {
            buf: [0; B],
            len: 0,
            overflowed: false,
        }
    }

    /// Bytes held for an incomplete frame.
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Takes one byte; returns a frame when `byte` completes one.
    pub fn push(&mut self, byte: u8) -> Option<Frame<'_>> {
        if byte != DELIMITER {
            if let Some(slot) = self.buf.get_mut(self.len) {
                *slot = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
            }
            return None;
        }
        let len = core::mem::replace(&mut self.len, 0);
        let overflowed = core::mem::replace(&mut self.overflowed, false);
        if len == 0 && !overflowed {
            return None;
        }
        if overflowed {
            let n = cobs_prefix(self.buf.get_mut(..len)?);
            return Some(Frame::Bad {
                error: LinkError::Oversize,
                prefix: self.buf.get(..n).unwrap_or(&[]),
            });
        }
        match cobs::decode_in_place(self.buf.get_mut(..len)?) {
            None => Some(Frame::Bad {
                error: LinkError::Cobs,
                prefix: &[],
            }),
            Some(n) => {
                let decoded = self.buf.get(..n)?;
                match check_crc(decoded) {
                    Ok(body) => Some(Frame::Payload(body)),
                    Err(error) => Some(Frame::Bad { error, prefix: &[] }),
                }
            }
        }
    }
}

/// Decodes as much of a truncated COBS block as is complete, in place;
/// returns the decoded length.
fn cobs_prefix(raw: &mut [u8]) -> usize {
    let mut read = 0usize;
    let mut write = 0usize;
    while let Some(&code) = raw.get(read) {
        let code = usize::from(code);
        if code == 0 {
            break;
        }
        read += 1;
        let mut copied = 1;
        while copied < code {
            match raw.get(read).copied() {
                Some(b) if b != 0 => {
                    if let Some(w) = raw.get_mut(write) {
                        *w = b;
                    }
                    write += 1;
                    read += 1;
                    copied += 1;
                }
                _ => return write,
            }
        }
        if code < 0xFF && read < raw.len() {
            if let Some(w) = raw.get_mut(write) {
                *w = 0;
            }
            write += 1;
        }
    }
    write
}
