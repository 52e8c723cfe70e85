//! Session exports (`handmocap export SESSION --format F --out PATH`, and the Review screen): a session's
//! joint angles, segment orientations and reconstructed 3D hand written as files other tools read. The
//! formats are described in docs/EXPORTS.md. Everything here is derived from the raw log through
//! `derive::angles`; nothing is read from anywhere else.

pub mod bids;
pub mod bids_raw;
pub mod bvh;
pub mod c3d;
pub mod csv;
pub mod json;
pub mod opensim;

use std::path::Path;

use glam::{DQuat, DVec3};

use crate::derive::DerivedSession;
use crate::derive::angles::AngleSeries;
use crate::derive::reprocess::ReprocessError;
use handmocap_core::anatomy::Segment;
use handmocap_core::kinematics::{HandReconstruction, reconstruct};

/// Why an export failed; names the file and what went wrong.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Session(#[from] ReprocessError),
    #[error("cannot write {path}: {}", crate::words::io_words(source))]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {message}")]
    Format { path: String, message: String },
}

impl ExportError {
    pub fn io(path: &Path, source: std::io::Error) -> ExportError {
        ExportError::Io {
            path: path.display().to_string(),
            source,
        }
    }

    pub fn format(path: &Path, message: impl std::fmt::Display) -> ExportError {
        ExportError::Format {
            path: path.display().to_string(),
            message: message.to_string(),
        }
    }

    /// The same error, naming `to` where it named `from`.
    fn naming(self, from: &Path, to: &Path) -> ExportError {
        let (from, to) = (from.display().to_string(), to.display().to_string());
        let rename = |p: String| if p == from { to.clone() } else { p };
        match self {
            ExportError::Io { path, source } => ExportError::Io {
                path: rename(path),
                source,
            },
            ExportError::Format { path, message } => ExportError::Format {
                path: rename(path),
                message: message.replace(&from, &to),
            },
            other => other,
        }
    }
}

/// What an angle series can be exported as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Joint angles, the columns of the simulator's `truth.csv`.
    AnglesCsv,
    /// Segment orientations as quaternions.
    QuaternionsCsv,
    Json,
    Sto,
    Mot,
    C3d,
    Bvh,
}

/// Writes `input` as `format` to `path`, whole or not at all: the file is written beside `path` as
/// `.partial-NAME` and renamed over `path` only once complete, so a failed export (disk full, a refused
/// series) leaves no truncated file and keeps an earlier export at `path` as it was.
pub fn write(format: Format, input: &DerivedSession, path: &Path) -> Result<(), ExportError> {
    write_whole(path, |tmp| match format {
        Format::AnglesCsv => crate::derive::angles::write_angles_csv(&input.series, create(tmp)?)
            .map_err(|e| ExportError::format(tmp, e)),
        Format::QuaternionsCsv => csv::write_quaternions_csv(input, tmp),
        Format::Json => json::write_json(input, tmp),
        Format::Sto => opensim::write_sto(input, tmp),
        Format::Mot => opensim::write_mot(input, tmp),
        Format::C3d => c3d::write_c3d(input, tmp),
        Format::Bvh => bvh::write_bvh(input, tmp),
    })
}

/// Runs `write` on a temporary file beside `path` and renames it to `path` if it succeeds; removes it
/// if not. Errors name `path`, not the temporary file.
pub fn write_whole<T>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<T, ExportError>,
) -> Result<T, ExportError> {
    create_parent_dir(path)?;
    let tmp = crate::atomic_file::partial_path(path);
    crate::atomic_file::replace_whole(path, write, ExportError::io)
        .map_err(|e| e.naming(&tmp, path))
}

/// Creates the directory `path` will be written in, if it does not exist.
pub fn create_parent_dir(path: &Path) -> Result<(), ExportError> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| ExportError::io(parent, e))?;
    }
    Ok(())
}

/// Creates `path` (and its parent directory) for writing, buffered.
pub fn create(path: &Path) -> Result<std::io::BufWriter<std::fs::File>, ExportError> {
    create_parent_dir(path)?;
    let file = std::fs::File::create(path).map_err(|e| ExportError::io(path, e))?;
    Ok(std::io::BufWriter::new(file))
}

/// Refuses a series with no instants or whose per-instant arrays disagree in length (the formats
/// below all write one row or frame per instant and cannot represent either).
pub(crate) fn check_series(series: &AngleSeries, path: &Path) -> Result<(), ExportError> {
    let n = series.t_s.len();
    if n == 0 {
        return Err(ExportError::format(
            path,
            "the session has no samples to export",
        ));
    }
    if series.angles.len() != n || series.world_from_segment.len() != n {
        return Err(ExportError::format(
            path,
            format!(
                "angle series is inconsistent: {n} times, {} angle rows, {} orientation rows",
                series.angles.len(),
                series.world_from_segment.len()
            ),
        ));
    }
    if !(series.rate_hz.is_finite() && series.rate_hz > 0.0) {
        return Err(ExportError::format(
            path,
            format!("output rate {} Hz is not a positive number", series.rate_hz),
        ));
    }
    Ok(())
}

/// The posed 3D hand at instant `k` (`kinematics::reconstruct`, wrist joint centre at the world
/// origin, unmeasured joints neutral), `None` where the base unit has no orientation.
pub(crate) fn reconstruction(series: &AngleSeries, k: usize) -> Option<HandReconstruction> {
    let hand: DQuat = series.world_from_segment.get(k)?[Segment::Hand]?;
    let angles = series.angles.get(k)?;
    Some(reconstruct(&series.model, hand, angles, DVec3::ZERO))
}

