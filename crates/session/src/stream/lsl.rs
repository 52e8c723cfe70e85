//! Lab Streaming Layer outlets (docs/STREAM.md): the live joint angles, optionally the segment
//! quaternions, and a marker stream, for LabRecorder and any LSL inlet. The protocol is
//! `labstream`'s, a pure-Rust implementation that interoperates with liblsl (CI checks it against
//! pylsl, which bundles liblsl).
//!
//! Timestamps are on LSL's clock and come from the samples' stream time (the IMU's sample clock),
//! not from when the PC happened to process them: the offset from stream time to LSL time is the
//! lower envelope of (arrival − stream time), which only the fastest arrivals touch, so the PC's
//! scheduling jitter does not enter. The envelope may rise by [`DRIFT_ALLOWANCE`] per second, so
//! it follows a base-unit clock slower than the PC's as it follows a faster one by its minimum.

use std::time::{Duration, Instant};

use labstream::{Channel, Format, Outlet, StreamInfo};

use handmocap_core::anatomy::{Joint, JointDof, Segment};
use handmocap_core::pipeline::LiveAngleSample;

/// Stream type of the angle and quaternion streams (the XDF convention's motion-capture type).
pub const MOCAP_TYPE: &str = "MoCap";
/// Stream type of the marker stream.
pub const MARKERS_TYPE: &str = "Markers";
/// Name of the joint-angle stream.
pub const ANGLES_NAME: &str = "handmocap angles";
/// Name of the quaternion stream.
pub const QUATERNIONS_NAME: &str = "handmocap quaternions";
/// Name of the marker stream.
pub const MARKERS_NAME: &str = "handmocap markers";
/// How fast the stream-to-LSL offset may rise without an arrival proving it, s per s (100 ppm: a
/// crystal's tolerance is tens of ppm).
pub const DRIFT_ALLOWANCE: f64 = 1e-4;

/// What to publish besides the angles and markers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LslOptions {
    /// Also publish `world_from_segment` of every segment.
    pub quaternions: bool,
}

/// Why the outlets could not be opened.
#[derive(Debug, thiserror::Error)]
#[error("cannot publish the Lab Streaming Layer streams: {0}")]
pub struct LslError(String);

/// The channel labels of the angle stream, in the order of the UDP stream: per joint (`Joint::all`)
/// flexion, adduction, rotation, e.g. `index_pip_flexion`.
pub fn angle_labels() -> Vec<String> {
    Joint::all()
        .flat_map(|j| JointDof::ALL.map(|d| format!("{}_{}", j.name(), d.name())))
        .collect()
}

/// The channel labels of the quaternion stream: per segment (`Segment::all`) w, x, y, z.
pub fn quaternion_labels() -> Vec<String> {
    Segment::all()
        .flat_map(|s| ["w", "x", "y", "z"].map(|c| format!("{}_q{c}", s.name())))
        .collect()
}

/// Maps stream time to LSL time (module docs).
#[derive(Clone, Copy, Debug, Default)]
struct StreamClock {
    /// LSL time minus stream time, and the stream time it was last updated at.
    offset: Option<(f64, f64)>,
    /// The last timestamp given to a sample (samples' timestamps never decrease).
    last_stamp: Option<f64>,
}

impl StreamClock {
    /// The LSL time of a sample at stream time `t_s` that arrived at LSL time `arrival`.
    fn stamp(&mut self, t_s: f64, arrival: f64, period_s: f64) -> f64 {
        let seen = arrival - t_s;
        let offset = match self.offset {
            Some((off, at)) => seen.min(off + (t_s - at).max(0.0) * DRIFT_ALLOWANCE),
            None => seen,
        };
        self.offset = Some((offset, t_s));
        // A first arrival that was late is corrected by later ones; the step back it would cause is
        // taken up over the next samples instead.
        let stamp = match self.last_stamp {
            Some(last) => (t_s + offset).max(last + 0.5 * period_s),
            None => t_s + offset,
        };
        self.last_stamp = Some(stamp);
        stamp
    }

