//! Skin, strip and cable: how each sensor's pose on its bone changes while the hand moves. The
//! sensor sits on skin, and the skin over a finger slides and turns as the neighbouring joints flex:
//! a finger sensor follows a share of its distal joint's flexion and lags a share of its proximal
//! joint's, so a joint measured between two sensors reads `1 − a − b` of its angle (Metcalf et al.,
//! Ann Biomed Eng 48:1551, 2020: skin markers read 0.98 of the PIP's and 0.89 of the DIP's change);
//! it slides along the segment and the strip twists a little. After fast movements and impacts the
//! soft tissue under the sensor rings as a damped oscillator driven by the bone's accelerations. A
//! strip's cable to the next sensor is slack until the next joint flexes far, then tilts the sensor
//! towards it.
//!
//! Offsets are rotations and translations in the bone's (segment's) frame: the carrier of the sensor
//! is `world_from_bone · offset`; the sensor's own fixed mounting (`SensorErrors`) comes after.

use glam::{DQuat, DVec3};
use rand::Rng;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::realism::RealismParams;
use handmocap_core::anatomy::{Finger, Joint, PerJoint, PerSegment, Segment, Side, StripPosition};

/// The skin under one sensor.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
struct SensorSkin {
    /// Share of the distal joint's flexion the sensor follows (rotation about the flexion axis).
    follow_distal: f64,
    /// Share of the proximal joint's flexion it lags.
    lag_proximal: f64,
    /// Slide along the segment per radian of neighbouring flexion, m/rad.
    slide_m_per_rad: f64,
    /// Twist about the segment's long axis per radian of the proximal joint's flexion.
    twist_per_rad: f64,
    /// Tilt towards the distal joint per radian it flexes past the cable's slack.
    cable_per_rad: f64,
}

/// The damped soft tissue under one sensor: rotation and translation from the bone, and their rates.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
struct Wobble {
    rot: DVec3,
    rot_rate: DVec3,
    pos: DVec3,
    pos_rate: DVec3,
}

/// The skin of the whole hand, drawn per subject, with the soft tissue's state.
#[derive(Clone, Debug, PartialEq)]
pub struct Skin {
    side: Side,
    sensors: PerSegment<SensorSkin>,
    cable_slack_rad: f64,
    omega: f64,
    damping: f64,
    rot_gain: f64,
    pos_gain: f64,
    wobble: PerSegment<Wobble>,
}

fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    rng.sample(StandardNormal)
}

/// The joint a finger sensor's distal edge is next to (none for the distal segments).
fn distal_joint(segment: Segment) -> Option<Joint> {
    match segment {
        Segment::Digit(f, p) => f.joints().get(p.index() + 1).copied(),
        _ => None,
    }
}

impl Skin {
    pub fn draw(p: &RealismParams, side: Side, rng: &mut Xoshiro256PlusPlus) -> Skin {
        let mut sensors = PerSegment::splat(SensorSkin::default());
        // Each joint's under-read, drawn ±40 % around the level's mean for its rank.
        let under: PerJoint<f64> = PerJoint::from_fn(|j| {
            let rank = match j {
                Joint::Wrist | Joint::ThumbCmc | Joint::Mcp(_) => 0,
                Joint::ThumbMcp | Joint::Pip(_) => 1,
                Joint::ThumbIp | Joint::Dip(_) => 2,
            };
            let mean = p.skin_under_read[rank];
            (mean * (1.0 + 0.4 * normal(rng))).max(0.0)
        });
        for f in Finger::ALL {
            for pos in StripPosition::ALL {
                let seg = Segment::Digit(f, pos);
                let prox = f.joints()[pos.index()];
                // A finger's first joint has the base unit on the other side, which the skin over
                // the knuckles hardly moves: the whole under-read is on the finger's sensor.
                let lag = if pos == StripPosition::Proximal {
                    under[prox]
                } else {
                    0.5 * under[prox]
                };
                let follow = distal_joint(seg).map_or(0.0, |d| 0.5 * under[d]);
                sensors[seg] = SensorSkin {
                    follow_distal: follow,
                    lag_proximal: lag,
                    slide_m_per_rad: p.skin_slide_m_per_rad * (1.0 + 0.3 * normal(rng)),
                    twist_per_rad: (p.strip_twist_deg_per_rad * normal(rng)).to_radians(),
                    cable_per_rad: distal_joint(seg).map_or(0.0, |_| {
                        (p.cable_deg_per_rad * (1.0 + 0.3 * normal(rng)).max(0.0)).to_radians()
                    }),
                };
            }
        }
        // The base unit lags a share of the wrist's flexion (the skin of the dorsum slides).
        sensors[Segment::Hand].lag_proximal = 0.5 * under[Joint::Wrist];
        sensors[Segment::Hand].slide_m_per_rad = p.skin_slide_m_per_rad;
        Skin {
            side,
            sensors,
            cable_slack_rad: p.cable_slack_deg.to_radians(),
            omega: std::f64::consts::TAU * p.wobble_hz,
            damping: p.wobble_damping,
            rot_gain: p.wobble_rad_per_rad_s2,
            pos_gain: p.wobble_m_per_m_s2,
            wobble: PerSegment::splat(Wobble::default()),
        }
    }

