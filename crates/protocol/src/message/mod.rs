//! Typed protocol messages (commands, responses, IMU data frames, events) and their payload encodings.
//!
//! All protocol fields are little-endian (the Cortex-M4's order). Accelerometer, temperature and gyroscope
//! samples travel as the MPU9250 FIFO holds them (big-endian int16); magnetometer samples as the AK8963
//! registers hold them (ST1, little-endian HX/HY/HZ, ST2), in the AK8963's own axes.
//!
//! Each part in its own file: the payload [`reader`], the IMU sample [`records`], the device's
//! [`event`]s, the [`calibration_record`]s and the host's [`command`]s; the device-to-host messages
//! that carry them are here.

mod calibration_record;
mod command;
mod event;
mod reader;
mod records;
#[cfg(test)]
mod tests;

#[cfg(feature = "alloc")]
use alloc::{format, string::String, vec::Vec};

#[cfg(feature = "alloc")]
use calibration_record::get_imu_cals;
use calibration_record::put_imu_cal;
pub use calibration_record::{
    IMU_CALIBRATION_LEN, ImuCalibrations, parse_imu_calibration, put_imu_calibration,
};
pub use command::Command;
pub use event::DeviceEvent;
use event::encode_event;
#[cfg(feature = "alloc")]
use event::parse_event;
#[cfg(feature = "alloc")]
use reader::Reader;
#[cfg(feature = "alloc")]
pub use records::ImuData;
#[cfg(feature = "alloc")]
use records::parse_imu_data;
pub use records::{RawAccGyr, RawMag, max_records};

use super::calibration::ImuCalibration;
#[cfg(feature = "alloc")]
use super::calibration::UnitInfo;
use super::frame::{MAX_PAYLOAD, Sink, SliceSink, encode_frame};
use super::imu_id::{ImuId, UnitSlot};

/// Frame kinds. Host to device below 0x80, device to host from 0x80.
pub mod kind {
    pub const GET_INFO: u8 = 0x01;
    pub const CONFIGURE: u8 = 0x02;
    pub const START_STREAM: u8 = 0x03;
    pub const STOP_STREAM: u8 = 0x04;
    pub const SET_PORT_POWER: u8 = 0x05;
    pub const WRITE_CALIBRATION: u8 = 0x06;
    pub const ACK: u8 = 0x81;
    pub const DEVICE_INFO: u8 = 0x82;
    pub const UNIT_INFO: u8 = 0x83;
    pub const IMU_DATA: u8 = 0x90;
    pub const EVENT: u8 = 0x91;
}

/// Bytes per FIFO record: ACCEL_XOUT_H..ACCEL_ZOUT_L, TEMP_OUT_H/L, GYRO_XOUT_H..GYRO_ZOUT_L.
pub const FIFO_RECORD_LEN: usize = 14;
/// Bytes per magnetometer record: ST1, HXL, HXH, HYL, HYH, HZL, HZH, ST2.
pub const MAG_RECORD_LEN: usize = 8;
/// Most magnetometer records one data frame carries.
pub const MAX_MAGS_PER_FRAME: usize = 8;
/// Fixed part of an IMU data payload.
pub const IMU_DATA_HEADER_LEN: usize = 23;

/// A payload that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MessageError {
    #[error("unknown frame kind 0x{0:02x}")]
    UnknownKind(u8),
    #[error(
        "frame kind 0x{kind:02x}: payload ends at byte {have}, field '{field}' needs {need} bytes"
    )]
    Truncated {
        kind: u8,
        field: &'static str,
        need: usize,
        have: usize,
    },
    #[error("frame kind 0x{kind:02x}: field '{field}' has invalid value {value}")]
    Invalid {
        kind: u8,
        field: &'static str,
        value: u64,
    },
    #[error("frame kind 0x{kind:02x}: {extra} unexpected bytes after the last field")]
    TrailingBytes { kind: u8, extra: usize },
}

/// Result code of a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AckStatus {
    Ok,
    BadArgument,
    /// The command is not allowed while streaming (e.g. configuration changes).
    Busy,
    /// The addressed IMU or port has no sensor attached.
    NotPresent,
    FlashError,
    UnknownCommand,
}

impl AckStatus {
    const ALL: [AckStatus; 6] = [
        AckStatus::Ok,
        AckStatus::BadArgument,
        AckStatus::Busy,
        AckStatus::NotPresent,
        AckStatus::FlashError,
        AckStatus::UnknownCommand,
    ];

    pub fn code(self) -> u8 {
        self as u8
    }

    pub fn from_code(c: u8) -> Option<AckStatus> {
        Self::ALL.get(usize::from(c)).copied()
    }
}

