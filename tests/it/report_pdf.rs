//! The clinical report writes a PDF whose text an independent parser (pdf-extract) reads back: patient,
//! task, joint names and range-of-motion numbers that match the angle series and the simulator's truth,
//! "not measured" for joints without sensors, the change against an earlier session with a warning for
//! a different patient (in the PDF and on the CLI's stderr), and no file at all for a damaged or absent
//! session.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::path::{Path, PathBuf};
use std::process::Command;

use handmocap_core::anatomy::{Finger, Joint, JointDof, PerJoint};
use handmocap_core::kinematics::KinematicsOptions;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::device::sim::{Realism, ScenarioKind, SimConfig, TruthLog};
use handmocap_session::recording::{Marker, SessionMeta};
use handmocap_session::report::{
    JointRom, ReportOptions, ReportOutcome, generate, range_of_motion,
};

const SECONDS: f64 = 12.0;

/// Records 12 s of a simulated scenario into `dir/name`; returns the session and its truth.
fn record(
    dir: &Path,
    name: &str,
    scenario: ScenarioKind,
    seed: u64,
    strips: &[Finger],
    forearm: bool,
) -> (PathBuf, TruthLog) {
    let session = dir.join(name);
    let config = SimConfig {
        scenario,
        seed,
        forearm,
        record_truth: true,
        // The report's numbers against the commanded motion on the model's own hand; the
        // accuracy on a subject who is not the model: crates/session/tests/it/realism_accuracy.rs.
        realism_level: Realism::Ideal,
        ..SimConfig::default()
    }
    .with_strips(strips);
    let rec = common::record_session(&session, &config, SECONDS);
    (
        session,
        rec.sim.as_ref().unwrap().unit().truth().unwrap().clone(),
    )
}

fn record_all(dir: &Path, name: &str, scenario: ScenarioKind, seed: u64) -> (PathBuf, TruthLog) {
    record(dir, name, scenario, seed, &Finger::ALL, true)
}

fn set_patient(session: &Path, pseudonym: &str, task: &str) {
    let mut meta = SessionMeta::read(session).unwrap();
    meta.patient_pseudonym = Some(pseudonym.to_owned());
    meta.task = Some(task.to_owned());
    meta.write(session).unwrap();
}

fn make_report(session: &Path, compare: Option<&Path>, out: &Path) -> ReportOutcome {
    generate(session, compare, out, &ReportOptions::default()).unwrap()
}

/// `handmocap report SESSION ARGS --out OUT`, asserting that it succeeded.
fn report_cli(session: &Path, args: &[&str], out: &Path) {
    crate::common::output_ok(
        Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .arg("report")
            .arg(session)
            .args(args)
            .arg("--out")
            .arg(out),
    );
}

/// The text of each page, as pdf-extract reads it.
fn pages(pdf: &Path) -> Vec<String> {
    pdf_extract::extract_text_from_mem_by_pages(&std::fs::read(pdf).unwrap()).unwrap()
}

/// Text with every run of whitespace made one space (wrapped lines joined).
fn flat(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The words of the first line that starts with `label` after the first `from` in `text`.
fn row<'a>(text: &'a str, from: &str, label: &str) -> Vec<&'a str> {
    let start = text
        .find(from)
        .unwrap_or_else(|| panic!("no '{from}' in\n{text}"));
    let line = text[start..]
        .lines()
        .map(str::trim)
        .find(|l| {
            l.starts_with(label) && !l[label.len()..].starts_with(|c: char| c.is_alphabetic())
        })
        .unwrap_or_else(|| panic!("no row '{label}' after '{from}' in\n{text}"));
    line[label.len()..].split_whitespace().collect()
}

fn numbers(words: &[&str]) -> Vec<f64> {
    words.iter().filter_map(|w| w.parse::<f64>().ok()).collect()
}

