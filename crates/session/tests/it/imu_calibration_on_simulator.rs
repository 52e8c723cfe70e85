//! In-app calibration on the simulator: the gyroscope bias left after the strip's factory calibration is
//! found from a rest period, and a rotation recording yields a magnetometer hard/soft-iron calibration
//! close to the chip's true errors, with a quality verdict a therapist can act on.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use glam::DVec3;

use handmocap_core::fusion::FilterParams;
use handmocap_core::imu::{
    AccGyrSample, GyroBiasEstimator, GyroBiasParams, ImuCalibrationSet, ImuProcessor,
    MagCalibrationVerdict, MagSample, fit_mag_calibration,
};
use handmocap_core::pipeline::Pipeline;
use handmocap_protocol::{Decoded, DeviceMessage, ImuConfig, ImuId};
use handmocap_session::derive::calibrate::{Routine, calibrate_session, save_to_store};
use handmocap_session::device::sim::{Realism, ScenarioKind, SimConfig};
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::calibration_store::CalibrationStore;

fn samples(
    view: &common::HostView,
    imu: ImuId,
    calibration: ImuCalibrationSet,
) -> (Vec<AccGyrSample>, Vec<MagSample>) {
    let mut p = ImuProcessor::new(imu, ImuConfig::default(), calibration);
    let (mut a, mut m) = (Vec::new(), Vec::new());
    for f in view.frames.iter().filter(|f| f.imu == imu) {
        p.process(f, &mut a, &mut m);
    }
    (a, m)
}

#[test]
fn the_residual_gyroscope_bias_is_found_at_rest() {
    let config = SimConfig {
        scenario: ScenarioKind::Rest,
        seed: 21,
        ..SimConfig::default()
    };
    let view = common::run_sim(&config, ImuConfig::default(), 6.0);
    let unit = view.link.transport().unit();
    let units = view.link.units();
    let mut worst = 0.0f64;
    for imu in [ImuId::BASE, ImuId::new(5).unwrap(), ImuId::FOREARM] {
        let stored = units.iter().find(|u| u.slot == imu.slot()).unwrap();
        let k = imu.slot().imus().iter().position(|i| *i == imu).unwrap();
        let cal = ImuCalibrationSet::from_stored(&stored.imus[k]);
        let (acc_gyr, _) = samples(&view, imu, cal);
        let mut est = GyroBiasEstimator::new(GyroBiasParams::default(), 1e-3).unwrap();
        for s in &acc_gyr {
            est.push(s.gyr_rad_s, s.acc_m_s2);
        }
        let found = est
            .latest()
            .expect("a rest window completes in 6 s")
            .bias_rad_s;
        // What a perfectly calibrated gyro would read at rest is zero; the truth of the residual is
        // the calibrated reading of the chip's true bias.
        let e = unit.true_errors(imu).unwrap();
        let truth = cal.gyr.apply(e.gyr_bias_rad_s);
        let err = (found - truth).length();
        println!(
            "{imu}: residual bias {:.4} °/s, found within {:.4} °/s",
            truth.length().to_degrees(),
            err.to_degrees()
        );
        // The bias random-walks by about 0.003 °/s/√s, so compare within 0.02 °/s.
        assert!(err.to_degrees() < 0.02, "{imu}: {err} rad/s off");
        // After correcting, the calibrated gyro reads ~0 at rest.
        let corrected = cal.gyr.with_residual_bias(found).unwrap();
        assert!(corrected.apply(e.gyr_bias_rad_s).length().to_degrees() < 0.02);
        worst = worst.max(err);
    }
    assert!(worst > 0.0);
}

