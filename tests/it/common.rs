//! Helpers shared by the app's tests: running the `handmocap` binary, and simulated sessions recorded
//! through the session crate's own recorder.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use handmocap_session::acquisition::{HeadlessEnd, HeadlessOutcome, record_simulated};
use handmocap_session::device::sim::SimConfig;

/// `XDG_CONFIG_HOME` for the recordings the tests make with `handmocap record`: a directory that does
/// not exist, so that a calibration a developer saved into the local store for a simulated unit
/// does not change what the tests measure.
pub const NO_USER_CONFIG: &str = "/nonexistent/handmocap-tests/config";

/// Whether the slow tier runs: tests that drive tens of seconds of the simulator through the GUI or
/// the command line, behind `HANDMOCAP_FULL_TESTS=1` (CI sets it; CONTRIBUTING.md).
pub fn full_tier() -> bool {
    std::env::var("HANDMOCAP_FULL_TESTS").is_ok_and(|v| v == "1")
}

/// `true` (after saying so) when the slow tier is off: a slow test then returns at once.
pub fn skip_slow(test: &str) -> bool {
    let skip = !full_tier();
    if skip {
        println!("skipped: {test} is in the slow tier (set HANDMOCAP_FULL_TESTS=1)");
    }
    skip
}

/// Records `seconds` of the simulator into a new session at `dir` as `handmocap record` does,
/// asserting that the recording ran its full duration.
pub fn record_session(dir: &std::path::Path, config: &SimConfig, seconds: f64) -> HeadlessOutcome {
    let outcome = record_simulated(dir, config, seconds).expect("simulated recording");
    assert_eq!(outcome.end, HeadlessEnd::Duration);
    outcome
}

/// Runs `handmocap record --sim ARGS --out OUT` (stderr discarded) and asserts that it succeeded.
pub fn record_cli(out: &std::path::Path, args: &[&str]) {
    let ok = std::process::Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .env("XDG_CONFIG_HOME", NO_USER_CONFIG)
        .args(["record", "--sim"])
        .args(args)
        .arg("--out")
        .arg(out)
        .stderr(std::process::Stdio::null())
        .status()
        .expect("handmocap runs");
    assert!(ok.success(), "record {args:?}");
}

/// Runs `handmocap ARGS… SESSION` (stderr discarded); whether it succeeded.
pub fn run_cli(args: &[&str], out: Option<&std::path::Path>, session: &std::path::Path) -> bool {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_handmocap"));
    c.args(args);
    if let Some(out) = out {
        c.arg("--out").arg(out);
    }
    c.arg(session)
        .stderr(std::process::Stdio::null())
        .status()
        .expect("handmocap runs")
        .success()
}

/// Runs `command`, asserts that it succeeded (showing its stderr if not) and returns its output.
pub fn output_ok(command: &mut std::process::Command) -> std::process::Output {
    let out = command.output().expect("the command runs");
    assert!(
        out.status.success(),
        "{:?}: {}",
        command,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `handmocap metrics --json SESSION`, parsed.
pub fn metrics_json(session: &std::path::Path) -> serde_json::Value {
    let out = output_ok(
        std::process::Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(["metrics", "--json"])
            .arg(session),
    );
    serde_json::from_slice(&out.stdout).expect("metrics JSON")
}

/// The session folders directly under `store`, in name (start time) order.
pub fn sessions_in(store: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut dirs: Vec<std::path::PathBuf> = std::fs::read_dir(store)
        .expect("the store")
        .map(|e| e.expect("an entry").path())
        .filter(|p| p.join("session.json").exists())
        .collect();
    dirs.sort();
    dirs
}

/// A CSV file's header and rows, as strings.
pub fn read_csv(path: &std::path::Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(str::to_owned).collect();
    let rows = r
        .records()
        .map(|x| x.unwrap().iter().map(str::to_owned).collect())
        .collect();
    (header, rows)
}