fn label(joint: Joint) -> String {
    let cap = |f: Finger| {
        let n = f.name();
        format!("{}{}", n[..1].to_uppercase(), &n[1..])
    };
    match joint {
        Joint::Wrist => "Wrist".to_owned(),
        Joint::ThumbCmc => "Thumb CMC".to_owned(),
        Joint::ThumbMcp => "Thumb MCP".to_owned(),
        Joint::ThumbIp => "Thumb IP".to_owned(),
        Joint::Mcp(f) => format!("{} MCP", cap(f)),
        Joint::Pip(f) => format!("{} PIP", cap(f)),
        Joint::Dip(f) => format!("{} DIP", cap(f)),
    }
}

/// The session's range of motion as the library computes it from a fresh angle series.
fn library_rom(session: &Path) -> PerJoint<JointRom> {
    let input = handmocap_session::derive::DerivedSession::load(
        session,
        ReprocessMode::Offline,
        100.0,
        &KinematicsOptions::default(),
        &|_| {},
    )
    .unwrap();
    range_of_motion(&input.series)
}

/// max - min of one true angle over the recording, degrees.
fn truth_range(truth: &TruthLog, joint: Joint, dof: JointDof) -> f64 {
    let d = match dof {
        JointDof::Flexion => 0,
        JointDof::Adduction => 1,
        JointDof::Rotation => 2,
    };
    let (lo, hi) = truth
        .rows
        .iter()
        .map(|r| r.joint_angles_rad[joint][d].to_degrees())
        .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    hi - lo
}

#[test]
fn a_fist_report_has_the_patient_the_task_and_rom_numbers_as_real_text() {
    let dir = tempfile::tempdir().unwrap();
    let (session, truth) = record_all(dir.path(), "fist", ScenarioKind::Fist, 1);
    let meta = add_the_patient_the_task_notes_and_markers(&session);
    let out = dir.path().join("out/report.pdf");
    let outcome = make_report(&session, None, &out);
    assert!(outcome.warnings.is_empty(), "{:?}", outcome.warnings);
    let pages = the_pdf_is_paged_text_with_vector_plots(&out, outcome.pages);
    let all = pages.concat();
    the_text_names_the_patient_the_task_and_the_notes(&pages, &all, &meta);
    the_rom_rows_print_the_librarys_numbers(&all, &session, &outcome);
    the_fist_ranges_are_the_simulators(&all, &truth);
}

/// The patient, task, notes and two markers the report must show, written into `session`.
fn add_the_patient_the_task_notes_and_markers(session: &Path) -> SessionMeta {
    let mut meta = SessionMeta::read(session).unwrap();
    meta.patient_pseudonym = Some("PT-4711".to_owned());
    meta.task = Some("fist closing".to_owned());
    meta.notes = "Mild pain at the end of the third fist (VAS 2/10).".to_owned();
    meta.markers = vec![
        Marker {
            t_s: 2.5,
            label: "first fist begins".to_owned(),
            task: None,
        },
        Marker {
            t_s: 6.4,
            label: "patient reports pain".to_owned(),
            task: None,
        },
    ];
    meta.write(session).unwrap();
    meta
}