#[test]
fn the_live_filter_learns_the_residual_gyroscope_bias_while_the_hand_rests() {
    // What the Live screen's "Gyro bias" column shows and `session.json` stores: the live chain's
    // own estimate, learned whenever a sensor rests, against the chip's true residual.
    let config = SimConfig {
        scenario: ScenarioKind::Rest,
        seed: 21,
        ..SimConfig::default()
    };
    let view = common::run_sim(&config, ImuConfig::default(), 20.0);
    let unit = view.link.transport().unit();
    let units = view.link.units();
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let mut chain = Pipeline::new(&configs, &units, &FilterParams::default()).unwrap();
    for f in &view.frames {
        chain.push(
            &Decoded::Message(DeviceMessage::ImuData(f.clone())),
            &mut |_| {},
        );
    }
    let (mut worst, mut largest) = (0.0f64, 0.0f64);
    for imu in ImuId::all() {
        let stored = units.iter().find(|u| u.slot == imu.slot()).unwrap();
        let k = imu.slot().imus().iter().position(|i| *i == imu).unwrap();
        let cal = ImuCalibrationSet::from_stored(&stored.imus[k]);
        let truth = cal.gyr.apply(unit.true_errors(imu).unwrap().gyr_bias_rad_s);
        let status = chain.channel(imu).status().filter;
        assert!(status.rest_detected, "{imu} rests");
        let err = (status.gyr_bias_rad_s - truth).length().to_degrees();
        worst = worst.max(err);
        largest = largest.max(truth.length().to_degrees());
        // The filter's own uncertainty covers its error.
        assert!(
            err <= 3.0 * status.gyr_bias_sigma_rad_s.to_degrees() + 0.01,
            "{imu}: {err:.4} °/s off, σ {:.4} °/s",
            status.gyr_bias_sigma_rad_s.to_degrees()
        );
    }
    println!(
        "live gyroscope bias after 20 s of rest: residual up to {largest:.3} °/s, learned within \
         {worst:.4} °/s on all 17 IMUs"
    );
    assert!(
        largest > 0.3,
        "the flash leaves a residual to learn: {largest}"
    );
    assert!(worst < 0.05, "learned within {worst} °/s");
}

#[test]
fn a_rotation_recording_calibrates_the_magnetometer() {
    let config = SimConfig {
        scenario: ScenarioKind::RotateAll,
        seed: 22,
        ..SimConfig::default()
    };
    let view = common::run_sim(&config, ImuConfig::default(), 60.0);
    let unit = view.link.transport().unit();
    let imu = ImuId::BASE;
    // Identity calibration: the fit sees the chip's raw (ASA-adjusted) field, as in the app.
    let mut cal = ImuCalibrationSet::identity();
    cal.mag_asa = unit.true_errors(imu).unwrap().mag_asa;
    let (_, mags) = samples(&view, imu, cal);
    let raw: Vec<DVec3> = mags.iter().map(|m| m.mag_ut).collect();
    let fit = fit_mag_calibration(&raw).unwrap();
    let e = unit.true_errors(imu).unwrap();
    let bias_err = (fit.calibration.bias_ut - e.mag_bias_ut).length();
    let norms: Vec<f64> = raw
        .iter()
        .map(|m| fit.calibration.apply(*m).length())
        .collect();
    let mean = norms.iter().sum::<f64>() / norms.len() as f64;
    let sd = (norms.iter().map(|n| (n - mean).powi(2)).sum::<f64>() / norms.len() as f64).sqrt();
    println!(
        "hard iron {:.2} µT found within {bias_err:.3} µT; |B| spread {:.3}% ; coverage {:.0}%",
        e.mag_bias_ut.length(),
        100.0 * sd / mean,
        100.0 * fit.quality.coverage_fraction
    );
    assert!(bias_err < 0.5, "hard iron off by {bias_err} µT");
    assert!(sd / mean < 0.01);
    assert_eq!(
        fit.verdict(),
        MagCalibrationVerdict::Good,
        "{}",
        fit.verdict().message()
    );

    // A recording at rest covers one direction only: refused or told to rotate more, never "good".
    let still = common::run_sim(
        &SimConfig {
            scenario: ScenarioKind::Rest,
            ..config
        },
        ImuConfig::default(),
        5.0,
    );
    let (_, mags) = samples(&still, imu, cal);
    let raw: Vec<DVec3> = mags.iter().map(|m| m.mag_ut).collect();
    match fit_mag_calibration(&raw) {
        Err(err) => println!("at rest: {err}"),
        Ok(f) => assert!(matches!(
            f.verdict(),
            MagCalibrationVerdict::NeedMoreRotation { .. }
        )),
    }
}

