//! `handmocap validate` from the command line: a simulated session against its truth.csv as a table,
//! as JSON and as a PDF a reader can open (a summary page and a page per digit, read back by an
//! independent parser); a bad reference fails with its line named, a non-zero exit and no PDF.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use crate::common;

#[test]
fn validate_prints_writes_json_and_a_pdf_with_a_page_per_digit() {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("s");
    common::record_cli(&session, &["--seconds", "12", "--seed", "2"]);
    let bin = env!("CARGO_BIN_EXE_handmocap");
    let truth = session.join("truth.csv");
    let pdf = dir.path().join("validation.pdf");
    let out = common::output_ok(
        Command::new(bin)
            .args(["validate", "--from", "4", "--json", "--reference"])
            .arg(&truth)
            .arg("--out")
            .arg(&pdf)
            .arg(&session),
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(json["format"], "handmocap-validation v1");
    assert_eq!(json["alignment"]["method"], "cross-correlation");
    assert!(json["alignment"]["offset_s"].as_f64().unwrap().abs() < 2e-3);
    let rows = json["agreement"].as_array().unwrap();
    assert_eq!(rows.len(), 48);
    let pip = rows
        .iter()
        .find(|r| r["joint"] == "index_pip" && r["dof"] == "flexion")
        .unwrap();
    let rmse = pip["rmse_deg"].as_f64().unwrap();
    assert!(rmse > 0.0 && rmse < 15.0, "{rmse}");
    assert!(json["compared_s"][0].as_f64().unwrap() >= 4.0);

    let pages = pdf_extract::extract_text_from_mem_by_pages(&std::fs::read(&pdf).unwrap()).unwrap();
    assert_eq!(pages.len(), 7, "summary, wrist, five digits");
    assert!(pages[0].contains("Agreement with a reference"));
    assert!(pages[0].contains("cross-correlation of the flexion signals"));
    let title = format!("Index PIP flexion (RMSE {rmse:.2}°)");
    assert!(pages[3].contains(&title), "{title} not on the index page");
    for (k, name) in ["Wrist", "Thumb", "Index", "Middle", "Ring", "Little"]
        .iter()
        .enumerate()
    {
        assert!(
            pages[k + 1].contains(&format!("{name}: flexion")),
            "page {}",
            k + 2
        );
        assert!(pages[k + 1].contains("Bland-Altman"));
    }

    // The table names the method and every joint.
    let table = common::output_ok(
        Command::new(bin)
            .args(["validate", "--align", "clock", "--reference"])
            .arg(&truth)
            .arg(&session),
    );
    let text = String::from_utf8(table.stdout).unwrap();
    assert!(text.contains("shared clock"), "{text}");
    assert_eq!(
        text.lines().filter(|l| l.starts_with("little_dip")).count(),
        3
    );

    // A reference with a row out of order: the line is named, nothing is written.
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "t_s,index_pip_flexion_deg\n0,1\n0.02,2\n0.01,3\n").unwrap();
    let bad_pdf = dir.path().join("bad.pdf");
    let failed = Command::new(bin)
        .args(["validate", "--reference"])
        .arg(&bad)
        .arg("--out")
        .arg(&bad_pdf)
        .arg(&session)
        .output()
        .unwrap();
    assert!(!failed.status.success());
    let err = String::from_utf8(failed.stderr).unwrap();
    assert!(err.contains("bad.csv, line 4, column t_s"), "{err}");
    assert!(!bad_pdf.exists());
    // --events without --align events is refused before anything is read.
    let refused = Command::new(bin)
        .args(["validate", "--events", "e.tsv", "--reference"])
        .arg(&truth)
        .arg(&session)
        .output()
        .unwrap();
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("--events is for --align events only")
    );
}

#[test]
fn a_bids_motion_file_of_joint_angles_is_a_reference_too() {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("s");
    common::record_cli(
        &session,
        &["--seconds", "6", "--seed", "4", "--pseudonym", "P09"],
    );
    let bin = env!("CARGO_BIN_EXE_handmocap");
    let dataset = dir.path().join("d");
    common::output_ok(
        Command::new(bin)
            .args(["export-bids", "--out"])
            .arg(&dataset)
            .arg(&session),
    );
    let motion =
        dataset.join("sub-P09/ses-01/motion/sub-P09_ses-01_task-free_tracksys-imu_motion.tsv");
    let out = common::output_ok(
        Command::new(bin)
            .args(["validate", "--align", "clock", "--json", "--reference"])
            .arg(&motion)
            .arg(&session),
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = json["agreement"].as_array().unwrap();
    assert_eq!(rows.len(), 48, "every joint's three angles");
    // The dataset holds this session's own angles to 3 decimals.
    for r in rows {
        assert!(r["max_abs_deg"].as_f64().unwrap() <= 0.0006, "{r}");
        assert!(r["n"].as_u64().unwrap() >= 595, "{r}");
    }
}
