//! Magnetometer hard/soft-iron calibration: owns the ellipsoid fit of a rotation recording, its
//! quality figures and the plain-language verdict; it never records, stores or applies
//! calibrations to a live stream, and never panics on input.
//!
//! # Model
//! A raw reading `raw_ut` of a field of constant strength lies on an ellipsoid
//! `(raw − b)ᵀ Q (raw − b) = 1` with `Q` symmetric positive definite. The calibration is
//!
//! ```text
//! calibrated_ut = matrix * (raw_ut − bias_ut),   matrix = field_ut · Q^{1/2}  (symmetric, SPD)
//! ```
//!
//! which maps the ellipsoid onto a sphere of radius `field_ut`. **`field_ut` is the geometric mean of
//! the ellipsoid's semi-axes**, so `det(matrix) = 1`: the correction is volume preserving and does
//! not depend on how the samples are spread over the ellipsoid. The symmetric square root is used,
//! so the calibration adds no rotation (a rotation between the magnetometer and the accel/gyro
//! axes cannot be seen from magnetometer data alone).
//!
//! # Fit
//! 1. Samples with a non-finite component or a component beyond the AK8963 range
//!    (±[`MAX_ABS_COMPONENT_UT`]) are skipped.
//! 2. The samples are centred on their mean and scaled to unit RMS radius (conditioning).
//! 3. Algebraic least squares for the general quadric
//!    `a x² + b y² + c z² + 2f yz + 2g xz + 2h xy + 2p x + 2q y + 2r z + d = 0`
//!    under `‖(a…d)‖ = 1`: the eigenvector of the smallest eigenvalue of the 10 × 10 scatter matrix.
//!    If the second-smallest eigenvalue is not clearly larger (ratio below [`ILL_POSED_EIGEN_RATIO`]),
//!    several different quadrics explain the data equally well (e.g. readings on one circle when the
//!    hand only turned about one axis) and the fit is refused.
//! 4. Centre `x₀ = −A⁻¹(p, q, r)`, `k = x₀ᵀ A x₀ − d`, `Q = A / k`; `Q` must be positive definite.
//! 5. One robust outlier pass: samples whose radial residual exceeds [`OUTLIER_SIGMAS`] robust
//!    standard deviations (1.4826 · MAD) are dropped and the fit is repeated, provided that drops at
//!    most [`MAX_OUTLIER_FRACTION`] of the samples (more would mean the model, not the samples, is off).
//! 6. Coverage: calibrated directions are binned into [`COVERAGE_CELLS`] nearly equal-area cells
//!    (Voronoi cells of a Fibonacci sphere); below [`MIN_COVERAGE_TO_FIT`] the fit is refused.

use glam::{DMat3, DVec3};
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Fewest valid samples accepted for a fit.
pub const MIN_VALID_SAMPLES: usize = 50;
/// Readings with any component beyond this magnitude are outside the AK8963 range (±4912 µT) and skipped, in µT.
pub const MAX_ABS_COMPONENT_UT: f64 = 4912.0;
/// Number of direction cells used for the coverage figure.
pub const COVERAGE_CELLS: usize = 100;
/// Below this fraction of covered direction cells the fit is refused as ill-posed.
pub const MIN_COVERAGE_TO_FIT: f64 = 0.30;
/// From this fraction of covered direction cells on, coverage is considered good.
pub const GOOD_COVERAGE: f64 = 0.80;
/// Largest RMS residual, as a fraction of the field, for a good calibration (2 %).
pub const MAX_GOOD_RESIDUAL_FRACTION: f64 = 0.02;
/// Plausible strength of the Earth's field after calibration, in µT (the Earth's is 22–67 µT).
pub const PLAUSIBLE_FIELD_UT: (f64, f64) = (20.0, 70.0);
/// Smallest/second-smallest scatter eigenvalue ratio above which the quadric is not unique.
pub const ILL_POSED_EIGEN_RATIO: f64 = 0.25;
/// Residual limit for outliers, in robust standard deviations.
pub const OUTLIER_SIGMAS: f64 = 5.0;
/// Largest fraction of samples that the outlier pass may drop.
pub const MAX_OUTLIER_FRACTION: f64 = 0.10;

/// Hard/soft-iron correction: `calibrated = matrix * (raw − bias_ut)` lies on a sphere of radius `field_ut`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MagCalibration {
    /// Hard-iron offset (ellipsoid centre), in µT, sensor axes.
    pub bias_ut: DVec3,
    /// Soft-iron correction, symmetric positive definite, unit determinant (dimensionless).
    pub matrix: DMat3,
    /// Radius of the calibrated sphere: geometric mean of the raw ellipsoid's semi-axes, in µT.
    pub field_ut: f64,
}

impl MagCalibration {
    /// Applies the calibration to one raw reading (µT in, µT out).
    pub fn apply(&self, raw_ut: DVec3) -> DVec3 {
        self.matrix * (raw_ut - self.bias_ut)
    }

    /// Quality figures of this calibration on a recording (e.g. to check whether a stored
    /// calibration still fits). `None` when the recording has no valid sample.
    pub fn assess(&self, mag_ut: &[DVec3]) -> Option<MagCalibrationQuality> {
        let valid: Vec<DVec3> = mag_ut.iter().copied().filter(is_valid_sample).collect();
        (!valid.is_empty()).then(|| self.quality_on(&valid, 0))
    }

