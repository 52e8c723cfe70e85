//! The online 9D/6D orientation filter for one IMU (VQF core + input validation, gaps,
//! diagnostics); never reads files, never panics or outputs NaN on bad samples.
//!
//! A gap, or a run of invalid gyroscope samples, of `gap_reinit_s` (30 ms) or more starts a new
//! frame; a re-initialised filter has no magnetometer reading until its next magnetometer sample.

use glam::{DQuat, DVec3};

use super::state::FilterState;
use super::{
    FieldReading, FilterCoefficients, FilterDiagnostics, FilterParams, FusionError, MagHeading,
    SamplePeriods,
};

/// A stretch of at least this many saturated gyroscope samples is bridged; it ends this many
/// samples after its last; a sample within this share of full scale counts (resampling between a
/// clipped sample and the next leaves values just below it).
const BRIDGE_MIN_SAMPLES: u64 = 3;
const BRIDGE_QUIET_SAMPLES: u64 = 10;
const BRIDGE_NEAR_FULL_SCALE: f64 = 0.97;
/// Still enough, for the bridge: the rate below this (rad/s: a finger segment's centripetal and
/// tangential accelerations then stay under a tenth of g) and the acceleration within this of g.
const BRIDGE_STILL_GYR_RAD_S: f64 = 2.0;
const BRIDGE_STILL_ACC_M_S2: f64 = 0.8;
/// Still samples averaged for the inclination.
const BRIDGE_STILL_SAMPLES: u32 = 20;
/// A bridge waits this long (s) for the sensor to be still, then leaves it to the slow correction.
const BRIDGE_WAIT_S: f64 = 3.0;

/// Largest magnitude accepted for any sample component; beyond it a sample is treated like NaN
/// (no physical IMU reading comes near it, and it keeps squared norms finite).
const MAX_ABS_COMPONENT: f64 = 1e9;

/// Online orientation filter for one IMU.
///
/// Call [`update_gyr`](Self::update_gyr) for every gyroscope sample, then
/// [`update_acc`](Self::update_acc) / [`update_mag`](Self::update_mag) when those sensors deliver
/// (or [`update`](Self::update) for all at once), and read
/// [`world_from_sensor`](Self::world_from_sensor) (sensor→ENU).
/// With default [`FilterParams`] and `SamplePeriods::uniform(ts)` the output equals the
/// reference VQF implementation.
pub struct OrientationFilter {
    params: FilterParams,
    coefficients: FilterCoefficients,
    core: vqf_rs::VQF,
    state: FilterState,
}

impl std::fmt::Debug for OrientationFilter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OrientationFilter")
            .field("params", &self.params)
            .field("coefficients", &self.coefficients)
            .field("world_from_sensor", &self.world_from_sensor())
            .field("diagnostics", &self.diagnostics())
            .finish()
    }
}

fn plausible(v: DVec3) -> bool {
    v.is_finite() && v.abs().max_element() <= MAX_ABS_COMPONENT
}

