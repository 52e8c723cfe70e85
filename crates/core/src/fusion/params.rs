//! Tuning parameters of the orientation filter (documented defaults = reference VQF); never
//! holds run-time state.

use serde::{Deserialize, Serialize};

use super::FusionError;

/// Parameters of [`crate::fusion::OrientationFilter`]. `Default` reproduces the reference VQF
/// (Laidig & Seel 2023, `vqf` 2.1.1 defaults) plus conservative input-handling settings that do
/// not act on clean data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FilterParams {
    /// Use magnetometer samples for heading (9D). `false` = 6D mode: `update_mag` is ignored
    /// and heading is gyro-only (arbitrary but smooth). Default `true`.
    pub use_magnetometer: bool,
    /// Time constant of the accelerometer (inclination) correction (s). Smaller trusts the
    /// accelerometer more, larger trusts the gyroscope more. Default 3.0 s.
    pub tau_acc_s: f64,
    /// Time constant of the magnetometer (heading) correction (s). Smaller trusts the
    /// magnetometer more. Default 9.0 s.
    pub tau_mag_s: f64,
    /// Estimate gyroscope bias during motion from the inclination correction. Default `true`.
    pub motion_bias_estimation: bool,
    /// Detect rest and estimate gyroscope bias during rest. Default `true`.
    pub rest_bias_estimation: bool,
    /// Detect magnetic disturbances (norm/dip change) and stop heading correction while
    /// disturbed; inclination is never affected. Default `true`.
    pub mag_disturbance_rejection: bool,
    /// Initial bias uncertainty, 1σ (rad/s). Default 0.5 °/s. Larger converges faster at start.
    pub bias_sigma_init_rad_s: f64,
    /// Time in which the bias uncertainty grows from 0 to 0.1 °/s (s): the bias random walk
    /// assumed. Default 100 s. Smaller lets the bias estimate follow faster changes.
    pub bias_forgetting_time_s: f64,
    /// Largest expected bias (rad/s); clips the estimate and the update, and keeps a constant
    /// large rotation from counting as rest. Default 2 °/s.
    pub bias_clip_rad_s: f64,
    /// Converged bias uncertainty reached during motion, 1σ (rad/s). Default 0.1 °/s.
    /// Smaller trusts motion-phase bias updates more.
    pub bias_sigma_motion_rad_s: f64,
    /// Relative weight of the artificial zero measurement that decays the (unobservable)
    /// vertical bias during motion (–). Default 1e-4.
    pub bias_vertical_forgetting_factor: f64,
    /// Converged bias uncertainty reached during rest, 1σ (rad/s). Default 0.03 °/s.
    pub bias_sigma_rest_rad_s: f64,
    /// Time all readings must stay near their low-passed reference before rest is detected
    /// (s). Default 1.5 s.
    pub rest_min_time_s: f64,
    /// Time constant of the low-pass reference used by rest detection (s). Default 0.5 s.
    pub rest_filter_tau_s: f64,
    /// Rest threshold on the gyroscope deviation norm (rad/s). Default 2 °/s.
    pub rest_threshold_gyr_rad_s: f64,
    /// Rest threshold on the accelerometer deviation norm (m/s²). Default 0.5 m/s².
    pub rest_threshold_acc_m_s2: f64,
    /// Time constant of the light low-pass on the current field norm/dip used for disturbance
    /// detection (s); `None` uses raw values. Default `Some(0.05)`.
    pub mag_current_tau_s: Option<f64>,
    /// Time constant with which the accepted field reference follows the undisturbed field
    /// (s). Default 20 s.
    pub mag_ref_tau_s: f64,
    /// Field-norm deviation, relative to the reference norm, above which the field counts as
    /// disturbed (–). Default 0.1.
    pub mag_norm_threshold: f64,
    /// Dip-angle deviation above which the field counts as disturbed (rad). Default 10°.
    pub mag_dip_threshold_rad: f64,
    /// Time a new homogeneous field must persist (while moving) before it replaces the
    /// reference (s). Default 20 s.
    pub mag_new_time_s: f64,
    /// Same as `mag_new_time_s` but for the very first reference (s). Default 5 s.
    pub mag_new_first_time_s: f64,
    /// Angular rate needed for time to count towards new-field acceptance (rad/s). Default
    /// 20 °/s.
    pub mag_new_min_gyr_rad_s: f64,
    /// Time the field must be back within thresholds before it counts as undisturbed (s).
    /// Default 0.5 s.
    pub mag_min_undisturbed_time_s: f64,
    /// Longest period of full heading-correction rejection (s); after it, heading is corrected
    /// with a slowed gain. Default 60 s.
    pub mag_max_rejection_time_s: f64,
    /// Factor by which the heading gain is slowed after `mag_max_rejection_time_s` (–).
    /// Default 2.
    pub mag_rejection_factor: f64,
    /// Gaps (see `note_gap`) and runs of invalid gyroscope samples at least this long
    /// re-initialise the orientation (s); shorter ones only hold it. Default 0.03 s: the rotation
    /// in a longer gap is lost, and a held orientation carries that error in its heading for tens
    /// of seconds, while a fresh start has the inclination back within a second and its joints
    /// restart from the magnetometer (docs/KINEMATICS.md).
    pub gap_reinit_s: f64,
    /// Magnetometer silence after which `mag_stale` is flagged (s). Default 0.5 s.
    pub mag_timeout_s: f64,
    /// Invalid gyroscope samples are replaced by the last valid one for at most this long (s);
    /// beyond that, integration pauses. Default 0.02 s.
    pub gyr_hold_max_s: f64,
    /// Gyroscope full scale (rad/s): any component at or above it flags saturation. `None`
    /// (default) disables the check. MPU9250 at ±2000 °/s: `Some(34.9)`.
    pub gyr_full_scale_rad_s: Option<f64>,
    /// Accelerometer full scale (m/s²): any component at or above it flags saturation. `None`
    /// (default) disables the check. MPU9250 at ±16 g: `Some(156.9)`.
    pub acc_full_scale_m_s2: Option<f64>,
    /// After a stretch of saturated gyroscope samples (the turn it clipped is lost), set the
    /// inclination from the accelerometer as soon as the sensor is still for a moment, instead of
    /// leaving it to the slow correction (`tau_acc_s`). Default `true`; needs
    /// `gyr_full_scale_rad_s`.
    pub bridge_saturation: bool,
}