    fn quality_on(&self, samples_ut: &[DVec3], outliers_rejected: usize) -> MagCalibrationQuality {
        let mut coverage = DirectionCoverage::new();
        let mut sum_sq_ut2 = 0.0;
        for &raw in samples_ut {
            let cal = self.apply(raw);
            let residual_ut = cal.length() - self.field_ut;
            sum_sq_ut2 += residual_ut * residual_ut;
            coverage.add(cal);
        }
        let residual_rms_ut = (sum_sq_ut2 / samples_ut.len().max(1) as f64).sqrt();
        MagCalibrationQuality {
            residual_rms_ut,
            residual_rms_fraction: residual_rms_ut / self.field_ut,
            coverage_fraction: coverage.fraction(),
            samples_used: samples_ut.len(),
            outliers_rejected,
        }
    }
}

/// How well a calibration fits its recording.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MagCalibrationQuality {
    /// RMS of `|calibrated| − field_ut` over the samples used, in µT.
    pub residual_rms_ut: f64,
    /// `residual_rms_ut / field_ut` (dimensionless, 0.01 = 1 %).
    pub residual_rms_fraction: f64,
    /// Fraction of the [`COVERAGE_CELLS`] direction cells holding at least one calibrated sample.
    pub coverage_fraction: f64,
    /// Number of samples the final fit used.
    pub samples_used: usize,
    /// Valid samples dropped as outliers before the final fit.
    pub outliers_rejected: usize,
}

impl MagCalibrationQuality {
    /// Verdict from coverage and residual alone (see [`MagCalibrationFit::verdict`] for the full one).
    pub fn verdict(&self) -> MagCalibrationVerdict {
        if self.coverage_fraction < GOOD_COVERAGE {
            MagCalibrationVerdict::NeedMoreRotation {
                coverage_pct: 100.0 * self.coverage_fraction,
            }
        } else if self.residual_rms_fraction > MAX_GOOD_RESIDUAL_FRACTION {
            MagCalibrationVerdict::Noisy {
                residual_pct: 100.0 * self.residual_rms_fraction,
            }
        } else {
            MagCalibrationVerdict::Good
        }
    }
}

/// Plain-language judgement of a calibration, for the therapist.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum MagCalibrationVerdict {
    /// Coverage and residual are both good.
    Good,
    /// Fewer than [`GOOD_COVERAGE`] of the directions were visited.
    NeedMoreRotation {
        /// Covered directions, in per cent.
        coverage_pct: f64,
    },
    /// The residual exceeds [`MAX_GOOD_RESIDUAL_FRACTION`] (disturbances or fast motion).
    Noisy {
        /// RMS residual, in per cent of the field.
        residual_pct: f64,
    },
    /// The calibrated field strength is outside [`PLAUSIBLE_FIELD_UT`] (nearby magnets or iron).
    UnusualField {
        /// Calibrated field strength, in µT.
        field_ut: f64,
    },
}

impl MagCalibrationVerdict {
    /// A sentence telling the user what the result means and what to do.
    pub fn message(&self) -> String {
        match *self {
            Self::Good => "The magnetometer calibration is good.".to_string(),
            Self::NeedMoreRotation { coverage_pct } => format!(
                "Rotate the hand slowly through all directions; so far {coverage_pct:.0}% of \
                 directions are covered."
            ),
            Self::Noisy { residual_pct } => format!(
                "The magnetometer readings are unsteady ({residual_pct:.1}% deviation). Move away \
                 from metal objects, electronics and cables, then record again while rotating \
                 the hand slowly."
            ),
            Self::UnusualField { field_ut } => format!(
                "The measured magnetic field is {field_ut:.0} µT, outside the Earth's usual \
                 {:.0}–{:.0} µT. Move away from magnets, metal furniture and electronics, then \
                 record again.",
                PLAUSIBLE_FIELD_UT.0, PLAUSIBLE_FIELD_UT.1
            ),
        }
    }
}

/// A successful fit with its quality figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MagCalibrationFit {
    /// The correction.
    pub calibration: MagCalibration,
    /// Quality of the correction on the recording it was fitted to.
    pub quality: MagCalibrationQuality,
}

impl MagCalibrationFit {
    /// Full verdict: coverage first, then residual, then plausibility of the field strength.
    pub fn verdict(&self) -> MagCalibrationVerdict {
        match self.quality.verdict() {
            MagCalibrationVerdict::Good => {
                let field_ut = self.calibration.field_ut;
                if field_ut < PLAUSIBLE_FIELD_UT.0 || field_ut > PLAUSIBLE_FIELD_UT.1 {
                    MagCalibrationVerdict::UnusualField { field_ut }
                } else {
                    MagCalibrationVerdict::Good
                }
            }
            other => other,
        }
    }
}

