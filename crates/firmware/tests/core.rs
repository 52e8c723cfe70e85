//! The firmware core on a small fake board (no simulator): what it writes to the chips, what it
//! answers, what it keeps in flash. The simulator's tests (`handmocap-session`) run it against
//! register-level chip models and the hand.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;

use handmocap_firmware::flash::{MAX_RECORD_LEN, UnitRecord};
use handmocap_firmware::hal::{
    Clock, FlashError, ForearmLink, ImuBus, Probe, SpiSpeed, StripPorts, UnitFlash, UsbBulk,
};
use handmocap_firmware::mpu9250::{bits, reg};
use handmocap_firmware::{Firmware, Identity};
use handmocap_protocol::frame::{FrameParser, ParsedFrame};
use handmocap_protocol::{
    AccRange, AckStatus, Command, DeviceMessage, Dlpf, GyrRange, ImuCalibration, ImuCalibrations,
    ImuConfig, ImuId, UnitSlot,
};

#[derive(Default)]
struct FakeBoard {
    /// IMUs that answer WHO_AM_I.
    chips: Vec<ImuId>,
    present: [bool; 5],
    flash: HashMap<u8, Vec<u8>>,
    flash_fails: bool,
    /// (IMU, register, value) of every register write, in order.
    writes: Vec<(ImuId, u8, u8)>,
    /// Speed of every transaction.
    speeds: Vec<(u8, SpiSpeed)>,
    to_host: Vec<u8>,
    from_host: Vec<u8>,
}

impl ImuBus for FakeBoard {
    fn transfer(&mut self, imu: ImuId, speed: SpiSpeed, buf: &mut [u8]) {
        self.speeds.push((buf[0] & 0x7F, speed));
        let present = self.chips.contains(&imu);
        if buf[0] & bits::READ == 0 {
            for (i, &v) in buf[1..].iter().enumerate() {
                self.writes.push((imu, buf[0] + i as u8, v));
            }
            return;
        }
        let addr = buf[0] & 0x7F;
        for b in buf[1..].iter_mut() {
            *b = match addr {
                _ if !present => 0,
                reg::WHO_AM_I => bits::MPU9250_ID,
                // Slave 4 transfers finish at once; an AK8963 read answers its WIA.
                reg::I2C_MST_STATUS => bits::I2C_SLV4_DONE,
                reg::I2C_SLV4_DI => 0x48,
                _ => 0,
            };
        }
    }
}

impl StripPorts for FakeBoard {
    fn present(&mut self, port: u8) -> bool {
        self.present[usize::from(port)]
    }
    fn set_power(&mut self, _: u8, _: bool) {}
}

impl UnitFlash for FakeBoard {
    fn flash_read(
        &mut self,
        slot: UnitSlot,
        offset: u32,
        buf: &mut [u8],
    ) -> Result<(), FlashError> {
        let data = self.flash.get(&slot.code()).ok_or(FlashError::NoDevice)?;
        for (i, b) in buf.iter_mut().enumerate() {
            *b = data.get(offset as usize + i).copied().unwrap_or(0xFF);
        }
        Ok(())
    }
    fn flash_write(&mut self, slot: UnitSlot, data: &[u8]) -> Result<(), FlashError> {
        if self.flash_fails {
            return Err(FlashError::WriteFailed);
        }
        self.flash.insert(slot.code(), data.to_vec());
        Ok(())
    }
}

impl Clock for FakeBoard {
    fn now_us(&self) -> u64 {
        1_000
    }
    fn delay_us(&mut self, _: u32) {}
}

impl UsbBulk for FakeBoard {
    fn send(&mut self, bytes: &[u8]) -> usize {
        self.to_host.extend_from_slice(bytes);
        bytes.len()
    }
    fn receive(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.from_host.len());
        buf[..n].copy_from_slice(&self.from_host[..n]);
        self.from_host.drain(..n);
        n
    }
}

impl ForearmLink for FakeBoard {
    fn linked(&mut self) -> bool {
        false
    }
}

impl Probe for FakeBoard {}

fn record(unit_id: u32, n: usize) -> Vec<u8> {
    let mut c = ImuCalibration::IDENTITY;
    c.mag_asa = [171, 172, 173];
    let mut buf = [0u8; MAX_RECORD_LEN];
    let len = UnitRecord {
        unit_id,
        imus: ImuCalibrations::from_slice(&vec![c; n]).unwrap(),
    }
    .encode(&mut buf);
    buf[..len].to_vec()
}

