//! The append-only raw log (`raw.hmlog`): every byte received from the base unit plus the host's own
//! events, in checksummed records, so that a session can always be re-decoded exactly as it arrived.
//!
//! ```text
//! file header: magic "HMCRAW\r\n" (8 bytes), format version u16 LE, reserved u16
//! record:      kind u8, payload length u32 LE, host time µs since session start u64 LE,
//!              payload, CRC-32 (IEEE) u32 LE over kind..payload
//! ```
//! Each record carries its own CRC, so damage is local: a reader reports each damaged byte range and
//! resumes at the next intact record (a truncated tail is a damaged range that runs to the end).

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

pub const MAGIC: &[u8; 8] = b"HMCRAW\r\n";
pub const FORMAT_VERSION: u16 = 1;
const HEADER_LEN: u64 = 12;
const RECORD_OVERHEAD: usize = 1 + 4 + 8 + 4;
/// No record is larger than this; a larger length field means damage.
pub const MAX_RECORD_PAYLOAD: u32 = 16 * 1024 * 1024;
/// The writer flushes at least this often, so a killed process loses at most this much.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// What a record holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordKind {
    /// JSON: the recording's intended configuration and source (first record).
    Meta,
    /// JSON: the device's handshake reply (device info and units).
    Handshake,
    /// Raw bytes from the device's bulk IN endpoint.
    Rx,
    /// UTF-8: the link went down, with the reason.
    LinkLost,
    LinkRestored,
    /// JSON: a marker set by the user.
    Marker,
    /// The recording was closed cleanly.
    End,
}

impl RecordKind {
    const ALL: [RecordKind; 7] = [
        RecordKind::Meta,
        RecordKind::Handshake,
        RecordKind::Rx,
        RecordKind::LinkLost,
        RecordKind::LinkRestored,
        RecordKind::Marker,
        RecordKind::End,
    ];

    pub fn code(self) -> u8 {
        self as u8 + 1
    }

    pub fn from_code(c: u8) -> Option<RecordKind> {
        c.checked_sub(1)
            .and_then(|i| Self::ALL.get(usize::from(i)).copied())
    }
}

/// One record read back.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Record {
    pub kind: RecordKind,
    pub host_t_us: u64,
    pub payload: Vec<u8>,
    /// File offset of the record's first byte.
    pub offset: u64,
}

/// Where and how a log is damaged. Everything before `offset` was read intact.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LogDamage {
    #[error("not a handmocap raw log (bad magic bytes at offset 0)")]
    BadMagic,
    #[error("raw log format version {found} is newer than this software reads (up to {supported})")]
    NewerVersion { found: u16, supported: u16 },
    #[error("truncated at byte {offset}: record needs {needed} bytes, file has {available}")]
    Truncated {
        offset: u64,
        needed: u64,
        available: u64,
    },
    #[error("damaged record at byte {offset}: checksum mismatch (kind {kind})")]
    BadChecksum { offset: u64, kind: u8 },
    #[error("damaged record at byte {offset}: unknown record kind {kind}")]
    UnknownKind { offset: u64, kind: u8 },
    #[error("damaged record at byte {offset}: length {len} exceeds the {max}-byte limit")]
    TooLong { offset: u64, len: u32, max: u32 },
    #[error("cannot read raw log: {0}")]
    Io(String),
}

/// Appends records; flushes at least once per [`FLUSH_INTERVAL`].
#[derive(Debug)]
pub struct RawLogWriter {
    out: BufWriter<File>,
    started: Instant,
    last_flush: Instant,
    bytes: u64,
}

impl RawLogWriter {
    pub fn create(path: &Path) -> std::io::Result<RawLogWriter> {
        let file = File::options().write(true).create_new(true).open(path)?;
        let mut out = BufWriter::with_capacity(256 * 1024, file);
        out.write_all(MAGIC)?;
        out.write_all(&FORMAT_VERSION.to_le_bytes())?;
        out.write_all(&[0, 0])?;
        out.flush()?;
        let now = Instant::now();
        Ok(RawLogWriter {
            out,
            started: now,
            last_flush: now,
            bytes: HEADER_LEN,
        })
    }

    /// Bytes in the file so far (written or buffered).
    pub fn len(&self) -> u64 {
        self.bytes
    }

