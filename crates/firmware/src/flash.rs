//! The unit record each unit keeps in flash (a strip's SPI flash, the base unit's and the forearm
//! sensor's own): the unit ID and its IMUs' calibration, checked by a CRC-32.
//!
//! ```text
//! offset      size       field
//! 0           4          magic "HMUR"
//! 4           1          record version (1)
//! 5           1          IMU count n (1 or 3)
//! 6           4          unit ID, little-endian
//! 10          147 × n    calibration records, as on the wire (ASA, ACC, GYR, MAG)
//! 10 + 147n   4          CRC-32 (IEEE) of bytes 0..10 + 147n, little-endian
//! ```

use handmocap_protocol::ImuCalibrations;
use handmocap_protocol::frame::{Sink, SliceSink};
use handmocap_protocol::message::{
    IMU_CALIBRATION_LEN, parse_imu_calibration, put_imu_calibration,
};

pub const MAGIC: [u8; 4] = *b"HMUR";
pub const VERSION: u8 = 1;
const HEADER_LEN: usize = 10;
/// Largest record (a strip: three IMUs).
pub const MAX_RECORD_LEN: usize = HEADER_LEN + 3 * IMU_CALIBRATION_LEN + 4;

/// What a unit's flash says about it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnitRecord {
    pub unit_id: u32,
    pub imus: ImuCalibrations,
}

/// Why a record was not accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordError {
    /// Erased flash or another format.
    NoRecord,
    UnsupportedVersion(u8),
    BadCount(u8),
    BadCrc,
}

pub const fn record_len(imus: usize) -> usize {
    HEADER_LEN + imus * IMU_CALIBRATION_LEN + 4
}

impl UnitRecord {
    /// Writes the record into `out` and returns its length.
    pub fn encode(&self, out: &mut [u8; MAX_RECORD_LEN]) -> usize {
        let mut s = SliceSink::new(out);
        s.put(&MAGIC);
        s.put(&[VERSION, self.imus.len() as u8]);
        s.put(&self.unit_id.to_le_bytes());
        for c in self.imus.iter() {
            put_imu_calibration(&mut s, c);
        }
        let crc = crc32fast::hash(s.written());
        s.put(&crc.to_le_bytes());
        s.len()
    }

    /// Parses the record at the start of `bytes` (at least [`MAX_RECORD_LEN`] bytes or the record's
    /// own length).
    pub fn decode(bytes: &[u8]) -> Result<UnitRecord, RecordError> {
        if bytes.len() < HEADER_LEN || bytes[..4] != MAGIC {
            return Err(RecordError::NoRecord);
        }
        if bytes[4] != VERSION {
            return Err(RecordError::UnsupportedVersion(bytes[4]));
        }
        let n = bytes[5];
        if !(n == 1 || n == 3) {
            return Err(RecordError::BadCount(n));
        }
        let len = record_len(usize::from(n));
        let Some(body) = bytes.get(..len - 4) else {
            return Err(RecordError::NoRecord);
        };
        let crc = u32::from_le_bytes([
            bytes[len - 4],
            bytes[len - 3],
            bytes[len - 2],
            bytes[len - 1],
        ]);
        if crc32fast::hash(body) != crc {
            return Err(RecordError::BadCrc);
        }
        let unit_id = u32::from_le_bytes([body[6], body[7], body[8], body[9]]);
        let mut imus = ImuCalibrations::EMPTY;
        for chunk in body[HEADER_LEN..].chunks_exact(IMU_CALIBRATION_LEN) {
            let c = parse_imu_calibration(chunk).map_err(|_| RecordError::NoRecord)?;
            imus.push(c).ok_or(RecordError::BadCount(n))?;
        }
        Ok(UnitRecord { unit_id, imus })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_protocol::ImuCalibration;

    fn strip() -> UnitRecord {
        let mut c = ImuCalibration::IDENTITY;
        c.mag_asa = [170, 180, 190];
        c.gyr.bias = [0.01, -0.02, 0.03];
        UnitRecord {
            unit_id: 0x5354_0102,
            imus: ImuCalibrations::from_slice(&[c, ImuCalibration::IDENTITY, c]).unwrap(),
        }
    }

    #[test]
    fn a_record_round_trips_and_its_length_is_the_layout_s() {
        let mut buf = [0u8; MAX_RECORD_LEN];
        let n = strip().encode(&mut buf);
        assert_eq!(n, MAX_RECORD_LEN);
        assert_eq!(n, 10 + 3 * 147 + 4);
        assert_eq!(UnitRecord::decode(&buf[..n]), Ok(strip()));
    }

    #[test]
    fn erased_or_damaged_flash_is_refused_with_its_reason() {
        assert_eq!(UnitRecord::decode(&[0xFF; 64]), Err(RecordError::NoRecord));
        let mut buf = [0u8; MAX_RECORD_LEN];
        let n = strip().encode(&mut buf);
        buf[100] ^= 1;
        assert_eq!(UnitRecord::decode(&buf[..n]), Err(RecordError::BadCrc));
        buf[100] ^= 1;
        buf[4] = 2;
        assert_eq!(
            UnitRecord::decode(&buf[..n]),
            Err(RecordError::UnsupportedVersion(2))
        );
        buf[4] = 1;
        buf[5] = 2;
        assert_eq!(UnitRecord::decode(&buf[..n]), Err(RecordError::BadCount(2)));
        assert_eq!(
            UnitRecord::decode(&buf[..20]),
            Err(RecordError::BadCount(2))
        );
    }
}
