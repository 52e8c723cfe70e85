//! The average-hand segment model (`assets/average_hand.json`) scaled to a patient, and forward kinematics
//! from segment orientations to 3D joint, fingertip and sensor positions. Never estimates anything.
//!
//! `HandModel::for_side` mirrors the scaled model for a left hand.

use glam::{DQuat, DVec3};
use serde::Deserialize;

use super::{Finger, Segment, Side, StripPosition};
use crate::anatomy::PerSegment;

const AVERAGE_HAND_JSON: &str = include_str!("../../../../assets/average_hand.json");

/// Why a hand model could not be built.
#[derive(Debug, thiserror::Error)]
pub enum HandModelError {
    #[error("average-hand model file is not valid: {0}")]
    Parse(#[from] serde_json::Error),
    #[error("average-hand model lists digit '{0}' which is not a finger name")]
    UnknownFinger(String),
    #[error("average-hand model has no entry for the {0} finger")]
    MissingFinger(&'static str),
    #[error("hand {what} must be between {min_m} m and {max_m} m, got {value_m} m")]
    OutOfRange {
        what: &'static str,
        value_m: f64,
        min_m: f64,
        max_m: f64,
    },
}

#[derive(Deserialize)]
struct AverageHandFile {
    default_hand_length_m: f64,
    default_hand_breadth_m: f64,
    forearm_length_per_hand_length: f64,
    hand_sensor_dorsal_offset_per_breadth: f64,
    hand_sensor_proximal_position_per_length: f64,
    forearm_sensor_dorsal_offset_per_breadth: f64,
    forearm_sensor_position_per_forearm_length: f64,
    digits: Vec<DigitEntry>,
}

#[derive(Deserialize)]
struct DigitEntry {
    finger: String,
    base_x_per_breadth: f64,
    base_y_per_length: f64,
    base_z_per_breadth: f64,
    neutral_zxy_deg: [f64; 3],
    lengths_per_hand_length: [f64; 3],
    sensor_dorsal_offset_per_breadth: f64,
}

/// Geometry of one digit, in metres, in the (right) hand's ISB frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentGeometry {
    /// Centre of the digit's proximal joint (finger MCP, thumb CMC) in hand coordinates.
    pub base_in_hand_m: DVec3,
    /// Orientation of the digit's proximal segment when all its joint angles are zero.
    pub hand_from_neutral: DQuat,
    /// Segment lengths, proximal first.
    pub lengths_m: [f64; 3],
    /// How far the strip's IMUs sit from the bone axis, towards dorsal (−x).
    pub sensor_dorsal_offset_m: f64,
}

/// An average hand scaled to one patient's hand length and breadth, for one side.
///
/// All geometry is in that hand's own segment frames (right-handed on both sides, see the module
/// docs), so a left hand is the right hand with every hand-frame `z` coordinate negated and every
/// rotation reflected through the x-y plane.
#[derive(Clone, Debug, PartialEq)]
pub struct HandModel {
    pub side: Side,
    pub hand_length_m: f64,
    pub hand_breadth_m: f64,
    pub forearm_length_m: f64,
    /// Base-unit IMU position in hand coordinates.
    pub hand_sensor_in_hand_m: DVec3,
    /// Forearm IMU position in forearm coordinates (origin at the wrist joint centre).
    pub forearm_sensor_in_forearm_m: DVec3,
    pub digits: [SegmentGeometry; 5],
}

/// 3D positions produced by [`HandModel::positions`], all in world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct HandPositions {
    pub elbow_m: DVec3,
    pub wrist_m: DVec3,
    /// For each digit: proximal joint, two interphalangeal joints and the tip.
    pub digit_points_m: [[DVec3; 4]; 5],
    /// IMU positions by [`Segment::index`].
    pub sensors_m: PerSegment<DVec3>,
}

/// `P · R · P` with `P = diag(1, 1, −1)`: a rotation seen in the mirror through a segment's x-y plane.
/// Axis `(x, y, z)` by θ becomes axis `(−x, −y, z)` by θ.
pub fn mirror_rotation(q: DQuat) -> DQuat {
    DQuat::from_xyzw(-q.x, -q.y, q.z, q.w)
}

/// Axis × angle (rad) of a unit quaternion, the short way round: the body-frame rotation vector of a
/// relative orientation, e.g. `rotation_vector(q_k⁻¹ q_k+1) / dt` is the angular rate between two samples.
pub fn rotation_vector(q: DQuat) -> DVec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-12 {
        return 2.0 * v;
    }
    v / s * 2.0 * s.atan2(q.w)
}

