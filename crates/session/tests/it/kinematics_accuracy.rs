//! Joint-angle accuracy against the simulator's ground truth on realistic sensors (datasheet noise,
//! calibration residuals, bias drift, 3° mounting error per sensor): the seed paper's plain pipeline
//! against the mounting calibration (hinge axes + reference pose) and the joint heading filter; the
//! pinch posture reconstructed in 3D; and the left hand. (With a magnet near the hand:
//! `heading_constraints.rs`.)
//!
//! Truth is the simulated subject's own joint angles (its own forward kinematics, not `anatomy`'s);
//! estimates come from the recorded bytes through decoding, fusion and eqs. 1-5 — two independent
//! paths. The tests that state the model's own hand's figures run at `ideal` and say so.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::path::Path;

use glam::DVec3;

use handmocap_core::anatomy::{Finger, HandPositions, Joint, PerJoint, Segment, Side};
use handmocap_core::kinematics::{KinematicsOptions, reconstruct};
use handmocap_core::pipeline::LiveAngleSample;
use handmocap_core::pipeline::live_calibration::{SensorWindow, WINDOW_S, largest_correction};
use handmocap_session::derive::angles::{AngleSeries, session_angles, session_model};
use handmocap_session::derive::calibrate::{Routine, calibrate_session};
use handmocap_session::derive::replay::{LiveChainOptions, replay_live_angles};
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::device::sim::{Realism, ScenarioKind, SensorRealism, SimConfig, TruthLog};
use handmocap_session::recording::SessionMeta;

pub(crate) const RATE_HZ: f64 = 100.0;
/// Errors are measured after the filters have settled and the hand has started moving.
const FROM_S: f64 = 5.0;

pub(crate) fn record(dir: &Path, config: &SimConfig, seconds: f64) -> TruthLog {
    let config = SimConfig {
        record_truth: true,
        ..config.clone()
    };
    let rec = common::record_session(dir, &config, seconds);
    rec.sim.as_ref().unwrap().unit().truth().unwrap().clone()
}

/// Angles as `handmocap export` computes them by default (offline estimator).
pub(crate) fn angles(dir: &Path, options: &KinematicsOptions) -> AngleSeries {
    session_angles(dir, ReprocessMode::Offline, RATE_HZ, options, &|_| {}).unwrap()
}

/// Angles as the live view computes them (causal filter).
pub(crate) fn live_angles(dir: &Path, options: &KinematicsOptions) -> AngleSeries {
    session_angles(dir, ReprocessMode::Online, RATE_HZ, options, &|_| {}).unwrap()
}

/// RMS error (°) per joint of flexion (dof 0) and abduction (dof 1).
fn rmse(series: &AngleSeries, truth: &TruthLog) -> PerJoint<[f64; 2]> {
    rmse_in(series, truth, (FROM_S, f64::INFINITY)).0
}

/// RMS error (°) per joint of flexion and abduction within `window` (s), and the instants each
/// joint was measured at.
pub(crate) fn rmse_in(
    series: &AngleSeries,
    truth: &TruthLog,
    window: (f64, f64),
) -> (PerJoint<[f64; 2]>, PerJoint<usize>) {
    let mut sum = PerJoint::splat([0.0f64; 2]);
    let mut n = PerJoint::splat(0usize);
    let rows = truth
        .rows
        .iter()
        .filter(|r| r.t_s >= window.0 && r.t_s < window.1);
    for row in rows {
        let k = (row.t_s * RATE_HZ).round() as usize;
        let Some(est) = series.angles.get(k) else {
            continue;
        };
        for j in Joint::all() {
            let Some(a) = est.get(j) else { continue };
            for d in 0..2 {
                let e = (a[d] - row.joint_angles_rad[j][d]).to_degrees();
                sum[j][d] += e * e;
            }
            n[j] += 1;
        }
    }
    let e = PerJoint::from_fn(|j| sum[j].map(|s| (s / n[j].max(1) as f64).sqrt()));
    (e, n)
}

