//! Hand kinematics: joint angles from segment orientations (ISB, seed paper eqs. 1-5), with unmeasured
//! joints kept as "not measured". Pure: no IO.

mod euler;
mod joint_angles;

pub use euler::zxy_from_quat;
pub use joint_angles::{JointAngles, joint_angles, segment_from_sensors};
