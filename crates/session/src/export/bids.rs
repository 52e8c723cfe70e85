//! `handmocap export-bids SESSION... --out DATASET`: sessions as a BIDS dataset of the motion datatype
//! (BIDS 1.9; docs/EXPORTS.md). One subject per pseudonym, one BIDS session per recorded session (in
//! recording order, `ses-01`, `ses-02`, …), each with its joint angles (and optionally the segment
//! orientations) in `motion/`, their channel descriptions, the recording's sidecar and its markers
//! as events.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::ExportError;
use crate::derive::DerivedSession;
use crate::derive::angles::AngleSeries;
use handmocap_core::anatomy::{Joint, JointDof, Segment};

/// The BIDS version the dataset follows.
pub const BIDS_VERSION: &str = "1.9.0";
/// The `tracksys` label of every motion file: the inertial sensor system.
pub const TRACKSYS: &str = "imu";

/// What goes into the dataset.
#[derive(Clone, Debug)]
pub struct BidsOptions {
    /// The dataset's name (`dataset_description.json`).
    pub name: String,
    /// Also write every segment's orientation quaternion (ORNT channels).
    pub quaternions: bool,
    /// Also write every sensor's calibrated samples (`tracksys-imuraw`, `export::bids_raw`).
    pub raw: bool,
    /// The dataset's authors and licence (`dataset_description.json`), if given.
    pub authors: Vec<String>,
    pub license: Option<String>,
}

/// Why a dataset could not be written.
#[derive(Debug, thiserror::Error)]
pub enum BidsError {
    #[error(
        "session {0} has no patient pseudonym, and BIDS names every file by subject: set one in \
         the session's details (Review), or record with --pseudonym"
    )]
    NoSubject(PathBuf),
    #[error(
        "the pseudonym '{pseudonym}' of session {session} has no letter or digit, and BIDS labels \
         are letters and digits only: give the patient a pseudonym such as P07"
    )]
    BadLabel { pseudonym: String, session: PathBuf },
    #[error(
        "{0} is not empty: a BIDS dataset is written into a new folder; choose another --out or \
         remove it"
    )]
    NotEmpty(PathBuf),
    #[error("no sessions to export")]
    NoSessions,
    #[error(transparent)]
    Export(#[from] ExportError),
}

/// What was written: per subject label, its session labels and the sessions they came from.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BidsSummary {
    pub subjects: BTreeMap<String, Vec<(String, PathBuf)>>,
    pub files: usize,
}

/// A BIDS label from free text: its ASCII letters and digits.
pub fn label(text: &str) -> String {
    text.chars().filter(char::is_ascii_alphanumeric).collect()
}

/// One channel of the motion file.
struct MotionChannel {
    name: String,
    component: &'static str,
    kind: &'static str,
    tracked_point: String,
    units: &'static str,
}

fn channels(quaternions: bool) -> Vec<MotionChannel> {
    let mut out = vec![MotionChannel {
        name: "latency".into(),
        component: "n/a",
        kind: "LATENCY",
        tracked_point: "n/a".into(),
        units: "s",
    }];
    for j in Joint::all() {
        for d in JointDof::ALL {
            // The angles are intrinsic z-x'-y'' Euler angles: flexion about z, adduction about x',
            // rotation about y''.
            let component = match d {
                JointDof::Flexion => "z",
                JointDof::Adduction => "x",
                JointDof::Rotation => "y",
            };
            out.push(MotionChannel {
                name: format!("{}_{}", j.name(), d.name()),
                component,
                kind: "JNTANG",
                tracked_point: j.name(),
                units: "deg",
            });
        }
    }
    if quaternions {
        for s in Segment::all() {
            for c in ["w", "x", "y", "z"] {
                out.push(MotionChannel {
                    name: format!("{}_quat_{c}", s.name()),
                    component: match c {
                        "w" => "quat_w",
                        "x" => "quat_x",
                        "y" => "quat_y",
                        _ => "quat_z",
                    },
                    kind: "ORNT",
                    tracked_point: s.name(),
                    units: "n/a",
                });
            }
        }
    }
    out
}

