//! BROAD CSV readers: correct parsing of well-formed rows and clear, located errors on bad
//! input; uses small temporary files, never the real data set.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use handmocap_session::broad::{BroadError, read_reference, read_trial, trial_paths};

const HEADER: &str = "t,acc_x,acc_y,acc_z,gyr_x,gyr_y,gyr_z,mag_x,mag_y,mag_z,qw,qx,qy,qz,movement";

fn temp_file(name: &str, content: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("handmocap-broad-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, content).unwrap();
    path
}

#[test]
fn well_formed_trial_is_parsed_with_nan_ground_truth_as_none() {
    let path = temp_file(
        "01_ok.csv",
        &format!(
            "{HEADER}\n\
             0.0000,0.1,0.2,9.8,0.01,0.02,0.03,1,16,-42,NaN,NaN,NaN,NaN,0\n\
             0.0035,0.1,0.2,9.8,0.01,0.02,0.03,1,16,-42,2,0,0,0,1\n"
        ),
    );
    let t = read_trial(&path).unwrap();
    assert_eq!(t.name, "01_ok");
    assert_eq!(t.len(), 2);
    assert_eq!(t.sample_period_s, 0.0035);
    assert_eq!(t.acc_m_s2[1].z, 9.8);
    assert_eq!(t.gyr_rad_s[0].y, 0.02);
    assert_eq!(t.mag_ut[0].z, -42.0);
    assert_eq!(t.truth_world_from_sensor[0], None);
    assert_eq!(
        t.truth_world_from_sensor[1],
        Some(glam::DQuat::IDENTITY),
        "normalised"
    );
    assert_eq!(t.movement, vec![false, true]);
}

#[test]
fn bad_number_error_names_file_line_and_column() {
    let path = temp_file(
        "bad_number.csv",
        &format!(
            "{HEADER}\n0,0,0,9.8,0,0,0,1,16,-42,1,0,0,0,0\n0.0035,0,zero,9.8,0,0,0,1,16,-42,1,0,0,0,0\n"
        ),
    );
    let err = read_trial(&path).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            BroadError::Field {
                line: 3,
                column: "acc_y",
                ..
            }
        ),
        "{msg}"
    );
    assert!(msg.contains("bad_number.csv") && msg.contains("line 3") && msg.contains("zero"));
}

#[test]
fn wrong_header_missing_field_and_bad_flag_are_errors() {
    let header = temp_file("header.csv", "t,acc_x\n0,1\n");
    assert!(matches!(
        read_trial(&header),
        Err(BroadError::Header { .. })
    ));
    let short = temp_file(
        "short.csv",
        &format!("{HEADER}\n0,0,0,9.8,0,0,0,1,16,-42,1,0,0,0,0\n0.0035,0,0,9.8\n"),
    );
    let err = read_trial(&short).unwrap_err();
    assert!(matches!(err, BroadError::Csv { line: 3, .. }), "{err}");
    let flag = temp_file(
        "flag.csv",
        &format!("{HEADER}\n0,0,0,9.8,0,0,0,1,16,-42,1,0,0,0,2\n"),
    );
    let err = read_trial(&flag).unwrap_err();
    assert!(
        matches!(
            err,
            BroadError::Field {
                line: 2,
                column: "movement",
                ..
            }
        ),
        "{err}"
    );
    let empty = temp_file("empty.csv", &format!("{HEADER}\n"));
    assert!(matches!(
        read_trial(&empty),
        Err(BroadError::Content { .. })
    ));
    let missing = std::env::temp_dir().join("handmocap-no-such-file.csv");
    assert!(matches!(read_trial(&missing), Err(BroadError::Io { .. })));
}

#[test]
fn reference_file_is_parsed_and_bad_flag_is_located() {
    let ok = temp_file(
        "vqf_reference_01.csv",
        "qw,qx,qy,qz,delta,rest_detected,mag_dist_detected\n\
         0.9996984204040119,0.0058341685064566455,-0.004280921764922294,0.023467092457403072,0.046939609490291564,0,1\n",
    );
    let r = read_reference(&ok).unwrap();
    assert_eq!(r.world_from_sensor[0].w, 0.9996984204040119);
    assert_eq!(r.delta_rad[0], 0.046939609490291564);
    assert_eq!((r.rest_detected[0], r.mag_dist_detected[0]), (false, true));
    let bad = temp_file(
        "vqf_reference_bad.csv",
        "qw,qx,qy,qz,delta,rest_detected,mag_dist_detected\n1,0,0,0,0,yes,0\n",
    );
    let err = read_reference(&bad).unwrap_err();
    assert!(
        matches!(
            err,
            BroadError::Field {
                line: 2,
                column: "rest_detected",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn directory_listing_keeps_trials_and_skips_reference_files() {
    let trial = temp_file(
        "07_listing.csv",
        &format!("{HEADER}\n0,0,0,9.8,0,0,0,1,16,-42,1,0,0,0,1\n"),
    );
    let dir = trial.parent().unwrap().to_path_buf();
    temp_file(
        "vqf_reference_07.csv",
        "qw,qx,qy,qz,delta,rest_detected,mag_dist_detected\n1,0,0,0,0,0,0\n",
    );
    let found = trial_paths(&[dir]).unwrap();
    assert!(found.contains(&trial));
    assert!(
        found
            .iter()
            .all(|p| !p.to_string_lossy().contains("vqf_reference"))
    );
    let empty_dir = std::env::temp_dir().join(format!("handmocap-empty-{}", std::process::id()));
    std::fs::create_dir_all(&empty_dir).unwrap();
    assert!(matches!(
        trial_paths(&[empty_dir]),
        Err(BroadError::NoTrials { .. })
    ));
}
