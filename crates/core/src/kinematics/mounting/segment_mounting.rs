//! Each segment's mounting from what was found about it: its fitted joint axes, its "up" in the
//! reference pose and its orientation relative to the hand there, combined by TRIAD (the more
//! trusted vector exactly). The hand's mounting comes first, every other is taken against it. Never
//! fits axes or looks for the reference pose itself.

use std::ops::Range;

use glam::{DQuat, DVec3};

use super::super::heading::sensors_without_magnetometer;
use super::reference_pose::{reference_orientations, settled_headings};
use super::rotations::{mean_rotation, triad};
use super::{HingeFit, ReferenceHeading, SensorSeries};
use crate::anatomy::{
    Finger, HandModel, Joint, JointAnglesRad, PerSegment, Segment, StripPosition, compose_segments,
};

/// What the reference pose says about every segment's mounting, with the fitted axes.
pub(super) struct SegmentMountings<'a> {
    series: &'a SensorSeries,
    reference: Option<&'a Range<usize>>,
    reference_heading: ReferenceHeading,
    /// The segments' orientations with the hand flat and every angle zero.
    flat: PerSegment<DQuat>,
    nominals: PerSegment<DQuat>,
    /// The used fits' axes, per segment, in its sensor's coordinates.
    axes: &'a PerSegment<Vec<DVec3>>,
    /// Per sensor, its settled heading (see `settled_headings`), if carried back to the pose.
    settled: PerSegment<Option<f64>>,
    /// The sensors' orientations in the reference pose, for their relative headings.
    reference_samples: Vec<PerSegment<Option<DQuat>>>,
    /// "Up" in the hand sensor's coordinates in the reference pose.
    hand_up: Option<DVec3>,
    /// The sensors whose heading is their own: no magnetometer (all of them with
    /// [`ReferenceHeading::NoMagnetometer`]).
    magless: PerSegment<bool>,
}

impl<'a> SegmentMountings<'a> {
    pub(super) fn new(
        series: &'a SensorSeries,
        model: &HandModel,
        reference: Option<&'a Range<usize>>,
        reference_heading: ReferenceHeading,
        nominals: PerSegment<DQuat>,
        axes: &'a PerSegment<Vec<DVec3>>,
    ) -> Self {
        let flat = compose_segments(model, DQuat::IDENTITY, &JointAnglesRad::default());
        // Offline as fused; otherwise each sensor's heading as its filter has it once settled,
        // carried back to the reference pose by its gyroscopes.
        let settled = match (reference, reference_heading) {
            (Some(r), ReferenceHeading::Settled) => settled_headings(series, r),
            _ => PerSegment::splat(None),
        };
        let reference_samples = match reference {
            None => Vec::new(),
            Some(r) => reference_orientations(series, r, &settled),
        };
        let all = reference_heading == ReferenceHeading::NoMagnetometer;
        let without = sensors_without_magnetometer(&series.samples, &series.mag);
        let mut mountings = SegmentMountings {
            series,
            reference,
            reference_heading,
            flat,
            nominals,
            axes,
            settled,
            reference_samples,
            hand_up: None,
            magless: PerSegment::from_fn(|s| all || without[s]),
        };
        mountings.hand_up = mountings.up_in_sensor(Segment::Hand);
        mountings
    }

    /// The normalised sum of `f` over the reference pose's samples `r`.
    fn mean_over(
        &self,
        r: &Range<usize>,
        f: &dyn Fn(&PerSegment<Option<DQuat>>) -> Option<DVec3>,
    ) -> Option<DVec3> {
        self.series.samples[r.clone()]
            .iter()
            .filter_map(f)
            .sum::<DVec3>()
            .try_normalize()
    }

    /// "Up" in one sensor's coordinates in the reference pose.
    fn up_in_sensor(&self, segment: Segment) -> Option<DVec3> {
        self.reference
            .and_then(|r| self.mean_over(r, &|s| s[segment].map(|q| q.inverse() * DVec3::Z)))
    }

