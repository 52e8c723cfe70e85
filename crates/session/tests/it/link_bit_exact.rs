//! 17 IMUs at 1 kHz ACC/GYR and 100 Hz MAG for 60 simulated seconds through the real link and decoder:
//! nothing is lost and every decoded raw value equals what the simulated chips produced.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use handmocap_protocol::{ImuConfig, ImuId};
use handmocap_session::device::sim::SimConfig;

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
        assert!(
            view.decoded_acc_gyr(imu) >= 60_000,
            "{imu}: {}",
            view.decoded_acc_gyr(imu)
        );
        assert!(
            view.decoded_mag(imu) >= 6_000,
            "{imu}: {}",
            view.decoded_mag(imu)
        );
        let l = log.imu(imu);
        assert_eq!(l.total_lost_acc_gyr() + l.total_lost_mag(), 0);
        let (acc, mag) = view.assert_equal_to_the_chips(log, imu);
        compared += acc;
        compared_mag += mag;
    }
    assert!(compared >= 17 * 60_000, "compared {compared}");
    assert!(compared_mag >= 17 * 6_000, "compared {compared_mag}");
}

#[test]
fn magnetometer_samples_carry_the_time_the_ak8963_measured_them() {
    let tmp = tempfile::tempdir().unwrap();
    let config = SimConfig {
        keep_raw: true,
        ..SimConfig::default()
    };
    let outcome = common::record_session(&tmp.path().join("s"), &config, 2.0);
    let (imus, damage) =
        handmocap_session::derive::reprocess::calibrated_samples(&outcome.dir).unwrap();
    assert!(damage.is_none());
    let sim = outcome.sim.as_ref().unwrap();
    let unit = sim.unit();
    let mut phases = std::collections::BTreeSet::new();
    let mut worst_without_ms: f64 = 0.0;
    for s in &imus {
        let ticks: std::collections::HashMap<u32, u64> =
            unit.log().imu(s.imu).mag_ticks.iter().copied().collect();
        assert!(s.mag.len() > 150, "{}: {} mag samples", s.imu, s.mag.len());
        for m in &s.mag {
            let measured_s = ticks[&m.index] as f64 * 1e-3;
            assert!(
                (m.t_s - measured_s).abs() < 1e-9,
                "{} mag {}: {} s, measured at {measured_s} s",
                s.imu,
                m.index,
                m.t_s
            );
            worst_without_ms =
                worst_without_ms.max((f64::from(m.index) / 100.0 - measured_s).abs() * 1e3);
        }
        phases.insert(ticks[&s.mag[0].index]);
    }
    println!(
        "MAG timestamps exact for {} IMUs with {} different phases; index / 100 Hz alone would be \
         up to {worst_without_ms:.0} ms off",
        imus.len(),
        phases.len()
    );
    assert!(phases.len() > 3 && worst_without_ms >= 5.0);
}