impl Default for FilterParams {
    fn default() -> Self {
        Self {
            use_magnetometer: true,
            tau_acc_s: 3.0,
            tau_mag_s: 9.0,
            motion_bias_estimation: true,
            rest_bias_estimation: true,
            mag_disturbance_rejection: true,
            bias_sigma_init_rad_s: 0.5f64.to_radians(),
            bias_forgetting_time_s: 100.0,
            bias_clip_rad_s: 2.0f64.to_radians(),
            bias_sigma_motion_rad_s: 0.1f64.to_radians(),
            bias_vertical_forgetting_factor: 1e-4,
            bias_sigma_rest_rad_s: 0.03f64.to_radians(),
            rest_min_time_s: 1.5,
            rest_filter_tau_s: 0.5,
            rest_threshold_gyr_rad_s: 2.0f64.to_radians(),
            rest_threshold_acc_m_s2: 0.5,
            mag_current_tau_s: Some(0.05),
            mag_ref_tau_s: 20.0,
            mag_norm_threshold: 0.1,
            mag_dip_threshold_rad: 10.0f64.to_radians(),
            mag_new_time_s: 20.0,
            mag_new_first_time_s: 5.0,
            mag_new_min_gyr_rad_s: 20.0f64.to_radians(),
            mag_min_undisturbed_time_s: 0.5,
            mag_max_rejection_time_s: 60.0,
            mag_rejection_factor: 2.0,
            gap_reinit_s: 0.03,
            mag_timeout_s: 0.5,
            gyr_hold_max_s: 0.02,
            gyr_full_scale_rad_s: None,
            acc_full_scale_m_s2: None,
            bridge_saturation: true,
        }
    }
}

