//! Unit descriptions as stored in a strip's (or the base unit's) flash: unit ID and per-IMU calibration.

#[cfg(feature = "alloc")]
use alloc::vec::Vec;

use serde::{Deserialize, Serialize};

#[cfg(feature = "alloc")]
use super::imu_id::UnitSlot;

/// Affine calibration of one 3-axis sensor: `calibrated = matrix · (uncalibrated − bias)`.
///
/// Units are those of the sensor after scaling to SI (m/s², rad/s, µT) and mapping into the MPU's axes;
/// `matrix` holds scale and misalignment, row-major.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorCalibration {
    pub bias: [f32; 3],
    pub matrix: [[f32; 3]; 3],
}

impl SensorCalibration {
    pub const IDENTITY: SensorCalibration = SensorCalibration {
        bias: [0.0; 3],
        matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    pub fn is_finite(&self) -> bool {
        self.bias
            .iter()
            .chain(self.matrix.iter().flatten())
            .all(|v| v.is_finite())
    }
}

/// Calibration of one MPU9250 as the unit stores it, plus the AK8963 fuse-ROM sensitivity adjustment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImuCalibration {
    pub acc: SensorCalibration,
    pub gyr: SensorCalibration,
    pub mag: SensorCalibration,
    /// ASAX, ASAY, ASAZ: `H_adj = H · ((ASA − 128) / 256 + 1)`.
    pub mag_asa: [u8; 3],
}

impl ImuCalibration {
    pub const IDENTITY: ImuCalibration = ImuCalibration {
        acc: SensorCalibration::IDENTITY,
        gyr: SensorCalibration::IDENTITY,
        mag: SensorCalibration::IDENTITY,
        mag_asa: [128; 3],
    };
}

/// What carries a slot's IMUs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UnitKind {
    Strip,
    Base,
    Forearm,
}

/// One unit as reported by the base unit: present or not, its ID, its IMUs' calibration.
#[cfg(feature = "alloc")]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitInfo {
    pub slot: UnitSlot,
    pub present: bool,
    /// Strip ID from the strip's flash (0 when absent).
    pub unit_id: u32,
    /// One entry per IMU of the unit, proximal first; empty when absent.
    pub imus: Vec<ImuCalibration>,
}

#[cfg(feature = "alloc")]
impl UnitInfo {
    pub fn kind(&self) -> UnitKind {
        match self.slot {
            UnitSlot::Port(_) => UnitKind::Strip,
            UnitSlot::Base => UnitKind::Base,
            UnitSlot::Forearm => UnitKind::Forearm,
        }
    }

    pub fn absent(slot: UnitSlot) -> UnitInfo {
        UnitInfo {
            slot,
            present: false,
            unit_id: 0,
            imus: Vec::new(),
        }
    }
}