/// Base unit with its record, a strip with its record on port 1, a blank strip on port 2.
fn board() -> FakeBoard {
    let mut b = FakeBoard {
        chips: [0u8, 1, 2, 3, 4, 5, 6]
            .map(|i| ImuId::new(i).unwrap())
            .to_vec(),
        ..FakeBoard::default()
    };
    b.present[0] = true;
    b.present[1] = true;
    b.flash
        .insert(UnitSlot::Base.code(), record(0xBA5E_0001, 1));
    b.flash.insert(0, record(0x5354_0100, 3));
    b
}

/// Sends one command and returns every message the firmware answered with.
fn ask(fw: &mut Firmware<FakeBoard>, cmd: &Command) -> Vec<DeviceMessage> {
    let mut bytes = Vec::new();
    cmd.encode(9, &mut bytes);
    send(fw, &bytes)
}

/// Sends raw bytes to the OUT endpoint and returns every message the firmware answered with.
fn send(fw: &mut Firmware<FakeBoard>, bytes: &[u8]) -> Vec<DeviceMessage> {
    fw.board_mut().from_host.extend_from_slice(bytes);
    fw.poll_usb_out();
    fw.pump_usb(usize::MAX);
    let out = std::mem::take(&mut fw.board_mut().to_host);
    let mut parser = FrameParser::new();
    parser.push(&out);
    let mut msgs = Vec::new();
    while let Some(item) = parser.next_frame() {
        if let ParsedFrame::Frame { kind, payload, .. } = item {
            msgs.push(DeviceMessage::parse(kind, payload).unwrap());
        }
    }
    msgs
}

fn firmware() -> Firmware<FakeBoard> {
    Firmware::new(board(), Identity::new("HM-TEST", [1, 2, 3], 3))
}

