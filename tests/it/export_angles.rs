//! `handmocap export --format csv` writes joint angles with exactly the `t_s` and angle columns of the
//! simulator's `truth.csv`, so one join on `t_s` compares them; on the `mixed` scenario the flexion and
//! abduction errors are measured against the truth.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

/// Per-column RMS error (°) over rows joined on `t_s`, from `from_s` on.
fn errors(dir: &Path, extra: &[&str], export_extra: &[&str]) -> (HashMap<String, f64>, usize) {
    let bin = env!("CARGO_BIN_EXE_handmocap");
    let session = dir.join("s");
    let mut args = vec![
        "record",
        "--sim",
        "--scenario",
        "mixed",
        "--seconds",
        "30",
        "--seed",
        "11",
        // Today's figures on the model's own hand; on a subject who is not the model:
        // crates/session/tests/it/realism_accuracy.rs.
        "--realism",
        "ideal",
    ];
    args.extend_from_slice(extra);
    let ok = Command::new(bin)
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args(&args)
        .arg("--out")
        .arg(&session)
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success());
    let out = dir.join("angles.csv");
    let ok = Command::new(bin)
        .args(["export", "--format", "csv", "--out"])
        .arg(&out)
        .args(export_extra)
        .arg(&session)
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success());
    let (h_est, est) = common::read_csv(&out);
    let (h_true, truth) = common::read_csv(&session.join("truth.csv"));
    // Same time column and the same angle columns, in the same order; then (with the heading
    // constraints, the default) each joint's heading confidence.
    let n = handmocap_session::derive::angles::angle_columns().len();
    assert_eq!(&h_true[..n], &h_est[..n]);
    let heading = &h_est[n..];
    assert!(
        heading.is_empty()
            || heading.len() == 16 && heading.iter().all(|c| c.ends_with("_heading_sd_deg")),
        "{heading:?}"
    );
    let by_t: HashMap<&str, &Vec<String>> = truth.iter().map(|r| (r[0].as_str(), r)).collect();
    let mut sums: HashMap<String, (f64, usize)> = HashMap::new();
    let mut joined = 0;
    for row in &est {
        let Some(t) = by_t.get(row[0].as_str()) else {
            continue;
        };
        joined += 1;
        if row[0].parse::<f64>().unwrap() < 5.0 {
            continue;
        }
        for (c, name) in h_est.iter().enumerate().take(n).skip(1) {
            if let (Ok(a), Ok(b)) = (row[c].parse::<f64>(), t[c].parse::<f64>()) {
                let e = sums.entry(name.clone()).or_default();
                e.0 += (a - b).powi(2);
                e.1 += 1;
            }
        }
    }
    (
        sums.into_iter()
            .map(|(k, (s, n))| (k, (s / n as f64).sqrt()))
            .collect(),
        joined,
    )
}

fn worst(e: &HashMap<String, f64>, dof: &str) -> (String, f64) {
    e.iter()
        .filter(|(k, _)| k.contains(dof) && !k.starts_with("wrist"))
        .map(|(k, v)| (k.clone(), *v))
        .fold((String::new(), 0.0), |a, b| if b.1 > a.1 { b } else { a })
}

#[test]
fn exported_angles_join_with_the_truth_and_track_the_mixed_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let (ideal, joined) = errors(dir.path(), &["--ideal-sensors"], &[]);
    assert!(joined >= 2990, "only {joined} rows joined");
    let (fj, f) = worst(&ideal, "flexion");
    let (aj, a) = worst(&ideal, "adduction");
    println!(
        "ideal sensors: worst flexion RMSE {f:.2}° ({fj}), worst abduction RMSE {a:.2}° ({aj})"
    );
    assert!(f < 1.0 && a < 1.5, "{fj} {f}, {aj} {a}");

    let dir = tempfile::tempdir().unwrap();
    let (real, _) = errors(dir.path(), &[], &[]);
    let (fj, f) = worst(&real, "flexion");
    let (aj, a) = worst(&real, "adduction");
    println!(
        "realistic sensors (3° mounting error per sensor), default export: worst flexion RMSE \
         {f:.2}° ({fj}), worst abduction RMSE {a:.2}° ({aj})"
    );
    assert!(f <= 2.0 && a <= 3.0, "{fj} {f}, {aj} {a}");
    let dir = tempfile::tempdir().unwrap();
    let (plain, _) = errors(dir.path(), &[], &["--corrections", "none"]);
    let (pj, p) = worst(&plain, "flexion");
    println!(
        "same with --corrections none (the paper's plain pipeline): worst flexion RMSE {p:.2}° ({pj})"
    );
    assert!(p > 2.0 * f);
}

#[test]
fn a_bad_reference_pose_argument_is_refused_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_handmocap");
    let session = dir.path().join("s");
    common::record_cli(&session, &["--scenario", "rest", "--seconds", "2"]);
    let out = Command::new(bin)
        .args(["export", "--reference-pose", "3..1", "--out"])
        .arg(dir.path().join("a.csv"))
        .arg(&session)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(msg.contains("--reference-pose '3..1'"), "{msg}");
    assert!(!dir.path().join("a.csv").exists());
}