/// Why a recording could not be turned into a calibration.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MagCalibrationError {
    /// Not enough finite, in-range samples.
    #[error(
        "only {valid} valid magnetometer samples (at least {required} needed); record longer \
         while rotating the hand slowly through all directions"
    )]
    TooFewSamples {
        /// Valid samples found.
        valid: usize,
        /// Samples needed.
        required: usize,
    },
    /// The data do not single out one quadric surface.
    #[error(
        "the readings do not determine a calibration (they lie nearly on one circle or plane, \
         e.g. the hand turned about one axis only); rotate the hand through all directions"
    )]
    IllPosed,
    /// The best-fitting quadric is not an ellipsoid.
    #[error(
        "the readings do not form an ellipsoid (too few directions or a strong magnetic \
         disturbance); rotate the hand through all directions, away from metal and electronics"
    )]
    NotEllipsoid,
    /// Too few directions were visited for a trustworthy fit.
    #[error(
        "only {coverage_pct:.0}% of orientations covered (at least {required_pct:.0}% needed); \
         rotate the hand through all directions"
    )]
    InsufficientCoverage {
        /// Covered directions, in per cent.
        coverage_pct: f64,
        /// Needed directions, in per cent.
        required_pct: f64,
    },
}

/// Fits a hard/soft-iron calibration to a recording taken while rotating the sensor.
pub fn fit_mag_calibration(mag_ut: &[DVec3]) -> Result<MagCalibrationFit, MagCalibrationError> {
    let valid: Vec<DVec3> = mag_ut.iter().copied().filter(is_valid_sample).collect();
    if valid.len() < MIN_VALID_SAMPLES {
        return Err(MagCalibrationError::TooFewSamples {
            valid: valid.len(),
            required: MIN_VALID_SAMPLES,
        });
    }
    let first = fit_ellipsoid(&valid)?;

    let residuals_ut: Vec<f64> = valid
        .iter()
        .map(|&raw| first.apply(raw).length() - first.field_ut)
        .collect();
    let limit_ut = (OUTLIER_SIGMAS * robust_sigma(&residuals_ut)).max(1e-3 * first.field_ut);
    let inliers: Vec<DVec3> = valid
        .iter()
        .zip(&residuals_ut)
        .filter(|(_, r)| r.abs() <= limit_ut)
        .map(|(&raw, _)| raw)
        .collect();
    let dropped = valid.len() - inliers.len();
    let max_dropped = (MAX_OUTLIER_FRACTION * valid.len() as f64) as usize;

    let (calibration, used, outliers_rejected) =
        if dropped > 0 && dropped <= max_dropped && inliers.len() >= MIN_VALID_SAMPLES {
            (fit_ellipsoid(&inliers)?, inliers, dropped)
        } else {
            (first, valid, 0)
        };

    let quality = calibration.quality_on(&used, outliers_rejected);
    if quality.coverage_fraction < MIN_COVERAGE_TO_FIT {
        return Err(MagCalibrationError::InsufficientCoverage {
            coverage_pct: 100.0 * quality.coverage_fraction,
            required_pct: 100.0 * MIN_COVERAGE_TO_FIT,
        });
    }
    Ok(MagCalibrationFit {
        calibration,
        quality,
    })
}

/// Incremental direction-coverage counter over [`COVERAGE_CELLS`] nearly equal-area cells
/// (Voronoi cells of a Fibonacci sphere). Usable live, e.g. with a previous calibration applied.
#[derive(Debug, Clone)]
pub struct DirectionCoverage {
    centres: Vec<DVec3>,
    hit: Vec<bool>,
}

impl Default for DirectionCoverage {
    fn default() -> Self {
        Self::new()
    }
}

impl DirectionCoverage {
    /// An empty counter.
    pub fn new() -> Self {
        let golden_angle_rad = std::f64::consts::PI * (3.0 - 5.0_f64.sqrt());
        let n = COVERAGE_CELLS as f64;
        let centres = (0..COVERAGE_CELLS)
            .map(|i| {
                let z = 1.0 - (2.0 * i as f64 + 1.0) / n;
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = golden_angle_rad * i as f64;
                DVec3::new(r * phi.cos(), r * phi.sin(), z)
            })
            .collect();
        Self {
            centres,
            hit: vec![false; COVERAGE_CELLS],
        }
    }

    /// Marks the cell of `direction` (any length > 0). Returns `false` for a zero or non-finite vector.
    pub fn add(&mut self, direction: DVec3) -> bool {
        let Some(unit) = direction.try_normalize() else {
            return false;
        };
        let mut best = (0, f64::NEG_INFINITY);
        for (i, c) in self.centres.iter().enumerate() {
            let dot = c.dot(unit);
            if dot > best.1 {
                best = (i, dot);
            }
        }
        if let Some(cell) = self.hit.get_mut(best.0) {
            *cell = true;
        }
        true
    }

    /// Number of cells with at least one direction.
    pub fn covered_cells(&self) -> usize {
        self.hit.iter().filter(|&&h| h).count()
    }

    /// Fraction of cells with at least one direction, 0…1.
    pub fn fraction(&self) -> f64 {
        self.covered_cells() as f64 / COVERAGE_CELLS as f64
    }

    /// Each cell's centre (a unit vector) and whether it holds a direction, for drawing the sphere.
    pub fn cells(&self) -> impl Iterator<Item = (DVec3, bool)> + '_ {
        self.centres.iter().copied().zip(self.hit.iter().copied())
    }
}

