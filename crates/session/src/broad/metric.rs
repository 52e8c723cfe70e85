//! The BROAD orientation error metric (total/heading/inclination); never reads files.

use glam::DQuat;
use serde::Serialize;

use super::BroadError;

/// Error angles of one sample (rad), as defined by BROAD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorAngles {
    /// Rotation angle of the error quaternion, in [0, π].
    pub total_rad: f64,
    /// Part of the error about the vertical (ENU z) axis, in [0, π].
    pub heading_rad: f64,
    /// Part of the error about a horizontal axis, in [0, π].
    pub inclination_rad: f64,
}

/// Root-mean-square errors over the evaluated samples of one trial, in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorRmse {
    /// Total error RMSE (°).
    pub total_deg: f64,
    /// Heading error RMSE (°).
    pub heading_deg: f64,
    /// Inclination error RMSE (°).
    pub inclination_deg: f64,
}

/// Error angles between an estimate and the ground truth (both sensor→ENU): the error
/// quaternion e = q̂ ⊗ q* is formed in the reference frame and split into heading (about ENU z)
/// and inclination. Non-finite input gives NaN angles; never panics. The formulas are BROAD's
/// verbatim (`2·acos(min(·, 1))`), so angles near zero carry the usual acos rounding of about
/// 1e-8 rad.
pub fn error_angles(estimate: DQuat, truth: DQuat) -> ErrorAngles {
    if !(estimate.is_finite() && truth.is_finite()) {
        // f64::min would silently turn NaN into 1 (a "perfect" sample) below.
        return ErrorAngles {
            total_rad: f64::NAN,
            heading_rad: f64::NAN,
            inclination_rad: f64::NAN,
        };
    }
    let e = (estimate.normalize() * truth.normalize().conjugate()).normalize();
    let (w, z) = (e.w.abs(), e.z.abs());
    ErrorAngles {
        total_rad: 2.0 * w.min(1.0).acos(),
        // atan2(|z|, |w|) equals atan(|z|/|w|) and is also defined for w == 0.
        heading_rad: 2.0 * z.atan2(w),
        inclination_rad: 2.0 * (w * w + z * z).sqrt().min(1.0).acos(),
    }
}

/// BROAD per-trial RMSE (°) over samples with `movement == true` and `Some` ground truth.
///
/// Errors if the slices differ in length or no sample is evaluated. Non-finite estimates on
/// evaluated samples make the result NaN (they are not skipped).
pub fn rmse_deg(
    estimates: &[DQuat],
    truth: &[Option<DQuat>],
    movement: &[bool],
) -> Result<ErrorRmse, BroadError> {
    if estimates.len() != truth.len() || movement.len() != truth.len() {
        return Err(BroadError::LengthMismatch {
            estimates: estimates.len(),
            truth: truth.len().min(movement.len()),
        });
    }
    let mut sums = [0.0f64; 3];
    let mut count = 0usize;
    for ((est, tru), &moving) in estimates.iter().zip(truth).zip(movement) {
        let Some(tru) = tru.filter(|q| q.is_finite()) else {
            continue;
        };
        if !moving {
            continue;
        }
        let a = error_angles(*est, tru);
        sums[0] += a.total_rad * a.total_rad;
        sums[1] += a.heading_rad * a.heading_rad;
        sums[2] += a.inclination_rad * a.inclination_rad;
        count += 1;
    }
    if count == 0 {
        return Err(BroadError::NoEvaluatedSamples);
    }
    let rms_deg = |s: f64| (s / count as f64).sqrt().to_degrees();
    Ok(ErrorRmse {
        total_deg: rms_deg(sums[0]),
        heading_deg: rms_deg(sums[1]),
        inclination_deg: rms_deg(sums[2]),
    })
}
