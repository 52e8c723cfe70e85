//! `record --scenario assessment-arom --patient …` and `metrics --json` as a user runs them: the
//! session carries its protocol and typed task markers, and the JSON has the documented schema with
//! the impaired patient's deficits in words.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::session::TaskEdge;

#[test]
fn an_assessment_recorded_on_the_command_line_is_scored_by_metrics_json() {
    if crate::common::skip_slow(
        "an_assessment_recorded_on_the_command_line_is_scored_by_metrics_json",
    ) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("s");
    crate::common::record_cli(
        &session,
        &[
            "--scenario",
            "assessment-arom",
            "--patient",
            "stroke-mild",
            "--no-forearm",
            // The deficits as played: at `typical` the contracture the hand keeps when held flat
            // for the reference reads 30 % less of them (realism_accuracy::contracture_figures…).
            "--realism",
            "ideal",
        ],
    );
    let meta = SessionMeta::read(&session).unwrap();
    assert_eq!(meta.protocol.as_deref(), Some("arom"));
    let tasks = meta.task_intervals();
    let protocol = handmocap_core::assessment::protocol::shipped("arom").unwrap();
    let expected: Vec<&str> = protocol.tasks_for(false).map(|t| t.id.as_str()).collect();
    let got: Vec<&str> = tasks.iter().map(|t| t.id.as_str()).collect();
    assert_eq!(
        got, expected,
        "the task markers follow the protocol (no wrist without forearm)"
    );
    assert!(tasks.windows(2).all(|w| w[0].end_s <= w[1].start_s));
    let starts = meta
        .markers
        .iter()
        .filter(|m| m.task.as_ref().is_some_and(|t| t.edge == TaskEdge::Start))
        .count();
    assert_eq!(starts, expected.len());

    let out = crate::common::output_ok(
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(["metrics", "--json"])
            .arg(&session),
    );
    let m: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(m["protocol"], "arom");
    for f in ["thumb", "index", "middle", "ring", "little"] {
        let finger = &m["fingers"][f];
        assert!(finger["tam_deg"].as_f64().unwrap() > 0.0, "{f}: {finger}");
        assert!(finger["tam_percent"].is_f64());
        assert!(["excellent", "good", "fair", "poor"].contains(&finger["grade"].as_str().unwrap()));
        assert!(finger["individuation"].as_f64().unwrap() > 0.5);
    }
    // The mild profile's PIP deficit (10°) is stated in words.
    let pip = &m["joints"]["index_pip"];
    for key in [
        "flexion_min_deg",
        "flexion_max_deg",
        "extension_deficit_deg",
        "hyperextension_deg",
    ] {
        assert!(pip[key].is_f64(), "{key}: {pip}");
    }
    assert!(
        (pip["extension_deficit_deg"].as_f64().unwrap() - 10.0).abs() < 3.0,
        "{pip}"
    );
    assert_eq!(pip["extension"], "lacks 10° of extension");
    let tasks_json = m["tasks"].as_array().unwrap();
    assert_eq!(tasks_json.len(), expected.len());
    let fist = tasks_json.iter().find(|t| t["id"] == "fist").unwrap();
    for key in ["name", "start_s", "end_s", "sparc", "peak_speed_deg_s"] {
        assert!(!fist[key].is_null(), "{key}: {fist}");
    }
    // The table for a person.
    let table = crate::common::output_ok(
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .arg("metrics")
            .arg(&session),
    );
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(
        text.contains("lacks 10° of extension") && text.contains("AAOS"),
        "{text}"
    );
}

/// Records three sessions of one patient, improving (moderate, mild, healthy), into `store`; each
/// is cut after the fist task, which gives every finger's range.
pub fn improving_patient(store: &std::path::Path, pseudonym: &str) {
    for patient in ["stroke-moderate", "stroke-mild", "healthy"] {
        record_assessment(store, pseudonym, patient, "right");
    }
}