/// The most recent samples a live calibration fits (two minutes at the magnetometer's 100 Hz): a
/// clinician who turned the hand badly at first can go on turning instead of starting again.
pub const LIVE_WINDOW_SAMPLES: usize = 12_000;
/// New samples between two fits of a live calibration (two seconds at 100 Hz).
pub const LIVE_REFIT_EVERY: usize = 200;

/// A magnetometer calibration taken live, one IMU: samples as they arrive (already corrected by
/// the calibration in use), refitted every [`LIVE_REFIT_EVERY`] samples over the latest
/// [`LIVE_WINDOW_SAMPLES`], with the directions covered so far.
#[derive(Debug, Clone, Default)]
pub struct LiveMagCalibration {
    samples: std::collections::VecDeque<DVec3>,
    since_fit: usize,
    fit: Option<Result<MagCalibrationFit, MagCalibrationError>>,
    /// The latest fit that succeeded: the directions covered are the window's readings corrected
    /// by it (by nothing before the first).
    good: Option<MagCalibration>,
    coverage: DirectionCoverage,
}

/// What a live calibration has come to so far, in the clinician's terms.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveMagProgress {
    /// Samples in the window.
    pub samples: usize,
    /// Fraction of directions covered (by the latest fit's corrected field, before a fit by the
    /// readings as they come), 0…1.
    pub coverage_fraction: f64,
    /// The sphere's cells: centre (unit vector, sensor axes) and whether covered.
    pub cells: Vec<(DVec3, bool)>,
    /// The latest fit, when one succeeded.
    pub fit: Option<MagCalibrationFit>,
    /// The verdict ([`MagCalibrationVerdict::Good`] only with a fit).
    pub verdict: MagCalibrationVerdict,
    /// What to do, in words.
    pub message: String,
}

impl LiveMagProgress {
    /// Whether the calibration is good enough to keep.
    pub fn is_good(&self) -> bool {
        self.fit.is_some() && self.verdict == MagCalibrationVerdict::Good
    }
}

impl LiveMagCalibration {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one magnetometer sample (µT, sensor axes); invalid ones are skipped.
    pub fn push(&mut self, mag_ut: DVec3) {
        if !is_valid_sample(&mag_ut) {
            return;
        }
        if self.samples.len() == LIVE_WINDOW_SAMPLES {
            self.samples.pop_front();
        }
        self.samples.push_back(mag_ut);
        self.coverage.add(self.corrected(mag_ut));
        self.since_fit += 1;
        if self.since_fit >= LIVE_REFIT_EVERY {
            self.refit();
        }
    }

    /// Fits the window now (also done by [`push`](Self::push) every [`LIVE_REFIT_EVERY`] samples).
    pub fn refit(&mut self) {
        self.since_fit = 0;
        if self.samples.len() < MIN_VALID_SAMPLES {
            return;
        }
        let fit = fit_mag_calibration(self.samples.make_contiguous());
        if let Ok(f) = &fit {
            self.good = Some(f.calibration);
        }
        self.fit = Some(fit);
        // The window's directions only: samples that left it no longer count.
        let mut coverage = DirectionCoverage::new();
        for &s in &self.samples {
            coverage.add(self.corrected(s));
        }
        self.coverage = coverage;
    }

    /// A reading as the latest good fit corrects it.
    fn corrected(&self, mag_ut: DVec3) -> DVec3 {
        self.good.map_or(mag_ut, |c| c.apply(mag_ut))
    }

    /// Where the calibration stands.
    pub fn progress(&self) -> LiveMagProgress {
        let coverage_fraction = self.coverage.fraction();
        let rotate = MagCalibrationVerdict::NeedMoreRotation {
            coverage_pct: 100.0 * coverage_fraction,
        };
        // Until a fit succeeds, every reason (too few samples, one plane, too few directions)
        // asks for the same thing: more turning.
        let (fit, verdict, message) = match &self.fit {
            Some(Ok(f)) => (Some(*f), f.verdict(), f.verdict().message()),
            Some(Err(_)) | None => (None, rotate, rotate.message()),
        };
        LiveMagProgress {
            samples: self.samples.len(),
            coverage_fraction,
            cells: self.coverage.cells().collect(),
            fit,
            verdict,
            message,
        }
    }
}

fn is_valid_sample(v: &DVec3) -> bool {
    v.is_finite() && v.abs().max_element() <= MAX_ABS_COMPONENT_UT
}

/// 1.4826 × median absolute deviation from the median: a standard deviation robust to outliers.
fn robust_sigma(values: &[f64]) -> f64 {
    fn median(sorted: &[f64]) -> f64 {
        match sorted.len() {
            0 => 0.0,
            n if n % 2 == 1 => sorted[n / 2],
            n => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
        }
    }
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let med = median(&v);
    let mut dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
    dev.sort_by(f64::total_cmp);
    1.4826 * median(&dev)
}

