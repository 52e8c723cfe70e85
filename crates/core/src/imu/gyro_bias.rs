//! Gyroscope bias from rest periods: owns rest detection and the mean-gyro bias estimate with its
//! standard error; it never applies the bias, never touches hardware and never panics on input.
//!
//! # Method
//! Every valid sample `(gyr_rad_s, acc_m_s2)` is tested against four rest criteria:
//!
//! 1. **Gyro magnitude** `|gyr| < gyr_rest_max_rad_s` on the *raw* sample (default 0.1 rad/s ≈ 5.7 °/s).
//!    The bias itself is part of the reading, so the limit must sit above the MPU9250 zero-rate
//!    offset tolerance (±5 °/s ≈ 0.087 rad/s) plus noise (≈ 0.004 rad/s per axis per sample at 1 kHz),
//!    while any deliberate hand movement (tens of °/s) exceeds it. Raw samples are used so that the
//!    onset of motion ends the rest run on the very sample where it happens.
//! 2. **Gyro steadiness** `|lp(gyr) − mean_run(gyr)| < gyr_steady_tol_rad_s` (default 0.02 rad/s ≈ 1.1 °/s).
//!    A bias is constant, a slow movement is not; the low-pass (time constant `lowpass_tau_s`,
//!    default 0.05 s) brings the per-axis noise down to ≈ 0.001 rad/s so the tolerance is ≈ 15σ.
//! 3. **Accelerometer steadiness** `|lp(acc) − mean_run(acc)| < acc_steady_tol_m_s2` (default
//!    0.2 m/s², i.e. ≈ 1.2° of tilt or 2 % of g). This catches slow rotations that change the
//!    direction of gravity and any sustained linear acceleration. Low-passed accelerometer noise is
//!    ≈ 0.007 m/s² per axis for MPU9250 (300 µg/√Hz).
//! 4. **Gravity plausibility** `| |lp(acc)| − 9.80665 | < acc_norm_tol_m_s2` (default 1.5 m/s²): the
//!    accelerometer must actually see gravity (wide enough for an uncalibrated accelerometer with a
//!    few per cent of scale error; rejects a stuck or disconnected sensor reading zeros).
//!
//! Consecutive samples that pass form a *rest run*. Whenever the run length reaches a multiple of
//! `window_s` (default 1.5 s), a [`GyroBiasEstimate`] is emitted: the mean raw gyro over the whole
//! run so far (so a longer rest gives a better estimate) and its standard error. A failing sample
//! ends the run; the last estimate stays available through [`GyroBiasEstimator::latest`].
//!
//! The standard error is the larger of the white-noise formula `s/√n` and a batch-means estimate
//! (the run split into blocks of `window_s / 10`), so low-pass filtered (correlated) sensor noise
//! does not make it over-optimistic.
//!
//! Samples with NaN or infinite components are skipped: they neither extend nor end a rest run.

use glam::DVec3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Standard gravity in m/s².
const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

/// Number of batch-means blocks in one rest window.
const BLOCKS_PER_WINDOW: usize = 10;

/// Thresholds of the rest detector. See the module documentation for why each default was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GyroBiasParams {
    /// Length of rest needed for one estimate, in seconds.
    pub window_s: f64,
    /// Largest raw gyro magnitude still counted as rest, in rad/s.
    pub gyr_rest_max_rad_s: f64,
    /// Largest deviation of the low-passed gyro from the rest-run mean, in rad/s.
    pub gyr_steady_tol_rad_s: f64,
    /// Largest deviation of the low-passed accelerometer from the rest-run mean, in m/s².
    pub acc_steady_tol_m_s2: f64,
    /// Largest difference between the low-passed accelerometer magnitude and standard gravity, in m/s².
    pub acc_norm_tol_m_s2: f64,
    /// Time constant of the first-order low-pass used by the steadiness tests, in seconds.
    pub lowpass_tau_s: f64,
}

