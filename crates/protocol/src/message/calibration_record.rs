//! One IMU's calibration record as it travels and as a unit's flash holds it, and a unit's records
//! held without an allocator ([`ImuCalibrations`]). Never checks what the numbers mean.

use super::{MessageError, kind, reader::Reader};
use crate::calibration::{ImuCalibration, SensorCalibration};
use crate::frame::Sink;

/// The calibration records of one unit's IMUs (at most 3), held without an allocator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuCalibrations {
    len: u8,
    items: [ImuCalibration; 3],
}

impl ImuCalibrations {
    pub const EMPTY: ImuCalibrations = ImuCalibrations {
        len: 0,
        items: [ImuCalibration::IDENTITY; 3],
    };

    /// The records of `cals`, or `None` when there are more than 3 (no unit has more IMUs).
    pub fn from_slice(cals: &[ImuCalibration]) -> Option<ImuCalibrations> {
        let mut out = ImuCalibrations::EMPTY;
        for c in cals {
            out.push(*c)?;
        }
        Some(out)
    }

    /// Appends a record; `None` when 3 are held already.
    pub fn push(&mut self, c: ImuCalibration) -> Option<()> {
        let slot = self.items.get_mut(usize::from(self.len))?;
        *slot = c;
        self.len += 1;
        Some(())
    }

    pub fn as_slice(&self) -> &[ImuCalibration] {
        &self.items[..usize::from(self.len)]
    }
}

impl core::ops::Deref for ImuCalibrations {
    type Target = [ImuCalibration];

    fn deref(&self) -> &[ImuCalibration] {
        self.as_slice()
    }
}

fn put_cal<S: Sink + ?Sized>(out: &mut S, c: &SensorCalibration) {
    for v in c.bias.iter().chain(c.matrix.iter().flatten()) {
        out.put(&v.to_le_bytes());
    }
}

fn get_cal(r: &mut Reader<'_>) -> Result<SensorCalibration, MessageError> {
    let mut c = SensorCalibration::IDENTITY;
    for v in c.bias.iter_mut() {
        *v = r.f32("calibration bias")?;
    }
    for v in c.matrix.iter_mut().flatten() {
        *v = r.f32("calibration matrix")?;
    }
    Ok(c)
}

/// Bytes of one IMU's calibration record on the wire and in a unit's flash: ASA, then bias and matrix
/// of ACC, GYR and MAG as little-endian f32.
pub const IMU_CALIBRATION_LEN: usize = 3 + 3 * 12 * 4;

/// Writes one IMU's calibration record (as on the wire).
pub fn put_imu_calibration<S: Sink + ?Sized>(out: &mut S, c: &ImuCalibration) {
    put_imu_cal(out, c);
}

/// Reads one IMU's calibration record written by [`put_imu_calibration`].
pub fn parse_imu_calibration(bytes: &[u8]) -> Result<ImuCalibration, MessageError> {
    let mut r = Reader::new(kind::WRITE_CALIBRATION, bytes);
    let c = get_imu_cal(&mut r)?;
    r.finish()?;
    Ok(c)
}

pub(super) fn put_imu_cal<S: Sink + ?Sized>(out: &mut S, c: &ImuCalibration) {
    out.put(&c.mag_asa);
    put_cal(out, &c.acc);
    put_cal(out, &c.gyr);
    put_cal(out, &c.mag);
}

pub(super) fn get_imu_cal(r: &mut Reader<'_>) -> Result<ImuCalibration, MessageError> {
    let asa = r.take(3, "mag_asa")?;
    let mag_asa = [asa[0], asa[1], asa[2]];
    Ok(ImuCalibration {
        mag_asa,
        acc: get_cal(r)?,
        gyr: get_cal(r)?,
        mag: get_cal(r)?,
    })
}

pub(super) fn get_imu_cals(r: &mut Reader<'_>) -> Result<ImuCalibrations, MessageError> {
    let n = r.u8("imu count")?;
    if n > 3 {
        return Err(r.invalid("imu count", u64::from(n)));
    }
    let mut out = ImuCalibrations::EMPTY;
    for _ in 0..n {
        out.push(get_imu_cal(r)?);
    }
    Ok(out)
}