/// Records the whole `arom` protocol played by `patient` on the `side` hand into `store` (a run cut
/// short is incomplete, and counts in no progress); waits a second after, since session folders are
/// named by the second they started in.
pub fn record_assessment(store: &std::path::Path, pseudonym: &str, patient: &str, side: &str) {
    let ok = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args([
            "record",
            "--sim",
            "--scenario",
            "assessment-arom",
            "--no-forearm",
        ])
        // 100 Hz: a whole protocol of a slow patient stays quick to score.
        .args(["--patient", patient, "--side", side, "--rate", "100"])
        // The deficits as played (the report states them in words): at `typical` the contracture
        // the hand keeps when held flat reads less of them (realism_accuracy::contracture_figures…).
        .args(["--realism", "ideal"])
        .args(["--pseudonym", pseudonym, "--sessions"])
        .arg(store)
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success(), "{patient} {side}");
    std::thread::sleep(std::time::Duration::from_millis(1100));
}

#[test]
fn progress_lists_a_patients_sessions_in_order_with_rising_tam() {
    if crate::common::skip_slow("progress_lists_a_patients_sessions_in_order_with_rising_tam") {
        return;
    }
    let store = tempfile::tempdir().unwrap();
    improving_patient(store.path(), "P21");
    // Another patient's session is not listed.
    crate::common::record_cli(
        &store.path().join("other"),
        &["--seconds", "1", "--pseudonym", "P99"],
    );
    let out = crate::common::output_ok(
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(["progress", "P21", "--json", "--sessions"])
            .arg(store.path()),
    );
    let p: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sessions = p["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 3);
    let dates: Vec<&str> = sessions
        .iter()
        .map(|s| s["date"].as_str().unwrap())
        .collect();
    assert!(dates.windows(2).all(|w| w[0] < w[1]), "{dates:?}");
    for f in ["thumb", "index", "middle", "ring", "little"] {
        let tam: Vec<f64> = sessions
            .iter()
            .map(|s| s["tam_deg"][f].as_f64().unwrap())
            .collect();
        assert!(
            tam[0] + 10.0 < tam[1] && tam[1] + 10.0 < tam[2],
            "{f}: {tam:?}"
        );
        let change = p["change_since_first_deg"][f].as_f64().unwrap();
        assert!((change - (tam[2] - tam[0])).abs() < 1e-9);
    }
    assert_eq!(sessions[0]["protocol"], "arom");
    assert_eq!(sessions[0]["side"], "right");
    let unknown = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .args(["progress", "P22", "--sessions"])
        .arg(store.path())
        .output()
        .unwrap();
    assert!(!unknown.status.success());
    assert!(String::from_utf8_lossy(&unknown.stderr).contains("no sessions of 'P22'"));
}

#[test]
fn tam_is_compared_with_the_patients_other_hand() {
    if crate::common::skip_slow("tam_is_compared_with_the_patients_other_hand") {
        return;
    }
    let store = tempfile::tempdir().unwrap();
    for (side, patient) in [("left", "healthy"), ("right", "stroke-mild")] {
        record_assessment(store.path(), "P51", patient, side);
    }
    let dirs = crate::common::sessions_in(store.path());
    let metrics = crate::common::metrics_json;
    let (left, right) = (metrics(&dirs[0]), metrics(&dirs[1]));
    assert_eq!(right["other_hand"][1], "left");
    for f in ["thumb", "index", "middle", "ring", "little"] {
        let share = right["fingers"][f]["percent_of_other_hand"]
            .as_f64()
            .unwrap();
        let expected = 100.0 * right["fingers"][f]["tam_deg"].as_f64().unwrap()
            / left["fingers"][f]["tam_deg"].as_f64().unwrap();
        assert!(
            (share - expected).abs() < 0.01,
            "{f}: {share} vs {expected}"
        );
        assert!(share < 95.0, "{f}: the impaired hand reaches less: {share}");
    }
}

#[test]
fn a_passive_protocol_scores_tpm_beyond_the_same_patients_tam() {
    if crate::common::skip_slow("a_passive_protocol_scores_tpm_beyond_the_same_patients_tam") {
        return;
    }
    let store = tempfile::tempdir().unwrap();
    record_assessment(store.path(), "P61", "stroke-moderate", "right");
    let ok = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args([
            "record",
            "--sim",
            "--scenario",
            "assessment-prom",
            "--no-forearm",
        ])
        .args([
            "--patient",
            "stroke-moderate",
            "--pseudonym",
            "P61",
            "--rate",
            "100",
        ])
        .arg("--sessions")
        .arg(store.path())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success());
    let dirs = crate::common::sessions_in(store.path());
    let (active, passive) = (
        crate::common::metrics_json(&dirs[0]),
        crate::common::metrics_json(&dirs[1]),
    );
    assert_eq!(passive["protocol"], "prom");
    assert_eq!(passive["mode"], "passive");
    for f in ["index", "middle", "ring", "little"] {
        let p = &passive["fingers"][f];
        assert!(p["tam_deg"].is_null(), "{f}: {p}");
        let tpm = p["tpm_deg"].as_f64().unwrap();
        let tam = active["fingers"][f]["tam_deg"].as_f64().unwrap();
        // The therapist moves the joints further than the patient can (90 % against 60 % of the
        // commanded flexion, 40 % of the deficits left): TPM well beyond TAM.
        assert!(tpm > tam + 50.0, "{f}: TPM {tpm} vs TAM {tam}");
        assert!(p["grade"].is_string());
    }
}

