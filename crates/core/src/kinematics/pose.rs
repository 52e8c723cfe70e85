//! The 3D hand for the renderer and the exports: the average-hand model posed by the estimated joint
//! angles (composed by `anatomy::compose_segments`, the same composition the simulator uses), with
//! every joint that is not measured in its neutral (zero) position and flagged as such.

use glam::{DQuat, DVec3};

use super::JointAngles;
use crate::anatomy::{
    HandModel, HandPositions, Joint, JointAnglesRad, PerJoint, PerSegment, Segment,
    compose_segments, joint_rotation,
};

/// A posed hand: positions of every joint, tip and sensor, and which segments are measured.
#[derive(Clone, Debug, PartialEq)]
pub struct HandReconstruction {
    /// World orientation of every segment.
    pub world_from_segment: PerSegment<DQuat>,
    pub positions: HandPositions,
    /// `true` where the segment's pose relative to its parent comes from measured angles; `false` where
    /// it is the neutral pose (the renderer draws those differently).
    pub measured: PerSegment<bool>,
}

/// Poses the model from the hand (base unit) orientation and the joint angles, with the wrist joint
/// centre at `wrist_m`. Without a wrist angle the forearm is drawn in line with the hand.
pub fn reconstruct(
    model: &HandModel,
    world_from_hand: DQuat,
    angles: &JointAngles,
    wrist_m: DVec3,
) -> HandReconstruction {
    let mut rad: JointAnglesRad = PerJoint::splat([0.0; 3]);
    let mut measured = PerSegment::splat(false);
    measured[Segment::Hand] = true;
    for joint in Joint::all() {
        if let Some(a) = angles.get(joint) {
            rad[joint] = a;
            let seg = if joint == Joint::Wrist {
                Segment::Forearm
            } else {
                joint.distal()
            };
            measured[seg] = true;
        }
    }
    let world_from_forearm =
        (world_from_hand * joint_rotation(model.side, rad[Joint::Wrist]).inverse()).normalize();
    let world_from_segment = compose_segments(model, world_from_forearm, &rad);
    HandReconstruction {
        positions: model.positions(&world_from_segment, wrist_m),
        world_from_segment,
        measured,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{Finger, Side, StripPosition};
    use crate::kinematics::joint_angles;

    #[test]
    fn a_pose_from_its_own_angles_is_the_pose_and_missing_fingers_are_neutral() {
        for side in [Side::Right, Side::Left] {
            let model = HandModel::average().unwrap().for_side(side);
            let mut rad = PerJoint::splat([0.0; 3]);
            for (k, a) in rad.values_mut().enumerate() {
                *a = [0.08 * k as f64, 0.02 * (k as f64 - 8.0), 0.01];
            }
            let fr = DQuat::from_rotation_z(0.4) * DQuat::from_rotation_x(-0.2);
            let truth = compose_segments(&model, fr, &rad);
            let mut segs = truth.map(Some);
            segs[Segment::Digit(Finger::Ring, StripPosition::Middle)] = None;
            let angles = joint_angles(&segs, &model, side);
            let r = reconstruct(&model, truth[Segment::Hand], &angles, DVec3::ZERO);
            let want = model.positions(&truth, DVec3::ZERO);
            let idx_tip = (r.positions.digit_points_m[1][3] - want.digit_points_m[1][3]).length();
            assert!(idx_tip < 1e-9, "{side:?} {idx_tip}");
            assert!((r.positions.elbow_m - want.elbow_m).length() < 1e-9);
            // Ring PIP and DIP are not measured: neutral, flagged, and the tip is elsewhere.
            let ring = |s| r.measured[Segment::Digit(Finger::Ring, s)];
            assert!(ring(StripPosition::Proximal));
            assert!(!ring(StripPosition::Middle) && !ring(StripPosition::Distal));
            assert!(
                (r.positions.digit_points_m[3][3] - want.digit_points_m[3][3]).length() > 0.005
            );
        }
    }
}