/// The PDF at `out` has `expected_pages` pages with numbered footers, Helvetica text and no image,
/// and its plots are vector paths with text labels. Returns each page's text.
fn the_pdf_is_paged_text_with_vector_plots(out: &Path, expected_pages: usize) -> Vec<String> {
    let bytes = std::fs::read(out).unwrap();
    assert!(bytes.starts_with(b"%PDF-"));
    // Text in the standard Helvetica font, nothing as an image.
    assert!(bytes.windows(20).any(|w| w == b"/BaseFont /Helvetica"));
    assert!(!bytes.windows(6).any(|w| w == b"/Image"));
    let pages = pages(out);
    let n = pages.len();
    println!("{n} pages, {} bytes", bytes.len());
    assert_eq!(n, expected_pages);
    assert!((3..=5).contains(&n), "{n} pages");
    for (k, p) in pages.iter().enumerate() {
        assert!(
            p.contains(&format!("page {} of {n}", k + 1)),
            "footer of page {}",
            k + 1
        );
    }
    // The plots are vector paths with text labels: thousands of line segments on the plot pages.
    let doc = pdf_extract::Document::load_mem(&bytes).unwrap();
    let page_ids = doc.get_pages();
    let ops = |page: u32, op: &str| {
        let data = doc.get_page_content(page_ids[&page]).unwrap();
        let content = pdf_extract::content::Content::decode(&data).unwrap();
        content
            .operations
            .iter()
            .filter(|o| o.operator == op)
            .count()
    };
    let plot_pages = (3..=n as u32)
        .filter(|&p| pages[p as usize - 1].contains("time (s)"))
        .count();
    let segments: usize = (1..=n as u32).map(|p| ops(p, "l")).sum();
    let labels: usize = (1..=n as u32)
        .filter(|&p| pages[p as usize - 1].contains("time (s)"))
        .map(|p| ops(p, "Tj"))
        .sum();
    println!("{plot_pages} plot pages, {segments} line segments, {labels} text runs on them");
    assert!(plot_pages >= 2);
    // Wrist (2 curves) and five fingers (4 each), 12 s across about 450 pt: at least a point per pt.
    assert!(segments > 22 * 400, "{segments} segments");
    // Titles, legends, tick labels of six plots.
    assert!(labels > 6 * 15, "{labels}");

    pages
}

fn the_text_names_the_patient_the_task_and_the_notes(
    pages: &[String],
    all: &str,
    meta: &SessionMeta,
) {
    let all_flat = flat(all);
    for text in [
        "PT-4711",
        "fist closing",
        "right hand",
        "Mild pain at the end of the third fist (VAS 2/10).",
        "first fist begins",
        "patient reports pain",
        "Attachment check",
        "not performed",
        "17 IMUs: 1000 Hz",
        "Range of motion",
        "Joint angles over time",
    ] {
        assert!(all_flat.contains(text), "'{text}' missing from\n{all}");
    }
    let date = &meta.created_utc[..10];
    assert!(pages[0].contains(date), "date {date}");
}

/// Every joint row holds min, max, range (flexion, then abduction) and coverage, matching the
/// library's numbers to the printed whole degree.
fn the_rom_rows_print_the_librarys_numbers(all: &str, session: &Path, outcome: &ReportOutcome) {
    let rom = library_rom(session);
    assert_eq!(rom, outcome.rom, "the report used the same series");
    for r in rom.values() {
        let label = label(r.joint);
        let v = numbers(&row(all, "Range of motion", &label));
        assert_eq!(v.len(), 7, "{label}: {v:?}");
        let (f, a) = (r.flexion.unwrap(), r.adduction.unwrap());
        let expect = [f.min_deg, f.max_deg, a.min_deg, a.max_deg];
        let got = [v[0], v[1], v[3], v[4]];
        for (e, g) in expect.iter().zip(got) {
            assert!(
                (e - g).abs() <= 0.5 + 1e-9,
                "{label}: printed {g}, computed {e}"
            );
        }
        // Printed ranges are max - min of the printed extremes, within a degree of the exact range.
        assert_eq!(v[2], v[1] - v[0], "{label}");
        assert_eq!(v[5], v[4] - v[3], "{label}");
        assert!((f.range_deg() - v[2]).abs() <= 1.0 + 1e-9, "{label}");
        assert_eq!(v[6], 100.0, "{label}: measured all the time");
    }
}

/// The fist's ranges are the simulator's: MCP closes to 80°, PIP to 95°.
fn the_fist_ranges_are_the_simulators(all: &str, truth: &TruthLog) {
    for (joint, nominal) in [
        (Joint::Mcp(Finger::Index), 80.0),
        (Joint::Pip(Finger::Index), 95.0),
        (Joint::Pip(Finger::Middle), 95.0),
        (Joint::Mcp(Finger::Ring), 80.0),
        (Joint::Dip(Finger::Little), 60.0),
    ] {
        let printed = numbers(&row(all, "Range of motion", &label(joint)))[2];
        let t = truth_range(truth, joint, JointDof::Flexion);
        println!(
            "{}: flexion range printed {printed}°, truth {t:.1}°",
            label(joint)
        );
        assert!((t - nominal).abs() < 1.0, "{}: truth {t}", label(joint));
        assert!(
            (printed - t).abs() <= 4.0,
            "{}: printed {printed}, truth {t}",
            label(joint)
        );
    }
}

