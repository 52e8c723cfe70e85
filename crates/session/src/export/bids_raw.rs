//! `export-bids --raw`: each sensor's calibrated samples as a tracking system of its own
//! (`tracksys-imuraw`), so others can re-analyse a dataset and `handmocap import` can read it back.
//! Per sensor three ACCEL (m/s^2), three GYRO (rad/s) and, where it has one, three MAGN (uT)
//! channels in its own MPU axes, `tracked_point` the segment it is on. The rows are on one grid:
//! the common sample period of the sensors (each IMU's rate is 1000/(1+n) Hz, so 1 ms at worst);
//! a sensor without a sample at a row has `n/a` there; a magnetometer sample sits at the row nearest
//! its time. Streamed one block per IMU at a time, so an hour needs no more memory than a minute.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use crate::derive::DerivedSession;
use crate::derive::reprocess::ReprocessError;
use crate::derive::spill::{Spill, SpilledImu, SpilledRow};
use handmocap_core::imu::MagSample;

use super::ExportError;

/// The `tracksys` label of the raw sensor data.
pub const TRACKSYS_RAW: &str = "imuraw";

/// What was written, for the sidecar.
#[derive(Clone, Debug)]
pub struct RawSummary {
    pub rate_hz: f64,
    pub rows: usize,
    pub sensors: Vec<RawSensor>,
}

/// One sensor of the raw motion file.
#[derive(Clone, Debug)]
pub struct RawSensor {
    pub segment: String,
    pub imu: u8,
    pub has_mag: bool,
}

impl RawSummary {
    /// The channels file.
    pub fn channels_tsv(&self) -> String {
        let mut out = String::from("name\tcomponent\ttype\ttracked_point\tunits\n");
        out.push_str("latency\tn/a\tLATENCY\tn/a\ts\n");
        for s in &self.sensors {
            for (kind, short, units, present) in [
                ("ACCEL", "acc", "m/s^2", true),
                ("GYRO", "gyr", "rad/s", true),
                ("MAGN", "mag", "uT", s.has_mag),
            ] {
                if !present {
                    continue;
                }
                for c in ["x", "y", "z"] {
                    writeln!(
                        out,
                        "{}_{short}_{c}\t{c}\t{kind}\t{}\t{units}",
                        s.segment, s.segment
                    )
                    .ok();
                }
            }
        }
        out
    }

    fn count(&self, kind: &str) -> usize {
        3 * self
            .sensors
            .iter()
            .filter(|s| kind != "MAGN" || s.has_mag)
            .count()
    }

    /// The motion file's sidecar.
    pub fn sidecar(&self, task: &str, s: &DerivedSession) -> serde_json::Value {
        let channels = 1 + self.count("ACCEL") + self.count("GYRO") + self.count("MAGN");
        serde_json::json!({
            "TaskName": task,
            "SamplingFrequency": self.rate_hz,
            "SamplingFrequencyEffective": self.rate_hz,
            "RecordingType": "continuous",
            "RecordingDuration": self.rows as f64 / self.rate_hz,
            "TrackingSystemName": "handmocap inertial sensors, calibrated samples",
            "Manufacturer": "handmocap",
            "ManufacturersModelName": "MPU9250 (ACC/GYR) with AK8963 (MAG)",
            "SoftwareVersions": s.meta.software_version,
            "MotionChannelCount": channels,
            "LATENCYChannelCount": 1,
            "ACCELChannelCount": self.count("ACCEL"),
            "GYROChannelCount": self.count("GYRO"),
            "MAGNChannelCount": self.count("MAGN"),
            "ANGACCELChannelCount": 0,
            "JNTANGChannelCount": 0,
            "MISCChannelCount": 0,
            "ORNTChannelCount": 0,
            "POSChannelCount": 0,
            "VELChannelCount": 0,
            "TrackedPointsCount": self.sensors.len(),
            "MissingValues": "n/a",
            "SensorAxes": "Each sensor's own MPU9250 axes, calibrated (the strips' flash calibration \
                           or the local store's); on this project's hardware x points distally and z \
                           away from the skin (dorsally).",
        })
    }
}