#[test]
fn the_units_found_at_boot_are_reported_with_their_flash_records() {
    let mut fw = firmware();
    let msgs = ask(&mut fw, &Command::GetInfo);
    assert_eq!(msgs.len(), 8, "DeviceInfo and one UnitInfo per slot");
    let DeviceMessage::DeviceInfo { token, info } = &msgs[0] else {
        panic!("{:?}", msgs[0]);
    };
    assert_eq!(
        (
            *token,
            info.serial.as_str(),
            info.firmware,
            info.hardware_revision
        ),
        (9, "HM-TEST", [1, 2, 3], 3)
    );
    let units: HashMap<UnitSlot, (bool, u32, usize)> = msgs[1..]
        .iter()
        .map(|m| match m {
            DeviceMessage::UnitInfo { info, .. } => {
                (info.slot, (info.present, info.unit_id, info.imus.len()))
            }
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(units[&UnitSlot::Base], (true, 0xBA5E_0001, 1));
    assert_eq!(units[&UnitSlot::Port(0)], (true, 0x5354_0100, 3));
    // A strip without a record streams with identity calibration and ID 0.
    assert_eq!(units[&UnitSlot::Port(1)], (true, 0, 3));
    assert_eq!(units[&UnitSlot::Port(2)], (false, 0, 0));
    assert_eq!(units[&UnitSlot::Forearm], (false, 0, 0));
    // Port 1's strip (slots are listed ports first) with the ASA its record holds.
    let DeviceMessage::UnitInfo { info, .. } = &msgs[1] else {
        panic!("{:?}", msgs[1])
    };
    assert_eq!(info.slot, UnitSlot::Port(0));
    assert_eq!(info.imus[0].mag_asa, [171, 172, 173]);
}

#[test]
fn configure_writes_the_datasheet_registers_and_is_refused_while_streaming() {
    let mut fw = firmware();
    fw.board_mut().writes.clear();
    let imu = ImuId::new(2).unwrap();
    let config = ImuConfig {
        enabled: true,
        rate_divider: 4,
        dlpf: Dlpf::Hz41,
        acc_range: AccRange::G4,
        gyr_range: GyrRange::Dps500,
    };
    let msgs = ask(&mut fw, &Command::Configure { imu, config });
    assert!(matches!(
        msgs[..],
        [DeviceMessage::Ack {
            status: AckStatus::Ok,
            ..
        }]
    ));
    // SMPLRT_DIV 4 (200 Hz), CONFIG: FIFO_MODE stop-when-full + DLPF_CFG 3 (41 Hz), FS_SEL 1 (±500 °/s),
    // ACCEL_FS_SEL 1 (±4 g), A_DLPF_CFG 3.
    assert_eq!(
        fw.board().writes,
        vec![
            (imu, reg::SMPLRT_DIV, 4),
            (imu, reg::CONFIG, 0x43),
            (imu, reg::GYRO_CONFIG, 0x08),
            (imu, reg::ACCEL_CONFIG, 0x08),
            (imu, reg::ACCEL_CONFIG2, 0x03),
        ]
    );
    // Register writes at 1 MHz, never faster.
    assert!(
        fw.board()
            .speeds
            .iter()
            .filter(|(r, _)| *r == reg::SMPLRT_DIV)
            .all(|(_, s)| *s == SpiSpeed::Register)
    );
    ask(&mut fw, &Command::StartStream);
    let msgs = ask(&mut fw, &Command::Configure { imu, config });
    assert!(matches!(
        msgs[..],
        [DeviceMessage::Ack {
            status: AckStatus::Busy,
            ..
        }]
    ));
}

#[test]
fn a_stream_start_enables_each_streaming_fifo_and_the_magnetometer() {
    let mut fw = firmware();
    fw.board_mut().writes.clear();
    ask(&mut fw, &Command::StartStream);
    let w = &fw.board().writes;
    for imu in [0u8, 1, 2, 3, 4, 5, 6].map(|i| ImuId::new(i).unwrap()) {
        let mine: Vec<(u8, u8)> = w
            .iter()
            .filter(|(i, _, _)| *i == imu)
            .map(|&(_, r, v)| (r, v))
            .collect();
        assert_eq!(
            mine.last(),
            Some(&(reg::FIFO_EN, bits::FIFO_EN_RECORD)),
            "{imu}"
        );
        // AK8963 CNTL1 = continuous mode 2, 16 bit, through I2C slave 4; slave 0 then reads ST1..ST2
        // (8 bytes) at every sample.
        assert!(
            mine.windows(2)
                .any(|p| p == [(reg::I2C_SLV4_REG, 0x0A), (reg::I2C_SLV4_DO, 0x16)])
        );
        assert!(mine.windows(3).any(|p| p
            == [
                (reg::I2C_SLV0_ADDR, 0x8C),
                (reg::I2C_SLV0_REG, 0x02),
                (reg::I2C_SLV0_CTRL, 0x88)
            ]));
    }
    // The IMUs of the absent units are left alone.
    assert!(w.iter().all(|(i, _, _)| i.raw() <= 6));
}

#[test]
fn a_calibration_written_to_a_strip_is_what_the_next_boot_reads() {
    let mut fw = firmware();
    let mut c = ImuCalibration::IDENTITY;
    c.gyr.bias = [0.5, -0.25, 0.125];
    let imus = ImuCalibrations::from_slice(&[c; 3]).unwrap();
    let cmd = Command::WriteCalibration {
        slot: UnitSlot::Port(1),
        imus,
    };
    let msgs = ask(&mut fw, &cmd);
    assert!(matches!(
        msgs[..],
        [DeviceMessage::Ack {
            status: AckStatus::Ok,
            ..
        }]
    ));
    let stored = UnitRecord::decode(&fw.board().flash[&1]).unwrap();
    assert_eq!(stored.imus[2].gyr.bias, [0.5, -0.25, 0.125]);
    // Boot again on the same board.
    let board = std::mem::take(fw.board_mut());
    let mut fw = Firmware::new(board, Identity::new("HM-TEST", [1, 2, 3], 3));
    let msgs = ask(&mut fw, &Command::GetInfo);
    let port2 = msgs
        .iter()
        .find_map(|m| match m {
            DeviceMessage::UnitInfo { info, .. } if info.slot == UnitSlot::Port(1) => Some(info),
            _ => None,
        })
        .unwrap();
    assert_eq!(port2.imus[0].gyr.bias, [0.5, -0.25, 0.125]);
    // A failing flash is reported as such, and a record of the wrong size as a bad argument.
    fw.board_mut().flash_fails = true;
    let msgs = ask(&mut fw, &cmd);
    assert!(matches!(
        msgs[..],
        [DeviceMessage::Ack {
            status: AckStatus::FlashError,
            ..
        }]
    ));
    let one = Command::WriteCalibration {
        slot: UnitSlot::Port(1),
        imus: ImuCalibrations::from_slice(&[c]).unwrap(),
    };
    assert!(matches!(
        ask(&mut fw, &one)[..],
        [DeviceMessage::Ack {
            status: AckStatus::BadArgument,
            ..
        }]
    ));
}

#[test]
fn commands_that_do_not_parse_are_answered_not_ignored() {
    let mut fw = firmware();
    // An unknown kind with token 5.
    let mut bytes = Vec::new();
    handmocap_protocol::frame::encode_frame(0x42, &[5], &mut bytes);
    // A Configure that names IMU 40.
    handmocap_protocol::frame::encode_frame(0x02, &[6, 40, 1, 0, 1, 2, 3], &mut bytes);
    assert_eq!(
        send(&mut fw, &bytes),
        vec![
            DeviceMessage::Ack {
                token: 5,
                command: 0x42,
                status: AckStatus::UnknownCommand
            },
            DeviceMessage::Ack {
                token: 6,
                command: 0x02,
                status: AckStatus::BadArgument
            },
        ]
    );
}
