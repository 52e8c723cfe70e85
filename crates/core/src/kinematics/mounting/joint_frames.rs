//! Each joint's own frame in its two segments. A segment's mounting has one flexion axis (the mean
//! of its joints' fitted axes), but a middle phalanx's two joints turn about axes a few degrees
//! apart, and a finger's first joint about neither: measured in the segment's frame, a joint's
//! flexion about its own axis leaks into ab/adduction and rotation by about that difference. So
//! every joint gets its own frame: the fitted axes turn the nominal joint frame's flexion axis
//! onto the joint's in both segments, and the reference pose, where every angle is zero, takes
//! what is left of the two frames' difference there. Pure geometry over what the calibration found.

use glam::{DQuat, DVec3};

use super::HingeFit;
use crate::anatomy::{PerJoint, PerSegment};
use crate::kinematics::joint_angles::JointFrames;

/// Per joint, the rotations (proximal, distal) that turn the `nominal` joint frames' flexion axes
/// onto the used `fits`' axes, in the nominal frames' coordinates; `m`: every segment's
/// `sensor_from_segment`.
pub(super) fn axis_corrections(
    fits: &[HingeFit],
    m: &PerSegment<DQuat>,
    nominal: &JointFrames,
) -> PerJoint<[DQuat; 2]> {
    let mut sums = PerJoint::splat([DVec3::ZERO; 2]);
    for fit in fits.iter().filter(|f| f.used) {
        let j = fit.joint;
        let (p, d) = (j.proximal(), j.distal());
        sums[j][0] +=
            nominal.proximal[j].inverse() * (m[p].inverse() * fit.axis_in_proximal_sensor);
        sums[j][1] += nominal.distal[j].inverse() * (m[d].inverse() * fit.axis_in_distal_sensor);
    }
    PerJoint::from_fn(|j| {
        sums[j].map(|a| match a.try_normalize() {
            Some(axis) => DQuat::from_rotation_arc(DVec3::Z, axis),
            None => DQuat::IDENTITY,
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{Finger, HandModel, Joint};
    use crate::kinematics::zxy_from_quat;

    #[test]
    fn a_hinge_about_its_fitted_axis_reads_flexion_only_in_its_own_frames() {
        let model = HandModel::average().unwrap();
        let joint = Joint::Pip(Finger::Index);
        // The PIP turns about an axis about 4° off its segments' z.
        let axis = DQuat::from_rotation_x(0.05) * DQuat::from_rotation_y(-0.04) * DVec3::Z;
        let fit = HingeFit {
            joint,
            axis_in_proximal_sensor: axis,
            axis_in_distal_sensor: axis,
            rms_residual_rad_s: 0.0,
            observability: 1.0,
            samples: 1000,
            deviation_from_nominal_deg: [3.7, 3.7],
            used: true,
        };
        let m = PerSegment::splat(DQuat::IDENTITY);
        let nominal = JointFrames::nominal(&model);
        let own = JointFrames::corrected(&model, &axis_corrections(&[fit], &m, &nominal));
        let p = DQuat::from_rotation_y(0.3) * DQuat::from_rotation_z(-0.4);
        let d = p * DQuat::from_axis_angle(axis, 1.2);
        let [f, a, r] = zxy_from_quat(own.relative(joint, p, d));
        assert!((f - 1.2).abs() < 1e-9 && a.abs() < 1e-9 && r.abs() < 1e-9);
        // In the segments' frames the same motion reads as ab/adduction too.
        let in_segments = zxy_from_quat(nominal.relative(joint, p, d));
        assert!(in_segments[1].to_degrees().abs() > 1.5, "{in_segments:?}");
        // An unused fit, and every other joint, keeps the nominal frames.
        let unused = HingeFit { used: false, ..fit };
        let kept = JointFrames::corrected(&model, &axis_corrections(&[unused], &m, &nominal));
        for j in Joint::all() {
            let same = |a: DQuat, b: DQuat| a.angle_between(b) < 1e-9;
            assert!(same(kept.proximal[j], nominal.proximal[j]));
            assert!(same(kept.distal[j], nominal.distal[j]));
            if j != joint {
                assert!(same(own.proximal[j], nominal.proximal[j]));
            }
        }
    }
}
