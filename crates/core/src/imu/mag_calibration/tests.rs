//! Fits of synthetic rotation recordings with known hard and soft iron, the refusals and verdicts,
//! the live calibration and the coverage grid.

use super::*;
use glam::DQuat;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

const FIELD_UT: f64 = 49.8;
const HARD_IRON_UT: DVec3 = DVec3::new(12.0, -7.0, 20.0);
const NOISE_UT: f64 = 0.3;

/// Symmetric soft-iron distortion with eigenvalues 0.85, 1.0, 1.15 along tilted axes.
fn soft_iron() -> DMat3 {
    let r = DMat3::from_quat(DQuat::from_euler(glam::EulerRot::ZYX, 0.7, -0.4, 0.3));
    r * DMat3::from_diagonal(DVec3::new(0.85, 1.0, 1.15)) * r.transpose()
}

fn random_unit(rng: &mut Xoshiro256PlusPlus) -> DVec3 {
    loop {
        let v = DVec3::new(
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        );
        if let Some(u) = v.try_normalize() {
            return u;
        }
    }
}

/// Raw readings for true body-frame field directions `dirs`.
fn distort(
    dirs: impl IntoIterator<Item = DVec3>,
    noise_ut: f64,
    rng: &mut Xoshiro256PlusPlus,
) -> Vec<DVec3> {
    let noise = Normal::new(0.0, noise_ut).unwrap();
    let s = soft_iron();
    dirs.into_iter()
        .map(|u| {
            let n = DVec3::new(noise.sample(rng), noise.sample(rng), noise.sample(rng));
            s * (u * FIELD_UT) + HARD_IRON_UT + n
        })
        .collect()
}

fn full_rotation_recording(seed: u64, count: usize, noise_ut: f64) -> Vec<DVec3> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let dirs: Vec<DVec3> = (0..count).map(|_| random_unit(&mut rng)).collect();
    distort(dirs, noise_ut, &mut rng)
}

fn calibrated_magnitude_stats(cal: &MagCalibration, raw: &[DVec3]) -> (f64, f64) {
    let mags: Vec<f64> = raw.iter().map(|&r| cal.apply(r).length()).collect();
    let mean = mags.iter().sum::<f64>() / mags.len() as f64;
    let var = mags.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (mags.len() - 1) as f64;
    (mean, var.sqrt())
}

fn is_symmetric_positive_definite(m: DMat3) -> bool {
    let sym = (m - m.transpose())
        .to_cols_array()
        .iter()
        .all(|x| x.abs() < 1e-12);
    let e = SymmetricEigen::new(Matrix3::from_column_slice(&m.to_cols_array())).eigenvalues;
    sym && e.min() > 0.0
}

#[test]
fn a_live_calibration_turns_good_as_the_directions_fill_and_finds_the_hard_iron() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    // First a slow turn about one axis only: readings on one circle.
    let circle: Vec<DVec3> = (0..600)
        .map(|k| {
            let a = k as f64 * 0.01;
            DVec3::new(a.cos(), a.sin(), 0.3).normalize()
        })
        .collect();
    let mut live = LiveMagCalibration::new();
    for raw in distort(circle, NOISE_UT, &mut rng) {
        live.push(raw);
    }
    let p = live.progress();
    assert_eq!(p.samples, 600);
    assert!(!p.is_good(), "one circle is never good: {}", p.message);
    assert!(p.coverage_fraction < 0.5, "{}", p.coverage_fraction);
    assert_eq!(p.cells.len(), COVERAGE_CELLS);
    // Then through all directions: good, with the hard iron found.
    let dirs: Vec<DVec3> = (0..3000).map(|_| random_unit(&mut rng)).collect();
    for raw in distort(dirs, NOISE_UT, &mut rng) {
        live.push(raw);
    }
    let p = live.progress();
    assert!(p.is_good(), "{}", p.message);
    assert!(p.coverage_fraction >= GOOD_COVERAGE);
    let fit = p.fit.unwrap();
    let err = (fit.calibration.bias_ut - HARD_IRON_UT).length();
    assert!(err < 0.3, "hard iron off by {err} µT");
    assert_eq!(
        p.cells.iter().filter(|(_, hit)| *hit).count() as f64 / COVERAGE_CELLS as f64,
        p.coverage_fraction
    );
    // The window keeps the latest samples only, and the sphere shows what it holds.
    for _ in 0..LIVE_WINDOW_SAMPLES {
        live.push(DVec3::new(30.0, 0.0, 0.0));
    }
    live.push(DVec3::NAN);
    let p = live.progress();
    assert_eq!(p.samples, LIVE_WINDOW_SAMPLES);
    assert!(!p.is_good());
    assert!(p.coverage_fraction <= 0.02, "{}", p.coverage_fraction);
}