impl Default for GyroBiasParams {
    fn default() -> Self {
        Self {
            window_s: 1.5,
            gyr_rest_max_rad_s: 0.1,
            gyr_steady_tol_rad_s: 0.02,
            acc_steady_tol_m_s2: 0.2,
            acc_norm_tol_m_s2: 1.5,
            lowpass_tau_s: 0.05,
        }
    }
}

/// Invalid configuration of the estimator.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GyroBiasError {
    /// The sample period is not a finite positive number.
    #[error("sample period must be a finite positive number of seconds, got {sample_period_s}")]
    InvalidSamplePeriod {
        /// The rejected value, in seconds.
        sample_period_s: f64,
    },
    /// A threshold is not a finite positive number.
    #[error("rest-detector parameter `{name}` must be a finite positive number, got {value}")]
    InvalidParameter {
        /// Field name in [`GyroBiasParams`].
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The rest window is shorter than two samples.
    #[error(
        "rest window of {window_s} s holds fewer than 2 samples at a sample period of {sample_period_s} s"
    )]
    WindowTooShort {
        /// Requested window, in seconds.
        window_s: f64,
        /// Sample period, in seconds.
        sample_period_s: f64,
    },
}

/// Gyroscope bias measured over one rest run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GyroBiasEstimate {
    /// Mean gyro reading during rest (subtract it from readings), in rad/s, sensor axes.
    pub bias_rad_s: DVec3,
    /// One-sigma standard error of each bias component (RMS over the three axes), in rad/s.
    pub std_error_rad_s: f64,
    /// Duration of rest the estimate was averaged over, in seconds.
    pub window_s: f64,
}

/// Rest-detector state for UI guidance ("hold the hand still… 0.8 s of 1.5 s").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RestStatus {
    /// Whether the most recent valid sample was at rest.
    pub resting: bool,
    /// Length of the current rest run, in seconds (0 when not resting).
    pub rest_duration_s: f64,
}

/// Online mean and sum of squared deviations (Welford) of 3-vectors, per axis.
#[derive(Debug, Clone, Copy, Default)]
struct VecStats {
    count: usize,
    mean: DVec3,
    m2: DVec3,
}

impl VecStats {
    fn add(&mut self, v: DVec3) {
        self.count += 1;
        let delta = v - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (v - self.mean);
    }

    /// Sample variance per axis; `None` with fewer than two values.
    fn variance(&self) -> Option<DVec3> {
        (self.count >= 2).then(|| self.m2 / (self.count - 1) as f64)
    }
}

/// Accumulators of the current rest run.
#[derive(Debug, Clone, Copy, Default)]
struct RestRun {
    gyr_rad_s: VecStats,
    acc_m_s2: VecStats,
    block_sum_rad_s: DVec3,
    block_len: usize,
    block_means_rad_s: VecStats,
}

/// Detects rest in a gyro + accelerometer stream and estimates the gyro bias from it.
#[derive(Debug, Clone)]
pub struct GyroBiasEstimator {
    params: GyroBiasParams,
    sample_period_s: f64,
    window_samples: usize,
    block_samples: usize,
    lowpass_alpha: f64,
    gyr_lp_rad_s: Option<DVec3>,
    acc_lp_m_s2: Option<DVec3>,
    run: Option<RestRun>,
    latest: Option<GyroBiasEstimate>,
}

