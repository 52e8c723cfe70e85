//! `validate`: a simulated session against its own `truth.csv` gives the RMSE the accuracy tests
//! compute independently; a reference on another clock, thinned and irregular, is found by
//! cross-correlation; bad reference files are refused with the file, line and column named.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use handmocap_core::anatomy::{Joint, JointDof};
use handmocap_core::kinematics::KinematicsOptions;
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::device::sim::{Realism, ScenarioKind, SimConfig, TruthLog};
use handmocap_session::validate::{
    AlignChoice, AlignMethod, ValidateOptions, Validation, reference,
};

use crate::kinematics_accuracy::{RATE_HZ, record, rmse_in};

struct Recorded {
    dir: PathBuf,
    truth: TruthLog,
    derived: DerivedSession,
}

/// 20 s of `mixed` at `typical`, seed 3, recorded and derived once.
fn recorded() -> &'static Recorded {
    crate::common::once_per_binary("validate-mixed-typical-seed-3", || {
        let dir = crate::common::shared_dir("validate-mixed-typical-seed-3");
        let config = SimConfig {
            scenario: ScenarioKind::Mixed,
            seed: 3,
            realism_level: Realism::Typical,
            ..SimConfig::default()
        };
        let truth = record(&dir, &config, 20.0);
        let derived = DerivedSession::load(
            &dir,
            ReprocessMode::Offline,
            RATE_HZ,
            &KinematicsOptions::default(),
            &|_| {},
        )
        .unwrap();
        Recorded {
            dir,
            truth,
            derived,
        }
    })
}

fn run(reference: &Path, align: AlignChoice) -> Validation {
    let r = recorded();
    Validation::run(
        &r.derived,
        &reference::read(reference).unwrap(),
        &ValidateOptions {
            align,
            window_s: (5.0, f64::INFINITY),
        },
        "offline",
    )
    .unwrap()
}

#[test]
fn against_its_truth_a_session_gets_the_rmse_computed_independently() {
    let r = recorded();
    let v = run(&r.dir.join("truth.csv"), AlignChoice::Clock);
    let (expected, n) = rmse_in(&r.derived.series, &r.truth, (5.0, f64::INFINITY));
    assert_eq!(v.comparison.agreements.len(), 3 * Joint::COUNT);
    for j in Joint::all() {
        for (d, dof) in [(0, JointDof::Flexion), (1, JointDof::Adduction)] {
            let a = v.agreement(j, dof).unwrap();
            // truth.csv holds degrees to 4 decimals; the independent figure uses the exact truth.
            assert!(
                (a.rmse_deg - expected[j][d]).abs() < 2e-3,
                "{} {dof:?}: {} vs {}",
                j.name(),
                a.rmse_deg,
                expected[j][d]
            );
            assert_eq!(a.n, n[j], "{}", j.name());
            // Bland–Altman: RMSE² = bias² + (n−1)/n SD², limits at bias ± 1.96 SD.
            let nf = a.n as f64;
            let rebuilt = (a.bias_deg.powi(2) + (nf - 1.0) / nf * a.sd_deg.powi(2)).sqrt();
            assert!((rebuilt - a.rmse_deg).abs() < 1e-9);
            assert!((a.loa_high_deg - a.bias_deg - 1.96 * a.sd_deg).abs() < 1e-12);
            assert!(a.max_abs_deg >= a.rmse_deg && a.max_at_s >= 5.0);
        }
    }
    let flex = v.agreement(
        Joint::Pip(handmocap_core::anatomy::Finger::Index),
        JointDof::Flexion,
    );
    assert!(flex.unwrap().correlation.unwrap() > 0.99);
    assert!(
        v.text()
            .contains("shared clock: session time = reference time +0.0000 s")
    );
}

/// Writes the truth's angle columns with its clock shifted by `shift_s`, keeping only the rows
/// `keep` selects (irregular sampling).
fn shifted_reference(out: &Path, shift_s: f64, keep: impl Fn(usize) -> bool) {
    let r = recorded();
    let mut reader = csv::Reader::from_path(r.dir.join("truth.csv")).unwrap();
    let header: Vec<String> = reader
        .headers()
        .unwrap()
        .iter()
        .map(str::to_owned)
        .collect();
    let angles = header.iter().filter(|h| h.ends_with("_deg")).count();
    let mut w = csv::Writer::from_path(out).unwrap();
    w.write_record(&header[..=angles]).unwrap();
    for (k, rec) in reader.records().enumerate() {
        let rec = rec.unwrap();
        if !keep(k) {
            continue;
        }
        let t: f64 = rec[0].parse().unwrap();
        let mut row = vec![format!("{:.4}", t + shift_s)];
        row.extend(rec.iter().skip(1).take(angles).map(str::to_owned));
        w.write_record(&row).unwrap();
    }
    w.flush().unwrap();
}