fn to_array(v: DVec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

fn to_dquat(q: vqf_rs::Quaternion) -> DQuat {
    DQuat::from_xyzw(q.1, q.2, q.3, q.0)
}

impl OrientationFilter {
    /// Creates a filter; fails only on invalid parameters or sample periods.
    pub fn new(params: FilterParams, periods: SamplePeriods) -> Result<Self, FusionError> {
        let coefficients = FilterCoefficients::new(&params, periods)?;
        let core = vqf_rs::VQF::new(
            periods.gyr_s,
            Some(periods.acc_s),
            Some(periods.mag_s),
            Some(params.to_vqf()),
        );
        Ok(Self {
            params,
            coefficients,
            core,
            state: FilterState::default(),
        })
    }

    /// Parameters in use.
    pub fn params(&self) -> &FilterParams {
        &self.params
    }

    /// Coefficients derived from parameters and sample periods.
    pub fn coefficients(&self) -> &FilterCoefficients {
        &self.coefficients
    }

    /// Processes one gyroscope sample (rad/s, sensor frame) and advances time by one gyroscope
    /// period. Invalid samples (NaN/inf/implausible) are counted; the last valid sample is held
    /// for up to `gyr_hold_max_s`, after that integration pauses, and a run longer than
    /// `gap_reinit_s` re-initialises the orientation once valid data returns.
    pub fn update_gyr(&mut self, gyr_rad_s: DVec3) {
        self.state.samples_processed += 1;
        if let Some(n) = self.state.samples_since_mag.as_mut() {
            *n = n.saturating_add(1);
        }
        let valid = plausible(gyr_rad_s);
        self.state.saturated = false;
        if valid {
            if self.state.invalid_gyr_run >= self.coefficients.gap_reinit_samples {
                self.state.gaps += 1;
                self.reinitialise();
            }
            self.state.invalid_gyr_run = 0;
            self.check_saturation(gyr_rad_s, self.params.gyr_full_scale_rad_s);
            self.follow_gyr_saturation(gyr_rad_s);
            self.state.last_valid_gyr_rad_s = Some(gyr_rad_s);
            self.core.update_gyr(to_array(gyr_rad_s));
        } else {
            self.state.invalid_gyr_samples += 1;
            self.state.invalid_gyr_run += 1;
            if self.state.invalid_gyr_run <= self.coefficients.gyr_hold_max_samples
                && let Some(held) = self.state.last_valid_gyr_rad_s
            {
                self.core.update_gyr(to_array(held));
            }
        }
        self.guard_numerics();
    }

    /// Processes one accelerometer sample (m/s², sensor frame). Invalid samples are counted
    /// and skipped (the gyroscope carries the orientation meanwhile).
    pub fn update_acc(&mut self, acc_m_s2: DVec3) {
        if !plausible(acc_m_s2) {
            self.state.invalid_acc_samples += 1;
            return;
        }
        self.check_saturation(acc_m_s2, self.params.acc_full_scale_m_s2);
        self.core.update_acc(to_array(acc_m_s2));
        self.bridge_with(acc_m_s2);
        self.guard_numerics();
    }

    /// Follows stretches of gyroscope samples at (or, resampled between clipped samples, near)
    /// full scale: a stretch ends [`BRIDGE_QUIET_SAMPLES`] after its last such sample, and one of
    /// [`BRIDGE_MIN_SAMPLES`] or more arms the bridge, which waits for the sensor to be still.
    fn follow_gyr_saturation(&mut self, gyr_rad_s: DVec3) {
        let Some(limit) = self.params.gyr_full_scale_rad_s else {
            return;
        };
        let s = &mut self.state;
        if gyr_rad_s.abs().max_element() >= BRIDGE_NEAR_FULL_SCALE * limit {
            s.gyr_saturated_run += 1;
            s.gyr_quiet = 0;
            s.bridge = None;
            return;
        }
        if s.gyr_saturated_run == 0 {
            return;
        }
        s.gyr_quiet += 1;
        if s.gyr_quiet < BRIDGE_QUIET_SAMPLES {
            return;
        }
        let run = std::mem::take(&mut s.gyr_saturated_run);
        if self.params.bridge_saturation && run >= BRIDGE_MIN_SAMPLES {
            s.bridge = Some(super::state::Bridge::default());
        }
    }

    /// A saturated stretch's bridge: once the sensor has been still for [`BRIDGE_STILL_SAMPLES`],
    /// the inclination is set so that their mean acceleration points up, keeping the heading
    /// (VQF's own correction: the smallest turn about a horizontal axis).
    fn bridge_with(&mut self, acc_m_s2: DVec3) {
        let Some(mut b) = self.state.bridge.take() else {
            return;
        };
        b.waited += 1;
        let turning = self
            .state
            .last_valid_gyr_rad_s
            .is_none_or(|g| g.length() > BRIDGE_STILL_GYR_RAD_S);
        let g = crate::imu::STANDARD_GRAVITY_M_S2;
        if turning || (acc_m_s2.length() - g).abs() > BRIDGE_STILL_ACC_M_S2 {
            b.still = 0;
            b.acc_sum = DVec3::ZERO;
        } else {
            // Summed in VQF's gyroscope-integrated frame, which the gyroscope keeps over these
            // few milliseconds, so a slowly turning sensor's samples agree.
            let q = self.core.state().gyr_quat.rotate(to_array(acc_m_s2));
            b.still += 1;
            b.acc_sum += DVec3::from_array(q);
        }
        if b.still >= BRIDGE_STILL_SAMPLES {
            // VQF turns its inclination to its low-passed acceleration (time constant `tau_acc_s`)
            // at every sample: that low pass, still full of the acceleration before the clipped
            // turn, starts afresh at the still mean, so the inclination follows at the next one.
            let x0 = to_array(b.acc_sum / f64::from(b.still));
            let (b_coef, a_coef) = (self.core.coeffs().acc_lp_b, self.core.coeffs().acc_lp_a);
            let state = self.core.state_mut();
            for (i, x) in x0.iter().enumerate() {
                state.acc_lp_state[i] = [x * (1.0 - b_coef[0]), x * (b_coef[2] - a_coef[1])];
            }
            state.last_acc_lp = x0;
            self.state.bridges += 1;
            return;
        }
        if (b.waited as f64) * self.coefficients.periods.acc_s < BRIDGE_WAIT_S {
            self.state.bridge = Some(b);
        }
    }

    /// Processes one magnetometer sample (µT, sensor frame); call only when one arrives.
    /// Ignored in 6D mode. Invalid samples are counted and skipped.
    pub fn update_mag(&mut self, mag_ut: DVec3) {
        if !self.params.use_magnetometer {
            return;
        }
        if !plausible(mag_ut) {
            self.state.invalid_mag_samples += 1;
            return;
        }
        self.state.samples_since_mag = Some(0);
        self.state.last_mag_ut = Some(mag_ut);
        self.core.update_mag(to_array(mag_ut));
        self.guard_numerics();
    }

    /// Processes one row: gyroscope, accelerometer and, if present, magnetometer.
    pub fn update(&mut self, gyr_rad_s: DVec3, acc_m_s2: DVec3, mag_ut: Option<DVec3>) {
        self.update_gyr(gyr_rad_s);
        self.update_acc(acc_m_s2);
        if let Some(mag_ut) = mag_ut {
            self.update_mag(mag_ut);
        }
    }

    /// Reports that no samples arrived for `duration_s` seconds (e.g. a dropped radio link).
    /// Gaps of at least `gap_reinit_s`, or of unknown (non-finite) length, re-initialise the
    /// orientation while keeping the bias estimate and magnetic reference; shorter gaps hold it.
    pub fn note_gap(&mut self, duration_s: f64) {
        self.state.gaps += 1;
        if !duration_s.is_finite() || duration_s >= self.params.gap_reinit_s {
            self.reinitialise();
        }
    }

    /// Restores the state after construction (orientation identity, bias zero, counters zero).
    pub fn reset(&mut self) {
        self.core.reset_state();
        self.state = FilterState::default();
    }

    /// Current orientation, sensor→ENU. 9D (heading from the magnetometer) when magnetometer
    /// data is used, otherwise equal to [`world_from_sensor_6d`](Self::world_from_sensor_6d).
    /// Always a finite unit quaternion.
    pub fn world_from_sensor(&self) -> DQuat {
        to_dquat(self.core.quat_9d())
    }

    /// Magnetometer-free orientation: inclination as in the 9D output, heading gyro-only.
    pub fn world_from_sensor_6d(&self) -> DQuat {
        to_dquat(self.core.quat_6d())
    }

    /// What the magnetometer contributed to the current orientation: the 6D orientation beside it
    /// and the latest reading's magnitude and dip; no reading once the magnetometer has been silent
    /// for longer than `mag_timeout_s` (a stopped magnetometer says nothing of today's field).
    pub fn mag_heading(&self) -> MagHeading {
        let q6 = self.world_from_sensor_6d();
        MagHeading {
            world_from_sensor_6d: q6,
            field: self
                .state
                .last_mag_ut
                .filter(|_| !self.diagnostics_mag_stale())
                .and_then(|m| FieldReading::of(q6 * m)),
        }
    }

    /// Heading offset between the 6D and the 9D world frames (rad, about ENU z).
    pub fn heading_offset_rad(&self) -> f64 {
        self.core.delta()
    }

    /// Snapshot of the filter's health for display.
    pub fn diagnostics(&self) -> FilterDiagnostics {
        let (bias, sigma) = self.core.bias_estimate();
        let mag_stale = self.diagnostics_mag_stale();
        FilterDiagnostics {
            rest_detected: self.core.rest_detected(),
            mag_disturbance_detected: self.params.use_magnetometer && self.core.mag_dist_detected(),
            mag_learning: self.params.use_magnetometer
                && self.core.mag_dist_detected()
                && self.core.mag_ref_norm() == 0.0,
            mag_stale,
            saturated: self.state.saturated,
            gyr_bias_rad_s: DVec3::from_array(bias),
            gyr_bias_sigma_rad_s: sigma,
            samples_processed: self.state.samples_processed,
            invalid_gyr_samples: self.state.invalid_gyr_samples,
            invalid_acc_samples: self.state.invalid_acc_samples,
            invalid_mag_samples: self.state.invalid_mag_samples,
            saturated_samples: self.state.saturated_samples,
            saturation_bridges: self.state.bridges,
            gaps: self.state.gaps,
            reinitialisations: self.state.reinitialisations,
        }
    }

    /// How often the orientation was re-initialised (gaps, long runs of invalid gyroscope samples):
    /// after each, the 6D heading starts afresh.
    pub fn reinitialisations(&self) -> u64 {
        self.state.reinitialisations
    }

    /// Current gyroscope bias estimate (rad/s, sensor frame).
    pub fn gyr_bias_rad_s(&self) -> DVec3 {
        DVec3::from_array(self.core.bias_estimate().0)
    }

    /// Starts from a known gyroscope bias (rad/s, sensor frame) with uncertainty `sigma_rad_s`
    /// (`None` keeps the filter's current uncertainty), e.g. one estimated from the rest of a record.
    pub fn set_gyr_bias(&mut self, bias_rad_s: DVec3, sigma_rad_s: Option<f64>) {
        if bias_rad_s.is_finite() && sigma_rad_s.is_none_or(|s| s.is_finite() && s >= 0.0) {
            self.core
                .set_bias_estimate(bias_rad_s.to_array(), sigma_rad_s);
        }
    }

    /// The bias estimate's uncertainty (1σ, rad/s).
    pub fn gyr_bias_sigma_rad_s(&self) -> f64 {
        self.core.bias_estimate().1
    }

    /// Magnetic disturbance flag of the core alone (cheaper than [`diagnostics`](Self::diagnostics)).
    pub fn mag_disturbance_detected(&self) -> bool {
        self.params.use_magnetometer && self.core.mag_dist_detected()
    }

    /// Rest flag of the core alone.
    pub fn rest_detected(&self) -> bool {
        self.core.rest_detected()
    }

    /// `mag_stale` of [`diagnostics`](Self::diagnostics), without the rest of the snapshot.
    fn diagnostics_mag_stale(&self) -> bool {
        self.params.use_magnetometer
            && self
                .state
                .samples_since_mag
                .is_none_or(|n| n > self.coefficients.mag_timeout_samples)
    }

    fn check_saturation(&mut self, v: DVec3, full_scale: Option<f64>) {
        if let Some(limit) = full_scale
            && v.abs().max_element() >= limit
        {
            if !self.state.saturated {
                self.state.saturated_samples += 1;
            }
            self.state.saturated = true;
        }
    }

    /// Orientation re-initialisation: core reset, keeping the bias estimate (with its
    /// uncertainty widened to the initial value) and the accepted magnetic reference.
    fn reinitialise(&mut self) {
        let (bias, _) = self.core.bias_estimate();
        let (mag_norm, mag_dip) = (self.core.mag_ref_norm(), self.core.mag_ref_dip());
        self.core.reset_state();
        if bias.iter().all(|b| b.is_finite()) {
            self.core
                .set_bias_estimate(bias, Some(self.params.bias_sigma_init_rad_s));
        }
        if mag_norm.is_finite() && mag_dip.is_finite() {
            self.core.set_mag_ref(mag_norm, mag_dip);
        }
        // A reading from before says nothing of the new frame: the field's dip in it, and how far
        // the magnetometer has turned it (δ), start with the next magnetometer sample.
        self.state.last_mag_ut = None;
        self.state.samples_since_mag = None;
        self.state.reinitialisations += 1;
    }

    /// Last line of defence: should the core ever produce a non-finite orientation or bias
    /// (not observed; inputs are validated), reset it instead of propagating NaN.
    fn guard_numerics(&mut self) {
        let s = self.core.state();
        let finite = [s.gyr_quat, s.acc_quat]
            .iter()
            .all(|q| q.0.is_finite() && q.1.is_finite() && q.2.is_finite() && q.3.is_finite())
            && s.delta.is_finite()
            && s.bias.iter().all(|b| b.is_finite());
        if !finite {
            self.core.reset_state();
            self.state.reinitialisations += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sensor at rest turns 90° about its x axis in 0.1 s (900 °/s) with a ±250 °/s gyroscope,
    /// then rests again: returns the inclination error 0.1 s and 1 s after the turn, degrees.
    fn after_a_clipped_turn(bridge: bool) -> (f64, f64) {
        let limit = 250f64.to_radians();
        let params = FilterParams {
            use_magnetometer: false,
            gyr_full_scale_rad_s: Some(limit),
            bridge_saturation: bridge,
            ..FilterParams::default()
        };
        let ts = 1e-3;
        let mut f = OrientationFilter::new(params, SamplePeriods::uniform(ts)).unwrap();
        let g = crate::imu::STANDARD_GRAVITY_M_S2;
        let mut truth = DQuat::IDENTITY;
        let mut errors = Vec::new();
        for k in 0..4000 {
            let t = f64::from(k) * ts;
            let rate = if (2.0..2.1).contains(&t) {
                std::f64::consts::FRAC_PI_2 / 0.1
            } else {
                0.0
            };
            truth *= DQuat::from_rotation_x(rate * ts);
            let gyr = DVec3::new(rate.min(limit), 0.0, 0.0);
            let acc = truth.inverse() * DVec3::new(0.0, 0.0, g);
            f.update(gyr, acc, None);
            let up = |q: DQuat| q * DVec3::Z;
            let est = f.world_from_sensor();
            errors.push(
                up(est.inverse())
                    .angle_between(up(truth.inverse()))
                    .to_degrees(),
            );
        }
        (errors[2200], errors[3100])
    }

    #[test]
    fn a_clipped_turn_is_bridged_once_the_sensor_is_still() {
        let (bridged_soon, bridged_later) = after_a_clipped_turn(true);
        let (left_soon, left_later) = after_a_clipped_turn(false);
        // The ±250 °/s range kept 25° of the 90°.
        assert!(left_soon > 55.0, "{left_soon}°");
        assert!(left_later > 10.0, "{left_later}°");
        assert!(bridged_soon < 0.5, "{bridged_soon}°");
        assert!(bridged_later < 0.5, "{bridged_later}°");
    }
}
