//! Resettable run-time state of the orientation filter's input handling (the VQF core keeps its
//! own state); never holds parameters.

use glam::DVec3;

/// Input-handling state of [`crate::fusion::OrientationFilter`]. `Default` is the state after
/// construction or `reset`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct FilterState {
    /// Last gyroscope sample that passed validation (rad/s).
    pub last_valid_gyr_rad_s: Option<DVec3>,
    /// Consecutive invalid gyroscope samples up to now.
    pub invalid_gyr_run: u64,
    /// Gyroscope samples since the last valid magnetometer sample; `None` until the first one.
    pub samples_since_mag: Option<u64>,
    /// The last magnetometer sample that passed validation (µT, sensor frame).
    pub last_mag_ut: Option<DVec3>,
    /// The last gyroscope/accelerometer sample reached full scale.
    pub saturated: bool,
    /// Counters reported through diagnostics.
    pub samples_processed: u64,
    /// Invalid gyroscope samples.
    pub invalid_gyr_samples: u64,
    /// Invalid accelerometer samples.
    pub invalid_acc_samples: u64,
    /// Invalid magnetometer samples.
    pub invalid_mag_samples: u64,
    /// Saturated samples.
    pub saturated_samples: u64,
    /// Gaps noted or detected.
    pub gaps: u64,
    /// Re-initialisations performed.
    pub reinitialisations: u64,
    /// Gyroscope samples at full scale in the current stretch, and samples since its last.
    pub gyr_saturated_run: u64,
    pub gyr_quiet: u64,
    /// A saturated stretch ended and its inclination waits to be set from the accelerometer.
    pub bridge: Option<Bridge>,
    /// Saturated stretches bridged so far.
    pub bridges: u64,
}

/// The wait after a saturated stretch for the sensor to be still.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Bridge {
    /// Accelerometer samples since the stretch ended.
    pub waited: u64,
    /// Consecutive still samples and the sum of their accelerations (m/s², in VQF's
    /// gyroscope-integrated frame).
    pub still: u32,
    pub acc_sum: DVec3,
}
