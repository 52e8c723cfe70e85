//! Per-IMU filter diagnostics as plain data for a UI; computes nothing.

use glam::DVec3;
use serde::Serialize;

/// Snapshot of an [`crate::fusion::OrientationFilter`]'s health. Plain data, cheap to copy.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct FilterDiagnostics {
    /// The sensor is currently detected to be at rest (gyro bias is being learned from rest).
    pub rest_detected: bool,
    /// The magnetic field is currently regarded as disturbed (heading held by the gyroscope).
    pub mag_disturbance_detected: bool,
    /// No field has been accepted as the Earth's yet: the filter accepts one only while the
    /// sensor turns (VQF's `magNewMinGyr`), so a sensor that has rested since the start is still
    /// learning it, not disturbed.
    pub mag_learning: bool,
    /// No valid magnetometer sample for longer than `FilterParams::mag_timeout_s`, or none
    /// yet (9D heading is then gyro-only and drifts). Always `false` in 6D mode.
    pub mag_stale: bool,
    /// The last gyroscope or accelerometer sample reached the configured full scale.
    pub saturated: bool,
    /// Current gyroscope bias estimate, sensor frame (rad/s).
    pub gyr_bias_rad_s: DVec3,
    /// Uncertainty (1σ, worst direction) of the bias estimate (rad/s).
    pub gyr_bias_sigma_rad_s: f64,
    /// Gyroscope samples processed since construction (valid or not).
    pub samples_processed: u64,
    /// Gyroscope samples rejected as NaN/inf/implausible.
    pub invalid_gyr_samples: u64,
    /// Accelerometer samples rejected as NaN/inf/implausible.
    pub invalid_acc_samples: u64,
    /// Magnetometer samples rejected as NaN/inf/implausible.
    pub invalid_mag_samples: u64,
    /// Saturated gyroscope/accelerometer samples seen.
    pub saturated_samples: u64,
    /// Stretches of saturated gyroscope samples whose inclination was set afresh from the
    /// accelerometer once the sensor was still.
    pub saturation_bridges: u64,
    /// Gaps reported through `note_gap` or detected from a run of invalid gyroscope samples.
    pub gaps: u64,
    /// Times the orientation was re-initialised (long gap or numerical recovery).
    pub reinitialisations: u64,
}
