//! The clinical report (`handmocap report SESSION [--compare EARLIER] --out report.pdf`): a PDF a
//! therapist can hand over, with the session's patient pseudonym, date, hand, task, configuration and
//! attachment check, the range of motion of every measured joint, joint-angle plots per finger,
//! markers and notes, and optionally the change in range of motion against an earlier session.
//! `rom` computes the numbers (shared with the app), `sections` words them section by section,
//! `flow` lays them out on pages, `pdf` and `plot` draw them as real text and vector graphics,
//! `font` measures and encodes text for the standard fonts.
//! docs/REPORT.md describes the contents.

mod flow;
pub mod font;
pub(crate) mod pdf;
mod sections;
pub use pdf::RgbImage;
pub use sections::joint_label;
pub(crate) mod plot;
pub mod rom;

use std::path::{Path, PathBuf};

pub use rom::{
    DofRange, JointRom, RangeChange, RomChange, range_of_motion, range_of_motion_in, rom_change,
};

use crate::assessment::{
    SessionMetrics, compare_with_other_hand, latest_of_patient, reference_pose, score_session,
    session_metrics,
};
use crate::derive::DerivedSession;
use crate::derive::reprocess::ReprocessError;
use crate::derive::reprocess::ReprocessMode;
use crate::recording::SessionMeta;
use crate::recording::raw_log::RawLogReader;
use crate::recording::session::SessionError;
use handmocap_core::anatomy::PerJoint;
use handmocap_core::kinematics::{KinematicsOptions, ReferencePose};

/// How the sessions' angles are derived (the same choices as `handmocap export`).
#[derive(Clone, Debug)]
pub struct ReportOptions {
    pub mode: ReprocessMode,
    pub rate_hz: f64,
    pub kinematics: KinematicsOptions,
    /// Add a page with the patient's progress over all their sessions in the store.
    pub progress: bool,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            mode: ReprocessMode::Offline,
            rate_hz: 100.0,
            kinematics: KinematicsOptions::default(),
            progress: false,
        }
    }
}

/// Why no report was made; says which session or file and what is wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{cause}")]
    Session { dir: String, cause: SessionError },
    #[error("session {dir}: the raw data {path} cannot be read: {cause}")]
    RawLog {
        dir: String,
        path: String,
        cause: String,
    },
    #[error("session {dir}: {cause}")]
    Load { dir: String, cause: ReprocessError },
    #[error("session {dir}: no joint was measured (the raw data holds no usable sensor samples)")]
    NoData { dir: String },
    #[error("the angle rate must be a positive number of Hz, not {0}")]
    Rate(f64),
    #[error("cannot write the report {path}: {}", crate::words::io_words(cause))]
    Write { path: String, cause: std::io::Error },
}

/// One session as the report uses it.
#[derive(Clone, Debug)]
pub struct SessionData {
    pub input: DerivedSession,
    pub rom: PerJoint<JointRom>,
    /// Where the raw log is damaged, if it is: everything intact around it is used.
    pub log_damage: Option<String>,
    /// Where a sensor read its full scale, in words, if one did.
    pub full_scale: Option<String>,
}

impl SessionData {
    pub fn meta(&self) -> &SessionMeta {
        &self.input.meta
    }

    /// What a comparison uses of a session: its metadata, range of motion and damage, without the
    /// angle series (the report plots only the current session).
    pub fn for_comparison(mut self) -> SessionData {
        let series = &mut self.input.series;
        series.t_s = Vec::new();
        series.angles = Vec::new();
        series.world_from_segment = Vec::new();
        self
    }
}

/// The earlier session and the change of range of motion against it.
#[derive(Clone, Debug)]
pub struct Comparison {
    pub earlier: SessionData,
    pub changes: PerJoint<RomChange>,
    /// Differences worth knowing that do not invalidate the comparison (e.g. different tasks).
    pub notes: Vec<String>,
}

/// The clinical scores of the session and of the patient's previous session with the same protocol.
#[derive(Clone, Debug)]
pub struct Clinical {
    pub metrics: SessionMetrics,
    /// The previous session's date and scores, if the store holds one.
    pub previous: Option<(String, SessionMetrics)>,
}

