//! The simulator runs the firmware core (`handmocap-firmware`) on register-level chip models. The host
//! must not be able to tell it from the emulator it replaced: for the same seeds, the bytes a host
//! receives are the same, byte for byte, including under strip unplugging, a USB drop and corruption.
//!
//! The digests below were printed by this same test at commit 5577c19, whose simulator was a
//! hand-written emulator of the firmware (`device/sim/base_unit.rs` before the firmware core).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_core::anatomy::Finger;
use handmocap_protocol::{AccRange, Dlpf, ImuConfig, ImuId};
use handmocap_session::device::sim::{FaultPlan, SensorRealism, SimConfig, received_bytes};

fn digest(config: &SimConfig, imu: ImuConfig, seconds: f64) -> (usize, u32) {
    let bytes = received_bytes(config, imu, seconds).unwrap();
    (bytes.len(), crc32fast::hash(&bytes))
}

fn cases() -> Vec<(&'static str, SimConfig, ImuConfig, f64)> {
    let faults = FaultPlan::parse("unplug:index@0.5-1.0,usb-drop@1.5-1.6,corrupt:0.00002").unwrap();
    vec![
        (
            "17 IMUs, realistic, defaults",
            SimConfig::default(),
            ImuConfig::default(),
            3.0,
        ),
        (
            "ideal sensors, 200 Hz, 41 Hz DLPF, ±4 g, three strips",
            SimConfig {
                realism: SensorRealism::Ideal,
                seed: 7,
                forearm: false,
                ..SimConfig::default().with_strips(&[Finger::Thumb, Finger::Index, Finger::Ring])
            },
            ImuConfig {
                rate_divider: 4,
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
                ..SimConfig::default()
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
        (140_812, 0xaf58_3938),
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
/// board: per IMU, ten magnetometer data-ready checks (2 bytes each), one magnetometer read (9),
/// INT_STATUS (2), FIFO_COUNT (3) and the FIFO read of ten records (1 + 140): 175 bytes, so 2 975
/// bytes per 10 ms for 17 IMUs (docs/HARDWARE.md turns this into time and cycles).
#[test]
fn the_firmware_moves_175_spi_bytes_per_imu_and_polling_period_at_1_khz() {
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
    // Boot, configuration and stream start add about 1 byte per period over 4 s.
    assert!(
        (2975.0..2975.0 + 40.0).contains(&per_period),
        "{per_period:.1} bytes per period"
    );
}
