//! `handmocap import`: a session exported with `export-bids --raw` comes back with the same joint
//! angles (and the BIDS validator accepts the dataset); so does the same data rewritten in the plain
//! CSV layout with other units and names; a dataset written by another program from the BIDS
//! specification alone (irregular sampling, a sensor without magnetometer) imports and agrees with
//! its own truth; and every kind of bad input is refused with its message, leaving the store as it
//! was.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common;

fn handmocap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_handmocap"));
    c.env("XDG_CONFIG_HOME", common::NO_USER_CONFIG);
    c
}

/// `export --format csv` of `session`: header and rows.
fn angles(session: &Path, out: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    common::output_ok(
        handmocap()
            .args(["export", "--format", "csv", "--out"])
            .arg(out)
            .arg(session),
    );
    common::read_csv(out)
}

/// The largest difference (°) of any joint angle at any instant between two exports, and how many
/// values were compared; a value measured in one and not the other fails.
fn largest_difference(
    a: &(Vec<String>, Vec<Vec<String>>),
    b: &(Vec<String>, Vec<Vec<String>>),
) -> (f64, usize) {
    assert_eq!(a.0, b.0);
    assert_eq!(a.1.len(), b.1.len(), "as many instants");
    let cols: Vec<usize> = (1..a.0.len())
        .filter(|&k| a.0[k].ends_with("_deg") && !a.0[k].ends_with("_heading_sd_deg"))
        .collect();
    let (mut worst, mut n) = (0.0f64, 0);
    for (ra, rb) in a.1.iter().zip(&b.1) {
        assert_eq!(ra[0], rb[0]);
        for &k in &cols {
            match (ra[k].as_str(), rb[k].as_str()) {
                ("", "") => {}
                (x, y) => {
                    let d = (x.parse::<f64>().unwrap() - y.parse::<f64>().unwrap()).abs();
                    worst = worst.max(d);
                    n += 1;
                }
            }
        }
    }
    (worst, n)
}

/// A simulated `mixed` session (typical subject) as a BIDS dataset with its raw sensor data.
fn session_and_dataset(dir: &Path) -> (PathBuf, PathBuf) {
    let session = dir.join("original");
    common::record_cli(
        &session,
        &[
            "--seconds",
            "10",
            "--seed",
            "3",
            "--pseudonym",
            "P05",
            "--task",
            "free",
            "--side",
            "left",
        ],
    );
    let dataset = dir.join("dataset");
    common::output_ok(
        handmocap()
            .args(["export-bids", "--raw", "--out"])
            .arg(&dataset)
            .arg(&session),
    );
    (session, dataset)
}

fn only_session(store: &Path) -> PathBuf {
    let found: Vec<PathBuf> = std::fs::read_dir(store)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(found.len(), 1, "{found:?}");
    found[0].clone()
}

