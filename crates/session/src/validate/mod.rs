//! `handmocap validate SESSION --reference FILE`: agreement of a session's joint angles with a
//! reference (an optical system, a goniometer, the simulator's `truth.csv`): the reference read
//! (`reference`), put on the session's time line (`align`), compared per joint and degree of freedom
//! (`agreement`), and written as text, JSON or a PDF with the curves and Bland–Altman plots (`pdf`).
//! docs/IMPORT.md describes the reference layout and the statistics.

pub mod agreement;
pub mod align;
mod pdf;
pub mod reference;

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use agreement::{Agreement, Comparison, Paired};
pub use align::{AlignMethod, Alignment};
pub use reference::{RefColumn, Reference};

use crate::derive::DerivedSession;

/// Why a validation could not be made; says which file, where and what to do.
#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    #[error("cannot read {path}: {}", crate::words::io_words(cause))]
    Read { path: String, cause: std::io::Error },
    #[error("{path}, line {line}{}: {what}", crate::words::column_words(column))]
    Reference {
        path: String,
        line: u64,
        column: String,
        what: String,
    },
    #[error("cannot align the reference: {0}")]
    Align(String),
    #[error(
        "no joint angle of the reference was measured by the session within {from_s}–{to_s} s \
         (session {session})"
    )]
    NothingInCommon {
        session: String,
        from_s: f64,
        to_s: f64,
    },
    #[error("cannot write {path}: {}", crate::words::io_words(cause))]
    Write { path: String, cause: std::io::Error },
}

/// How to put the reference on the session's time line.
#[derive(Clone, Debug, PartialEq)]
pub enum AlignChoice {
    /// The reference's time is the session's.
    Clock,
    /// Same-named events: the reference's in this TSV (`onset` and `trial_type`, `value` or
    /// `label`), the session's markers.
    Events(PathBuf),
    /// Cross-correlation of the flexions, searched within ±`max_lag_s`.
    CrossCorrelation { max_lag_s: f64 },
}

/// The validation's choices beyond how the angles are derived.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidateOptions {
    pub align: AlignChoice,
    /// Session time range compared, s.
    pub window_s: (f64, f64),
}

/// A finished validation.
#[derive(Clone, Debug)]
pub struct Validation {
    pub session: String,
    pub reference: String,
    /// `offline` or `online` (the live filter).
    pub mode: &'static str,
    pub alignment: Alignment,
    pub window_s: (f64, f64),
    pub reference_instants: usize,
    pub reference_span_s: (f64, f64),
    pub ignored_columns: Vec<String>,
    pub comparison: Comparison,
}

/// The JSON form (`--json`).
#[derive(Serialize)]
struct ValidationJson<'a> {
    format: &'static str,
    session: &'a str,
    reference: &'a str,
    mode: &'static str,
    alignment: &'a Alignment,
    /// The first and last session instants compared, s.
    compared_s: [f64; 2],
    reference_instants: usize,
    reference_span_s: [f64; 2],
    agreement: Vec<&'a Agreement>,
    unmeasured: &'a [String],
    ignored_columns: &'a [String],
}

impl Validation {
    /// Compares the derived session with `reference` (read by [`reference::read`]).
    pub fn run(
        session: &DerivedSession,
        reference: &Reference,
        options: &ValidateOptions,
        mode: &'static str,
    ) -> Result<Validation, ValidateError> {
        let alignment = match &options.align {
            AlignChoice::Clock => Alignment::clock(),
            AlignChoice::Events(path) => {
                let theirs = read_events(path)?;
                let ours: Vec<(f64, String)> = session
                    .meta
                    .markers
                    .iter()
                    .map(|m| (m.t_s, m.label.clone()))
                    .collect();
                align::by_events(&ours, &theirs)?
            }
            AlignChoice::CrossCorrelation { max_lag_s } => {
                align::by_cross_correlation(&session.series, reference, *max_lag_s)?
            }
        };
        let comparison =
            agreement::compare(&session.series, reference, &alignment, options.window_s);
        let dir = session.dir.display().to_string();
        if comparison.agreements.is_empty() {
            return Err(ValidateError::NothingInCommon {
                session: dir,
                from_s: options.window_s.0,
                to_s: options.window_s.1,
            });
        }
        Ok(Validation {
            session: dir,
            reference: reference.source.clone(),
            mode,
            alignment,
            window_s: options.window_s,
            reference_instants: reference.t_s.len(),
            reference_span_s: (
                reference.t_s.first().copied().unwrap_or(0.0),
                reference.t_s.last().copied().unwrap_or(0.0),
            ),
            ignored_columns: reference.ignored.clone(),
            comparison,
        })
    }

    /// The agreement of one joint angle, if compared.
    pub fn agreement(
        &self,
        joint: handmocap_core::anatomy::Joint,
        dof: handmocap_core::anatomy::JointDof,
    ) -> Option<&Agreement> {
        self.comparison
            .agreements
            .iter()
            .map(|(a, _)| a)
            .find(|a| a.joint == joint.name() && a.dof == dof)
    }

    /// The first and last session instants compared, s.
    pub fn compared_s(&self) -> (f64, f64) {
        let t = &self.comparison.t_s;
        (
            t.first().copied().unwrap_or(self.window_s.0),
            t.last().copied().unwrap_or(self.window_s.0),
        )
    }