fn worst(e: &PerJoint<[f64; 2]>, dof: usize) -> (String, f64) {
    Joint::all()
        .map(|j| (j.name(), e[j][dof]))
        .fold((String::new(), 0.0), |a, b| if b.1 > a.1 { b } else { a })
}

fn mean(e: &PerJoint<[f64; 2]>, dof: usize) -> f64 {
    e.values().map(|x| x[dof]).sum::<f64>() / Joint::COUNT as f64
}

fn table(title: &str, rows: &[(&str, PerJoint<[f64; 2]>)]) {
    println!(
        "\n{title}\n{:<12} {}",
        "joint",
        rows.iter()
            .map(|r| format!("{:>22}", r.0))
            .collect::<String>()
    );
    for j in Joint::all() {
        let cells: String = rows
            .iter()
            .map(|r| format!("{:>11.2}{:>11.2}", r.1[j][0], r.1[j][1]))
            .collect();
        println!("{:<12} {cells}", j.name());
    }
    for r in rows {
        let (fj, f) = worst(&r.1, 0);
        let (aj, a) = worst(&r.1, 1);
        println!(
            "{:>10}: flexion RMSE mean {:.2}° worst {f:.2}° ({fj}); abduction mean {:.2}° worst {a:.2}° ({aj})",
            r.0,
            mean(&r.1, 0),
            mean(&r.1, 1)
        );
    }
}

pub(crate) fn mounting_only() -> KinematicsOptions {
    KinematicsOptions {
        heading_constraints: false,
        ..KinematicsOptions::default()
    }
}

/// RMS error (°) per joint of flexion and abduction of live samples against the truth, from `from_s`.
fn live_rmse(samples: &[LiveAngleSample], truth: &TruthLog, from_s: f64) -> PerJoint<[f64; 2]> {
    live_rmse_in(samples, truth, (from_s, f64::INFINITY))
}

/// RMS error (°) per joint of flexion and abduction of live samples against the truth within
/// `window` (s).
pub(crate) fn live_rmse_in(
    samples: &[LiveAngleSample],
    truth: &TruthLog,
    window: (f64, f64),
) -> PerJoint<[f64; 2]> {
    let by_index: std::collections::HashMap<i64, &LiveAngleSample> = samples
        .iter()
        .map(|s| ((s.t_s * RATE_HZ).round() as i64, s))
        .collect();
    let mut sum = PerJoint::splat([0.0f64; 2]);
    let mut n = PerJoint::splat(0usize);
    let mut instants = 0usize;
    let rows = truth
        .rows
        .iter()
        .filter(|r| r.t_s >= window.0 && r.t_s < window.1);
    for row in rows {
        instants += 1;
        let Some(s) = by_index.get(&((row.t_s * RATE_HZ).round() as i64)) else {
            continue;
        };
        for j in Joint::all() {
            let Some(a) = s.angles.get(j) else { continue };
            for d in 0..2 {
                let e = (a[d] - row.joint_angles_rad[j][d]).to_degrees();
                sum[j][d] += e * e;
            }
            n[j] += 1;
        }
    }
    // Every joint measured at (nearly) every instant of the window, at least a second of them.
    assert!(
        n.values()
            .all(|&k| k >= 100 && k as f64 >= 0.9 * instants as f64),
        "{n:?} of {instants}"
    );
    PerJoint::from_fn(|j| sum[j].map(|s| (s / n[j] as f64).sqrt()))
}

/// The check's data: the flat hand (6 s) and the first fist (9 s).
const CHECK_FLAT_S: [f64; 2] = [2.0, 5.5];
const CHECK_FIST_S: [f64; 2] = [5.5, 15.0];

