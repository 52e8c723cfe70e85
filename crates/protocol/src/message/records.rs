//! The IMU sample records as they travel (FIFO records as the MPU9250 holds them, magnetometer
//! records as the AK8963's registers do) and one IMU data frame's contents. Never frames them.

#[cfg(feature = "alloc")]
use alloc::vec::Vec;

use super::{FIFO_RECORD_LEN, IMU_DATA_HEADER_LEN, MAG_RECORD_LEN};
#[cfg(feature = "alloc")]
use super::{MessageError, reader::Reader};
use crate::frame::MAX_PAYLOAD;
#[cfg(feature = "alloc")]
use crate::imu_id::ImuId;

/// One FIFO record: raw accelerometer, temperature and gyroscope counts in the MPU's axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RawAccGyr {
    pub acc: [i16; 3],
    pub temp: i16,
    pub gyr: [i16; 3],
}

impl RawAccGyr {
    pub fn to_fifo_bytes(&self) -> [u8; FIFO_RECORD_LEN] {
        let mut out = [0u8; FIFO_RECORD_LEN];
        let words = [
            self.acc[0],
            self.acc[1],
            self.acc[2],
            self.temp,
            self.gyr[0],
            self.gyr[1],
            self.gyr[2],
        ];
        for (i, w) in words.iter().enumerate() {
            out[2 * i..2 * i + 2].copy_from_slice(&w.to_be_bytes());
        }
        out
    }

    pub fn from_fifo_bytes(b: &[u8; FIFO_RECORD_LEN]) -> RawAccGyr {
        let w = |i: usize| i16::from_be_bytes([b[2 * i], b[2 * i + 1]]);
        RawAccGyr {
            acc: [w(0), w(1), w(2)],
            temp: w(3),
            gyr: [w(4), w(5), w(6)],
        }
    }
}

/// One AK8963 measurement as read from ST1..ST2, in the AK8963's axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RawMag {
    /// ST1: bit 0 DRDY, bit 1 DOR (a measurement was skipped).
    pub st1: u8,
    pub raw: [i16; 3],
    /// ST2: bit 3 HOFL (magnetic sensor overflow), bit 4 BITM (16-bit output).
    pub st2: u8,
}

impl RawMag {
    pub const ST2_HOFL: u8 = 0x08;
    pub const ST2_BITM: u8 = 0x10;
    pub const ST1_DRDY: u8 = 0x01;
    pub const ST1_DOR: u8 = 0x02;

    pub fn to_bytes(&self) -> [u8; MAG_RECORD_LEN] {
        let mut out = [0u8; MAG_RECORD_LEN];
        out[0] = self.st1;
        for i in 0..3 {
            out[1 + 2 * i..3 + 2 * i].copy_from_slice(&self.raw[i].to_le_bytes());
        }
        out[7] = self.st2;
        out
    }

    pub fn from_bytes(b: &[u8; MAG_RECORD_LEN]) -> RawMag {
        let w = |i: usize| i16::from_le_bytes([b[1 + 2 * i], b[2 + 2 * i]]);
        RawMag {
            st1: b[0],
            raw: [w(0), w(1), w(2)],
            st2: b[7],
        }
    }

    pub fn overflowed(&self) -> bool {
        self.st2 & Self::ST2_HOFL != 0
    }
}

/// The contents of one IMU's FIFO read plus the magnetometer samples since the previous read.
#[cfg(feature = "alloc")]
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ImuData {
    pub imu: ImuId,
    /// Per-IMU frame counter, wraps at 2^16.
    pub seq: u16,
    /// Device time of the FIFO read, µs since power-on.
    pub t_dev_us: u64,
    /// Sample index (since stream start) of `records[0]`, counted by the firmware from the IMU's
    /// data-ready interrupts, so a jump means samples were lost.
    pub first_index: u32,
    pub records: Vec<RawAccGyr>,
    /// Magnetometer sample index of `mags[0]`.
    pub mag_first_index: u32,
    pub mags: Vec<RawMag>,
}

/// Largest record count that fits a frame with `n_mag` magnetometer records.
pub const fn max_records(n_mag: usize) -> usize {
    (MAX_PAYLOAD - IMU_DATA_HEADER_LEN - n_mag * MAG_RECORD_LEN) / FIFO_RECORD_LEN
}

#[cfg(feature = "alloc")]
impl ImuData {
    /// Largest record count that fits a frame with `n_mag` magnetometer records.
    pub fn max_records(n_mag: usize) -> usize {
        max_records(n_mag)
    }
}

#[cfg(feature = "alloc")]
pub(super) fn parse_imu_data(r: &mut Reader<'_>) -> Result<ImuData, MessageError> {
    let imu = r.imu()?;
    let _flags = r.u8("flags")?;
    let seq = r.u16("seq")?;
    let t_dev_us = r.u64("t_dev_us")?;
    let first_index = r.u32("first_index")?;
    let n = usize::from(r.u16("record count")?);
    let mag_first_index = r.u32("mag_first_index")?;
    let n_mag = usize::from(r.u8("mag count")?);
    let fifo = r.take(n * FIFO_RECORD_LEN, "fifo records")?;
    let mags = r.take(n_mag * MAG_RECORD_LEN, "mag records")?;
    Ok(ImuData {
        imu,
        seq,
        t_dev_us,
        first_index,
        records: fifo
            .chunks_exact(FIFO_RECORD_LEN)
            .filter_map(|c| c.try_into().ok().map(RawAccGyr::from_fifo_bytes))
            .collect(),
        mag_first_index,
        mags: mags
            .chunks_exact(MAG_RECORD_LEN)
            .filter_map(|c| c.try_into().ok().map(RawMag::from_bytes))
            .collect(),
    })
}
