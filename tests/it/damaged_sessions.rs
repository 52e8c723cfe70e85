//! Damaged sessions: a truncated raw log is read up to the cut, a flipped byte costs only its record,
//! an edited session.json with a wrong type and a session from a newer version are refused, each with a
//! message that says where and what, and opening a session never changes a byte of it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_handmocap")
}

fn record(dir: &Path) -> PathBuf {
    let session = dir.join("s");
    common::record_cli(&session, &["--scenario", "fist", "--seconds", "8"]);
    session
}

/// Every file of the session with its bytes.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect();
    files.sort();
    files
}

fn export(session: &Path, out: &Path) -> Output {
    Command::new(bin())
        .args(["export", "--out"])
        .arg(out)
        .arg(session)
        .output()
        .unwrap()
}

/// Last `t_s` of an exported CSV.
fn last_time(csv_path: &Path) -> f64 {
    let mut r = csv::Reader::from_path(csv_path).unwrap();
    r.records().last().unwrap().unwrap()[0].parse().unwrap()
}

#[test]
fn a_truncated_log_is_exported_up_to_the_cut_and_a_corrupted_record_is_skipped_with_its_offset() {
    let dir = tempfile::tempdir().unwrap();
    let session = record(dir.path());
    let log = session.join("raw.hmlog");
    let full = std::fs::read(&log).unwrap();
    let whole = dir.path().join("whole.csv");
    assert!(export(&session, &whole).status.success());
    let t_whole = last_time(&whole);

    // Cut at 60 %: the export keeps what came before and says the log ends early.
    std::fs::write(&log, &full[..full.len() * 6 / 10]).unwrap();
    let before = snapshot(&session);
    let cut_csv = dir.path().join("cut.csv");
    let out = export(&session, &cut_csv);
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{msg}");
    assert!(msg.contains("raw.hmlog") && msg.contains("byte"), "{msg}");
    let t_cut = last_time(&cut_csv);
    println!(
        "truncated at 60 %: exported up to {t_cut:.2} s of {t_whole:.2} s; message: {}",
        msg.lines().find(|l| l.contains("warning")).unwrap_or("")
    );
    assert!(
        t_cut > 0.4 * t_whole && t_cut < 0.75 * t_whole,
        "{t_cut} of {t_whole}"
    );
    assert_eq!(snapshot(&session), before, "opening changed the session");

    // One flipped byte at 30 %: its record is reported with its offset and skipped.
    let mut flipped = full.clone();
    let at = full.len() * 3 / 10;
    flipped[at] ^= 0x40;
    std::fs::write(&log, &flipped).unwrap();
    let flip_csv = dir.path().join("flip.csv");
    let out = export(&session, &flip_csv);
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{msg}");
    assert!(
        msg.contains("checksum mismatch") || msg.contains("damaged"),
        "{msg}"
    );
    let offset: u64 = msg
        .split("byte ")
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    println!("flipped byte at {at}: damage reported at record offset {offset}");
    assert!(
        offset <= at as u64 && at as u64 - offset < 70_000,
        "{offset} vs {at}"
    );
    // Only that record is lost: the export goes on to the end.
    let t_flip = last_time(&flip_csv);
    assert!(t_flip > 0.97 * t_whole, "{t_flip} of {t_whole}");

    // `info` names the damage too.
    let out = Command::new(bin())
        .arg("info")
        .arg(&session)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("byte"), "{text}");
}

#[test]
fn an_edited_session_json_is_refused_naming_the_line_and_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let session = record(dir.path());
    let path = session.join("session.json");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\"side\": \"right\""));
    // The session's own `side` (the last one; the simulator's config holds another).
    let at = text.rfind("\"side\": \"right\"").unwrap();
    let edited = format!(
        "{}\"side\": 5{}",
        &text[..at],
        &text[at + "\"side\": \"right\"".len()..]
    );
    std::fs::write(&path, edited).unwrap();
    let before = snapshot(&session);
    let csv_path = dir.path().join("a.csv");
    let out = export(&session, &csv_path);
    let msg = String::from_utf8_lossy(&out.stderr);
    println!("wrong type: {msg}");
    assert!(!out.status.success());
    assert!(
        msg.contains("session.json") && msg.contains("line "),
        "{msg}"
    );
    let line = text[..at].matches('\n').count() + 1;
    assert!(
        msg.contains("field `side`") && msg.contains(&format!("line {line}")),
        "{msg}"
    );
    assert!(!csv_path.exists());
    assert_eq!(snapshot(&session), before);
}

