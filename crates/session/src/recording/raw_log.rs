//! The append-only raw log (`raw.hmlog`): every byte received from the base unit plus the host's own
//! events, in checksummed records, so that a session can always be re-decoded exactly as it arrived.
//!
//! ```text
//! file header: magic "HMCRAW\r\n" (8 bytes), format version u16 LE, reserved u16
//! record:      kind u8, payload length u32 LE, host time µs since session start u64 LE,
//!              payload, CRC-32 (IEEE) u32 LE over kind..payload
//! ```
//! A reader stops at the first damaged or truncated record and says where; everything before it is
//! intact by construction (each record carries its own CRC).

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

/// Reads records in order until the end or the first damage.
#[derive(Debug)]
pub struct RawLogReader<R: Read> {
    input: R,
    offset: u64,
    file_len: Option<u64>,
    done: bool,
    pub version: u16,
}

impl RawLogReader<BufReader<File>> {
    pub fn open(path: &Path) -> Result<RawLogReader<BufReader<File>>, LogDamage> {
        let file =
            File::open(path).map_err(|e| LogDamage::Io(format!("{}: {e}", path.display())))?;
        let len = file.metadata().ok().map(|m| m.len());
        let mut r = RawLogReader::new(BufReader::with_capacity(256 * 1024, file))?;
        r.file_len = len;
        Ok(r)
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
            offset: HEADER_LEN,
            file_len: None,
            done: false,
            version,
        })
    }

    /// Offset just past the last intact record.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// The next record, `None` at a clean end, or the damage that stopped reading.
    pub fn next_record(&mut self) -> Option<Result<Record, LogDamage>> {
        if self.done {
            return None;
        }
        let offset = self.offset;
        let mut head = [0u8; 13];
        let n = match read_full(&mut self.input, &mut head) {
            Ok(n) => n,
            Err(e) => return self.fail(LogDamage::Io(e.to_string())),
        };
        if n == 0 {
            self.done = true;
            return None;
        }
        if n < head.len() {
            return self.fail(LogDamage::Truncated {
                offset,
                needed: head.len() as u64,
                available: n as u64,
            });
        }
        let code = head[0];
        let len = u32::from_le_bytes([head[1], head[2], head[3], head[4]]);
        let Some(kind) = RecordKind::from_code(code) else {
            return self.fail(LogDamage::UnknownKind { offset, kind: code });
        };
        if len > MAX_RECORD_PAYLOAD {
            return self.fail(LogDamage::TooLong {
                offset,
                len,
                max: MAX_RECORD_PAYLOAD,
            });
        }
        let needed = len as usize + 4;
        if let Some(file_len) = self.file_len {
            let available = file_len.saturating_sub(offset + 13);
            if (needed as u64) > available {
                return self.fail(LogDamage::Truncated {
                    offset,
                    needed: (13 + needed) as u64,
                    available: 13 + available,
                });
            }
        }
        let mut body = vec![0u8; needed];
        let got = match read_full(&mut self.input, &mut body) {
            Ok(g) => g,
            Err(e) => return self.fail(LogDamage::Io(e.to_string())),
        };
        if got < needed {
            return self.fail(LogDamage::Truncated {
                offset,
                needed: (13 + needed) as u64,
                available: (13 + got) as u64,
            });
        }
        let crc_want = u32::from_le_bytes([
            body[len as usize],
            body[len as usize + 1],
            body[len as usize + 2],
            body[len as usize + 3],
        ]);
        body.truncate(len as usize);
        let mut crc = crc32fast::Hasher::new();
        crc.update(&head);
        crc.update(&body);
        if crc.finalize() != crc_want {
            return self.fail(LogDamage::BadChecksum { offset, kind: code });
        }
        self.offset += (RECORD_OVERHEAD + body.len()) as u64;
        let host_t_us = u64::from_le_bytes([
            head[5], head[6], head[7], head[8], head[9], head[10], head[11], head[12],
        ]);
        Some(Ok(Record {
            kind,
            host_t_us,
            payload: body,
            offset,
        }))
    }

    fn fail(&mut self, d: LogDamage) -> Option<Result<Record, LogDamage>> {
        self.done = true;
        Some(Err(d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_round_trip_and_a_flipped_byte_stops_reading_there() {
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
        assert!(r.next_record().unwrap().is_ok());
        assert_eq!(
            r.next_record().unwrap(),
            Err(LogDamage::BadChecksum {
                offset: rx_offset as u64,
                kind: RecordKind::Rx.code()
            })
        );
        assert!(r.next_record().is_none());
    }
}
