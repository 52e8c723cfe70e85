//! Joint angles while data arrives: the latest orientation of every segment's sensor, a fixed mounting
//! (nominal, or one estimated earlier, e.g. by the attachment check), the causal joint heading
//! filter, and eqs. 1-5, evaluated at a fixed rate on the base unit's sample clock. The same code
//! runs on replayed sessions, so a replay gives the live angles exactly.
//!
//! A joint starts again when either of its sensors' filters was re-initialised
//! (`OrientationUpdate.reinitialisations`).

use glam::DQuat;

use super::OrientationUpdate;
use crate::anatomy::{Finger, HandModel, PerSegment, Segment};
use crate::fusion::MagHeading;
use crate::kinematics::heading::{self, HeadingConfidence, HeadingFilter, SensorMag};
use crate::kinematics::{JointAngles, JointFrames, MountingEstimate, joint_angles_in};
use handmocap_protocol::{ImuId, ImuLocation};

/// Orientations older than this (stream time, s) are not combined with the current instant.
const STALE_S: f64 = 0.1;
/// A segment's first instants are left out for this long (s): two MAG periods, so that its
/// filter's heading has taken in its first magnetometer sample (before it, the heading is the
/// filter's arbitrary start and a joint can read 160° off for one frame).
const SETTLE_S: f64 = 0.02;

/// One instant of live angles.
#[derive(Clone, Debug, PartialEq)]
pub struct LiveAngleSample {
    /// Stream time of the base unit's sample that triggered it.
    pub t_s: f64,
    pub hand_index: u32,
    pub angles: JointAngles,
    pub world_from_segment: PerSegment<Option<DQuat>>,
    /// The sensor orientations the segments came from (what a mounting calibration works on).
    pub world_from_sensor: PerSegment<Option<DQuat>>,
    /// How well each joint's heading is known (`None` without the heading constraints).
    pub heading: Option<HeadingConfidence>,
}

/// The segment an IMU instruments, given which finger each port's strip is on.
pub fn segment_for(imu: ImuId, strip_fingers: &[Option<Finger>; 5]) -> Option<Segment> {
    match imu.location() {
        ImuLocation::Base => Some(Segment::Hand),
        ImuLocation::Forearm => Some(Segment::Forearm),
        ImuLocation::Strip { port, position } => strip_fingers
            .get(usize::from(port))
            .copied()
            .flatten()
            .map(|f| Segment::Digit(f, position)),
    }
}

/// How a [`LiveAngles`] runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiveAnglesOptions {
    /// Relative heading of every joint from its kinematic constraint, the magnetometer only where
    /// its field is undisturbed (`kinematics::heading`); otherwise the fused headings as they are.
    pub heading_constraints: bool,
    /// The base unit's ACC/GYR sample rate, Hz: its samples are the output clock.
    pub hand_acc_gyr_rate_hz: f64,
    /// The rate angles come out at, Hz: every `hand_acc_gyr_rate_hz / output_rate_hz` of the base
    /// unit's samples (at least every sample).
    pub output_rate_hz: f64,
}

/// Live joint angles from orientation updates.
#[derive(Clone, Debug)]
pub struct LiveAngles {
    segment_of: [Option<Segment>; ImuId::COUNT],
    latest: PerSegment<Option<(f64, DQuat, MagHeading)>>,
    mounting: MountingEstimate,
    /// The mounting's joint frames for the model.
    frames: JointFrames,
    heading: Option<HeadingFilter>,
    /// Each segment's filter re-initialisation count as last seen, and whether it changed since
    /// the last instant (a new 6D frame for the heading filter).
    reinitialisations: PerSegment<Option<u64>>,
    restarted: PerSegment<bool>,
    /// The stream time of each segment's first update since the start.
    first_t_s: PerSegment<Option<f64>>,
    model: HandModel,
    every: u32,
    last_t_s: Option<f64>,
}