/// Synthetic inputs for the exporters' unit tests: a hand moving through a smooth pose sequence.
#[cfg(test)]
pub(crate) mod test_support {
    use glam::DQuat;

    use super::DerivedSession;
    use crate::derive::angles::AngleSeries;
    use crate::recording::SessionMeta;
    use handmocap_core::anatomy::{HandModel, PerJoint, Side, compose_segments};
    use handmocap_core::kinematics::JointAngles;

    /// `n` instants at `rate_hz` of a right hand, every segment measured.
    pub fn input(n: usize, rate_hz: f64) -> DerivedSession {
        input_for(n, rate_hz, Side::Right)
    }

    pub fn input_for(n: usize, rate_hz: f64, side: Side) -> DerivedSession {
        let model = HandModel::average().unwrap().for_side(side);
        let mut t_s = Vec::with_capacity(n);
        let mut angles = Vec::with_capacity(n);
        let mut world_from_segment = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 / rate_hz;
            let mut rad = PerJoint::splat([0.0; 3]);
            for (j, a) in rad.values_mut().enumerate() {
                let p = 0.3 * j as f64;
                *a = [
                    0.6 + 0.5 * (1.3 * t + p).sin(),
                    0.15 * (0.7 * t + p).cos(),
                    0.1 * (0.4 * t - p).sin(),
                ];
            }
            let forearm = DQuat::from_rotation_z(0.8 * t) * DQuat::from_rotation_x(0.5 + 0.3 * t);
            let segs = compose_segments(&model, forearm, &rad);
            t_s.push(t);
            angles.push(JointAngles { rad: rad.map(Some) });
            world_from_segment.push(segs.map(Some));
        }
        DerivedSession {
            dir: std::path::PathBuf::from("synthetic"),
            meta: SessionMeta {
                side,
                ..SessionMeta::default()
            },
            series: AngleSeries {
                rate_hz,
                t_s,
                angles,
                world_from_segment,
                mounting: None,
                heading: Vec::new(),
                damage: None,
                magnetometer: crate::derive::angles::MagnetometerUse::Used,
                model,
            },
        }
    }

    pub fn text(path: &std::path::Path) -> String {
        std::fs::read_to_string(path).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leftovers(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(".partial-"))
            .collect()
    }

    #[test]
    fn every_format_written_whole_is_byte_identical_to_a_direct_write() {
        let dir = tempfile::tempdir().unwrap();
        let input = test_support::input(120, 100.0);
        let direct = |f: Format, p: &Path| match f {
            Format::AnglesCsv => crate::derive::angles::write_angles_csv(
                &input.series,
                std::fs::File::create(p).unwrap(),
            )
            .map_err(|e| ExportError::format(p, e)),
            Format::QuaternionsCsv => csv::write_quaternions_csv(&input, p),
            Format::Json => json::write_json(&input, p),
            Format::Sto => opensim::write_sto(&input, p),
            Format::Mot => opensim::write_mot(&input, p),
            Format::C3d => c3d::write_c3d(&input, p),
            Format::Bvh => bvh::write_bvh(&input, p),
        };
        let formats = [
            (Format::AnglesCsv, "a.csv"),
            (Format::QuaternionsCsv, "q.csv"),
            (Format::Json, "a.json"),
            (Format::Sto, "o.sto"),
            (Format::Mot, "a.mot"),
            (Format::C3d, "h.c3d"),
            (Format::Bvh, "h.bvh"),
        ];
        for (format, name) in formats {
            let whole = dir.path().join("exports").join(name);
            write(format, &input, &whole).unwrap();
            let plain = dir.path().join(format!("direct-{name}"));
            direct(format, &plain).unwrap();
            let (a, b) = (
                std::fs::read(&whole).unwrap(),
                std::fs::read(&plain).unwrap(),
            );
            assert!(a.len() > 1000, "{name}: {} bytes", a.len());
            assert_eq!(a, b, "{name}");
        }
        assert_eq!(leftovers(&dir.path().join("exports")), Vec::<String>::new());
    }

    #[test]
    fn a_failed_export_keeps_the_earlier_file_and_leaves_no_partial_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hand.bvh");
        write(Format::Bvh, &test_support::input(50, 100.0), &path).unwrap();
        let before = std::fs::read(&path).unwrap();

        // A series the format refuses, after an earlier good export to the same file.
        let mut bad = test_support::input(50, 100.0);
        bad.series.angles.truncate(10);
        let e = write(Format::Bvh, &bad, &path).unwrap_err().to_string();
        assert!(e.contains(&path.display().to_string()), "{e}");
        assert!(e.contains("inconsistent"), "{e}");
        assert!(!e.contains(".partial-"), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), before);

        // A writer that fails half way (as on a full disk): its bytes never reach `path`.
        let e = write_whole(&path, |tmp| {
            std::fs::write(tmp, b"HIERARCHY\nROOT trunc").map_err(|e| ExportError::io(tmp, e))?;
            Err::<(), _>(ExportError::io(tmp, std::io::Error::other("No space left")))
        })
        .unwrap_err()
        .to_string();
        assert_eq!(e, format!("cannot write {}: No space left", path.display()));
        assert_eq!(std::fs::read(&path).unwrap(), before);
        assert_eq!(leftovers(dir.path()), Vec::<String>::new());
    }
}