#[test]
fn a_fit_on_corrected_readings_composes_with_the_calibration_that_corrected_them() {
    let raw = full_rotation_recording(3, 2000, 0.0);
    // A stale calibration (half the hard iron known) corrects the readings first.
    let stale = crate::imu::AffineCalibration {
        bias: HARD_IRON_UT * 0.5,
        matrix: DMat3::from_diagonal(DVec3::new(1.05, 0.97, 1.0)),
    };
    let corrected: Vec<DVec3> = raw.iter().map(|&r| stale.apply(r)).collect();
    let fit = fit_mag_calibration(&corrected).unwrap();
    let composed = stale.followed_by(&fit.calibration).unwrap();
    let (mean, sd) = calibrated_magnitude_stats(
        &MagCalibration {
            bias_ut: composed.bias,
            matrix: composed.matrix,
            field_ut: fit.calibration.field_ut,
        },
        &raw,
    );
    assert!(sd / mean < 1e-6, "{sd} µT spread on {mean} µT");
    assert!((composed.bias - HARD_IRON_UT).length() < 1e-6);
}

#[test]
fn full_rotation_recovers_hard_and_soft_iron() {
    let raw = full_rotation_recording(10, 3000, NOISE_UT);
    let fit = fit_mag_calibration(&raw).unwrap();
    let cal = fit.calibration;
    let bias_err_ut = (cal.bias_ut - HARD_IRON_UT).length();
    let (mean_ut, std_ut) = calibrated_magnitude_stats(&cal, &raw);
    // Ideal correction: c · S⁻¹ with c = det(S)^{1/3}, giving unit determinant.
    let s = soft_iron();
    let c = s.determinant().cbrt();
    let ideal = s.inverse() * c;
    let matrix_err = (cal.matrix - ideal)
        .to_cols_array()
        .iter()
        .fold(0.0_f64, |m, x| m.max(x.abs()));
    eprintln!(
        "full rotation: bias error {bias_err_ut:.3} µT, field {:.3} µT (expected {:.3}), \
         |cal| mean {mean_ut:.3} std {std_ut:.3} µT ({:.3}%), matrix max error {matrix_err:.4}, \
         quality {:?}",
        cal.field_ut,
        FIELD_UT * c,
        100.0 * std_ut / FIELD_UT,
        fit.quality
    );
    assert!(bias_err_ut < 0.5, "bias error {bias_err_ut} µT");
    assert!(std_ut < 0.01 * FIELD_UT, "magnitude std {std_ut} µT");
    assert!((cal.field_ut - FIELD_UT * c).abs() < 0.5);
    assert!((mean_ut - cal.field_ut).abs() < 0.1);
    assert!(matrix_err < 0.01, "matrix error {matrix_err}");
    assert!(is_symmetric_positive_definite(cal.matrix));
    assert!((cal.matrix.determinant() - 1.0).abs() < 1e-9);
    assert!(fit.quality.coverage_fraction > 0.9);
    assert!(fit.quality.residual_rms_ut < 0.5);
    assert_eq!(fit.quality.samples_used, 3000);
    assert_eq!(fit.verdict(), MagCalibrationVerdict::Good);
}

#[test]
fn rotation_about_one_axis_is_refused_or_asks_for_more_rotation() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    // Earth field with 65° inclination; the hand turns about the body z axis only.
    let inclination = 65.0_f64.to_radians();
    let earth = DVec3::new(inclination.cos(), 0.0, -inclination.sin());
    let dirs: Vec<DVec3> = (0..2000)
        .map(|i| {
            let yaw = i as f64 / 2000.0 * 4.0 * std::f64::consts::PI;
            DQuat::from_rotation_z(-yaw) * earth
        })
        .collect();
    let raw = distort(dirs, NOISE_UT, &mut rng);
    let result = fit_mag_calibration(&raw);
    eprintln!("one-axis rotation: {result:?}");
    match result {
        Err(
            MagCalibrationError::IllPosed
            | MagCalibrationError::NotEllipsoid
            | MagCalibrationError::InsufficientCoverage { .. },
        ) => {}
        Ok(fit) => assert!(matches!(
            fit.verdict(),
            MagCalibrationVerdict::NeedMoreRotation { .. }
        )),
        Err(other) => panic!("unexpected error {other}"),
    }
}