#[test]
fn joints_without_sensors_are_listed_as_not_measured_never_zero() {
    let dir = tempfile::tempdir().unwrap();
    let (session, _) = record(
        dir.path(),
        "s",
        ScenarioKind::Fist,
        1,
        &[Finger::Index, Finger::Thumb],
        false,
    );
    set_patient(&session, "PT-0002", "fist");
    let out = dir.path().join("r.pdf");
    let outcome = make_report(&session, None, &out);
    let measured: Vec<Joint> = outcome
        .rom
        .iter()
        .filter(|(_, r)| r.is_measured())
        .map(|(j, _)| j)
        .collect();
    assert_eq!(measured.len(), 6, "thumb and index: {measured:?}");
    let all = pages(&out).concat();
    for joint in [
        Joint::Wrist,
        Joint::Mcp(Finger::Middle),
        Joint::Pip(Finger::Ring),
        Joint::Dip(Finger::Little),
    ] {
        let words = row(&all, "Range of motion", &label(joint));
        assert_eq!(words.join(" "), "not measured", "{}", label(joint));
    }
    for joint in measured {
        let v = numbers(&row(&all, "Range of motion", &label(joint)));
        assert_eq!(v.len(), 7, "{}: {v:?}", label(joint));
        assert!(v[2] > 20.0, "{}: flexion range {}", label(joint), v[2]);
    }
    assert!(
        flat(&all).contains("Not measured (no plot): wrist, middle, ring, little."),
        "{all}"
    );
}

#[test]
fn compare_shows_the_rom_change_of_fist_against_pinch() {
    let dir = tempfile::tempdir().unwrap();
    let (fist, fist_truth) = record_all(dir.path(), "fist", ScenarioKind::Fist, 1);
    let (pinch, pinch_truth) = record_all(dir.path(), "pinch", ScenarioKind::Pinch, 2);
    set_patient(&fist, "PT-0100", "fist");
    set_patient(&pinch, "PT-0100", "pinch");

    let out = dir.path().join("same.pdf");
    let outcome = make_report(&fist, Some(&pinch), &out);
    assert!(outcome.warnings.is_empty(), "{:?}", outcome.warnings);
    let all = pages(&out).concat();
    assert!(!all.contains("WARNING"), "no warning for the same patient");
    assert!(
        flat(&all).contains(
            "Different tasks: 'fist' in this session, 'pinch' in the comparison session."
        )
    );
    for joint in [
        Joint::Pip(Finger::Index),
        Joint::Mcp(Finger::Index),
        Joint::Pip(Finger::Middle),
        Joint::ThumbIp,
    ] {
        let v = numbers(&row(&all, "Change in range of motion", &label(joint)));
        assert_eq!(v.len(), 6, "{}: {v:?}", label(joint));
        let (earlier, this, change) = (v[0], v[1], v[2]);
        assert_eq!(change, this - earlier, "{}", label(joint));
        let t = truth_range(&fist_truth, joint, JointDof::Flexion)
            - truth_range(&pinch_truth, joint, JointDof::Flexion);
        println!(
            "{}: flexion range {earlier}° -> {this}°, change {change:+}°, truth {t:+.1}°",
            label(joint)
        );
        assert!(
            (change - t).abs() <= 4.0,
            "{}: change {change}, truth {t}",
            label(joint)
        );
    }
    // Index PIP: the pinch holds it at 55°, the fist at 95°.
    let v = numbers(&row(&all, "Change in range of motion", "Index PIP"));
    assert!((v[2] - 40.0).abs() <= 4.0, "{v:?}");
}

