//! Joint angles to segment orientations: the one composition used by the simulator's motion model and
//! by every reconstruction of a hand from angles (3D view, exports). The decomposition back into angles
//! (seed paper eqs. 3-5) is the independent `kinematics::zxy_from_quat`.

use glam::DQuat;

use super::{Finger, HandModel, Joint, PerJoint, PerSegment, Segment, Side, quat_from_zxy};

/// Joint angles of a whole hand, radians: (flexion, adduction, pronation) of each joint, with their
/// clinical signs (the same on both sides).
pub type JointAnglesRad = PerJoint<[f64; 3]>;

/// The rotation of a joint's distal segment relative to its
/// reference frame, `R_z(α) · R_x(β) · R_y(γ)`. On a left hand ab/adduction and rotation turn the other
/// way about the (right-handed, ulnar-pointing) segment axes, so their signs are flipped here and a
/// mirrored motion has the same clinical angles.
pub fn joint_rotation(side: Side, [flexion, adduction, rotation]: [f64; 3]) -> DQuat {
    match side {
        Side::Right => quat_from_zxy(flexion, adduction, rotation),
        Side::Left => quat_from_zxy(flexion, -adduction, -rotation),
    }
}

/// World orientation of every segment from the forearm's orientation and all joint angles: each distal
/// segment is its parent rotated by [`joint_rotation`]; a digit's first segment starts from that digit's
/// neutral orientation in the hand (`model.digit(f).hand_from_neutral`).
pub fn compose_segments(
    model: &HandModel,
    world_from_forearm: DQuat,
    angles: &JointAnglesRad,
) -> PerSegment<DQuat> {
    let rot = |j: Joint| joint_rotation(model.side, angles[j]);
    let mut out = PerSegment::splat(DQuat::IDENTITY);
    out[Segment::Forearm] = world_from_forearm;
    let world_from_hand = (world_from_forearm * rot(Joint::Wrist)).normalize();
    out[Segment::Hand] = world_from_hand;
    for finger in Finger::ALL {
        let mut world_from_seg = world_from_hand * model.digit(finger).hand_from_neutral;
        for joint in finger.joints() {
            world_from_seg = (world_from_seg * rot(joint)).normalize();
            out[joint.distal()] = world_from_seg;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{StripPosition, mirror_rotation};

    #[test]
    fn the_left_hand_composition_is_the_mirror_image_of_the_right() {
        let right = HandModel::average().unwrap();
        let left = right.clone().for_side(Side::Left);
        let angles = PerJoint::from_fn(|j| {
            let k = j.index();
            [
                0.1 * k as f64,
                0.03 * k as f64 - 0.2,
                0.05 - 0.01 * k as f64,
            ]
        });
        let fr = DQuat::from_rotation_x(0.3) * DQuat::from_rotation_z(1.1);
        let r = compose_segments(&right, fr, &angles);
        let l = compose_segments(&left, mirror_rotation(fr), &angles);
        for s in Segment::all() {
            let want = mirror_rotation(r[s]);
            assert!(1.0 - want.dot(l[s]).abs() < 1e-12, "{s:?}");
        }
        let tip = Segment::Digit(Finger::Index, StripPosition::Distal);
        assert!(r[tip].angle_between(l[tip]) > 0.1);
    }
}
