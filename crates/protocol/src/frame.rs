//! Framing: sync word, kind, length, header check byte, payload, CRC-32; and a parser that resynchronises.
//!
//! ```text
//! offset  size  field
//! 0       2     sync 0xA5 0x5A
//! 2       1     kind
//! 3       2     payload length n, little-endian, n <= MAX_PAYLOAD
//! 5       1     CRC-8 (poly 0x07, init 0) over bytes 0..5
//! 6       n     payload
//! 6+n     4     CRC-32 (IEEE 802.3), little-endian, over bytes 2..6+n
//! ```
//! The header check lets the parser reject a corrupted length at once instead of waiting for bytes that
//! will never form a frame; the CRC-32 makes a misread frame practically impossible (2^-32 per attempt).

use alloc::vec::Vec;

pub const SYNC: [u8; 2] = [0xA5, 0x5A];
pub const HEADER_LEN: usize = 6;
pub const TRAILER_LEN: usize = 4;
pub const MAX_PAYLOAD: usize = 1024;
pub const MAX_FRAME: usize = HEADER_LEN + MAX_PAYLOAD + TRAILER_LEN;

/// CRC-8 with polynomial 0x07, initial value 0, no reflection (CRC-8/SMBUS).
pub fn crc8(bytes: &[u8]) -> u8 {
    let mut crc = 0u8;
    for &b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x07
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Appends one complete frame to `out`. Payloads longer than [`MAX_PAYLOAD`] are a programming error of
/// the encoder and are truncated by no one: the caller guarantees the bound (checked in debug builds).
pub fn encode_frame(kind: u8, payload: &[u8], out: &mut Vec<u8>) {
    debug_assert!(payload.len() <= MAX_PAYLOAD);
    let start = out.len();
    let len = payload.len().min(MAX_PAYLOAD) as u16;
    out.extend_from_slice(&SYNC);
    out.push(kind);
    out.extend_from_slice(&len.to_le_bytes());
    let hcrc = crc8(&out[start..start + 5]);
    out.push(hcrc);
    out.extend_from_slice(&payload[..usize::from(len)]);
    let crc = crc32fast::hash(&out[start + 2..]);
    out.extend_from_slice(&crc.to_le_bytes());
}

/// Why the parser passed over bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkipReason {
    /// Bytes that do not start with a sync word.
    NoSync,
    /// A sync word whose header check byte or length is wrong.
    BadHeader,
    /// A frame with a valid header whose CRC-32 does not match.
    BadCrc { kind: u8, payload_len: u16 },
    /// Bytes of an incomplete frame dropped because the link was reset or the stream ended.
    Truncated,
}

/// One item from the parser.
#[derive(Debug, PartialEq, Eq)]
pub enum ParsedFrame<'a> {
    Frame {
        kind: u8,
        payload: &'a [u8],
        /// Stream offset of the frame's first byte.
        offset: u64,
    },
    Skipped {
        offset: u64,
        len: u64,
        /// The reason for the first skipped byte of the run.
        reason: SkipReason,
    },
}

/// Streaming frame parser: push bytes in, pull frames and skipped runs out. Never panics, never waits for
/// more than one maximal frame before deciding.
#[derive(Debug, Default)]
pub struct FrameParser {
    buf: Vec<u8>,
    pos: usize,
    /// Stream offset of `buf[0]`.
    base_offset: u64,
    skip: Option<(u64, u64, SkipReason)>,
}

impl FrameParser {
    pub fn new() -> FrameParser {
        FrameParser::default()
    }

