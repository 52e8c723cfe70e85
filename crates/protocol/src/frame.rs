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

#[cfg(feature = "alloc")]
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

/// Where encoded bytes go: a `Vec<u8>` on the host, a fixed buffer ([`SliceSink`]) in a firmware
/// without an allocator. Every encoder in this crate writes through it, so both produce the same bytes.
pub trait Sink {
    fn put(&mut self, bytes: &[u8]);
}

#[cfg(feature = "alloc")]
impl Sink for Vec<u8> {
    fn put(&mut self, bytes: &[u8]) {
        self.extend_from_slice(bytes);
    }
}

/// A [`Sink`] over a caller's buffer. A write past its end is not made and marks the sink as
/// overflowed, after which it takes nothing, so an encoder bug can neither write out of bounds nor
/// produce a frame with a hole.
#[derive(Debug)]
pub struct SliceSink<'a> {
    buf: &'a mut [u8],
    len: usize,
    overflowed: bool,
}

impl<'a> SliceSink<'a> {
    pub fn new(buf: &'a mut [u8]) -> SliceSink<'a> {
        SliceSink {
            buf,
            len: 0,
            overflowed: false,
        }
    }

    /// The bytes written so far.
    pub fn written(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether a write did not fit.
    pub fn overflowed(&self) -> bool {
        self.overflowed
    }
}

impl Sink for SliceSink<'_> {
    fn put(&mut self, bytes: &[u8]) {
        // After one write that did not fit nothing more is written: no frame with a hole.
        if self.overflowed {
            return;
        }
        match self.buf.get_mut(self.len..self.len + bytes.len()) {
            Some(dst) => {
                dst.copy_from_slice(bytes);
                self.len += bytes.len();
            }
            None => self.overflowed = true,
        }
    }
}

/// Length of the frame that carries a payload of `payload_len` bytes.
pub const fn frame_len(payload_len: usize) -> usize {
    HEADER_LEN + payload_len + TRAILER_LEN
}

/// Writes one complete frame to `out`. Payloads longer than [`MAX_PAYLOAD`] are a programming error of
/// the encoder and are truncated by no one: the caller guarantees the bound (checked in debug builds).
pub fn encode_frame<S: Sink + ?Sized>(kind: u8, payload: &[u8], out: &mut S) {
    debug_assert!(payload.len() <= MAX_PAYLOAD);
    let len = payload.len().min(MAX_PAYLOAD) as u16;
    let [lo, hi] = len.to_le_bytes();
    let header = [SYNC[0], SYNC[1], kind, lo, hi];
    let hcrc = crc8(&header);
    out.put(&header);
    out.put(&[hcrc]);
    let payload = &payload[..usize::from(len)];
    out.put(payload);
    let mut crc = crc32fast::Hasher::new();
    crc.update(&[kind, lo, hi, hcrc]);
    crc.update(payload);
    out.put(&crc.finalize().to_le_bytes());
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

/// The byte store behind a [`FrameParser`]: a growing `Vec<u8>` on the host, a fixed array
/// ([`FixedBuffer`]) in a firmware without an allocator.
pub trait ParserBuffer {
    fn bytes(&self) -> &[u8];
    /// Appends what fits and returns how many bytes were taken.
    fn append(&mut self, bytes: &[u8]) -> usize;
    /// Forgets the first `n` bytes.
    fn consume_front(&mut self, n: usize);
}

#[cfg(feature = "alloc")]
impl ParserBuffer for Vec<u8> {
    fn bytes(&self) -> &[u8] {
        self
    }

    fn append(&mut self, bytes: &[u8]) -> usize {
        self.extend_from_slice(bytes);
        bytes.len()
    }

    fn consume_front(&mut self, n: usize) {
        self.drain(..n.min(self.len()));
    }
}

/// A parser buffer of `N` bytes (at least one maximal frame, [`MAX_FRAME`], for every frame to fit).
#[derive(Debug)]
pub struct FixedBuffer<const N: usize> {
    buf: [u8; N],
    len: usize,
}

impl<const N: usize> Default for FixedBuffer<N> {
    fn default() -> Self {
        FixedBuffer {
            buf: [0; N],
            len: 0,
        }
    }
}

impl<const N: usize> ParserBuffer for FixedBuffer<N> {
    fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    fn append(&mut self, bytes: &[u8]) -> usize {
        let n = bytes.len().min(N - self.len);
        self.buf[self.len..self.len + n].copy_from_slice(&bytes[..n]);
        self.len += n;
        n
    }

    fn consume_front(&mut self, n: usize) {
        let n = n.min(self.len);
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }
}

/// Streaming frame parser: push bytes in, pull frames and skipped runs out. Never panics, never waits for
/// more than one maximal frame before deciding. A fixed buffer that is full drops what does not fit,
/// which the parser then reports as a skipped (`Truncated`) run once it finds the next frame.
#[derive(Debug, Default)]
pub struct FrameParser<B: ParserBuffer = DefaultBuffer> {
    buf: B,
    pos: usize,
    /// Stream offset of `buf[0]`.
    base_offset: u64,
    skip: Option<(u64, u64, SkipReason)>,
}

/// The host's parser buffer.
#[cfg(feature = "alloc")]
pub type DefaultBuffer = Vec<u8>;
/// Without an allocator the default is room for two maximal frames.
#[cfg(not(feature = "alloc"))]
pub type DefaultBuffer = FixedBuffer<{ 2 * MAX_FRAME }>;

impl FrameParser {
    pub fn new() -> FrameParser {
        FrameParser::default()
    }
}

impl<B: ParserBuffer + Default> FrameParser<B> {
    /// A parser over a buffer of its own kind (e.g. `FrameParser::<FixedBuffer<2100>>::with_buffer()`).
    pub fn with_buffer() -> FrameParser<B> {
        FrameParser {
            buf: B::default(),
            pos: 0,
            base_offset: 0,
            skip: None,
        }
    }
}

impl<B: ParserBuffer> FrameParser<B> {
    /// Forgets everything buffered and the stream position, in place.
    pub fn reset(&mut self) {
        let held = self.buf.bytes().len();
        self.buf.consume_front(held);
        self.pos = 0;
        self.base_offset = 0;
        self.skip = None;
    }

    pub fn push(&mut self, mut bytes: &[u8]) {
        loop {
            let len = self.buf.bytes().len();
            if self.pos > 0 && (self.pos >= len / 2 || self.pos == len) {
                self.buf.consume_front(self.pos);
                self.base_offset += self.pos as u64;
                self.pos = 0;
            }
            let taken = self.buf.append(bytes);
            bytes = &bytes[taken..];
            if bytes.is_empty() {
                return;
            }
            // A fixed buffer is full: what it holds cannot complete a frame in time, so it is skipped
            // (and reported) to make room; the stream offsets stay exact.
            let held = self.buffered();
            if held == 0 && taken == 0 {
                // A buffer of no capacity: count the bytes as skipped without storing them.
                let at = self.offset();
                self.note_skip(at, bytes.len() as u64, SkipReason::Truncated);
                self.base_offset += bytes.len() as u64;
                return;
            }
            self.skip_bytes(held, SkipReason::Truncated);
        }
    }

    /// Bytes received and not yet consumed.
    pub fn buffered(&self) -> usize {
        self.buf.bytes().len() - self.pos
    }

    /// Stream offset of the next unconsumed byte.
    pub fn offset(&self) -> u64 {
        self.base_offset + self.pos as u64
    }

    fn note_skip(&mut self, at: u64, n: u64, reason: SkipReason) {
        match &mut self.skip {
            Some((_, len, _)) => *len += n,
            None => self.skip = Some((at, n, reason)),
        }
    }

    fn skip_bytes(&mut self, n: usize, reason: SkipReason) {
        let at = self.offset();
        self.note_skip(at, n as u64, reason);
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
            let avail = &self.buf.bytes()[self.pos..];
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
            let buf = self.buf.bytes();
            return Some(ParsedFrame::Frame {
                kind: buf[start + 2],
                payload: &buf[start + HEADER_LEN..start + crc_at],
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
    fn a_fixed_buffer_parser_skips_what_does_not_fit_and_keeps_offsets_exact() {
        let mut p = FrameParser::<FixedBuffer<64>>::with_buffer();
        let mut a = Vec::new();
        encode_frame(3, &[7; 10], &mut a);
        for chunk in a.chunks(7) {
            p.push(chunk);
        }
        assert!(matches!(
            p.next_frame(),
            Some(ParsedFrame::Frame {
                kind: 3,
                offset: 0,
                ..
            })
        ));
        // 100 bytes of noise and a frame in one push: the buffer overflows on the noise.
        let mut b = vec![0u8; 100];
        encode_frame(4, &[1; 10], &mut b);
        p.push(&b);
        assert_eq!(
            p.next_frame(),
            Some(ParsedFrame::Skipped {
                offset: 20,
                len: 100,
                reason: SkipReason::Truncated
            })
        );
        assert_eq!(
            p.next_frame(),
            Some(ParsedFrame::Frame {
                kind: 4,
                payload: &[1; 10],
                offset: 120
            })
        );
        assert_eq!(p.next_frame(), None);
    }

    #[test]
    fn a_slice_sink_writes_what_fits_and_says_when_it_did_not() {
        let mut buf = [0u8; 8];
        let mut s = SliceSink::new(&mut buf);
        s.put(&[1, 2, 3]);
        s.put(&[4; 6]);
        assert_eq!((s.written(), s.overflowed()), (&[1u8, 2, 3][..], true));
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