/// Writes `sessions` as a new BIDS dataset at `out` (which must not exist or be empty). The dataset
/// is written into a hidden folder beside `out` and renamed to `out` once whole, so a failure part
/// way (a full disk, a file name too long) leaves no half-written dataset.
pub fn write_dataset(
    sessions: &[DerivedSession],
    out: &Path,
    options: &BidsOptions,
) -> Result<BidsSummary, BidsError> {
    if out.exists() {
        let mut entries = std::fs::read_dir(out).map_err(|e| ExportError::io(out, e))?;
        if entries.next().is_some() {
            return Err(BidsError::NotEmpty(out.to_owned()));
        }
    }
    let name = out
        .file_name()
        .map_or_else(|| "dataset".into(), |n| n.to_string_lossy().into_owned());
    let partial = out.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    let written = write_into(sessions, &partial, options).and_then(|summary| {
        if out.exists() {
            std::fs::remove_dir(out).map_err(|e| ExportError::io(out, e))?;
        }
        std::fs::rename(&partial, out).map_err(|e| ExportError::io(out, e))?;
        Ok(summary)
    });
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&partial);
    }
    written
}

/// Writes the dataset into `out`.
fn write_into(
    sessions: &[DerivedSession],
    out: &Path,
    options: &BidsOptions,
) -> Result<BidsSummary, BidsError> {
    if sessions.is_empty() {
        return Err(BidsError::NoSessions);
    }
    // Subjects and their sessions in recording order, checked before anything is written.
    let mut by_subject: BTreeMap<String, Vec<&DerivedSession>> = BTreeMap::new();
    for s in sessions {
        let Some(pseudonym) = s
            .meta
            .patient_pseudonym
            .as_deref()
            .filter(|p| !p.trim().is_empty())
        else {
            return Err(BidsError::NoSubject(s.dir.clone()));
        };
        let sub = label(pseudonym);
        if sub.is_empty() {
            return Err(BidsError::BadLabel {
                pseudonym: pseudonym.to_owned(),
                session: s.dir.clone(),
            });
        }
        by_subject.entry(sub).or_default().push(s);
    }
    for list in by_subject.values_mut() {
        list.sort_by(|a, b| a.meta.created_utc.cmp(&b.meta.created_utc));
    }
    let mut files = Files::default();
    let mut description = serde_json::json!({
            "Name": options.name,
            "BIDSVersion": BIDS_VERSION,
            "DatasetType": "raw",
            "GeneratedBy": [{
                "Name": "handmocap",
                "Version": env!("CARGO_PKG_VERSION"),
                "Description": "Joint angles from the modular inertial finger and hand motion \
                                capture system (Valtin et al., CDBME 2017)",
            }],
    });
    if let Some(map) = description.as_object_mut() {
        if !options.authors.is_empty() {
            map.insert("Authors".into(), options.authors.clone().into());
        }
        if let Some(l) = &options.license {
            map.insert("License".into(), l.clone().into());
        }
    }
    files.write_json(&out.join("dataset_description.json"), &description)?;
    files.write(&out.join("README"), &readme(options))?;
    let mut participants = String::from("participant_id\thand_tested\n");
    let mut summary = BidsSummary::default();
    for (sub, list) in &by_subject {
        let side = list.last().map_or("n/a", |s| s.meta.side.name());
        writeln!(participants, "sub-{sub}\t{side}").ok();
        let mut sessions_tsv = String::from("session_id\tacq_time\n");
        let mut labels = Vec::new();
        for (k, s) in list.iter().enumerate() {
            let ses = format!("{:02}", k + 1);
            writeln!(sessions_tsv, "ses-{ses}\t{}", acq_time(&s.meta.created_utc)).ok();
            write_session(&mut files, out, sub, &ses, s, options)?;
            labels.push((ses, s.dir.clone()));
        }
        files.write(
            &out.join(format!("sub-{sub}/sub-{sub}_sessions.tsv")),
            &sessions_tsv,
        )?;
        summary.subjects.insert(sub.clone(), labels);
    }
    files.write(&out.join("participants.tsv"), &participants)?;
    files.write_json(
        &out.join("participants.json"),
        &serde_json::json!({
            "participant_id": {"Description": "The patient's pseudonym, letters and digits only"},
            "hand_tested": {
                "Description": "The hand that wore the sensors (in the patient's latest session)",
                "Levels": {"left": "left hand", "right": "right hand"},
            },
        }),
    )?;
    summary.files = files.count;
    Ok(summary)
}

/// Counts the files written.
#[derive(Default)]
struct Files {
    count: usize,
}

impl Files {
    fn write(&mut self, path: &Path, text: &str) -> Result<(), ExportError> {
        super::write_whole(path, |tmp| {
            std::fs::write(tmp, text).map_err(|e| ExportError::io(tmp, e))
        })?;
        self.count += 1;
        Ok(())
    }

    fn write_json(&mut self, path: &Path, value: &serde_json::Value) -> Result<(), ExportError> {
        let text = serde_json::to_string_pretty(value).map_err(|e| ExportError::format(path, e))?;
        self.write(path, &(text + "\n"))
    }
}

