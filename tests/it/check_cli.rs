//! `handmocap check` on recorded sessions: the verdict per sensor and the mounting correction of a
//! well-taped hand, the rotated sensor found, the result stored in `session.json` as the app stores
//! it, and a session without a check refused in words.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_core::anatomy::StripPosition;
use handmocap_protocol::ImuId;
use handmocap_session::device::sim::{ScenarioKind, SimConfig};
use handmocap_session::recording::SessionMeta;

use crate::common::{output_ok, record_session};

fn check_json(session: &std::path::Path) -> serde_json::Value {
    let out = output_ok(
        std::process::Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(["check", "--json"])
            .arg(session),
    );
    serde_json::from_slice(&out.stdout).expect("check JSON")
}

#[test]
fn the_check_command_gives_the_verdict_per_sensor_and_stores_it_as_the_app_does() {
    let dir = tempfile::tempdir().unwrap();
    let seconds = ScenarioKind::AttachmentCheck.natural_duration_s();
    let config = SimConfig {
        scenario: ScenarioKind::AttachmentCheck,
        seed: 4,
        ..SimConfig::default()
    };
    let good = dir.path().join("good");
    record_session(&good, &config, seconds);
    let v = check_json(&good);
    assert_eq!(v["passed"], true, "{v:#}");
    let sensors = v["sensors"].as_array().unwrap();
    assert_eq!(sensors.len(), 17);
    for s in sensors {
        assert_eq!(s["verdict"], "ok", "{s}");
        let deg = s["mounting_correction_deg"].as_f64().unwrap();
        // The simulator's realistic mounting errors are a few degrees per sensor.
        assert!((0.0..15.0).contains(&deg), "{s}");
    }
    assert!(
        sensors
            .iter()
            .any(|s| s["mounting_correction_deg"].as_f64().unwrap() > 1.0)
    );
    let stored = SessionMeta::read(&good).unwrap().attachment_check.unwrap();
    assert!(stored.passed);
    let [a, b] = stored.flat_pose_s.unwrap();
    let [c, d] = stored.fist_pose_s.unwrap();
    // The scenario's hand lies flat until 6 s, then closes slowly into its first fist.
    assert!(a >= 3.0 && b <= 6.5 && b - a >= 1.5, "flat {a:.2}-{b:.2} s");
    assert!(c == b && d > c + 3.0 && d < 16.0, "fist {c:.2}-{d:.2} s");
    assert_eq!(v["flat_pose_s"][0].as_f64(), Some(a));

    // A strip turned 40° about the index finger: that sensor needs fixing, no calibration is made.
    let bad = dir.path().join("bad");
    let rotated = SimConfig {
        rotated_sensors: vec![(ImuId::strip(1, StripPosition::Middle).unwrap(), 40.0)],
        ..config.clone()
    };
    record_session(&bad, &rotated, seconds);
    let v = check_json(&bad);
    assert_eq!(v["passed"], false);
    let index_middle = v["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["location"] == "index_middle")
        .unwrap()
        .clone();
    assert_eq!(index_middle["verdict"], "fix");
    assert!(
        index_middle["message"].as_str().unwrap().contains("turned"),
        "{index_middle}"
    );
    assert!(index_middle["mounting_correction_deg"].is_null());
    assert!(
        !SessionMeta::read(&bad)
            .unwrap()
            .attachment_check
            .unwrap()
            .passed
    );

    // A session without the check's steps: refused in words, session.json left without a check.
    let fist = dir.path().join("fist");
    record_session(
        &fist,
        &SimConfig {
            scenario: ScenarioKind::Mixed,
            ..SimConfig::default()
        },
        8.0,
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .args(["check"])
        .arg(&fist)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no complete attachment check"), "{err}");
    assert!(SessionMeta::read(&fist).unwrap().attachment_check.is_none());
}
