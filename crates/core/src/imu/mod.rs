//! From raw counts to calibrated physical samples: sensitivities per range, AK8963 axis mapping and
//! sensitivity adjustment, the units' stored calibration, saturation flags, each chip's sample clock
//! on the base unit's (resampled onto its slots), and in-app calibration routines (gyroscope bias
//! at rest, magnetometer hard/soft iron). Pure: no IO, no wall clock.

mod calibration;
mod clock;
mod gyro_bias;
mod mag_calibration;
mod processor;
mod units;

pub use calibration::{AffineCalibration, ImuCalibrationSet};
pub use clock::SampleClock;
pub use gyro_bias::{
    GyroBiasError, GyroBiasEstimate, GyroBiasEstimator, GyroBiasParams, RestStatus,
};
pub use mag_calibration::{
    DirectionCoverage, LIVE_REFIT_EVERY, LIVE_WINDOW_SAMPLES, LiveMagCalibration, LiveMagProgress,
    MagCalibration, MagCalibrationError, MagCalibrationFit, MagCalibrationQuality,
    MagCalibrationVerdict, fit_mag_calibration,
};
pub use processor::{AccGyrSample, ImuProcessor, MagSample, ProcessorCounts};
pub use units::{
    AccGyrSi, MAG_UT_PER_LSB_16BIT, MagSi, STANDARD_GRAVITY_M_S2, acc_gyr_to_si, asa_factor,
    mag_to_si,
};
