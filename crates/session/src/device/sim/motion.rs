//! The physical hand: turns a scenario into what each segment experiences at its sensor's location —
//! orientation, angular rate, specific force and magnetic field — on the 1 kHz internal sensor clock.
//! The simulated person ([`Body`]) is its own: the subject's bones (`subject`) carry the truth, and
//! each sensor rides a carrier the skin moves on its bone (`skin`); the room's steel adds its field.
//!
//! Derivatives come from the pose itself (central differences over a sliding window of three poses one
//! tick apart), so integrating the simulated gyroscope reproduces the simulated orientation and the
//! accelerometer sees exactly the linear acceleration of the sensor's path.

use glam::{DQuat, DVec3};

use super::field::{MagneticDisturbance, RoomField, earth_field_enu_ut};
use super::scenario::{Scenario, ScenarioKind};
use super::skin::Skin;
use super::subject::Subject;
use super::trajectory::HandPose;
use handmocap_core::anatomy::{HandModel, PerSegment, Segment, rotation_vector};

/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f64 = 9.80665;
/// What one segment experiences at its sensor's position, in segment coordinates.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct SegmentTruth {
    pub world_from_segment: DQuat,
    pub gyr_rad_s: DVec3,
    /// Specific force (acceleration minus gravity), m/s².
    pub acc_m_s2: DVec3,
    pub mag_ut: DVec3,
}

#[derive(Clone, Debug)]
struct Snapshot {
    t_s: f64,
    /// The truth: the subject's joint angles.
    pose: HandPose,
    /// The bones (the truth's segment orientations).
    world_from_segment: PerSegment<DQuat>,
    /// Where each sensor's carrier is (the bone moved by skin, strip and cable).
    world_from_carrier: PerSegment<DQuat>,
    sensor_m: PerSegment<DVec3>,
    /// The bones' sensor positions before the skin's slide.
    bone_sensor_m: PerSegment<DVec3>,
    fingertips_m: [DVec3; 5],
}

/// The simulated person: their hand, their skin, and the room they sit in.
#[derive(Clone, Debug)]
pub struct Body {
    pub subject: Subject,
    pub skin: Skin,
    pub room: RoomField,
}

impl Body {
    /// The estimator's model itself, rigid sensors, a uniform field (the `ideal` level).
    pub fn ideal(model: &HandModel) -> Body {
        Body {
            subject: Subject::of_model(model),
            skin: Skin::draw(
                &super::realism::RealismParams::IDEAL,
                model.side,
                &mut rand::SeedableRng::seed_from_u64(0),
            ),
            room: RoomField::default(),
        }
    }
}

/// The moving hand on a fixed tick, with a window of three poses for derivatives.
#[derive(Clone, Debug)]
pub struct HandMotion {
    model: HandModel,
    body: Body,
    scenario: Scenario,
    disturbance: Option<MagneticDisturbance>,
    tick_s: f64,
    window: [Snapshot; 3],
}

impl HandMotion {
    pub fn new(
        model: HandModel,
        scenario: Scenario,
        disturbance: Option<MagneticDisturbance>,
        tick_s: f64,
    ) -> HandMotion {
        let body = Body::ideal(&model);
        HandMotion::of_body(model, body, scenario, disturbance, tick_s)
    }

    /// The motion of `body` (its subject, skin and room) playing `scenario`.
    pub fn of_body(
        model: HandModel,
        mut body: Body,
        scenario: Scenario,
        disturbance: Option<MagneticDisturbance>,
        tick_s: f64,
    ) -> HandMotion {
        body.skin.settle();
        let snap = |t: f64| carried(&body, &scenario, t);
        let window = [snap(-tick_s), snap(0.0), snap(tick_s)];
        HandMotion {
            model,
            body,
            scenario,
            disturbance,
            tick_s,
            window,
        }
    }

    pub fn model(&self) -> &HandModel {
        &self.model
    }

