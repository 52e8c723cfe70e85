//! The lab's own tools against handmocap: the Lab Streaming Layer's reference implementation (pylsl,
//! which bundles liblsl) reads `record --lsl`. The tools live in a Python environment that
//! `.ci/setup` makes (`HANDMOCAP_TOOLS`, default `target/tools`); without it these tests say so and
//! skip, unless `HANDMOCAP_REQUIRE_LAB_TOOLS=1` (CI), where a missing tool fails them.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::{Command, Stdio};

use handmocap_session::recording::SessionMeta;
use handmocap_session::stream::lsl::angle_labels;

/// The tools' directory.
fn tools_dir() -> PathBuf {
    std::env::var_os("HANDMOCAP_TOOLS")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/tools"))
}

/// The tool `name` of the tools' Python environment, if it is there (else the test skips, or fails
/// under `HANDMOCAP_REQUIRE_LAB_TOOLS=1`).
pub fn lab_tool(name: &str) -> Option<PathBuf> {
    let path = tools_dir().join("venv/bin").join(name);
    if path.exists() {
        return Some(path);
    }
    let why = format!(
        "{} is missing: run `bash .ci/setup` to install the lab tools",
        path.display()
    );
    if std::env::var_os("HANDMOCAP_REQUIRE_LAB_TOOLS").is_some_and(|v| v == "1") {
        panic!("{why}");
    }
    eprintln!("skipped: {why}");
    None
}

