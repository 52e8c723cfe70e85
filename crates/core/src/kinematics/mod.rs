//! Hand kinematics: joint angles from segment orientations (ISB, seed paper eqs. 1-5), with unmeasured
//! joints kept as "not measured"; sensor-to-segment calibration (hinge axes, reference pose), the joint
//! heading filter, and the posed 3D hand. Pure: no IO.

pub mod attachment;
pub mod check_steps;
mod euler;
pub mod heading;
mod joint_angles;
mod mounting;
mod pose;
mod series;

pub use euler::zxy_from_quat;
pub use heading::{HeadingConfidence, HeadingFilter, HeadingParams, SensorMag};
pub use joint_angles::{
    JointAngles, JointFrames, joint_angles, joint_angles_in, segment_from_sensors,
};
pub use mounting::{
    HingeFit, MountingEstimate, MountingOptions, ReferenceHeading, ReferencePose, SensorSeries,
    estimate_mounting, find_still_period, fit_hinge_axes,
};
pub use pose::{HandReconstruction, reconstruct};
pub use series::{AngleEstimate, KinematicsOptions, estimate_angles};