/// Rotation composed as intrinsic z-x'-y'' Euler angles: `R_z(z) · R_x(x) · R_y(y)` (radians).
pub fn quat_from_zxy(z_rad: f64, x_rad: f64, y_rad: f64) -> DQuat {
    DQuat::from_rotation_z(z_rad) * DQuat::from_rotation_x(x_rad) * DQuat::from_rotation_y(y_rad)
}

impl HandModel {
    /// The average hand at its default size.
    pub fn average() -> Result<HandModel, HandModelError> {
        let file: AverageHandFile = serde_json::from_str(AVERAGE_HAND_JSON)?;
        let (l, b) = (file.default_hand_length_m, file.default_hand_breadth_m);
        Self::from_file(&file, l, b)
    }

    /// The average hand scaled to the given hand length (wrist crease to middle fingertip) and breadth.
    pub fn scaled(hand_length_m: f64, hand_breadth_m: f64) -> Result<HandModel, HandModelError> {
        check_range("length", hand_length_m, 0.10, 0.30)?;
        check_range("breadth", hand_breadth_m, 0.04, 0.15)?;
        let file: AverageHandFile = serde_json::from_str(AVERAGE_HAND_JSON)?;
        Self::from_file(&file, hand_length_m, hand_breadth_m)
    }

    fn from_file(file: &AverageHandFile, l: f64, b: f64) -> Result<HandModel, HandModelError> {
        let mut digits: [Option<SegmentGeometry>; 5] = [None; 5];
        for d in &file.digits {
            let finger = Finger::from_name(&d.finger)
                .ok_or_else(|| HandModelError::UnknownFinger(d.finger.clone()))?;
            let [z, x, y] = d.neutral_zxy_deg.map(f64::to_radians);
            digits[finger.index()] = Some(SegmentGeometry {
                base_in_hand_m: DVec3::new(
                    d.base_x_per_breadth * b,
                    d.base_y_per_length * l,
                    d.base_z_per_breadth * b,
                ),
                hand_from_neutral: quat_from_zxy(z, x, y),
                lengths_m: d.lengths_per_hand_length.map(|f| f * l),
                sensor_dorsal_offset_m: d.sensor_dorsal_offset_per_breadth * b,
            });
        }
        let mut out = [SegmentGeometry {
            base_in_hand_m: DVec3::ZERO,
            hand_from_neutral: DQuat::IDENTITY,
            lengths_m: [0.0; 3],
            sensor_dorsal_offset_m: 0.0,
        }; 5];
        for f in Finger::ALL {
            out[f.index()] = digits[f.index()].ok_or(HandModelError::MissingFinger(f.name()))?;
        }
        let forearm_length_m = file.forearm_length_per_hand_length * l;
        Ok(HandModel {
            side: Side::Right,
            hand_length_m: l,
            hand_breadth_m: b,
            forearm_length_m,
            hand_sensor_in_hand_m: DVec3::new(
                -file.hand_sensor_dorsal_offset_per_breadth * b,
                file.hand_sensor_proximal_position_per_length * l,
                0.0,
            ),
            forearm_sensor_in_forearm_m: DVec3::new(
                -file.forearm_sensor_dorsal_offset_per_breadth * b,
                file.forearm_sensor_position_per_forearm_length * forearm_length_m,
                0.0,
            ),
            digits: out,
        })
    }

    /// The same hand for `side`: the mirror image across the hand's sagittal (x-y) plane if the side
    /// changes. Mirroring twice gives the model back exactly.
    pub fn for_side(mut self, side: Side) -> HandModel {
        if side != self.side {
            self.side = side;
            for d in &mut self.digits {
                d.base_in_hand_m.z = -d.base_in_hand_m.z;
                d.hand_from_neutral = mirror_rotation(d.hand_from_neutral);
            }
            self.hand_sensor_in_hand_m.z = -self.hand_sensor_in_hand_m.z;
            self.forearm_sensor_in_forearm_m.z = -self.forearm_sensor_in_forearm_m.z;
        }
        self
    }

    pub fn digit(&self, finger: Finger) -> &SegmentGeometry {
        &self.digits[finger.index()]
    }

