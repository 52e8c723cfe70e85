//! What the magnetometer contributed to a fused orientation, for the joint heading filter
//! (`kinematics::heading`): the gyroscope-held (6D) orientation beside the fused one, and the latest
//! field reading's magnitude and dip, which do not depend on heading and so can be compared across
//! sensors.

use glam::{DQuat, DVec3};

/// Magnitude and inclination of one magnetometer reading in the world frame (ENU, the inclination
/// from the accelerometer, never from the magnetometer itself).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FieldReading {
    pub norm_ut: f64,
    /// Angle below the horizon, rad (positive in the northern hemisphere).
    pub dip_rad: f64,
}

impl FieldReading {
    /// The reading of `field_world_ut` (µT, ENU); `None` for a zero or non-finite vector.
    pub fn of(field_world_ut: DVec3) -> Option<FieldReading> {
        let norm_ut = field_world_ut.length();
        if !norm_ut.is_finite() || norm_ut < 1e-6 {
            return None;
        }
        let dip_rad = (-field_world_ut.z).atan2(field_world_ut.truncate().length());
        Some(FieldReading { norm_ut, dip_rad })
    }
}

/// The magnetometer's share of one fused orientation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MagHeading {
    /// The same instant's orientation with heading from the gyroscope alone (VQF's 6D estimate;
    /// its heading frame is arbitrary and drifts slowly).
    pub world_from_sensor_6d: DQuat,
    /// The latest magnetometer reading; `None` before the first one and once the magnetometer has
    /// been silent for longer than `mag_timeout_s`.
    pub field: Option<FieldReading>,
}

impl MagHeading {
    /// Heading (rad, about world up) that turns the 6D orientation into `world_from_sensor`: how far
    /// the magnetometer has turned this sensor.
    pub fn heading_rad(&self, world_from_sensor: DQuat) -> f64 {
        heading_between(self.world_from_sensor_6d, world_from_sensor)
    }
}

/// Rotation about world up (rad) of `to · from⁻¹` after its inclination part is split off.
pub fn heading_between(from: DQuat, to: DQuat) -> f64 {
    let mut e = (to * from.conjugate()).normalize();
    if e.w < 0.0 {
        e = -e;
    }
    let h = 2.0 * e.z.atan2(e.w);
    if h.is_finite() { h } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_field_reading_gives_magnitude_and_dip_and_the_heading_is_about_up() {
        let f = FieldReading::of(DVec3::new(0.0, 18.0, -18.0)).unwrap();
        assert!((f.norm_ut - 18.0 * 2f64.sqrt()).abs() < 1e-12);
        assert!((f.dip_rad.to_degrees() - 45.0).abs() < 1e-12);
        assert_eq!(FieldReading::of(DVec3::ZERO), None);
        let q6 = DQuat::from_rotation_x(0.4) * DQuat::from_rotation_y(-0.2);
        let q9 = DQuat::from_rotation_z(0.3) * q6;
        let m = MagHeading {
            world_from_sensor_6d: q6,
            field: None,
        };
        assert!((m.heading_rad(q9) - 0.3).abs() < 1e-12);
        assert!(m.heading_rad(q6).abs() < 1e-12);
    }
}
