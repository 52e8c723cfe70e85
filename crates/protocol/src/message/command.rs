//! Host-to-device commands ([`Command`]): encoded by the host, parsed by the device.

use super::calibration_record::{ImuCalibrations, get_imu_cals, put_imu_cal};
use super::{MessageError, kind, reader::Reader};
use crate::config::{AccRange, Dlpf, GyrRange, ImuConfig};
use crate::frame::{MAX_PAYLOAD, Sink, SliceSink, encode_frame};
use crate::imu_id::{ImuId, UnitSlot};

/// Host-to-device commands. Every command carries a token that its reply echoes.
// WriteCalibration holds its three records inline: without an allocator there is no box for them, and a
// command lives only while it is handled.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    GetInfo,
    Configure {
        imu: ImuId,
        config: ImuConfig,
    },
    StartStream,
    StopStream,
    /// Switch a strip port's high-side power switch (power-cycles and so resets its IMUs).
    SetPortPower {
        port: u8,
        on: bool,
    },
    /// Store new calibration in a unit's flash.
    WriteCalibration {
        slot: UnitSlot,
        imus: ImuCalibrations,
    },
}

impl Command {
    pub fn kind(&self) -> u8 {
        match self {
            Command::GetInfo => kind::GET_INFO,
            Command::Configure { .. } => kind::CONFIGURE,
            Command::StartStream => kind::START_STREAM,
            Command::StopStream => kind::STOP_STREAM,
            Command::SetPortPower { .. } => kind::SET_PORT_POWER,
            Command::WriteCalibration { .. } => kind::WRITE_CALIBRATION,
        }
    }

    /// Writes the command as one frame.
    pub fn encode<S: Sink + ?Sized>(&self, token: u8, out: &mut S) {
        let mut buf = [0u8; MAX_PAYLOAD];
        let mut p = SliceSink::new(&mut buf);
        p.put(&[token]);
        match self {
            Command::GetInfo | Command::StartStream | Command::StopStream => {}
            Command::Configure { imu, config } => p.put(&[
                imu.raw(),
                u8::from(config.enabled),
                config.rate_divider,
                config.dlpf.code(),
                config.acc_range.code(),
                config.gyr_range.code(),
            ]),
            Command::SetPortPower { port, on } => p.put(&[*port, u8::from(*on)]),
            Command::WriteCalibration { slot, imus } => {
                p.put(&[slot.code(), imus.len() as u8]);
                for c in imus.iter() {
                    put_imu_cal(&mut p, c);
                }
            }
        }
        encode_frame(self.kind(), p.written(), out);
    }

    /// Parses a host-to-device frame into its token and command (the device side).
    pub fn parse(kind: u8, payload: &[u8]) -> Result<(u8, Command), MessageError> {
        let mut r = Reader::new(kind, payload);
        let token = r.u8("token")?;
        let cmd = match kind {
            kind::GET_INFO => Command::GetInfo,
            kind::START_STREAM => Command::StartStream,
            kind::STOP_STREAM => Command::StopStream,
            kind::CONFIGURE => {
                let imu = r.imu()?;
                let enabled = r.bool("enabled")?;
                let rate_divider = r.u8("rate_divider")?;
                let d = r.u8("dlpf")?;
                let dlpf = Dlpf::from_code(d).ok_or_else(|| r.invalid("dlpf", u64::from(d)))?;
                let a = r.u8("acc_range")?;
                let acc_range =
                    AccRange::from_code(a).ok_or_else(|| r.invalid("acc_range", u64::from(a)))?;
                let g = r.u8("gyr_range")?;
                let gyr_range =
                    GyrRange::from_code(g).ok_or_else(|| r.invalid("gyr_range", u64::from(g)))?;
                Command::Configure {
                    imu,
                    config: ImuConfig {
                        enabled,
                        rate_divider,
                        dlpf,
                        acc_range,
                        gyr_range,
                    },
                }
            }
            kind::SET_PORT_POWER => {
                let port = r.u8("port")?;
                if port >= UnitSlot::STRIP_PORTS {
                    return Err(r.invalid("port", u64::from(port)));
                }
                Command::SetPortPower {
                    port,
                    on: r.bool("on")?,
                }
            }
            kind::WRITE_CALIBRATION => Command::WriteCalibration {
                slot: r.slot()?,
                imus: get_imu_cals(&mut r)?,
            },
            other => return Err(MessageError::UnknownKind(other)),
        };
        r.finish()?;
        Ok((token, cmd))
    }
}
