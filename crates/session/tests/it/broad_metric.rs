//! Unit tests of the BROAD error metric on hand-made quaternions; never reads data files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use glam::DQuat;
use handmocap_session::broad::{BroadError, error_angles, rmse_deg};

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

#[test]
fn pure_heading_error_of_10_degrees_is_all_heading() {
    let truth = DQuat::from_rotation_x(0.4) * DQuat::from_rotation_y(-0.2);
    let estimate = DQuat::from_rotation_z(10f64.to_radians()) * truth;
    let a = error_angles(estimate, truth);
    assert!((deg(a.total_rad) - 10.0).abs() < 1e-9);
    assert!((deg(a.heading_rad) - 10.0).abs() < 1e-9);
    assert!(deg(a.inclination_rad).abs() < 1e-6);
}

#[test]
fn pure_tilt_error_of_5_degrees_is_all_inclination() {
    let truth = DQuat::from_rotation_z(1.0) * DQuat::from_rotation_x(0.3);
    let estimate = DQuat::from_rotation_x(5f64.to_radians()) * truth;
    let a = error_angles(estimate, truth);
    assert!((deg(a.total_rad) - 5.0).abs() < 1e-9);
    assert!(deg(a.heading_rad).abs() < 1e-9);
    assert!((deg(a.inclination_rad) - 5.0).abs() < 1e-9);
}

#[test]
fn heading_and_tilt_combine_and_ignore_quaternion_sign() {
    let truth = DQuat::from_rotation_y(0.7);
    let estimate = DQuat::from_rotation_z(20f64.to_radians())
        * DQuat::from_rotation_x(10f64.to_radians())
        * truth;
    let a = error_angles(-estimate, truth);
    assert!((deg(a.heading_rad) - 20.0).abs() < 1e-9);
    assert!((deg(a.inclination_rad) - 10.0).abs() < 1e-9);
    // cos(α/2) = cos(ψ/2)·cos(θ/2) for e = h ⊗ g
    let expected_total = 2.0 * ((10f64.to_radians()).cos() * (5f64.to_radians()).cos()).acos();
    assert!((a.total_rad - expected_total).abs() < 1e-12);
}

#[test]
fn rmse_counts_only_movement_samples_with_ground_truth() {
    let truth = DQuat::IDENTITY;
    let estimates = [
        DQuat::from_rotation_z(3f64.to_radians()),
        DQuat::from_rotation_z(4f64.to_radians()),
        DQuat::from_rotation_z(50f64.to_radians()), // not moving: ignored
        DQuat::from_rotation_z(60f64.to_radians()), // no ground truth: ignored
    ];
    let truths = [Some(truth), Some(truth), Some(truth), None];
    let movement = [true, true, false, true];
    let r = rmse_deg(&estimates, &truths, &movement).unwrap();
    let expected = ((9.0 + 16.0) / 2.0f64).sqrt();
    assert!((r.total_deg - expected).abs() < 1e-9);
    assert!((r.heading_deg - expected).abs() < 1e-9);
    // acos near 1 resolves ~1e-8 rad, so "zero" is checked to 1e-5°.
    assert!(r.inclination_deg.abs() < 1e-5);
}

#[test]
fn rmse_rejects_mismatched_lengths_and_empty_selection() {
    let q = [DQuat::IDENTITY];
    assert!(matches!(
        rmse_deg(&q, &[Some(DQuat::IDENTITY), None], &[true, true]),
        Err(BroadError::LengthMismatch { .. })
    ));
    assert!(matches!(
        rmse_deg(&q, &[None], &[true]),
        Err(BroadError::NoEvaluatedSamples)
    ));
}

#[test]
fn error_of_180_degree_heading_flip_is_180() {
    let a = error_angles(
        DQuat::from_rotation_z(std::f64::consts::PI),
        DQuat::IDENTITY,
    );
    assert!((deg(a.total_rad) - 180.0).abs() < 1e-6);
    assert!((deg(a.heading_rad) - 180.0).abs() < 1e-6);
    assert!(deg(a.inclination_rad).abs() < 1e-6);
}

#[test]
fn nan_estimate_gives_nan_not_panic() {
    let a = error_angles(DQuat::from_xyzw(f64::NAN, 0.0, 0.0, 1.0), DQuat::IDENTITY);
    assert!(a.total_rad.is_nan());
    assert!(a.heading_rad.is_nan());
    assert!(a.inclination_rad.is_nan());
    let r = rmse_deg(&[a_quat_nan()], &[Some(DQuat::IDENTITY)], &[true]).unwrap();
    assert!(r.total_deg.is_nan());
}

fn a_quat_nan() -> DQuat {
    DQuat::from_xyzw(0.0, f64::NAN, 0.0, 1.0)
}
