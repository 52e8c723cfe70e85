//! `session.json`: the versioned description of a recorded session (source, device, units, configuration,
//! whether it was closed cleanly). Readers accept every older schema version; unknown fields are kept out
//! of the way by `#[serde(default)]`, so adding a field never breaks an old file.
//!
//! A marker may be typed as an assessment task's start or end (`TaskMark`), and `session.json`
//! names the protocol followed, so the task spans (`SessionMeta::task_intervals`) come from the
//! file alone. `StoredCalibrationUse` records each local-store calibration the session used.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::device::sim::SimConfig;
use handmocap_core::anatomy::{Finger, Side};
use handmocap_core::kinematics::attachment::{SegmentCheck, segment_words};
use handmocap_protocol::{DeviceInfo, ImuCalibration, ImuConfig, ImuId, UnitInfo};

pub const SESSION_FORMAT: &str = "handmocap-session";
pub const SCHEMA_VERSION: u32 = 1;
pub const SESSION_FILE: &str = "session.json";
pub const RAW_LOG_FILE: &str = "raw.hmlog";
pub const TRUTH_FILE: &str = "truth.csv";

/// Where the data came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
// One per session, never held in bulk: boxing the simulator's configuration would buy nothing.
#[allow(clippy::large_enum_variant)]
pub enum SessionSource {
    Sim {
        config: SimConfig,
    },
    Usb {
        serial: Option<String>,
    },
    /// Read from files recorded by something else (`handmocap import`).
    Import(ImportSource),
}

/// Where an imported session came from: the files (copies kept in the session's `source/`), and
/// how each sensor was mapped and stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImportSource {
    /// `bids` or `csv`.
    pub format: String,
    /// The recording's name in its source (BIDS entities or the file's stem).
    pub name: String,
    pub files: Vec<SourceFile>,
    pub sensors: Vec<SensorMapping>,
    /// What the import changed on the way (resampling, clipping), in words.
    #[serde(default)]
    pub notes: Vec<String>,
}

/// A source file and its SHA-256.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceFile {
    /// The path as given (or found under the path given).
    pub path: String,
    /// The copy kept with the session, relative to the session directory.
    pub copy: String,
    pub bytes: u64,
    pub sha256: String,
}

/// How one imported sensor was mapped and stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorMapping {
    pub tracked_point: String,
    pub segment: String,
    /// Where the sensor's x and z axes pointed on the segment.
    pub sensor_x: String,
    pub sensor_z: String,
    pub imu: ImuId,
    /// The source's median ACC/GYR rate and the rate stored, Hz.
    pub source_rate_hz: f64,
    pub stored_rate_hz: f64,
    pub magnetometer: bool,
}

/// The configuration of one IMU slot in a session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImuConfigEntry {
    pub imu: ImuId,
    pub config: ImuConfig,
}

/// The `imu_configs` entries of a configuration.
pub fn imu_config_entries(configs: &[(ImuId, ImuConfig)]) -> Vec<ImuConfigEntry> {
    configs
        .iter()
        .map(|&(imu, config)| ImuConfigEntry { imu, config })
        .collect()
}

/// Where a recording begins in a stream that was already running (the app starts recordings
/// without restarting the stream). The raw log then starts mid-stream: its samples' indices count
/// from the stream's start, and session time 0 is the stream's sample index `stream_s / period`
/// of every IMU (`stream_s` is a whole number of every configured period and of the 10 ms MAG
/// period, so every index shifts by whole samples); samples before it are not the session's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StreamOrigin {
    /// Stream time of session time 0, s.
    pub stream_s: f64,
    /// The unit's clock (µs) at the stream's start (its `StreamStarted`), which places a stream
    /// started later in the recording.
    pub t_dev_start_us: u64,
    /// Each magnetometer's timing as the stream's `MagTiming` event gave it (µs from the stream's
    /// start to its MAG sample 0): the event came before the recording did.
    pub mag_offsets_us: Vec<(ImuId, u32)>,
}

impl StreamOrigin {
    /// Session time 0 for a recording that starts at stream time `now_s`: the next instant that is
    /// a whole number of each period (ms) of `periods_ms` and of the MAG period.
    pub fn next_after(now_s: f64, periods_ms: impl IntoIterator<Item = u64>) -> f64 {
        let gcd = |mut a: u64, mut b: u64| {
            while b != 0 {
                (a, b) = (b, a % b);
            }
            a
        };
        let grid_ms = periods_ms
            .into_iter()
            .filter(|p| *p > 0)
            .fold(10u64, |l, p| l / gcd(l, p) * p);
        let now_ms = (now_s.max(0.0) * 1000.0).ceil() as u64;
        (now_ms.div_ceil(grid_ms) * grid_ms) as f64 / 1000.0
    }
}