    pub fn is_empty(&self) -> bool {
        self.bytes <= HEADER_LEN
    }

    pub fn append(&mut self, kind: RecordKind, payload: &[u8]) -> std::io::Result<()> {
        let len = u32::try_from(payload.len())
            .ok()
            .filter(|l| *l <= MAX_RECORD_PAYLOAD)
            .ok_or_else(|| {
                std::io::Error::new(std::io::ErrorKind::InvalidInput, "raw log record too large")
            })?;
        let t_us = self.started.elapsed().as_micros() as u64;
        let mut head = [0u8; 13];
        head[0] = kind.code();
        head[1..5].copy_from_slice(&len.to_le_bytes());
        head[5..13].copy_from_slice(&t_us.to_le_bytes());
        let mut crc = crc32fast::Hasher::new();
        crc.update(&head);
        crc.update(payload);
        self.out.write_all(&head)?;
        self.out.write_all(payload)?;
        self.out.write_all(&crc.finalize().to_le_bytes())?;
        self.bytes += (RECORD_OVERHEAD + payload.len()) as u64;
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes if the last flush is [`FLUSH_INTERVAL`] ago (call it while no records arrive, too).
    pub fn flush_if_due(&mut self) -> std::io::Result<()> {
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()?;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// Flushes and asks the OS to put the data on disk.
    pub fn sync(&mut self) -> std::io::Result<()> {
        self.flush()?;
        self.out.get_ref().sync_data()
    }
}

/// A stretch of the log that could not be read, between two intact records (or up to the end).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DamagedRange {
    /// File offset of the first byte that did not form an intact record.
    pub offset: u64,
    /// Bytes skipped: up to the next intact record, or to the end of the file.
    pub len: u64,
    /// Why the record at `offset` could not be read.
    pub reason: LogDamage,
    /// Host time of the last intact record before the damage, µs since the session start.
    pub after_t_us: Option<u64>,
    /// Host time of the first intact record after it; `None` if nothing intact follows.
    pub resumed_t_us: Option<u64>,
}

impl std::fmt::Display for DamagedRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} byte(s) unreadable at byte {} ({})",
            self.len, self.offset, self.reason
        )?;
        let s = |t: u64| t as f64 / 1e6;
        match (self.after_t_us, self.resumed_t_us) {
            (Some(a), Some(b)) => write!(f, ", between {:.3} s and {:.3} s", s(a), s(b)),
            (None, Some(b)) => write!(f, ", before {:.3} s", s(b)),
            (Some(a), None) => write!(f, ", after {:.3} s to the end", s(a)),
            (None, None) => Ok(()),
        }
    }
}

/// How far the host time of a record found by re-synchronisation may lie beyond the last intact one:
/// a random header that happens to pass the kind and length checks almost never passes this one.
const MAX_RESYNC_JUMP_US: u64 = 7 * 24 * 3600 * 1_000_000;
/// Consumed bytes are dropped from the read buffer once there are this many.
const DRAIN_AT: usize = 1024 * 1024;

/// Reads records in order. A damaged record does not end the reading: the reader reports the damaged
/// range and resumes at the next offset where a whole record with a valid header and CRC starts, so
/// every intact record of a log is read whatever lies between them.
#[derive(Debug)]
pub struct RawLogReader<R: Read> {
    input: R,
    /// File bytes from `buf_start` on, read ahead of `pos`.
    buf: Vec<u8>,
    buf_start: u64,
    pos: usize,
    eof: bool,
    done: bool,
    last_t_us: Option<u64>,
    /// A record found by re-synchronisation, returned right after its damaged range.
    pending: Option<Record>,
    pub version: u16,
}

impl RawLogReader<BufReader<File>> {
    pub fn open(path: &Path) -> Result<RawLogReader<BufReader<File>>, LogDamage> {
        let file = File::open(path).map_err(|e| {
            LogDamage::Io(format!(
                "{}: {}",
                path.display(),
                crate::words::io_words(&e)
            ))
        })?;
        RawLogReader::new(BufReader::with_capacity(256 * 1024, file))
    }
}