#[test]
fn a_session_from_a_newer_version_is_refused_with_both_versions_named() {
    let dir = tempfile::tempdir().unwrap();
    let session = record(dir.path());
    let path = session.join("session.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(
        &path,
        text.replace("\"schema_version\": 1", "\"schema_version\": 7"),
    )
    .unwrap();
    let before = snapshot(&session);
    for args in [
        vec!["info"],
        vec!["export", "--out", "x.csv"],
        vec!["reprocess"],
    ] {
        let out = Command::new(bin())
            .current_dir(dir.path())
            .args(&args)
            .arg(&session)
            .output()
            .unwrap();
        let msg = String::from_utf8_lossy(&out.stderr).to_string()
            + &String::from_utf8_lossy(&out.stdout);
        assert!(!out.status.success(), "{args:?}");
        assert!(
            msg.contains("schema version 7") && msg.contains("up to 1"),
            "{args:?}: {msg}"
        );
    }
    println!("newer version refused by info, export and reprocess; session unchanged");
    assert_eq!(snapshot(&session), before);
    assert!(!session.join("derived").exists());
}

/// `export-bids` over several sessions leaves a corrupt one out with a warning naming it and
/// exports the rest; a dataset that cannot be written whole (a file name too long for the disk)
/// leaves nothing behind, neither the folder nor a part of it.
#[test]
fn export_bids_skips_a_corrupt_session_and_never_leaves_half_a_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good");
    common::record_cli(&good, &["--seconds", "2", "--pseudonym", "P01"]);
    let broken = dir.path().join("broken");
    common::record_cli(&broken, &["--seconds", "2", "--pseudonym", "P02"]);
    std::fs::write(broken.join("session.json"), "{ \"format\": ").unwrap();
    let out = dir.path().join("dataset");
    let run = Command::new(bin())
        .arg("export-bids")
        .arg(&good)
        .arg(&broken)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    assert!(
        err.contains("warning: skipping") && err.contains("broken"),
        "{err}"
    );
    assert!(err.contains("1 unreadable sessions skipped"), "{err}");
    assert!(out.join("sub-P01").is_dir());
    assert!(!out.join("sub-P02").exists());

    // A pseudonym edited past any file name's length: the write fails, and nothing is left.
    let long = dir.path().join("long");
    common::record_cli(&long, &["--seconds", "2", "--pseudonym", "P03"]);
    let meta = std::fs::read_to_string(long.join("session.json")).unwrap();
    std::fs::write(
        long.join("session.json"),
        meta.replace("\"P03\"", &format!("\"{}\"", "P".repeat(300))),
    )
    .unwrap();
    let out2 = dir.path().join("dataset2");
    let run = Command::new(bin())
        .arg("export-bids")
        .arg(&long)
        .arg("--out")
        .arg(&out2)
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(!out2.exists(), "a half-written dataset");
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// A corrupt session.json is explained with the way out, and `repair` rebuilds it from the raw log
/// (setup, device, every marker), keeping the broken file beside it; the session then scores as it
/// did. A session that reads is left alone.
#[test]
fn repair_rebuilds_a_corrupt_session_json_from_the_raw_log() {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("s");
    common::record_cli(
        &session,
        &[
            "--scenario",
            "assessment-arom",
            "--seconds",
            "30",
            "--pseudonym",
            "P08",
        ],
    );
    let before = handmocap_session::recording::SessionMeta::read(&session).unwrap();
    let metrics_before = common::metrics_json(&session);
    let text = std::fs::read_to_string(session.join("session.json")).unwrap();
    std::fs::write(session.join("session.json"), &text[..text.len() / 2]).unwrap();
    let info = Command::new(bin())
        .arg("info")
        .arg(&session)
        .output()
        .unwrap();
    assert!(!info.status.success());
    let e = String::from_utf8_lossy(&info.stderr);
    assert!(
        e.contains("handmocap repair") && e.contains("raw log"),
        "{e}"
    );

    let run = Command::new(bin())
        .arg("repair")
        .arg(&session)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{said}");
    assert!(
        said.contains("attachment check"),
        "says what is lost: {said}"
    );
    assert_eq!(
        std::fs::read_to_string(session.join("session.json.broken")).unwrap(),
        text[..text.len() / 2]
    );
    let after = handmocap_session::recording::SessionMeta::read(&session).unwrap();
    assert_eq!(after.markers, before.markers);
    assert_eq!(after.patient_pseudonym.as_deref(), Some("P08"));
    assert_eq!(after.protocol, before.protocol);
    assert_eq!(after.units, before.units);
    assert_eq!(after.imu_configs, before.imu_configs);
    let metrics_after = common::metrics_json(&session);
    assert_eq!(metrics_after["fingers"], metrics_before["fingers"]);
    let again = Command::new(bin())
        .arg("repair")
        .arg(&session)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("nothing to repair"));
}
