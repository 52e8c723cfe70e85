//! One BROAD trial read from its CSV file (IMU data, ground truth, movement flags); never
//! evaluates or filters the data.

use std::path::{Path, PathBuf};

use glam::{DQuat, DVec3};

use super::BroadError;

/// Header line required in every trial CSV.
pub(crate) const TRIAL_HEADER: [&str; 15] = [
    "t", "acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z", "mag_x", "mag_y", "mag_z", "qw",
    "qx", "qy", "qz", "movement",
];

/// A BROAD trial: one row per IMU sample, all vectors in the IMU (sensor) frame.
#[derive(Debug, Clone)]
pub struct Trial {
    /// Trial name: the file stem, e.g. `02_undisturbed_slow_rotation_B`.
    pub name: String,
    /// File the trial was read from.
    pub path: PathBuf,
    /// Sample time stamps (s).
    pub time_s: Vec<f64>,
    /// Sample period (s), from the time column: `(t_last - t_first) / (n - 1)` rounded to whole
    /// nanoseconds; for a single row, BROAD's nominal 0.0035 s.
    pub sample_period_s: f64,
    /// Accelerometer, specific force (m/s²).
    pub acc_m_s2: Vec<DVec3>,
    /// Gyroscope (rad/s).
    pub gyr_rad_s: Vec<DVec3>,
    /// Magnetometer (µT).
    pub mag_ut: Vec<DVec3>,
    /// OMC ground truth, sensor→ENU, normalised; `None` where the file has no finite quaternion.
    pub truth_world_from_sensor: Vec<Option<DQuat>>,
    /// `true` for samples of the movement phase (the evaluated ones).
    pub movement: Vec<bool>,
}

impl Trial {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// `true` if the trial has no samples (never the case for a trial returned by [`read_trial`]).
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }
}

/// BROAD's nominal sample period (s), used when a file has a single row.
const NOMINAL_PERIOD_S: f64 = 0.0035;

/// Reads a trial CSV. Fails with an error naming the file and line on any malformed content;
/// IMU fields may hold `NaN`/`inf` (passed through for the filter to handle), ground-truth
/// quaternions with any non-finite component become `None`.
pub fn read_trial(path: &Path) -> Result<Trial, BroadError> {
    let mut reader = open_csv(path)?;
    check_header(path, &mut reader, &TRIAL_HEADER)?;
    let mut trial = Trial {
        name: path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        path: path.to_path_buf(),
        time_s: Vec::new(),
        sample_period_s: NOMINAL_PERIOD_S,
        acc_m_s2: Vec::new(),
        gyr_rad_s: Vec::new(),
        mag_ut: Vec::new(),
        truth_world_from_sensor: Vec::new(),
        movement: Vec::new(),
    };
    let mut record = csv::ByteRecord::new();
    loop {
        match reader.read_byte_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(path, &e)),
        }
        let line = record.position().map_or(0, |p| p.line());
        let field = |i: usize| parse_f64(path, line, &record, i, TRIAL_HEADER[i]);
        let vec = |i: usize| -> Result<DVec3, BroadError> {
            Ok(DVec3::new(field(i)?, field(i + 1)?, field(i + 2)?))
        };
        trial.time_s.push(field(0)?);
        trial.acc_m_s2.push(vec(1)?);
        trial.gyr_rad_s.push(vec(4)?);
        trial.mag_ut.push(vec(7)?);
        let (w, x, y, z) = (field(10)?, field(11)?, field(12)?, field(13)?);
        let q = DQuat::from_xyzw(x, y, z, w);
        let truth = if q.is_finite() && q.length_squared() > 0.0 {
            Some(q.normalize())
        } else {
            None
        };
        trial.truth_world_from_sensor.push(truth);
        let movement = match record.get(14) {
            Some(b"1") => true,
            Some(b"0") => false,
            other => {
                return Err(BroadError::Field {
                    path: path.to_path_buf(),
                    line,
                    column: "movement",
                    message: format!(
                        "expected 0 or 1, found {:?}",
                        String::from_utf8_lossy(other.unwrap_or_default())
                    ),
                });
            }
        };
        trial.movement.push(movement);
    }
    let n = trial.time_s.len();
    if n == 0 {
        return Err(BroadError::Content {
            path: path.to_path_buf(),
            message: "no data rows".into(),
        });
    }
    if n > 1 {
        let period = (trial.time_s[n - 1] - trial.time_s[0]) / (n - 1) as f64;
        if !(period.is_finite() && period > 0.0) {
            return Err(BroadError::Content {
                path: path.to_path_buf(),
                message: format!("time column does not increase (period {period} s)"),
            });
        }
        // Time stamps carry limited decimals; rounding the mean step to whole nanoseconds
        // recovers the nominal period exactly (0.0035 s for BROAD).
        trial.sample_period_s = (period * 1e9).round() / 1e9;
    }
    Ok(trial)
}