#[test]
fn a_different_patient_is_warned_about_in_the_pdf_and_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let (this, _) = record(
        dir.path(),
        "this",
        ScenarioKind::Fist,
        1,
        &[Finger::Index],
        false,
    );
    let (other, _) = record(
        dir.path(),
        "other",
        ScenarioKind::Pinch,
        2,
        &[Finger::Index],
        false,
    );
    set_patient(&this, "PT-0100", "fist");
    set_patient(&other, "PT-0999", "pinch");
    let out = dir.path().join("r.pdf");
    let outcome = make_report(&this, Some(&other), &out);
    assert_eq!(outcome.warnings.len(), 1, "{:?}", outcome.warnings);
    let pages = pages(&out);
    let first = flat(&pages[0]);
    assert!(first.contains("WARNING"), "{first}");
    assert!(
        first.contains("Different patients: this session belongs to 'PT-0100', the comparison session to 'PT-0999'."),
        "{first}"
    );
    // The comparison section repeats it beside the numbers.
    let all = flat(&pages.concat());
    let section = &all[all.find("Change in range of motion").unwrap()..];
    assert!(section.contains("Different patients"), "{section}");

    // The command line says it on stderr.
    let run = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .arg("report")
        .arg(&this)
        .arg("--compare")
        .arg(&other)
        .arg("--out")
        .arg(dir.path().join("cli.pdf"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning: Different patients: this session belongs to 'PT-0100', the comparison session to 'PT-0999'"),
        "{stderr}"
    );
    assert!(dir.path().join("cli.pdf").exists());
}

#[test]
fn a_damaged_or_absent_session_is_refused_and_no_file_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let (good, _) = index_at_rest(dir.path(), "good");
    let out = dir.path().join("r.pdf");
    let refused = |session: &Path, compare: Option<&Path>, expect: &[&str]| {
        let e = generate(session, compare, &out, &ReportOptions::default())
            .unwrap_err()
            .to_string();
        for x in expect {
            assert!(e.contains(x), "'{x}' not in: {e}");
        }
        assert!(
            !out.exists(),
            "a report was written for {}",
            session.display()
        );
        let stray: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains("r.pdf"))
            .collect();
        assert!(stray.is_empty(), "{stray:?}");
        println!("refused: {e}");
    };
    let absent = dir.path().join("nowhere");
    refused(&absent, None, &["nowhere", "no session folder"]);
    refused(&good, Some(&absent), &["nowhere", "no session folder"]);

    let (broken_json, _) = index_at_rest(dir.path(), "json");
    std::fs::write(broken_json.join("session.json"), "{ \"format\": ").unwrap();
    refused(
        &broken_json,
        None,
        &["json/session.json", "not valid session JSON"],
    );

    let (broken_log, _) = index_at_rest(dir.path(), "log");
    std::fs::write(broken_log.join("raw.hmlog"), b"not a log at all").unwrap();
    refused(
        &broken_log,
        None,
        &["log/raw.hmlog", "not a handmocap raw log"],
    );

    let (no_log, _) = index_at_rest(dir.path(), "nolog");
    std::fs::remove_file(no_log.join("raw.hmlog")).unwrap();
    refused(&no_log, None, &["nolog/raw.hmlog", "cannot be read"]);

    // A raw log with its header but no data: nothing was measured.
    let (empty, _) = index_at_rest(dir.path(), "empty");
    let bytes = std::fs::read(empty.join("raw.hmlog")).unwrap();
    std::fs::write(empty.join("raw.hmlog"), &bytes[..12]).unwrap();
    refused(&empty, None, &["empty", "no joint was measured"]);

    nothing_overwrites_an_earlier_report_nor_the_command_line_writes(&absent, &out);
}

/// A second of rest with the index strip only, as `name` in `dir`.
fn index_at_rest(dir: &Path, name: &str) -> (PathBuf, TruthLog) {
    record(dir, name, ScenarioKind::Rest, 1, &[Finger::Index], false)
}