/// Device identification, the reply to [`Command::GetInfo`] (followed by one `UnitInfo` per slot).
#[cfg(feature = "alloc")]
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct DeviceInfo {
    pub protocol_version: u8,
    pub firmware: [u8; 3],
    pub hardware_revision: u8,
    pub serial: String,
    pub streaming: bool,
}

#[cfg(feature = "alloc")]
impl DeviceInfo {
    pub fn firmware_version(&self) -> String {
        format!(
            "{}.{}.{}",
            self.firmware[0], self.firmware[1], self.firmware[2]
        )
    }
}

/// A device-to-host message whose variable parts are borrowed: what a firmware without an allocator
/// encodes (straight from its FIFO read buffer). [`DeviceMessage::encode`] goes through it, so the
/// host's and the firmware's bytes come from one encoder.
#[derive(Clone, Copy, Debug)]
pub enum DeviceMessageRef<'a> {
    Ack {
        token: u8,
        command: u8,
        status: AckStatus,
    },
    DeviceInfo {
        token: u8,
        protocol_version: u8,
        firmware: [u8; 3],
        hardware_revision: u8,
        /// At most 16 bytes are sent.
        serial: &'a str,
        streaming: bool,
    },
    UnitInfo {
        token: u8,
        slot: UnitSlot,
        present: bool,
        unit_id: u32,
        imus: &'a [ImuCalibration],
    },
    ImuData {
        imu: ImuId,
        seq: u16,
        t_dev_us: u64,
        first_index: u32,
        /// Whole FIFO records as the MPU9250 returns them (`n × FIFO_RECORD_LEN` bytes).
        fifo: &'a [u8],
        mag_first_index: u32,
        mags: &'a [RawMag],
    },
    Event(DeviceEvent),
}

impl DeviceMessageRef<'_> {
    pub fn kind(&self) -> u8 {
        match self {
            DeviceMessageRef::Ack { .. } => kind::ACK,
            DeviceMessageRef::DeviceInfo { .. } => kind::DEVICE_INFO,
            DeviceMessageRef::UnitInfo { .. } => kind::UNIT_INFO,
            DeviceMessageRef::ImuData { .. } => kind::IMU_DATA,
            DeviceMessageRef::Event(_) => kind::EVENT,
        }
    }

    /// Writes the payload (without framing).
    pub fn encode_payload<S: Sink + ?Sized>(&self, p: &mut S) {
        match *self {
            DeviceMessageRef::Ack {
                token,
                command,
                status,
            } => p.put(&[token, command, status.code()]),
            DeviceMessageRef::DeviceInfo {
                token,
                protocol_version,
                firmware,
                hardware_revision,
                serial,
                streaming,
            } => {
                p.put(&[token, protocol_version]);
                p.put(&firmware);
                p.put(&[hardware_revision]);
                let mut field = [0u8; 16];
                for (d, s) in field.iter_mut().zip(serial.bytes()) {
                    *d = s;
                }
                p.put(&field);
                p.put(&[u8::from(streaming)]);
            }
            DeviceMessageRef::UnitInfo {
                token,
                slot,
                present,
                unit_id,
                imus,
            } => {
                p.put(&[token, slot.code(), u8::from(present)]);
                p.put(&unit_id.to_le_bytes());
                p.put(&[imus.len().min(3) as u8]);
                for c in imus.iter().take(3) {
                    put_imu_cal(p, c);
                }
            }
            DeviceMessageRef::ImuData {
                imu,
                seq,
                t_dev_us,
                first_index,
                fifo,
                mag_first_index,
                mags,
            } => {
                debug_assert!(mags.len() <= MAX_MAGS_PER_FRAME);
                let n_mag = mags.len().min(MAX_MAGS_PER_FRAME);
                let n = (fifo.len() / FIFO_RECORD_LEN).min(max_records(n_mag));
                p.put(&[imu.raw(), 0]); // flags, reserved
                p.put(&seq.to_le_bytes());
                p.put(&t_dev_us.to_le_bytes());
                p.put(&first_index.to_le_bytes());
                p.put(&(n as u16).to_le_bytes());
                p.put(&mag_first_index.to_le_bytes());
                p.put(&[n_mag as u8]);
                p.put(&fifo[..n * FIFO_RECORD_LEN]);
                for m in &mags[..n_mag] {
                    p.put(&m.to_bytes());
                }
            }
            DeviceMessageRef::Event(e) => encode_event(&e, p),
        }
    }

    /// Writes the message as one frame.
    pub fn encode<S: Sink + ?Sized>(&self, out: &mut S) {
        let mut buf = [0u8; MAX_PAYLOAD];
        let mut p = SliceSink::new(&mut buf);
        self.encode_payload(&mut p);
        debug_assert!(!p.overflowed());
        encode_frame(self.kind(), p.written(), out);
    }
}