    fn lsl_time(&self, t_s: f64) -> Option<f64> {
        self.offset.map(|(off, _)| t_s + off)
    }

    /// A new stream: its stream time starts again at 0.
    fn restart(&mut self) {
        self.offset = None;
    }
}

/// Counts of what was published.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LslCounts {
    pub samples: u64,
    pub markers: u64,
}

/// The outlets of one base unit, and the clock they stamp with.
pub struct LslPublisher {
    angles: Outlet,
    quaternions: Option<Outlet>,
    markers: Outlet,
    source_id: String,
    clock: StreamClock,
    /// Markers at a stream time before the new stream's first sample gave the clock its offset.
    pending: Vec<(String, f64)>,
    period_s: f64,
    counts: LslCounts,
    buf: Vec<f32>,
}

impl std::fmt::Debug for LslPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LslPublisher")
            .field("source_id", &self.source_id)
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl LslPublisher {
    /// Opens the outlets of the base unit `serial` (every stream's source id, so LabRecorder picks a
    /// restarted app up again), for angles at `rate_hz`.
    pub fn new(serial: &str, rate_hz: f64, options: LslOptions) -> Result<LslPublisher, LslError> {
        let fail = |e: labstream::Error| LslError(e.to_string());
        let source_id = if serial.trim().is_empty() {
            "handmocap-unknown-unit".to_owned()
        } else {
            serial.trim().to_owned()
        };
        let angles = StreamInfo::builder(ANGLES_NAME, MOCAP_TYPE, Format::Float32)
            .rate(rate_hz)
            .source_id(&source_id)
            .channels(
                angle_labels()
                    .iter()
                    .map(|l| Channel::new(l).unit("degrees").kind("JointAngle")),
            )
            .build()
            .map_err(fail)?;
        let angles = Outlet::new(angles).map_err(fail)?;
        let quaternions = if options.quaternions {
            let kinds = [
                "OrientationA",
                "OrientationB",
                "OrientationC",
                "OrientationD",
            ];
            let info = StreamInfo::builder(QUATERNIONS_NAME, MOCAP_TYPE, Format::Float32)
                .rate(rate_hz)
                .source_id(&source_id)
                .channels(
                    quaternion_labels()
                        .iter()
                        .zip(kinds.iter().cycle())
                        .map(|(l, k)| Channel::new(l).unit("normalized").kind(k)),
                )
                .build()
                .map_err(fail)?;
            Some(Outlet::new(info).map_err(fail)?)
        } else {
            None
        };
        let markers = StreamInfo::builder(MARKERS_NAME, MARKERS_TYPE, Format::String)
            .irregular()
            .source_id(&source_id)
            .channels([Channel::new("event").kind("Marker")])
            .build()
            .map_err(fail)?;
        let markers = Outlet::new(markers).map_err(fail)?;
        Ok(LslPublisher {
            angles,
            quaternions,
            markers,
            source_id,
            clock: StreamClock::default(),
            pending: Vec::new(),
            period_s: 1.0 / rate_hz,
            counts: LslCounts::default(),
            buf: Vec::with_capacity(68),
        })
    }

    pub fn source_id(&self) -> &str {
        &self.source_id
    }

    pub fn counts(&self) -> LslCounts {
        self.counts
    }

    /// Inlets reading the angle stream now.
    pub fn consumers(&self) -> usize {
        self.angles.consumer_count()
    }

    /// Waits until every stream has an inlet, or `timeout` passed; whether they all have one.
    pub fn wait_for_consumers(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        let outlets = [
            Some(&self.angles),
            self.quaternions.as_ref(),
            Some(&self.markers),
        ];
        outlets.into_iter().flatten().all(|o| {
            o.has_consumers() || o.wait_for_consumers(end.saturating_duration_since(Instant::now()))
        })
    }

    /// A new stream starts (stream time 0 again).
    pub fn restart(&mut self) {
        self.clock.restart();
    }

    /// Publishes one live sample that arrived from the device at `arrived`.
    pub fn send(&mut self, sample: &LiveAngleSample, arrived: Instant) {
        let arrival = labstream::clock() - arrived.elapsed().as_secs_f64();
        let stamp = self.clock.stamp(sample.t_s, arrival, self.period_s);
        self.buf.clear();
        self.buf.extend(Joint::all().flat_map(|j| {
            let a = sample.angles.get(j);
            (0..3).map(move |d| a.map_or(f32::NAN, |a| a[d].to_degrees() as f32))
        }));
        // The slice always has the stream's channel count, the one way a push can fail.
        if self.angles.push_at(&self.buf, stamp).is_ok() {
            self.counts.samples += 1;
        }
        if let Some(q) = &self.quaternions {
            self.buf.clear();
            for s in sample.world_from_segment.values() {
                let v = s.map_or([f32::NAN; 4], |q| [q.w, q.x, q.y, q.z].map(|v| v as f32));
                self.buf.extend(v);
            }
            let _ = q.push_at(&self.buf, stamp);
        }
        for (text, t) in std::mem::take(&mut self.pending) {
            self.marker(&text, t);
        }
    }

    /// Publishes a marker at stream time `t_s` (held until the stream's first sample if it has none
    /// yet, so a recording's start marker carries the time of its first sample).
    pub fn marker(&mut self, text: &str, t_s: f64) {
        match self.clock.lsl_time(t_s) {
            Some(stamp) => {
                if self.markers.push_text_at(text, stamp).is_ok() {
                    self.counts.markers += 1;
                }
            }
            None => self.pending.push((text.to_owned(), t_s)),
        }
    }

    /// Publishes held markers at the current LSL time (the stream ends before a sample came).
    pub fn flush_markers(&mut self) {
        for (text, _) in std::mem::take(&mut self.pending) {
            if self.markers.push_text_at(&text, labstream::clock()).is_ok() {
                self.counts.markers += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_follows_the_fastest_arrivals_and_never_steps_back() {
        let mut c = StreamClock::default();
        // A late first arrival (40 ms), then arrivals 2 ms late with up to 6 ms of jitter.
        let base = 1000.0;
        let mut stamps = Vec::new();
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            let late = if k == 0 {
                0.040
            } else {
                0.002 + 0.006 * ((k * 7919) % 13) as f64 / 13.0
            };
            stamps.push(c.stamp(t, base + t + late, 0.01));
        }
        assert!(stamps.windows(2).all(|w| w[1] > w[0]));
        // After the first second, every stamp is the true time plus the smallest latency seen, give
        // or take what the drift allowance lets the offset rise between two fastest arrivals (13
        // samples apart here: 100 ppm of 0.13 s = 13 µs).
        for (k, s) in stamps.iter().enumerate().skip(100) {
            let t = k as f64 * 0.01;
            assert!(
                (s - (base + t + 0.002)).abs() < 1.5e-5,
                "{k}: {}",
                s - base - t
            );
        }
    }

    #[test]
    fn the_clock_follows_a_slower_unit_within_the_allowance() {
        let mut c = StreamClock::default();
        // The unit's clock runs 50 ppm slow: arrivals fall behind stream time by 50 µs per second.
        let mut worst: f64 = 0.0;
        for k in 0..60_000 {
            let t = k as f64 * 0.01;
            let arrival = 5.0 + t * (1.0 + 50e-6) + 0.001;
            let s = c.stamp(t, arrival, 0.01);
            worst = worst.max((s - arrival).abs());
        }
        assert!(worst < 0.0015, "off by {worst} s");
    }

    #[test]
    fn labels_name_every_joint_and_segment() {
        let a = angle_labels();
        assert_eq!(a.len(), 48);
        assert_eq!(a[0], "wrist_flexion");
        assert!(a.contains(&"index_pip_flexion".to_owned()));
        let q = quaternion_labels();
        assert_eq!(q.len(), 68);
        assert_eq!(
            &q[..4],
            ["forearm_qw", "forearm_qx", "forearm_qy", "forearm_qz"]
        );
    }
}