#[test]
fn a_session_exported_to_bids_with_its_raw_data_imports_with_the_same_angles() {
    let dir = tempfile::tempdir().unwrap();
    let (session, dataset) = session_and_dataset(dir.path());
    if let Some(validator) = crate::lab_tools::lab_tool("bids-validator-deno") {
        let check = Command::new(validator)
            .arg(&dataset)
            .args(["--format", "json"])
            .output()
            .unwrap();
        let report: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
        let issues = report["issues"]["issues"].as_array().unwrap();
        let errors: Vec<_> = issues.iter().filter(|i| i["severity"] == "error").collect();
        assert!(errors.is_empty(), "{errors:#?}");
        eprintln!("bids-validator: 0 errors, {} warnings", issues.len());
    }
    let store = dir.path().join("store");
    let done = common::output_ok(
        handmocap()
            .arg("import")
            .arg(&dataset)
            .arg("--sessions")
            .arg(&store),
    );
    assert!(String::from_utf8_lossy(&done.stderr).contains("(17 sensors)"));
    let imported = only_session(&store);
    let meta = handmocap_session::recording::SessionMeta::read(&imported).unwrap();
    assert_eq!(meta.patient_pseudonym.as_deref(), Some("P05"));
    assert_eq!(meta.side, handmocap_core::anatomy::Side::Left);
    let original = angles(&session, &dir.path().join("a.csv"));
    let back = angles(&imported, &dir.path().join("b.csv"));
    let (worst, n) = largest_difference(&original, &back);
    eprintln!("BIDS round trip: {n} joint angles, largest difference {worst:.4}°");
    assert!(n > 40 * 900 && worst <= 0.05, "{worst}° over {n}");
    // The copies of the sources are kept, checksummed, and `info` names them.
    let info = common::output_ok(handmocap().arg("info").arg(&imported));
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("source     imported from sub-P05_ses-01_task-free (bids)"),
        "{text}"
    );
    assert!(text.contains("tracksys-imuraw_motion.tsv") && text.contains("sha256 "));
    assert!(
        imported
            .join("source/sub-P05_ses-01_task-free_tracksys-imuraw_motion.tsv")
            .is_file()
    );
    // Metrics and progress read it as any session.
    common::output_ok(handmocap().args(["metrics", "--json"]).arg(&imported));
    let progress = common::output_ok(
        handmocap()
            .args(["progress", "P05", "--all", "--json", "--sessions"])
            .arg(&store),
    );
    let listed: serde_json::Value = serde_json::from_slice(&progress.stdout).unwrap();
    assert_eq!(
        listed["sessions"].as_array().map(Vec::len),
        Some(1),
        "{listed}"
    );
    // The report reads it as any session and says where it came from, in clinical words.
    let pdf = dir.path().join("r.pdf");
    common::output_ok(
        handmocap()
            .arg("report")
            .arg(&imported)
            .arg("--out")
            .arg(&pdf),
    );
    let text = pdf_extract::extract_text_from_mem(&std::fs::read(&pdf).unwrap()).unwrap();
    let text = text.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        text.contains("imported from sub-P05_ses-01_task-free (BIDS, 17 sensors)"),
        "{text}"
    );
    assert!(!text.contains("docs/"));
}

/// The raw motion file of the dataset as (channels, rows of cells).
fn raw_motion(dataset: &Path) -> (Vec<Vec<String>>, Vec<Vec<String>>) {
    let motion_dir = dataset.join("sub-P05/ses-01/motion");
    let stem = motion_dir.join("sub-P05_ses-01_task-free_tracksys-imuraw");
    let read = |suffix: &str| -> Vec<Vec<String>> {
        std::fs::read_to_string(format!("{}{suffix}", stem.display()))
            .unwrap()
            .lines()
            .map(|l| l.split('\t').map(str::to_owned).collect())
            .collect()
    };
    (read("_channels.tsv").split_off(1), read("_motion.tsv"))
}