#[test]
fn narrow_cone_of_directions_is_refused_with_low_coverage() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(12);
    // Directions within 30° of one axis: a small wobble of the hand.
    let axis = DVec3::new(0.3, 0.5, -0.8).normalize();
    let cos_limit = 30.0_f64.to_radians().cos();
    let dirs: Vec<DVec3> = std::iter::repeat_with(|| random_unit(&mut rng))
        .filter(|u| u.dot(axis) > cos_limit)
        .take(2000)
        .collect();
    let raw = distort(dirs, NOISE_UT, &mut rng);
    let result = fit_mag_calibration(&raw);
    eprintln!("30° cone: {result:?}");
    match result {
        Err(MagCalibrationError::InsufficientCoverage { coverage_pct, .. }) => {
            assert!(coverage_pct < 30.0);
        }
        Err(MagCalibrationError::IllPosed | MagCalibrationError::NotEllipsoid) => {}
        Ok(fit) => assert!(matches!(
            fit.verdict(),
            MagCalibrationVerdict::NeedMoreRotation { .. }
        )),
        Err(other) => panic!("unexpected error {other}"),
    }
}

#[test]
fn hemisphere_recording_fits_but_asks_for_more_rotation() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(13);
    let axis = DVec3::new(-0.2, 0.9, 0.4).normalize();
    let dirs: Vec<DVec3> = std::iter::repeat_with(|| random_unit(&mut rng))
        .filter(|u| u.dot(axis) > 0.0)
        .take(2000)
        .collect();
    let raw = distort(dirs, NOISE_UT, &mut rng);
    let fit = fit_mag_calibration(&raw).unwrap();
    let coverage_pct = 100.0 * fit.quality.coverage_fraction;
    eprintln!(
        "hemisphere: bias error {:.3} µT, quality {:?}, verdict {:?}",
        (fit.calibration.bias_ut - HARD_IRON_UT).length(),
        fit.quality,
        fit.verdict()
    );
    assert!(
        (40.0..65.0).contains(&coverage_pct),
        "coverage {coverage_pct}%"
    );
    let verdict = fit.verdict();
    assert_eq!(
        verdict,
        MagCalibrationVerdict::NeedMoreRotation { coverage_pct }
    );
    let msg = verdict.message();
    assert!(msg.starts_with("Rotate the hand slowly through all directions; so far"));
    assert!(msg.contains(&format!("{coverage_pct:.0}% of directions are covered")));
    assert!((fit.calibration.bias_ut - HARD_IRON_UT).length() < 2.0);
}

#[test]
fn nan_infinite_and_out_of_range_samples_are_skipped() {
    let clean = full_rotation_recording(14, 1000, NOISE_UT);
    let mut dirty = Vec::new();
    for (i, &s) in clean.iter().enumerate() {
        dirty.push(s);
        match i % 10 {
            0 => dirty.push(DVec3::new(f64::NAN, s.y, s.z)),
            3 => dirty.push(DVec3::splat(f64::INFINITY)),
            7 => dirty.push(DVec3::new(0.0, -1.0e5, 0.0)),
            _ => {}
        }
    }
    let from_clean = fit_mag_calibration(&clean).unwrap();
    let from_dirty = fit_mag_calibration(&dirty).unwrap();
    assert_eq!(from_dirty, from_clean);
    assert_eq!(from_dirty.quality.samples_used, 1000);
    assert!((from_dirty.calibration.bias_ut - HARD_IRON_UT).length() < 0.5);
}

#[test]
fn too_few_valid_samples_are_refused() {
    let mut raw = full_rotation_recording(15, 49, NOISE_UT);
    raw.extend(std::iter::repeat_n(DVec3::splat(f64::NAN), 100));
    let err = fit_mag_calibration(&raw).unwrap_err();
    assert_eq!(
        err,
        MagCalibrationError::TooFewSamples {
            valid: 49,
            required: 50
        }
    );
    assert!(
        err.to_string()
            .starts_with("only 49 valid magnetometer samples")
    );
    assert_eq!(
        fit_mag_calibration(&[]).unwrap_err(),
        MagCalibrationError::TooFewSamples {
            valid: 0,
            required: 50
        }
    );
}

