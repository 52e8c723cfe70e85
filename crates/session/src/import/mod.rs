//! `handmocap import PATH...`: recordings made by other systems become sessions of the store.
//! `bids` reads BIDS-motion (a dataset, subject, session or one `_motion.tsv`), `plain_csv` the
//! plain CSV layout of docs/IMPORT.md; `map` turns tracked points into segments and sensor axes
//! into turns; `units` converts units; `write` stores a [`Recording`] through the same raw log and
//! `session.json` a recording from the base unit has, with a copy of every source file and its
//! SHA-256. A session appears whole or not at all: it is written into a hidden folder and renamed.

pub mod bids;
pub mod map;
pub mod plain_csv;
pub mod recording;
pub mod units;
pub mod write;

use std::io::Read as _;
use std::path::{Path, PathBuf};

use sha2::Digest as _;

pub use recording::{Recording, SensorTrack};

use crate::recording::session::SourceFile;
use handmocap_core::anatomy::Side;

/// Why nothing was imported; says which file, where, and what to do.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("cannot read {path}: {}", crate::words::io_words(cause))]
    Read { path: String, cause: std::io::Error },
    #[error("{file}, line {line}{}: {what}", crate::words::column_words(column))]
    Column {
        file: String,
        line: usize,
        column: String,
        what: String,
    },
    #[error("{file}: channel {channel} {what}")]
    Unit {
        file: String,
        channel: String,
        what: String,
    },
    #[error("{file}: the sensor `{tracked_point}` {what}")]
    Sensor {
        file: String,
        tracked_point: String,
        what: String,
    },
    #[error("{file}: the axes of `{tracked_point}`: {what}")]
    Axes {
        file: String,
        tracked_point: String,
        what: String,
    },
    #[error("{path}: {what}")]
    Layout { path: String, what: String },
    #[error("cannot write the session {path}: {}", crate::words::io_words(cause))]
    Write { path: String, cause: std::io::Error },
    #[error("cannot write the session: {0}")]
    Session(String),
}

/// What the user chose beyond the files.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportOptions {
    /// `--map`: tracked points to segments (and sensor axes).
    pub map: Option<PathBuf>,
    /// `--side`; else the source's (BIDS `participants.tsv` `hand_tested`, the CSV sidecar), else
    /// right.
    pub side: Option<Side>,
    /// `--hand-length-mm`, `--hand-breadth-mm`: override the source's.
    pub hand_length_mm: Option<f64>,
    pub hand_breadth_mm: Option<f64>,
}

/// Where the sessions go.
#[derive(Clone, Debug, PartialEq)]
pub enum Destination {
    /// This new (or empty) directory; only for a single recording.
    Dir(PathBuf),
    /// A new directory of this store per recording, named as recordings are.
    Store(PathBuf),
}

/// One recording imported.
#[derive(Clone, Debug)]
pub struct Imported {
    pub dir: PathBuf,
    pub name: String,
    pub sensors: usize,
    pub notes: Vec<String>,
}

/// Reads every recording at `paths` (each a BIDS dataset, subject, session or motion file, or a
/// plain CSV), then writes each as a session at `dest`. Nothing is written unless every recording
/// could be read; a session that fails while being written is removed whole.
pub fn import(
    paths: &[PathBuf],
    options: &ImportOptions,
    dest: &Destination,
) -> Result<Vec<Imported>, ImportError> {
    let map = match &options.map {
        Some(p) => map::read_map(p)?,
        None => Vec::new(),
    };
    let mut recordings = Vec::new();
    for path in paths {
        let found = if is_csv(path) {
            vec![plain_csv::read(path, &map, options)?]
        } else {
            bids::read(path, &map, options)?
        };
        recordings.extend(found);
    }
    // Sensors in segment order, whatever order the source named them in.
    for rec in &mut recordings {
        rec.sensors
            .sort_by_key(|s| handmocap_core::anatomy::Segment::all().position(|x| x == s.segment));
    }
    if recordings.is_empty() {
        return Err(ImportError::Layout {
            path: paths
                .first()
                .map_or_else(String::new, |p| p.display().to_string()),
            what: "holds no recording with ACCEL and GYRO channels".to_owned(),
        });
    }
    if let Destination::Dir(d) = dest
        && recordings.len() > 1
    {
        return Err(ImportError::Layout {
            path: d.display().to_string(),
            what: format!(
                "{} recordings were found, and --out takes one: use --sessions DIR to import \
                 them all into a store",
                recordings.len()
            ),
        });
    }
    for rec in &recordings {
        check_span(rec)?;
    }
    let mut out = Vec::new();
    for rec in &recordings {
        out.push(import_one(rec, dest)?);
    }
    Ok(out)
}

/// The longest recording taken: a day. Longer, the time is almost surely not in seconds.
const MAX_SPAN_S: f64 = 24.0 * 3600.0;

