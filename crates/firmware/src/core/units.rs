//! Units and hot-plug: finding a unit and reading its flash record, initialising its IMUs, and
//! starting and stopping a unit as it is plugged, unplugged or powered. Never reads a FIFO.

use handmocap_protocol::{DeviceEvent, ImuCalibration, ImuCalibrations, ImuId, UnitSlot};

use super::{Firmware, START_UP_US, Unit};
use crate::flash::{MAX_RECORD_LEN, UnitRecord};
use crate::hal::{Board, Discard};

impl<B: Board> Firmware<B> {
    /// A unit's record from its flash, if it has a valid one.
    pub(super) fn read_record(&mut self, slot: UnitSlot) -> Option<UnitRecord> {
        let mut buf = [0xFFu8; MAX_RECORD_LEN];
        self.board.flash_read(slot, 0, &mut buf).ok()?;
        UnitRecord::decode(&buf).ok()
    }

    /// Reads a newly found unit's record and initialises its IMUs (fresh from power-on or reset).
    pub(super) fn detect(&mut self, slot: UnitSlot) {
        let mut unit = Unit {
            unit_id: 0,
            imus: ImuCalibrations::EMPTY,
            connected: true,
            running: true,
            power_on: true,
            power_up_at_tick: None,
        };
        for imu in slot.imu_ids() {
            self.init_imu(imu);
        }
        self.load_record(slot, &mut unit);
        self.units[usize::from(slot.code())] = Some(unit);
    }

    /// The unit's ID and calibration from its flash. A unit without a valid record still streams, with
    /// ID 0, identity calibration and the magnetometers' own sensitivity adjustment (fuse ROM).
    pub(super) fn load_record(&mut self, slot: UnitSlot, unit: &mut Unit) {
        if let Some(record) = self.read_record(slot) {
            unit.unit_id = record.unit_id;
            unit.imus = record.imus;
            return;
        }
        unit.unit_id = 0;
        unit.imus = ImuCalibrations::EMPTY;
        for imu in slot.imu_ids() {
            let mut c = ImuCalibration::IDENTITY;
            if self.imus[imu.index()].chip
                && let Some(asa) = self.mpu(imu).ak_sensitivity()
            {
                c.mag_asa = asa;
            }
            unit.imus.push(c);
        }
    }

    /// Initialises an IMU fresh from power-on or reset with the stored configuration.
    pub(super) fn init_imu(&mut self, imu: ImuId) {
        let config = self.imus[imu.index()].config;
        let mut mpu = self.mpu(imu);
        let ok = mpu.init();
        mpu.configure(&config);
        self.imus[imu.index()].chip = ok;
    }

    /// Idle: strips plugged in since are found, strips pulled out are no longer reported.
    pub(super) fn refresh_ports(&mut self) {
        for port in 0..UnitSlot::STRIP_PORTS {
            let slot = UnitSlot::Port(port);
            let present = self.board.present(port);
            match self.units[usize::from(port)].as_mut() {
                None if present => {
                    self.board.set_power(port, true);
                    self.board.delay_us(START_UP_US);
                    self.detect(slot);
                }
                Some(u) if !present => u.connected = false,
                Some(u) if !u.connected => {
                    // Back (perhaps another strip): found again from its record.
                    u.connected = true;
                    if u.power_on {
                        self.board.delay_us(START_UP_US);
                        self.detect(slot);
                    }
                }
                _ => {}
            }
        }
    }

    pub(super) fn stop_unit(&mut self, slot: UnitSlot) {
        if let Some(u) = self.units[usize::from(slot.code())].as_mut() {
            u.running = false;
            u.power_up_at_tick = None;
        }
        let t_dev_us = self.board.now_us();
        // What is still in the chips never reaches the host; say from where, per IMU.
        let mut next_index = [(0, 0); 3];
        for (k, imu) in slot.imu_ids().enumerate() {
            let s = &self.imus[imu.index()];
            next_index[k] = (s.next_index(), s.first_unread_mag());
        }
        let next_index = self.streaming.then_some(next_index);
        self.event(DeviceEvent::UnitUnplugged {
            t_dev_us,
            slot,
            next_index,
        });
    }

    /// A strip's power has been on for [`POWER_UP_TICKS`]: its chips are past their power-on reset.
    pub(super) fn start_unit(&mut self, slot: UnitSlot) {
        let tick = self.stream_tick;
        let mut unit = match self.units[usize::from(slot.code())] {
            Some(u) => u,
            None => return,
        };
        unit.running = true;
        unit.power_up_at_tick = None;
        let mut first_index = [(0, 0); 3];
        for (k, imu) in slot.imu_ids().enumerate() {
            self.init_imu(imu);
            let (lost_acc, lost_mag) = self.imus[imu.index()].resume_at(tick);
            self.board
                .discarded(imu, lost_acc, lost_mag, Discard::Unplugged);
            let s = &self.imus[imu.index()];
            first_index[k] = (s.next_index(), s.next_mag_index);
            if self.streaming && s.config.enabled && s.chip {
                self.mpu(imu).start();
            }
        }
        // The strip in the port may be another one than before.
        self.load_record(slot, &mut unit);
        self.units[usize::from(slot.code())] = Some(unit);
        let t_dev_us = self.board.now_us();
        let first_index = self.streaming.then_some(first_index);
        self.event(DeviceEvent::UnitPlugged {
            t_dev_us,
            slot,
            first_index,
        });
        self.send_unit_info(0, slot);
    }
}
