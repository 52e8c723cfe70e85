//! Checks the BROAD figures: online RMSEs equal the VQF table of the BROAD data's own README
//! (`$HANDMOCAP_BROAD_DIR/README.md`), offline beats online;
//! never tunes parameters.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use handmocap_session::broad::{EvalMode, evaluate};

/// The BROAD data's README table: trial prefix, VQF 9D total / heading / inclination RMSE (°).
const README_ONLINE: [(&str, f64, f64, f64); 10] = [
    ("02", 1.3817, 1.3134, 0.4288),
    ("05", 0.9858, 0.9204, 0.3531),
    ("07", 1.7549, 1.4260, 1.0229),
    ("11", 0.8993, 0.7952, 0.4198),
    ("15", 2.3088, 2.2603, 0.4705),
    ("18", 0.8118, 0.5316, 0.6136),
    ("24", 1.5458, 1.4216, 0.6073),
    ("27", 6.7328, 6.7227, 0.3702),
    ("30", 2.5740, 2.2499, 1.2503),
    ("33", 3.7516, 3.7035, 0.5989),
];

#[test]
fn online_rmse_matches_readme_table_for_all_ten_trials() {
    let Some(dir) = common::broad_dir_or_skip() else {
        return;
    };
    let result = evaluate(&[dir], EvalMode::Online).unwrap();
    assert_eq!(result.trials.len(), 10);
    for (trial, (prefix, total, heading, inclination)) in result.trials.iter().zip(README_ONLINE) {
        assert!(trial.name.starts_with(prefix), "{} vs {prefix}", trial.name);
        // The table is rounded to 4 decimals, so agreement within 0.001° is a strict check.
        assert!(
            (trial.total_deg - total).abs() < 1e-3,
            "{}: total {}",
            trial.name,
            trial.total_deg
        );
        assert!(
            (trial.heading_deg - heading).abs() < 1e-3,
            "{}: heading",
            trial.name
        );
        assert!(
            (trial.inclination_deg - inclination).abs() < 1e-3,
            "{}: incl.",
            trial.name
        );
    }
    assert!((result.mean.total_deg - 2.2746).abs() < 1e-3);
    assert!((result.mean.heading_deg - 2.1345).abs() < 1e-3);
    assert!((result.mean.inclination_deg - 0.6136).abs() < 1e-3);
    assert!(result.filter_ns_per_sample > 0.0);
}

#[test]
fn offline_estimate_beats_online_filter_on_the_mean() {
    let Some(dir) = common::broad_dir_or_skip() else {
        return;
    };
    let online = evaluate(std::slice::from_ref(&dir), EvalMode::Online).unwrap();
    let offline = evaluate(&[dir], EvalMode::Offline).unwrap();
    println!(
        "mean total/heading/inclination: online {:.4}/{:.4}/{:.4}, offline {:.4}/{:.4}/{:.4}",
        online.mean.total_deg,
        online.mean.heading_deg,
        online.mean.inclination_deg,
        offline.mean.total_deg,
        offline.mean.heading_deg,
        offline.mean.inclination_deg
    );
    assert!(offline.mean.total_deg < online.mean.total_deg - 0.2);
    assert!(offline.mean.heading_deg < online.mean.heading_deg);
    assert!(offline.mean.inclination_deg < online.mean.inclination_deg);
    // The authors' offline VQF reaches 2.1123° on these trials; this implementation 2.0328°.
    assert!(
        offline.mean.total_deg < 2.11,
        "offline mean {}",
        offline.mean.total_deg
    );
}

#[test]
fn eval_result_serialises_in_the_cli_json_shape() {
    let Some(dir) = common::broad_dir_or_skip() else {
        return;
    };
    let file = common::trial_file(&dir, "02");
    let result = evaluate(&[file], EvalMode::Online).unwrap();
    let json: serde_json::Value = serde_json::to_value(&result).unwrap();
    let trial = &json["trials"][0];
    assert_eq!(trial["name"], "02_undisturbed_slow_rotation_B");
    assert!((trial["total_deg"].as_f64().unwrap() - 1.3817).abs() < 1e-3);
    assert!(trial["heading_deg"].is_f64() && trial["inclination_deg"].is_f64());
    assert!((json["mean"]["total_deg"].as_f64().unwrap() - 1.3817).abs() < 1e-3);
    assert!(json["filter_ns_per_sample"].as_f64().unwrap() > 0.0);
    let table = handmocap_session::broad::format_table(&result);
    assert!(table.contains("02_undisturbed_slow_rotation_B"));
    assert!(table.contains("1.3817"));
}