/// Opens a headerless CSV reader over `path` (the header is checked by [`check_header`]).
pub(crate) fn open_csv(path: &Path) -> Result<csv::Reader<std::fs::File>, BroadError> {
    let file = std::fs::File::open(path).map_err(|source| BroadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(false)
        .from_reader(file))
}

/// Reads the first record and checks it equals `expected`.
pub(crate) fn check_header(
    path: &Path,
    reader: &mut csv::Reader<std::fs::File>,
    expected: &[&str],
) -> Result<(), BroadError> {
    let mut header = csv::StringRecord::new();
    let found = match reader.read_record(&mut header) {
        Ok(true) => header.iter().collect::<Vec<_>>().join(","),
        Ok(false) => String::new(),
        Err(e) => return Err(csv_error(path, &e)),
    };
    if header.iter().ne(expected.iter().copied()) {
        return Err(BroadError::Header {
            path: path.to_path_buf(),
            found,
            expected: expected.join(","),
        });
    }
    Ok(())
}

/// Converts a csv-crate error into [`BroadError::Csv`] or [`BroadError::Io`].
pub(crate) fn csv_error(path: &Path, e: &csv::Error) -> BroadError {
    let line = e.position().map_or(0, |p| p.line());
    BroadError::Csv {
        path: path.to_path_buf(),
        line,
        message: e.to_string(),
    }
}

/// Parses field `i` of `record` as f64 (accepts `NaN`, `inf`).
pub(crate) fn parse_f64(
    path: &Path,
    line: u64,
    record: &csv::ByteRecord,
    i: usize,
    column: &'static str,
) -> Result<f64, BroadError> {
    let bytes = record.get(i).unwrap_or_default();
    std::str::from_utf8(bytes)
        .ok()
        .and_then(|s| s.trim().parse::<f64>().ok())
        .ok_or_else(|| BroadError::Field {
            path: path.to_path_buf(),
            line,
            column,
            message: format!("not a number: {:?}", String::from_utf8_lossy(bytes)),
        })
}

/// `true` if the first line of `path` is the trial header (used to pick trial files out of a
/// directory). Unreadable files count as not a trial.
pub(crate) fn looks_like_trial(path: &Path) -> bool {
    use std::io::BufRead;
    let Ok(file) = std::fs::File::open(path) else {
        return false;
    };
    let mut first = String::new();
    if std::io::BufReader::new(file).read_line(&mut first).is_err() {
        return false;
    }
    first.trim_end() == TRIAL_HEADER.join(",")
}

impl Trial {
    /// The IMU rows as filter input (every row carries a magnetometer sample).
    pub fn imu_samples(&self) -> Vec<handmocap_core::fusion::ImuSample> {
        self.gyr_rad_s
            .iter()
            .zip(&self.acc_m_s2)
            .zip(&self.mag_ut)
            .map(
                |((&gyr_rad_s, &acc_m_s2), &mag_ut)| handmocap_core::fusion::ImuSample {
                    gyr_rad_s,
                    acc_m_s2,
                    mag_ut: Some(mag_ut),
                },
            )
            .collect()
    }
}