impl LiveAngles {
    pub fn new(
        strip_fingers: &[Option<Finger>; 5],
        model: HandModel,
        mounting: MountingEstimate,
        options: LiveAnglesOptions,
    ) -> LiveAngles {
        let ratio = (options.hand_acc_gyr_rate_hz / options.output_rate_hz).round();
        let every = if ratio.is_finite() && ratio >= 1.0 {
            ratio.min(f64::from(u32::MAX)) as u32
        } else {
            1
        };
        LiveAngles {
            segment_of: std::array::from_fn(|i| {
                ImuId::all()
                    .nth(i)
                    .and_then(|imu| segment_for(imu, strip_fingers))
            }),
            latest: PerSegment::splat(None),
            frames: mounting.joint_frames(&model),
            mounting,
            heading: options.heading_constraints.then(HeadingFilter::default),
            reinitialisations: PerSegment::splat(None),
            restarted: PerSegment::splat(false),
            first_t_s: PerSegment::splat(None),
            model,
            every,
            last_t_s: None,
        }
    }

    /// Forgets all state (a new stream).
    pub fn reset(&mut self) {
        self.latest = PerSegment::splat(None);
        self.last_t_s = None;
        self.reinitialisations = PerSegment::splat(None);
        self.restarted = PerSegment::splat(false);
        self.first_t_s = PerSegment::splat(None);
        if let Some(h) = &mut self.heading {
            *h = HeadingFilter::default();
        }
    }

    pub fn model(&self) -> &HandModel {
        &self.model
    }

    /// Uses `mounting` from the next instant on. The heading filter starts again from the
    /// magnetometer's relative headings, as after a calibration the frames agree.
    pub fn set_mounting(&mut self, mounting: MountingEstimate) {
        self.frames = mounting.joint_frames(&self.model);
        self.mounting = mounting;
        if let Some(h) = &mut self.heading {
            *h = HeadingFilter::default();
        }
    }