    /// The alignment in one line.
    pub fn alignment_words(&self) -> String {
        let a = &self.alignment;
        // A tenth of a millisecond is below any reference's resolution: no "-0.0000".
        let offset = if a.offset_s.abs() < 5e-5 {
            0.0
        } else {
            a.offset_s
        };
        let mut s = format!(
            "{}: session time = reference time {:+.4} s",
            a.method.words(),
            offset
        );
        if let Some(r) = a.correlation {
            s += &format!(" (mean correlation {r:.3})");
        }
        if let (Some(n), Some(spread)) = (a.events_matched, a.events_spread_s) {
            s += &format!(" ({n} events matched, within {spread:.3} s of the median)");
        }
        s
    }

    /// The text table `handmocap validate` prints.
    pub fn text(&self) -> String {
        let mut out = format!(
            "session {} ({}) against {} ({} instants, {:.2}–{:.2} s)\nalignment: {}\n",
            self.session,
            self.mode,
            self.reference,
            self.reference_instants,
            self.reference_span_s.0,
            self.reference_span_s.1,
            self.alignment_words()
        );
        let (from, to) = self.compared_s();
        out +=
            &format!("compared {from:.2}–{to:.2} s session time; degrees, session − reference\n");
        out += &format!(
            "{:<12} {:<9} {:>6} {:>7} {:>7} {:>17} {:>8} {:>8} {:>6}\n",
            "joint", "dof", "n", "RMSE", "bias", "95% LoA", "max|e|", "at s", "r"
        );
        for (a, _) in &self.comparison.agreements {
            let r = a.correlation.map_or("—".to_owned(), |r| format!("{r:.3}"));
            out += &format!(
                "{:<12} {:<9} {:>6} {:>7.2} {:>+7.2} {:>8.2} … {:>6.2} {:>8.2} {:>8.2} {:>6}\n",
                a.joint,
                a.dof.name(),
                a.n,
                a.rmse_deg,
                a.bias_deg,
                a.loa_low_deg,
                a.loa_high_deg,
                a.max_abs_deg,
                a.max_at_s,
                r
            );
        }
        if !self.comparison.unmeasured.is_empty() {
            out += &format!(
                "not measured by the session: {}\n",
                self.comparison.unmeasured.join(", ")
            );
        }
        if !self.ignored_columns.is_empty() {
            out += &format!(
                "columns of the reference that are not joint angles, left out: {}\n",
                self.ignored_columns.join(", ")
            );
        }
        out
    }

    /// The JSON form, pretty-printed.
    pub fn json(&self) -> String {
        let j = ValidationJson {
            format: "handmocap-validation v1",
            session: &self.session,
            reference: &self.reference,
            mode: self.mode,
            alignment: &self.alignment,
            compared_s: self.compared_s().into(),
            reference_instants: self.reference_instants,
            reference_span_s: [self.reference_span_s.0, self.reference_span_s.1],
            agreement: self.comparison.agreements.iter().map(|(a, _)| a).collect(),
            unmeasured: &self.comparison.unmeasured,
            ignored_columns: &self.ignored_columns,
        };
        // Infinite window ends are written as null by serde_json; nothing here can fail to
        // serialise, but a failure still gives valid JSON rather than a panic.
        serde_json::to_string_pretty(&j).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// The PDF (a summary page, then a page per finger), written whole or not at all.
    pub fn write_pdf(&self, path: &Path) -> Result<(), ValidateError> {
        let bytes = pdf::document(self);
        crate::atomic_file::write_whole(path, &bytes).map_err(|cause| ValidateError::Write {
            path: path.display().to_string(),
            cause,
        })
    }
}

/// A TSV of events: `onset` (s) and a label column (`trial_type`, else `value`, else `label`).
fn read_events(path: &Path) -> Result<Vec<(f64, String)>, ValidateError> {
    let file = path.display().to_string();
    let bad = |line: u64, column: &str, what: String| ValidateError::Reference {
        path: file.clone(),
        line,
        column: column.to_owned(),
        what,
    };
    let text = std::fs::read_to_string(path).map_err(|cause| ValidateError::Read {
        path: file.clone(),
        cause,
    })?;
    let (header, rows) = crate::tsv::parse(&text);
    let onset = header.iter().position(|h| *h == "onset").ok_or_else(|| {
        bad(
            1,
            "onset",
            "no `onset` column (BIDS _events.tsv layout)".to_owned(),
        )
    })?;
    let label = ["trial_type", "value", "label"]
        .iter()
        .find_map(|name| header.iter().position(|h| h == name))
        .ok_or_else(|| {
            bad(
                1,
                "trial_type",
                "no column naming the events (trial_type, value or label)".to_owned(),
            )
        })?;
    let mut events = Vec::new();
    for (k, cells) in rows.iter().enumerate() {
        let line_no = k as u64 + 2;
        let t: f64 = cells
            .get(onset)
            .and_then(|c| c.parse().ok())
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| bad(line_no, "onset", "not a time in seconds".to_owned()))?;
        let name = cells.get(label).cloned().unwrap_or_default();
        events.push((t, name));
    }
    Ok(events)
}
