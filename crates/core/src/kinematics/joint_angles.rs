//! Joint angles from segment orientations (seed paper eq. 1: relative quaternion of the proximal and
//! distal segment, then eqs. 3-5), with "not measured" wherever a segment has no orientation.

use glam::DQuat;

use super::euler::zxy_from_quat;
use crate::anatomy::{
    HandModel, Joint, JointDof, PerJoint, PerSegment, Segment, SensorLayout, Side, StripPosition,
};

/// ISB angles of every joint, radians: (flexion, adduction, pronation); `None` = not measured.
#[derive(Clone, Debug, PartialEq)]
pub struct JointAngles {
    pub rad: PerJoint<Option<[f64; 3]>>,
}

impl JointAngles {
    pub fn get(&self, joint: Joint) -> Option<[f64; 3]> {
        self.rad[joint]
    }

    /// One angle in degrees, `None` when the joint is not measured.
    pub fn deg(&self, joint: Joint, dof: JointDof) -> Option<f64> {
        let i = match dof {
            JointDof::Flexion => 0,
            JointDof::Adduction => 1,
            JointDof::Rotation => 2,
        };
        self.get(joint).map(|a| a[i].to_degrees())
    }
}

/// The frames a joint's angles are measured in: per joint, where its frame sits in its proximal
/// and in its distal segment (`segment_from_joint`). Nominally the proximal segment itself, or for
/// a digit's first joint the proximal segment turned into that digit's neutral orientation (the
/// thumb's metacarpal is pronated and abducted against the palm even with all angles zero), and
/// the distal segment itself; a mounting calibration turns them onto the joint's own axes
/// ([`MountingEstimate::joint_frames`](super::MountingEstimate::joint_frames)).
#[derive(Clone, Debug, PartialEq)]
pub struct JointFrames {
    pub proximal: PerJoint<DQuat>,
    pub distal: PerJoint<DQuat>,
}

impl JointFrames {
    /// The model's frames, nothing calibrated.
    pub fn nominal(model: &HandModel) -> JointFrames {
        JointFrames {
            proximal: PerJoint::from_fn(|joint| match joint.distal() {
                Segment::Digit(f, StripPosition::Proximal) => model.digit(f).hand_from_neutral,
                _ => DQuat::IDENTITY,
            }),
            distal: PerJoint::splat(DQuat::IDENTITY),
        }
    }

    /// The model's frames turned by `corrections` (per joint, in the nominal joint frame's
    /// coordinates: proximal, distal).
    pub fn corrected(model: &HandModel, corrections: &PerJoint<[DQuat; 2]>) -> JointFrames {
        let nominal = JointFrames::nominal(model);
        JointFrames {
            proximal: PerJoint::from_fn(|j| (nominal.proximal[j] * corrections[j][0]).normalize()),
            distal: PerJoint::from_fn(|j| (nominal.distal[j] * corrections[j][1]).normalize()),
        }
    }

    /// The joint's rotation (seed paper eq. 1, proximal⁻¹ ⊗ distal) in its frames, given its two
    /// segments' world orientations.
    pub fn relative(
        &self,
        joint: Joint,
        world_from_proximal: DQuat,
        world_from_distal: DQuat,
    ) -> DQuat {
        (world_from_proximal * self.proximal[joint]).inverse()
            * (world_from_distal * self.distal[joint])
    }
}

/// Angles of every joint whose two segments have an orientation, in the model's frames. On a left
/// hand the adduction and pronation signs are flipped so that positive keeps its clinical meaning
/// (segment frames are right-handed on both hands, so their z axis points ulnarly there).
pub fn joint_angles(
    world_from_segment: &PerSegment<Option<DQuat>>,
    model: &HandModel,
    side: Side,
) -> JointAngles {
    joint_angles_in(world_from_segment, &JointFrames::nominal(model), side)
}

/// [`joint_angles`] in given joint frames.
pub fn joint_angles_in(
    world_from_segment: &PerSegment<Option<DQuat>>,
    frames: &JointFrames,
    side: Side,
) -> JointAngles {
    let mut rad = PerJoint::splat(None);
    for joint in Joint::all() {
        let (Some(p), Some(d)) = (
            world_from_segment[joint.proximal()],
            world_from_segment[joint.distal()],
        ) else {
            continue;
        };
        let mut a = zxy_from_quat(frames.relative(joint, p, d));
        if side == Side::Left {
            a[1] = -a[1];
            a[2] = -a[2];
        }
        rad[joint] = Some(a);
    }
    JointAngles { rad }
}

/// Segment orientations from sensor orientations: `world_from_segment = world_from_sensor ·
/// sensor_from_segment`, with the nominal mounting of `layout`.
pub fn segment_from_sensors(
    world_from_sensor: &[(Segment, DQuat)],
    layout: &SensorLayout,
) -> PerSegment<Option<DQuat>> {
    let mut out = PerSegment::splat(None);
    for &(segment, q) in world_from_sensor {
        out[segment] = Some((q * layout.segment_from_sensor(segment).inverse()).normalize());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{Finger, quat_from_zxy};

    #[test]
    fn a_missing_strip_leaves_its_joints_unmeasured_never_zero() {
        let model = HandModel::average().unwrap();
        let mut segs = PerSegment::splat(Some(DQuat::IDENTITY));
        segs[Segment::Digit(Finger::Ring, StripPosition::Proximal)] = None;
        let a = joint_angles(&segs, &model, Side::Right);
        assert_eq!(a.get(Joint::Mcp(Finger::Ring)), None);
        assert_eq!(a.get(Joint::Pip(Finger::Ring)), None);
        assert!(a.get(Joint::Dip(Finger::Ring)).is_some());
        assert_eq!(
            a.deg(Joint::Pip(Finger::Index), JointDof::Flexion),
            Some(0.0)
        );
    }

    #[test]
    fn relative_orientation_gives_the_composed_angles_whatever_the_hand_pose() {
        let model = HandModel::average().unwrap();
        let hand = DQuat::from_rotation_y(0.7) * DQuat::from_rotation_z(-1.2);
        let prox = hand * quat_from_zxy(0.5, 0.1, -0.05);
        let mid = prox * quat_from_zxy(1.2, 0.0, 0.02);
        let mut segs = PerSegment::splat(None);
        segs[Segment::Hand] = Some(hand);
        segs[Segment::Digit(Finger::Index, StripPosition::Proximal)] = Some(prox);
        segs[Segment::Digit(Finger::Index, StripPosition::Middle)] = Some(mid);
        let a = joint_angles(&segs, &model, Side::Right);
        let mcp = a.get(Joint::Mcp(Finger::Index)).unwrap();
        let pip = a.get(Joint::Pip(Finger::Index)).unwrap();
        for (got, want) in mcp
            .iter()
            .chain(&pip)
            .zip([0.5, 0.1, -0.05, 1.2, 0.0, 0.02])
        {
            assert!((got - want).abs() < 1e-12);
        }
        let left = joint_angles(&segs, &model, Side::Left)
            .get(Joint::Mcp(Finger::Index))
            .unwrap();
        assert!(
            (left[0] - 0.5).abs() < 1e-12
                && (left[1] + 0.1).abs() < 1e-12
                && (left[2] - 0.05).abs() < 1e-12
        );
    }
}