    /// Takes one orientation update; when it is a base-unit sample on the output clock, the angles of
    /// that instant go to `on`.
    pub fn push(&mut self, u: &OrientationUpdate, on: &mut dyn FnMut(&LiveAngleSample)) {
        let Some(segment) = self.segment_of[u.imu.index()] else {
            return;
        };
        self.latest[segment] = Some((u.t_s, u.world_from_sensor, u.mag));
        self.first_t_s[segment].get_or_insert(u.t_s);
        let seen = self.reinitialisations[segment].replace(u.reinitialisations);
        if seen.is_some_and(|n| n != u.reinitialisations) {
            self.restarted[segment] = true;
        }
        if segment != Segment::Hand || !u.index.is_multiple_of(self.every) {
            return;
        }
        let settled = |s: Segment| self.first_t_s[s].is_some_and(|f| u.t_s - f >= SETTLE_S);
        let fresh = PerSegment::from_fn(|s| {
            self.latest[s].filter(|(t, _, _)| (u.t_s - t).abs() <= STALE_S && settled(s))
        });
        let sensors = PerSegment::from_fn(|s| fresh[s].map(|(_, q, _)| q));
        let mut segs = self.mounting.segments(&sensors);
        let dt_s = self.last_t_s.map_or(0.0, |t| (u.t_s - t).max(0.0));
        self.last_t_s = Some(u.t_s);
        let mut confidence = None;
        if let Some(h) = &mut self.heading {
            let mag = PerSegment::from_fn(|s| fresh[s].map(|(_, q, m)| SensorMag::of(q, &m)));
            let inputs = heading::inputs(&segs, Some(&mag));
            let restarted = std::mem::replace(&mut self.restarted, PerSegment::splat(false));
            let state = h.update_after_restarts(&inputs, &self.frames, dt_s, restarted);
            segs = heading::compose(&inputs, &state.joints);
            confidence = Some(state.confidence());
        }
        let angles = joint_angles_in(&segs, &self.frames, self.model.side);
        on(&LiveAngleSample {
            t_s: u.t_s,
            hand_index: u.index,
            angles,
            world_from_segment: segs,
            world_from_sensor: sensors,
            heading: confidence,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::SensorLayout;
    use crate::fusion::FieldReading;
    use glam::DVec3;

    /// Live angles of the wrist alone (no strips) at 100 Hz, and the hand's and forearm's IMUs.
    fn wrist(heading_constraints: bool) -> (LiveAngles, ImuId, ImuId) {
        let find = |want: Segment| {
            ImuId::all()
                .find(|i| segment_for(*i, &[None; 5]) == Some(want))
                .unwrap()
        };
        let live = LiveAngles::new(
            &[None; 5],
            HandModel::average().unwrap(),
            MountingEstimate::nominal(&SensorLayout::nominal().unwrap()),
            LiveAnglesOptions {
                heading_constraints,
                hand_acc_gyr_rate_hz: 100.0,
                output_rate_hz: 100.0,
            },
        );
        (live, find(Segment::Hand), find(Segment::Forearm))
    }

    /// A still, flat wrist whose forearm filter is re-initialised at 5 s: the forearm's 6D frame
    /// jumps by 50° and its fused orientation, right throughout, carries the jump in δ. Returns the
    /// worst error of the forearm's segment orientation after the jump, degrees.
    fn forearm_error_after_a_restart(reported: bool) -> f64 {
        let (mut live, hand, forearm) = wrist(true);
        let q = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let field = FieldReading::of(DVec3::new(0.0, 20.0, -45.0));
        let update = |imu, k: u32, heading_deg: f64, reinitialisations| OrientationUpdate {
            imu,
            index: k,
            t_s: f64::from(k) * 0.01,
            world_from_sensor: q,
            mag: MagHeading {
                world_from_sensor_6d: DQuat::from_rotation_z(-heading_deg.to_radians()) * q,
                field,
            },
            saturated: false,
            reinitialisations,
        };
        let mut first = None;
        let mut worst: f64 = 0.0;
        for k in 0..1000 {
            let restarted = k >= 500;
            let heading = if restarted { -20.0 } else { 30.0 };
            let count = u64::from(restarted && reported);
            live.push(&update(forearm, k, heading, count), &mut |_| {});
            live.push(&update(hand, k, 0.0, 0), &mut |s| {
                // Each segment's first instants (`SETTLE_S`) are left out.
                let Some(f) = s.world_from_segment[Segment::Forearm] else {
                    assert!(f64::from(k) * 0.01 < SETTLE_S, "forearm missing at {k}");
                    return;
                };
                let f0 = *first.get_or_insert(f);
                if restarted {
                    worst = worst.max(f.angle_between(f0).to_degrees());
                }
            });
        }
        worst
    }

    #[test]
    fn a_segments_first_instants_are_left_out_until_its_heading_is_magnetic() {
        // A forearm whose filter starts 160° off in heading (before its first magnetometer
        // sample) and is right 10 ms later; a flat, still hand. Without the hold its first wrist
        // angle is 160° off (in ab/adduction, the flat hand's heading).
        let (mut live, hand, forearm) = wrist(false);
        let q = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let update = |imu, k: u32, q: DQuat| OrientationUpdate {
            imu,
            index: k,
            t_s: f64::from(k) * 0.01,
            world_from_sensor: q,
            mag: MagHeading {
                world_from_sensor_6d: q,
                field: None,
            },
            saturated: false,
            reinitialisations: 0,
        };
        let mut wrist = Vec::new();
        for k in 0..10 {
            let turned = DQuat::from_rotation_z(160f64.to_radians()) * q;
            live.push(
                &update(forearm, k, if k == 0 { turned } else { q }),
                &mut |_| {},
            );
            live.push(&update(hand, k, q), &mut |s| {
                let a = s.angles.get(crate::anatomy::Joint::Wrist);
                wrist.push(a.map(|a| a.iter().fold(0.0f64, |m, v| m.max(v.to_degrees().abs()))));
            });
        }
        assert_eq!(&wrist[..2], &[None, None], "the first 20 ms: {wrist:?}");
        assert!(
            wrist[2..].iter().all(|w| w.is_some_and(|d| d.abs() < 1.0)),
            "{wrist:?}"
        );
    }

    #[test]
    fn a_reinitialised_filter_starts_its_joints_again() {
        let reported = forearm_error_after_a_restart(true);
        assert!(reported < 0.01, "{reported}°");
        // Unreported, the wrist's old relative heading would hold the forearm off for seconds.
        let unreported = forearm_error_after_a_restart(false);
        assert!(unreported > 10.0, "{unreported}°");
    }
}
