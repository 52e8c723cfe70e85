//! One time-aligned IMU sample as plain data for batch (offline) processing; holds no logic.

use glam::DVec3;

/// One IMU row, all vectors in the sensor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Angular rate (rad/s).
    pub gyr_rad_s: DVec3,
    /// Specific force (m/s²); about +9.81 along the axis pointing up at rest.
    pub acc_m_s2: DVec3,
    /// Magnetic field (µT); `None` when no magnetometer sample arrived with this row.
    pub mag_ut: Option<DVec3>,
}
