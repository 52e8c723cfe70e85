//! 17 IMUs at 1 kHz ACC/GYR and 100 Hz MAG for 60 simulated seconds through the real link and decoder:
//! nothing is lost and every decoded raw value equals what the simulated chips produced.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use handmocap_protocol::{ImuConfig, ImuId};
use handmocap_session::device::sim::{Realism, SimConfig};

#[test]
fn seventeen_imus_for_sixty_seconds_arrive_complete_and_bit_exact() {
    let config = SimConfig {
        keep_raw: true,
        ..SimConfig::default()
    };
    let view = common::run_sim(&config, ImuConfig::default(), 60.0);
    assert!(
        view.gaps.is_empty(),
        "gaps: {:?}",
        &view.gaps[..view.gaps.len().min(5)]
    );
    assert_eq!(view.rejected_bytes, 0);
    let unit = view.link.transport().unit();
    let log = unit.log();
    let mut compared = 0u64;
    let mut compared_mag = 0u64;
    for imu in ImuId::all() {
        // Each chip samples on its own clock, within ±1 % of nominal.
        assert!(
            view.decoded_acc_gyr(imu) >= 59_400,
            "{imu}: {}",
            view.decoded_acc_gyr(imu)
        );
        assert!(
            view.decoded_mag(imu) >= 5_940,
            "{imu}: {}",
            view.decoded_mag(imu)
        );
        let l = log.imu(imu);
        assert_eq!(view.decoded_acc_gyr(imu), l.produced_acc_gyr, "{imu}");
        assert_eq!(view.decoded_mag(imu), l.produced_mag, "{imu}");
        assert_eq!(l.total_lost_acc_gyr() + l.total_lost_mag(), 0);
        let (acc, mag) = view.assert_equal_to_the_chips(log, imu);
        compared += acc;
        compared_mag += mag;
    }
    assert!(compared >= 17 * 59_400, "compared {compared}");
    assert!(compared_mag >= 17 * 5_940, "compared {compared_mag}");
}

/// Records `seconds` at `level` and compares each MAG sample's host time with the tick the
/// simulated AK8963 measured it in. Returns the worst difference after the first second, ms, the
/// worst of `index / 100 Hz` alone, ms, and how many different phases the magnetometers had.
fn mag_time_errors(level: Realism, seconds: f64) -> (f64, f64, usize) {
    let tmp = tempfile::tempdir().unwrap();
    let config = SimConfig {
        keep_raw: true,
        realism_level: level,
        ..SimConfig::default()
    };
    let outcome = common::record_session(&tmp.path().join("s"), &config, seconds);
    let (imus, damage) =
        handmocap_session::derive::reprocess::calibrated_samples(&outcome.dir).unwrap();
    assert!(damage.is_none());
    let sim = outcome.sim.as_ref().unwrap();
    let unit = sim.unit();
    let mut phases = std::collections::BTreeSet::new();
    let (mut worst_ms, mut worst_without_ms): (f64, f64) = (0.0, 0.0);
    for s in &imus {
        let ticks: std::collections::HashMap<u32, u64> =
            unit.log().imu(s.imu).mag_ticks.iter().copied().collect();
        assert!(
            s.mag.len() as f64 > 75.0 * seconds,
            "{}: {} mag samples",
            s.imu,
            s.mag.len()
        );
        for m in &s.mag {
            let measured_s = ticks[&m.index] as f64 * 1e-3;
            if measured_s >= 1.0 {
                worst_ms = worst_ms.max((m.t_s - measured_s).abs() * 1e3);
            }
            worst_without_ms =
                worst_without_ms.max((f64::from(m.index) / 100.0 - measured_s).abs() * 1e3);
        }
        phases.insert(ticks[&s.mag[0].index]);
    }
    (worst_ms, worst_without_ms, phases.len())
}

#[test]
fn magnetometer_samples_carry_the_time_the_ak8963_measured_them() {
    // Exact clocks: the MagTiming event gives each magnetometer's phase, and the times are exact.
    let (worst_ms, worst_without_ms, phases) = mag_time_errors(Realism::Ideal, 2.0);
    println!(
        "ideal: MAG timestamps within {worst_ms:.1e} ms with {phases} different phases; index / \
         100 Hz alone would be up to {worst_without_ms:.0} ms off"
    );
    assert!(worst_ms < 1e-6, "{worst_ms} ms");
    assert!(phases > 3 && worst_without_ms >= 5.0);
    // Each chip on its own clock (the AK8963 measuring on the MPU's, up to 1 % off): the host's
    // fit of each chip's clock places them within the tick they were measured in (the simulator
    // logs whole ticks).
    let (worst_ms, worst_without_ms, _) = mag_time_errors(Realism::Typical, 6.0);
    println!(
        "typical: MAG timestamps within {worst_ms:.2} ms after the first second; index / 100 Hz \
         alone would be up to {worst_without_ms:.0} ms off"
    );
    assert!(worst_ms < 1.5, "{worst_ms} ms");
}