#[test]
fn the_same_data_in_the_csv_layout_with_other_units_and_names_gives_the_same_angles() {
    let dir = tempfile::tempdir().unwrap();
    let (session, dataset) = session_and_dataset(dir.path());
    let (channels, rows) = raw_motion(&dataset);
    // Sensors named S0, S1, … in time order of the channels, ms, g, deg/s and nT.
    let mut names: BTreeMap<String, String> = BTreeMap::new();
    let mut header = vec!["time [ms]".to_owned()];
    let mut scale = vec![1000.0];
    for ch in &channels[1..] {
        let n = names.len();
        let short = names
            .entry(ch[3].clone())
            .or_insert_with(|| format!("S{n}"))
            .clone();
        let (kind, unit, f) = match ch[2].as_str() {
            "ACCEL" => ("acc", "g", 1.0 / 9.80665),
            "GYRO" => ("gyr", "deg/s", 180.0 / std::f64::consts::PI),
            _ => ("mag", "nT", 1000.0),
        };
        header.push(format!("{short}_{kind}_{} [{unit}]", ch[1]));
        scale.push(f);
    }
    let csv_path = dir.path().join("lab.csv");
    let mut w = csv::Writer::from_path(&csv_path).unwrap();
    w.write_record(&header).unwrap();
    for row in &rows {
        let cells: Vec<String> = row
            .iter()
            .zip(&scale)
            .map(|(c, f)| match c.as_str() {
                "n/a" => String::new(),
                v => format!("{:.12e}", v.parse::<f64>().unwrap() * f),
            })
            .collect();
        w.write_record(&cells).unwrap();
    }
    w.flush().unwrap();
    let map = dir.path().join("map.tsv");
    let mut text = String::from("tracked_point\tsegment\n");
    for (segment, short) in &names {
        text += &format!("{short}\t{segment}\n");
    }
    std::fs::write(&map, text).unwrap();
    std::fs::write(
        dir.path().join("lab.json"),
        r#"{"side": "left", "pseudonym": "P05", "task": "free"}"#,
    )
    .unwrap();
    let imported = dir.path().join("imported");
    common::output_ok(
        handmocap()
            .arg("import")
            .arg(&csv_path)
            .arg("--map")
            .arg(&map)
            .arg("--out")
            .arg(&imported),
    );
    let original = angles(&session, &dir.path().join("a.csv"));
    let back = angles(&imported, &dir.path().join("b.csv"));
    let (worst, n) = largest_difference(&original, &back);
    eprintln!(
        "CSV (ms, g, deg/s, nT, other names): {n} joint angles, largest difference {worst:.4}°"
    );
    assert!(n > 40 * 900 && worst <= 0.05, "{worst}° over {n}");
}

#[test]
fn a_dataset_another_program_wrote_from_the_bids_specification_imports_and_agrees_with_its_truth() {
    let dir = tempfile::tempdir().unwrap();
    let foreign = foreign_dataset(dir.path());
    let imported = dir.path().join("imported");
    let done = common::output_ok(
        handmocap()
            .arg("import")
            .arg(&foreign)
            .arg("--map")
            .arg(foreign.join("map.tsv"))
            .arg("--out")
            .arg(&imported),
    );
    let notes = String::from_utf8_lossy(&done.stderr);
    assert!(notes.contains("irregular sampling"), "{notes}");
    let meta = handmocap_session::recording::SessionMeta::read(&imported).unwrap();
    assert_eq!(meta.hand_length_m, Some(0.19));
    assert_eq!(meta.markers.len(), 2);
    let info = common::output_ok(handmocap().arg("info").arg(&imported));
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("IdxMid -> index_middle") && text.contains("no magnetometer"),
        "{text}"
    );
    for online in [false, true] {
        let mut c = handmocap();
        c.args([
            "validate",
            "--align",
            "clock",
            "--from",
            "1",
            "--json",
            "--reference",
        ])
        .arg(foreign.join("truth.csv"))
        .arg(&imported);
        if online {
            c.arg("--online");
        }
        let out = common::output_ok(&mut c);
        let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for row in json["agreement"].as_array().unwrap() {
            let rmse = row["rmse_deg"].as_f64().unwrap();
            eprintln!(
                "foreign dataset, online {online}: {} RMSE {rmse:.3}°",
                row["joint"]
            );
            assert!(rmse < 1.0, "{row}");
        }
        assert_eq!(json["agreement"].as_array().unwrap().len(), 2);
    }
}

/// The dataset `tests/tools/foreign_bids.py` writes (with its `truth.csv` and `map.tsv`), in `dir`.
pub fn foreign_dataset(dir: &Path) -> PathBuf {
    let foreign = dir.join("foreign");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tools/foreign_bids.py");
    let ok = Command::new("python3")
        .arg(&script)
        .arg(&foreign)
        .status()
        .unwrap();
    assert!(ok.success(), "python3 {}", script.display());
    foreign
}

/// Everything under `dir`, hidden files too, with sizes.
fn listing(dir: &Path) -> Vec<(PathBuf, u64)> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(listing(&p));
            } else {
                out.push((p.clone(), e.metadata().unwrap().len()));
            }
        }
    }
    out.sort();
    out
}

