//! The building blocks of the simulated motions: the hand's pose at one instant, smooth (min-jerk)
//! steps between values, and the fist. Scenarios and assessments are made of them; this module
//! plays no scenario and knows no patient.

use glam::{DQuat, DVec3};

use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint, PerSegment, compose_segments};

/// Where the hand is at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct HandPose {
    /// World (ENU) position of the wrist joint centre.
    pub wrist_m: DVec3,
    pub world_from_forearm: DQuat,
    /// (flexion, adduction, rotation) in radians, by [`Joint::index`].
    pub joint_angles_rad: PerJoint<[f64; 3]>,
}

impl HandPose {
    /// Segment orientations composed from the joint angles (`anatomy::compose_segments`, the one
    /// composition shared with every reconstruction).
    pub fn world_from_segments(&self, model: &HandModel) -> PerSegment<DQuat> {
        compose_segments(model, self.world_from_forearm, &self.joint_angles_rad)
    }
}

/// Min-jerk step from 0 to 1 over `u ∈ [0, 1]` (C2: zero velocity and acceleration at both ends).
pub(super) fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

/// A smoothly switched value: `from` before `t0`, `to` after `t0 + dur`.
pub(super) fn ramp(t: f64, t0: f64, dur: f64, from: f64, to: f64) -> f64 {
    from + (to - from) * min_jerk((t - t0) / dur)
}

/// A fist closed by `closed` (0: flat, 1: fist), the thumb over it and the wrist a little flexed.
pub(super) fn fist_angles(closed: f64, angles: &mut PerJoint<[f64; 3]>) {
    let deg = f64::to_radians;
    let fist_deg = [
        (Joint::ThumbCmc, [25.0, -5.0, 0.0]),
        (Joint::ThumbMcp, [45.0, 0.0, 0.0]),
        (Joint::ThumbIp, [55.0, 0.0, 0.0]),
    ];
    for (j, a) in fist_deg {
        for k in 0..3 {
            angles[j][k] = deg(a[k]) * closed;
        }
    }
    for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
        angles[Joint::Mcp(f)][0] = deg(80.0) * closed;
        angles[Joint::Pip(f)][0] = deg(95.0) * closed;
        angles[Joint::Dip(f)][0] = deg(60.0) * closed;
    }
    angles[Joint::Wrist][0] = deg(10.0) * closed;
}
