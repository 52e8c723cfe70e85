//! Shared definitions of the hand: fingers, segments, joints, sides and the ISB frame convention; pure data, no IO.
//!
//! Every other module (simulator, estimator, renderer, exports) names body parts through these types, so
//! there is exactly one definition of which segment sits on which side of which joint.
//!
//! Frame convention (ISB, Wu et al. 2005, right hand): every segment frame has `x` pointing volarly
//! (towards the palm), `y` along the segment's long axis pointing proximally, `z = x × y` (radially on a
//! right hand). The left hand uses the same right-handed construction, so its `z` points ulnarly; the
//! kinematics layer flips the sign of ab/adduction and rotation there to keep their clinical meaning.

mod body;
mod compose;
mod hand_model;
mod per;

pub use body::{Finger, Joint, JointDof, Segment, Side, StripPosition};
pub use compose::{JointAnglesRad, compose_segments, joint_rotation};
pub use hand_model::{
    HandModel, HandModelError, HandPositions, SegmentGeometry, mirror_rotation, quat_from_zxy,
    rotation_vector,
};
pub use per::{PerJoint, PerSegment};
mod sensor_layout;

pub use sensor_layout::{SensorLayout, SensorLayoutError};