/// A two-sensor CSV (hand, index_proximal at rest) with `edit` applied to its text.
fn small_csv(path: &Path, edit: impl Fn(String) -> String) {
    let mut text = String::from(
        "time [s],hand_acc_x [m/s^2],hand_acc_y [m/s^2],hand_acc_z [m/s^2],hand_gyr_x [rad/s],\
         hand_gyr_y [rad/s],hand_gyr_z [rad/s],index_proximal_acc_x [m/s^2],\
         index_proximal_acc_y [m/s^2],index_proximal_acc_z [m/s^2],index_proximal_gyr_x [rad/s],\
         index_proximal_gyr_y [rad/s],index_proximal_gyr_z [rad/s]\n",
    );
    for k in 0..300 {
        text += &format!("{:.3},0,0,9.81,0,0,0,0,0,9.81,0,0,0\n", k as f64 / 100.0);
    }
    std::fs::write(path, edit(text)).unwrap();
}

/// A store under `dir` holding one good import, and its files.
fn store_with_one_import(dir: &Path) -> (PathBuf, Vec<(PathBuf, u64)>) {
    let store = dir.join("store");
    let good = dir.join("good.csv");
    small_csv(&good, |t| t);
    common::output_ok(
        handmocap()
            .arg("import")
            .arg(&good)
            .arg("--sessions")
            .arg(&store),
    );
    let before = listing(&store);
    assert!(!before.is_empty());
    (store, before)
}

/// `import PATH [--map MAP] --sessions STORE` fails, says every one of `words`, and leaves the
/// store's files as `before`.
fn refused(
    path: &Path,
    map: Option<&Path>,
    store: &Path,
    before: &[(PathBuf, u64)],
    name: &str,
    words: &[&str],
) {
    let mut c = handmocap();
    c.arg("import").arg(path).arg("--sessions").arg(store);
    if let Some(m) = map {
        c.arg("--map").arg(m);
    }
    let out = c.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{name}: accepted");
    for w in words {
        assert!(err.contains(w), "{name}: `{w}` not in: {err}");
    }
    assert_eq!(listing(store), before, "{name}: the store changed");
}

#[test]
fn bad_input_is_refused_with_its_message_and_the_store_is_left_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let (store, before) = store_with_one_import(dir.path());
    let map_dup = dir.path().join("dup.tsv");
    std::fs::write(&map_dup, "tracked_point\tsegment\nhand\tindex_proximal\n").unwrap();
    let map_bad = dir.path().join("badseg.tsv");
    std::fs::write(&map_bad, "tracked_point\tsegment\nhand\tpinky_tip\n").unwrap();
    type Edit = fn(String) -> String;
    let cases: Vec<(&str, Edit, Option<&Path>, &[&str])> = vec![
        (
            "unmapped",
            |t| t.replace("index_proximal_", "wand_"),
            None,
            &["the sensor `wand` is on no segment", "--map"],
        ),
        (
            "doubly-mapped",
            |t| t,
            Some(&map_dup),
            &["is on index_proximal as", "one sensor per segment"],
        ),
        (
            "no-unit",
            |t| t.replacen("hand_gyr_x [rad/s]", "hand_gyr_x", 1),
            None,
            &["channel hand_gyr_x has no unit"],
        ),
        (
            "unknown-unit",
            |t| t.replacen("[rad/s]", "[furlong/s]", 1),
            None,
            &["`furlong/s`", "not a unit of angular rate"],
        ),
        (
            "short-row",
            |t| t.replacen("0.050,0,0,9.81,0,0,0,0,0,9.81,0,0,0", "0.050,0,0,9.81", 1),
            None,
            &["line 7", "4 fields where the header has 13"],
        ),
        (
            "time-back",
            |t| t.replacen("0.050,", "0.010,", 1),
            None,
            &["line 7", "column time [s]", "does not follow"],
        ),
        (
            "not-a-number",
            |t| t.replacen("0.050,0,0,9.81", "0.050,0,zero,9.81", 1),
            None,
            &["line 7", "hand_acc_y [m/s^2]", "`zero` is not a number"],
        ),
        (
            "bad-segment-map",
            |t| t,
            Some(&map_bad),
            &["badseg.tsv, line 2", "`pinky_tip` is not a segment"],
        ),
        (
            "milliseconds",
            |t| t.replacen("2.990,", "99999.990,", 1),
            None,
            &["spans 28 hours", "in seconds"],
        ),
    ];
    for (name, edit, map, words) in cases {
        let path = dir.path().join(format!("{name}.csv"));
        small_csv(&path, edit);
        refused(&path, map, &store, &before, name, words);
    }
}