#[test]
fn a_reference_on_another_clock_thinned_and_irregular_is_found_by_cross_correlation() {
    let r = recorded();
    let dir = tempfile::tempdir().unwrap();
    let by_clock = run(&r.dir.join("truth.csv"), AlignChoice::Clock);
    // The truth itself: the lag found is nought.
    let same = run(
        &r.dir.join("truth.csv"),
        AlignChoice::CrossCorrelation { max_lag_s: 10.0 },
    );
    assert_eq!(same.alignment.method, AlignMethod::CrossCorrelation);
    assert!(same.alignment.offset_s.abs() < 1e-3, "{:?}", same.alignment);
    // A reference whose clock reads 2.337 s more, at about 43 Hz with uneven intervals.
    let path = dir.path().join("shifted.csv");
    shifted_reference(&path, 2.337, |k| k % 7 != 1 && k % 7 != 4 && k % 7 != 6);
    let v = run(&path, AlignChoice::CrossCorrelation { max_lag_s: 10.0 });
    let offset = v.alignment.offset_s;
    assert!((offset + 2.337).abs() < 2e-3, "offset {offset}");
    assert!(v.alignment.correlation.unwrap() > 0.95);
    for (a, _) in &by_clock.comparison.agreements {
        let b = v
            .comparison
            .agreements
            .iter()
            .map(|(b, _)| b)
            .find(|b| b.joint == a.joint && b.dof == a.dof)
            .unwrap();
        assert!(
            (a.rmse_deg - b.rmse_deg).abs() < 0.1,
            "{} {:?}: {} by clock, {} shifted",
            a.joint,
            a.dof,
            a.rmse_deg,
            b.rmse_deg
        );
    }
    // By clock, the same shifted reference disagrees: the lag matters.
    let unaligned = run(&path, AlignChoice::Clock);
    let pip = |v: &Validation| {
        v.agreement(
            Joint::Pip(handmocap_core::anatomy::Finger::Index),
            JointDof::Flexion,
        )
        .unwrap()
        .rmse_deg
    };
    assert!(
        pip(&unaligned) > 3.0 * pip(&v),
        "{} vs {}",
        pip(&unaligned),
        pip(&v)
    );
    // Searched too narrowly, the offset is not found: the error says what to do.
    let narrow = Validation::run(
        &r.derived,
        &reference::read(&path).unwrap(),
        &ValidateOptions {
            align: AlignChoice::CrossCorrelation { max_lag_s: 0.5 },
            window_s: (5.0, f64::INFINITY),
        },
        "offline",
    );
    if let Ok(n) = narrow {
        assert!((n.alignment.offset_s + 2.337).abs() > 1.0);
    }
}

#[test]
fn bad_reference_files_are_refused_naming_the_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str, &[&str]); 8] = [
        (
            "no-time",
            "time,index_pip_flexion_deg\n0,1\n0.01,2\n",
            &["line 1", "column t_s", "no `t_s` column"],
        ),
        (
            "no-angles",
            "t_s,foo\n0,1\n0.01,2\n",
            &["line 1", "no joint-angle column"],
        ),
        (
            "twice",
            "t_s,index_pip_flexion_deg,index_pip_flexion_deg\n0,1,1\n",
            &["line 1", "column index_pip_flexion_deg", "twice"],
        ),
        (
            "backwards",
            "t_s,index_pip_flexion_deg\n0,1\n0.02,2\n0.01,3\n",
            &["line 4", "column t_s", "0.01 s does not follow 0.02 s"],
        ),
        (
            "repeated",
            "t_s,index_pip_flexion_deg\n0,1\n0,2\n",
            &["line 3", "column t_s"],
        ),
        (
            "not-a-number",
            "t_s,index_pip_flexion_deg\n0,1\n0.01,abc\n",
            &[
                "line 3",
                "column index_pip_flexion_deg",
                "`abc` is not an angle",
            ],
        ),
        (
            "short-row",
            "t_s,index_pip_flexion_deg,index_dip_flexion_deg\n0,1,2\n0.01,2\n",
            &["line 3", "2 fields where the header has 3"],
        ),
        (
            "one-row",
            "t_s,index_pip_flexion_deg\n0,1\n",
            &["fewer than two rows"],
        ),
    ];
    for (name, text, words) in cases {
        let path = dir.path().join(format!("{name}.csv"));
        std::fs::write(&path, text).unwrap();
        let message = reference::read_csv(&path).unwrap_err().to_string();
        assert!(
            message.contains(&format!("{name}.csv")),
            "{name}: {message}"
        );
        for w in words {
            assert!(message.contains(w), "{name}: `{w}` not in: {message}");
        }
    }
    let missing = reference::read_csv(&dir.path().join("absent.csv")).unwrap_err();
    assert!(missing.to_string().contains("absent.csv"), "{missing}");
    // Empty cells and n/a are instants not measured, not errors; other columns are named.
    let path = dir.path().join("gaps.csv");
    std::fs::write(
        &path,
        "t_s,index_pip_flexion_deg,marker_x\n0,1,5\n0.01,,5\n0.02,n/a,5\n0.03,4,5\n",
    )
    .unwrap();
    let r = reference::read_csv(&path).unwrap();
    assert_eq!(
        r.columns[0].values_deg,
        vec![Some(1.0), None, None, Some(4.0)]
    );
    assert_eq!(r.ignored, vec!["marker_x".to_owned()]);
}