/// Everything the PDF shows.
#[derive(Clone, Debug)]
pub struct Report {
    pub session: SessionData,
    pub comparison: Option<Comparison>,
    /// The clinical summary (first in the report).
    pub clinical: Option<Clinical>,
    /// The patient's sessions over time (`--progress`).
    pub progress: Option<crate::assessment::PatientProgress>,
    /// Pictures of the 3D hand at chosen instants (the app renders them; the report places them).
    pub hands: Vec<HandPicture>,
    /// Shown at the top of the first page and printed on stderr by the CLI.
    pub warnings: Vec<String>,
    pub options: ReportOptions,
}

/// A rendered picture of the hand and what it shows.
#[derive(Clone, Debug, PartialEq)]
pub struct HandPicture {
    pub caption: String,
    pub image: pdf::RgbImage,
}

/// A signed change rounded to `digits` decimals: `+12`, `-3`, `0`. A change that rounds to zero has
/// no sign, so no screen or report says "-0°".
pub fn signed_change(value: f64, digits: usize) -> String {
    let text = format!("{value:+.digits$}");
    match text.strip_prefix(['+', '-']) {
        Some(magnitude) if magnitude.chars().all(|c| c == '0' || c == '.') => magnitude.to_owned(),
        _ => text,
    }
}

/// The instants worth a picture of the hand: the session's largest and smallest mean finger flexion
/// (the long fingers' MCP, PIP and DIP, where measured), as (session time, caption).
pub fn picture_instants(session: &DerivedSession) -> Vec<(f64, String)> {
    use handmocap_core::anatomy::{Finger, Joint};
    let series = &session.series;
    let mean_flexion = |k: usize| {
        let a = series.angles.get(k)?;
        let v: Vec<f64> = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little]
            .into_iter()
            .flat_map(|f| [Joint::Mcp(f), Joint::Pip(f), Joint::Dip(f)])
            .filter_map(|j| a.get(j).map(|x| x[0].to_degrees()))
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let flex: Vec<(usize, f64)> = (0..series.t_s.len())
        .filter_map(|k| Some((k, mean_flexion(k)?)))
        .filter(|(_, f)| f.is_finite())
        .collect();
    let most = flex.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1));
    let least = flex.iter().copied().min_by(|a, b| a.1.total_cmp(&b.1));
    // Whole degrees, without a "-0".
    let whole = |f: f64| if f.abs() < 0.5 { 0.0 } else { f };
    let mut out = Vec::new();
    if let Some((k, f)) = most {
        out.push((
            series.t_s[k],
            format!(
                "Largest flexion, at {:.1} s: the fingers' joints flexed {:.0}° on average.",
                series.t_s[k],
                whole(f)
            ),
        ));
    }
    if let Some((k, f)) = least {
        out.push((
            series.t_s[k],
            format!(
                "Largest extension, at {:.1} s: the fingers' joints at {:.0}° on average.",
                series.t_s[k],
                whole(f)
            ),
        ));
    }
    out
}

/// The finished PDF.
#[derive(Clone, Debug)]
pub struct RenderedPdf {
    pub bytes: Vec<u8>,
    pub pages: usize,
}

/// What `generate` made.
#[derive(Clone, Debug)]
pub struct ReportOutcome {
    pub pages: usize,
    pub warnings: Vec<String>,
    /// The sessions' ranges of motion, as printed.
    pub rom: PerJoint<JointRom>,
}

/// The latest session before `meta`'s in the same store (the session's parent folder) of the same
/// patient and protocol (or task, without a protocol), scored; `None` if there is none or it cannot
/// be read.
fn previous_session(dir: &Path, meta: &SessionMeta) -> Option<(String, SessionMetrics)> {
    let (earlier, m) = latest_of_patient(dir, meta, |m| {
        m.created_utc < meta.created_utc
            && crate::assessment::counts_for_progress(m)
            && match (&meta.protocol, &m.protocol) {
                (Some(a), Some(b)) => a == b,
                (None, None) => m.task == meta.task,
                _ => false,
            }
    })?;
    let (_, metrics) = score_session(&earlier).ok()?;
    Some((m.created_utc, metrics))
}

