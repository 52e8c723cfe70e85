//! In-app calibration on the simulator: the gyroscope bias left after the strip's factory calibration is
//! found from a rest period, and a rotation recording yields a magnetometer hard/soft-iron calibration
//! close to the chip's true errors, with a quality verdict a therapist can act on.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use glam::DVec3;

use handmocap::device::sim::{ScenarioKind, SimConfig};
use handmocap::imu::{
    AccGyrSample, GyroBiasEstimator, GyroBiasParams, ImuCalibrationSet, ImuProcessor,
    MagCalibrationVerdict, MagSample, fit_mag_calibration,
};
use handmocap::protocol::{ImuConfig, ImuId};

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