    /// The tissue at rest (stream restart).
    pub fn settle(&mut self) {
        self.wobble = PerSegment::splat(Wobble::default());
    }

    /// The sensor carrier's pose on its bone at these joint angles, with the tissue's present
    /// wobble: (bone_from_carrier, carrier origin offset in the bone frame, m).
    pub fn offset(&self, segment: Segment, angles: &PerJoint<[f64; 3]>) -> (DQuat, DVec3) {
        let s = &self.sensors[segment];
        let flex = |j: Option<Joint>| j.map_or(0.0, |j| angles[j][0]);
        let prox = flex(segment.proximal_joint());
        let dist = flex(distal_joint(segment));
        let cable = (dist - self.cable_slack_rad).max(0.0) * s.cable_per_rad;
        let about_z = s.follow_distal * dist - s.lag_proximal * prox + cable;
        // A twist about y turns the other way on a left hand (mirror image).
        let twist = match self.side {
            Side::Right => s.twist_per_rad * prox,
            Side::Left => -s.twist_per_rad * prox,
        };
        // Dorsal skin stretches over a flexing joint: towards the distal joint, away from the
        // proximal one (distal is −y).
        let slide = DVec3::new(0.0, s.slide_m_per_rad * (prox - dist), 0.0);
        let w = &self.wobble[segment];
        let rot = DQuat::from_rotation_z(about_z)
            * DQuat::from_rotation_y(twist)
            * DQuat::from_scaled_axis(w.rot);
        (rot.normalize(), slide + w.pos)
    }

    /// Whether the tissue rings at all (not at `ideal`).
    pub fn rings(&self) -> bool {
        self.rot_gain != 0.0 || self.pos_gain != 0.0
    }

    /// One step of the soft tissue, driven by the bone's angular acceleration (rad/s²) and its
    /// linear acceleration at the sensor (m/s²), both in the bone's frame.
    pub fn step(&mut self, segment: Segment, ang_acc: DVec3, lin_acc: DVec3, dt: f64) {
        if !self.rings() {
            return;
        }
        let (w0, z) = (self.omega, self.damping);
        let w = &mut self.wobble[segment];
        // x'' = −ω²x − 2ζωx' − g·drive, semi-implicit Euler (stable for ω·dt ≪ 1).
        let acc_rot =
            -w0 * w0 * w.rot - 2.0 * z * w0 * w.rot_rate - self.rot_gain * w0 * w0 * ang_acc;
        w.rot_rate += acc_rot * dt;
        w.rot += w.rot_rate * dt;
        let acc_pos =
            -w0 * w0 * w.pos - 2.0 * z * w0 * w.pos_rate - self.pos_gain * w0 * w0 * lin_acc;
        w.pos_rate += acc_pos * dt;
        w.pos += w.pos_rate * dt;
    }

    /// The tissue's present rotation from the bone, rad (tests).
    pub fn wobble_rad(&self, segment: Segment) -> f64 {
        self.wobble[segment].rot.length()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::sim::realism::Realism;
    use rand::SeedableRng;

    fn fist(closed: f64) -> PerJoint<[f64; 3]> {
        let mut a = PerJoint::splat([0.0; 3]);
        for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
            a[Joint::Mcp(f)][0] = 80f64.to_radians() * closed;
            a[Joint::Pip(f)][0] = 95f64.to_radians() * closed;
            a[Joint::Dip(f)][0] = 60f64.to_radians() * closed;
        }
        a
    }

