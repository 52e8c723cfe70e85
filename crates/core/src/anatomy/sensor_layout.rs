//! Nominal mounting of each sensor on its segment (`assets/sensor_layout.json`): `segment_from_sensor`.
//!
//! The layout follows from the hardware: a strip's IMUs and the base unit lie on the dorsal skin with the
//! chip's x axis pointing distally and z pointing away from the skin; the forearm sensor is worn the same
//! way. Because segment frames are built right-handed on both hands (see the module docs), the same
//! matrices hold for left and right hands.

use glam::{DMat3, DQuat, DVec3};
use serde::Deserialize;

use super::Segment;

const SENSOR_LAYOUT_JSON: &str = include_str!("../../../../assets/sensor_layout.json");

#[derive(Deserialize)]
struct LayoutFile {
    strip: Mounting,
    base: Mounting,
    forearm: Mounting,
}

#[derive(Deserialize)]
struct Mounting {
    /// Sensor x, y and z axes expressed in segment coordinates.
    sensor_axes_in_segment: [[f64; 3]; 3],
}

/// Nominal `segment_from_sensor` rotations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorLayout {
    pub strip: DQuat,
    pub base: DQuat,
    pub forearm: DQuat,
}

/// The layout file is not a set of rotations.
#[derive(Debug, thiserror::Error)]
pub enum SensorLayoutError {
    #[error("sensor layout file is not valid: {0}")]
    Parse(#[from] serde_json::Error),
    #[error("sensor layout '{0}': axes are not orthonormal and right-handed")]
    NotARotation(&'static str),
}

impl SensorLayout {
    pub fn nominal() -> Result<SensorLayout, SensorLayoutError> {
        let file: LayoutFile = serde_json::from_str(SENSOR_LAYOUT_JSON)?;
        Ok(SensorLayout {
            strip: rotation("strip", &file.strip)?,
            base: rotation("base", &file.base)?,
            forearm: rotation("forearm", &file.forearm)?,
        })
    }

    /// `segment_from_sensor` for the IMU that instruments `segment`.
    pub fn segment_from_sensor(&self, segment: Segment) -> DQuat {
        match segment {
            Segment::Forearm => self.forearm,
            Segment::Hand => self.base,
            Segment::Digit(..) => self.strip,
        }
    }
}

fn rotation(name: &'static str, m: &Mounting) -> Result<DQuat, SensorLayoutError> {
    let [x, y, z] = m.sensor_axes_in_segment.map(DVec3::from_array);
    let mat = DMat3::from_cols(x, y, z);
    let orthonormal = (mat.transpose() * mat - DMat3::IDENTITY)
        .to_cols_array()
        .iter()
        .all(|v| v.abs() < 1e-9);
    if !orthonormal || (mat.determinant() - 1.0).abs() > 1e-9 {
        return Err(SensorLayoutError::NotARotation(name));
    }
    Ok(DQuat::from_mat3(&mat))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strip_sensor_x_points_distally_and_z_dorsally() {
        let layout = SensorLayout::nominal().unwrap();
        let seg_from_sensor = layout.strip;
        // Distal is −y and dorsal is −x in a segment's ISB frame.
        assert!((seg_from_sensor * DVec3::X - DVec3::NEG_Y).length() < 1e-12);
        assert!((seg_from_sensor * DVec3::Z - DVec3::NEG_X).length() < 1e-12);
    }
}