/// What the app does with the session at `dir`: the live chain on the nominal layout; after a
/// passed check the window of live sensor orientations gives the mounting (the flat hand's gravity
/// and the fist's joint axes), and the live angles of the motion that follows use it. RMSE (°)
/// after the check: on the nominal layout, with the flat hand only, with flat hand and fist; and
/// the estimate.
fn live_after_check(
    dir: &Path,
    truth: &TruthLog,
) -> (
    [PerJoint<[f64; 2]>; 3],
    handmocap_core::kinematics::MountingEstimate,
) {
    let nominal = replay_live_angles(dir, LiveChainOptions::nominal(RATE_HZ)).unwrap();
    let mut window = SensorWindow::new(RATE_HZ, WINDOW_S);
    for (s, _) in nominal
        .samples
        .iter()
        .filter(|(s, _)| s.t_s < CHECK_FIST_S[1])
    {
        window.push(s.t_s, s.world_from_sensor);
    }
    let model = session_model(&SessionMeta::read(dir).unwrap()).unwrap();
    let flat_only = window.calibrate(CHECK_FLAT_S, None, &model).unwrap();
    let estimate = window
        .calibrate(CHECK_FLAT_S, Some(CHECK_FIST_S), &model)
        .unwrap();
    let samples = |m| {
        let r = replay_live_angles(
            dir,
            LiveChainOptions::nominal(RATE_HZ).with_mounting(Some(m)),
        )
        .unwrap();
        r.samples.into_iter().map(|(s, _)| s).collect::<Vec<_>>()
    };
    let before: Vec<LiveAngleSample> = nominal.samples.into_iter().map(|(s, _)| s).collect();
    // Judged on the two fists after the check.
    let rmse = [
        live_rmse(&before, truth, CHECK_FIST_S[1]),
        live_rmse(&samples(flat_only), truth, CHECK_FIST_S[1]),
        live_rmse(&samples(estimate.clone()), truth, CHECK_FIST_S[1]),
    ];
    (rmse, estimate)
}

/// What the Setup screen's magnetometer calibration gives the session at `dir`: a 45 s recording
/// of the same unit turned through all directions, fitted per IMU, and its result used instead of
/// the strips' flash calibration (as the app does once it is in the calibration store).
fn with_magnetometer_calibration(dir: &Path, config: &SimConfig) {
    let turn = tempfile::tempdir().unwrap();
    let turning = SimConfig {
        // Today's figures on the model's own hand (ideal keeps them); a subject who is not the model: realism_accuracy.rs.
        realism_level: Realism::Ideal,
        scenario: ScenarioKind::RotateAll,
        ..config.clone()
    };
    common::record_session(turn.path(), &turning, 45.0);
    let result = calibrate_session(turn.path(), Routine::Magnetometer).unwrap();
    assert_eq!(result.calibrated.len(), 17, "{:?}", result.not_calibrated);
    let turned = SessionMeta::read(turn.path()).unwrap();
    let mut meta = SessionMeta::read(dir).unwrap();
    // The same strips: the same flash contents.
    assert_eq!(turned.units, meta.units);
    for unit in meta.units.iter_mut().filter(|u| u.present) {
        for (k, imu) in unit.slot.imus().into_iter().enumerate() {
            if let Some(c) = result.calibrated.iter().find(|c| c.imu == imu) {
                unit.imus[k] = c.calibration;
            }
        }
        meta.calibration_store.push(
            handmocap_session::recording::session::StoredCalibrationUse {
                unit_id: unit.unit_id,
                created_utc: String::new(),
                note: "magnetometer calibration".into(),
                imus: unit.imus.clone(),
            },
        );
    }
    meta.write(dir).unwrap();
}