#[test]
fn bad_bids_is_refused_with_its_message_and_the_store_is_left_as_it_was() {
    let dir = tempfile::tempdir().unwrap();
    let (store, before) = store_with_one_import(dir.path());
    // A channel without units, and a motion row of the wrong length.
    let bids = dir.path().join("bids");
    let motion = bids.join("sub-01/motion");
    std::fs::create_dir_all(&motion).unwrap();
    std::fs::write(
        bids.join("dataset_description.json"),
        r#"{"Name": "x", "BIDSVersion": "1.9.0"}"#,
    )
    .unwrap();
    let stem = motion.join("sub-01_task-rest_tracksys-a");
    let mut channels = String::from("name\tcomponent\ttype\ttracked_point\tunits\n");
    for (kind, unit) in [("ACCEL", "m/s^2"), ("GYRO", "n/a")] {
        for c in ["x", "y", "z"] {
            channels += &format!("h_{kind}_{c}\t{c}\t{kind}\thand\t{unit}\n");
        }
    }
    std::fs::write(format!("{}_channels.tsv", stem.display()), &channels).unwrap();
    std::fs::write(
        format!("{}_motion.json", stem.display()),
        r#"{"SamplingFrequency": 100}"#,
    )
    .unwrap();
    let rows: String = (0..50).map(|_| "0\t0\t9.81\t0\t0\t0\n").collect();
    std::fs::write(format!("{}_motion.tsv", stem.display()), &rows).unwrap();
    let run = |words: &[&str]| refused(&bids, None, &store, &before, "bids", words);
    run(&[
        "sub-01_task-rest_tracksys-a_channels.tsv",
        "channel h_GYRO_x has no unit",
    ]);
    std::fs::write(
        format!("{}_channels.tsv", stem.display()),
        channels.replace("n/a", "rad/s"),
    )
    .unwrap();
    std::fs::write(
        format!("{}_motion.tsv", stem.display()),
        rows.replacen("0\t0\t9.81\t0\t0\t0\n", "0\t0\t9.81\n", 1),
    )
    .unwrap();
    run(&[
        "_motion.tsv, line 1",
        "3 values where its _channels.tsv names 6 channels",
    ]);
}