    /// The index finger's middle sensor turns on its bone in a fist by the documented amount at
    /// `typical`: the PIP's and DIP's halves of their under-read (2 % and 11 %), with the cable's
    /// pull beyond its slack, and slides by about 1 mm per radian.
    #[test]
    fn in_a_fist_a_typical_sensor_turns_and_slides_on_its_bone() {
        let p = Realism::Typical.params();
        let seg = Segment::Digit(Finger::Index, StripPosition::Middle);
        let mut turned = Vec::new();
        for seed in 0..200 {
            let skin = Skin::draw(
                &p,
                Side::Right,
                &mut Xoshiro256PlusPlus::seed_from_u64(seed),
            );
            let (flat_q, _) = skin.offset(seg, &fist(0.0));
            let (fist_q, fist_t) = skin.offset(seg, &fist(1.0));
            assert_eq!(flat_q, DQuat::IDENTITY);
            turned.push(fist_q.angle_between(flat_q).to_degrees());
            assert!(fist_t.length() < 0.004, "{fist_t}");
        }
        turned.sort_by(f64::total_cmp);
        let median = turned[turned.len() / 2];
        // Expected about z: 0.5·0.11·60° − 0.5·0.02·95° + 1°/rad·(60° − 45°) ≈ 3.3 − 0.95 + 0.26.
        assert!((1.5..4.5).contains(&median), "median turn {median}°");
        let ideal = Skin::draw(
            &Realism::Ideal.params(),
            Side::Right,
            &mut Xoshiro256PlusPlus::seed_from_u64(1),
        );
        assert_eq!(
            ideal.offset(seg, &fist(1.0)),
            (DQuat::IDENTITY, DVec3::ZERO)
        );
    }

    #[test]
    fn the_cable_pulls_only_past_its_slack() {
        let mut p = Realism::Typical.params();
        p.skin_under_read = [0.0; 3];
        p.skin_slide_m_per_rad = 0.0;
        p.strip_twist_deg_per_rad = 0.0;
        let skin = Skin::draw(&p, Side::Right, &mut Xoshiro256PlusPlus::seed_from_u64(4));
        let seg = Segment::Digit(Finger::Middle, StripPosition::Proximal);
        let at = |pip_deg: f64| {
            let mut a = PerJoint::splat([0.0; 3]);
            a[Joint::Pip(Finger::Middle)][0] = pip_deg.to_radians();
            skin.offset(seg, &a)
                .0
                .angle_between(DQuat::IDENTITY)
                .to_degrees()
        };
        assert!(at(44.0) < 1e-9);
        let pulled = at(95.0);
        let per_rad = skin.sensors[seg].cable_per_rad.to_degrees();
        let want = per_rad * (95f64 - 45.0).to_radians();
        assert!(
            (pulled - want).abs() < 1e-9 && pulled > 0.2,
            "{pulled} {want}"
        );
    }

    #[test]
    fn the_soft_tissue_rings_after_a_jolt_and_dies_away() {
        let p = Realism::Typical.params();
        let mut skin = Skin::draw(&p, Side::Right, &mut Xoshiro256PlusPlus::seed_from_u64(2));
        let seg = Segment::Hand;
        // 20 ms of 3000 rad/s² (a fast fist's start), then nothing.
        let mut peak: f64 = 0.0;
        let mut crossings = 0;
        let mut last = 0.0;
        for k in 0..1000 {
            let drive = if k < 20 { 3000.0 } else { 0.0 };
            skin.step(seg, DVec3::new(0.0, 0.0, drive), DVec3::ZERO, 1e-3);
            let z = skin.wobble[seg].rot.z;
            if k > 20 && z.signum() != f64::signum(last) {
                crossings += 1;
            }
            last = z;
            peak = peak.max(z.abs());
        }
        assert!(peak.to_degrees() > 0.5, "peak {}°", peak.to_degrees());
        // About 12 Hz: several sign changes in the first second, then still.
        assert!(crossings >= 4, "{crossings}");
        assert!(skin.wobble_rad(seg).to_degrees() < 0.01);
    }
}