/// Reads a session and derives its angles and range of motion. Refuses a directory that is not a
/// session, a raw log that cannot be opened, and a session in which no joint was measured.
pub fn load_session(dir: &Path, options: &ReportOptions) -> Result<SessionData, ReportError> {
    let shown = dir.display().to_string();
    if !(options.rate_hz.is_finite() && options.rate_hz > 0.0) {
        return Err(ReportError::Rate(options.rate_hz));
    }
    let meta = SessionMeta::read(dir).map_err(|cause| ReportError::Session {
        dir: shown.clone(),
        cause,
    })?;
    let log_damage =
        check_raw_log(&dir.join(&meta.raw_log)).map_err(|cause| ReportError::RawLog {
            dir: shown.clone(),
            path: dir.join(&meta.raw_log).display().to_string(),
            cause,
        })?;
    // A protocol's reference task is the zero of the angles, unless a reference was chosen.
    let mut kinematics = options.kinematics.clone();
    if let (Some(m), Some(r)) = (
        kinematics.mounting.as_mut(),
        reference_pose(&meta, options.rate_hz),
    ) && m.reference == ReferencePose::Auto
    {
        m.reference = r;
    }
    let input = DerivedSession::load(dir, options.mode, options.rate_hz, &kinematics, &|_| {})
        .map_err(|cause| ReportError::Load {
            dir: shown.clone(),
            cause,
        })?;
    let rom = range_of_motion(&input.series);
    if !rom.values().any(JointRom::is_measured) {
        return Err(ReportError::NoData { dir: shown });
    }
    let full_scale = crate::recording::summary::summarize(dir)
        .ok()
        .and_then(|s| full_scale_words(&s));
    Ok(SessionData {
        input,
        rom,
        log_damage,
        full_scale,
    })
}

/// The stretches in which a sensor read its full scale, for the report's warnings.
fn full_scale_words(s: &crate::recording::summary::SessionSummary) -> Option<String> {
    let first = s.full_scale.first()?;
    let sensors: std::collections::BTreeSet<u8> = s.full_scale.iter().map(|f| f.imu).collect();
    let longest = s
        .full_scale
        .iter()
        .map(|f| f.to_s - f.from_s)
        .fold(0.0f64, f64::max);
    let gyroscope = s.full_scale.iter().any(|f| f.gyroscope);
    let what = if gyroscope {
        "gyroscope"
    } else {
        "accelerometer"
    };
    Some(format!(
        "The movement went beyond the range set for the sensors: {n} stretches on {k} sensors \
         read their {what}'s full scale (the first at {t:.1} s, the longest {l:.2} s; `handmocap \
         info` lists them). The angles in them are not measured; choose a larger range in Setup \
         for such movements.",
        n = s.full_scale.len(),
        k = sensors.len(),
        t = first.from_s,
        l = longest,
    ))
}

/// Reads the raw log through once: `Err` if it cannot be opened at all, `Ok(Some(what))` naming each
/// damaged range (everything intact around them is still used), `Ok(None)` if it is whole.
fn check_raw_log(path: &Path) -> Result<Option<String>, String> {
    let mut reader = RawLogReader::open(path).map_err(|d| d.to_string())?;
    let mut damaged = Vec::new();
    while let Some(record) = reader.next_record() {
        if let Err(range) = record {
            damaged.push(range.to_string());
        }
    }
    Ok((!damaged.is_empty()).then(|| damaged.join("; ")))
}