/// RMSE (°) against the session's `truth.csv` per joint and degree of freedom ("index_pip
/// flexion"), offline, clock-aligned, from 2 s.
fn rmse_against_truth(session: &Path, truth: &Path) -> BTreeMap<String, f64> {
    let out = common::output_ok(
        handmocap()
            .args([
                "validate",
                "--align",
                "clock",
                "--from",
                "2",
                "--json",
                "--reference",
            ])
            .arg(truth)
            .arg(session),
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    json["agreement"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|r| {
            let name = format!("{} {}", r["joint"].as_str()?, r["dof"].as_str()?);
            Some((name, r["rmse_deg"].as_f64()?))
        })
        .collect()
}

/// A lab whose thumb sensors have no magnetometer, the others one: the thumb's sensors' headings
/// are their own, so its joints take their relative headings from the reference pose and the
/// constraints, not from magnetometers that are not there (nor from unrelated 6D headings taken
/// as magnetic north: the CMC's ab/adduction read 24° off so). Every joint's RMSE against the
/// truth stays within 1.5° of the original's (the thumb IP's ab/adduction is the furthest: no
/// constraint holds its heading, the gyroscopes do from the pose on).
#[test]
fn a_thumb_without_magnetometers_among_sensors_with_them_keeps_its_accuracy() {
    let dir = tempfile::tempdir().unwrap();
    let (session, dataset) = session_and_dataset(dir.path());
    let stem = dataset.join("sub-P05/ses-01/motion/sub-P05_ses-01_task-free_tracksys-imuraw");
    let path = |suffix: &str| PathBuf::from(format!("{}{suffix}", stem.display()));
    let (channels, rows) = raw_motion(&dataset);
    let header = std::fs::read_to_string(path("_channels.tsv")).unwrap();
    let header = header.lines().next().unwrap().to_owned();
    // The thumb's MAGN channels and their columns go.
    let dropped: Vec<bool> = channels
        .iter()
        .map(|c| c[2] == "MAGN" && c[3].starts_with("thumb"))
        .collect();
    assert_eq!(dropped.iter().filter(|d| **d).count(), 9);
    let keep = |cells: &[String]| -> String {
        let kept: Vec<&str> = cells
            .iter()
            .zip(&dropped)
            .filter(|(_, d)| !**d)
            .map(|(c, _)| c.as_str())
            .collect();
        kept.join("\t")
    };
    let mut text = header + "\n";
    for c in &channels {
        if !(c[2] == "MAGN" && c[3].starts_with("thumb")) {
            text += &(c.join("\t") + "\n");
        }
    }
    std::fs::write(path("_channels.tsv"), text).unwrap();
    let motion: Vec<String> = rows.iter().map(|r| keep(r)).collect();
    std::fs::write(path("_motion.tsv"), motion.join("\n") + "\n").unwrap();
    let imported = dir.path().join("imported");
    common::output_ok(
        handmocap()
            .arg("import")
            .arg(&dataset)
            .arg("--out")
            .arg(&imported),
    );
    let truth = session.join("truth.csv");
    let (before, after) = (
        rmse_against_truth(&session, &truth),
        rmse_against_truth(&imported, &truth),
    );
    assert_eq!(before.len(), 48);
    for (name, b) in &before {
        let a = after[name];
        if name.starts_with("thumb") {
            eprintln!("{name}: RMSE {b:.2}° with its magnetometers, {a:.2}° without");
        }
        assert!(a <= b + 1.5, "{name}: {a:.2}° against {b:.2}°");
    }
}

#[test]
fn sensors_without_magnetometers_are_processed_without_and_info_and_the_export_say_so() {
    let dir = tempfile::tempdir().unwrap();
    let csv_path = dir.path().join("six_axis.csv");
    small_csv(&csv_path, |t| t);
    let session = dir.path().join("s");
    common::output_ok(
        handmocap()
            .arg("import")
            .arg(&csv_path)
            .arg("--out")
            .arg(&session),
    );
    let info = common::output_ok(handmocap().arg("info").arg(&session));
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains(
            "no magnetometer: joint angles from the reference pose and the joint constraints; the hand's heading drifts"
        ),
        "{text}"
    );
    let json = dir.path().join("a.json");
    let done = common::output_ok(
        handmocap()
            .args(["export", "--format", "json", "--out"])
            .arg(&json)
            .arg(&session),
    );
    assert!(String::from_utf8_lossy(&done.stderr).contains("note: no magnetometer"));
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(doc["magnetometer"], "none-recorded");
    // The index finger's MCP lies flat on the flat hand: 0° within a tenth of a degree.
    let mcp = doc["joints"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j["name"] == "index_mcp")
        .unwrap();
    let flexion: Vec<f64> = mcp["flexion_deg"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(serde_json::Value::as_f64)
        .collect();
    assert!(flexion.len() > 250, "{}", flexion.len());
    assert!(flexion.iter().all(|f| f.abs() < 0.1), "{flexion:?}");
}