#[test]
fn pylsl_reads_the_angles_quaternions_and_markers_of_a_recording_with_their_labels_and_rate() {
    if crate::common::skip_slow(
        "pylsl_reads_the_angles_quaternions_and_markers_of_a_recording_with_their_labels_and_rate",
    ) {
        return;
    }
    let Some(python) = lab_tool("python") else {
        return;
    };
    let store = tempfile::tempdir().unwrap();
    let seconds = 6.0;
    let (got, record_log) = record_while_pylsl_reads(&python, store.path());
    let session = std::fs::read_dir(store.path())
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let meta = SessionMeta::read(&session).unwrap();
    let serial = meta.device.as_ref().unwrap().serial.clone();

    let angles = &got["handmocap angles"];
    let (count, span, rate, (min_step, max_step)) =
        the_angles_are_every_sample_on_the_sample_clock(&got, &serial, seconds, &record_log);
    let quats = &got["handmocap quaternions"];
    assert_eq!(quats["channel_count"], 68);
    assert_eq!(quats["source_id"], serial.as_str());
    assert_eq!(quats["count"], angles["count"]);

    let markers = &got["handmocap markers"];
    assert_eq!(markers["type"], "Markers");
    assert_eq!(markers["nominal_srate"], 0.0);
    let texts: Vec<&str> = got["markers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["text"].as_str().unwrap())
        .collect();
    let name = session.file_name().unwrap().to_string_lossy().into_owned();
    assert_eq!(
        texts,
        [
            format!("recording-start {name}").as_str(),
            "task-start fist",
            "task-end fist",
            "recording-stop"
        ]
    );
    eprintln!(
        "pylsl read {count} angle samples over {span:.3} s ({rate:.2} Hz), timestamp steps \
         {min_step:.4}..{max_step:.4} s, markers {texts:?}"
    );
    let t: Vec<f64> = got["markers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["t"].as_f64().unwrap())
        .collect();
    assert!(t.windows(2).all(|w| w[1] >= w[0]), "{t:?}");
    // The start marker carries the first sample's time; the stop marker the last one's.
    let first = angles["first_t"].as_f64().unwrap();
    let last = angles["last_t"].as_f64().unwrap();
    assert!((t[0] - first).abs() < 0.011, "start {} first {first}", t[0]);
    assert!((t[3] - last).abs() < 0.02, "stop {} last {last}", t[3]);
}

/// Records 6 s of the fist into `store` with LSL outlets while the reader script holds inlets on
/// them; returns what the reader saw (JSON) and the recording's log.
fn record_while_pylsl_reads(
    python: &std::path::Path,
    store: &std::path::Path,
) -> (serde_json::Value, String) {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/tools/lsl_roundtrip.py");
    // The reader resolves the streams and opens inlets; the recording waits for them (--lsl-wait),
    // so it reads the recording from its first sample.
    let reader = Command::new(python)
        .arg(&script)
        .arg("60")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let record = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args(["record", "--sim", "--scenario", "fist", "--seconds", "6"])
        .args(["--lsl", "--lsl-quaternions", "--lsl-wait", "40"])
        .args(["--pseudonym", "P07", "--task", "fist"])
        .arg("--sessions")
        .arg(store)
        .output()
        .unwrap();
    let record_log = String::from_utf8_lossy(&record.stderr).into_owned();
    assert!(record.status.success(), "{record_log}");
    let read = reader.wait_with_output().unwrap();
    assert!(
        read.status.success(),
        "{}",
        String::from_utf8_lossy(&read.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();

    (got, record_log)
}

/// The angle stream's labels, units and rate, and every sample on the sample clock; returns the
/// count, the time span, the rate and the smallest and largest timestamp step.
fn the_angles_are_every_sample_on_the_sample_clock(
    got: &serde_json::Value,
    serial: &str,
    seconds: f64,
    record_log: &str,
) -> (f64, f64, f64, (f64, f64)) {
    let angles = &got["handmocap angles"];
    assert_eq!(angles["type"], "MoCap");
    assert_eq!(angles["source_id"], serial);
    assert_eq!(angles["nominal_srate"], 100.0);
    let labels: Vec<&str> = angles["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels, angle_labels());
    assert!(
        angles["channels"]
            .as_array()
            .unwrap()
            .iter()
            .all(|c| c["unit"] == "degrees" && c["type"] == "JointAngle")
    );
    // Every sample of the recording, on a regular clock.
    let count = angles["count"].as_f64().unwrap();
    let expected = 100.0 * seconds;
    assert!(
        (count - expected).abs() <= 0.01 * expected,
        "{count} samples for {seconds} s at 100 Hz\n{record_log}"
    );
    assert_eq!(angles["monotonic"], true);
    let span = angles["last_t"].as_f64().unwrap() - angles["first_t"].as_f64().unwrap();
    let rate = (count - 1.0) / span;
    assert!((rate - 100.0).abs() < 1.0, "{rate} Hz over {span} s");
    // Timestamps from the sample clock, not from when the PC processed them: steps of 10 ms.
    let (min_step, max_step) = (
        angles["min_step"].as_f64().unwrap(),
        angles["max_step"].as_f64().unwrap(),
    );
    assert!(
        min_step > 0.004 && max_step < 0.016,
        "steps {min_step}..{max_step} s"
    );
    // The last sample of the fist scenario: the index MCP is measured (a number, not NaN).
    let mcp = labels
        .iter()
        .position(|l| *l == "index_mcp_flexion")
        .unwrap();
    assert!(got["last_angles"][mcp].is_f64(), "{}", got["last_angles"]);

    (count, span, rate, (min_step, max_step))
}

#[test]
fn two_sessions_of_two_patients_export_as_a_bids_dataset_the_validator_accepts() {
    let Some(validator) = lab_tool("bids-validator-deno") else {
        return;
    };
    let store = tempfile::tempdir().unwrap();
    let sessions = record_two_sessions_of_two_patients(store.path());
    let dataset = store.path().join("dataset");
    crate::common::output_ok(
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .arg("export-bids")
            .args(&sessions)
            .arg("--out")
            .arg(&dataset)
            .args([
                "--quaternions",
                "--authors",
                "A. Therapist",
                "--license",
                "CC-BY-4.0",
            ]),
    );

    the_validator_finds_no_error(&validator, &dataset);
    // Two subjects in participants.tsv, each patient's sessions in recording order.
    let participants = std::fs::read_to_string(dataset.join("participants.tsv")).unwrap();
    assert_eq!(
        participants
            .lines()
            .skip(1)
            .map(|l| l.split('\t').next().unwrap())
            .collect::<Vec<_>>(),
        ["sub-P01", "sub-P02"]
    );
    let p01 = dataset.join("sub-P01");
    assert!(
        p01.join("ses-01/motion/sub-P01_ses-01_task-fist_tracksys-imu_motion.tsv")
            .exists()
    );
    assert!(
        p01.join("ses-02/motion/sub-P01_ses-02_task-spread_tracksys-imu_motion.tsv")
            .exists()
    );

    the_motion_file_holds_the_exported_angles(store.path(), &sessions[0], &p01);
}

/// Three-second fists: two sessions each of P-01 (fist, spread) and P-02 (fist, fist).
fn record_two_sessions_of_two_patients(store: &std::path::Path) -> Vec<PathBuf> {
    let mut sessions = Vec::new();
    for (k, (pseudonym, task)) in [
        ("P-01", "fist"),
        ("P-01", "spread"),
        ("P-02", "fist"),
        ("P-02", "fist"),
    ]
    .into_iter()
    .enumerate()
    {
        let dir = store.join(format!("s{k}"));
        let seed = (k + 1).to_string();
        crate::common::record_cli(
            &dir,
            &[
                "--scenario",
                "fist",
                "--seconds",
                "3",
                "--seed",
                &seed,
                "--pseudonym",
                pseudonym,
                "--task",
                task,
            ],
        );
        sessions.push(dir);
    }
    sessions
}

/// The BIDS validator passes `dataset` with no error, two subjects and two sessions.
fn the_validator_finds_no_error(validator: &std::path::Path, dataset: &std::path::Path) {
    let check = Command::new(validator)
        .arg(dataset)
        .args(["--format", "json"])
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_slice(&check.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&check.stderr)));
    let issues = report["issues"]["issues"].as_array().unwrap();
    let errors: Vec<&serde_json::Value> =
        issues.iter().filter(|i| i["severity"] == "error").collect();
    assert!(errors.is_empty(), "{errors:#?}");
    let summary = &report["summary"];
    assert_eq!(
        summary["subjects"].as_array().unwrap().len(),
        2,
        "{summary}"
    );
    assert_eq!(
        summary["sessions"].as_array().unwrap().len(),
        2,
        "{summary}"
    );
    eprintln!(
        "bids-validator: 0 errors, {} warnings over {} files",
        issues.len(),
        summary["totalFiles"]
    );
}

/// The first session's motion file holds the angles `handmocap export` gives for it.
fn the_motion_file_holds_the_exported_angles(
    store: &std::path::Path,
    session: &std::path::Path,
    p01: &std::path::Path,
) {
    let stem = p01.join("ses-01/motion/sub-P01_ses-01_task-fist_tracksys-imu");
    let channels = std::fs::read_to_string(stem.with_file_name(format!(
        "{}_channels.tsv",
        stem.file_name().unwrap().to_string_lossy()
    )))
    .unwrap();
    let names: Vec<&str> = channels
        .lines()
        .skip(1)
        .map(|l| l.split('\t').next().unwrap())
        .collect();
    assert_eq!(names.len(), 1 + 48 + 68);
    let motion = std::fs::read_to_string(stem.with_file_name(format!(
        "{}_motion.tsv",
        stem.file_name().unwrap().to_string_lossy()
    )))
    .unwrap();
    let rows: Vec<Vec<&str>> = motion.lines().map(|l| l.split('\t').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == names.len()));
    assert!(
        (rows.len() as f64 - 300.0).abs() <= 1.0,
        "{} rows",
        rows.len()
    );
    let csv_path = store.join("angles.csv");
    assert!(crate::common::run_cli(
        &["export", "--format", "csv"],
        Some(&csv_path),
        session
    ));
    let mut csv = csv::Reader::from_path(&csv_path).unwrap();
    let header = csv.headers().unwrap().clone();
    let col = header
        .iter()
        .position(|h| h == "index_mcp_flexion_deg")
        .unwrap();
    let bids_col = names
        .iter()
        .position(|n| *n == "index_mcp_flexion")
        .unwrap();
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for (row, rec) in rows.iter().zip(csv.records()) {
        let rec = rec.unwrap();
        let (a, b) = (row[bids_col], &rec[col]);
        if a == "n/a" {
            assert!(b.is_empty(), "{b}");
            continue;
        }
        worst = worst.max((a.parse::<f64>().unwrap() - b.parse::<f64>().unwrap()).abs());
        compared += 1;
    }
    assert!(
        compared > 250 && worst < 0.001,
        "{compared} compared, worst {worst}°"
    );
}

#[test]
fn sparc_equals_the_reference_implementation_on_smooth_shaky_and_broken_movements() {
    use handmocap_core::assessment::smoothness::min_jerk_speed;
    use handmocap_core::assessment::sparc;
    let Some(python) = lab_tool("python") else {
        return;
    };
    let fs = 100.0;
    let min_jerk = |d: f64, rest: f64| min_jerk_speed(d, fs, rest);
    let tremor: Vec<f64> = min_jerk(1.0, 0.5)
        .iter()
        .enumerate()
        .map(|(k, v)| (v + 0.6 * (std::f64::consts::TAU * 6.0 * k as f64 / fs).cos()).abs())
        .collect();
    let mut twice = min_jerk(0.5, 0.25);
    twice.extend(min_jerk(0.7, 0.3));
    let slow = min_jerk(3.2, 0.4);
    let profiles = vec![min_jerk(1.0, 0.5), tremor, twice, slow];
    let file = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(
        file.path(),
        serde_json::json!({ "fs": fs, "profiles": profiles }).to_string(),
    )
    .unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/tools/sparc_reference.py");
    let out = crate::common::output_ok(Command::new(&python).arg(&script).arg(file.path()));
    let reference: Vec<f64> = serde_json::from_slice(&out.stdout).unwrap();
    for (p, r) in profiles.iter().zip(&reference) {
        let ours = sparc(p, fs).unwrap();
        assert!((ours - r).abs() < 1e-9, "ours {ours}, monalysa {r}");
    }
    // The minimum-jerk movement's value, as the reference gives it.
    assert!((reference[0] + 1.4059).abs() < 1e-4, "{}", reference[0]);
    eprintln!("SPARC, ours = monalysa: {reference:?}");
}