/// An earlier report at the output path is left as it was when `absent` is refused, and the
/// command line fails with the message and writes nothing either.
fn nothing_overwrites_an_earlier_report_nor_the_command_line_writes(absent: &Path, out: &Path) {
    std::fs::write(out, b"previous report").unwrap();
    assert!(generate(absent, None, out, &ReportOptions::default()).is_err());
    assert_eq!(std::fs::read(out).unwrap(), b"previous report");
    std::fs::remove_file(out).unwrap();

    // The command line fails with the message and writes nothing either.
    let run = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .arg("report")
        .arg(absent)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains("nowhere") && stderr.contains("no session folder"),
        "{stderr}"
    );
    assert!(!out.exists());
}

#[test]
fn a_raw_log_cut_short_still_reports_what_was_recorded_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let (session, _) = record(
        dir.path(),
        "cut",
        ScenarioKind::Fist,
        1,
        &[Finger::Index],
        false,
    );
    set_patient(&session, "PT-0003", "fist");
    let log = session.join("raw.hmlog");
    let bytes = std::fs::read(&log).unwrap();
    // Cut in the middle of a record: the second half of the session and the end record are lost.
    std::fs::write(&log, &bytes[..bytes.len() / 2 + 7]).unwrap();
    let out = dir.path().join("r.pdf");
    let outcome = make_report(&session, None, &out);
    assert_eq!(outcome.warnings.len(), 1, "{:?}", outcome.warnings);
    assert!(
        outcome.warnings[0].starts_with("The raw data of this session is damaged (")
            && outcome.warnings[0].contains("unreadable at byte")
            && outcome.warnings[0].contains("(truncated at byte"),
        "{:?}",
        outcome.warnings
    );
    let pages = pages(&out);
    let first = flat(&pages[0]);
    assert!(
        first.contains("WARNING")
            && first.contains("the report covers everything intact around the damage"),
        "{first}"
    );
    // About 6 s remain: the fist closed at least once, so the index ranges are there.
    let v = numbers(&row(&pages.concat(), "Range of motion", "Index PIP"));
    assert!(v.len() == 7 && v[2] > 60.0, "{v:?}");
}

#[test]
fn the_report_starts_with_a_clinical_summary_and_the_change_since_the_previous_session() {
    if crate::common::skip_slow(
        "the_report_starts_with_a_clinical_summary_and_the_change_since_the_previous_session",
    ) {
        return;
    }
    let store = tempfile::tempdir().unwrap();
    crate::assessment_cli::improving_patient(store.path(), "P31");
    let dirs = crate::common::sessions_in(store.path());
    let out = store.path().join("report.pdf");
    report_cli(&dirs[1], &[], &out);
    let report_pages: Vec<String> = pages(&out).iter().map(|p| flat(p)).collect();
    let first = report_pages[0].clone();
    assert!(first.contains("Clinical summary"), "{first}");
    assert!(first.contains("Active range of motion"), "{first}");
    assert!(
        first.contains("previous session with this protocol"),
        "{first}"
    );
    // The numbers are the ones `metrics` computes, as real text; the change is against the first
    // session (the previous one of the same patient and protocol).
    let metrics = crate::common::metrics_json;
    let (now, before) = (metrics(&dirs[1]), metrics(&dirs[0]));
    let tam = now["fingers"]["index"]["tam_deg"].as_f64().unwrap();
    let change = tam - before["fingers"]["index"]["tam_deg"].as_f64().unwrap();
    for text in [
        format!("{tam:.0}"),
        format!("{change:+.0}°"),
        now["fingers"]["index"]["grade"]
            .as_str()
            .unwrap()
            .to_owned(),
        "lacks 10° of extension".to_owned(),
    ] {
        assert!(
            first.contains(&text),
            "'{text}' not on the first page: {first}"
        );
    }
    let all = report_pages.join(" ");
    assert!(all.contains("Flexion against normal") && all.contains("Movement quality per task"));
    assert!(all.contains("AAOS"));
    // Clinical words only: no developer paths, no file names of joints, no "-0".
    for code in ["docs/", "index_pip", "thumb_mcp", "-0°", "-0 "] {
        assert!(!all.contains(code), "'{code}' in the report: {all}");
    }

    // With --progress, a last page lists all three sessions in order with their TAM, as real text.
    report_cli(&dirs[2], &["--progress"], &out);
    let with_progress: Vec<String> = pages(&out).iter().map(|p| flat(p)).collect();
    let last = with_progress.last().unwrap();
    assert!(
        last.contains("Progress over the patient's sessions"),
        "{last}"
    );
    let tams: Vec<String> = dirs
        .iter()
        .map(|d| {
            format!(
                "{:.0}",
                metrics(d)["fingers"]["index"]["tam_deg"].as_f64().unwrap()
            )
        })
        .collect();
    let mut at = 0;
    for t in &tams {
        let found = last[at..]
            .find(t.as_str())
            .unwrap_or_else(|| panic!("{t} after {at}: {last}"));
        at += found + t.len();
    }
    assert!(last.contains("TAM per finger") && last.contains("since session 1"));
}