    /// The hand's mounting from its "up" and its flexion axis (its z) in the hand sensor: from the
    /// finger MCPs' motion axes if there are any, else from the strip layout.
    pub(super) fn hand_from_axes(&self) -> DQuat {
        let nominal = self.nominals[Segment::Hand];
        let z = self.axes[Segment::Hand]
            .iter()
            .copied()
            .sum::<DVec3>()
            .try_normalize()
            .unwrap_or(nominal * DVec3::Z);
        self.hand_up
            .and_then(|up| triad(DVec3::NEG_X, DVec3::Z, up, z))
            .unwrap_or(nominal)
    }

    /// With trusted (fused) relative headings the hand's own rotation about the vertical, which
    /// gravity cannot see, follows from the fingers: flat on the table, every finger's flexion axis
    /// is the hand's z. `hand_mounting` unchanged otherwise.
    pub(super) fn hand_from_fingers(&self, hand_mounting: DQuat) -> DQuat {
        let Some(r) = self.reference else {
            return hand_mounting;
        };
        if self.reference_heading != ReferenceHeading::Fused {
            return hand_mounting;
        }
        let fingers = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little];
        let calibrated: Vec<(Segment, DQuat)> = fingers
            .iter()
            .map(|f| Segment::Digit(*f, StripPosition::Proximal))
            .filter(|s| !self.axes[*s].is_empty() && !self.heading_own(*s))
            .filter_map(|s| Some((s, self.of(s, hand_mounting)?)))
            .collect();
        let z_in_hand_sensor = self.mean_over(r, &|s| {
            let w_hand = s[Segment::Hand]?;
            let sum: DVec3 = calibrated
                .iter()
                .filter_map(|(i, m)| Some(s[*i]? * *m * DVec3::Z))
                .sum();
            (!calibrated.is_empty()).then(|| w_hand.inverse() * sum)
        });
        if let (Some(z), Some(up)) = (z_in_hand_sensor, self.hand_up)
            && let Some(q) = triad(DVec3::NEG_X, DVec3::Z, up, z)
        {
            return q;
        }
        hand_mounting
    }

    /// Whether the sensor's heading, or the hand's, is its own (no magnetometer), so that their
    /// relative orientation in the pose says nothing about the rotation about the vertical.
    fn heading_own(&self, segment: Segment) -> bool {
        self.magless[segment] || self.magless[Segment::Hand]
    }

    /// Whether the sensor's relative heading in the reference pose can be trusted.
    fn heading_trusted(&self, segment: Segment) -> bool {
        if self.heading_own(segment) {
            return false;
        }
        match self.reference_heading {
            ReferenceHeading::Fused => true,
            // `settled_headings` gives none at all without the hand's.
            ReferenceHeading::Settled => self.settled[segment].is_some(),
            ReferenceHeading::Untrusted | ReferenceHeading::NoMagnetometer => false,
        }
    }

    /// The segment's flexion axis in its sensor: the mean of its used fits' axes, if they agree.
    fn hinge_axis(&self, segment: Segment) -> Option<DVec3> {
        let axes = &self.axes[segment];
        (!axes.is_empty())
            .then(|| {
                axes.iter()
                    .copied()
                    .sum::<DVec3>()
                    .normalize_or(DVec3::ZERO)
            })
            .filter(|a| a.length() > 0.5)
    }

    /// The segment's pose relative to the hand in the reference pose is known (`flat`), which gives
    /// a full sensor_from_segment from the two sensors' relative orientation. It relies on their
    /// relative heading, so it is used only for what gravity cannot see.
    fn relative_to_hand(&self, segment: Segment, hand_mounting: DQuat) -> Option<DQuat> {
        let hand = Segment::Hand;
        match (segment, self.reference) {
            (Segment::Hand, _) | (_, None) => None,
            (_, Some(_)) => {
                let hand_from_seg = self.flat[hand].inverse() * self.flat[segment];
                mean_rotation(self.reference_samples.iter().filter_map(|s| {
                    let w_seg = s[hand]? * hand_mounting * hand_from_seg;
                    Some(s[segment]?.inverse() * w_seg)
                }))
            }
        }
    }

    /// One segment's `sensor_from_segment`, given the hand's; `None`: nothing found, the layout
    /// stays.
    pub(super) fn of(&self, segment: Segment, hand_mounting: DQuat) -> Option<DQuat> {
        let nominal = self.nominals[segment];
        let hinge = self.hinge_axis(segment);
        // Palm down: the hand's volar axis points at the table, so "up" is −x of the hand.
        let up_segment = self.flat[segment].inverse() * DVec3::NEG_X;
        let up_sensor = self.up_in_sensor(segment);
        // Without a magnetometer the relative orientation's heading is a sensor's own.
        let own = self.heading_own(segment);
        let relative = if own {
            None
        } else {
            self.relative_to_hand(segment, hand_mounting)
        };
        // Gravity fixes the rotation about an axis only if that axis is far from vertical.
        let gravity_sees = |axis: DVec3| axis.cross(up_segment).length() > 0.5;
        match (segment, hinge, up_sensor) {
            (Segment::Hand, ..) => Some(hand_mounting).filter(|_| up_sensor.is_some()),
            (_, Some(j), Some(up)) if gravity_sees(DVec3::Z) => triad(DVec3::Z, up_segment, j, up),
            (_, Some(j), Some(_)) => {
                let rel = match relative {
                    Some(rel) => rel,
                    None if own => nominal,
                    None => return None,
                };
                triad(DVec3::Z, DVec3::X, j, rel * DVec3::X)
            }
            (_, Some(j), None) => Some(DQuat::from_rotation_arc(nominal * DVec3::Z, j) * nominal),
            (_, None, Some(up)) if gravity_sees(DVec3::Z) => {
                // Gravity fixes two degrees of freedom; the rotation about the vertical comes from the
                // relative heading if it can be trusted, else from the strip layout (an online
                // filter's heading this early in a recording is not better than the layout).
                let about = match relative {
                    Some(rel) if self.heading_trusted(segment) => rel,
                    _ => nominal,
                };
                triad(up_segment, DVec3::Z, up, about * DVec3::Z)
            }
            (_, None, Some(up)) => {
                // The flexion axis is near vertical (the thumb, whose nail faces sideways): gravity
                // cannot see flexion offsets, the relative orientation can.
                let rel = relative.unwrap_or(nominal);
                triad(up_segment, DVec3::X, up, rel * DVec3::X)
            }
            (_, None, None) => None,
        }
    }

    /// The hand's rotation about the vertical came from the finger MCPs' axes in the hand sensor,
    /// which carry the constant heading error between hand and finger sensors (so that the MCPs'
    /// angles, which see the same error, come out right). The wrist sees the hand against the
    /// forearm, whose heading error differs: the wrist's own axis in the hand sensor (the hand
    /// moving, the forearm still) says where the hand's z really is, and the forearm's mounting
    /// takes the difference, so that the wrist's angles do not get the fingers' heading error.
    pub(super) fn correct_forearm_by_wrist(
        &self,
        fits: &[HingeFit],
        sensor_from_segment: &mut PerSegment<DQuat>,
    ) {
        let hand = Segment::Hand;
        let wrist_fit = fits
            .iter()
            .find(|f| f.joint == Joint::Wrist && f.used)
            .map(|f| f.axis_in_distal_sensor);
        if let (Some(j2), Some(up)) = (wrist_fit, self.hand_up)
            && !self.axes[hand].is_empty()
            && let Some(by_wrist) = triad(DVec3::NEG_X, DVec3::Z, up, j2)
        {
            let c = by_wrist.inverse() * sensor_from_segment[hand];
            let r = self.flat[Segment::Forearm].inverse() * self.flat[hand];
            let forearm = &mut sensor_from_segment[Segment::Forearm];
            *forearm = (*forearm * r * c * r.inverse()).normalize();
        }
    }
}
