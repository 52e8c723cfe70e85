//! A recording read from outside, before it becomes a session: per sensor its segment, how it is
//! worn, and its samples in SI units on the recording's own time line; the recording's events,
//! participant and the source files it came from.

use glam::{DMat3, DVec3};

use handmocap_core::anatomy::{Segment, Side};

/// One sensor's samples, SI units, in the sensor's own axes.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorTrack {
    /// What the source calls it (a BIDS tracked point, a CSV sensor name).
    pub tracked_point: String,
    pub segment: Segment,
    /// Where its x and z axes point on the segment, in words (`distal`, `dorsal`, …).
    pub sensor_x: String,
    pub sensor_z: String,
    /// `segment_from_sensor`'s rotation from the sensor's axes into this project's strip axes on
    /// that segment (identity: worn as a strip is, x distal, z dorsal).
    pub to_strip_axes: DMat3,
    /// ACC/GYR sample times, s (strictly increasing), with the samples.
    pub t_s: Vec<f64>,
    pub acc_m_s2: Vec<DVec3>,
    pub gyr_rad_s: Vec<DVec3>,
    /// Magnetometer samples (times s, field µT), if the sensor has one.
    pub mag: Option<(Vec<f64>, Vec<DVec3>)>,
}

impl SensorTrack {
    /// Its sampling period, s: the mean interval between consecutive ACC/GYR samples, gaps (an
    /// interval over 2.5 times the median) left out, so jittered sampling gives its true rate.
    pub fn period_s(&self) -> f64 {
        let median = median_interval(&self.t_s);
        let (sum, n) = self
            .t_s
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d <= 2.5 * median)
            .fold((0.0, 0usize), |(s, n), d| (s + d, n + 1));
        if n == 0 { median } else { sum / n as f64 }
    }

    /// Whether its intervals differ by more than 1 % of the period (irregular sampling).
    pub fn irregular(&self) -> bool {
        let p = self.period_s();
        let (lo, hi) = self
            .t_s
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|d| *d <= 2.5 * p)
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), d| {
                (lo.min(d), hi.max(d))
            });
        hi - lo > 0.01 * p
    }
}

/// One sensor's samples as a reader collects them, before its segment is known.
#[derive(Debug, Default)]
pub struct Samples {
    pub t_s: Vec<f64>,
    pub acc: Vec<DVec3>,
    pub gyr: Vec<DVec3>,
    /// Whether the source has magnetometer channels for it (even if no row has all three).
    pub has_mag: bool,
    pub mag_t: Vec<f64>,
    pub mag: Vec<DVec3>,
}

impl Samples {
    /// One row's values of this sensor: ACC/GYR where all six are there, MAG where all three are.
    pub fn push(&mut self, t: f64, v: [[Option<f64>; 3]; 3]) {
        let vec = |a: [Option<f64>; 3]| Some(DVec3::new(a[0]?, a[1]?, a[2]?));
        if let (Some(a), Some(g)) = (vec(v[0]), vec(v[1])) {
            self.t_s.push(t);
            self.acc.push(a);
            self.gyr.push(g);
        }
        if let Some(m) = vec(v[2]) {
            self.mag_t.push(t);
            self.mag.push(m);
        }
    }
}

/// The median of the intervals between consecutive times (infinity for fewer than two).
pub fn median_interval(t: &[f64]) -> f64 {
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return f64::INFINITY;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// A whole recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// `bids` or `csv`.
    pub format: &'static str,
    /// A short name: the BIDS entities, or the CSV file's stem.
    pub name: String,
    pub sensors: Vec<SensorTrack>,
    /// (time s on the recording's time line, label).
    pub events: Vec<(f64, String)>,
    pub side: Side,
    pub hand_length_mm: Option<f64>,
    pub hand_breadth_mm: Option<f64>,
    pub pseudonym: Option<String>,
    pub task: Option<String>,
    /// When it was recorded (RFC 3339), if the source says.
    pub recorded_utc: Option<String>,
    pub files: Vec<std::path::PathBuf>,
}

/// Adds `track` to `sensors`, read from `file`: one sensor per segment.
pub fn push_sensor(
    sensors: &mut Vec<SensorTrack>,
    track: SensorTrack,
    file: &str,
) -> Result<(), super::ImportError> {
    if let Some(other) = sensors.iter().find(|s| s.segment == track.segment) {
        return Err(super::ImportError::Sensor {
            file: file.to_owned(),
            tracked_point: track.tracked_point,
            what: format!(
                "is on {} as `{}` is: one sensor per segment (fix the --map)",
                track.segment.name(),
                other.tracked_point
            ),
        });
    }
    sensors.push(track);
    Ok(())
}
