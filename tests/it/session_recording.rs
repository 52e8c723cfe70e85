//! Raw recording end to end: a session written while streaming reads back with the same counts through
//! the same decoder; a killed recorder leaves a readable session that says it was not closed; damaged
//! logs are read up to the damage and the damage is named.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use handmocap_protocol::ImuId;
use handmocap_session::device::sim::SimConfig;
use handmocap_session::recording::session::RAW_LOG_FILE;
use handmocap_session::recording::summarize;

fn record(
    dir: &Path,
    config: &SimConfig,
    seconds: f64,
) -> handmocap_session::acquisition::CaptureTally {
    common::record_session(dir, config, seconds).tally
}

#[test]
fn a_recorded_session_reads_back_with_the_counts_seen_live() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        faults: handmocap_session::device::sim::FaultPlan::parse("stall@2-3").unwrap(),
        ..SimConfig::default()
    };
    let live = record(dir.path(), &config, 5.0);
    let s = summarize(dir.path()).unwrap();
    assert!(s.closed_cleanly);
    assert!(s.damage.is_none());
    assert_eq!(s.imus.len(), ImuId::COUNT);
    for i in &s.imus {
        assert_eq!(
            i.acc_samples,
            live.acc_gyr[usize::from(i.id)],
            "IMU {}",
            i.id
        );
        assert_eq!(i.mag_samples, live.mag[usize::from(i.id)], "IMU {}", i.id);
        assert_eq!(i.acc_samples, i.gyr_samples);
    }
    assert_eq!(s.gaps.len(), live.gaps.len());
    let lost: u64 = s.gaps.iter().map(|g| g.lost_samples).sum();
    let lost_live: u64 = live.gaps.iter().map(|g| u64::from(g.lost)).sum();
    assert_eq!(lost, lost_live);
    assert!(lost > 0);
    // The stall began at 2.0 s; the first lost sample is when the USB buffers and then the FIFOs ran
    // full, about half a second later (crates/session/tests/it/link_faults.rs works out how long).
    for g in &s.gaps {
        assert!(g.t_s > 2.4 && g.t_s < 2.6, "gap at {} s", g.t_s);
    }
    assert!((s.duration_s - 5.0).abs() < 0.1, "{}", s.duration_s);
}

#[test]
fn every_truncation_of_a_session_reads_back_up_to_the_cut() {
    let dir = tempfile::tempdir().unwrap();
    record(dir.path(), &SimConfig::default(), 2.0);
    let full = summarize(dir.path()).unwrap();
    let raw = std::fs::read(dir.path().join(RAW_LOG_FILE)).unwrap();
    let total = |s: &handmocap_session::recording::SessionSummary| {
        s.imus.iter().map(|i| i.acc_samples).sum::<u64>()
    };
    let mut previous = 0;
    for k in 1..=40 {
        let cut = raw.len() * k / 41 + k; // arbitrary, usually mid-record
        std::fs::write(dir.path().join(RAW_LOG_FILE), &raw[..cut]).unwrap();
        let s = summarize(dir.path()).unwrap();
        assert!(!s.closed_cleanly, "cut at {cut} claims a clean close");
        assert!(total(&s) >= previous, "less data from a longer prefix");
        assert!(total(&s) < total(&full));
        previous = total(&s);
    }
    std::fs::write(dir.path().join(RAW_LOG_FILE), &raw).unwrap();
    assert_eq!(total(&summarize(dir.path()).unwrap()), total(&full));
}

#[test]
fn a_flipped_byte_in_the_raw_log_costs_only_its_record_and_is_named_with_its_offset() {
    let dir = tempfile::tempdir().unwrap();
    record(dir.path(), &SimConfig::default(), 2.0);
    let path = dir.path().join(RAW_LOG_FILE);
    let mut raw = std::fs::read(&path).unwrap();
    let at = raw.len() / 2;
    raw[at] ^= 0x40;
    std::fs::write(&path, &raw).unwrap();
    let s = summarize(dir.path()).unwrap();
    let damage = s.damage.expect("damage reported");
    assert!(
        damage.contains("checksum mismatch") || damage.contains("damaged"),
        "{damage}"
    );
    assert!(damage.contains("byte "), "{damage}");
    assert!(!s.closed_cleanly);
    // Only the record with the flipped byte is lost: reading resumes after it, to the end.
    assert_eq!(s.damaged_ranges.len(), 1, "{:?}", s.damaged_ranges);
    let range = &s.damaged_ranges[0];
    assert!(range.offset <= at as u64 && (at as u64) < range.offset + range.len);
    assert!(range.resumed_s.is_some());
    assert!(s.duration_s > 1.95, "{}", s.duration_s);
}