/// Writes the raw motion file at `path`; returns what it holds.
pub fn write_raw_motion(s: &DerivedSession, path: &Path) -> Result<RawSummary, ExportError> {
    let spill = Spill::create(&s.dir, &s.meta).map_err(|e| ReprocessError::Spill(e.to_string()))?;
    let spill_error = |e: std::io::Error| ExportError::from(ReprocessError::Spill(e.to_string()));
    let imus: Vec<(&SpilledImu, String)> = spill
        .imus
        .iter()
        .filter(|i| i.counts().0 > 0)
        .filter_map(|i| {
            crate::derive::angles::segment_of(&s.meta, i.imu).map(|seg| (i, seg.name()))
        })
        .collect();
    // The grid: the greatest common divisor of the periods, in whole milliseconds.
    let period_ms = imus
        .iter()
        .map(|(i, _)| (i.period_s * 1000.0).round().max(1.0) as u64)
        .reduce(gcd)
        .unwrap_or(10);
    let step_s = period_ms as f64 / 1000.0;
    let end_s = imus
        .iter()
        .filter_map(|(i, _)| {
            i.runs
                .last()
                .map(|r| f64::from(r.first_index) + r.rows as f64 - 1.0)
                .map(|last| last * i.period_s)
        })
        .fold(0.0, f64::max);
    let rows = (end_s / step_s).round() as usize + 1;
    let mut cursors: Vec<Cursor> = imus.iter().map(|(i, _)| Cursor::new(i)).collect();
    let summary = RawSummary {
        rate_hz: 1.0 / step_s,
        rows,
        sensors: imus
            .iter()
            .map(|(i, seg)| RawSensor {
                segment: seg.clone(),
                imu: i.imu.raw(),
                has_mag: i.counts().1 > 0,
            })
            .collect(),
    };
    super::write_whole(path, |tmp| {
        let mut out = super::create(tmp)?;
        let mut line = String::new();
        for k in 0..rows {
            let t = k as f64 * step_s;
            line.clear();
            write!(line, "{t:.4}").ok();
            for (c, sensor) in cursors.iter_mut().zip(&summary.sensors) {
                let row = c.row_at(k, step_s).map_err(spill_error)?;
                match row {
                    Some(r) => {
                        let (a, g) = (r.sample.acc_m_s2, r.sample.gyr_rad_s);
                        write!(
                            line,
                            "\t{:.6}\t{:.6}\t{:.6}\t{:.7}\t{:.7}\t{:.7}",
                            a.x, a.y, a.z, g.x, g.y, g.z
                        )
                        .ok();
                    }
                    None => line.push_str("\tn/a\tn/a\tn/a\tn/a\tn/a\tn/a"),
                }
                if sensor.has_mag {
                    match c.mag_at(k, step_s).map_err(spill_error)? {
                        Some(m) => {
                            let m = m.mag_ut;
                            write!(line, "\t{:.4}\t{:.4}\t{:.4}", m.x, m.y, m.z).ok();
                        }
                        None => line.push_str("\tn/a\tn/a\tn/a"),
                    }
                }
            }
            line.push('\n');
            out.write_all(line.as_bytes())
                .map_err(|e| ExportError::io(tmp, e))?;
        }
        out.flush().map_err(|e| ExportError::io(tmp, e))
    })?;
    Ok(summary)
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 { a } else { gcd(b, a % b) }
}

const BLOCK: u64 = 4096;

/// One IMU's rows and magnetometer samples, each read a block at a time in time order.
struct Cursor<'a> {
    rows: Sequence<'a, SpilledRow>,
    mags: Sequence<'a, MagSample>,
}

impl<'a> Cursor<'a> {
    fn new(imu: &'a SpilledImu) -> Cursor<'a> {
        Cursor {
            rows: Sequence::new(imu, imu.counts().0, SpilledImu::read_rows, |r| r.sample.t_s),
            mags: Sequence::new(imu, imu.counts().1, SpilledImu::read_mags, |m| m.t_s),
        }
    }

    /// The row whose sample time falls on grid row `k`, if the IMU has one.
    fn row_at(&mut self, k: usize, step_s: f64) -> std::io::Result<Option<SpilledRow>> {
        self.rows.at(k, step_s)
    }

    /// The magnetometer sample nearest grid row `k`, if one falls there.
    fn mag_at(&mut self, k: usize, step_s: f64) -> std::io::Result<Option<MagSample>> {
        self.mags.at(k, step_s)
    }
}

type ReadBlock<T> = fn(&SpilledImu, std::ops::Range<u64>, &mut Vec<T>) -> std::io::Result<()>;

/// Items of one spill file in time order, a block in memory at a time.
struct Sequence<'a, T> {
    imu: &'a SpilledImu,
    total: u64,
    read: ReadBlock<T>,
    time_s: fn(&T) -> f64,
    block: Vec<T>,
    next: u64,
    at: usize,
}

impl<'a, T: Copy> Sequence<'a, T> {
    fn new(imu: &'a SpilledImu, total: u64, read: ReadBlock<T>, time_s: fn(&T) -> f64) -> Self {
        Sequence {
            imu,
            total,
            read,
            time_s,
            block: Vec::new(),
            next: 0,
            at: 0,
        }
    }

    /// The item on grid row `k` (its time nearest the row's), skipping those before it.
    fn at(&mut self, k: usize, step_s: f64) -> std::io::Result<Option<T>> {
        loop {
            if self.at == self.block.len() {
                if self.next >= self.total {
                    return Ok(None);
                }
                let end = (self.next + BLOCK).min(self.total);
                self.block.clear();
                (self.read)(self.imu, self.next..end, &mut self.block)?;
                self.next = end;
                self.at = 0;
            }
            let item = self.block[self.at];
            let row_k = ((self.time_s)(&item) / step_s).round().max(0.0) as usize;
            if row_k > k {
                return Ok(None);
            }
            self.at += 1;
            if row_k == k {
                return Ok(Some(item));
            }
        }
    }
}