/// `created_utc` (RFC 3339) as BIDS `acq_time` (`YYYY-MM-DDThh:mm:ss`, no zone).
fn acq_time(created_utc: &str) -> String {
    let t = created_utc.trim_end_matches('Z');
    let t = t.split(['+', '.']).next().unwrap_or(t);
    if t.len() == 19 {
        t.to_owned()
    } else {
        "n/a".to_owned()
    }
}

fn readme(options: &BidsOptions) -> String {
    format!(
        "# {}\n\nFinger and hand joint angles recorded with handmocap, a modular inertial sensor \
         system (a base unit on the back of the hand, up to five sensor strips with three IMUs each, \
         and a forearm IMU).\n\nEach subject is one patient pseudonym; each session one recording, \
         in recording order. The motion files hold joint angles in degrees as intrinsic z-x'-y'' \
         Euler angles of the distal segment relative to the proximal one in ISB segment frames: \
         flexion (z, positive), adduction (x', positive), pronation/supination (y''){}. The first \
         column is the time since the recording started, in seconds. Markers set during a recording \
         are events.\n\nn/a marks a value that was not measured (no sensor on that segment).\n",
        options.name,
        if options.quaternions {
            ", followed by each segment's orientation quaternion (world frame east-north-up)"
        } else {
            ""
        }
    )
}

fn write_session(
    files: &mut Files,
    out: &Path,
    sub: &str,
    ses: &str,
    s: &DerivedSession,
    options: &BidsOptions,
) -> Result<(), ExportError> {
    let task = label(s.meta.task.as_deref().unwrap_or("free"));
    let task = if task.is_empty() { "free".into() } else { task };
    let stem = format!("sub-{sub}_ses-{ses}_task-{task}");
    let dir = out.join(format!("sub-{sub}/ses-{ses}/motion"));
    let motion_name = format!("{stem}_tracksys-{TRACKSYS}_motion.tsv");
    let series = &s.series;
    super::check_series(series, &dir.join(&motion_name))?;
    let channels = channels(options.quaternions);
    files.write(
        &dir.join(format!("{stem}_tracksys-{TRACKSYS}_channels.tsv")),
        &channels_tsv(&channels),
    )?;
    files.write(
        &dir.join(&motion_name),
        &motion_tsv(series, channels.len(), options.quaternions),
    )?;
    let duration = series.t_s.len() as f64 / series.rate_hz;
    files.write_json(
        &dir.join(format!("{stem}_tracksys-{TRACKSYS}_motion.json")),
        &motion_sidecar(s, &task, &channels, duration),
    )?;
    files.write(
        &dir.join(format!("{stem}_events.tsv")),
        &events_tsv(s, &task, duration),
    )?;
    let mut scans = format!(
        "filename\tacq_time\nmotion/{motion_name}\t{}\n",
        acq_time(&s.meta.created_utc)
    );
    if options.raw {
        let raw_stem = format!("{stem}_tracksys-{}", super::bids_raw::TRACKSYS_RAW);
        let raw_name = format!("{raw_stem}_motion.tsv");
        let summary = super::bids_raw::write_raw_motion(s, &dir.join(&raw_name))?;
        files.count += 1;
        files.write(
            &dir.join(format!("{raw_stem}_channels.tsv")),
            &summary.channels_tsv(),
        )?;
        files.write_json(
            &dir.join(format!("{raw_stem}_motion.json")),
            &summary.sidecar(&task, s),
        )?;
        writeln!(
            scans,
            "motion/{raw_name}\t{}",
            acq_time(&s.meta.created_utc)
        )
        .ok();
    }
    files.write(
        &out.join(format!("sub-{sub}/ses-{ses}/sub-{sub}_ses-{ses}_scans.tsv")),
        &scans,
    )
}

/// The channels file: each channel's name, component, type, tracked point and units.
fn channels_tsv(channels: &[MotionChannel]) -> String {
    let mut channels_tsv = String::from("name\tcomponent\ttype\ttracked_point\tunits\n");
    for c in channels {
        writeln!(
            channels_tsv,
            "{}\t{}\t{}\t{}\t{}",
            c.name, c.component, c.kind, c.tracked_point, c.units
        )
        .ok();
    }
    channels_tsv
}

