//! `handmocap repair SESSION`: rebuilds a session's unreadable `session.json` from its raw log, which
//! holds the recording's intended setup (its first record), the device's handshake and every marker.
//! The broken file is kept beside it as `session.json.broken`. What only `session.json` held (the
//! attachment check's result, the gyroscope biases learned live, notes edited afterwards) is lost,
//! and the report says so.

use std::path::{Path, PathBuf};

use super::raw_log::{RawLogReader, RecordKind};
use super::session::{Marker, RAW_LOG_FILE, SESSION_FILE, SessionMeta, TRUTH_FILE, TaskMark};
use crate::device::link::DeviceSnapshot;

/// What a repair did.
#[derive(Clone, Debug, PartialEq)]
pub struct Repaired {
    /// Where the broken `session.json` was kept (`None`: there was none).
    pub broken_kept: Option<PathBuf>,
    pub markers: usize,
    /// The recording's length from its raw log, s.
    pub duration_s: f64,
    /// Damaged byte ranges of the raw log that were skipped.
    pub damaged_ranges: usize,
    /// What `session.json` held that the raw log does not, in words.
    pub lost: Vec<&'static str>,
}

/// Why a session could not be repaired.
#[derive(Debug, thiserror::Error)]
pub enum RepairError {
    #[error("{0}: session.json reads fine; there is nothing to repair")]
    NotBroken(String),
    #[error("{dir}: the raw log cannot be read ({cause}), so session.json cannot be rebuilt")]
    RawLog { dir: String, cause: String },
    #[error(
        "{0}: the raw log holds no setup record (it was written by a version before 0.1, or its \
         start is damaged), so session.json cannot be rebuilt"
    )]
    NoSetup(String),
    #[error("{path}: {}", crate::words::io_words(source))]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// A marker as the raw log holds it.
#[derive(serde::Deserialize)]
struct LoggedMarker {
    label: String,
    t_s: f64,
    #[serde(default)]
    task: Option<TaskMark>,
}

/// Rebuilds `dir/session.json` from `dir`'s raw log, keeping a broken one as `session.json.broken`.
/// Refuses a session whose `session.json` reads.
pub fn repair_session(dir: &Path) -> Result<Repaired, RepairError> {
    let shown = dir.display().to_string();
    if SessionMeta::read(dir).is_ok() {
        return Err(RepairError::NotBroken(shown));
    }
    let raw = dir.join(RAW_LOG_FILE);
    let mut reader = RawLogReader::open(&raw).map_err(|e| RepairError::RawLog {
        dir: shown.clone(),
        cause: e.to_string(),
    })?;
    let mut meta: Option<SessionMeta> = None;
    let mut markers = Vec::new();
    let (mut snapshot, mut closed, mut last_us, mut damaged) = (None, false, 0u64, 0);
    while let Some(r) = reader.next_record() {
        let Ok(r) = r else {
            damaged += 1;
            continue;
        };
        last_us = last_us.max(r.host_t_us);
        match r.kind {
            RecordKind::Meta if meta.is_none() => meta = serde_json::from_slice(&r.payload).ok(),
            RecordKind::Handshake => {
                snapshot = serde_json::from_slice::<DeviceSnapshot>(&r.payload).ok();
            }
            RecordKind::Marker => {
                if let Ok(m) = serde_json::from_slice::<LoggedMarker>(&r.payload) {
                    markers.push(Marker {
                        t_s: m.t_s,
                        label: m.label,
                        task: m.task,
                    });
                }
            }
            RecordKind::End => closed = true,
            _ => {}
        }
    }
    let mut meta = meta.ok_or_else(|| RepairError::NoSetup(shown.clone()))?;
    if let Some(s) = snapshot {
        meta.device = Some(s.device);
        meta.units = s.units;
    }
    meta.markers = markers;
    if meta.protocol.is_none() {
        meta.protocol = protocol_of(&meta.markers);
    }
    meta.closed_cleanly = closed;
    let duration_s = last_us as f64 * 1e-6;
    meta.duration_s = Some(duration_s);
    if dir.join(TRUTH_FILE).is_file() {
        meta.truth = Some(TRUTH_FILE.to_owned());
    }
    let broken_kept = keep_broken(dir)?;
    meta.write(dir).map_err(|source| RepairError::Io {
        path: dir.join(SESSION_FILE).display().to_string(),
        source,
    })?;
    Ok(Repaired {
        broken_kept,
        markers: meta.markers.len(),
        duration_s,
        damaged_ranges: damaged,
        lost: vec![
            "the attachment check's result",
            "the gyroscope biases learned live",
            "notes and details edited after the recording",
        ],
    })
}

/// The shipped protocol every task marker belongs to, when only one does (older recordings named
/// their protocol in `session.json` only).
fn protocol_of(markers: &[Marker]) -> Option<String> {
    let ids: Vec<&str> = markers
        .iter()
        .filter_map(|m| m.task.as_ref().map(|t| t.id.as_str()))
        .collect();
    if ids.is_empty() {
        return None;
    }
    let mut fits = handmocap_core::assessment::protocol::shipped_all()
        .iter()
        .filter(|p| ids.iter().all(|id| p.tasks.iter().any(|t| t.id == *id)));
    match (fits.next(), fits.next()) {
        (Some(p), None) => Some(p.id.clone()),
        _ => None,
    }
}

/// Renames a broken `session.json` to `session.json.broken` (`.broken-2`, … if taken).
fn keep_broken(dir: &Path) -> Result<Option<PathBuf>, RepairError> {
    let file = dir.join(SESSION_FILE);
    if !file.exists() {
        return Ok(None);
    }
    let target = (1..1000)
        .map(|n| match n {
            1 => dir.join(format!("{SESSION_FILE}.broken")),
            n => dir.join(format!("{SESSION_FILE}.broken-{n}")),
        })
        .find(|p| !p.exists())
        .unwrap_or_else(|| dir.join(format!("{SESSION_FILE}.broken-last")));
    std::fs::rename(&file, &target).map_err(|source| RepairError::Io {
        path: file.display().to_string(),
        source,
    })?;
    Ok(Some(target))
}
