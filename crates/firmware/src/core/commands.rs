//! The host's commands: parsed from the OUT endpoint's bytes, answered (every one, with its
//! token) and carried out. Never touches the FIFOs itself.

use handmocap_protocol::frame::ParsedFrame;
use handmocap_protocol::message::{MessageError, kind};
use handmocap_protocol::{
    AckStatus, Command, DeviceMessageRef, ImuCalibrations, PROTOCOL_VERSION, UnitSlot,
};

use super::{Firmware, POWER_UP_TICKS};
use crate::flash::{MAX_RECORD_LEN, UnitRecord};
use crate::hal::Board;

/// An owned outcome of parsing one received frame (the parser's borrow ends before handling). Large,
/// and held only for the moment between parsing and handling.
#[allow(clippy::large_enum_variant)]
enum Received {
    Command(u8, Command),
    Bad(u8, u8, MessageError),
}

impl<B: Board> Firmware<B> {
    /// Takes what the host sent to the OUT endpoint and answers every command in it.
    pub fn poll_usb_out(&mut self) {
        let mut buf = [0u8; 64];
        loop {
            let n = self.board.receive(&mut buf);
            if n == 0 {
                return;
            }
            self.receive(&buf[..n]);
        }
    }

    /// Bytes from the host (the OUT endpoint's data).
    pub fn receive(&mut self, bytes: &[u8]) {
        self.parser.push(bytes);
        loop {
            let received = match self.parser.next_frame() {
                None => break,
                Some(ParsedFrame::Skipped { .. }) => continue,
                Some(ParsedFrame::Frame { kind, payload, .. }) => {
                    // A command that does not parse is still answered, with its token where it has one.
                    let token = payload.first().copied().unwrap_or(0);
                    match Command::parse(kind, payload) {
                        Ok((token, cmd)) => Received::Command(token, cmd),
                        Err(e) => Received::Bad(kind, token, e),
                    }
                }
            };
            match received {
                Received::Command(token, cmd) => self.handle(token, cmd),
                Received::Bad(kind, token, e) => self.ack(
                    token,
                    kind,
                    match e {
                        MessageError::UnknownKind(_) => AckStatus::UnknownCommand,
                        _ => AckStatus::BadArgument,
                    },
                ),
            }
        }
    }

    pub(super) fn ack(&mut self, token: u8, command: u8, status: AckStatus) {
        self.reply(&DeviceMessageRef::Ack {
            token,
            command,
            status,
        });
    }

    pub(super) fn send_unit_info(&mut self, token: u8, slot: UnitSlot) {
        let unit = self.units[usize::from(slot.code())].filter(|u| u.connected && u.running);
        let msg = match &unit {
            Some(u) => DeviceMessageRef::UnitInfo {
                token,
                slot,
                present: true,
                unit_id: u.unit_id,
                imus: u.imus.as_slice(),
            },
            None => DeviceMessageRef::UnitInfo {
                token,
                slot,
                present: false,
                unit_id: 0,
                imus: &[],
            },
        };
        self.reply(&msg);
    }

    fn handle(&mut self, token: u8, cmd: Command) {
        let k = cmd.kind();
        match cmd {
            Command::GetInfo => {
                if !self.streaming {
                    self.refresh_ports();
                }
                let id = self.identity;
                self.reply(&DeviceMessageRef::DeviceInfo {
                    token,
                    protocol_version: PROTOCOL_VERSION,
                    firmware: id.firmware,
                    hardware_revision: id.hardware_revision,
                    serial: id.serial(),
                    streaming: self.streaming,
                });
                for slot in UnitSlot::all() {
                    self.send_unit_info(token, slot);
                }
            }
            Command::Configure { imu, config } => {
                if self.streaming {
                    return self.ack(token, k, AckStatus::Busy);
                }
                self.imus[imu.index()].set_config(config);
                if self.unit_running(imu.slot()) {
                    self.mpu(imu).configure(&config);
                }
                self.ack(token, k, AckStatus::Ok);
            }
            Command::StartStream => {
                self.ack(token, k, AckStatus::Ok);
                if !self.streaming {
                    self.start_stream();
                }
            }
            Command::StopStream => {
                self.ack(token, k, AckStatus::Ok);
                if self.streaming {
                    self.stop_stream();
                }
            }
            Command::SetPortPower { port, on } => self.set_port_power(token, port, on),
            Command::WriteCalibration { slot, imus } => self.write_calibration(token, slot, imus),
        }
    }

    /// Switches a strip port's power: off stops its unit at once, on starts it once its chips are
    /// past their power-on reset.
    fn set_port_power(&mut self, token: u8, port: u8, on: bool) {
        let k = kind::SET_PORT_POWER;
        let slot = UnitSlot::Port(port);
        let tick = self.stream_tick;
        let streaming = self.streaming;
        let Some(unit) = self.units[usize::from(port)].as_mut() else {
            return self.ack(token, k, AckStatus::NotPresent);
        };
        unit.power_on = on;
        if !on {
            unit.power_up_at_tick = None;
        }
        let was_running = unit.running;
        if on && !was_running && unit.connected {
            // While idle the power-up completes at the next stream's start.
            unit.power_up_at_tick = Some(if streaming { tick + POWER_UP_TICKS } else { 0 });
        }
        self.board.set_power(port, on);
        self.ack(token, k, AckStatus::Ok);
        if !on && was_running {
            self.stop_unit(slot);
        }
    }

    /// Stores new calibration in a unit's flash (not while streaming).
    fn write_calibration(&mut self, token: u8, slot: UnitSlot, imus: ImuCalibrations) {
        let k = kind::WRITE_CALIBRATION;
        // Erasing and programming flash takes the CPU for up to half a second: not while
        // the FIFOs need reading.
        if self.streaming {
            return self.ack(token, k, AckStatus::Busy);
        }
        let status = match self.units[usize::from(slot.code())] {
            Some(u) if u.connected && u.imus.len() == imus.len() => {
                let record = UnitRecord {
                    unit_id: u.unit_id,
                    imus,
                };
                let mut buf = [0u8; MAX_RECORD_LEN];
                let n = record.encode(&mut buf);
                match self.board.flash_write(slot, &buf[..n]) {
                    Ok(()) => {
                        if let Some(u) = self.units[usize::from(slot.code())].as_mut() {
                            u.imus = imus;
                        }
                        AckStatus::Ok
                    }
                    Err(_) => AckStatus::FlashError,
                }
            }
            Some(u) if u.connected => AckStatus::BadArgument,
            _ => AckStatus::NotPresent,
        };
        self.ack(token, k, status);
    }
}