#[test]
fn the_attachment_check_calibrates_the_live_angles() {
    if crate::common::skip_slow("the_attachment_check_calibrates_the_live_angles") {
        return;
    }
    let (mut worst_flex, mut worst_abd) = (0.0f64, 0.0f64);
    let (mut worst_flex_mag, mut worst_abd_mag) = (0.0f64, 0.0f64);
    for seed in [1, 5, 23] {
        let dir = tempfile::tempdir().unwrap();
        let config = SimConfig {
            // Today's figures on the model's own hand (ideal keeps them); a subject who is not the model: realism_accuracy.rs.
            realism_level: Realism::Ideal,
            scenario: ScenarioKind::AttachmentCheck,
            seed,
            ..SimConfig::default()
        };
        let truth = record(
            dir.path(),
            &config,
            ScenarioKind::AttachmentCheck.natural_duration_s(),
        );
        let (after, wa, ab) = check_with_the_flash_calibration(dir.path(), &truth, seed);
        worst_flex = worst_flex.max(wa);
        worst_abd = worst_abd.max(ab);
        the_stored_check_gives_the_same_figures_offline(dir.path(), &truth, seed, wa, ab);
        let (f, a) =
            check_after_a_magnetometer_calibration(dir.path(), &config, &truth, seed, after);
        worst_flex_mag = worst_flex_mag.max(f);
        worst_abd_mag = worst_abd_mag.max(a);
    }
    println!(
        "over the 3 seeds, flash calibration: worst flexion RMSE {worst_flex:.2}°, worst \
         ab/adduction {worst_abd:.2}°; magnetometers calibrated: {worst_flex_mag:.2}° / \
         {worst_abd_mag:.2}°"
    );
}

/// The check on the strips' flash calibration: the live angles after it against the nominal
/// layout and the flat hand alone. Returns the RMSE after it, and its worst flexion and
/// ab/adduction.
fn check_with_the_flash_calibration(
    dir: &Path,
    truth: &TruthLog,
    seed: u64,
) -> (PerJoint<[f64; 2]>, f64, f64) {
    let ([before, flat_only, after], estimate) = live_after_check(dir, truth);
    let (largest_deg, at) = largest_correction(&estimate);
    let used: Vec<String> = estimate
        .hinge_fits
        .iter()
        .filter(|f| f.used)
        .map(|f| f.joint.name())
        .collect();
    table(
        &format!(
            "attachment check, seed {seed}, live angles after the check: RMSE (°) flexion / abduction"
        ),
        &[
            ("nominal", before),
            ("flat hand only", flat_only),
            ("flat + fist", after),
        ],
    );
    println!(
        "largest mounting correction {largest_deg:.1}° ({}); joint axes from the fist: {}",
        at.name(),
        used.join(" ")
    );
    let (wb, wa) = (worst(&before, 0).1, worst(&after, 0).1);
    let (ab_joint, ab) = worst(&after, 1);
    assert!(
        wa < 0.6 * wb,
        "seed {seed}: worst flexion {wb:.2}° -> {wa:.2}°"
    );
    assert!(mean(&after, 0) < 0.6 * mean(&before, 0), "seed {seed}");
    println!("worst flexion {wa:.2}°, ab/adduction {ab:.2}° ({ab_joint})");
    // With the strips' flash calibration (magnetometer hard iron within 0.5 µT per axis) the
    // sensors' headings differ by a few degrees: the thumb IP's flexion offset (its axis is
    // vertical with the hand palm down, so gravity cannot see it) and the MCPs' ab/adduction
    // carry it (docs/KINEMATICS.md).
    assert!(
        wa <= 2.5,
        "seed {seed}: worst flexion {wa:.2}° after the check"
    );
    assert!(
        ab <= 3.0,
        "seed {seed}: worst ab/adduction {ab:.2}° ({ab_joint}) after the check"
    );
    // The wrist's own axis keeps the fingers' heading error out of it.
    assert!(
        after[Joint::Wrist][1] <= 1.0,
        "seed {seed}: wrist ab/adduction {:.2}°",
        after[Joint::Wrist][1]
    );
    assert!(
        mean(&after, 1) < 0.85 * mean(&flat_only, 1),
        "seed {seed}: the fist's axes do not improve ab/adduction: mean {:.2}° -> {:.2}°",
        mean(&flat_only, 1),
        mean(&after, 1)
    );
    assert!(largest_deg > 1.0 && largest_deg < 15.0, "{largest_deg}");
    // Every digit joint but the thumb CMC (two axes at once), and the wrist.
    assert_eq!(used.len(), 15, "joint axes used: {used:?}");
    (after, wa, ab)
}

