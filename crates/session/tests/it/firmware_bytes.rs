//! The simulator runs the firmware core (`handmocap-firmware`) on register-level chip models. The host
//! must not be able to tell it from the emulator it replaced: for the same seeds, the bytes a host
//! receives are the same, byte for byte, including under strip unplugging, a USB drop and corruption.
//!
//! The digests below were printed by this same test at commit 5577c19, whose simulator was a
//! hand-written emulator of the firmware (`device/sim/base_unit.rs` before the firmware core).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_core::anatomy::Finger;
use handmocap_protocol::{AccRange, Dlpf, ImuConfig, ImuId};
use handmocap_session::device::sim::{
    FaultPlan, Realism, SensorRealism, SimConfig, received_bytes,
};

fn digest(config: &SimConfig, imu: ImuConfig, seconds: f64) -> (usize, u32) {
    let bytes = received_bytes(config, imu, seconds).unwrap();
    (bytes.len(), crc32fast::hash(&bytes))
}

/// The emulator sampled every chip on one exact clock: the realism level that keeps it.
fn exact_clocks() -> SimConfig {
    SimConfig {
        realism_level: Realism::Ideal,
        ..SimConfig::default()
    }
}

fn cases() -> Vec<(&'static str, SimConfig, ImuConfig, f64)> {
    let faults = FaultPlan::parse("unplug:index@0.5-1.0,usb-drop@1.5-1.6,corrupt:0.00002").unwrap();
    vec![
        (
            "17 IMUs, realistic, defaults",
            exact_clocks(),
            ImuConfig::default(),
            3.0,
        ),
        (
            "ideal sensors, 41 Hz DLPF, ±4 g, three strips",
            SimConfig {
                realism: SensorRealism::Ideal,
                seed: 7,
                forearm: false,
                ..exact_clocks().with_strips(&[Finger::Thumb, Finger::Index, Finger::Ring])
            },
            ImuConfig {
                dlpf: Dlpf::Hz41,
                acc_range: AccRange::G4,
                ..ImuConfig::default()
            },
            2.0,
        ),
        (
            "unplug, USB drop, corruption",
            SimConfig {
                seed: 3,
                faults,
                ..exact_clocks()
            },
            ImuConfig::default(),
            2.5,
        ),
    ]
}

#[test]
fn the_host_receives_the_same_bytes_as_from_the_emulator_it_replaced() {
    let expected: [(usize, u32); 3] = [
        (929_496, 0xd2c2_35bd),
        (365_932, 0xd02e_9a18),
        (715_139, 0x5d5e_1df9),
    ];
    let mut got = Vec::new();
    for (name, config, imu, seconds) in cases() {
        let d = digest(&config, imu, seconds);
        println!("{name}: {} bytes, CRC-32 {:08x}", d.0, d.1);
        got.push((name, d));
    }
    for ((name, d), want) in got.into_iter().zip(expected) {
        assert_eq!(d, want, "{name}");
    }
}

/// The firmware core's SPI work per polling period with 17 IMUs at 1 kHz, counted on the simulated
/// board: per IMU, FIFO_COUNT (3 bytes), the FIFO read of ten 22-byte records with the magnetometer's
/// bytes in them (1 + 220) and INT_STATUS (2): 226 bytes, so 3 842 bytes per 10 ms for 17 IMUs
/// (docs/HARDWARE.md turns this into time and cycles).
#[test]
fn the_firmware_moves_226_spi_bytes_per_imu_and_polling_period_at_1_khz() {
    let config = SimConfig::default();
    let view = crate::common::run_sim(&config, ImuConfig::default(), 4.0);
    assert!(
        view.gaps.is_empty(),
        "{:?}",
        &view.gaps[..view.gaps.len().min(3)]
    );
    let unit = view.link.transport().unit();
    // Ten samples per IMU and period, all delivered.
    let periods = view.decoded_acc_gyr(ImuId::BASE) as f64 / 10.0;
    let streamed_s = periods / 100.0;
    let per_period = unit.spi_bytes() as f64 / periods;
    println!(
        "{} SPI bytes in {streamed_s:.2} s: {per_period:.0} per 10 ms",
        unit.spi_bytes()
    );
    // Boot, configuration and stream start add a few bytes per period over 4 s.
    assert!(
        (3842.0..3842.0 + 40.0).contains(&per_period),
        "{per_period:.1} bytes per period"
    );
}

/// Below 1 kHz the chip samples every 1, 2, 5 or 10 ms (so the I2C master reads every magnetometer
/// measurement once) and the firmware keeps every `ratio`-th record: 200 Hz (chip 200 Hz), 250 Hz
/// (chip 500 Hz, every 2nd) and 50 Hz (chip 100 Hz, every 2nd). Every sample arrives, bit for bit, the
/// magnetometer at 100 Hz, and each MagTiming within one chip sample period after the measurement.
#[test]
fn below_1_khz_every_sample_and_every_magnetometer_measurement_arrives() {
    use handmocap_protocol::frame::{FrameParser, ParsedFrame};
    use handmocap_protocol::{DeviceEvent, DeviceMessage};
    for (divider, chip_period_ms) in [(4u8, 5u64), (3, 2), (19, 10)] {
        let config = SimConfig {
            keep_raw: true,
            ..SimConfig::default().with_strips(&[Finger::Index])
        };
        let imu_config = ImuConfig {
            rate_divider: divider,
            ..ImuConfig::default()
        };
        let rate_hz = imu_config.rate_hz();
        let view = crate::common::run_sim(&config, imu_config, 3.0);
        assert!(view.gaps.is_empty(), "{rate_hz} Hz: {:?}", &view.gaps[..1]);
        let unit = view.link.transport().unit();
        let mut compared = (0u64, 0u64);
        for imu in [ImuId::BASE, ImuId::new(4).unwrap(), ImuId::FOREARM] {
            assert!(
                view.decoded_acc_gyr(imu) as f64 >= 0.99 * 3.0 * rate_hz,
                "{imu} at {rate_hz} Hz: {}",
                view.decoded_acc_gyr(imu)
            );
            assert!(
                view.decoded_mag(imu) >= 297,
                "{imu}: {}",
                view.decoded_mag(imu)
            );
            let (acc, mag) = view.assert_equal_to_the_chips(unit.log(), imu);
            compared.0 += acc;
            compared.1 += mag;
        }
        // The same run again for its bytes: when each magnetometer's sample 0 was measured.
        let bytes = received_bytes(&config, imu_config, 0.05).unwrap();
        let mut parser = FrameParser::new();
        parser.push(&bytes);
        let mut timings = 0;
        while let Some(item) = parser.next_frame() {
            let ParsedFrame::Frame { kind, payload, .. } = item else {
                continue;
            };
            if let Ok(DeviceMessage::Event(DeviceEvent::MagTiming { imu, offset_us, .. })) =
                DeviceMessage::parse(kind, payload)
            {
                let measured_ms = unit.log().imu(imu).mag_ticks[0].1;
                let late_ms = i64::from(offset_us / 1000) - measured_ms as i64;
                assert!(
                    offset_us % 1000 == 0 && (0..chip_period_ms as i64).contains(&late_ms),
                    "{imu} at {rate_hz} Hz: MagTiming {offset_us} µs, measured at {measured_ms} ms"
                );
                timings += 1;
            }
        }
        assert_eq!(timings, 5, "{rate_hz} Hz");
        println!(
            "{rate_hz} Hz: {} samples and {} magnetometer samples equal the chips', MagTiming at \
             most {} ms late",
            compared.0,
            compared.1,
            chip_period_ms - 1
        );
    }
}