impl Report {
    /// The report of `session`, compared with `earlier` if given; collects the warnings.
    pub fn new(
        session: SessionData,
        earlier: Option<SessionData>,
        options: ReportOptions,
    ) -> Report {
        let mut warnings = Vec::new();
        if let Some(d) = &session.log_damage {
            warnings.push(format!(
                "The raw data of this session is damaged ({d}); the report covers everything intact around the damage."
            ));
        }
        if let Some(f) = &session.full_scale {
            warnings.push(f.clone());
        }
        if let Some(words) = session.input.series.magnetometer.words() {
            let mut w = words.to_owned();
            w[..1].make_ascii_uppercase();
            warnings.push(format!(
                "{w}. On the simulator every joint's angles, the thumb's included, are about as accurate as with magnetometers (the worst joint within 0.5° of flexion and 1° of ab/adduction), provided the recording begins with the hand flat on the table: that pose gives each joint's heading."
            ));
        }
        let comparison = earlier.map(|earlier| {
            let (mut w, notes) = comparison_findings(session.meta(), earlier.meta());
            if let Some(d) = &earlier.log_damage {
                w.push(format!(
                    "The raw data of the comparison session is damaged ({d}); its ranges cover everything intact around the damage."
                ));
            }
            warnings.append(&mut w);
            Comparison {
                changes: rom_change(&earlier.rom, &session.rom),
                earlier,
                notes,
            }
        });
        Report {
            session,
            comparison,
            clinical: None,
            progress: None,
            hands: Vec::new(),
            warnings,
            options,
        }
    }

    /// The report as a PDF document.
    pub fn render(&self) -> RenderedPdf {
        sections::render(self)
    }
}

/// Warnings (different or unknown patient, different hand) and notes (different task, order of the
/// sessions) about comparing `this` with `earlier`.
fn comparison_findings(this: &SessionMeta, earlier: &SessionMeta) -> (Vec<String>, Vec<String>) {
    let mut warnings = Vec::new();
    let mut notes = Vec::new();
    let name = |m: &SessionMeta| {
        m.patient_pseudonym
            .as_deref()
            .map(str::trim)
            .filter(|p| !p.is_empty())
            .map(str::to_owned)
    };
    match (name(this), name(earlier)) {
        (Some(a), Some(b)) if a != b => warnings.push(format!(
            "Different patients: this session belongs to '{a}', the comparison session to '{b}'. \
             The change in range of motion compares two different people."
        )),
        (Some(_), Some(_)) => {}
        (a, b) => {
            let missing = match (a.is_none(), b.is_none()) {
                (true, true) => "Neither session has",
                (true, false) => "This session has",
                _ => "The comparison session has",
            };
            warnings.push(format!(
                "{missing} no patient pseudonym: it cannot be confirmed that both sessions are of the same patient."
            ));
        }
    }
    if this.side != earlier.side {
        warnings.push(format!(
            "Different hands: this session measured the {} hand, the comparison session the {} hand.",
            this.side.name(),
            earlier.side.name()
        ));
    }
    let task = |m: &SessionMeta| m.task.clone().unwrap_or_else(|| "not entered".into());
    if task(this) != task(earlier) {
        notes.push(format!(
            "Different tasks: '{}' in this session, '{}' in the comparison session.",
            task(this),
            task(earlier)
        ));
    }
    let time = |m: &SessionMeta| humantime::parse_rfc3339_weak(&m.created_utc).ok();
    if let (Some(a), Some(b)) = (time(this), time(earlier))
        && b > a
    {
        notes.push(
            "The comparison session was recorded after this one; changes are this session minus the later one."
                .to_owned(),
        );
    }
    (warnings, notes)
}

/// Writes `bytes` to `path` through a temporary file in the same directory, so a failed write leaves
/// no partial report (and an earlier report at `path` stays whole).
pub fn write_pdf(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let err = |p: &Path, cause| ReportError::Write {
        path: p.display().to_string(),
        cause,
    };
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    std::fs::create_dir_all(&parent).map_err(|e| err(&parent, e))?;
    crate::atomic_file::write_whole(path, bytes).map_err(|e| err(path, e))
}

/// Loads `session` (and `compare`), renders the report and writes it to `out`. Nothing is written
/// unless both sessions load.
pub fn generate(
    session: &Path,
    compare: Option<&Path>,
    out: &Path,
    options: &ReportOptions,
) -> Result<ReportOutcome, ReportError> {
    generate_with_hands(session, compare, out, options, &|_| Vec::new())
}