    pub fn push(&mut self, bytes: &[u8]) {
        if self.pos > 0 && self.pos >= self.buf.len() / 2 {
            self.buf.drain(..self.pos);
            self.base_offset += self.pos as u64;
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Bytes received and not yet consumed.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Stream offset of the next unconsumed byte.
    pub fn offset(&self) -> u64 {
        self.base_offset + self.pos as u64
    }

    fn skip_bytes(&mut self, n: usize, reason: SkipReason) {
        let at = self.offset();
        match &mut self.skip {
            Some((_, len, _)) => *len += n as u64,
            None => self.skip = Some((at, n as u64, reason)),
        }
        self.pos += n;
    }

    /// Drops everything buffered (e.g. after a link reset) and reports it, with any pending skipped run.
    pub fn discard_buffered(&mut self) -> Option<ParsedFrame<'static>> {
        let left = self.buffered();
        if left > 0 {
            self.skip_bytes(left, SkipReason::Truncated);
        }
        self.skip
            .take()
            .map(|(offset, len, reason)| ParsedFrame::Skipped {
                offset,
                len,
                reason,
            })
    }

    /// The next frame or skipped run, or `None` when more bytes are needed.
    pub fn next_frame(&mut self) -> Option<ParsedFrame<'_>> {
        loop {
            let avail = &self.buf[self.pos..];
            if avail.len() < 2 {
                return None;
            }
            if avail[..2] != SYNC {
                // Skip to the next possible sync start, keeping a trailing 0xA5 that may begin one.
                let next = avail[1..]
                    .windows(2)
                    .position(|w| w == SYNC)
                    .map(|i| i + 1)
                    .unwrap_or(if avail[avail.len() - 1] == SYNC[0] {
                        avail.len() - 1
                    } else {
                        avail.len()
                    });
                self.skip_bytes(next, SkipReason::NoSync);
                continue;
            }
            if avail.len() < HEADER_LEN {
                return None;
            }
            let len = usize::from(u16::from_le_bytes([avail[3], avail[4]]));
            if crc8(&avail[..5]) != avail[5] || len > MAX_PAYLOAD {
                self.skip_bytes(1, SkipReason::BadHeader);
                continue;
            }
            let total = HEADER_LEN + len + TRAILER_LEN;
            if avail.len() < total {
                return None;
            }
            let crc_at = HEADER_LEN + len;
            let want = u32::from_le_bytes([
                avail[crc_at],
                avail[crc_at + 1],
                avail[crc_at + 2],
                avail[crc_at + 3],
            ]);
            if crc32fast::hash(&avail[2..crc_at]) != want {
                let kind = avail[2];
                self.skip_bytes(
                    1,
                    SkipReason::BadCrc {
                        kind,
                        payload_len: len as u16,
                    },
                );
                continue;
            }
            // A valid frame: first report any skipped run before it, then the frame on the next call.
            if let Some((offset, len, reason)) = self.skip.take() {
                return Some(ParsedFrame::Skipped {
                    offset,
                    len,
                    reason,
                });
            }
            let offset = self.offset();
            let start = self.pos;
            self.pos += total;
            return Some(ParsedFrame::Frame {
                kind: self.buf[start + 2],
                payload: &self.buf[start + HEADER_LEN..start + crc_at],
                offset,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(p: &mut FrameParser) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        while let Some(item) = p.next_frame() {
            if let ParsedFrame::Frame { kind, payload, .. } = item {
                out.push((kind, payload.to_vec()));
            }
        }
        out
    }

    #[test]
    fn crc8_matches_the_smbus_check_value() {
        // CRC-8/SMBUS check value for "123456789".
        assert_eq!(crc8(b"123456789"), 0xF4);
    }

    #[test]
    fn frames_survive_byte_by_byte_delivery() {
        let mut bytes = Vec::new();
        encode_frame(7, &[1, 2, 3], &mut bytes);
        encode_frame(8, &[], &mut bytes);
        let mut p = FrameParser::new();
        let mut got = Vec::new();
        for b in &bytes {
            p.push(core::slice::from_ref(b));
            got.extend(frames(&mut p));
        }
        assert_eq!(got, vec![(7, vec![1, 2, 3]), (8, vec![])]);
    }

    #[test]
    fn a_corrupted_frame_is_skipped_and_the_next_one_found() {
        let mut bytes = Vec::new();
        encode_frame(1, &[9; 40], &mut bytes);
        let second = bytes.len();
        encode_frame(2, &[5; 10], &mut bytes);
        bytes[20] ^= 0x10;
        let mut p = FrameParser::new();
        p.push(&bytes);
        let first = p.next_frame();
        assert_eq!(
            first,
            Some(ParsedFrame::Skipped {
                offset: 0,
                len: second as u64,
                reason: SkipReason::BadCrc {
                    kind: 1,
                    payload_len: 40
                }
            })
        );
        assert_eq!(frames(&mut p), vec![(2, vec![5; 10])]);
    }

    #[test]
    fn a_corrupted_length_does_not_swallow_following_frames() {
        let mut bytes = Vec::new();
        encode_frame(1, &[0; 8], &mut bytes);
        encode_frame(2, &[1; 8], &mut bytes);
        bytes[4] = 0x03; // length high byte: 768 + 8, header check now fails
        let mut p = FrameParser::new();
        p.push(&bytes);
        assert_eq!(frames(&mut p), vec![(2, vec![1; 8])]);
    }
}