/// Refuses a recording whose sensors span more than a day.
fn check_span(rec: &Recording) -> Result<(), ImportError> {
    let times = rec.sensors.iter().flat_map(|s| {
        let m = s.mag.iter().flat_map(|(t, _)| t.iter().copied());
        s.t_s.iter().copied().chain(m)
    });
    let (lo, hi) = times.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
        (lo.min(t), hi.max(t))
    });
    if hi - lo > MAX_SPAN_S {
        return Err(ImportError::Layout {
            path: rec
                .files
                .first()
                .map_or_else(String::new, |f| f.display().to_string()),
            what: format!(
                "spans {:.0} hours: is its time column in seconds (a CSV may say `time [ms]`)?",
                (hi - lo) / 3600.0
            ),
        });
    }
    Ok(())
}

fn is_csv(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
}

/// Writes one recording into a hidden folder beside its destination, then renames it there.
fn import_one(rec: &Recording, dest: &Destination) -> Result<Imported, ImportError> {
    let write_err = |path: &Path| {
        let path = path.display().to_string();
        move |cause| ImportError::Write { path, cause }
    };
    let final_dir = match dest {
        Destination::Dir(d) => {
            if d.exists() && std::fs::read_dir(d).map_err(write_err(d))?.next().is_some() {
                return Err(ImportError::Layout {
                    path: d.display().to_string(),
                    what: "is not empty: a session is imported into a new folder".to_owned(),
                });
            }
            d.clone()
        }
        Destination::Store(root) => {
            std::fs::create_dir_all(root).map_err(write_err(root))?;
            let started = rec
                .recorded_utc
                .as_deref()
                .and_then(|t| humantime::parse_rfc3339_weak(t.trim_end_matches('Z')).ok())
                .unwrap_or_else(std::time::SystemTime::now);
            let dir = crate::recording::store::create_session_dir(
                root,
                started,
                rec.pseudonym.as_deref(),
                rec.task.as_deref().or(Some("import")),
            )
            .map_err(write_err(root))?;
            // The name is reserved; the session is written beside it and moved in once whole.
            std::fs::remove_dir(&dir).map_err(write_err(&dir))?;
            dir
        }
    };
    let name = final_dir
        .file_name()
        .map_or_else(|| "session".into(), |n| n.to_string_lossy().into_owned());
    let partial = final_dir.with_file_name(format!(".{name}.importing-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    let written = write_into(rec, &partial).and_then(|imported| {
        if final_dir.exists() {
            std::fs::remove_dir(&final_dir).map_err(write_err(&final_dir))?;
        }
        std::fs::rename(&partial, &final_dir).map_err(write_err(&final_dir))?;
        Ok(Imported {
            dir: final_dir.clone(),
            ..imported
        })
    });
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&partial);
    }
    written
}

fn write_into(rec: &Recording, dir: &Path) -> Result<Imported, ImportError> {
    let mut files: Vec<SourceFile> = Vec::new();
    for path in &rec.files {
        let f = hashed(path, &files)?;
        files.push(f);
    }
    let meta = write::write_session_into(rec, dir, files.clone())?;
    std::fs::create_dir_all(dir.join("source")).map_err(|cause| ImportError::Write {
        path: dir.display().to_string(),
        cause,
    })?;
    for (path, f) in rec.files.iter().zip(&files) {
        let copy = dir.join(&f.copy);
        std::fs::copy(path, &copy).map_err(|cause| ImportError::Write {
            path: copy.display().to_string(),
            cause,
        })?;
    }
    let notes = match &meta.source {
        Some(crate::recording::session::SessionSource::Import(s)) => s.notes.clone(),
        _ => Vec::new(),
    };
    Ok(Imported {
        dir: dir.to_owned(),
        name: rec.name.clone(),
        sensors: rec.sensors.len(),
        notes,
    })
}

/// A source file's size and SHA-256, and the name its copy will have in the session's `source/`.
fn hashed(path: &Path, so_far: &[SourceFile]) -> Result<SourceFile, ImportError> {
    let read_err = |cause| ImportError::Read {
        path: path.display().to_string(),
        cause,
    };
    let mut input = std::fs::File::open(path).map_err(read_err)?;
    let base = path
        .file_name()
        .map_or_else(|| "file".into(), |n| n.to_string_lossy().into_owned());
    let mut name = base.clone();
    let mut n = 2;
    while so_far.iter().any(|f| f.copy == format!("source/{name}")) {
        name = format!("{n}-{base}");
        n += 1;
    }
    let mut hash = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut bytes = 0u64;
    loop {
        let k = input.read(&mut buf).map_err(read_err)?;
        if k == 0 {
            break;
        }
        hash.update(&buf[..k]);
        bytes += k as u64;
    }
    Ok(SourceFile {
        path: path.display().to_string(),
        copy: format!("source/{name}"),
        bytes,
        sha256: hash.finalize().iter().map(|b| format!("{b:02x}")).collect(),
    })
}
