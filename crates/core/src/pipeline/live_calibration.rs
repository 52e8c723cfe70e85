//! The live view's mounting calibration. A bounded window keeps the sensor orientations of the last
//! minutes at the live angle rate; from it the mounting is estimated with the attachment check's
//! flat-hand step as the reference pose, by the same estimator as the exports
//! (`kinematics::estimate_mounting`). Gravity in that pose fixes each sensor's tilt on its segment
//! (flexion offsets, roll); the rotation about the vertical stays as the strip layout has it.
//! - Relative headings are not trusted: the causal filter's heading is still settling in the first
//!   seconds of a stream.
//! - Hinge axes are not fitted from angular rates: the check's slow fist flexes every joint in
//!   proportion, which leaves that fit undetermined (it moved axes by up to 10°, making MCP and thumb
//!   IP ab/adduction worse). The fist's joint axes are taken from the sensors' relative orientation
//!   against the flat hand instead (`kinematics::mounting::motion_axes`), which fixes each sensor's
//!   rotation about the vertical and the hand sensor's heading on the hand
//!   (`tests/kinematics_accuracy.rs`).
//!
//! The window holds 120 s at the live angle rate. `export --online` of a session with a passed
//! check uses the same options (`check_options`) on the stored step times.

use std::collections::VecDeque;
use std::ops::Range;

use glam::DQuat;

use crate::anatomy::{HandModel, PerSegment, Segment, SensorLayout, SensorLayoutError};
use crate::kinematics::{
    MountingEstimate, MountingOptions, ReferenceHeading, ReferencePose, SensorSeries,
    estimate_mounting,
};

/// How much live data the window keeps, s (the guided check takes well under a minute).
pub const WINDOW_S: f64 = 120.0;
/// The least flat-pose data a calibration is made from, s.
pub const MIN_REFERENCE_S: f64 = 0.5;

/// Why no calibration could be made.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error(
        "only {have_s:.1} s of live data lie in the flat pose {from_s:.1}-{to_s:.1} s (at least {MIN_REFERENCE_S} s needed)"
    )]
    NoReference { from_s: f64, to_s: f64, have_s: f64 },
    #[error("the nominal sensor layout cannot be read: {0}")]
    Layout(#[from] SensorLayoutError),
}

/// The sensor orientations of recent live instants (`world_from_sensor` by segment), oldest first.
#[derive(Clone, Debug)]
pub struct SensorWindow {
    rate_hz: f64,
    capacity: usize,
    samples: VecDeque<(f64, PerSegment<Option<DQuat>>)>,
}

impl SensorWindow {
    /// A window of `seconds` of instants at `rate_hz`.
    pub fn new(rate_hz: f64, seconds: f64) -> SensorWindow {
        let capacity = (rate_hz * seconds).clamp(1.0, 1.0e6) as usize;
        SensorWindow {
            rate_hz,
            capacity,
            samples: VecDeque::with_capacity(capacity),
        }
    }

    pub fn push(&mut self, t_s: f64, world_from_sensor: PerSegment<Option<DQuat>>) {
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        self.samples.push_back((t_s, world_from_sensor));
    }

    /// Forgets everything (a new stream: its times start again at 0).
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The window's samples at stream times `from_s..=to_s`.
    fn range(&self, [from_s, to_s]: [f64; 2]) -> Range<usize> {
        let inside = |t: f64| from_s <= t && t <= to_s;
        let start = self.samples.iter().position(|(t, _)| inside(*t));
        let end = self.samples.iter().rposition(|(t, _)| inside(*t));
        match (start, end) {
            (Some(a), Some(b)) => a..b + 1,
            _ => 0..0,
        }
    }

    /// The mounting of every sensor from the flat hand at stream times `flat_s` and, if given, the
    /// joint axes of the slow fist at `fist_s`.
    pub fn calibrate(
        &self,
        flat_s: [f64; 2],
        fist_s: Option<[f64; 2]>,
        model: &HandModel,
    ) -> Result<MountingEstimate, CalibrationError> {
        let [from_s, to_s] = flat_s;
        let reference = self.range(flat_s);
        let have_s = reference.len() as f64 / self.rate_hz;
        if have_s < MIN_REFERENCE_S {
            return Err(CalibrationError::NoReference {
                from_s,
                to_s,
                have_s,
            });
        }
        let series = SensorSeries {
            dt_s: 1.0 / self.rate_hz,
            samples: self.samples.iter().map(|(_, s)| *s).collect(),
            mag: Vec::new(),
            restarts: PerSegment::default(),
        };
        let motion = fist_s.map(|f| self.range(f)).filter(|r| !r.is_empty());
        Ok(estimate_mounting(
            &series,
            &SensorLayout::nominal()?,
            model,
            &check_options(reference, motion),
        ))
    }
}

/// The mounting options of a calibration from the attachment check (live, and `export --online` of a
/// session with a passed check, so both give the same angles): the flat hand as reference pose, the
/// fist's joint axes, no angular-rate fits, no trust in the reference pose's relative headings.
pub fn check_options(reference: Range<usize>, motion: Option<Range<usize>>) -> MountingOptions {
    MountingOptions {
        hinge_axes: false,
        reference: ReferencePose::Samples(reference),
        reference_heading: ReferenceHeading::Untrusted,
        motion,
    }
}

/// The largest correction a calibration made: degrees and the segment.
pub fn largest_correction(m: &MountingEstimate) -> (f64, Segment) {
    Segment::all()
        .map(|s| (m.correction_deg[s], s))
        .fold((0.0, Segment::Hand), |a, b| if b.0 > a.0 { b } else { a })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_is_bounded_and_a_reference_outside_it_is_refused() {
        let mut w = SensorWindow::new(100.0, 2.0);
        for k in 0..500 {
            w.push(
                f64::from(k) / 100.0,
                PerSegment::splat(Some(DQuat::IDENTITY)),
            );
        }
        assert_eq!(w.len(), 200);
        let model = HandModel::average().unwrap();
        // Kept: 3.00-4.99 s. A flat pose at 0-2 s has been dropped.
        let e = w
            .calibrate([0.0, 2.0], None, &model)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("0.0 s of live data") && e.contains("0.0-2.0 s"),
            "{e}"
        );
        let e = w
            .calibrate([4.8, 6.0], None, &model)
            .unwrap_err()
            .to_string();
        assert!(e.contains("0.2 s"), "{e}");
        w.calibrate([3.5, 4.5], None, &model).unwrap();
        w.clear();
        assert!(w.is_empty());
    }
}
