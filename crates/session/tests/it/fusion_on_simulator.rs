//! The whole orientation path (decoded frames → SI units and strip calibration → VQF-class filter) on
//! simulated recordings with realistic sensor errors, scored against the simulator's true sensor
//! orientations with the BROAD error metric. A magnetic disturbance must not corrupt inclination.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use glam::DQuat;

use handmocap_core::anatomy::{Finger, StripPosition};
use handmocap_core::fusion::FilterParams;
use handmocap_core::pipeline::Pipeline;
use handmocap_protocol::{Decoded, DeviceEvent, DeviceMessage, GyrRange, ImuConfig, ImuId};
use handmocap_session::broad::error_angles;
use handmocap_session::device::sim::{MoveKind, ScenarioKind, SimConfig};

struct Errors {
    inclination_rmse_deg: f64,
    heading_rmse_deg: f64,
    worst_inclination_deg: f64,
}

/// RMS errors over all IMUs, from `from_s` on, at the 100 Hz truth instants; inside `window` only if given.
fn score(config: &SimConfig, seconds: f64, from_s: f64, window: Option<(f64, f64)>) -> Errors {
    let view = common::run_sim(config, ImuConfig::default(), seconds);
    let unit = view.link.transport().unit();
    let truth = unit.truth().expect("truth recorded");
    let units = view.link.units();
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let mut pipeline = Pipeline::new(&configs, &units, &FilterParams::default()).unwrap();
    let mut sums = (0.0, 0.0, 0usize);
    let mut worst = 0.0f64;
    // The stream's start: each chip's clock is fitted from there, its samples put on the stream's
    // slots (the truth's 1 kHz ticks).
    let t_dev_us = view.stream_start_us.unwrap();
    pipeline.push(
        &Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted {
            t_dev_us,
        })),
        &mut |_| {},
    );
    for frame in &view.frames {
        let item = Decoded::Message(DeviceMessage::ImuData(frame.clone()));
        pipeline.push(&item, &mut |u| {
            if u.index % 10 != 0 || u.t_s < from_s {
                return;
            }
            if let Some((a, b)) = window
                && !(u.t_s >= a && u.t_s < b)
            {
                return;
            }
            let Some(row) = truth.rows.get((u.index / 10) as usize) else {
                return;
            };
            let seg = unit.segment_of(u.imu).unwrap();
            let true_q: DQuat =
                row.world_from_carrier[seg] * unit.true_segment_from_sensor(u.imu).unwrap();
            let e = error_angles(u.world_from_sensor, true_q);
            sums.0 += e.inclination_rad.powi(2);
            sums.1 += e.heading_rad.powi(2);
            sums.2 += 1;
            worst = worst.max(e.inclination_rad.to_degrees());
        });
    }
    assert!(sums.2 > 1000);
    Errors {
        inclination_rmse_deg: (sums.0 / sums.2 as f64).sqrt().to_degrees(),
        heading_rmse_deg: (sums.1 / sums.2 as f64).sqrt().to_degrees(),
        worst_inclination_deg: worst,
    }
}

#[test]
fn mixed_motion_with_realistic_sensor_errors_is_tracked_within_two_degrees() {
    let config = SimConfig {
        scenario: ScenarioKind::Mixed,
        seed: 5,
        record_truth: true,
        ..SimConfig::default()
    };
    let e = score(&config, 40.0, 10.0, None);
    println!(
        "mixed: inclination RMSE {:.3}°, heading RMSE {:.3}°, worst inclination {:.2}°",
        e.inclination_rmse_deg, e.heading_rmse_deg, e.worst_inclination_deg
    );
    assert!(e.inclination_rmse_deg < 1.0, "{}", e.inclination_rmse_deg);
    assert!(e.heading_rmse_deg < 2.0, "{}", e.heading_rmse_deg);
}

#[test]
fn a_magnet_near_the_hand_leaves_inclination_untouched() {
    let mut config = SimConfig {
        scenario: ScenarioKind::Mixed,
        seed: 5,
        record_truth: true,
        magnetic_disturbance: true,
        ..SimConfig::default()
    };
    // The disturbance is present from 40 % to 70 % of the 60 s scenario.
    let during = Some((24.0, 42.0));
    let disturbed = score(&config, 45.0, 10.0, during);
    config.magnetic_disturbance = false;
    let clean = score(&config, 45.0, 10.0, during);
    println!(
        "inclination RMSE during the disturbance {:.3}° (clean {:.3}°); heading {:.3}° (clean {:.3}°)",
        disturbed.inclination_rmse_deg,
        clean.inclination_rmse_deg,
        disturbed.heading_rmse_deg,
        clean.heading_rmse_deg
    );
    assert!(disturbed.inclination_rmse_deg < 1.0);
    assert!((disturbed.inclination_rmse_deg - clean.inclination_rmse_deg).abs() < 0.25);
}