impl FilterParams {
    /// Checks every field: times and thresholds finite and > 0 (factors ≥ 0 where a zero
    /// makes sense). Called by the filter constructor.
    pub fn validate(&self) -> Result<(), FusionError> {
        let positive: [(&'static str, f64); 21] = [
            ("tau_acc_s", self.tau_acc_s),
            ("tau_mag_s", self.tau_mag_s),
            ("bias_sigma_init_rad_s", self.bias_sigma_init_rad_s),
            ("bias_forgetting_time_s", self.bias_forgetting_time_s),
            ("bias_clip_rad_s", self.bias_clip_rad_s),
            ("bias_sigma_motion_rad_s", self.bias_sigma_motion_rad_s),
            ("bias_sigma_rest_rad_s", self.bias_sigma_rest_rad_s),
            ("rest_min_time_s", self.rest_min_time_s),
            ("rest_filter_tau_s", self.rest_filter_tau_s),
            ("rest_threshold_gyr_rad_s", self.rest_threshold_gyr_rad_s),
            ("rest_threshold_acc_m_s2", self.rest_threshold_acc_m_s2),
            ("mag_ref_tau_s", self.mag_ref_tau_s),
            ("mag_norm_threshold", self.mag_norm_threshold),
            ("mag_dip_threshold_rad", self.mag_dip_threshold_rad),
            ("mag_new_time_s", self.mag_new_time_s),
            ("mag_new_first_time_s", self.mag_new_first_time_s),
            (
                "mag_min_undisturbed_time_s",
                self.mag_min_undisturbed_time_s,
            ),
            ("mag_max_rejection_time_s", self.mag_max_rejection_time_s),
            ("mag_rejection_factor", self.mag_rejection_factor),
            ("gap_reinit_s", self.gap_reinit_s),
            ("mag_timeout_s", self.mag_timeout_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(FusionError::InvalidParam {
                    name,
                    value,
                    requirement: "must be finite and > 0",
                });
            }
        }
        let non_negative: [(&'static str, f64); 3] = [
            (
                "bias_vertical_forgetting_factor",
                self.bias_vertical_forgetting_factor,
            ),
            ("mag_new_min_gyr_rad_s", self.mag_new_min_gyr_rad_s),
            ("gyr_hold_max_s", self.gyr_hold_max_s),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(FusionError::InvalidParam {
                    name,
                    value,
                    requirement: "must be finite and >= 0",
                });
            }
        }
        let optional: [(&'static str, Option<f64>); 3] = [
            ("mag_current_tau_s", self.mag_current_tau_s),
            ("gyr_full_scale_rad_s", self.gyr_full_scale_rad_s),
            ("acc_full_scale_m_s2", self.acc_full_scale_m_s2),
        ];
        for (name, value) in optional {
            if let Some(value) = value
                && !(value.is_finite() && value > 0.0)
            {
                return Err(FusionError::InvalidParam {
                    name,
                    value,
                    requirement: "must be finite and > 0 when set",
                });
            }
        }
        Ok(())
    }

    /// The equivalent `vqf-rs` parameter set (VQF uses degrees for angular quantities).
    pub(crate) fn to_vqf(self) -> vqf_rs::Params {
        vqf_rs::Params {
            tau_acc: self.tau_acc_s,
            tau_mag: self.tau_mag_s,
            motion_bias_est_enabled: self.motion_bias_estimation,
            rest_bias_est_enabled: self.rest_bias_estimation,
            mag_dist_rejection_enabled: self.mag_disturbance_rejection,
            bias_sigma_init: self.bias_sigma_init_rad_s.to_degrees(),
            bias_forgetting_time: self.bias_forgetting_time_s,
            bias_clip: self.bias_clip_rad_s.to_degrees(),
            bias_sigma_motion: self.bias_sigma_motion_rad_s.to_degrees(),
            bias_vertical_forgetting_factor: self.bias_vertical_forgetting_factor,
            bias_sigma_rest: self.bias_sigma_rest_rad_s.to_degrees(),
            rest_min_t: self.rest_min_time_s,
            rest_filter_tau: self.rest_filter_tau_s,
            rest_th_gyr: self.rest_threshold_gyr_rad_s.to_degrees(),
            rest_th_acc: self.rest_threshold_acc_m_s2,
            // VQF's own convention: a non-positive time constant disables the filter.
            mag_current_tau: self.mag_current_tau_s.unwrap_or(-1.0),
            mag_ref_tau: self.mag_ref_tau_s,
            mag_norm_th: self.mag_norm_threshold,
            mag_dip_th: self.mag_dip_threshold_rad.to_degrees(),
            mag_new_time: self.mag_new_time_s,
            mag_new_first_time: self.mag_new_first_time_s,
            mag_new_min_gyr: self.mag_new_min_gyr_rad_s.to_degrees(),
            mag_min_undisturbed_time: self.mag_min_undisturbed_time_s,
            mag_max_rejection_time: self.mag_max_rejection_time_s,
            mag_rejection_factor: self.mag_rejection_factor,
        }
    }
}
