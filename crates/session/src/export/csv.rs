//! `--format csv` beyond joint angles (those are `derive::angles::write_angles_csv`, the truth.csv
//! columns): segment quaternions (`--content quaternions`, the truth.csv quaternion columns) and the
//! calibrated sensor data the filters were fed (`--content sensors`, one row per sample and sensor).

use std::path::Path;

use super::ExportError;
use crate::derive::DerivedSession;
use crate::derive::reprocess::{ReprocessError, calibrated_samples};
use crate::recording::SessionMeta;
use crate::recording::summary::imu_location;
use handmocap_core::anatomy::Segment;

/// `t_s`, then `<segment>_qw,_qx,_qy,_qz` for every segment (`world_from_segment`, ENU, scalar first);
/// empty where the segment has no sensor at that instant.
pub fn write_quaternions_csv(input: &DerivedSession, path: &Path) -> Result<(), ExportError> {
    let mut w = ::csv::Writer::from_writer(super::create(path)?);
    let fail = |e: ::csv::Error| ExportError::format(path, e);
    let mut header = vec!["t_s".to_owned()];
    for s in Segment::all() {
        for c in ["qw", "qx", "qy", "qz"] {
            header.push(format!("{}_{c}", s.name()));
        }
    }
    w.write_record(&header).map_err(fail)?;
    let mut rec: Vec<String> = Vec::with_capacity(header.len());
    for (t, row) in input
        .series
        .t_s
        .iter()
        .zip(&input.series.world_from_segment)
    {
        rec.clear();
        rec.push(format!("{t:.3}"));
        for q in row.values() {
            match q {
                Some(q) => rec.extend([q.w, q.x, q.y, q.z].map(|v| format!("{v:.8}"))),
                None => rec.extend(std::iter::repeat_n(String::new(), 4)),
            }
        }
        w.write_record(&rec).map_err(fail)?;
    }
    w.flush().map_err(|e| ExportError::io(path, e))
}

/// Columns of the sensor CSV.
pub const SENSOR_COLUMNS: [&str; 10] = [
    "imu",
    "location",
    "sensor",
    "index",
    "t_s",
    "x",
    "y",
    "z",
    "unit",
    "saturated",
];

/// One row per sample and sensor: `imu` (0 base, 1-15 strips, 16 forearm), `location` (e.g.
/// `port 2 middle (index)`), `sensor` (`acc`, `gyr`, `mag`), its sample `index`, stream time `t_s`,
/// `x,y,z` in the MPU9250's axes after calibration, `unit` (`m/s^2`, `rad/s`, `uT`) and `saturated`
/// (0/1). Returns where the raw log is damaged, if it is (rows stop there).
pub fn write_sensors_csv(dir: &Path, path: &Path) -> Result<Option<String>, ExportError> {
    let meta = SessionMeta::read(dir).map_err(ReprocessError::from)?;
    let (imus, damage) = calibrated_samples(dir)?;
    let mut w = ::csv::Writer::from_writer(super::create(path)?);
    let fail = |e: ::csv::Error| ExportError::format(path, e);
    w.write_record(SENSOR_COLUMNS).map_err(fail)?;
    for imu in &imus {
        let id = imu.imu.index().to_string();
        let loc = imu_location(&meta, imu.imu);
        let mut row = |sensor: &str, index: u32, t: f64, v: glam::DVec3, unit: &str, sat: bool| {
            w.write_record([
                id.as_str(),
                loc.as_str(),
                sensor,
                &index.to_string(),
                &format!("{t:.4}"),
                &format!("{:.6}", v.x),
                &format!("{:.6}", v.y),
                &format!("{:.6}", v.z),
                unit,
                if sat { "1" } else { "0" },
            ])
        };
        for s in &imu.acc_gyr {
            row("acc", s.index, s.t_s, s.acc_m_s2, "m/s^2", s.acc_saturated).map_err(fail)?;
            row("gyr", s.index, s.t_s, s.gyr_rad_s, "rad/s", s.gyr_saturated).map_err(fail)?;
        }
        for s in &imu.mag {
            row("mag", s.index, s.t_s, s.mag_ut, "uT", false).map_err(fail)?;
        }
    }
    w.flush().map_err(|e| ExportError::io(path, e))?;
    Ok(damage)
}
