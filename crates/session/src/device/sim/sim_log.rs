//! The simulator's own account of every sample it produced and what became of it, for tests to check
//! the host's loss accounting and decoded values against.

use std::collections::BTreeMap;

use handmocap_protocol::{GapCause, ImuId, RawAccGyr, RawMag};

/// Per-IMU bookkeeping. ACC/GYR share records, so one count covers both.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImuLog {
    pub produced_acc_gyr: u64,
    pub produced_mag: u64,
    pub delivered_acc_gyr: u64,
    pub delivered_mag: u64,
    pub lost_acc_gyr: BTreeMap<GapCause, u64>,
    pub lost_mag: BTreeMap<GapCause, u64>,
    /// Every produced record by sample index, when raw logging is on.
    pub raw_acc_gyr: Vec<(u32, RawAccGyr)>,
    pub raw_mag: Vec<(u32, RawMag)>,
    /// The stream tick (ms) at which each MAG sample was measured, by index, when raw logging is on.
    pub mag_ticks: Vec<(u32, u64)>,
}

impl ImuLog {
    pub fn total_lost_acc_gyr(&self) -> u64 {
        self.lost_acc_gyr.values().sum()
    }

    pub fn total_lost_mag(&self) -> u64 {
        self.lost_mag.values().sum()
    }

    /// The produced record with sample index `index`, when raw logging is on.
    pub fn acc_gyr_at(&self, index: u32) -> Option<&RawAccGyr> {
        self.raw_acc_gyr
            .binary_search_by_key(&index, |(i, _)| *i)
            .ok()
            .map(|k| &self.raw_acc_gyr[k].1)
    }

    pub fn mag_at(&self, index: u32) -> Option<&RawMag> {
        self.raw_mag
            .binary_search_by_key(&index, |(i, _)| *i)
            .ok()
            .map(|k| &self.raw_mag[k].1)
    }
}

/// The log of all 17 IMU slots.
#[derive(Clone, Debug, PartialEq)]
pub struct SimLog {
    pub keep_raw: bool,
    pub imus: Vec<ImuLog>,
}

impl SimLog {
    pub fn new(keep_raw: bool) -> SimLog {
        SimLog {
            keep_raw,
            imus: vec![ImuLog::default(); ImuId::COUNT],
        }
    }

    pub fn imu(&self, imu: ImuId) -> &ImuLog {
        &self.imus[imu.index()]
    }

    pub(super) fn produced(
        &mut self,
        imu: ImuId,
        tick: u64,
        acc_gyr: Option<(u32, RawAccGyr)>,
        mag: Option<(u32, RawMag)>,
    ) {
        let keep = self.keep_raw;
        let l = &mut self.imus[imu.index()];
        if let Some(s) = acc_gyr {
            l.produced_acc_gyr += 1;
            if keep {
                l.raw_acc_gyr.push(s);
            }
        }
        if let Some(s) = mag {
            l.produced_mag += 1;
            if keep {
                l.raw_mag.push(s);
                l.mag_ticks.push((s.0, tick));
            }
        }
    }

    pub(super) fn lost(&mut self, imu: ImuId, cause: GapCause, acc_gyr: u64, mag: u64) {
        let l = &mut self.imus[imu.index()];
        if acc_gyr > 0 {
            *l.lost_acc_gyr.entry(cause).or_default() += acc_gyr;
        }
        if mag > 0 {
            *l.lost_mag.entry(cause).or_default() += mag;
        }
    }

    pub(super) fn delivered(&mut self, imu: ImuId, acc_gyr: u64, mag: u64) {
        let l = &mut self.imus[imu.index()];
        l.delivered_acc_gyr += acc_gyr;
        l.delivered_mag += mag;
    }
}
