//! VQF reference output (`vqf_reference_NN.csv`) reader; never runs a filter.

use std::path::Path;

use glam::DQuat;

use super::BroadError;
use super::trial::{check_header, csv_error, open_csv, parse_f64};

const REFERENCE_HEADER: [&str; 7] = [
    "qw",
    "qx",
    "qy",
    "qz",
    "delta",
    "rest_detected",
    "mag_dist_detected",
];

/// Reference VQF 9D output for one trial, one entry per input sample.
#[derive(Debug, Clone, Default)]
pub struct ReferenceOutput {
    /// 9D orientation, sensor→ENU, exactly as written (not re-normalised).
    pub world_from_sensor: Vec<DQuat>,
    /// Heading offset between VQF's 6D and 9D estimates (rad).
    pub delta_rad: Vec<f64>,
    /// Rest detection flag.
    pub rest_detected: Vec<bool>,
    /// Magnetic disturbance detection flag.
    pub mag_dist_detected: Vec<bool>,
}

/// Reads a `vqf_reference_NN.csv` file; errors name the file and line.
pub fn read_reference(path: &Path) -> Result<ReferenceOutput, BroadError> {
    let mut reader = open_csv(path)?;
    check_header(path, &mut reader, &REFERENCE_HEADER)?;
    let mut out = ReferenceOutput::default();
    let mut record = csv::ByteRecord::new();
    loop {
        match reader.read_byte_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(csv_error(path, &e)),
        }
        let line = record.position().map_or(0, |p| p.line());
        let field = |i: usize| parse_f64(path, line, &record, i, REFERENCE_HEADER[i]);
        let flag = |i: usize| -> Result<bool, BroadError> {
            match record.get(i) {
                Some(b"1") => Ok(true),
                Some(b"0") => Ok(false),
                other => Err(BroadError::Field {
                    path: path.to_path_buf(),
                    line,
                    column: REFERENCE_HEADER[i],
                    message: format!(
                        "expected 0 or 1, found {:?}",
                        String::from_utf8_lossy(other.unwrap_or_default())
                    ),
                }),
            }
        };
        let (w, x, y, z) = (field(0)?, field(1)?, field(2)?, field(3)?);
        out.world_from_sensor.push(DQuat::from_xyzw(x, y, z, w));
        out.delta_rad.push(field(4)?);
        out.rest_detected.push(flag(5)?);
        out.mag_dist_detected.push(flag(6)?);
    }
    if out.world_from_sensor.is_empty() {
        return Err(BroadError::Content {
            path: path.to_path_buf(),
            message: "no data rows".into(),
        });
    }
    Ok(out)
}