/// A moment the therapist marked during recording, or a task's start or end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Session time, s.
    pub t_s: f64,
    pub label: String,
    /// Set when the marker is an assessment task's start or end (absent: a note).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TaskMark>,
}

/// Which task a typed marker belongs to and which end of it it is.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TaskMark {
    /// The protocol's task id (`fist`, `isolated-index`, …).
    pub id: String,
    pub edge: TaskEdge,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskEdge {
    Start,
    End,
}

/// The end marker of a task the therapist skipped carries this after the task's name.
pub const SKIPPED_LABEL: &str = " (skipped)";
/// The end marker of a task cut short (Stop assessment, or a recording that ended in it).
pub const STOPPED_LABEL: &str = " (stopped)";

/// A task's span in a session, from its typed markers.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskInterval {
    pub id: String,
    pub name: String,
    pub start_s: f64,
    pub end_s: f64,
}

impl SessionMeta {
    /// The assessment tasks of the session, in order, from their start and end markers (a start
    /// without an end runs to the next task's start or the session's end).
    pub fn task_intervals(&self) -> Vec<TaskInterval> {
        let mut out: Vec<TaskInterval> = Vec::new();
        for m in &self.markers {
            let Some(t) = &m.task else { continue };
            match t.edge {
                TaskEdge::Start => {
                    if let Some(open) = out.last_mut().filter(|o| o.end_s.is_nan()) {
                        open.end_s = m.t_s;
                    }
                    out.push(TaskInterval {
                        id: t.id.clone(),
                        name: m.label.clone(),
                        start_s: m.t_s,
                        end_s: f64::NAN,
                    });
                }
                TaskEdge::End => {
                    if let Some(open) = out
                        .iter_mut()
                        .rev()
                        .find(|o| o.id == t.id && o.end_s.is_nan())
                    {
                        open.end_s = m.t_s;
                    }
                }
            }
        }
        let end = self.duration_s.unwrap_or(f64::INFINITY);
        for o in &mut out {
            if o.end_s.is_nan() {
                o.end_s = end;
            }
        }
        out
    }
}

/// One segment's finding in the attachment check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttachmentFinding {
    /// Segment name as in files (`index_middle`).
    pub segment: String,
    pub ok: bool,
    /// Plain-language finding and what to fix, e.g. "sensor rotated 25° about the finger: re-tape".
    pub message: String,
}

/// The stored result of the guided attachment check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttachmentCheckResult {
    /// Session time range (s) of the flat-hand step, reused as the reference pose.
    pub flat_pose_s: Option<[f64; 2]>,
    /// Session time range (s) of the slow fist, whose joint axes calibrate the mounting with the flat
    /// hand (`pipeline::live_calibration`); absent in sessions from before it was stored.
    #[serde(default)]
    pub fist_pose_s: Option<[f64; 2]>,
    pub passed: bool,
    /// The overall verdict in plain language.
    pub verdict: String,
    pub findings: Vec<AttachmentFinding>,
    /// When the check was done (RFC 3339, UTC); absent in sessions from before it was stored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checked_utc: Option<String>,
}

impl AttachmentCheckResult {
    /// The stored form of the check's findings, with its steps' session times (`None` when the check
    /// ran outside a recording).
    pub fn from_checks(
        checks: &[SegmentCheck],
        flat_pose_s: Option<[f64; 2]>,
        fist_pose_s: Option<[f64; 2]>,
    ) -> AttachmentCheckResult {
        let bad: Vec<&SegmentCheck> = checks.iter().filter(|c| !c.ok()).collect();
        let verdict = if bad.is_empty() {
            format!("All {} sensors sit as expected.", checks.len())
        } else {
            let names: Vec<String> = bad.iter().map(|c| segment_words(c.segment)).collect();
            format!(
                "{} of {} sensors need attention: {}.",
                bad.len(),
                checks.len(),
                names.join(", ")
            )
        };
        AttachmentCheckResult {
            checked_utc: None,
            flat_pose_s,
            fist_pose_s,
            passed: bad.is_empty(),
            verdict,
            findings: checks
                .iter()
                .map(|c| AttachmentFinding {
                    segment: c.segment.name(),
                    ok: c.ok(),
                    message: if c.ok() {
                        "sits as expected".into()
                    } else {
                        problems_text(c)
                    },
                })
                .collect(),
        }
    }
}