/// The index finger's sensors' inclination error (°, mean and worst) in the 4 s from each fast
/// fist of `mixed` seed 5 at `typical`, with a ±250 °/s gyroscope, whose fists saturate it; the
/// saturated stretches and the 0.2 s after each (flagged, not trusted) left out. Also how many
/// stretches were bridged.
fn inclination_after_fast_fists(bridge: bool) -> (f64, f64, u64) {
    let config = SimConfig {
        scenario: ScenarioKind::Mixed,
        seed: 5,
        record_truth: true,
        ..SimConfig::default()
    };
    let imu_config = ImuConfig {
        gyr_range: GyrRange::Dps250,
        ..ImuConfig::default()
    };
    let view = common::run_sim(&config, imu_config, 60.0);
    let unit = view.link.transport().unit();
    let truth = unit.truth().expect("truth recorded");
    let fists: Vec<f64> = unit
        .motion()
        .scenario()
        .fast_moves()
        .iter()
        .filter(|m| m.kind == MoveKind::Fist)
        .map(|m| m.start_s)
        .collect();
    assert!(!fists.is_empty());
    let configs: Vec<(ImuId, ImuConfig)> = ImuId::all().map(|i| (i, imu_config)).collect();
    let params = FilterParams {
        bridge_saturation: bridge,
        ..FilterParams::default()
    };
    let mut pipeline = Pipeline::new(&configs, &view.link.units(), &params).unwrap();
    let t_dev_us = view.stream_start_us.unwrap();
    pipeline.push(
        &Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted {
            t_dev_us,
        })),
        &mut |_| {},
    );
    let index: Vec<ImuId> = StripPosition::ALL
        .iter()
        .map(|p| ImuId::strip(Finger::Index.index() as u8, *p).unwrap())
        .collect();
    let (mut sum, mut n, mut worst) = (0.0, 0usize, 0.0f64);
    // Each sensor's last saturated sample: the stretch itself and the 0.2 s after it are flagged.
    let mut last_saturated = std::collections::HashMap::new();
    for frame in view.frames.iter().filter(|f| index.contains(&f.imu)) {
        let item = Decoded::Message(DeviceMessage::ImuData(frame.clone()));
        pipeline.push(&item, &mut |u| {
            if u.saturated {
                last_saturated.insert(u.imu, u.t_s);
            }
            let flagged = last_saturated.get(&u.imu).is_some_and(|t| u.t_s - t < 0.2);
            let after_a_fist = fists.iter().any(|&t| (t..t + 4.0).contains(&u.t_s));
            if u.index % 10 != 0 || !after_a_fist || flagged {
                return;
            }
            let Some(row) = truth.rows.get((u.index / 10) as usize) else {
                return;
            };
            let seg = unit.segment_of(u.imu).unwrap();
            let true_q =
                row.world_from_carrier[seg] * unit.true_segment_from_sensor(u.imu).unwrap();
            let e = error_angles(u.world_from_sensor, true_q)
                .inclination_rad
                .to_degrees();
            sum += e;
            n += 1;
            worst = worst.max(e);
        });
    }
    let bridges = index
        .iter()
        .map(|i| pipeline.channel(*i).status().filter.saturation_bridges)
        .sum();
    (sum / n as f64, worst, bridges)
}

#[test]
fn a_fast_fist_that_saturates_the_gyroscope_is_bridged_once_the_finger_is_still() {
    let (bridged, bridged_worst, bridges) = inclination_after_fast_fists(true);
    let (left, left_worst, _) = inclination_after_fast_fists(false);
    println!(
        "index finger's sensors, 4 s from each fast fist at ±250 °/s: inclination error mean \
         {bridged:.2}° (worst {bridged_worst:.1}°) bridged ({bridges} bridges), {left:.2}° (worst \
         {left_worst:.1}°) left to the slow correction"
    );
    assert!(bridges > 0);
    assert!(bridged < 0.25 * left, "{bridged}° vs {left}°");
    assert!(bridged < 5.0, "{bridged}°");
}
