//! Heading correction across approximate hinge joints (after Laidig, Schauer, Seel 2017: exploiting
//! kinematic constraints to compensate magnetic disturbances when calculating joint angles of
//! approximate hinge joints).
//!
//! Each segment's orientation is only as good as its magnetometer in heading; near iron the headings of
//! neighbouring segments drift apart even though their inclinations stay right. For a hinge (PIP, DIP,
//! thumb IP) both segments' flexion axes `z` are the same line in the world, so the angle between their
//! horizontal projections is the relative heading error. It is filtered with a weight that falls to
//! zero as the axis turns vertical (where heading cannot be seen) and applied as a rotation about the
//! world vertical of the distal segment, proximal joints first. Causal, so it runs live as well as on
//! recordings.

use glam::DQuat;

use crate::anatomy::{Finger, Joint, PerJoint, PerSegment};

/// Time constant of the heading-offset filter, s: long enough that the few degrees of real
/// ab/adduction a PIP or DIP has are not taken for heading error, short enough to follow a disturbance
/// that builds up over a few seconds.
pub const DEFAULT_TIME_CONSTANT_S: f64 = 3.0;
/// Below this product of the two axes' horizontal lengths a sample says nothing about heading.
const MIN_WEIGHT: f64 = 0.5;

/// The running heading offsets of every hinge joint.
#[derive(Clone, Debug, PartialEq)]
pub struct HingeHeadingCorrector {
    time_constant_s: f64,
    /// Heading (rad, about world up) to add to each hinge joint's distal segment; `None` until first seen.
    offset_rad: PerJoint<Option<f64>>,
}

impl Default for HingeHeadingCorrector {
    fn default() -> Self {
        HingeHeadingCorrector::new(DEFAULT_TIME_CONSTANT_S)
    }
}

impl HingeHeadingCorrector {
    pub fn new(time_constant_s: f64) -> HingeHeadingCorrector {
        HingeHeadingCorrector {
            time_constant_s: time_constant_s.max(1e-3),
            offset_rad: PerJoint::splat(None),
        }
    }

    /// The current heading correction of a hinge joint's distal segment, degrees.
    pub fn offset_deg(&self, joint: Joint) -> Option<f64> {
        self.offset_rad[joint].map(f64::to_degrees)
    }

    /// Corrects one instant's segment orientations in place (`dt_s` since the previous call).
    pub fn correct(&mut self, world_from_segment: &mut PerSegment<Option<DQuat>>, dt_s: f64) {
        let gain_per_s = 1.0 / self.time_constant_s;
        for joint in Finger::ALL.into_iter().flat_map(Finger::joints) {
            if !corrects(joint) {
                continue;
            }
            let (pi, di) = (joint.proximal(), joint.distal());
            let (Some(p), Some(d)) = (world_from_segment[pi], world_from_segment[di]) else {
                continue;
            };
            let (ap, ad) = (p * glam::DVec3::Z, d * glam::DVec3::Z);
            let (hp, hd) = (ap.truncate(), ad.truncate());
            let weight = (hp.length() * hd.length()).powi(2);
            let slot = &mut self.offset_rad[joint];
            if weight > MIN_WEIGHT {
                // Heading that turns the distal axis onto the proximal one, seen from above.
                let seen = hd.perp_dot(hp).atan2(hd.dot(hp));
                // The mounting calibration aligned both frames in the reference pose, so the offset
                // starts at zero and only moves as the constraint shows a drift.
                let o = slot.unwrap_or(0.0);
                let k = (weight * gain_per_s * dt_s).clamp(0.0, 1.0);
                *slot = Some(o + k * wrap(seen - o));
            }
            if let Some(o) = *slot {
                let turn = DQuat::from_rotation_z(o);
                world_from_segment[di] = Some((turn * d).normalize());
            }
        }
    }
}

/// The joints whose distal segment's heading is corrected: finger PIP and DIP. Their flexion axis is
/// near horizontal whenever the palm faces down or up, where the constraint sees heading best. The
/// thumb IP is left out: its axis is near vertical in most postures (the thumb nail faces sideways),
/// where a heading offset learned at other times turns into a flexion error; on the simulator's `mixed`
/// scenario correcting it raised its flexion RMSE from 0.9° to 3.0°.
pub fn corrects(joint: Joint) -> bool {
    matches!(joint, Joint::Pip(_) | Joint::Dip(_))
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{Segment, StripPosition};

    #[test]
    fn a_heading_error_across_a_hinge_is_removed_and_flexion_is_kept() {
        let prox = Segment::Digit(Finger::Index, StripPosition::Proximal);
        let mid = Segment::Digit(Finger::Index, StripPosition::Middle);
        // Palm down: segment x down, z horizontal. The middle phalanx flexes and has a 12° heading error.
        let base = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let err = DQuat::from_rotation_z(12f64.to_radians());
        let mut c = HingeHeadingCorrector::new(1.0);
        let mut last = None;
        for k in 0..1000 {
            let flex = 0.8 * (k as f64 * 0.01).sin();
            let truth = base * DQuat::from_rotation_z(flex);
            let mut segs = PerSegment::splat(None);
            segs[prox] = Some(base);
            segs[mid] = Some(err * truth);
            c.correct(&mut segs, 0.01);
            last = Some((segs[mid].unwrap(), truth));
        }
        let (got, truth) = last.unwrap();
        assert!(got.angle_between(truth).to_degrees() < 0.1);
        assert!((c.offset_deg(Joint::Pip(Finger::Index)).unwrap() + 12.0).abs() < 0.1);
        assert!(!corrects(Joint::ThumbIp) && corrects(Joint::Dip(Finger::Little)));
    }
}