/// Every finding of one segment, in plain words.
pub fn problems_text(c: &SegmentCheck) -> String {
    c.problems
        .iter()
        .map(|p| p.message(c.segment))
        .collect::<Vec<_>>()
        .join(" ")
}

/// One gyroscope's bias as the live orientation filter had learned it (from the rests it detected)
/// when the recording ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GyroBiasEntry {
    pub imu: ImuId,
    /// Bias estimate in the sensor's axes, °/s.
    pub bias_deg_s: [f64; 3],
    /// Its uncertainty (1σ, worst direction), °/s.
    pub sigma_deg_s: f64,
}

/// A calibration from the local calibration store that replaced what a unit's flash holds for the
/// whole session (also when the unit is plugged in again during it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredCalibrationUse {
    pub unit_id: u32,
    /// When the calibration was made, and what it was, in words.
    pub created_utc: String,
    pub note: String,
    /// The calibration of each of the unit's IMUs, as used.
    pub imus: Vec<ImuCalibration>,
}

/// The contents of `session.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SessionMeta {
    pub format: String,
    pub schema_version: u32,
    pub software_version: String,
    pub created_utc: String,
    /// The patient's pseudonym (never a real name), as entered.
    pub patient_pseudonym: Option<String>,
    /// The assessment task, e.g. "fist", "pinch", "free".
    pub task: Option<String>,
    /// The assessment protocol the session followed (`arom`, `prom`, or a clinic's own id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<String>,
    pub notes: String,
    pub markers: Vec<Marker>,
    pub attachment_check: Option<AttachmentCheckResult>,
    /// Each gyroscope's bias as the live filters had learned it at the end of the recording (they
    /// learn it whenever the sensor rests).
    pub gyro_bias: Vec<GyroBiasEntry>,
    /// Calibrations from the local store used instead of the units' flash contents.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub calibration_store: Vec<StoredCalibrationUse>,
    pub source: Option<SessionSource>,
    pub device: Option<DeviceInfo>,
    pub units: Vec<UnitInfo>,
    pub imu_configs: Vec<ImuConfigEntry>,
    /// Which finger each strip port's strip is on.
    pub strip_fingers: [Option<Finger>; 5],
    /// Which hand wears the sensors.
    pub side: Side,
    /// The patient's hand length (wrist crease to middle fingertip) and breadth, metres, when entered;
    /// the average hand's otherwise.
    pub hand_length_m: Option<f64>,
    pub hand_breadth_m: Option<f64>,
    /// Session time (s) of a stretch with the hand flat on a level table (all joint angles zero), used
    /// to calibrate the sensors' mounting; found automatically at the start when not given.
    pub reference_pose_s: Option<[f64; 2]>,
    pub closed_cleanly: bool,
    pub duration_s: Option<f64>,
    pub raw_log: String,
    pub truth: Option<String>,
    /// Set when the recording began in a running stream; absent, the raw log starts with its
    /// stream (session time 0 is the stream's sample 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stream_origin: Option<StreamOrigin>,
    /// The therapist hid the session from the patient's progress (a test, a wrong patient): it
    /// counts nowhere, is listed only on request and keeps every byte.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hidden: bool,
}

impl Default for SessionMeta {
    fn default() -> Self {
        SessionMeta {
            format: SESSION_FORMAT.into(),
            schema_version: SCHEMA_VERSION,
            software_version: env!("CARGO_PKG_VERSION").into(),
            created_utc: humantime::format_rfc3339_seconds(std::time::SystemTime::now())
                .to_string(),
            patient_pseudonym: None,
            task: None,
            protocol: None,
            notes: String::new(),
            markers: Vec::new(),
            attachment_check: None,
            gyro_bias: Vec::new(),
            calibration_store: Vec::new(),
            source: None,
            device: None,
            units: Vec::new(),
            imu_configs: Vec::new(),
            strip_fingers: Finger::ALL.map(Some),
            side: Side::Right,
            hand_length_m: None,
            hand_breadth_m: None,
            reference_pose_s: None,
            closed_cleanly: false,
            duration_s: None,
            raw_log: RAW_LOG_FILE.into(),
            truth: None,
            stream_origin: None,
            hidden: false,
        }
    }
}