    /// Forward kinematics: positions of joints, tips and sensors from the orientation of every segment
    /// (`world_from_segment`, by [`Segment::index`]) and the world position of the wrist joint centre.
    pub fn positions(
        &self,
        world_from_segment: &PerSegment<DQuat>,
        wrist_m: DVec3,
    ) -> HandPositions {
        let world_from_forearm = world_from_segment[Segment::Forearm];
        let world_from_hand = world_from_segment[Segment::Hand];
        let mut sensors_m = PerSegment::splat(DVec3::ZERO);
        sensors_m[Segment::Forearm] =
            wrist_m + world_from_forearm * self.forearm_sensor_in_forearm_m;
        sensors_m[Segment::Hand] = wrist_m + world_from_hand * self.hand_sensor_in_hand_m;
        let mut digit_points_m = [[DVec3::ZERO; 4]; 5];
        for finger in Finger::ALL {
            let geo = self.digit(finger);
            let mut joint_m = wrist_m + world_from_hand * geo.base_in_hand_m;
            digit_points_m[finger.index()][0] = joint_m;
            for position in StripPosition::ALL {
                let segment = Segment::Digit(finger, position);
                let world_from_seg = world_from_segment[segment];
                let length_m = geo.lengths_m[position.index()];
                sensors_m[segment] = joint_m
                    + world_from_seg
                        * DVec3::new(-geo.sensor_dorsal_offset_m, -0.5 * length_m, 0.0);
                joint_m += world_from_seg * DVec3::new(0.0, -length_m, 0.0);
                digit_points_m[finger.index()][position.index() + 1] = joint_m;
            }
        }
        HandPositions {
            elbow_m: wrist_m + world_from_forearm * DVec3::new(0.0, self.forearm_length_m, 0.0),
            wrist_m,
            digit_points_m,
            sensors_m,
        }
    }
}

fn check_range(
    what: &'static str,
    value_m: f64,
    min_m: f64,
    max_m: f64,
) -> Result<(), HandModelError> {
    if value_m.is_finite() && (min_m..=max_m).contains(&value_m) {
        Ok(())
    } else {
        Err(HandModelError::OutOfRange {
            what,
            value_m,
            min_m,
            max_m,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_middle_finger_reaches_one_hand_length_from_the_wrist() {
        let model = HandModel::average().unwrap();
        let poses = PerSegment::splat(DQuat::IDENTITY);
        let p = model.positions(&poses, DVec3::ZERO);
        let tip = p.digit_points_m[Finger::Middle.index()][3];
        // Fingers point distally, i.e. along −y of the hand frame.
        assert!(
            (tip.y + model.hand_length_m).abs() < 0.01 * model.hand_length_m,
            "{tip}"
        );
        assert!(tip.x.abs() < 1e-12 && tip.z.abs() < 1e-12);
    }

    #[test]
    fn a_left_hand_is_the_mirror_image_of_the_right() {
        let right = HandModel::average().unwrap();
        let left = right.clone().for_side(Side::Left);
        assert_eq!(left.clone().for_side(Side::Right), right);
        let poses = PerSegment::splat(DQuat::IDENTITY);
        let (pr, pl) = (
            right.positions(&poses, DVec3::ZERO),
            left.positions(&poses, DVec3::ZERO),
        );
        for f in Finger::ALL {
            for k in 0..4 {
                let (a, b) = (
                    pr.digit_points_m[f.index()][k],
                    pl.digit_points_m[f.index()][k],
                );
                assert!(
                    (a - DVec3::new(b.x, b.y, -b.z)).length() < 1e-12,
                    "{f:?} {k}"
                );
            }
        }
        // The thumb sits on the radial side: +z on a right hand, −z on a left one.
        assert!(pr.digit_points_m[0][3].z > 0.02 && pl.digit_points_m[0][3].z < -0.02);
    }

    #[test]
    fn scaling_is_linear_in_hand_length() {
        let a = HandModel::scaled(0.18, 0.08).unwrap();
        let b = HandModel::scaled(0.27, 0.08).unwrap();
        for f in Finger::ALL {
            for i in 0..3 {
                let ratio = b.digit(f).lengths_m[i] / a.digit(f).lengths_m[i];
                assert!((ratio - 1.5).abs() < 1e-12);
            }
        }
        assert!(HandModel::scaled(f64::NAN, 0.08).is_err());
        assert!(HandModel::scaled(0.5, 0.08).is_err());
    }
}