#[test]
fn identical_samples_are_ill_posed() {
    let raw = vec![DVec3::new(10.0, 20.0, 30.0); 500];
    assert_eq!(
        fit_mag_calibration(&raw).unwrap_err(),
        MagCalibrationError::IllPosed
    );
}

#[test]
fn spikes_are_rejected_as_outliers() {
    let mut raw = full_rotation_recording(16, 3000, NOISE_UT);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
    for _ in 0..60 {
        let i = rng.random_range(0..raw.len());
        raw[i] += random_unit(&mut rng) * 40.0;
    }
    let fit = fit_mag_calibration(&raw).unwrap();
    let bias_err_ut = (fit.calibration.bias_ut - HARD_IRON_UT).length();
    eprintln!(
        "spikes: bias error {bias_err_ut:.3} µT, quality {:?}",
        fit.quality
    );
    assert!(fit.quality.outliers_rejected >= 55);
    assert!(bias_err_ut < 0.5, "bias error {bias_err_ut} µT");
    assert_eq!(fit.verdict(), MagCalibrationVerdict::Good);
}

#[test]
fn strong_noise_gives_noisy_verdict() {
    let raw = full_rotation_recording(18, 3000, 2.5);
    let fit = fit_mag_calibration(&raw).unwrap();
    let verdict = fit.verdict();
    eprintln!(
        "noise 2.5 µT: quality {:?}, verdict {verdict:?}",
        fit.quality
    );
    let MagCalibrationVerdict::Noisy { residual_pct } = verdict else {
        panic!("expected Noisy, got {verdict:?}");
    };
    assert!(residual_pct > 4.0 && residual_pct < 6.0, "{residual_pct}");
    assert!(verdict.message().contains("unsteady"));
}

#[test]
fn implausible_field_strength_is_flagged() {
    let raw: Vec<DVec3> = full_rotation_recording(19, 2000, NOISE_UT)
        .into_iter()
        .map(|s| s * 2.0)
        .collect();
    let fit = fit_mag_calibration(&raw).unwrap();
    let MagCalibrationVerdict::UnusualField { field_ut } = fit.verdict() else {
        panic!("expected UnusualField, got {:?}", fit.verdict());
    };
    assert!((field_ut - 2.0 * FIELD_UT * soft_iron().determinant().cbrt()).abs() < 1.0);
}

#[test]
fn stored_calibration_assesses_a_new_recording() {
    let fit = fit_mag_calibration(&full_rotation_recording(20, 2000, NOISE_UT)).unwrap();
    let later = full_rotation_recording(21, 2000, NOISE_UT);
    let q = fit.calibration.assess(&later).unwrap();
    assert_eq!(q.samples_used, 2000);
    assert!(q.residual_rms_fraction < 0.01);
    assert!(q.coverage_fraction > 0.9);
    assert!(fit.calibration.assess(&[DVec3::NAN]).is_none());
}

#[test]
fn coverage_grid_cells_are_roughly_equal_area() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(22);
    let cov = DirectionCoverage::new();
    let mut counts = [0usize; COVERAGE_CELLS];
    let n = 200_000;
    for _ in 0..n {
        let u = random_unit(&mut rng);
        let (best, _) = cov
            .centres
            .iter()
            .enumerate()
            .map(|(i, c)| (i, c.dot(u)))
            .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
        counts[best] += 1;
    }
    let expected = n as f64 / COVERAGE_CELLS as f64;
    let (min, max) = (
        *counts.iter().min().unwrap() as f64 / expected,
        *counts.iter().max().unwrap() as f64 / expected,
    );
    eprintln!("cell area ratio min {min:.3} max {max:.3}");
    assert!(min > 0.8 && max < 1.2, "cell areas {min}..{max}");

    let mut c = DirectionCoverage::new();
    assert!(!c.add(DVec3::ZERO));
    assert!(!c.add(DVec3::NAN));
    assert!(c.add(DVec3::Z * 3.0));
    assert_eq!(c.covered_cells(), 1);
    assert!((c.fraction() - 0.01).abs() < 1e-12);
}
