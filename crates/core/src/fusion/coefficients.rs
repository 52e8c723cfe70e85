//! Sample periods and the coefficients derived from parameters + sample periods; never changes
//! during updates.

use serde::{Deserialize, Serialize};

use super::{FilterParams, FusionError};

/// Nominal sample periods of the three sensors (s). ACC/GYR may run at 1 kHz while the
/// magnetometer runs at 100 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SamplePeriods {
    /// Gyroscope sample period (s); also the filter's time step.
    pub gyr_s: f64,
    /// Accelerometer sample period (s).
    pub acc_s: f64,
    /// Magnetometer sample period (s).
    pub mag_s: f64,
}

impl SamplePeriods {
    /// All three sensors sampled together with period `period_s`.
    pub fn uniform(period_s: f64) -> Self {
        Self {
            gyr_s: period_s,
            acc_s: period_s,
            mag_s: period_s,
        }
    }

    /// Checks that every period is finite and > 0.
    pub fn validate(&self) -> Result<(), FusionError> {
        for (name, value) in [
            ("gyr_s", self.gyr_s),
            ("acc_s", self.acc_s),
            ("mag_s", self.mag_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FusionError::InvalidSamplePeriod { name, value });
            }
        }
        Ok(())
    }
}

/// Values derived once from [`FilterParams`] and [`SamplePeriods`]. (The VQF core derives its
/// own low-pass and Kalman coefficients internally from the same inputs.)
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FilterCoefficients {
    /// Sample periods the filter was built for.
    pub periods: SamplePeriods,
    /// Longest run of invalid gyroscope samples bridged by holding the last valid one.
    pub gyr_hold_max_samples: u64,
    /// Gyroscope samples without a valid magnetometer sample after which `mag_stale` is set.
    pub mag_timeout_samples: u64,
    /// Run of invalid gyroscope samples treated as a long gap (re-initialise on recovery).
    pub gap_reinit_samples: u64,
}

impl FilterCoefficients {
    /// Derives coefficients; validates both inputs.
    pub fn new(params: &FilterParams, periods: SamplePeriods) -> Result<Self, FusionError> {
        params.validate()?;
        periods.validate()?;
        let samples = |t_s: f64| (t_s / periods.gyr_s).floor().min(u64::MAX as f64) as u64;
        Ok(Self {
            periods,
            gyr_hold_max_samples: samples(params.gyr_hold_max_s),
            mag_timeout_samples: samples(params.mag_timeout_s).max(1),
            gap_reinit_samples: samples(params.gap_reinit_s).max(1),
        })
    }
}