/// As [`generate`], with pictures of the hand that `hands` makes from the loaded session (the app
/// renders them with wgpu; this crate has no GPU).
pub fn generate_with_hands(
    session: &Path,
    compare: Option<&Path>,
    out: &Path,
    options: &ReportOptions,
    hands: &dyn Fn(&DerivedSession) -> Vec<HandPicture>,
) -> Result<ReportOutcome, ReportError> {
    // The earlier session first, kept as its metadata and range of motion only, so that the two
    // sessions' angle series are never in memory together.
    let earlier = compare
        .map(|c| load_session(c, options).map(SessionData::for_comparison))
        .transpose()?;
    let this = load_session(session, options)?;
    let mut metrics = session_metrics(&this.input);
    compare_with_other_hand(session, this.meta(), &mut metrics);
    let clinical = Clinical {
        metrics,
        previous: previous_session(session, this.meta()),
    };
    let progress = match (
        options.progress,
        &this.meta().patient_pseudonym,
        session.parent(),
    ) {
        (true, Some(who), Some(store)) => {
            // TAM of one protocol is followed against the same protocol (TPM is another measure).
            let filter = crate::assessment::ProgressFilter {
                all: false,
                protocol: Some(this.meta().protocol.clone().unwrap_or_default()),
            };
            crate::assessment::patient_progress(store, who, &filter).ok()
        }
        _ => None,
    };
    let pictures = hands(&this.input);
    let mut report = Report::new(this, earlier, options.clone());
    report.hands = pictures;
    report.clinical = Some(clinical);
    report.progress = progress;
    if options.progress && report.progress.is_none() {
        report.warnings.push(
            "No progress page: the session has no patient pseudonym, or its store cannot be read."
                .to_owned(),
        );
    }
    let pdf = report.render();
    write_pdf(out, &pdf.bytes)?;
    Ok(ReportOutcome {
        pages: pdf.pages,
        warnings: report.warnings,
        rom: report.session.rom,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_core::anatomy::Side;

    fn meta(pseudonym: Option<&str>, task: &str, created: &str) -> SessionMeta {
        SessionMeta {
            patient_pseudonym: pseudonym.map(str::to_owned),
            task: Some(task.to_owned()),
            created_utc: created.to_owned(),
            ..SessionMeta::default()
        }
    }

    #[test]
    fn a_different_or_missing_pseudonym_is_a_warning_and_a_different_task_a_note() {
        let a = meta(Some("P-017"), "fist", "2026-03-10T09:00:00Z");
        let b = meta(Some(" P-017 "), "fist", "2026-03-01T09:00:00Z");
        assert_eq!(comparison_findings(&a, &b), (vec![], vec![]));
        let c = meta(Some("P-021"), "pinch", "2026-03-01T09:00:00Z");
        let (w, n) = comparison_findings(&a, &c);
        assert_eq!(w.len(), 1);
        assert!(
            w[0].contains("'P-017'") && w[0].contains("'P-021'"),
            "{w:?}"
        );
        assert!(n.len() == 1 && n[0].contains("'pinch'"), "{n:?}");
        let (w, _) = comparison_findings(&a, &meta(None, "fist", "2026-03-01T09:00:00Z"));
        assert!(
            w[0].starts_with("The comparison session has no patient pseudonym"),
            "{w:?}"
        );
    }

    #[test]
    fn another_hand_and_a_later_comparison_session_are_pointed_out() {
        let a = meta(Some("P-017"), "fist", "2026-03-01T09:00:00Z");
        let mut b = meta(Some("P-017"), "fist", "2026-03-10T09:00:00Z");
        b.side = Side::Left;
        let (w, n) = comparison_findings(&a, &b);
        assert!(
            w.len() == 1 && w[0].contains("right hand") && w[0].contains("left hand"),
            "{w:?}"
        );
        assert!(n.len() == 1 && n[0].contains("after this one"), "{n:?}");
    }

    #[test]
    fn a_failed_write_leaves_no_file_behind() {
        let dir = tempfile::tempdir().unwrap();
        // A directory where the file should go: the rename fails.
        let target = dir.path().join("taken");
        std::fs::create_dir_all(target.join("inner")).unwrap();
        let e = write_pdf(&target, b"%PDF-1.7").unwrap_err();
        assert!(e.to_string().contains("taken"), "{e}");
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "only the directory itself remains");
        write_pdf(&dir.path().join("sub/r.pdf"), b"%PDF-1.7").unwrap();
        assert_eq!(
            std::fs::read(dir.path().join("sub/r.pdf")).unwrap(),
            b"%PDF-1.7"
        );
    }
}