/// `session.json` could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("there is no session folder {0}: check the path, or open one from Review's list")]
    NoFolder(String),
    #[error(
        "{0} is not a session folder (it has no {SESSION_FILE}): choose the folder of one recording"
    )]
    NotASession(String),
    #[error("cannot read {path}: {}", crate::words::io_words(source))]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "{path} is not valid session JSON (line {line}, column {column}): {message}. The recorded \
         data is intact in the raw log: `handmocap repair {dir}` rebuilds session.json from it and \
         keeps this file beside it"
    )]
    Json {
        dir: String,
        path: String,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{path} is a '{found}' file, not a {SESSION_FORMAT} file")]
    WrongFormat { path: String, found: String },
    #[error(
        "{path} has schema version {found}; this software reads versions up to {SCHEMA_VERSION}"
    )]
    NewerSchema { path: String, found: u32 },
}

impl SessionMeta {
    /// The markers that are notes (not a task's start or end): session time, s, and label.
    pub fn notes(&self) -> Vec<(f64, String)> {
        self.markers
            .iter()
            .filter(|m| m.task.is_none())
            .map(|m| (m.t_s, m.label.clone()))
            .collect()
    }

    /// Stream time of session time 0, s (0 unless the recording began in a running stream).
    pub fn origin_s(&self) -> f64 {
        self.stream_origin.as_ref().map_or(0.0, |o| o.stream_s)
    }

    /// `imu`'s MAG timing (s) for a recording that began after its stream's `MagTiming` event.
    pub fn origin_mag_offset_s(&self, imu: ImuId) -> Option<f64> {
        let o = self.stream_origin.as_ref()?;
        let (_, us) = o.mag_offsets_us.iter().find(|(i, _)| *i == imu)?;
        Some(f64::from(*us) * 1e-6)
    }
}

impl SessionMeta {
    /// The store's calibrations by unit ID, for a live chain (`Pipeline::set_calibration_overrides`).
    pub fn calibration_overrides(&self) -> Vec<(u32, Vec<ImuCalibration>)> {
        self.calibration_store
            .iter()
            .map(|u| (u.unit_id, u.imus.clone()))
            .collect()
    }

    pub fn read(dir: &Path) -> Result<SessionMeta, SessionError> {
        let path = dir.join(SESSION_FILE);
        let p = path.display().to_string();
        let text = std::fs::read_to_string(&path).map_err(|source| {
            match (source.kind(), dir.is_dir()) {
                (std::io::ErrorKind::NotFound, false) => {
                    SessionError::NoFolder(dir.display().to_string())
                }
                (std::io::ErrorKind::NotFound, true) => {
                    SessionError::NotASession(dir.display().to_string())
                }
                _ => SessionError::Io {
                    path: p.clone(),
                    source,
                },
            }
        })?;
        // The error names the field (`side`, `imu_configs[3].config.rate_divider`), not just a line.
        let de = &mut serde_json::Deserializer::from_str(&text);
        let meta: SessionMeta = serde_path_to_error::deserialize(de).map_err(|e| {
            let field = e.path().to_string();
            let inner = e.into_inner();
            SessionError::Json {
                dir: dir.display().to_string(),
                path: p.clone(),
                line: inner.line(),
                column: inner.column(),
                message: if field.is_empty() || field == "." {
                    inner.to_string()
                } else {
                    format!("field `{field}`: {inner}")
                },
            }
        })?;
        if meta.format != SESSION_FORMAT {
            return Err(SessionError::WrongFormat {
                path: p,
                found: meta.format,
            });
        }
        if meta.schema_version > SCHEMA_VERSION {
            return Err(SessionError::NewerSchema {
                path: p,
                found: meta.schema_version,
            });
        }
        Ok(meta)
    }

    /// Writes `session.json` whole or not at all (`atomic_file`), so a crash never leaves half a file.
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(std::io::Error::other)?;
        crate::atomic_file::write_whole(&dir.join(SESSION_FILE), text.as_bytes())
    }

    pub fn config_of(&self, imu: ImuId) -> ImuConfig {
        self.imu_configs
            .iter()
            .find(|e| e.imu == imu)
            .map(|e| e.config)
            .unwrap_or_default()
    }
}