/// `export --online` of the session with the passed check stored gives the live figures.
fn the_stored_check_gives_the_same_figures_offline(
    dir: &Path,
    truth: &TruthLog,
    seed: u64,
    wa: f64,
    ab: f64,
) {
    // The same calibration from the command line: `export --online` of the session with the
    // passed check stored gives the same figures.
    let mut meta = SessionMeta::read(dir).unwrap();
    meta.attachment_check = Some(
        handmocap_session::recording::session::AttachmentCheckResult {
            flat_pose_s: Some(CHECK_FLAT_S),
            fist_pose_s: Some(CHECK_FIST_S),
            passed: true,
            verdict: "All 17 sensors sit as expected.".into(),
            findings: Vec::new(),
            checked_utc: None,
        },
    );
    meta.write(dir).unwrap();
    let (cf, ca) = online_worst(dir, truth);
    println!(
        "export --online with the stored check: worst flexion {cf:.2}°, ab/adduction {ca:.2}°"
    );
    assert!(
        (cf - wa).abs() < 0.3 && (ca - ab).abs() < 0.3,
        "seed {seed}: export --online {cf:.2}° / {ca:.2}° against live {wa:.2}° / {ab:.2}°"
    );
}

/// The clinic's order: the magnetometers calibrated on the Setup screen, then the check; the
/// issue's targets on every joint. Returns the worst flexion and ab/adduction.
fn check_after_a_magnetometer_calibration(
    dir: &Path,
    config: &SimConfig,
    truth: &TruthLog,
    seed: u64,
    after: PerJoint<[f64; 2]>,
) -> (f64, f64) {
    // The clinic's order: the magnetometers calibrated on the Setup screen, then the check.
    with_magnetometer_calibration(dir, config);
    let ([_, _, mag], _) = live_after_check(dir, truth);
    table(
        &format!(
            "seed {seed}, after a magnetometer calibration and the check: RMSE (°) flexion / abduction"
        ),
        &[
            ("flash calibration", after),
            ("magnetometers calibrated", mag),
        ],
    );
    let ((fj, f), (aj, a)) = (worst(&mag, 0), worst(&mag, 1));
    // The targets, on every joint.
    assert!(f <= 1.5, "seed {seed}: worst flexion {f:.2}° ({fj})");
    assert!(a <= 2.5, "seed {seed}: worst ab/adduction {a:.2}° ({aj})");
    let (cf, ca) = online_worst(dir, truth);
    assert!(
        (cf - f).abs() < 0.3 && (ca - a).abs() < 0.3,
        "seed {seed}: export --online {cf:.2}° / {ca:.2}° against live {f:.2}° / {a:.2}°"
    );
    (f, a)
}

/// Worst flexion and ab/adduction RMSE (°) of `export --online` after the check.
fn online_worst(dir: &Path, truth: &TruthLog) -> (f64, f64) {
    let online = live_angles(dir, &KinematicsOptions::default());
    let mut sum = PerJoint::splat([0.0f64; 2]);
    let mut n = 0usize;
    for row in truth.rows.iter().filter(|r| r.t_s >= CHECK_FIST_S[1]) {
        let Some(est) = online.angles.get((row.t_s * RATE_HZ).round() as usize) else {
            continue;
        };
        n += 1;
        for j in Joint::all() {
            if let Some(a) = est.get(j) {
                for d in 0..2 {
                    sum[j][d] += (a[d] - row.joint_angles_rad[j][d]).to_degrees().powi(2);
                }
            }
        }
    }
    let cli = PerJoint::from_fn(|j| sum[j].map(|s| (s / n.max(1) as f64).sqrt()));
    (worst(&cli, 0).1, worst(&cli, 1).1)
}

