//! The example session that ships in `sessions/` is a real recording of the simulator: it reads without
//! gaps or damage, every sample in it is what the simulator produces again from the configuration its
//! `session.json` names, and export and report work on it right after cloning.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::path::{Path, PathBuf};
use std::process::Command;

use handmocap_protocol::{Decoded, DeviceMessage, ImuData};
use handmocap_session::recording::{SessionMeta, SessionSource, replay_raw_log, summarize};

fn example() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/example-pinch")
}

fn frames(dir: &Path) -> Vec<ImuData> {
    let meta = SessionMeta::read(dir).unwrap();
    let mut out = Vec::new();
    let outcome = replay_raw_log(&dir.join(&meta.raw_log), &mut |d| {
        if let Decoded::Message(DeviceMessage::ImuData(f)) = d {
            out.push(f);
        }
    });
    assert!(outcome.damage.is_none(), "{:?}", outcome.damage);
    out
}

#[test]
fn the_example_session_is_small_complete_and_what_the_simulator_records() {
    let dir = example();
    let size: u64 = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    let s = summarize(&dir).unwrap();
    println!(
        "example session: {:.1} s, {} kB, {} IMUs, {} gaps",
        s.duration_s,
        size / 1024,
        s.imus.len(),
        s.gaps.len()
    );
    assert!(size < 400 * 1024, "{size} bytes");
    assert!(s.closed_cleanly && s.damage.is_none() && s.gaps.is_empty());
    // Base unit, forearm, and the thumb and index strips.
    assert_eq!(s.imus.len(), 8);
    assert!(s.duration_s >= 5.0);
    let meta = SessionMeta::read(&dir).unwrap();
    assert_eq!(meta.patient_pseudonym.as_deref(), Some("DEMO01"));
    // Record again from the stored configuration: the same samples, bit for bit.
    let Some(SessionSource::Sim { config }) = meta.source.clone() else {
        panic!("the example must come from the simulator")
    };
    let again = tempfile::tempdir().unwrap();
    let out = again.path().join("s");
    let seed = config.seed.to_string();
    let seconds = format!("{}", meta.duration_s.unwrap());
    let strips: Vec<&str> = config
        .strip_fingers
        .iter()
        .flatten()
        .map(|f| f.name())
        .collect();
    let strips = strips.join(",");
    common::record_cli(
        &out,
        &[
            "--scenario",
            config.scenario.name(),
            "--seed",
            &seed,
            "--rate",
            "100",
            "--seconds",
            &seconds,
            "--strips",
            &strips,
            "--realism",
            config.realism_level.name(),
        ],
    );
    let (a, b) = (frames(&dir), frames(&out));
    assert!(a.len() > 500);
    let first_diff = a.iter().zip(&b).position(|(x, y)| x != y);
    assert!(
        a.len() == b.len() && first_diff.is_none(),
        "{} frames in the example, {} recorded again; first difference at frame {first_diff:?}: {:?} vs {:?}",
        a.len(),
        b.len(),
        first_diff.map(|k| &a[k]),
        first_diff.map(|k| &b[k])
    );
}

#[test]
fn export_and_report_work_on_the_example_without_touching_it() {
    let dir = example();
    let before: Vec<Vec<u8>> = ["session.json", "raw.hmlog"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    let out = tempfile::tempdir().unwrap();
    for (args, file) in [
        (vec!["export", "--format", "csv"], "a.csv"),
        (vec!["export", "--format", "json"], "a.json"),
        (vec!["report"], "r.pdf"),
    ] {
        let path = out.path().join(file);
        let o = Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(&args)
            .arg("--out")
            .arg(&path)
            .arg(&dir)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(std::fs::metadata(&path).unwrap().len() > 1000, "{file}");
    }
    // The pinch closes the index PIP to 55°: the exported angles show it.
    let mut r = csv::Reader::from_path(out.path().join("a.csv")).unwrap();
    let col = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "index_pip_flexion_deg")
        .unwrap();
    let peak = r
        .records()
        .filter_map(|x| x.unwrap()[col].parse::<f64>().ok())
        .fold(0.0f64, f64::max);
    println!("example session: exported index PIP flexion peaks at {peak:.1}°");
    assert!((peak - 55.0).abs() < 3.0, "{peak}");
    let after: Vec<Vec<u8>> = ["session.json", "raw.hmlog"]
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    assert_eq!(before, after);
    assert!(!dir.join("derived").exists());
}
