//! `--format csv` beyond joint angles (those are `derive::angles::write_angles_csv`, the truth.csv
//! columns): segment quaternions (`--content quaternions`, the truth.csv quaternion columns) and the
//! calibrated sensor data the filters were fed (`--content sensors`, one row per sample and sensor).

use std::path::Path;

use super::ExportError;
use crate::derive::DerivedSession;
use crate::derive::reprocess::ReprocessError;
use crate::derive::spill::Spill;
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
    // One IMU at a time from the spill files, so an hour of data is never in memory at once.
    let spill = Spill::create(dir, &meta).map_err(|e| ReprocessError::Spill(e.to_string()))?;
    let damage = spill.damage.clone();
    let mut w = ::csv::Writer::from_writer(super::create(path)?);
    let fail = |e: ::csv::Error| ExportError::format(path, e);
    let spill_error = |e: std::io::Error| ExportError::from(ReprocessError::Spill(e.to_string()));
    w.write_record(SENSOR_COLUMNS).map_err(fail)?;
    for imu in &spill.imus {
        let id = imu.imu.index().to_string();
        let loc = imu_location(&meta, imu.imu);
        let mut written: Result<(), ::csv::Error> = Ok(());
        let mut row = |sensor: &str, index: u32, t: f64, v: glam::DVec3, unit: &str, sat: bool| {
            if written.is_ok() {
                written = w.write_record([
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
                ]);
            }
        };
        imu.for_each_row(&mut |r| {
            let s = &r.sample;
            row("acc", s.index, s.t_s, s.acc_m_s2, "m/s^2", s.acc_saturated);
            row("gyr", s.index, s.t_s, s.gyr_rad_s, "rad/s", s.gyr_saturated);
        })
        .map_err(spill_error)?;
        imu.for_each_mag(&mut |m| row("mag", m.index, m.t_s, m.mag_ut, "uT", false))
            .map_err(spill_error)?;
        written.map_err(fail)?;
    }
    w.flush().map_err(|e| ExportError::io(path, e))?;
    Ok(damage)
}
