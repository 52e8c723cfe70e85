//! Round trips of every message, the byte orders of the sample records, and typed errors for
//! truncated or invalid payloads.

use super::*;
use crate::frame::{FrameParser, ParsedFrame};

fn round_trip(msg: DeviceMessage) {
    let mut bytes = Vec::new();
    msg.encode(&mut bytes);
    let mut p = FrameParser::new();
    p.push(&bytes);
    match p.next_frame() {
        Some(ParsedFrame::Frame { kind, payload, .. }) => {
            assert_eq!(DeviceMessage::parse(kind, payload), Ok(msg));
        }
        other => panic!("no frame: {other:?}"),
    }
}

#[test]
fn every_device_message_round_trips() {
    round_trip(DeviceMessage::Ack {
        token: 3,
        command: kind::CONFIGURE,
        status: AckStatus::Busy,
    });
    round_trip(DeviceMessage::DeviceInfo {
        token: 1,
        info: DeviceInfo {
            protocol_version: 1,
            firmware: [1, 2, 3],
            hardware_revision: 2,
            serial: "HMC-0001".into(),
            streaming: false,
        },
    });
    round_trip(DeviceMessage::UnitInfo {
        token: 0,
        info: UnitInfo {
            slot: UnitSlot::Port(2),
            present: true,
            unit_id: 0xDEAD_BEEF,
            imus: vec![ImuCalibration::IDENTITY; 3],
        },
    });
    round_trip(DeviceMessage::ImuData(ImuData {
        imu: ImuId::FOREARM,
        seq: 65535,
        t_dev_us: 1 << 40,
        first_index: 12345,
        records: vec![
            RawAccGyr {
                acc: [-32768, 0, 32767],
                temp: -5,
                gyr: [1, -1, 300],
            };
            36
        ],
        mag_first_index: 77,
        mags: vec![RawMag {
            st1: 1,
            raw: [-100, 200, -32760],
            st2: 0x10,
        }],
    }));
    for e in [
        DeviceEvent::StreamStarted { t_dev_us: 5 },
        DeviceEvent::StreamStopped {
            t_dev_us: 9,
            next_index: [(7, 3); ImuId::COUNT],
        },
        DeviceEvent::UnitUnplugged {
            t_dev_us: 6,
            slot: UnitSlot::Forearm,
            next_index: None,
        },
        DeviceEvent::UnitUnplugged {
            t_dev_us: 6,
            slot: UnitSlot::Port(2),
            next_index: Some([(1, 2), (3, 4), (5, 6)]),
        },
        DeviceEvent::UnitPlugged {
            t_dev_us: 6,
            slot: UnitSlot::Forearm,
            first_index: Some([(70, 7), (0, 0), (0, 0)]),
        },
        DeviceEvent::FifoOverflow {
            t_dev_us: 7,
            imu: ImuId::BASE,
            mag: true,
            first_lost_index: 9,
            lost: 10,
        },
        DeviceEvent::TxOverflow {
            t_dev_us: 8,
            frames_dropped: 4,
        },
        DeviceEvent::MagTiming {
            t_dev_us: 8,
            imu: ImuId::FOREARM,
            offset_us: 7000,
        },
    ] {
        round_trip(DeviceMessage::Event(e));
    }
}

#[test]
fn fifo_bytes_are_big_endian_and_mag_bytes_little_endian() {
    let r = RawAccGyr {
        acc: [0x0102, 0, 0],
        temp: 0,
        gyr: [0, 0, 0x0304],
    };
    let b = r.to_fifo_bytes();
    assert_eq!((b[0], b[1], b[12], b[13]), (1, 2, 3, 4));
    let m = RawMag {
        st1: 1,
        raw: [0x0102, 0, 0],
        st2: 0,
    };
    assert_eq!(m.to_bytes()[1..3], [2, 1]);
}

#[test]
fn truncated_or_invalid_payloads_are_typed_errors() {
    assert!(matches!(
        DeviceMessage::parse(kind::IMU_DATA, &[0, 0, 1]),
        Err(MessageError::Truncated { .. })
    ));
    assert!(matches!(
        DeviceMessage::parse(kind::IMU_DATA, &[17; 23]),
        Err(MessageError::Invalid { field: "imu", .. })
    ));
    assert_eq!(
        DeviceMessage::parse(0x42, &[]),
        Err(MessageError::UnknownKind(0x42))
    );
    let mut cmd = Vec::new();
    Command::SetPortPower { port: 1, on: true }.encode(9, &mut cmd);
    assert_eq!(
        Command::parse(kind::SET_PORT_POWER, &cmd[6..cmd.len() - 4]),
        Ok((9, Command::SetPortPower { port: 1, on: true }))
    );
}