fn read_full<R: Read>(input: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match input.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// Why a record cannot be read at some offset.
enum AtOffset {
    Record(Record),
    Damaged(LogDamage),
    /// Nothing at all: the clean end of the log.
    End,
}

impl<R: Read> RawLogReader<R> {
    pub fn new(mut input: R) -> Result<RawLogReader<R>, LogDamage> {
        let mut head = [0u8; 12];
        let n = read_full(&mut input, &mut head).map_err(|e| LogDamage::Io(e.to_string()))?;
        if n < 12 || &head[..8] != MAGIC {
            return Err(LogDamage::BadMagic);
        }
        let version = u16::from_le_bytes([head[8], head[9]]);
        if version > FORMAT_VERSION || version == 0 {
            return Err(LogDamage::NewerVersion {
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        Ok(RawLogReader {
            input,
            buf: Vec::new(),
            buf_start: HEADER_LEN,
            pos: 0,
            eof: false,
            done: false,
            last_t_us: None,
            pending: None,
            version,
        })
    }

    /// Offset just past the last record read.
    pub fn offset(&self) -> u64 {
        self.buf_start + self.pos as u64
    }

    /// The next intact record, a damaged range (after which reading goes on), or `None` at the end.
    pub fn next_record(&mut self) -> Option<Result<Record, DamagedRange>> {
        if let Some(r) = self.pending.take() {
            return Some(Ok(self.accept(r)));
        }
        if self.done {
            return None;
        }
        let offset = self.offset();
        match self.parse_at(self.pos, false) {
            Ok(AtOffset::Record(r)) => Some(Ok(self.accept(r))),
            Ok(AtOffset::End) => {
                self.done = true;
                None
            }
            Ok(AtOffset::Damaged(reason)) => Some(Err(self.resync(offset, reason))),
            Err(e) => {
                self.done = true;
                Some(Err(DamagedRange {
                    offset,
                    len: 0,
                    reason: LogDamage::Io(e.to_string()),
                    after_t_us: self.last_t_us,
                    resumed_t_us: None,
                }))
            }
        }
    }

    fn accept(&mut self, r: Record) -> Record {
        self.pos = (r.offset - self.buf_start) as usize + RECORD_OVERHEAD + r.payload.len();
        self.last_t_us = Some(r.host_t_us);
        if self.pos >= DRAIN_AT {
            self.buf.drain(..self.pos);
            self.buf_start += self.pos as u64;
            self.pos = 0;
        }
        r
    }

    /// Scans forward from just past `offset` for the next intact record.
    fn resync(&mut self, offset: u64, reason: LogDamage) -> DamagedRange {
        let mut at = self.pos + 1;
        let found = loop {
            match self.parse_at(at, true) {
                Ok(AtOffset::Record(r)) => break Some(r),
                Ok(AtOffset::Damaged(_)) => {
                    at += 1;
                    // A long damaged stretch is not kept in memory while it is scanned.
                    if at >= 4 * DRAIN_AT {
                        self.buf.drain(..at);
                        self.buf_start += at as u64;
                        self.pos = 0;
                        at = 0;
                    }
                }
                Ok(AtOffset::End) | Err(_) => break None,
            }
        };
        let after_t_us = self.last_t_us;
        match found {
            Some(r) => {
                let range = DamagedRange {
                    offset,
                    len: r.offset - offset,
                    reason,
                    after_t_us,
                    resumed_t_us: Some(r.host_t_us),
                };
                self.pending = Some(r);
                range
            }
            None => {
                self.done = true;
                DamagedRange {
                    offset,
                    len: (self.buf_start + self.buf.len() as u64).saturating_sub(offset),
                    reason,
                    after_t_us,
                    resumed_t_us: None,
                }
            }
        }
    }

    /// Makes `buf[at..at + n]` available if the input has it; false if the input ends first.
    fn fill(&mut self, at: usize, n: usize) -> std::io::Result<bool> {
        while self.buf.len() < at + n {
            if self.eof {
                return Ok(false);
            }
            let want = (at + n - self.buf.len()).max(64 * 1024);
            let got = (&mut self.input)
                .take(want as u64)
                .read_to_end(&mut self.buf)?;
            if got < want {
                self.eof = true;
            }
        }
        Ok(true)
    }

    /// The record starting at `buf[at]`. While re-synchronising (`resync`), a candidate must also have
    /// a plausible host time, and a partial record at the end counts as the end.
    fn parse_at(&mut self, at: usize, resync: bool) -> std::io::Result<AtOffset> {
        let offset = self.buf_start + at as u64;
        if !self.fill(at, 13)? {
            let available = self.buf.len().saturating_sub(at) as u64;
            return Ok(if available == 0 || resync {
                AtOffset::End
            } else {
                AtOffset::Damaged(LogDamage::Truncated {
                    offset,
                    needed: 13,
                    available,
                })
            });
        }
        let head: [u8; 13] = match self.buf[at..at + 13].try_into() {
            Ok(h) => h,
            Err(_) => return Ok(AtOffset::End),
        };
        let code = head[0];
        let len = u32::from_le_bytes([head[1], head[2], head[3], head[4]]);
        let host_t_us = u64::from_le_bytes([
            head[5], head[6], head[7], head[8], head[9], head[10], head[11], head[12],
        ]);
        let Some(kind) = RecordKind::from_code(code) else {
            return Ok(AtOffset::Damaged(LogDamage::UnknownKind {
                offset,
                kind: code,
            }));
        };
        if len > MAX_RECORD_PAYLOAD {
            return Ok(AtOffset::Damaged(LogDamage::TooLong {
                offset,
                len,
                max: MAX_RECORD_PAYLOAD,
            }));
        }
        if resync {
            let last = self.last_t_us.unwrap_or(0);
            if host_t_us < last || host_t_us - last > MAX_RESYNC_JUMP_US {
                return Ok(AtOffset::Damaged(LogDamage::BadChecksum {
                    offset,
                    kind: code,
                }));
            }
        }
        let body_len = len as usize;
        if !self.fill(at, 13 + body_len + 4)? {
            let available = self.buf.len().saturating_sub(at) as u64;
            return Ok(AtOffset::Damaged(LogDamage::Truncated {
                offset,
                needed: (13 + body_len + 4) as u64,
                available,
            }));
        }
        let body = &self.buf[at + 13..at + 13 + body_len];
        let c = at + 13 + body_len;
        let crc_want = u32::from_le_bytes([
            self.buf[c],
            self.buf[c + 1],
            self.buf[c + 2],
            self.buf[c + 3],
        ]);
        let mut crc = crc32fast::Hasher::new();
        crc.update(&head);
        crc.update(body);
        if crc.finalize() != crc_want {
            return Ok(AtOffset::Damaged(LogDamage::BadChecksum {
                offset,
                kind: code,
            }));
        }
        Ok(AtOffset::Record(Record {
            kind,
            host_t_us,
            payload: body.to_vec(),
            offset,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_a_flipped_byte_costs_only_its_record() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("raw.hmlog");
        let mut w = RawLogWriter::create(&path).unwrap();
        w.append(RecordKind::Meta, b"{}").unwrap();
        w.append(RecordKind::Rx, &[1, 2, 3]).unwrap();
        w.append(RecordKind::End, &[]).unwrap();
        w.sync().unwrap();
        drop(w);
        let mut r = RawLogReader::open(&path).unwrap();
        let kinds: Vec<RecordKind> = std::iter::from_fn(|| r.next_record())
            .map(|x| x.unwrap().kind)
            .collect();
        assert_eq!(
            kinds,
            vec![RecordKind::Meta, RecordKind::Rx, RecordKind::End]
        );

        let mut bytes = std::fs::read(&path).unwrap();
        let rx_offset = 12 + 17 + 2;
        bytes[rx_offset + 14] ^= 0xFF;
        std::fs::write(&path, &bytes).unwrap();
        let mut r = RawLogReader::open(&path).unwrap();
        let meta = r.next_record().unwrap().unwrap();
        let Some(Err(range)) = r.next_record() else {
            panic!("the damaged record is reported");
        };
        assert_eq!(
            range,
            DamagedRange {
                offset: rx_offset as u64,
                len: 17 + 3,
                reason: LogDamage::BadChecksum {
                    offset: rx_offset as u64,
                    kind: RecordKind::Rx.code()
                },
                after_t_us: Some(meta.host_t_us),
                resumed_t_us: range.resumed_t_us,
            }
        );
        // Reading resumes at the record after the damaged one.
        let end = r.next_record().unwrap().unwrap();
        assert_eq!(end.kind, RecordKind::End);
        assert_eq!(range.resumed_t_us, Some(end.host_t_us));
        assert!(r.next_record().is_none());
    }
}