#[test]
fn mixed_motion_meets_the_accuracy_targets_with_the_mounting_calibration() {
    if crate::common::skip_slow(
        "mixed_motion_meets_the_accuracy_targets_with_the_mounting_calibration",
    ) {
        return;
    }
    // Three seeds: different mounting errors, sensor errors and motions.
    for seed in [11, 31, 41] {
        let dir = tempfile::tempdir().unwrap();
        let config = SimConfig {
            // Today's figures on the model's own hand (ideal keeps them); a subject who is not the model: realism_accuracy.rs.
            realism_level: Realism::Ideal,
            scenario: ScenarioKind::Mixed,
            seed,
            ..SimConfig::default()
        };
        let truth = record(dir.path(), &config, 60.0);
        let plain = rmse(&angles(dir.path(), &KinematicsOptions::plain()), &truth);
        let mounting = rmse(&angles(dir.path(), &mounting_only()), &truth);
        let series = angles(dir.path(), &KinematicsOptions::default());
        let all = rmse(&series, &truth);
        let live = rmse(
            &live_angles(dir.path(), &KinematicsOptions::default()),
            &truth,
        );
        table(
            &format!("mixed, seed {seed}, 60 s, realistic sensors: RMSE (°) flexion / abduction"),
            &[
                ("plain", plain),
                ("mounting", mounting),
                ("all (default)", all),
                ("all, live", live),
            ],
        );
        for j in Joint::all() {
            let [f, a] = all[j];
            assert!(f <= 2.0, "seed {seed}: {} flexion RMSE {f:.2}°", j.name());
            assert!(a <= 3.0, "seed {seed}: {} abduction RMSE {a:.2}°", j.name());
        }
        // The calibration must be what makes the difference: the plain pipeline misses the target.
        assert!(worst(&plain, 0).1 > 2.0 * worst(&all, 0).1);
        // The estimate knows what it did: every hinge axis was observable in this motion.
        let m = series.mounting.unwrap();
        assert!(m.reference.is_some());
        assert_eq!(m.hinge_fits.iter().filter(|f| f.used).count(), 9);
    }
}

#[test]
fn pinch_reconstruction_puts_the_thumb_tip_on_the_index_tip() {
    // On a typical subject (its own thumb meeting its own index fingertip), within the 6 mm of
    // the realism issue; on ideal sensors and the model's own hand, within 1 mm.
    for (realism, level, limit_mm) in [
        (SensorRealism::Realistic, Realism::Typical, 6.0),
        (SensorRealism::Ideal, Realism::Ideal, 1.0),
    ] {
        let dir = tempfile::tempdir().unwrap();
        // A larger than average hand: the estimator must scale the model from session.json.
        let config = SimConfig {
            scenario: ScenarioKind::Pinch,
            seed: 5,
            realism,
            realism_level: level,
            hand_length_m: 0.205,
            hand_breadth_m: 0.092,
            ..SimConfig::default()
        };
        let truth = record(dir.path(), &config, 30.0);
        let series = angles(dir.path(), &KinematicsOptions::default());
        assert!((series.model.hand_length_m - 0.205).abs() < 1e-12);
        let (mean_mm, worst_mm, n, closed) = pinch_error(&truth, &series);
        println!(
            "pinch, {realism:?} sensors, {} subject: thumb-index tip distance error mean {mean_mm:.2} mm, \
             worst {worst_mm:.2} mm over {n} instants ({closed} in the closed pinch)",
            level.name()
        );
        assert!(closed > 500, "the pinch must actually close ({closed})");
        assert!(
            worst_mm <= limit_mm,
            "worst tip-distance error {worst_mm:.2} mm"
        );
    }
}