    pub fn body(&self) -> &Body {
        &self.body
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Time of the current (middle) pose.
    pub fn t_s(&self) -> f64 {
        self.window[1].t_s
    }

    /// The current pose (joint angles are the ground truth).
    pub fn pose(&self) -> &HandPose {
        &self.window[1].pose
    }

    /// The bones' orientations now (the truth).
    pub fn world_from_segments(&self) -> &PerSegment<DQuat> {
        &self.window[1].world_from_segment
    }

    /// Where each sensor's carrier is now: the bone moved by skin, strip and cable.
    pub fn world_from_carriers(&self) -> &PerSegment<DQuat> {
        &self.window[1].world_from_carrier
    }

    /// The subject's fingertips now (thumb first), world, m.
    pub fn fingertips_m(&self) -> [DVec3; 5] {
        self.window[1].fingertips_m
    }

    /// Restarts the motion at scenario time 0 (stream start).
    pub fn restart(&mut self) {
        self.body.skin.settle();
        let snap = |t: f64| carried(&self.body, &self.scenario, t);
        self.window = [snap(-self.tick_s), snap(0.0), snap(self.tick_s)];
    }

    /// The therapist's instruction to the patient, taking effect from the next pose computed (the
    /// ones already computed stay, so the motion stays smooth). `false` if the scenario does not
    /// follow it.
    pub fn instruct(&mut self, instruction: &super::scenario::Instruction) -> bool {
        let next_t = self.window[2].t_s + self.tick_s;
        self.scenario.instruct(instruction, next_t)
    }

    /// Moves one tick forward: the next pose, and the soft tissue driven by the bones' motion at
    /// the newest pose so far.
    pub fn advance(&mut self) {
        let next_t = self.window[2].t_s + self.tick_s;
        let mut next = snapshot(&self.body, &self.scenario, next_t);
        let h = self.tick_s;
        let [_, a, b] = &self.window;
        // Rigid tissue (`ideal`) has nothing to drive.
        let rings = self.body.skin.rings();
        for seg in Segment::all().filter(|_| rings) {
            let (qa, qb, qn) = (
                a.world_from_segment[seg],
                b.world_from_segment[seg],
                next.world_from_segment[seg],
            );
            let w_in = rotation_vector(qa.inverse() * qb) / h;
            let w_out = rotation_vector(qb.inverse() * qn) / h;
            let lin = (next.bone_sensor_m[seg] - 2.0 * b.bone_sensor_m[seg] + a.bone_sensor_m[seg])
                / (h * h);
            self.body
                .skin
                .step(seg, (w_out - w_in) / h, qb.inverse() * lin, h);
        }
        carry(&self.body, &mut next);
        self.window.rotate_left(1);
        self.window[2] = next;
    }

    /// What the segment's sensor position experiences at the current time.
    pub fn segment_truth(&self, segment: Segment) -> SegmentTruth {
        let i = segment;
        let [prev, now, next] = &self.window;
        let h = self.tick_s;
        let q_prev = prev.world_from_carrier[i];
        let q_now = now.world_from_carrier[i];
        let q_next = next.world_from_carrier[i];
        // Body-frame rotation vectors of the two half steps; a rotation leaves its own axis fixed, so
        // both are valid in the current body frame up to second order.
        let w1 = rotation_vector(q_prev.inverse() * q_now);
        let w2 = rotation_vector(q_now.inverse() * q_next);
        let gyr_rad_s = (w1 + w2) / (2.0 * h);
        let acc_world = (next.sensor_m[i] - 2.0 * now.sensor_m[i] + prev.sensor_m[i]) / (h * h);
        let specific_force_world = acc_world + DVec3::new(0.0, 0.0, GRAVITY_M_S2);
        let mut field_world = earth_field_enu_ut() + self.body.room.field_ut(now.sensor_m[i]);
        if let Some(d) = &self.disturbance {
            field_world += d.field_ut(now.t_s, now.pose.wrist_m, now.sensor_m[i]);
        }
        let segment_from_world = q_now.inverse();
        SegmentTruth {
            world_from_segment: q_now,
            gyr_rad_s,
            acc_m_s2: segment_from_world * specific_force_world,
            mag_ut: segment_from_world * field_world,
        }
    }
}

/// The subject's bones at `t_s`, with the skin's present offsets.
fn carried(body: &Body, scenario: &Scenario, t_s: f64) -> Snapshot {
    let mut snap = snapshot(body, scenario, t_s);
    carry(body, &mut snap);
    snap
}

/// The subject's bones at `t_s`; the carriers still on the bones (see [`carry`]).
fn snapshot(body: &Body, scenario: &Scenario, t_s: f64) -> Snapshot {
    let mut pose = scenario.pose(t_s.max(0.0));
    body.subject.shape(
        &mut pose.joint_angles_rad,
        scenario.kind == ScenarioKind::Mixed,
    );
    let bones = body.subject.pose(&pose);
    Snapshot {
        t_s,
        pose,
        world_from_carrier: bones.world_from_segment,
        world_from_segment: bones.world_from_segment,
        sensor_m: bones.sensors_m,
        bone_sensor_m: bones.sensors_m,
        fingertips_m: bones.digit_points_m.map(|d| d[3]),
    }
}

/// Moves each sensor's carrier off its bone by the skin's offsets at the snapshot's angles.
fn carry(body: &Body, snap: &mut Snapshot) {
    for seg in Segment::all() {
        let (rot, shift) = body.skin.offset(seg, &snap.pose.joint_angles_rad);
        let bone = snap.world_from_segment[seg];
        snap.world_from_carrier[seg] = (bone * rot).normalize();
        snap.sensor_m[seg] = snap.bone_sensor_m[seg] + bone * shift;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::sim::field::EARTH_FIELD_UT;
    use handmocap_core::anatomy::Finger;
    use handmocap_core::anatomy::StripPosition;

    #[test]
    fn a_resting_hand_feels_only_gravity_and_the_earth_field() {
        let model = HandModel::average().unwrap();
        let s = Scenario::new(ScenarioKind::Rest, 3, &model);
        let mut m = HandMotion::new(model, s, None, 0.001);
        m.advance();
        for seg in Segment::all() {
            let t = m.segment_truth(seg);
            assert!(t.gyr_rad_s.length() < 1e-9);
            assert!((t.acc_m_s2.length() - GRAVITY_M_S2).abs() < 1e-6);
            assert!((t.mag_ut.length() - EARTH_FIELD_UT).abs() < 1e-9);
            // Palm down: the volar axis (+x) points down, so gravity's reaction reads along −x (the
            // thumb's neutral orientation is rotated against the palm, so it is left out).
            if !matches!(seg, Segment::Digit(Finger::Thumb, _)) {
                assert!(
                    (t.acc_m_s2.x + GRAVITY_M_S2).abs() < 1e-6,
                    "{seg:?} {:?}",
                    t.acc_m_s2
                );
            }
        }
    }

    #[test]
    fn integrating_the_simulated_gyroscope_reproduces_the_orientation() {
        let model = HandModel::average().unwrap();
        let s = Scenario::new(ScenarioKind::Mixed, 11, &model);
        let mut m = HandMotion::new(model, s, None, 0.001);
        let seg = Segment::Digit(Finger::Index, StripPosition::Middle);
        for _ in 0..4000 {
            m.advance();
        }
        let mut q = m.segment_truth(seg).world_from_segment;
        for _ in 0..5000 {
            let w = m.segment_truth(seg).gyr_rad_s;
            let w_next = {
                let mut n = m.clone();
                n.advance();
                n.segment_truth(seg).gyr_rad_s
            };
            // Trapezoidal rotation vector over one tick.
            let dv = 0.5 * (w + w_next) * 0.001;
            q = (q * DQuat::from_scaled_axis(dv)).normalize();
            m.advance();
        }
        let truth = m.segment_truth(seg).world_from_segment;
        let err_deg = truth.angle_between(q).to_degrees();
        assert!(
            err_deg < 0.05,
            "drift after 5 s of mixed motion: {err_deg}°"
        );
    }
}