#[test]
fn a_recorder_killed_mid_session_leaves_a_readable_session_marked_not_closed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .args(["record", "--sim", "--realtime", "--seconds", "60", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until data is flowing, then let it record for a while and kill it without warning.
    let raw = out.join(RAW_LOG_FILE);
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::metadata(&raw).map(|m| m.len()).unwrap_or(0) < 100_000 {
        assert!(Instant::now() < deadline, "recorder never wrote data");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(2500));
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let s = summarize(&out).unwrap();
    assert!(!s.closed_cleanly);
    // The writer flushes every second, so at least ~1.5 s of the ~2.8 s streamed are on disk.
    assert!(s.duration_s > 1.2, "recovered only {} s", s.duration_s);
    assert_eq!(s.imus.len(), ImuId::COUNT);
}

#[test]
fn record_and_info_json_work_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cli");
    let bin = env!("CARGO_BIN_EXE_handmocap");
    let status = Command::new(bin)
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args(["record", "--sim", "--seconds", "20", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    assert!(out.join("truth.csv").exists());
    let info = Command::new(bin)
        .args(["info", "--json"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(info.status.success());
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert!((v["duration_s"].as_f64().unwrap() - 20.0).abs() < 0.05);
    assert_eq!(v["closed_cleanly"], true);
    let imus = v["imus"].as_array().unwrap();
    assert_eq!(imus.len(), 17);
    for i in imus {
        assert!(i["id"].is_u64() && i["location"].is_string());
        // Each chip counts its own clock, within 1 % of nominal.
        assert!(i["acc_samples"].as_u64().unwrap() >= 19_800);
        assert!(i["gyr_samples"].as_u64().unwrap() >= 19_800);
        assert!(i["mag_samples"].as_u64().unwrap() >= 1_980);
    }
    assert_eq!(v["gaps"].as_array().unwrap().len(), 0);

    // A bad argument is a clear error, not a panic.
    let bad = Command::new(bin)
        .args(["record", "--sim", "--rate", "300", "--out"])
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert!(msg.contains("--rate") && msg.contains("250"), "{msg}");
}

/// Started from any folder, the command line keeps sessions in the per-user data directory
/// (`$XDG_DATA_HOME/handmocap/sessions` on Linux), not in the working directory.
#[cfg(target_os = "linux")]
#[test]
fn sessions_go_to_the_per_user_data_directory_wherever_the_command_line_starts() {
    let home = tempfile::tempdir().unwrap();
    let cwd = tempfile::tempdir().unwrap();
    let data = home.path().join("data");
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(args)
            .current_dir(cwd.path())
            .env("XDG_DATA_HOME", &data)
            .env("XDG_STATE_HOME", home.path().join("state"))
            .env_remove("HANDMOCAP_SESSIONS")
            .env_remove("HANDMOCAP_LOG")
            .stderr(std::process::Stdio::null())
            .output()
            .unwrap()
    };
    let rec = run(&["record", "--sim", "--seconds", "1", "--pseudonym", "P7"]);
    assert!(
        rec.status.success(),
        "{}",
        String::from_utf8_lossy(&rec.stdout)
    );
    let store = data.join("handmocap/sessions");
    let sessions: Vec<_> = std::fs::read_dir(&store)
        .unwrap_or_else(|e| panic!("{}: {e}", store.display()))
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(sessions.len(), 1, "{sessions:?}");
    assert!(sessions[0].to_string_lossy().contains("_P7"));
    assert!(
        std::fs::read_dir(cwd.path()).unwrap().next().is_none(),
        "nothing is written where the command was started"
    );
    let session = sessions[0].to_str().unwrap();
    let info = run(&["info", session]);
    assert!(info.status.success());
    let pdf = home.path().join("report.pdf");
    let report = run(&["report", session, "--out", pdf.to_str().unwrap()]);
    assert!(report.status.success());
    assert!(std::fs::read(&pdf).unwrap().starts_with(b"%PDF-"));
    // The support log is in the per-user state directory, one line per command.
    let log = std::fs::read_to_string(home.path().join("state/handmocap/handmocap.log")).unwrap();
    assert_eq!(log.matches(" started: ").count(), 3, "{log}");
    // The app's settings (eframe's storage) live in the same per-user data directory as the sessions.
    assert_eq!(
        eframe::storage_dir("handmocap"),
        handmocap_session::recording::store::user_data_dir()
    );
}

/// `install-desktop` puts a valid desktop entry that starts this program, and its icon, into the
/// per-user data directory (`desktop-file-validate` checks the entry where it is installed).
#[cfg(target_os = "linux")]
#[test]
fn install_desktop_writes_a_valid_menu_entry_and_icon_for_this_user() {
    let home = tempfile::tempdir().unwrap();
    let data = home.path().join("data");
    crate::common::output_ok(
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .arg("install-desktop")
            .env("XDG_DATA_HOME", &data),
    );
    let entry_path = data.join("applications/handmocap.desktop");
    let entry = std::fs::read_to_string(&entry_path).unwrap();
    let exec = entry
        .lines()
        .find_map(|l| l.strip_prefix("Exec="))
        .expect("an Exec line");
    assert!(Path::new(exec).is_file(), "Exec={exec}");
    assert!(entry.contains("\nType=Application\n") && entry.contains("\nIcon=handmocap\n"));
    let icon =
        std::fs::read_to_string(data.join("icons/hicolor/scalable/apps/handmocap.svg")).unwrap();
    assert!(icon.contains("<svg") && icon.contains("viewBox=\"0 0 256 256\""));
    match Command::new("desktop-file-validate")
        .arg(&entry_path)
        .output()
    {
        Ok(v) => assert!(
            v.status.success() && v.stdout.is_empty(),
            "desktop-file-validate: {}",
            String::from_utf8_lossy(&v.stdout)
        ),
        Err(_) => println!("desktop-file-validate is not installed: the entry was not validated"),
    }
}

/// `handmocap record` uses the local calibration store as the app does: a calibration saved there
/// for a unit (default `$XDG_CONFIG_HOME/handmocap/calibration`, or `--store DIR`) replaces its flash
/// contents and the session says so; `--no-store` keeps the flash's; a damaged store file costs
/// only that unit's stored calibration, with a warning, never the recording.
#[test]
fn record_uses_the_local_calibration_store_unless_told_not_to() {
    use handmocap_protocol::UnitSlot;
    use handmocap_session::device::link::Link;
    use handmocap_session::device::sim::{Pacing, SimTransport};
    use handmocap_session::recording::SessionMeta;
    use handmocap_session::recording::calibration_store::CalibrationStore;

    // The simulated unit `record --sim` connects to (seed 1): its index strip's flash calibration.
    let sim = SimConfig {
        seed: 1,
        ..SimConfig::default()
    };
    let mut link = Link::new(SimTransport::new(&sim, Pacing::AsFastAsPossible).unwrap());
    let strip = link
        .handshake(&mut |_| {})
        .unwrap()
        .units
        .into_iter()
        .find(|u| u.slot == UnitSlot::Port(1))
        .unwrap();
    let mut stored = strip.imus.clone();
    stored[1].gyr.bias = [0.012, -0.021, 0.034];
    stored[1].mag.bias = [3.5, -2.25, 1.75];
    assert_ne!(stored, strip.imus);

    let config = tempfile::tempdir().unwrap();
    let store = CalibrationStore::new(config.path().join("handmocap/calibration"));
    let file = store
        .save(strip.unit_id, &stored, "magnetometer from rotation")
        .unwrap();
    let sessions = tempfile::tempdir().unwrap();
    let record = |name: &str, extra: &[&str]| {
        let out = sessions.path().join(name);
        let done = common::output_ok(
            Command::new(env!("CARGO_BIN_EXE_handmocap"))
                .args(["record", "--sim", "--seconds", "1"])
                .args(extra)
                .arg("--out")
                .arg(&out)
                .env("XDG_CONFIG_HOME", config.path()),
        );
        let stderr = String::from_utf8_lossy(&done.stderr).into_owned();
        let meta = SessionMeta::read(&out).unwrap();
        let index = meta
            .units
            .iter()
            .find(|u| u.slot == UnitSlot::Port(1))
            .unwrap()
            .imus
            .clone();
        (meta, index, stderr)
    };

    // The default store.
    let (meta, index, stderr) = record("default", &[]);
    assert_eq!(index, stored, "the stored calibration is the session's");
    assert_eq!(
        meta.calibration_store.len(),
        1,
        "{:?}",
        meta.calibration_store
    );
    assert_eq!(meta.calibration_store[0].unit_id, strip.unit_id);
    assert_eq!(meta.calibration_store[0].note, "magnetometer from rotation");
    assert!(
        stderr.contains(&format!("unit {:08X}: from the local store", strip.unit_id)),
        "{stderr}"
    );

    // The flash's, as asked.
    let (meta, index, _) = record("flash", &["--no-store"]);
    assert_eq!(index, strip.imus);
    assert!(meta.calibration_store.is_empty());

    // Another store, named.
    let other = tempfile::tempdir().unwrap();
    let (meta, index, _) = record("other", &["--store", other.path().to_str().unwrap()]);
    assert_eq!(index, strip.imus, "an empty store changes nothing");
    assert!(meta.calibration_store.is_empty());

    // A damaged store file: the flash's calibration, a warning that names the file, a session.
    std::fs::write(&file, "{ not json").unwrap();
    let (meta, index, stderr) = record("damaged", &[]);
    assert_eq!(index, strip.imus);
    assert!(meta.calibration_store.is_empty());
    assert!(
        stderr.contains("warning") && stderr.contains(&file.display().to_string()),
        "{stderr}"
    );
}

/// A fast fist at ±250 °/s: `info` lists the stretches at full scale and the report warns; at
/// ±2000 °/s there are none.
#[test]
fn stretches_at_full_scale_are_listed_by_info_and_warned_of_in_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let info = |out: &std::path::Path| -> serde_json::Value {
        let o = crate::common::output_ok(
            Command::new(env!("CARGO_BIN_EXE_handmocap"))
                .args(["info", "--json"])
                .arg(out),
        );
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let mut found = Vec::new();
    for range in ["250", "2000"] {
        let out = dir.path().join(range);
        let args = ["--scenario", "mixed", "--seed", "5", "--seconds", "20"];
        crate::common::record_cli(&out, &[&args[..], &["--gyr-range", range]].concat());
        let v = info(&out);
        found.push(v["full_scale"].as_array().unwrap().clone());
        if range == "250" {
            let report = crate::common::output_ok(
                Command::new(env!("CARGO_BIN_EXE_handmocap"))
                    .arg("report")
                    .arg(&out)
                    .arg("--out")
                    .arg(dir.path().join("r.pdf")),
            );
            let said = String::from_utf8_lossy(&report.stderr);
            assert!(said.contains("beyond the range set"), "{said}");
        }
    }
    let (narrow, wide) = (&found[0], &found[1]);
    println!(
        "±250 °/s: {} stretches at full scale, the first {:?}; ±2000 °/s: {}",
        narrow.len(),
        narrow.first(),
        wide.len()
    );
    assert!(wide.is_empty(), "{wide:?}");
    assert!(narrow.len() >= 10);
    // All gyroscope stretches of finger sensors, in the fast fist that starts near 9.9 s.
    assert!(
        narrow
            .iter()
            .all(|s| s["gyroscope"] == true && s["imu"] != 0)
    );
    let first = narrow[0]["from_s"].as_f64().unwrap();
    assert!((9.5..11.5).contains(&first), "{first}");
}