/// Thumb-index tip distance error of the reconstructed hand against the truth: (mean mm, worst mm,
/// instants, instants with the pinch closed).
fn pinch_error(truth: &TruthLog, series: &AngleSeries) -> (f64, f64, usize, usize) {
    let model = &series.model;
    let (mut worst_mm, mut sum_mm, mut n, mut closed) = (0.0f64, 0.0, 0, 0);
    for row in truth.rows.iter().filter(|r| r.t_s >= FROM_S) {
        let k = (row.t_s * RATE_HZ).round() as usize;
        let (Some(est), Some(segs)) = (series.angles.get(k), series.world_from_segment.get(k))
        else {
            continue;
        };
        let Some(hand) = segs[Segment::Hand] else {
            continue;
        };
        let est_pose = reconstruct(model, hand, est, DVec3::ZERO);
        let tip_gap = |p: &HandPositions| {
            (p.digit_points_m[Finger::Thumb.index()][3]
                - p.digit_points_m[Finger::Index.index()][3])
                .length()
        };
        // The truth is the subject's own fingertips (its own lengths and joints).
        let tips = &row.fingertips_m;
        let d_true = (tips[Finger::Thumb.index()] - tips[Finger::Index.index()]).length();
        let err_mm = (tip_gap(&est_pose.positions) - d_true).abs() * 1000.0;
        worst_mm = worst_mm.max(err_mm);
        sum_mm += err_mm;
        n += 1;
        if d_true < 0.003 {
            closed += 1;
        }
    }
    (sum_mm / n.max(1) as f64, worst_mm, n, closed)
}

#[test]
fn a_left_hand_playing_the_mirrored_scenario_gives_the_same_angles() {
    let (dr, dl) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let right = SimConfig {
        scenario: ScenarioKind::Mixed,
        seed: 21,
        ..SimConfig::default()
    };
    let left = SimConfig {
        side: Side::Left,
        ..right.clone()
    };
    let (tr, tl) = (
        record(dr.path(), &right, 60.0),
        record(dl.path(), &left, 60.0),
    );
    // Same clinical angles commanded; segments mirrored.
    assert_eq!(tr.rows.len(), tl.rows.len());
    assert!(
        tr.rows
            .iter()
            .zip(&tl.rows)
            .all(|(a, b)| a.joint_angles_rad == b.joint_angles_rad)
    );
    let seg = Segment::Digit(
        Finger::Index,
        handmocap_core::anatomy::StripPosition::Distal,
    );
    assert!(
        tr.rows[2000].world_from_segment[seg].angle_between(tl.rows[2000].world_from_segment[seg])
            > 0.1
    );
    let (sr, sl) = (
        angles(dr.path(), &KinematicsOptions::default()),
        angles(dl.path(), &KinematicsOptions::default()),
    );
    let (er, el) = (rmse(&sr, &tr), rmse(&sl, &tl));
    // Left against right estimate, sample by sample.
    let mut diff = PerJoint::splat([0.0f64; 2]);
    let mut n = 0;
    for k in (FROM_S * RATE_HZ) as usize..sr.angles.len().min(sl.angles.len()) {
        for j in Joint::all() {
            if let (Some(a), Some(b)) = (sr.angles[k].get(j), sl.angles[k].get(j)) {
                for d in 0..2 {
                    diff[j][d] += (a[d] - b[d]).to_degrees().powi(2);
                }
            }
        }
        n += 1;
    }
    let diff = diff.map(|d| d.map(|s| (s / n as f64).sqrt()));
    table(
        "right vs left hand, mixed 60 s: RMSE (°) against truth, and left vs right",
        &[("right", er), ("left", el), ("left-right", diff)],
    );
    for j in Joint::all() {
        for d in 0..2 {
            // The left hand is measured as well as the right (the accuracy itself:
            // realism_accuracy.rs, over ten seeds).
            assert!(
                (er[j][d] - el[j][d]).abs() <= 1.5,
                "{} {d}: right {:.2}°, left {:.2}°",
                j.name(),
                er[j][d],
                el[j][d]
            );
            assert!(
                diff[j][d] <= [2.5, 3.5][d],
                "left-right {} {d}: {}",
                j.name(),
                diff[j][d]
            );
        }
    }
    // Abduction keeps its sign: the left index MCP abducts when the right one does.
    let corr: f64 = (500..sr.angles.len().min(sl.angles.len()))
        .filter_map(|k| {
            let j = Joint::Mcp(Finger::Index);
            Some(sr.angles[k].get(j)?[1] * sl.angles[k].get(j)?[1])
        })
        .sum();
    assert!(corr > 0.0);
}
