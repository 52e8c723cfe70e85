//! Peak memory of reading a long session: a simulated recording of 17 IMUs at 1 kHz, then reprocessing
//! (offline), every export format and the report (alone and compared with an earlier session), each
//! in a process of its own whose peak resident set (`VmHWM`, what `/usr/bin/time -v` reports as
//! maximum resident set size) and wall time are printed.
//!
//! `cargo bench -p handmocap-session --bench memory` records 60 minutes (`HANDMOCAP_MEMORY_MINUTES`
//! to change; `HANDMOCAP_MEMORY_SESSION=DIR` reuses a recording, `HANDMOCAP_MEMORY_STEPS=c3d,report`
//! runs only those steps) and fails if any step's peak exceeds 1 GiB (ARCHITECTURE.md, "Memory").
//! Under `cargo test` it records 5 s and runs three steps, checking only that they work.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use handmocap_session::acquisition::record_simulated;
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::device::sim::SimConfig;
use handmocap_session::export::{self, Format};
use handmocap_session::report::{ReportOptions, generate};

/// The bound ARCHITECTURE.md states for a session of any length.
const LIMIT_KB: u64 = 1024 * 1024;

/// Peak resident set of this process so far, kB (Linux).
fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// One step, run in this (child) process.
fn child(step: &str, dir: &Path, out: &Path) {
    let kinematics = handmocap_core::kinematics::KinematicsOptions::default();
    let load =
        || DerivedSession::load(dir, ReprocessMode::Offline, 100.0, &kinematics, &|_| {}).unwrap();
    let format = |name: &str| match name {
        "csv" => Format::AnglesCsv,
        "json" => Format::Json,
        "sto" => Format::Sto,
        "mot" => Format::Mot,
        "c3d" => Format::C3d,
        "bvh" => Format::Bvh,
        other => panic!("no format {other}"),
    };
    match step {
        "reprocess" => {
            let s = load();
            assert!(!s.series.t_s.is_empty());
        }
        "sensors" => {
            export::csv::write_sensors_csv(dir, out).unwrap();
        }
        "report" => {
            generate(dir, None, out, &ReportOptions::default()).unwrap();
        }
        "report-compare" => {
            generate(dir, Some(dir), out, &ReportOptions::default()).unwrap();
        }
        f => {
            export::write(format(f), &load(), out).unwrap();
        }
    }
    println!("peak_rss_kb {}", peak_rss_kb().unwrap_or(0));
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(k) = args.iter().position(|a| a == "--child") {
        return child(
            &args[k + 1],
            Path::new(&args[k + 2]),
            Path::new(&args[k + 3]),
        );
    }
    let bench = args.iter().any(|a| a == "--bench");
    let minutes: f64 = std::env::var("HANDMOCAP_MEMORY_MINUTES")
        .ok()
        .and_then(|m| m.parse().ok())
        .unwrap_or(60.0);
    let seconds = if bench { minutes * 60.0 } else { 5.0 };
    let tmp = tempfile::tempdir().unwrap();
    let dir: PathBuf = match std::env::var_os("HANDMOCAP_MEMORY_SESSION") {
        Some(d) if bench => PathBuf::from(d),
        _ => {
            let dir = tmp.path().join("session");
            let started = Instant::now();
            record_simulated(&dir, &SimConfig::default(), seconds).unwrap();
            println!(
                "recorded {seconds:.0} s of 17 IMUs at 1 kHz in {:.1} s",
                started.elapsed().as_secs_f64()
            );
            dir
        }
    };
    let raw_mb = std::fs::metadata(dir.join("raw.hmlog")).map_or(0.0, |m| m.len() as f64 / 1e6);
    println!("session {} ({raw_mb:.0} MB raw log)", dir.display());
    let steps: &[(&str, &str)] = if bench {
        &[
            ("reprocess", "none"),
            ("csv", "angles.csv"),
            ("json", "angles.json"),
            ("sto", "angles.sto"),
            ("mot", "angles.mot"),
            ("c3d", "markers.c3d"),
            ("bvh", "hand.bvh"),
            ("sensors", "sensors.csv"),
            ("report", "report.pdf"),
            ("report-compare", "compare.pdf"),
        ]
    } else {
        &[
            ("reprocess", "none"),
            ("json", "angles.json"),
            ("report", "report.pdf"),
        ]
    };
    let exe = std::env::current_exe().unwrap();
    let only = std::env::var("HANDMOCAP_MEMORY_STEPS").unwrap_or_default();
    let mut worst = 0;
    for (step, file) in steps
        .iter()
        .filter(|(step, _)| only.is_empty() || only.split(',').any(|o| o == *step))
    {
        let out = tmp.path().join(file);
        let started = Instant::now();
        let output = Command::new(&exe)
            .args(["--child", step])
            .arg(&dir)
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            output.status.success(),
            "{step}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        let secs = started.elapsed().as_secs_f64();
        let text = String::from_utf8_lossy(&output.stdout);
        let kb: u64 = text
            .lines()
            .find_map(|l| l.strip_prefix("peak_rss_kb "))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        worst = worst.max(kb);
        println!(
            "{step:>15}: peak RSS {:7.1} MB, {secs:6.1} s",
            kb as f64 / 1024.0
        );
        let _ = std::fs::remove_file(&out);
    }
    if bench {
        assert!(
            worst <= LIMIT_KB,
            "a step's peak resident set was {:.0} MB, over the 1 GiB bound",
            worst as f64 / 1024.0
        );
    }
}
