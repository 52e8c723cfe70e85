//! Applying a unit's stored calibration (`calibrated = M · (uncalibrated − b)`) to SI samples.

use glam::{DMat3, DVec3};

use handmocap_protocol::{ImuCalibration, SensorCalibration};

/// A calibration ready to apply, in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AffineCalibration {
    pub bias: DVec3,
    pub matrix: DMat3,
}

impl AffineCalibration {
    pub const IDENTITY: AffineCalibration = AffineCalibration {
        bias: DVec3::ZERO,
        matrix: DMat3::IDENTITY,
    };

    /// From the wire/flash form; a calibration with non-finite numbers is refused (`None`) so that
    /// damaged flash contents never poison the data.
    pub fn from_stored(c: &SensorCalibration) -> Option<AffineCalibration> {
        if !c.is_finite() {
            return None;
        }
        let r = c.matrix.map(|row| row.map(f64::from));
        Some(AffineCalibration {
            bias: DVec3::new(
                f64::from(c.bias[0]),
                f64::from(c.bias[1]),
                f64::from(c.bias[2]),
            ),
            matrix: DMat3::from_cols_array_2d(&r).transpose(),
        })
    }

    pub fn to_stored(&self) -> SensorCalibration {
        let rows = self.matrix.transpose().to_cols_array_2d();
        SensorCalibration {
            bias: self.bias.to_array().map(|v| v as f32),
            matrix: rows.map(|r| r.map(|v| v as f32)),
        }
    }

    pub fn apply(&self, v: DVec3) -> DVec3 {
        self.matrix * (v - self.bias)
    }

    /// The same calibration corrected for a bias `residual` measured in *calibrated* units (e.g. the
    /// gyroscope bias found at rest): afterwards `apply` returns `old − residual`.
    pub fn with_residual_bias(&self, residual: DVec3) -> Option<AffineCalibration> {
        let inv = self.matrix.inverse();
        inv.is_finite().then(|| AffineCalibration {
            bias: self.bias + inv * residual,
            matrix: self.matrix,
        })
    }
}

impl AffineCalibration {
    /// This calibration followed by `fit`, a hard/soft-iron fit made on readings this calibration
    /// had already corrected: `fit(self(raw)) = (F·M)·(raw − (b + M⁻¹·f))`. `None` when this
    /// calibration cannot be inverted.
    pub fn followed_by(&self, fit: &crate::imu::MagCalibration) -> Option<AffineCalibration> {
        let inv = self.matrix.inverse();
        inv.is_finite().then(|| AffineCalibration {
            bias: self.bias + inv * fit.bias_ut,
            matrix: fit.matrix * self.matrix,
        })
    }
}

impl From<&crate::imu::MagCalibration> for AffineCalibration {
    /// A magnetometer fit (`matrix · (raw − bias)` on uncalibrated µT) as a stored calibration.
    fn from(m: &crate::imu::MagCalibration) -> Self {
        AffineCalibration {
            bias: m.bias_ut,
            matrix: m.matrix,
        }
    }
}

/// The calibration of one IMU's three sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuCalibrationSet {
    pub acc: AffineCalibration,
    pub gyr: AffineCalibration,
    pub mag: AffineCalibration,
    pub mag_asa: [u8; 3],
    /// Which parts of the stored calibration were refused as damaged.
    pub refused: [bool; 3],
}

impl ImuCalibrationSet {
    pub fn identity() -> ImuCalibrationSet {
        ImuCalibrationSet {
            acc: AffineCalibration::IDENTITY,
            gyr: AffineCalibration::IDENTITY,
            mag: AffineCalibration::IDENTITY,
            mag_asa: [128; 3],
            refused: [false; 3],
        }
    }

    pub fn from_stored(c: &ImuCalibration) -> ImuCalibrationSet {
        let pick = |s: &SensorCalibration| AffineCalibration::from_stored(s);
        let (acc, gyr, mag) = (pick(&c.acc), pick(&c.gyr), pick(&c.mag));
        ImuCalibrationSet {
            refused: [acc.is_none(), gyr.is_none(), mag.is_none()],
            acc: acc.unwrap_or(AffineCalibration::IDENTITY),
            gyr: gyr.unwrap_or(AffineCalibration::IDENTITY),
            mag: mag.unwrap_or(AffineCalibration::IDENTITY),
            mag_asa: c.mag_asa,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_calibration_round_trips_and_nan_is_refused() {
        let cal = AffineCalibration {
            bias: DVec3::new(1.0, -2.0, 0.5),
            matrix: DMat3::from_cols(
                DVec3::new(1.01, 0.002, 0.0),
                DVec3::new(0.0, 0.99, 0.0),
                DVec3::Z,
            ),
        };
        let back = AffineCalibration::from_stored(&cal.to_stored()).unwrap();
        assert!(
            (back.apply(DVec3::new(3.0, 4.0, 5.0)) - cal.apply(DVec3::new(3.0, 4.0, 5.0))).length()
                < 1e-6
        );
        let corrected = cal.with_residual_bias(DVec3::new(0.1, 0.0, -0.2)).unwrap();
        let v = DVec3::new(3.0, 4.0, 5.0);
        assert!(
            (corrected.apply(v) - (cal.apply(v) - DVec3::new(0.1, 0.0, -0.2))).length() < 1e-12
        );
        let mut bad = cal.to_stored();
        bad.matrix[1][1] = f32::NAN;
        assert_eq!(AffineCalibration::from_stored(&bad), None);
    }
}