#[test]
fn the_report_shows_the_hand_at_its_largest_flexion_and_extension() {
    let dir = tempfile::tempdir().unwrap();
    let (session, _) = record_all(dir.path(), "fist", ScenarioKind::Fist, 3);
    let out = dir.path().join("report.pdf");
    report_cli(&session, &[], &out);
    let bytes = std::fs::read(&out).unwrap();
    let images = bytes.windows(13).filter(|w| w == b"/Subtype /Ima").count();
    if images == 0 && std::env::var("HANDMOCAP_REQUIRE_RENDER").map_or(true, |v| v != "1") {
        eprintln!("SKIPPED: no wgpu adapter for the report's pictures of the hand");
        return;
    }
    assert_eq!(images, 2, "two pictures of the hand");
    let text = flat(&pages(&out).join("\n"));
    assert!(text.contains("The hand"), "{text}");
    let mean_after = |label: &str| -> f64 {
        let at = text
            .find(label)
            .unwrap_or_else(|| panic!("no '{label}' in {text}"));
        let rest = &text[at..];
        let deg = rest.find("°").unwrap();
        let words: Vec<&str> = rest[..deg].split_whitespace().collect();
        words.last().unwrap().parse().unwrap()
    };
    // The simulator's fist flexes MCP 80°, PIP 95° and DIP 60°: 78° on average; flat is 0°.
    let most = mean_after("Largest flexion, at");
    let least = mean_after("Largest extension, at");
    assert!(most > 70.0 && most < 85.0, "largest flexion {most}°");
    assert!(least.abs() < 5.0, "largest extension {least}°");
}

#[test]
fn without_magnetometers_the_report_and_the_json_export_say_so() {
    let dir = tempfile::tempdir().unwrap();
    let (session, _) = record_all(dir.path(), "s", ScenarioKind::Fist, 4);
    let out = dir.path().join("free.pdf");
    report_cli(&session, &["--no-magnetometer"], &out);
    let first = flat(&pages(&out)[0]);
    assert!(
        first.contains("Magnetometers switched off: joint angles from the reference pose and the joint constraints; the hand's heading drifts."),
        "{first}"
    );
    // What it means for accuracy, and what it needs: the flat hand at the start.
    assert!(first.contains("the thumb's included"), "{first}");
    assert!(
        first.contains("begins with the hand flat on the table"),
        "{first}"
    );
    assert!(!first.contains("docs/"), "clinical words only: {first}");
    // The default report has no such warning.
    let with = dir.path().join("with.pdf");
    report_cli(&session, &[], &with);
    assert!(!flat(&pages(&with)[0]).contains("switched off"));
    // The JSON export names it; the command says it.
    let json = dir.path().join("free.json");
    let done = crate::common::output_ok(
        std::process::Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(["export", "--format", "json", "--no-magnetometer", "--out"])
            .arg(&json)
            .arg(&session),
    );
    assert!(String::from_utf8_lossy(&done.stderr).contains("note: magnetometers switched off"));
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(doc["magnetometer"], "switched-off");
}