/// The motion file: one row per sample, the time since the start, every joint's three angles in
/// degrees and, with `quaternions`, every segment's orientation; `n/a` where not measured.
fn motion_tsv(series: &AngleSeries, channels_len: usize, quaternions: bool) -> String {
    let mut motion = String::with_capacity(series.t_s.len() * channels_len * 8);
    let value = |motion: &mut String, v: Option<f64>, digits: usize| match v {
        Some(v) if v.is_finite() => {
            write!(motion, "\t{v:.digits$}").ok();
        }
        _ => motion.push_str("\tn/a"),
    };
    let t0 = series.t_s.first().copied().unwrap_or(0.0);
    for ((t, angles), quats) in series
        .t_s
        .iter()
        .zip(&series.angles)
        .zip(&series.world_from_segment)
    {
        write!(motion, "{:.4}", t - t0).ok();
        for j in Joint::all() {
            let a = angles.get(j);
            for d in 0..3 {
                value(&mut motion, a.map(|a| a[d].to_degrees()), 3);
            }
        }
        if quaternions {
            for q in quats.values() {
                for c in 0..4 {
                    value(&mut motion, q.map(|q| [q.w, q.x, q.y, q.z][c]), 6);
                }
            }
        }
        motion.push('\n');
    }
    motion
}

/// The motion file's sidecar: the task, the sampling, the device and the channel counts.
fn motion_sidecar(
    s: &DerivedSession,
    task: &str,
    channels: &[MotionChannel],
    duration: f64,
) -> serde_json::Value {
    let series = &s.series;
    let device = s.meta.device.as_ref();
    let jntang = channels.iter().filter(|c| c.kind == "JNTANG").count();
    let ornt = channels.iter().filter(|c| c.kind == "ORNT").count();
    let tracked: std::collections::BTreeSet<&str> = channels
        .iter()
        .filter(|c| c.tracked_point != "n/a")
        .map(|c| c.tracked_point.as_str())
        .collect();
    let mut sidecar = serde_json::json!({
        "TaskName": task,
        "TaskDescription": s.meta.task.clone().unwrap_or_else(|| "free movement".into()),
        "Instructions": format!(
            "The therapist's instruction for the task '{}'",
            s.meta.task.as_deref().unwrap_or("free movement")
        ),
        "SubjectArtefactDescription": "n/a",
        "SamplingFrequency": series.rate_hz,
        "SamplingFrequencyEffective": series.rate_hz,
        "RecordingType": "continuous",
        "RecordingDuration": duration,
        "TrackingSystemName": "handmocap inertial sensors",
        "Manufacturer": "handmocap",
        "ManufacturersModelName": "base unit with MPU9250 sensor strips",
        "SoftwareVersions": s.meta.software_version,
        "MotionChannelCount": channels.len(),
        "LATENCYChannelCount": 1,
        "JNTANGChannelCount": jntang,
        "ORNTChannelCount": ornt,
        "ACCELChannelCount": 0,
        "ANGACCELChannelCount": 0,
        "GYROChannelCount": 0,
        "MAGNChannelCount": 0,
        "MISCChannelCount": 0,
        "POSChannelCount": 0,
        "VELChannelCount": 0,
        "TrackedPointsCount": tracked.len(),
        "MissingValues": "n/a",
    });
    if let (Some(d), Some(map)) = (device, sidecar.as_object_mut()) {
        map.insert("DeviceSerialNumber".into(), d.serial.clone().into());
    }
    sidecar
}

/// The events file: the task over the whole recording, and the markers set during it.
fn events_tsv(s: &DerivedSession, task: &str, duration: f64) -> String {
    // The task spans the recording; the markers set during it are instants.
    let mut events = String::from("onset\tduration\ttrial_type\n");
    writeln!(events, "0.000\t{duration:.3}\ttask-{task}").ok();
    {
        for m in &s.meta.markers {
            let text: String = m
                .label
                .chars()
                .map(|c| if c.is_control() { ' ' } else { c })
                .collect();
            writeln!(events, "{:.3}\t0\tmarker {text}", m.t_s).ok();
        }
    }
    events
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_keep_letters_and_digits_and_times_lose_their_zone() {
        assert_eq!(label("P-07 (left)"), "P07left");
        assert_eq!(label("fist test"), "fisttest");
        assert_eq!(acq_time("2026-12-18T01:54:43Z"), "2026-12-18T01:54:43");
        assert_eq!(acq_time("garbage"), "n/a");
    }

    #[test]
    fn every_channel_has_a_bids_type_and_the_angles_their_euler_axis() {
        let c = channels(true);
        assert_eq!(c.len(), 1 + 48 + 68);
        let pip = c.iter().find(|c| c.name == "index_pip_flexion").unwrap();
        assert_eq!(
            (
                pip.component,
                pip.kind,
                pip.tracked_point.as_str(),
                pip.units
            ),
            ("z", "JNTANG", "index_pip", "deg")
        );
        assert!(
            c.iter()
                .all(|c| ["LATENCY", "JNTANG", "ORNT"].contains(&c.kind))
        );
    }
}