/// Algebraic ellipsoid fit of valid samples (at least [`MIN_VALID_SAMPLES`]).
fn fit_ellipsoid(samples_ut: &[DVec3]) -> Result<MagCalibration, MagCalibrationError> {
    let n = samples_ut.len() as f64;
    let mean_ut = samples_ut.iter().copied().sum::<DVec3>() / n;
    let scale_ut = (samples_ut
        .iter()
        .map(|&s| (s - mean_ut).length_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    if !(scale_ut.is_finite() && scale_ut > 1e-9 * (1.0 + mean_ut.length())) {
        return Err(MagCalibrationError::IllPosed);
    }

    let mut scatter = SMatrix::<f64, 10, 10>::zeros();
    for &s in samples_ut {
        let p = (s - mean_ut) / scale_ut;
        let row = SVector::<f64, 10>::from_column_slice(&[
            p.x * p.x,
            p.y * p.y,
            p.z * p.z,
            2.0 * p.y * p.z,
            2.0 * p.x * p.z,
            2.0 * p.x * p.y,
            2.0 * p.x,
            2.0 * p.y,
            2.0 * p.z,
            1.0,
        ]);
        scatter.ger(1.0, &row, &row, 1.0);
    }
    let eig = SymmetricEigen::new(scatter);
    let mut order: Vec<usize> = (0..10).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let (lambda_min, lambda_second, lambda_max) = (
        eig.eigenvalues[order[0]],
        eig.eigenvalues[order[1]],
        eig.eigenvalues[order[9]],
    );
    if !(lambda_max.is_finite() && lambda_max > 0.0)
        || lambda_second <= 1e-12 * lambda_max
        || lambda_min.max(0.0) > ILL_POSED_EIGEN_RATIO * lambda_second
    {
        return Err(MagCalibrationError::IllPosed);
    }
    let v = eig.eigenvectors.column(order[0]);

    let a = DMat3::from_cols(
        DVec3::new(v[0], v[5], v[4]),
        DVec3::new(v[5], v[1], v[3]),
        DVec3::new(v[4], v[3], v[2]),
    );
    let linear = DVec3::new(v[6], v[7], v[8]);
    let constant = v[9];
    let a_norm = a.to_cols_array().iter().map(|x| x * x).sum::<f64>().sqrt();
    // Written so that a NaN determinant also counts as singular.
    let a_invertible = a.determinant().abs() > 1e-12 * a_norm.powi(3);
    if !a_invertible {
        return Err(MagCalibrationError::NotEllipsoid);
    }
    let centre = -(a.inverse() * linear);
    let k = centre.dot(a * centre) - constant;
    if !(k.is_finite() && k.abs() > 1e-12 * a_norm) {
        return Err(MagCalibrationError::NotEllipsoid);
    }
    // Shape matrix in scaled coordinates, then in µT: (raw − b)ᵀ Q (raw − b) = 1.
    let q_scaled = a * (1.0 / k);
    let q_eig = SymmetricEigen::new(Matrix3::from_column_slice(&q_scaled.to_cols_array()));
    let lambda_scaled = q_eig.eigenvalues;
    let lambda_max_q = lambda_scaled.max();
    if !(lambda_max_q.is_finite() && lambda_scaled.min() > 1e-6 * lambda_max_q) {
        return Err(MagCalibrationError::NotEllipsoid);
    }
    let lambda_ut = lambda_scaled / (scale_ut * scale_ut);
    // Geometric mean of the semi-axes 1/√λᵢ.
    let field_ut = (lambda_ut[0] * lambda_ut[1] * lambda_ut[2]).powf(-1.0 / 6.0);
    let sqrt_q = q_eig.eigenvectors
        * Matrix3::from_diagonal(&lambda_ut.map(f64::sqrt))
        * q_eig.eigenvectors.transpose();
    let m = DMat3::from_cols_slice(sqrt_q.as_slice()) * field_ut;
    let matrix = (m + m.transpose()) * 0.5;
    let bias_ut = mean_ut + centre * scale_ut;

    if !(bias_ut.is_finite() && matrix.is_finite() && field_ut.is_finite() && field_ut > 0.0) {
        return Err(MagCalibrationError::NotEllipsoid);
    }
    Ok(MagCalibration {
        bias_ut,
        matrix,
        field_ut,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal, StandardNormal};
    use rand_xoshiro::Xoshiro256PlusPlus;

    const FIELD_UT: f64 = 49.8;
    const HARD_IRON_UT: DVec3 = DVec3::new(12.0, -7.0, 20.0);
    const NOISE_UT: f64 = 0.3;

    /// Symmetric soft-iron distortion with eigenvalues 0.85, 1.0, 1.15 along tilted axes.
    fn soft_iron() -> DMat3 {
        let r = DMat3::from_quat(DQuat::from_euler(glam::EulerRot::ZYX, 0.7, -0.4, 0.3));
        r * DMat3::from_diagonal(DVec3::new(0.85, 1.0, 1.15)) * r.transpose()
    }

    fn random_unit(rng: &mut Xoshiro256PlusPlus) -> DVec3 {
        loop {
            let v = DVec3::new(
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
                rng.sample(StandardNormal),
            );
            if let Some(u) = v.try_normalize() {
                return u;
            }
        }
    }

    /// Raw readings for true body-frame field directions `dirs`.
    fn distort(
        dirs: impl IntoIterator<Item = DVec3>,
        noise_ut: f64,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<DVec3> {
        let noise = Normal::new(0.0, noise_ut).unwrap();
        let s = soft_iron();
        dirs.into_iter()
            .map(|u| {
                let n = DVec3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng));
                s * (u * FIELD_UT) + HARD_IRON_UT + n
            })
            .collect()
    }

    fn full_rotation_recording(seed: u64, count: usize, noise_ut: f64) -> Vec<DVec3> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let dirs: Vec<DVec3> = (0..count).map(|_| random_unit(&mut rng)).collect();
        distort(dirs, noise_ut, &mut rng)
    }

    fn calibrated_magnitude_stats(cal: &MagCalibration, raw: &[DVec3]) -> (f64, f64) {
        let mags: Vec<f64> = raw.iter().map(|&r| cal.apply(r).length()).collect();
        let mean = mags.iter().sum::<f64>() / mags.len() as f64;
        let var = mags.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (mags.len() - 1) as f64;
        (mean, var.sqrt())
    }

    fn is_symmetric_positive_definite(m: DMat3) -> bool {
        let sym = (m - m.transpose())
            .to_cols_array()
            .iter()
            .all(|x| x.abs() < 1e-12);
        let e = SymmetricEigen::new(Matrix3::from_column_slice(&m.to_cols_array())).eigenvalues;
        sym && e.min() > 0.0
    }

    #[test]
    fn a_live_calibration_turns_good_as_the_directions_fill_and_finds_the_hard_iron() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        // First a slow turn about one axis only: readings on one circle.
        let circle: Vec<DVec3> = (0..600)
            .map(|k| {
                let a = k as f64 * 0.01;
                DVec3::new(a.cos(), a.sin(), 0.3).normalize()
            })
            .collect();
        let mut live = LiveMagCalibration::new();
        for raw in distort(circle, NOISE_UT, &mut rng) {
            live.push(raw);
        }
        let p = live.progress();
        assert_eq!(p.samples, 600);
        assert!(!p.is_good(), "one circle is never good: {}", p.message);
        assert!(p.coverage_fraction < 0.5, "{}", p.coverage_fraction);
        assert_eq!(p.cells.len(), COVERAGE_CELLS);
        // Then through all directions: good, with the hard iron found.
        let dirs: Vec<DVec3> = (0..3000).map(|_| random_unit(&mut rng)).collect();
        for raw in distort(dirs, NOISE_UT, &mut rng) {
            live.push(raw);
        }
        let p = live.progress();
        assert!(p.is_good(), "{}", p.message);
        assert!(p.coverage_fraction >= GOOD_COVERAGE);
        let fit = p.fit.unwrap();
        let err = (fit.calibration.bias_ut - HARD_IRON_UT).length();
        assert!(err < 0.3, "hard iron off by {err} µT");
        assert_eq!(
            p.cells.iter().filter(|(_, hit)| *hit).count() as f64 / COVERAGE_CELLS as f64,
            p.coverage_fraction
        );
        // The window keeps the latest samples only, and the sphere shows what it holds.
        for _ in 0..LIVE_WINDOW_SAMPLES {
            live.push(DVec3::new(30.0, 0.0, 0.0));
        }
        live.push(DVec3::NAN);
        let p = live.progress();
        assert_eq!(p.samples, LIVE_WINDOW_SAMPLES);
        assert!(!p.is_good());
        assert!(p.coverage_fraction <= 0.02, "{}", p.coverage_fraction);
    }

    #[test]
    fn a_fit_on_corrected_readings_composes_with_the_calibration_that_corrected_them() {
        let raw = full_rotation_recording(3, 2000, 0.0);
        // A stale calibration (half the hard iron known) corrects the readings first.
        let stale = crate::imu::AffineCalibration {
            bias: HARD_IRON_UT * 0.5,
            matrix: DMat3::from_diagonal(DVec3::new(1.05, 0.97, 1.0)),
        };
        let corrected: Vec<DVec3> = raw.iter().map(|&r| stale.apply(r)).collect();
        let fit = fit_mag_calibration(&corrected).unwrap();
        let composed = stale.followed_by(&fit.calibration).unwrap();
        let (mean, sd) = calibrated_magnitude_stats(
            &MagCalibration {
                bias_ut: composed.bias,
                matrix: composed.matrix,
                field_ut: fit.calibration.field_ut,
            },
            &raw,
        );
        assert!(sd / mean < 1e-6, "{sd} µT spread on {mean} µT");
        assert!((composed.bias - HARD_IRON_UT).length() < 1e-6);
    }

    #[test]
    fn full_rotation_recovers_hard_and_soft_iron() {
        let raw = full_rotation_recording(10, 3000, NOISE_UT);
        let fit = fit_mag_calibration(&raw).unwrap();
        let cal = fit.calibration;
        let bias_err_ut = (cal.bias_ut - HARD_IRON_UT).length();
        let (mean_ut, std_ut) = calibrated_magnitude_stats(&cal, &raw);
        // Ideal correction: c · S⁻¹ with c = det(S)^{1/3}, giving unit determinant.
        let s = soft_iron();
        let c = s.determinant().cbrt();
        let ideal = s.inverse() * c;
        let matrix_err = (cal.matrix - ideal)
            .to_cols_array()
            .iter()
            .fold(0.0_f64, |m, x| m.max(x.abs()));
        eprintln!(
            "full rotation: bias error {bias_err_ut:.3} µT, field {:.3} µT (expected {:.3}), \
             |cal| mean {mean_ut:.3} std {std_ut:.3} µT ({:.3}%), matrix max error {matrix_err:.4}, \
             quality {:?}",
            cal.field_ut,
            FIELD_UT * c,
            100.0 * std_ut / FIELD_UT,
            fit.quality
        );
        assert!(bias_err_ut < 0.5, "bias error {bias_err_ut} µT");
        assert!(std_ut < 0.01 * FIELD_UT, "magnitude std {std_ut} µT");
        assert!((cal.field_ut - FIELD_UT * c).abs() < 0.5);
        assert!((mean_ut - cal.field_ut).abs() < 0.1);
        assert!(matrix_err < 0.01, "matrix error {matrix_err}");
        assert!(is_symmetric_positive_definite(cal.matrix));
        assert!((cal.matrix.determinant() - 1.0).abs() < 1e-9);
        assert!(fit.quality.coverage_fraction > 0.9);
        assert!(fit.quality.residual_rms_ut < 0.5);
        assert_eq!(fit.quality.samples_used, 3000);
        assert_eq!(fit.verdict(), MagCalibrationVerdict::Good);
    }

    #[test]
    fn rotation_about_one_axis_is_refused_or_asks_for_more_rotation() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        // Earth field with 65° inclination; the hand turns about the body z axis only.
        let inclination = 65.0_f64.to_radians();
        let earth = DVec3::new(inclination.cos(), 0.0, -inclination.sin());
        let dirs: Vec<DVec3> = (0..2000)
            .map(|i| {
                let yaw = i as f64 / 2000.0 * 4.0 * std::f64::consts::PI;
                DQuat::from_rotation_z(-yaw) * earth
            })
            .collect();
        let raw = distort(dirs, NOISE_UT, &mut rng);
        let result = fit_mag_calibration(&raw);
        eprintln!("one-axis rotation: {result:?}");
        match result {
            Err(
                MagCalibrationError::IllPosed
                | MagCalibrationError::NotEllipsoid
                | MagCalibrationError::InsufficientCoverage { .. },
            ) => {}
            Ok(fit) => assert!(matches!(
                fit.verdict(),
                MagCalibrationVerdict::NeedMoreRotation { .. }
            )),
            Err(other) => panic!("unexpected error {other}"),
        }
    }

    #[test]
    fn narrow_cone_of_directions_is_refused_with_low_coverage() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
        // Directions within 30° of one axis: a small wobble of the hand.
        let axis = DVec3::new(0.3, 0.5, -0.8).normalize();
        let cos_limit = 30.0_f64.to_radians().cos();
        let dirs: Vec<DVec3> = std::iter::repeat_with(|| random_unit(&mut rng))
            .filter(|u| u.dot(axis) > cos_limit)
            .take(2000)
            .collect();
        let raw = distort(dirs, NOISE_UT, &mut rng);
        let result = fit_mag_calibration(&raw);
        eprintln!("30° cone: {result:?}");
        match result {
            Err(MagCalibrationError::InsufficientCoverage { coverage_pct, .. }) => {
                assert!(coverage_pct < 30.0);
            }
            Err(MagCalibrationError::IllPosed | MagCalibrationError::NotEllipsoid) => {}
            Ok(fit) => assert!(matches!(
                fit.verdict(),
                MagCalibrationVerdict::NeedMoreRotation { .. }
            )),
            Err(other) => panic!("unexpected error {other}"),
        }
    }

    #[test]
    fn hemisphere_recording_fits_but_asks_for_more_rotation() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(13);
        let axis = DVec3::new(-0.2, 0.9, 0.4).normalize();
        let dirs: Vec<DVec3> = std::iter::repeat_with(|| random_unit(&mut rng))
            .filter(|u| u.dot(axis) > 0.0)
            .take(2000)
            .collect();
        let raw = distort(dirs, NOISE_UT, &mut rng);
        let fit = fit_mag_calibration(&raw).unwrap();
        let coverage_pct = 100.0 * fit.quality.coverage_fraction;
        eprintln!(
            "hemisphere: bias error {:.3} µT, quality {:?}, verdict {:?}",
            (fit.calibration.bias_ut - HARD_IRON_UT).length(),
            fit.quality,
            fit.verdict()
        );
        assert!(
            (40.0..65.0).contains(&coverage_pct),
            "coverage {coverage_pct}%"
        );
        let verdict = fit.verdict();
        assert_eq!(
            verdict,
            MagCalibrationVerdict::NeedMoreRotation { coverage_pct }
        );
        let msg = verdict.message();
        assert!(msg.starts_with("Rotate the hand slowly through all directions; so far"));
        assert!(msg.contains(&format!("{coverage_pct:.0}% of directions are covered")));
        assert!((fit.calibration.bias_ut - HARD_IRON_UT).length() < 2.0);
    }

    #[test]
    fn nan_infinite_and_out_of_range_samples_are_skipped() {
        let clean = full_rotation_recording(14, 1000, NOISE_UT);
        let mut dirty = Vec::new();
        for (i, &s) in clean.iter().enumerate() {
            dirty.push(s);
            match i % 10 {
                0 => dirty.push(DVec3::new(f64::NAN, s.y, s.z)),
                3 => dirty.push(DVec3::splat(f64::INFINITY)),
                7 => dirty.push(DVec3::new(0.0, -1.0e5, 0.0)),
                _ => {}
            }
        }
        let from_clean = fit_mag_calibration(&clean).unwrap();
        let from_dirty = fit_mag_calibration(&dirty).unwrap();
        assert_eq!(from_dirty, from_clean);
        assert_eq!(from_dirty.quality.samples_used, 1000);
        assert!((from_dirty.calibration.bias_ut - HARD_IRON_UT).length() < 0.5);
    }

    #[test]
    fn too_few_valid_samples_are_refused() {
        let mut raw = full_rotation_recording(15, 49, NOISE_UT);
        raw.extend(std::iter::repeat_n(DVec3::splat(f64::NAN), 100));
        let err = fit_mag_calibration(&raw).unwrap_err();
        assert_eq!(
            err,
            MagCalibrationError::TooFewSamples {
                valid: 49,
                required: 50
            }
        );
        assert!(
            err.to_string()
                .starts_with("only 49 valid magnetometer samples")
        );
        assert_eq!(
            fit_mag_calibration(&[]).unwrap_err(),
            MagCalibrationError::TooFewSamples {
                valid: 0,
                required: 50
            }
        );
    }

    #[test]
    fn identical_samples_are_ill_posed() {
        let raw = vec![DVec3::new(10.0, 20.0, 30.0); 500];
        assert_eq!(
            fit_mag_calibration(&raw).unwrap_err(),
            MagCalibrationError::IllPosed
        );
    }

    #[test]
    fn spikes_are_rejected_as_outliers() {
        let mut raw = full_rotation_recording(16, 3000, NOISE_UT);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
        for _ in 0..60 {
            let i = rng.random_range(0..raw.len());
            raw[i] += random_unit(&mut rng) * 40.0;
        }
        let fit = fit_mag_calibration(&raw).unwrap();
        let bias_err_ut = (fit.calibration.bias_ut - HARD_IRON_UT).length();
        eprintln!(
            "spikes: bias error {bias_err_ut:.3} µT, quality {:?}",
            fit.quality
        );
        assert!(fit.quality.outliers_rejected >= 55);
        assert!(bias_err_ut < 0.5, "bias error {bias_err_ut} µT");
        assert_eq!(fit.verdict(), MagCalibrationVerdict::Good);
    }

    #[test]
    fn strong_noise_gives_noisy_verdict() {
        let raw = full_rotation_recording(18, 3000, 2.5);
        let fit = fit_mag_calibration(&raw).unwrap();
        let verdict = fit.verdict();
        eprintln!(
            "noise 2.5 µT: quality {:?}, verdict {verdict:?}",
            fit.quality
        );
        let MagCalibrationVerdict::Noisy { residual_pct } = verdict else {
            panic!("expected Noisy, got {verdict:?}");
        };
        assert!(residual_pct > 4.0 && residual_pct < 6.0, "{residual_pct}");
        assert!(verdict.message().contains("unsteady"));
    }

    #[test]
    fn implausible_field_strength_is_flagged() {
        let raw: Vec<DVec3> = full_rotation_recording(19, 2000, NOISE_UT)
            .into_iter()
            .map(|s| s * 2.0)
            .collect();
        let fit = fit_mag_calibration(&raw).unwrap();
        let MagCalibrationVerdict::UnusualField { field_ut } = fit.verdict() else {
            panic!("expected UnusualField, got {:?}", fit.verdict());
        };
        assert!((field_ut - 2.0 * FIELD_UT * soft_iron().determinant().cbrt()).abs() < 1.0);
    }

    #[test]
    fn stored_calibration_assesses_a_new_recording() {
        let fit = fit_mag_calibration(&full_rotation_recording(20, 2000, NOISE_UT)).unwrap();
        let later = full_rotation_recording(21, 2000, NOISE_UT);
        let q = fit.calibration.assess(&later).unwrap();
        assert_eq!(q.samples_used, 2000);
        assert!(q.residual_rms_fraction < 0.01);
        assert!(q.coverage_fraction > 0.9);
        assert!(fit.calibration.assess(&[DVec3::NAN]).is_none());
    }

    #[test]
    fn coverage_grid_cells_are_roughly_equal_area() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(22);
        let cov = DirectionCoverage::new();
        let mut counts = [0usize; COVERAGE_CELLS];
        let n = 200_000;
        for _ in 0..n {
            let u = random_unit(&mut rng);
            let (best, _) = cov
                .centres
                .iter()
                .enumerate()
                .map(|(i, c)| (i, c.dot(u)))
                .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
            counts[best] += 1;
        }
        let expected = n as f64 / COVERAGE_CELLS as f64;
        let (min, max) = (
            *counts.iter().min().unwrap() as f64 / expected,
            *counts.iter().max().unwrap() as f64 / expected,
        );
        eprintln!("cell area ratio min {min:.3} max {max:.3}");
        assert!(min > 0.8 && max < 1.2, "cell areas {min}..{max}");

        let mut c = DirectionCoverage::new();
        assert!(!c.add(DVec3::ZERO));
        assert!(!c.add(DVec3::NAN));
        assert!(c.add(DVec3::Z * 3.0));
        assert_eq!(c.covered_cells(), 1);
        assert!((c.fraction() - 0.01).abs() < 1e-12);
    }
}