impl GyroBiasEstimator {
    /// Creates an estimator for samples arriving every `sample_period_s` seconds.
    pub fn new(params: GyroBiasParams, sample_period_s: f64) -> Result<Self, GyroBiasError> {
        if !(sample_period_s.is_finite() && sample_period_s > 0.0) {
            return Err(GyroBiasError::InvalidSamplePeriod { sample_period_s });
        }
        let checks = [
            ("window_s", params.window_s),
            ("gyr_rest_max_rad_s", params.gyr_rest_max_rad_s),
            ("gyr_steady_tol_rad_s", params.gyr_steady_tol_rad_s),
            ("acc_steady_tol_m_s2", params.acc_steady_tol_m_s2),
            ("acc_norm_tol_m_s2", params.acc_norm_tol_m_s2),
            ("lowpass_tau_s", params.lowpass_tau_s),
        ];
        for (name, value) in checks {
            if !(value.is_finite() && value > 0.0) {
                return Err(GyroBiasError::InvalidParameter { name, value });
            }
        }
        let window_samples_f = (params.window_s / sample_period_s).round();
        if !(window_samples_f >= 2.0 && window_samples_f < usize::MAX as f64) {
            return Err(GyroBiasError::WindowTooShort {
                window_s: params.window_s,
                sample_period_s,
            });
        }
        let window_samples = window_samples_f as usize;
        Ok(Self {
            params,
            sample_period_s,
            window_samples,
            block_samples: (window_samples / BLOCKS_PER_WINDOW).max(1),
            lowpass_alpha: sample_period_s / (params.lowpass_tau_s + sample_period_s),
            gyr_lp_rad_s: None,
            acc_lp_m_s2: None,
            run: None,
            latest: None,
        })
    }

    /// The detector thresholds in use.
    pub fn params(&self) -> &GyroBiasParams {
        &self.params
    }

    /// Feeds one sample. Returns a new estimate when the current rest run has just completed
    /// another `window_s` of rest, otherwise `None`. Non-finite samples are skipped.
    pub fn push(&mut self, gyr_rad_s: DVec3, acc_m_s2: DVec3) -> Option<GyroBiasEstimate> {
        if !(gyr_rad_s.is_finite() && acc_m_s2.is_finite()) {
            return None;
        }
        let alpha = self.lowpass_alpha;
        let gyr_lp = match self.gyr_lp_rad_s {
            Some(prev) => prev + (gyr_rad_s - prev) * alpha,
            None => gyr_rad_s,
        };
        let acc_lp = match self.acc_lp_m_s2 {
            Some(prev) => prev + (acc_m_s2 - prev) * alpha,
            None => acc_m_s2,
        };
        self.gyr_lp_rad_s = Some(gyr_lp);
        self.acc_lp_m_s2 = Some(acc_lp);

        if !self.is_rest_sample(gyr_rad_s, gyr_lp, acc_lp) {
            self.run = None;
            return None;
        }

        let block_samples = self.block_samples;
        let run = self.run.get_or_insert_with(RestRun::default);
        run.gyr_rad_s.add(gyr_rad_s);
        run.acc_m_s2.add(acc_lp);
        run.block_sum_rad_s += gyr_rad_s;
        run.block_len += 1;
        if run.block_len == block_samples {
            run.block_means_rad_s
                .add(run.block_sum_rad_s / block_samples as f64);
            run.block_sum_rad_s = DVec3::ZERO;
            run.block_len = 0;
        }

        let run = *run;
        if !run.gyr_rad_s.count.is_multiple_of(self.window_samples) {
            return None;
        }
        let estimate = self.estimate_from(&run)?;
        self.latest = Some(estimate);
        Some(estimate)
    }

    /// The most recent estimate, if any rest window has completed so far.
    pub fn latest(&self) -> Option<GyroBiasEstimate> {
        self.latest
    }

    /// Whether the sensor is currently at rest and for how long.
    pub fn status(&self) -> RestStatus {
        match &self.run {
            Some(run) => RestStatus {
                resting: true,
                rest_duration_s: run.gyr_rad_s.count as f64 * self.sample_period_s,
            },
            None => RestStatus {
                resting: false,
                rest_duration_s: 0.0,
            },
        }
    }

    fn is_rest_sample(&self, gyr_rad_s: DVec3, gyr_lp_rad_s: DVec3, acc_lp_m_s2: DVec3) -> bool {
        let p = &self.params;
        if gyr_rad_s.length() >= p.gyr_rest_max_rad_s {
            return false;
        }
        if (acc_lp_m_s2.length() - STANDARD_GRAVITY_M_S2).abs() >= p.acc_norm_tol_m_s2 {
            return false;
        }
        match &self.run {
            // A run may only start once the low-pass has caught up with the raw gyro, so the
            // decaying tail of a movement is not taken for rest.
            None => (gyr_lp_rad_s - gyr_rad_s).length() < p.gyr_steady_tol_rad_s,
            Some(run) => {
                (gyr_lp_rad_s - run.gyr_rad_s.mean).length() < p.gyr_steady_tol_rad_s
                    && (acc_lp_m_s2 - run.acc_m_s2.mean).length() < p.acc_steady_tol_m_s2
            }
        }
    }

