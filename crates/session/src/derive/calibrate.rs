//! Calibrations made from a recorded session (`handmocap calibrate`): the gyroscope bias left after a
//! unit's stored calibration, from the hand resting, and the magnetometer's hard and soft iron, from a
//! recording in which the hand or strip was turned through all directions. Each result is a new stored
//! calibration for the IMU (the session's one corrected), ready for the local calibration store.
//! Computation is `handmocap_core::imu`'s; this file only feeds it a session and composes the result
//! with what the unit had.

use std::path::{Path, PathBuf};

use glam::DVec3;

use handmocap_core::imu::{
    AccGyrSample, GyroBiasEstimator, GyroBiasParams, ImuCalibrationSet, MagCalibrationFit,
    MagCalibrationVerdict, fit_mag_calibration,
};
use handmocap_protocol::{ImuCalibration, ImuId, UnitInfo};

use super::reprocess::{CalibratedSamples, ReprocessError};
use super::spill::Spill;
use crate::recording::calibration_store::{CalibrationStore, StoreError};
use crate::recording::session::SessionMeta;

/// Which calibration to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Routine {
    /// Gyroscope bias from the longest rest (at least 1.5 s of the hand still).
    GyroBias,
    /// Magnetometer hard/soft iron from a rotation recording.
    Magnetometer,
}

/// What one IMU's calibration came to.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuCalibrated {
    pub imu: ImuId,
    /// The IMU's stored calibration with the correction applied.
    pub calibration: ImuCalibration,
    /// The correction in words, with its figures ("bias 0.12 °/s over 4.0 s of rest").
    pub summary: String,
}

/// Why one IMU could not be calibrated, in words the clinician can act on.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuNotCalibrated {
    pub imu: ImuId,
    pub reason: String,
}

/// Every IMU of a session that had samples: calibrated or not, and why not.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionCalibration {
    pub routine: Routine,
    pub calibrated: Vec<ImuCalibrated>,
    pub not_calibrated: Vec<ImuNotCalibrated>,
    /// Where the raw log is damaged, if it is (the data before it was used).
    pub damage: Option<String>,
}

/// Runs `routine` on the session at `dir`.
pub fn calibrate_session(
    dir: &Path,
    routine: Routine,
) -> Result<SessionCalibration, ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    // One IMU's record in memory at a time.
    let spill = Spill::create(dir, &meta).map_err(|e| ReprocessError::Spill(e.to_string()))?;
    let mut out = SessionCalibration {
        routine,
        calibrated: Vec::new(),
        not_calibrated: Vec::new(),
        damage: spill.damage.clone(),
    };
    for imu in &spill.imus {
        let (acc_gyr, mag) = imu
            .load()
            .map_err(|e| ReprocessError::Spill(e.to_string()))?;
        let s = CalibratedSamples {
            imu: imu.imu,
            acc_gyr,
            mag,
        };
        let stored = stored_calibration(&meta.units, s.imu);
        let set = ImuCalibrationSet::from_stored(&stored);
        let result = match routine {
            Routine::GyroBias => {
                gyro_bias(&stored, &set, &s.acc_gyr, meta.config_of(s.imu).period_s())
            }
            Routine::Magnetometer => {
                let mag: Vec<DVec3> = s.mag.iter().map(|m| m.mag_ut).collect();
                magnetometer(&stored, &set, &mag)
            }
        };
        match result {
            Ok((calibration, summary)) => out.calibrated.push(ImuCalibrated {
                imu: s.imu,
                calibration,
                summary,
            }),
            Err(reason) => out
                .not_calibrated
                .push(ImuNotCalibrated { imu: s.imu, reason }),
        }
    }
    Ok(out)
}

