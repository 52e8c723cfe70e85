//! Per-IMU conversion of decoded data frames into time-stamped, calibrated SI samples in the MPU's axes.

use glam::DVec3;

use super::calibration::ImuCalibrationSet;
use super::units::{acc_gyr_to_si, mag_to_si};
use handmocap_protocol::config::MAG_RATE_HZ;
use handmocap_protocol::{ImuConfig, ImuData, ImuId, RawMag};

/// One calibrated ACC/GYR sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccGyrSample {
    pub index: u32,
    /// Stream time: `index × period`.
    pub t_s: f64,
    pub acc_m_s2: DVec3,
    pub gyr_rad_s: DVec3,
    pub temp_c: f64,
    pub acc_saturated: bool,
    pub gyr_saturated: bool,
}

/// One calibrated magnetometer sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MagSample {
    pub index: u32,
    /// Stream time: `mag_offset_s + index / 100 Hz`, when the AK8963 measured it.
    pub t_s: f64,
    pub mag_ut: DVec3,
}

/// Counters for the UI and reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ProcessorCounts {
    pub acc_gyr_samples: u64,
    pub mag_samples: u64,
    pub acc_saturated: u64,
    pub gyr_saturated: u64,
    /// Magnetometer samples dropped because the AK8963 reported an overflow or no new data.
    pub mag_rejected: u64,
}

/// Converts one IMU's frames.
#[derive(Clone, Debug)]
pub struct ImuProcessor {
    pub imu: ImuId,
    pub config: ImuConfig,
    pub calibration: ImuCalibrationSet,
    /// Stream time of MAG sample 0, s (the `MagTiming` event; 0 until the unit says).
    pub mag_offset_s: f64,
    counts: ProcessorCounts,
}

impl ImuProcessor {
    pub fn new(imu: ImuId, config: ImuConfig, calibration: ImuCalibrationSet) -> ImuProcessor {
        ImuProcessor {
            imu,
            config,
            calibration,
            mag_offset_s: 0.0,
            counts: ProcessorCounts::default(),
        }
    }

    pub fn counts(&self) -> ProcessorCounts {
        self.counts
    }

    /// Appends the frame's samples, in time order, to `acc_gyr` and `mag`.
    pub fn process(
        &mut self,
        frame: &ImuData,
        acc_gyr: &mut Vec<AccGyrSample>,
        mag: &mut Vec<MagSample>,
    ) {
        let period_s = self.config.period_s();
        let cal = &self.calibration;
        for (k, raw) in frame.records.iter().enumerate() {
            let index = frame.first_index.wrapping_add(k as u32);
            let si = acc_gyr_to_si(raw, &self.config);
            self.counts.acc_gyr_samples += 1;
            self.counts.acc_saturated += u64::from(si.acc_saturated);
            self.counts.gyr_saturated += u64::from(si.gyr_saturated);
            acc_gyr.push(AccGyrSample {
                index,
                t_s: f64::from(index) * period_s,
                acc_m_s2: cal.acc.apply(si.acc_m_s2),
                gyr_rad_s: cal.gyr.apply(si.gyr_rad_s),
                temp_c: si.temp_c,
                acc_saturated: si.acc_saturated,
                gyr_saturated: si.gyr_saturated,
            });
        }
        for (k, raw) in frame.mags.iter().enumerate() {
            let index = frame.mag_first_index.wrapping_add(k as u32);
            let si = mag_to_si(raw, cal.mag_asa);
            if si.overflow || raw.st1 & RawMag::ST1_DRDY == 0 {
                self.counts.mag_rejected += 1;
                continue;
            }
            self.counts.mag_samples += 1;
            mag.push(MagSample {
                index,
                t_s: self.mag_offset_s + f64::from(index) / MAG_RATE_HZ,
                mag_ut: cal.mag.apply(si.mag_ut),
            });
        }
    }
}
