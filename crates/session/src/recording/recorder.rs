//! Writes a session directory while data arrives: `session.json` first (not closed), then every link item
//! into the raw log, then `session.json` again when closed cleanly. A write error is kept and reported;
//! nothing already written is touched.

use std::path::{Path, PathBuf};

use super::raw_log::{RawLogWriter, RecordKind};
use super::session::{RAW_LOG_FILE, SessionMeta};
use crate::device::link::{DeviceSnapshot, LinkItem};

/// The session directory cannot be started.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("session directory {0} already contains files; choose a new directory")]
    NotEmpty(String),
    #[error("cannot write session in {path}: {}", crate::words::io_words(source))]
    Io {
        path: String,
        source: std::io::Error,
    },
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RecordError + '_ {
    move |source| RecordError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// An open recording.
#[derive(Debug)]
pub struct Recorder {
    dir: PathBuf,
    meta: SessionMeta,
    log: RawLogWriter,
    error: Option<std::io::Error>,
    rx_bytes: u64,
}

impl Recorder {
    /// Creates `dir` (which must be new or empty) with `session.json` and an empty raw log.
    pub fn create(dir: &Path, meta: SessionMeta) -> Result<Recorder, RecordError> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let non_empty = std::fs::read_dir(dir)
            .map_err(io_err(dir))?
            .next()
            .is_some();
        if non_empty {
            return Err(RecordError::NotEmpty(dir.display().to_string()));
        }
        meta.write(dir).map_err(io_err(dir))?;
        let mut log = RawLogWriter::create(&dir.join(RAW_LOG_FILE)).map_err(io_err(dir))?;
        let json = serde_json::to_vec(&meta).map_err(|e| io_err(dir)(std::io::Error::other(e)))?;
        log.append(RecordKind::Meta, &json).map_err(io_err(dir))?;
        Ok(Recorder {
            dir: dir.to_owned(),
            meta,
            log,
            error: None,
            rx_bytes: 0,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn meta(&self) -> &SessionMeta {
        &self.meta
    }

    /// Bytes received from the device and logged so far.
    pub fn rx_bytes(&self) -> u64 {
        self.rx_bytes
    }

    /// The first write error, if any; recording stops writing after it.
    pub fn error(&self) -> Option<&std::io::Error> {
        self.error.as_ref()
    }

    fn append(&mut self, kind: RecordKind, payload: &[u8]) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.log.append(kind, payload) {
            self.error = Some(e);
        }
    }

    /// Keeps the once-a-second flush promise while nothing arrives (call it from the capture loop).
    pub fn flush_if_due(&mut self) {
        if self.error.is_none()
            && let Err(e) = self.log.flush_if_due()
        {
            self.error = Some(e);
        }
    }

    /// Logs one link item (raw bytes and link state changes; decoded items are derivable and skipped).
    pub fn record(&mut self, item: &LinkItem<'_>) {
        match item {
            LinkItem::Received(bytes) => {
                self.rx_bytes += bytes.len() as u64;
                self.append(RecordKind::Rx, bytes);
            }
            LinkItem::LinkLost(e) => self.append(RecordKind::LinkLost, e.to_string().as_bytes()),
            LinkItem::LinkRestored => self.append(RecordKind::LinkRestored, &[]),
            LinkItem::Decoded(_) | LinkItem::Retrying(_) | LinkItem::TransportFault(_) => {}
        }
        self.flush_if_due();
    }

    pub fn handshake(&mut self, snapshot: &DeviceSnapshot) {
        self.meta.device = Some(snapshot.device.clone());
        self.meta.units = snapshot.units.clone();
        match serde_json::to_vec(snapshot) {
            Ok(json) => self.append(RecordKind::Handshake, &json),
            Err(e) => self.error = Some(std::io::Error::other(e)),
        }
        let meta = self.meta.clone();
        if let Err(e) = meta.write(&self.dir) {
            self.error.get_or_insert(e);
        }
    }

    /// Marks session time `t_s` (s) with `label`: in the raw log and in `session.json`.
    pub fn marker(&mut self, t_s: f64, label: &str) {
        self.typed_marker(t_s, label, None);
    }

    /// A marker, typed as a task's start or end when `task` is given.
    pub fn typed_marker(&mut self, t_s: f64, label: &str, task: Option<super::session::TaskMark>) {
        let json = serde_json::json!({ "label": label, "t_s": t_s, "task": task }).to_string();
        self.append(RecordKind::Marker, json.as_bytes());
        self.meta.markers.push(super::session::Marker {
            t_s,
            label: label.to_owned(),
            task,
        });
        self.write_meta();
    }

    /// Sets the protocol the session follows.
    /// Names the simulator's ground truth file written beside the session.
    pub fn set_truth(&mut self, file: &str) {
        self.meta.truth = Some(file.to_owned());
        self.write_meta();
    }

    pub fn set_protocol(&mut self, id: &str) {
        self.meta.protocol = Some(id.to_owned());
        self.write_meta();
    }

    /// Names the calibrations of the local store that replaced the units' flash contents.
    pub fn set_calibration_store(&mut self, uses: Vec<super::session::StoredCalibrationUse>) {
        self.meta.calibration_store = uses;
        self.write_meta();
    }

    /// Stores the attachment check's result with the session.
    pub fn set_attachment_check(&mut self, result: super::session::AttachmentCheckResult) {
        self.meta.attachment_check = Some(result);
        self.write_meta();
    }

    /// Stores the gyroscope biases the live filters learned (written with the next `session.json`).
    pub fn set_gyro_bias(&mut self, bias: Vec<super::session::GyroBiasEntry>) {
        self.meta.gyro_bias = bias;
    }

    /// Rewrites `session.json` (still marked not closed), so a crash keeps markers and the check.
    fn write_meta(&mut self) {
        if self.error.is_none()
            && let Err(e) = self.meta.write(&self.dir)
        {
            self.error = Some(e);
        }
    }

    /// Closes the log cleanly and marks the session closed.
    pub fn finish(mut self, duration_s: Option<f64>) -> Result<SessionMeta, RecordError> {
        self.append(RecordKind::End, &[]);
        if let Some(e) = self.error.take() {
            return Err(io_err(&self.dir)(e));
        }
        self.log.sync().map_err(io_err(&self.dir))?;
        self.meta.closed_cleanly = true;
        self.meta.duration_s = duration_s;
        self.meta.write(&self.dir).map_err(io_err(&self.dir))?;
        Ok(self.meta)
    }
}
