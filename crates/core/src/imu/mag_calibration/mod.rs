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

mod coverage;
mod live;
#[cfg(test)]
mod tests;

use glam::{DMat3, DVec3};
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use coverage::DirectionCoverage;
pub use live::{LIVE_REFIT_EVERY, LIVE_WINDOW_SAMPLES, LiveMagCalibration, LiveMagProgress};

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