#[test]
fn calibrate_on_a_resting_session_removes_each_gyroscopes_bias_and_saves_it_per_unit() {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("rest");
    let config = SimConfig {
        scenario: ScenarioKind::Rest,
        seed: 31,
        ..SimConfig::default()
    };
    let rec = common::record_session(&session, &config, 6.0);
    let unit = rec.sim.as_ref().unwrap().unit();
    let result = calibrate_session(&session, Routine::GyroBias).unwrap();
    assert!(
        result.not_calibrated.is_empty(),
        "{:?}",
        result.not_calibrated
    );
    assert_eq!(result.calibrated.len(), ImuId::COUNT);
    let mut worst_before = 0.0f64;
    let mut worst_after = 0.0f64;
    let meta = SessionMeta::read(&session).unwrap();
    for c in &result.calibrated {
        let e = unit.true_errors(c.imu).unwrap();
        let old = meta
            .units
            .iter()
            .find(|u| u.slot == c.imu.slot())
            .and_then(|u| {
                let k = u.slot.imus().iter().position(|i| *i == c.imu)?;
                u.imus.get(k).copied()
            })
            .unwrap();
        let before = ImuCalibrationSet::from_stored(&old)
            .gyr
            .apply(e.gyr_bias_rad_s);
        let after = ImuCalibrationSet::from_stored(&c.calibration)
            .gyr
            .apply(e.gyr_bias_rad_s);
        worst_before = worst_before.max(before.length().to_degrees());
        worst_after = worst_after.max(after.length().to_degrees());
        // Accelerometer and magnetometer are left as they were.
        assert_eq!((c.calibration.acc, c.calibration.mag), (old.acc, old.mag));
    }
    println!(
        "gyro bias at rest, worst of 17 IMUs: {worst_before:.3} °/s with the stored calibration, \
         {worst_after:.4} °/s after `calibrate --gyro-bias`"
    );
    assert!(worst_after < 0.02, "{worst_after} °/s left");
    assert!(worst_before > 5.0 * worst_after);

    // Saved per unit; the store then overrides what the units report.
    let store = CalibrationStore::new(dir.path().join("store"));
    let written = save_to_store(&store, &meta, &result).unwrap();
    assert_eq!(written.len(), 7, "{written:?}");
    let mut units = meta.units.clone();
    let applied = store.apply(&mut units).unwrap();
    assert_eq!(applied.len(), 7);
    let base = units.iter().find(|u| u.slot == ImuId::BASE.slot()).unwrap();
    let base_new = result
        .calibrated
        .iter()
        .find(|c| c.imu == ImuId::BASE)
        .unwrap();
    assert_eq!(base.imus[0], base_new.calibration);
}

#[test]
fn calibrate_on_a_rotation_session_finds_the_hard_iron_and_refuses_a_still_one() {
    // In a uniform field the fit is exact to the noise; beside a typical steel table the field
    // changes across the cm the sensors move while the hand turns, and the fit with it.
    for (level, limit_ut) in [(Realism::Ideal, 0.5), (Realism::Typical, 2.5)] {
        hard_iron_is_found_at(level, limit_ut);
    }
}

fn hard_iron_is_found_at(level: Realism, limit_ut: f64) {
    let dir = tempfile::tempdir().unwrap();
    let rotating = dir.path().join("rotate");
    let config = SimConfig {
        scenario: ScenarioKind::RotateAll,
        seed: 32,
        realism_level: level,
        ..SimConfig::default()
    };
    let rec = common::record_session(&rotating, &config, 60.0);
    let unit = rec.sim.as_ref().unwrap().unit();
    let result = calibrate_session(&rotating, Routine::Magnetometer).unwrap();
    let mut worst = 0.0f64;
    for c in &result.calibrated {
        let e = unit.true_errors(c.imu).unwrap();
        let cal = ImuCalibrationSet::from_stored(&c.calibration).mag;
        worst = worst.max((cal.bias - e.mag_bias_ut).length());
    }
    println!(
        "magnetometer, {}: {} of 17 calibrated, hard iron within {worst:.3} µT; not calibrated: {:?}",
        level.name(),
        result.calibrated.len(),
        result.not_calibrated
    );
    assert!(result.calibrated.len() >= 15, "{:?}", result.not_calibrated);
    assert!(
        worst < limit_ut,
        "{}: hard iron off by {worst} µT",
        level.name()
    );

    let still = dir.path().join("still");
    common::record_session(
        &still,
        &SimConfig {
            scenario: ScenarioKind::Rest,
            ..config
        },
        5.0,
    );
    let result = calibrate_session(&still, Routine::Magnetometer).unwrap();
    assert!(result.calibrated.is_empty(), "{:?}", result.calibrated);
    assert!(
        result
            .not_calibrated
            .iter()
            .all(|n| !n.reason.is_empty() && !n.reason.contains("good")),
        "{:?}",
        result.not_calibrated
    );
}