/// Device-to-host messages.
#[cfg(feature = "alloc")]
#[derive(Clone, Debug, PartialEq)]
pub enum DeviceMessage {
    Ack {
        token: u8,
        command: u8,
        status: AckStatus,
    },
    DeviceInfo {
        token: u8,
        info: DeviceInfo,
    },
    UnitInfo {
        /// 0 when sent unsolicited after a plug event.
        token: u8,
        info: UnitInfo,
    },
    ImuData(ImuData),
    Event(DeviceEvent),
}

#[cfg(feature = "alloc")]
impl DeviceMessage {
    /// The message with its variable parts borrowed; `fifo` receives the records' bytes.
    pub fn as_ref<'a>(&'a self, fifo: &'a mut [u8; MAX_PAYLOAD]) -> DeviceMessageRef<'a> {
        match self {
            DeviceMessage::Ack {
                token,
                command,
                status,
            } => DeviceMessageRef::Ack {
                token: *token,
                command: *command,
                status: *status,
            },
            DeviceMessage::DeviceInfo { token, info } => DeviceMessageRef::DeviceInfo {
                token: *token,
                protocol_version: info.protocol_version,
                firmware: info.firmware,
                hardware_revision: info.hardware_revision,
                serial: &info.serial,
                streaming: info.streaming,
            },
            DeviceMessage::UnitInfo { token, info } => DeviceMessageRef::UnitInfo {
                token: *token,
                slot: info.slot,
                present: info.present,
                unit_id: info.unit_id,
                imus: &info.imus,
            },
            DeviceMessage::ImuData(d) => {
                let n_mag = d.mags.len().min(MAX_MAGS_PER_FRAME);
                let n = d.records.len().min(max_records(n_mag));
                for (chunk, rec) in fifo.chunks_exact_mut(FIFO_RECORD_LEN).zip(&d.records[..n]) {
                    chunk.copy_from_slice(&rec.to_fifo_bytes());
                }
                DeviceMessageRef::ImuData {
                    imu: d.imu,
                    seq: d.seq,
                    t_dev_us: d.t_dev_us,
                    first_index: d.first_index,
                    fifo: &fifo[..n * FIFO_RECORD_LEN],
                    mag_first_index: d.mag_first_index,
                    mags: &d.mags[..n_mag],
                }
            }
            DeviceMessage::Event(e) => DeviceMessageRef::Event(*e),
        }
    }

    /// Appends the message as one frame.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut fifo = [0u8; MAX_PAYLOAD];
        self.as_ref(&mut fifo).encode(out);
    }

    /// Parses a device-to-host frame.
    pub fn parse(kind: u8, payload: &[u8]) -> Result<DeviceMessage, MessageError> {
        let mut r = Reader::new(kind, payload);
        let msg = match kind {
            kind::ACK => {
                let token = r.u8("token")?;
                let command = r.u8("command")?;
                let s = r.u8("status")?;
                let status =
                    AckStatus::from_code(s).ok_or_else(|| r.invalid("status", u64::from(s)))?;
                DeviceMessage::Ack {
                    token,
                    command,
                    status,
                }
            }
            kind::DEVICE_INFO => {
                let token = r.u8("token")?;
                let protocol_version = r.u8("protocol_version")?;
                let fw = r.take(3, "firmware")?;
                let hardware_revision = r.u8("hardware_revision")?;
                let serial_bytes = r.take(16, "serial")?;
                let end = serial_bytes.iter().position(|&b| b == 0).unwrap_or(16);
                let serial = serial_bytes[..end]
                    .iter()
                    .map(|&b| {
                        if b.is_ascii_graphic() {
                            char::from(b)
                        } else {
                            '?'
                        }
                    })
                    .collect();
                DeviceMessage::DeviceInfo {
                    token,
                    info: DeviceInfo {
                        protocol_version,
                        firmware: [fw[0], fw[1], fw[2]],
                        hardware_revision,
                        serial,
                        streaming: r.bool("streaming")?,
                    },
                }
            }
            kind::UNIT_INFO => {
                let token = r.u8("token")?;
                let slot = r.slot()?;
                let present = r.bool("present")?;
                let unit_id = r.u32("unit_id")?;
                let imus = get_imu_cals(&mut r)?.to_vec();
                DeviceMessage::UnitInfo {
                    token,
                    info: UnitInfo {
                        slot,
                        present,
                        unit_id,
                        imus,
                    },
                }
            }
            kind::IMU_DATA => DeviceMessage::ImuData(parse_imu_data(&mut r)?),
            kind::EVENT => DeviceMessage::Event(parse_event(&mut r)?),
            other => return Err(MessageError::UnknownKind(other)),
        };
        r.finish()?;
        Ok(msg)
    }
}