/// A run cut short (`--seconds 50`) is scored but marked incomplete with the tasks that ran, and
/// graded nowhere; `progress` leaves it out unless `--all`, and `record` refuses a pseudonym the app
/// refuses.
#[test]
fn a_cut_short_assessment_is_incomplete_ungraded_and_left_out_of_progress() {
    let store = tempfile::tempdir().unwrap();
    let ok = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args(["record", "--sim", "--scenario", "assessment-arom"])
        .args(["--seconds", "50", "--pseudonym", "P70", "--sessions"])
        .arg(store.path())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success());
    let dir = crate::common::sessions_in(store.path()).remove(0);
    let m = crate::common::metrics_json(&dir);
    let c = &m["completion"];
    assert_eq!(c["complete"], false, "{c}");
    let done: Vec<&str> = c["tasks_done"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(done, ["reference", "fist", "spread"], "{c}");
    assert_eq!(c["tasks_cut"].as_array().unwrap().len(), 1, "{c}");
    assert!(c["tasks_missing"].as_array().unwrap().len() >= 10, "{c}");
    for f in ["thumb", "index", "middle", "ring", "little"] {
        assert!(m["fingers"][f]["tam_deg"].is_f64(), "scored: {f}");
        assert!(m["fingers"][f]["grade"].is_null(), "graded: {f}");
    }
    let text = crate::common::output_ok(
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .arg("metrics")
            .arg(&dir),
    );
    let text = String::from_utf8_lossy(&text.stdout).into_owned();
    assert!(
        text.contains("run: incomplete: 3 of 14 tasks ran to their end"),
        "{text}"
    );
    assert!(text.contains("not graded"), "{text}");

    let progress = |all: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_handmocap"));
        c.args(["progress", "P70", "--json", "--sessions"])
            .arg(store.path());
        if all {
            c.arg("--all");
        }
        c.output().unwrap()
    };
    let none = progress(false);
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("--all lists them"));
    let all = progress(true);
    let p: serde_json::Value = serde_json::from_slice(&all.stdout).unwrap();
    assert_eq!(p["sessions"].as_array().unwrap().len(), 1);
    assert_eq!(p["sessions"][0]["counted"], false);

    let refused = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args([
            "record",
            "--sim",
            "--seconds",
            "1",
            "--pseudonym",
            "../x/P/012",
            "--sessions",
        ])
        .arg(store.path())
        .output()
        .unwrap();
    assert!(!refused.status.success());
    let e = String::from_utf8_lossy(&refused.stderr);
    assert!(e.contains("may hold only letters"), "{e}");
    assert_eq!(
        crate::common::sessions_in(store.path()).len(),
        1,
        "nothing recorded"
    );
}
