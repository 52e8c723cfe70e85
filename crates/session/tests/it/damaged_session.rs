//! A session whose raw log is damaged in two places (bytes overwritten at a quarter of its length, the
//! file cut in half) loses only the records the damage touched: info names both ranges by offset and
//! attributes their samples to `damaged`, and the derived angles cover the intact records after the
//! overwrite, not only those before it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use handmocap_core::kinematics::KinematicsOptions;
use handmocap_protocol::GapCause;
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::device::sim::SimConfig;
use handmocap_session::recording::session::RAW_LOG_FILE;
use handmocap_session::recording::summarize;

fn rows(dir: &std::path::Path) -> Vec<f64> {
    DerivedSession::load(
        dir,
        ReprocessMode::Offline,
        100.0,
        &KinematicsOptions::default(),
        &|_| {},
    )
    .unwrap()
    .series
    .t_s
}

#[test]
fn a_log_overwritten_and_cut_in_half_keeps_every_intact_record() {
    let tmp = tempfile::tempdir().unwrap();
    let cut = tmp.path().join("cut");
    let damaged = tmp.path().join("damaged");
    common::record_session(&cut, &SimConfig::default(), 10.0);
    let log = std::fs::read(cut.join(RAW_LOG_FILE)).unwrap();
    let half = log.len() / 2;
    let quarter = log.len() / 4;
    std::fs::write(cut.join(RAW_LOG_FILE), &log[..half]).unwrap();
    // The same half, with 8 bytes overwritten at a quarter of the whole log.
    std::fs::create_dir_all(&damaged).unwrap();
    std::fs::copy(cut.join("session.json"), damaged.join("session.json")).unwrap();
    let mut bytes = log[..half].to_vec();
    bytes[quarter..quarter + 8].copy_from_slice(&[0xA5; 8]);
    std::fs::write(damaged.join(RAW_LOG_FILE), &bytes).unwrap();

    // What the intact records hold: the cut-only log minus the one overwritten record.
    let reference = rows(&cut);
    let got = rows(&damaged);
    println!(
        "rows: cut in half {}, cut and overwritten {} ({:.1}%)",
        reference.len(),
        got.len(),
        100.0 * got.len() as f64 / reference.len() as f64
    );
    assert!(
        reference.len() > 400,
        "{} rows in the first half",
        reference.len()
    );
    assert!(
        got.len() as f64 >= 0.95 * reference.len() as f64,
        "{} of {} rows",
        got.len(),
        reference.len()
    );
    // Rows after the overwrite are there (reading did not stop at it).
    let last = got.last().copied().unwrap_or(0.0);
    assert!(
        last > 0.9 * reference.last().copied().unwrap_or(0.0),
        "last row at {last} s"
    );

    let s = summarize(&damaged).unwrap();
    assert!(!s.closed_cleanly);
    assert_eq!(s.damaged_ranges.len(), 2, "{:#?}", s.damaged_ranges);
    let (over, tail) = (&s.damaged_ranges[0], &s.damaged_ranges[1]);
    println!("{over:?}\n{tail:?}");
    assert!(
        over.offset <= quarter as u64 && (quarter as u64) < over.offset + over.len,
        "the overwritten record at byte {quarter} is the damaged range {over:?}"
    );
    assert!(over.resumed_s.is_some() && over.after_s < over.resumed_s);
    assert!(over.lost_acc_gyr_samples > 0, "{over:?}");
    assert_eq!(
        tail.offset + tail.len,
        half as u64,
        "the tail runs to the end"
    );
    assert!(tail.resumed_s.is_none());
    // The samples of the overwritten record are gaps with cause `damaged`, and only those.
    let damaged_lost: u64 = s
        .gaps
        .iter()
        .filter(|g| g.cause == GapCause::Damaged && g.sensor == handmocap_protocol::Sensor::Acc)
        .map(|g| g.lost_samples)
        .sum();
    assert_eq!(
        damaged_lost,
        over.lost_acc_gyr_samples + tail.lost_acc_gyr_samples
    );
    assert!(
        s.damage
            .as_deref()
            .is_some_and(|d| d.contains(&format!("at byte {}", over.offset)))
    );
    // The summary of the overwritten log covers as long as the cut-only one.
    let cut_summary = summarize(&cut).unwrap();
    assert!(
        (s.duration_s - cut_summary.duration_s).abs() < 0.1,
        "{} vs {}",
        s.duration_s,
        cut_summary.duration_s
    );
}