#[test]
fn with_only_some_strips_the_other_joints_are_empty_never_zero() {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("s");
    let strips = ["--strips", "index,thumb", "--no-forearm"];
    common::record_cli(
        &session,
        &[
            &[
                "--scenario",
                "fist",
                "--seconds",
                "10",
                "--realism",
                "ideal",
            ][..],
            &strips,
        ]
        .concat(),
    );
    let out = dir.path().join("a.csv");
    assert!(common::run_cli(&["export"], Some(&out), &session));
    let (header, rows) = common::read_csv(&out);
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let late = &rows[800];
    for empty in [
        "wrist_flexion_deg",
        "ring_mcp_flexion_deg",
        "little_dip_adduction_deg",
    ] {
        assert!(rows.iter().all(|r| r[col(empty)].is_empty()), "{empty}");
    }
    for measured in [
        "index_pip_flexion_deg",
        "thumb_ip_flexion_deg",
        "index_mcp_adduction_deg",
    ] {
        assert!(late[col(measured)].parse::<f64>().is_ok(), "{measured}");
    }
    // The measured joints still follow the truth (fist: PIP to 95° and back every 4 s).
    let (th, truth) = common::read_csv(&session.join("truth.csv"));
    for name in [
        "index_pip_flexion_deg",
        "thumb_ip_flexion_deg",
        "index_mcp_flexion_deg",
    ] {
        let (c, tc) = (col(name), th.iter().position(|h| h == name).unwrap());
        let (mut sq, mut n, mut peak) = (0.0, 0, 0.0f64);
        for (r, t) in rows.iter().zip(&truth).skip(500) {
            assert_eq!(r[0], t[0]);
            let (a, b): (f64, f64) = (r[c].parse().unwrap(), t[tc].parse().unwrap());
            sq += (a - b).powi(2);
            n += 1;
            peak = peak.max(b);
        }
        let rmse = (sq / f64::from(n)).sqrt();
        println!("strips on index and thumb only: {name} RMSE {rmse:.2}° (peak {peak:.0}°)");
        assert!(
            peak > 40.0 && rmse < 2.0,
            "{name}: RMSE {rmse}, peak {peak}"
        );
    }
}

#[test]
fn quaternion_and_sensor_csvs_hold_the_segments_and_the_calibrated_samples() {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("s");
    common::record_cli(
        &session,
        &[
            "--scenario",
            "rest",
            "--seconds",
            "3",
            "--ideal-sensors",
            "--realism",
            "ideal",
        ],
    );
    let run = |content: &str, file: &str| {
        let out = dir.path().join(file);
        let ok = common::run_cli(&["export", "--content", content], Some(&out), &session);
        assert!(ok, "{content}");
        common::read_csv(&out)
    };
    // Quaternions: the truth.csv quaternion columns, and (ideal sensors, hand at rest) the truth.
    let (qh, q) = run("quaternions", "q.csv");
    let (th, truth) = common::read_csv(&session.join("truth.csv"));
    assert_eq!(&qh[1..], &th[th.len() - 68..]);
    let mut worst = 0.0f64;
    for (row, t) in q.iter().zip(&truth).skip(200) {
        assert_eq!(row[0], t[0]);
        for s in 0..17 {
            let v = |r: &Vec<String>, o: usize, k: usize| r[o + 4 * s + k].parse::<f64>().unwrap();
            let dot: f64 = (0..4).map(|k| v(row, 1, k) * v(t, th.len() - 68, k)).sum();
            worst = worst.max(2.0 * dot.abs().min(1.0).acos().to_degrees());
        }
    }
    println!("quaternion CSV vs truth (ideal sensors, rest): worst {worst:.3}°");
    assert!(worst < 1.0, "{worst}");
    // Sensors: one row per sample and sensor; a resting hand feels 1 g and the 49.8 µT Earth field.
    let (sh, rows) = run("sensors", "s.csv");
    assert_eq!(
        sh,
        handmocap_session::export::csv::SENSOR_COLUMNS.map(str::to_owned)
    );
    let count = |sensor: &str| rows.iter().filter(|r| r[2] == sensor).count();
    let norm = |r: &Vec<String>| {
        (5..8)
            .map(|c| r[c].parse::<f64>().unwrap().powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let acc_err = rows
        .iter()
        .filter(|r| r[2] == "acc")
        .map(|r| (norm(r) - 9.80665).abs())
        .fold(0.0, f64::max);
    let mag_err = rows
        .iter()
        .filter(|r| r[2] == "mag")
        .map(|r| (norm(r) - 49.8).abs())
        .fold(0.0, f64::max);
    println!(
        "sensor CSV: {} acc, {} gyr, {} mag rows; |acc| within {acc_err:.3} m/s² of g, |mag| within {mag_err:.2} µT of 49.8",
        count("acc"),
        count("gyr"),
        count("mag")
    );
    assert_eq!(count("acc"), 17 * 3000);
    assert_eq!(count("gyr"), 17 * 3000);
    assert!(count("mag") >= 17 * 299);
    assert!(acc_err < 0.05 && mag_err < 1.0, "{acc_err} {mag_err}");
}

#[test]
fn reprocess_derives_the_angles_of_several_sessions_as_export_does() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_handmocap");
    let sessions: Vec<std::path::PathBuf> = ["a", "b"].iter().map(|n| dir.path().join(n)).collect();
    for (s, scenario) in sessions.iter().zip(["fist", "pinch"]) {
        common::record_cli(s, &["--scenario", scenario, "--seconds", "6"]);
    }
    let out = crate::common::output_ok(Command::new(bin).arg("reprocess").args(&sessions));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("2 of 2 sessions"), "{stdout}");
    for s in &sessions {
        let exported = dir.path().join("e.csv");
        assert!(common::run_cli(&["export", "--online"], Some(&exported), s));
        assert_eq!(
            std::fs::read(s.join("derived/angles.csv")).unwrap(),
            std::fs::read(&exported).unwrap()
        );
    }
}