    fn estimate_from(&self, run: &RestRun) -> Option<GyroBiasEstimate> {
        let n = run.gyr_rad_s.count as f64;
        let white_se2 = run.gyr_rad_s.variance()?.element_sum() / 3.0 / n;
        let batch_se2 = run
            .block_means_rad_s
            .variance()
            .map(|var| var.element_sum() / 3.0 / run.block_means_rad_s.count as f64)
            .unwrap_or(0.0);
        let std_error_rad_s = white_se2.max(batch_se2).sqrt();
        let bias_rad_s = run.gyr_rad_s.mean;
        (bias_rad_s.is_finite() && std_error_rad_s.is_finite()).then_some(GyroBiasEstimate {
            bias_rad_s,
            std_error_rad_s,
            window_s: n * self.sample_period_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use rand_xoshiro::Xoshiro256PlusPlus;

    const FS_HZ: f64 = 1000.0;
    const DT_S: f64 = 1.0 / FS_HZ;
    const TRUE_BIAS_RAD_S: DVec3 = DVec3::new(0.02, -0.01, 0.015);

    /// MPU9250 gyro noise density 0.01 °/s/√Hz, white up to Nyquist: σ = ND·√(fs/2) per axis.
    fn gyr_sigma_rad_s() -> f64 {
        0.01_f64.to_radians() * (FS_HZ / 2.0).sqrt()
    }

    /// MPU9250 accelerometer noise density 300 µg/√Hz.
    fn acc_sigma_m_s2() -> f64 {
        300e-6 * STANDARD_GRAVITY_M_S2 * (FS_HZ / 2.0).sqrt()
    }

    struct Noise {
        rng: Xoshiro256PlusPlus,
        gyr: Normal<f64>,
        acc: Normal<f64>,
    }

    impl Noise {
        fn new(seed: u64) -> Self {
            Self {
                rng: Xoshiro256PlusPlus::seed_from_u64(seed),
                gyr: Normal::new(0.0, gyr_sigma_rad_s()).unwrap(),
                acc: Normal::new(0.0, acc_sigma_m_s2()).unwrap(),
            }
        }
        fn gyr(&mut self) -> DVec3 {
            DVec3::new(
                self.gyr.sample(&mut self.rng),
                self.gyr.sample(&mut self.rng),
                self.gyr.sample(&mut self.rng),
            )
        }
        fn acc(&mut self) -> DVec3 {
            DVec3::new(
                self.acc.sample(&mut self.rng),
                self.acc.sample(&mut self.rng),
                self.acc.sample(&mut self.rng),
            )
        }
    }

    /// Gravity seen by a sensor tilted a little from flat.
    fn resting_gravity_m_s2() -> DVec3 {
        DVec3::new(0.8, -0.5, 9.74).normalize() * STANDARD_GRAVITY_M_S2
    }

    fn estimator() -> GyroBiasEstimator {
        GyroBiasEstimator::new(GyroBiasParams::default(), DT_S).unwrap()
    }

    #[test]
    fn rest_with_known_bias_is_recovered_within_three_standard_errors() {
        let mut est = estimator();
        let mut noise = Noise::new(1);
        let mut estimates = Vec::new();
        for _ in 0..6000 {
            let gyr = TRUE_BIAS_RAD_S + noise.gyr();
            let acc = resting_gravity_m_s2() + noise.acc();
            if let Some(e) = est.push(gyr, acc) {
                estimates.push(e);
            }
        }
        // Windows complete at 1.5, 3.0, 4.5 and 6.0 s of rest.
        assert_eq!(estimates.len(), 4);
        assert!((estimates[0].window_s - 1.5).abs() < 1e-9);
        assert!((estimates[3].window_s - 6.0).abs() < 1e-9);

        let sigma = gyr_sigma_rad_s();
        for e in &estimates {
            let expected_se = sigma / (e.window_s * FS_HZ).sqrt();
            assert!(
                e.std_error_rad_s > 0.8 * expected_se && e.std_error_rad_s < 1.5 * expected_se,
                "std error {} vs expected {}",
                e.std_error_rad_s,
                expected_se
            );
            let err = e.bias_rad_s - TRUE_BIAS_RAD_S;
            assert!(
                err.abs().max_element() < 3.0 * e.std_error_rad_s,
                "error {err:?} vs 3 se {}",
                3.0 * e.std_error_rad_s
            );
        }
        for e in &estimates {
            eprintln!(
                "window {:.1} s: bias error {:?} rad/s, |error| {:.2e}, std error {:.2e}",
                e.window_s,
                e.bias_rad_s - TRUE_BIAS_RAD_S,
                (e.bias_rad_s - TRUE_BIAS_RAD_S).length(),
                e.std_error_rad_s
            );
        }
        let last = est.latest().unwrap();
        assert_eq!(last, estimates[3]);
        let err_norm = (last.bias_rad_s - TRUE_BIAS_RAD_S).length();
        assert!(err_norm < 2e-4, "bias error {err_norm} rad/s");
        // The first 1.5 s window alone is also within 2e-4 rad/s per axis.
        let first_err = (estimates[0].bias_rad_s - TRUE_BIAS_RAD_S)
            .abs()
            .max_element();
        assert!(
            first_err < 2e-4,
            "first-window bias error {first_err} rad/s"
        );
    }

    #[test]
    fn sinusoidal_rotation_never_yields_an_estimate() {
        let mut est = estimator();
        let mut noise = Noise::new(2);
        let axis = DVec3::new(1.0, 0.3, -0.2).normalize();
        let g0 = resting_gravity_m_s2();
        // Rotation rate 1 rad/s amplitude at 0.5 Hz about a fixed body axis.
        let (amp_rad_s, freq_hz) = (1.0, 0.5);
        let w = 2.0 * std::f64::consts::PI * freq_hz;
        for i in 0..20_000 {
            let t = i as f64 * DT_S;
            let rate = amp_rad_s * (w * t).sin();
            let angle = amp_rad_s / w * (1.0 - (w * t).cos());
            // Gravity in the body frame rotates opposite to the body.
            let g_body = glam::DQuat::from_axis_angle(axis, -angle) * g0;
            let gyr = TRUE_BIAS_RAD_S + axis * rate + noise.gyr();
            let acc = g_body + noise.acc();
            assert!(est.push(gyr, acc).is_none(), "estimate at t = {t} s");
        }
        assert!(est.latest().is_none());
    }

    #[test]
    fn slow_rotation_below_gyro_limit_is_rejected_by_steadiness_tests() {
        let mut est = estimator();
        let mut noise = Noise::new(3);
        let axis = DVec3::X;
        let g0 = resting_gravity_m_s2();
        // 0.05 rad/s amplitude: below the 0.1 rad/s magnitude limit, but the hand tilts.
        let (amp_rad_s, freq_hz) = (0.05, 0.2);
        let w = 2.0 * std::f64::consts::PI * freq_hz;
        for i in 0..20_000 {
            let t = i as f64 * DT_S;
            let rate = amp_rad_s * (w * t).sin();
            let angle = amp_rad_s / w * (1.0 - (w * t).cos());
            let g_body = glam::DQuat::from_axis_angle(axis, -angle) * g0;
            let gyr = TRUE_BIAS_RAD_S + axis * rate + noise.gyr();
            let acc = g_body + noise.acc();
            assert!(est.push(gyr, acc).is_none(), "estimate at t = {t} s");
        }
        assert!(est.latest().is_none());
    }

    #[test]
    fn nan_and_infinite_samples_are_skipped_without_breaking_rest() {
        let mut est = estimator();
        let mut noise = Noise::new(4);
        let mut valid = 0usize;
        let mut estimates = Vec::new();
        for i in 0..4000 {
            let (gyr, acc) = match i % 97 {
                0 => (DVec3::new(f64::NAN, 0.0, 0.0), resting_gravity_m_s2()),
                1 => (TRUE_BIAS_RAD_S, DVec3::new(0.0, f64::INFINITY, 9.8)),
                2 => (DVec3::splat(f64::NEG_INFINITY), DVec3::splat(f64::NAN)),
                _ => {
                    valid += 1;
                    (
                        TRUE_BIAS_RAD_S + noise.gyr(),
                        resting_gravity_m_s2() + noise.acc(),
                    )
                }
            };
            if let Some(e) = est.push(gyr, acc) {
                estimates.push(e);
            }
        }
        let status = est.status();
        assert!(status.resting);
        assert!((status.rest_duration_s - valid as f64 * DT_S).abs() < 1e-9);
        assert_eq!(estimates.len(), valid / 1500);
        let last = est.latest().unwrap();
        assert!(last.bias_rad_s.is_finite());
        assert!(
            (last.bias_rad_s - TRUE_BIAS_RAD_S).abs().max_element() < 3.0 * last.std_error_rad_s
        );
    }

    #[test]
    fn status_reports_rest_progress_and_resets_on_motion() {
        let mut est = estimator();
        let mut noise = Noise::new(5);
        assert_eq!(
            est.status(),
            RestStatus {
                resting: false,
                rest_duration_s: 0.0
            }
        );
        for _ in 0..800 {
            est.push(
                TRUE_BIAS_RAD_S + noise.gyr(),
                resting_gravity_m_s2() + noise.acc(),
            );
        }
        let status = est.status();
        assert!(status.resting);
        assert!((status.rest_duration_s - 0.8).abs() < 1e-9);

        // A quick 2 rad/s twitch ends the rest run immediately.
        est.push(DVec3::new(2.0, 0.0, 0.0), resting_gravity_m_s2());
        assert_eq!(est.status().rest_duration_s, 0.0);
        assert!(!est.status().resting);
        assert!(est.latest().is_none());

        // 1.5 s of renewed rest after the twitch gives exactly one estimate.
        let mut n_estimates = 0;
        for _ in 0..1600 {
            if est
                .push(
                    TRUE_BIAS_RAD_S + noise.gyr(),
                    resting_gravity_m_s2() + noise.acc(),
                )
                .is_some()
            {
                n_estimates += 1;
            }
        }
        assert_eq!(n_estimates, 1);
        let e = est.latest().unwrap();
        assert!((e.bias_rad_s - TRUE_BIAS_RAD_S).abs().max_element() < 3.0 * e.std_error_rad_s);
    }

    #[test]
    fn free_fall_or_dead_accelerometer_is_not_rest() {
        let mut est = estimator();
        let mut noise = Noise::new(6);
        for _ in 0..3000 {
            assert!(
                est.push(TRUE_BIAS_RAD_S + noise.gyr(), noise.acc())
                    .is_none()
            );
        }
        assert!(!est.status().resting);
    }

    #[test]
    fn invalid_configuration_is_rejected_with_typed_errors() {
        let p = GyroBiasParams::default();
        assert_eq!(
            GyroBiasEstimator::new(p, 0.0).unwrap_err(),
            GyroBiasError::InvalidSamplePeriod {
                sample_period_s: 0.0
            }
        );
        assert!(matches!(
            GyroBiasEstimator::new(p, f64::NAN),
            Err(GyroBiasError::InvalidSamplePeriod { .. })
        ));
        let bad = GyroBiasParams {
            acc_steady_tol_m_s2: -1.0,
            ..p
        };
        assert_eq!(
            GyroBiasEstimator::new(bad, DT_S).unwrap_err(),
            GyroBiasError::InvalidParameter {
                name: "acc_steady_tol_m_s2",
                value: -1.0
            }
        );
        assert!(matches!(
            GyroBiasEstimator::new(p, 2.0),
            Err(GyroBiasError::WindowTooShort { .. })
        ));
    }
}