/// The calibration the unit carrying `imu` reported in the session (identity if none).
fn stored_calibration(units: &[UnitInfo], imu: ImuId) -> ImuCalibration {
    units
        .iter()
        .filter(|u| u.present && u.slot == imu.slot())
        .find_map(|u| {
            let k = u.slot.imus().iter().position(|i| *i == imu)?;
            u.imus.get(k).copied()
        })
        .unwrap_or(ImuCalibration::IDENTITY)
}

/// The residual bias of the calibrated gyroscope over the last rest window found, folded into the
/// stored calibration so that the gyroscope then reads zero at rest.
fn gyro_bias(
    stored: &ImuCalibration,
    set: &ImuCalibrationSet,
    samples: &[AccGyrSample],
    period_s: f64,
) -> Result<(ImuCalibration, String), String> {
    let mut est =
        GyroBiasEstimator::new(GyroBiasParams::default(), period_s).map_err(|e| e.to_string())?;
    for a in samples {
        est.push(a.gyr_rad_s, a.acc_m_s2);
    }
    let Some(found) = est.latest() else {
        return Err(format!(
            "the hand never rested for {:.1} s: record again with the hand still on the table",
            est.params().window_s
        ));
    };
    let gyr = set
        .gyr
        .with_residual_bias(found.bias_rad_s)
        .ok_or("the stored gyroscope calibration cannot be inverted")?;
    let summary = format!(
        "gyroscope bias {:.3} °/s (±{:.3}) removed, from {:.1} s of rest",
        found.bias_rad_s.length().to_degrees(),
        found.std_error_rad_s.to_degrees(),
        found.window_s
    );
    Ok((
        ImuCalibration {
            gyr: gyr.to_stored(),
            ..*stored
        },
        summary,
    ))
}

/// A hard/soft-iron fit on the (already calibrated) field, composed with the stored calibration:
/// `fit(stored(raw)) = (F·M)·(raw − (b + M⁻¹·f))`.
fn magnetometer(
    stored: &ImuCalibration,
    set: &ImuCalibrationSet,
    mag_ut: &[DVec3],
) -> Result<(ImuCalibration, String), String> {
    let fit: MagCalibrationFit = fit_mag_calibration(mag_ut).map_err(|e| e.to_string())?;
    let verdict = fit.verdict();
    if verdict != MagCalibrationVerdict::Good {
        return Err(verdict.message());
    }
    let composed = set
        .mag
        .followed_by(&fit.calibration)
        .ok_or("the stored magnetometer calibration cannot be inverted")?;
    let summary = format!(
        "magnetometer: hard iron {:.2} µT, field {:.1} µT, residual {:.2}%, {:.0}% of directions covered",
        fit.calibration.bias_ut.length(),
        fit.calibration.field_ut,
        100.0 * fit.quality.residual_rms_fraction,
        100.0 * fit.quality.coverage_fraction
    );
    Ok((
        ImuCalibration {
            mag: composed.to_stored(),
            ..*stored
        },
        summary,
    ))
}

/// Saves the calibrated IMUs into `store`, one file per unit holding all of its IMUs (those not
/// calibrated keep the session's calibration). Returns the files written.
pub fn save_to_store(
    store: &CalibrationStore,
    meta: &SessionMeta,
    result: &SessionCalibration,
) -> Result<Vec<PathBuf>, StoreError> {
    let mut written = Vec::new();
    for unit in meta.units.iter().filter(|u| u.present) {
        let imus = unit.slot.imus();
        let mut cals: Vec<ImuCalibration> = imus
            .iter()
            .map(|&i| stored_calibration(&meta.units, i))
            .collect();
        let mut changed = Vec::new();
        for (k, imu) in imus.iter().enumerate() {
            if let Some(c) = result.calibrated.iter().find(|c| c.imu == *imu) {
                cals[k] = c.calibration;
                changed.push(c.summary.as_str());
            }
        }
        if changed.is_empty() {
            continue;
        }
        let note = format!("{} ({})", unit.slot.label(), changed.join("; "));
        written.push(store.save(unit.unit_id, &cals, &note)?);
    }
    Ok(written)
}
