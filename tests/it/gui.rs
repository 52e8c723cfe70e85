//! The app under egui_kittest with the wgpu renderer (Mesa lavapipe in CI): snapshot tests of every
//! screen in a known state (PNG files in `screenshots/`, shown in the README; `UPDATE_SNAPSHOTS=1`
//! rewrites them), and interaction tests by label against the real device thread and simulator.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions};
use handmocap::ui::{AppOptions, HandmocapApp, MAGNETISED_INDEX_STRIP_UT, Screen, SimProblem};
use handmocap_core::anatomy::{Finger, Segment, StripPosition};
use handmocap_protocol::{ImuId, UnitSlot};
use handmocap_session::acquisition::{
    CHECK_NOT_PASSED, Connection, LiveMounting, LiveSkips, Source, replay_offline,
    replay_offline_calibrating_magnetometers,
};
use handmocap_session::device::sim::{Pacing, ScenarioKind, SimClock, SimConfig};
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::session::AttachmentCheckResult;

const SIZE: egui::Vec2 = egui::vec2(1280.0, 800.0);

/// Whether a wgpu adapter exists (Mesa's lavapipe in CI). Without one the test says so and skips.
fn gpu() -> bool {
    let instance = egui_wgpu::wgpu::Instance::new(
        egui_wgpu::wgpu::InstanceDescriptor::new_without_display_handle_from_env(),
    );
    let found = !pollster::block_on(instance.enumerate_adapters(egui_wgpu::wgpu::Backends::all()))
        .is_empty();
    if !found {
        let required = std::env::var("HANDMOCAP_REQUIRE_RENDER").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "HANDMOCAP_REQUIRE_RENDER=1 but there is no wgpu adapter"
        );
        eprintln!("SKIP: no wgpu adapter (install mesa-vulkan-drivers for lavapipe)");
    }
    found
}

fn harness(options: AppOptions) -> Harness<'static, HandmocapApp> {
    Harness::builder()
        .with_size(SIZE)
        .wgpu()
        .build_eframe(move |cc| HandmocapApp::new(cc, options))
}

fn options(root: &Path, connect: Option<Source>) -> AppOptions {
    AppOptions {
        connect,
        sessions_root: root.to_owned(),
        persist: false,
        remote: None,
        calibration_store: Some(root.join("calibration")),
        sim_pacing: Pacing::RealTime,
        sim_truth: false,
        sim_seed: None,
        sim_realism: None,
    }
}

/// Pixels of a screenshot that may differ from the committed one. lavapipe compiles its rasteriser for
/// the host CPU (LLVM), so the same scene can cover a few different edge pixels of the 3D hand on
/// another machine (measured: 9 pixels above 0.0, 2 above the 0.6 colour threshold, all on the hand's
/// silhouette, between two Xeon hosts). A moved widget, a changed label or another pose changes
/// hundreds.
const EDGE_PIXELS: usize = 24;

fn snapshot(h: &mut Harness<'_, HandmocapApp>, name: &str) {
    h.snapshot_options(
        name,
        &SnapshotOptions::new()
            .output_path("screenshots")
            .max_failed_pixels(EDGE_PIXELS),
    );
}

/// Steps the UI in real time until `ok` holds.
fn step_until(
    h: &mut Harness<'_, HandmocapApp>,
    what: &str,
    timeout_s: u64,
    ok: impl Fn(&HandmocapApp) -> bool,
) {
    step_with(h, what, timeout_s, ok, || {});
}

/// Runs `before_step`, steps the UI and waits a little, until `ok` holds.
fn step_with(
    h: &mut Harness<'_, HandmocapApp>,
    what: &str,
    timeout_s: u64,
    ok: impl Fn(&HandmocapApp) -> bool,
    before_step: impl Fn(),
) {
    let deadline = Instant::now() + Duration::from_secs(timeout_s);
    while !ok(h.state()) {
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}: {:?}",
            h.state().status()
        );
        before_step();
        h.step();
        std::thread::sleep(Duration::from_millis(15));
    }
    h.step();
}

/// An app on the live device thread, once it streams.
fn streaming(root: &Path, connect: Option<Source>) -> Harness<'static, HandmocapApp> {
    let mut h = harness(options(root, connect));
    step_until(&mut h, "streaming", 20, |a| {
        a.status().connection == Connection::Streaming
    });
    h
}

/// Pixels of the plots' marker grey (RGB 120, 120, 130, within 4) in the rendered window.
fn marker_grey_pixels(h: &mut Harness<'_, HandmocapApp>) -> usize {
    let img = h.render().expect("kittest renders");
    img.pixels()
        .filter(|p| {
            let [r, g, b, _] = p.0;
            r.abs_diff(120) <= 4 && g.abs_diff(120) <= 4 && b.abs_diff(130) <= 4
        })
        .count()
}

/// The app streaming from the simulator making fists, sessions into `root`.
fn streaming_fists(root: &Path) -> Harness<'static, HandmocapApp> {
    streaming(
        root,
        Some(Source::Sim(SimConfig {
            scenario: ScenarioKind::Fist,
            ..SimConfig::default()
        })),
    )
}

/// An app showing `seconds` of the simulator's live output, replayed offline: a repeatable state.
fn fixed(config: &SimConfig, seconds: f64, screen: Screen) -> Harness<'static, HandmocapApp> {
    let root = tempfile::tempdir().unwrap().keep();
    let mut h = harness(options(&root, None));
    h.state_mut().settings.screen = screen;
    let (status, frames) = replay_offline(config, config.strip_fingers, seconds).unwrap();
    h.state_mut().show_fixed(status, frames);
    h.run_steps(3);
    h
}

#[test]
fn snapshot_connect_setup_and_live_screens() {
    if !gpu() {
        return;
    }
    let config = SimConfig::default();
    let mut h = fixed(&config, 12.0, Screen::Connect);
    h.get_by_label("Restart simulator");
    snapshot(&mut h, "connect");
    h.state_mut().settings.screen = Screen::Setup;
    h.run_steps(3);
    h.get_by_label("Apply to device");
    snapshot(&mut h, "setup");
    h.state_mut().settings.screen = Screen::Live;
    h.run_steps(3);
    h.get_by_label("Start recording");
    assert!(
        h.state().history().len() > 1000,
        "{}",
        h.state().history().len()
    );
    snapshot(&mut h, "live");
}

#[test]
fn snapshot_attachment_check_flags_the_rotated_sensor() {
    if !gpu() {
        return;
    }
    let index_mid = ImuId::strip(1, StripPosition::Middle).unwrap();
    let config = SimConfig {
        scenario: ScenarioKind::AttachmentCheck,
        rotated_sensors: vec![(index_mid, 40.0)],
        ..SimConfig::default()
    };
    let root = tempfile::tempdir().unwrap().keep();
    let mut h = harness(options(&root, None));
    h.state_mut().settings.screen = Screen::Check;
    h.run_steps(2);
    h.get_by_label("Start check").click();
    h.run_steps(2);
    let (mut status, frames) = replay_offline(&config, config.strip_fingers, 16.0).unwrap();
    // What the device thread answers to a failed check.
    status.mounting = LiveMounting::NotCalibrated(CHECK_NOT_PASSED.into());
    h.state_mut().show_fixed(status, frames);
    h.run_steps(3);
    let result = h
        .state()
        .check_result()
        .cloned()
        .expect("the check finished");
    assert!(!result.passed, "{result:?}");
    let seg = Segment::Digit(Finger::Index, StripPosition::Middle).name();
    let flagged: Vec<_> = result.findings.iter().filter(|f| !f.ok).collect();
    assert!(
        flagged
            .iter()
            .any(|f| f.segment == seg && f.message.contains("turned")),
        "{flagged:#?}"
    );
    assert_eq!(
        flagged.len(),
        1,
        "only the rotated sensor is blamed: {flagged:#?}"
    );
    assert!(
        h.query_by_label_contains("index finger middle sensor is turned")
            .is_some()
    );
    snapshot(&mut h, "check");
}

#[test]
fn snapshot_review_of_the_example_session_and_its_export_buttons() {
    if !gpu() {
        return;
    }
    // A copy of the example session, in a store named `sessions` like the repository's.
    let tmp = tempfile::tempdir().unwrap();
    let sessions = tmp.path().join("sessions");
    let session = sessions.join("example-pinch");
    std::fs::create_dir_all(&session).unwrap();
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/example-pinch");
    for f in std::fs::read_dir(&example).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, session.join(f.file_name().unwrap())).unwrap();
        }
    }
    let mut h = harness(options(&sessions, None));
    h.state_mut().show_fixed(Default::default(), Vec::new());
    h.state_mut().settings.screen = Screen::Review;
    h.state_mut().review_open(session.clone());
    step_until(&mut h, "the example session to load", 60, |a| {
        a.review_loaded().is_some()
    });
    let (_, n) = h.state().review_loaded().unwrap();
    assert!(n > 600, "{n} instants");
    h.state_mut().review_seek(3.0);
    h.run_steps(3);
    snapshot(&mut h, "review");
    // The export and report buttons write real files into the session's exports/.
    h.get_by_label("Export CSV").click();
    h.run_steps(2);
    h.get_by_label("Report (PDF)").click();
    let csv = session.join("exports/angles.csv");
    let pdf = session.join("exports/report.pdf");
    step_until(&mut h, "the CSV and the PDF", 60, |_| {
        csv.exists() && pdf.exists()
    });
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.lines().count() > 600, "{} lines", text.lines().count());
    assert!(text.lines().next().unwrap().contains("index_pip"));
    assert!(std::fs::read(&pdf).unwrap().starts_with(b"%PDF-"));
    step_until(&mut h, "the message", 10, |a| {
        a.review_message()
            .is_some_and(|m| m.starts_with("written: "))
    });
}

#[test]
fn starts_on_the_simulator_and_strips_can_be_reassigned() {
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    // No source given and no USB unit here: the app connects to the simulator by itself.
    let mut h = streaming(root.path(), None);
    assert_eq!(
        h.query_all_by_label("Streaming").count(),
        2,
        "status bar and Connect screen"
    );
    assert!(h.state().status().device.contains("simulated"));
    h.get_by_label("2 Setup").click();
    h.run_steps(2);
    // Port 1 carries the thumb strip; put it on the index finger instead.
    h.get_by_label("Finger on port 1").click();
    h.run_steps(2);
    h.get_by_label("index finger").click();
    h.run_steps(2);
    assert!(
        h.query_by_label_contains("2 strips are assigned to the index finger")
            .is_some()
    );
    h.get_by_label("Apply to device").click();
    step_until(&mut h, "the new assignment", 10, |a| {
        a.status().setup.strip_fingers[0] == Some(Finger::Index)
            && matches!(a.status().applied, Some(Ok(_)))
    });
    assert!(h.query_by_label_contains("Configuration applied").is_some());
    // The device streams again with the new setup.
    step_until(&mut h, "frames after apply", 10, |a| a.history().len() > 50);
}

#[test]
fn a_recording_started_and_stopped_by_label_is_on_disk_with_its_marker() {
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let mut h = streaming_fists(root.path());
    h.get_by_label("3 Live & record").click();
    h.run_steps(2);
    h.state_mut().settings.task = "fist test".into();
    let start_at = h.get_by_label("Start recording").rect();
    h.get_by_label("Start recording").click();
    step_until(&mut h, "1.5 s recorded", 10, |a| {
        a.status()
            .recording
            .as_ref()
            .is_some_and(|r| r.elapsed_s > 1.5)
    });
    // The session being recorded is in Review's list already: its start refreshed the list.
    step_until(&mut h, "the new session listed", 10, |a| {
        a.review_listed().len() == 1
    });
    let grey_before = marker_grey_pixels(&mut h);
    h.get_by_label("Marker name").focus();
    h.run_steps(1);
    h.get_by_label("Marker name").type_text("grasp cup");
    h.run_steps(1);
    h.get_by_label("Add marker").click();
    step_until(&mut h, "the marker", 10, |a| {
        a.status()
            .recording
            .as_ref()
            .is_some_and(|r| r.markers == 1 && r.elapsed_s > 2.5)
    });
    h.run_steps(1);
    assert!(
        h.query_by_label_contains(", 1 marker").is_some()
            && h.query_by_label_contains("1 markers").is_none(),
        "the recording's line counts one marker as '1 marker'"
    );
    // The marker is drawn on the plots: a dashed line and its name, in the markers' grey.
    let grey_after = marker_grey_pixels(&mut h);
    assert!(
        grey_after > grey_before + 40,
        "marker grey pixels {grey_before} before, {grey_after} after the marker"
    );
    // Nothing typed: the marker is numbered.
    h.get_by_label("Add marker").click();
    step_until(&mut h, "the second marker", 10, |a| {
        a.status()
            .recording
            .as_ref()
            .is_some_and(|r| r.markers == 2)
    });
    // Stop is where Start was: a second click at the same place stops the recording.
    let stop_at = h.get_by_label("Stop recording").rect();
    assert!(
        (stop_at.center() - start_at.center()).length() < 1.0,
        "Start at {start_at:?}, Stop at {stop_at:?}"
    );
    h.get_by_label("Stop recording").click();
    step_until(&mut h, "saved", 10, |a| a.status().saved.is_some());
    let dir = h.state().status().saved.clone().unwrap().unwrap();
    assert!(dir.starts_with(root.path()), "{}", dir.display());
    let meta = SessionMeta::read(&dir).unwrap();
    assert!(meta.closed_cleanly);
    assert_eq!(meta.task.as_deref(), Some("fist test"));
    let labels: Vec<&str> = meta.markers.iter().map(|m| m.label.as_str()).collect();
    assert_eq!(labels, ["grasp cup", "marker 2"]);
    assert!(meta.markers[0].t_s > 1.5, "{:?}", meta.markers);
    // The Review screen lists it, without Refresh.
    h.get_by_label("6 Review").click();
    h.run_steps(2);
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();
    step_until(&mut h, "the session in the list", 10, |_| true);
    for _ in 0..50 {
        if h.query_by_label_contains(&name).is_some() {
            break;
        }
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        h.query_by_label_contains(&name).is_some(),
        "{name} not listed"
    );
    // A session that appears in the store from elsewhere is listed within the 2 s check.
    let copied = root.path().join("copied-session");
    std::fs::create_dir(&copied).unwrap();
    std::fs::copy(dir.join("session.json"), copied.join("session.json")).unwrap();
    step_until(&mut h, "the copied session listed", 10, |a| {
        a.review_listed().contains(&copied)
    });
}

/// Restarts the simulator on the check scenario with `problem`, runs the guided check on it and
/// returns the verdict.
fn live_check(h: &mut Harness<'_, HandmocapApp>, problem: SimProblem) -> AttachmentCheckResult {
    h.state_mut().settings.scenario = ScenarioKind::AttachmentCheck;
    h.state_mut().settings.sim_problem = problem;
    h.get_by_label("1 Connect").click();
    h.run_steps(2);
    h.get_by_label("Restart simulator").click();
    h.run_steps(2);
    h.get_by_label("4 Attachment check").click();
    h.run_steps(2);
    h.get_by_label("Start check").click();
    step_until(h, "the check's verdict", 45, |a| a.check_result().is_some());
    h.state().check_result().cloned().unwrap()
}

#[test]
fn the_attachment_check_on_the_live_simulator_flags_a_rotated_sensor() {
    if crate::common::skip_slow("the_attachment_check_on_the_live_simulator_flags_a_rotated_sensor")
    {
        return;
    }
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let mut h = streaming(root.path(), None);
    let r = live_check(&mut h, SimProblem::RotatedSensor);
    assert!(!r.passed, "{r:?}");
    let seg = Segment::Digit(Finger::Index, StripPosition::Middle).name();
    let found = r
        .findings
        .iter()
        .find(|f| f.segment == seg && !f.ok && f.message.contains("turned"));
    assert!(found.is_some(), "{r:#?}");
    println!(
        "the check on the live simulator: {}",
        found.map_or("", |f| &f.message)
    );
    assert!(h.query_by_label_contains("need attention").is_some());
    // A failed check leaves the live angles on the nominal layout, and says why.
    step_until(&mut h, "the live mounting note", 5, |a| {
        matches!(a.status().mounting, LiveMounting::NotCalibrated(_))
    });
    assert!(h.query_by_label_contains("did not pass").is_some());
}

#[test]
fn a_passed_check_on_the_live_simulator_calibrates_the_live_angles() {
    if crate::common::skip_slow("a_passed_check_on_the_live_simulator_calibrates_the_live_angles") {
        return;
    }
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let mut h = streaming(root.path(), None);
    h.get_by_label("3 Live & record").click();
    h.run_steps(2);
    assert!(h.query_by_label_contains("Nominal strip layout").is_some());
    let r = live_check(&mut h, SimProblem::None);
    assert!(r.passed, "{r:#?}");
    step_until(&mut h, "the live calibration", 5, |a| {
        matches!(a.status().mounting, LiveMounting::FromCheck { .. })
    });
    let LiveMounting::FromCheck {
        flat_s,
        largest_correction_deg,
        ..
    } = h.state().status().mounting.clone()
    else {
        unreachable!()
    };
    // The simulator's flat hand is its first 6 s; the check waits for the filters to settle first.
    assert!(
        flat_s[0] >= 0.0 && flat_s[1] <= 6.5 && flat_s[1] - flat_s[0] >= 1.0,
        "{flat_s:?}"
    );
    assert!(
        (0.5..15.0).contains(&largest_correction_deg),
        "{largest_correction_deg}"
    );
    assert!(
        h.query_by_label_contains("calibrated by the attachment check")
            .is_some()
    );
    // Back on the Live screen the clinician can return to the nominal layout.
    h.get_by_label("3 Live & record").click();
    h.run_steps(2);
    h.get_by_label("Use nominal layout").click();
    step_until(&mut h, "the nominal layout", 5, |a| {
        a.status().mounting == LiveMounting::Nominal
    });
}

#[test]
fn the_attachment_check_notices_strips_on_the_wrong_fingers() {
    if !gpu() {
        return;
    }
    // The thumb's strip (port 1) is on the index finger and the index strip on the thumb, while the
    // setup says port 1 = thumb, port 2 = index.
    let mut config = SimConfig {
        scenario: ScenarioKind::AttachmentCheck,
        ..SimConfig::default()
    };
    config.strip_fingers[0] = Some(Finger::Index);
    config.strip_fingers[1] = Some(Finger::Thumb);
    let root = tempfile::tempdir().unwrap().keep();
    let mut h = harness(options(&root, None));
    h.state_mut().settings.screen = Screen::Check;
    h.state_mut().start_check();
    let (status, frames) = replay_offline(&config, Finger::ALL.map(Some), 16.0).unwrap();
    h.state_mut().show_fixed(status, frames);
    h.run_steps(3);
    let r = h
        .state()
        .check_result()
        .cloned()
        .expect("the check finished");
    let flagged: Vec<_> = r.findings.iter().filter(|f| !f.ok).collect();
    assert!(!r.passed);
    let wrong_finger = |seg: Segment| {
        flagged
            .iter()
            .any(|f| f.segment == seg.name() && f.message.contains("right finger"))
    };
    assert!(
        wrong_finger(Segment::Digit(Finger::Thumb, StripPosition::Proximal))
            && wrong_finger(Segment::Digit(Finger::Index, StripPosition::Proximal)),
        "{flagged:#?}"
    );
    assert_eq!(
        flagged.len(),
        2,
        "only the two swapped strips: {flagged:#?}"
    );
}

#[test]
fn the_live_screen_says_when_the_live_view_skipped_ahead_and_that_the_recording_is_complete() {
    if !gpu() {
        return;
    }
    let config = SimConfig::default();
    let (mut status, frames) = replay_offline(&config, config.strip_fingers, 2.0).unwrap();
    let mut h = fixed(&config, 2.0, Screen::Live);
    assert!(
        h.query_by_label_contains("live view fell behind").is_none(),
        "nothing skipped, nothing said"
    );
    // What the device thread reports after processing fell 5 s behind and skipped 3.3 s.
    status.live_skips = LiveSkips {
        times: 1,
        samples: 55_320,
        stream_s: 3.26,
    };
    h.state_mut().show_fixed(status, frames);
    h.run_steps(2);
    assert!(
        h.query_by_label_contains(
            "The live view fell behind and skipped 3.3 s of data (1 time) to stay current. \
             Recordings keep every sample."
        )
        .is_some()
    );
}

#[test]
fn remote_control_starts_the_attachment_check_on_the_check_screen() {
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let mut o = options(root.path(), Some(Source::Sim(SimConfig::default())));
    o.remote = Some("127.0.0.1:0".into());
    let mut h = harness(o);
    step_until(&mut h, "streaming", 20, |a| {
        a.status().connection == Connection::Streaming
    });
    let Ok(Some((addr, _))) = h.state().remote_state() else {
        panic!("not listening: {:?}", h.state().remote_state());
    };
    assert!(addr.ip().is_loopback());
    let client = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    client
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let m = rosc::OscPacket::Message(rosc::OscMessage {
        addr: "/handmocap/check/start".into(),
        args: vec![],
    });
    client
        .send_to(&rosc::encoder::encode(&m).unwrap(), addr)
        .unwrap();
    let mut buf = [0u8; 2048];
    let n = client.recv(&mut buf).unwrap();
    let rosc::OscPacket::Message(reply) = rosc::decoder::decode_udp(&buf[..n]).unwrap().1 else {
        panic!("not a message");
    };
    assert_eq!(
        reply.args[1],
        rosc::OscType::String("ok".into()),
        "{reply:?}"
    );
    step_until(&mut h, "the check running", 10, |a| {
        a.check_running() && a.settings.screen == Screen::Check
    });
    assert!(h.query_by_label_contains("Step 1 of 2").is_some());
    // The Live screen says where remote control listens.
    h.get_by_label("3 Live & record").click();
    h.run_steps(2);
    assert!(
        h.query_by_label_contains(&format!("Listening on udp://{addr}"))
            .is_some()
    );
}

/// From the session open in Review, "All sessions of PSEUDONYM" to the Patient screen, until its
/// sessions are scored; their progress.
fn review_to_patient(
    h: &mut Harness<'_, HandmocapApp>,
    pseudonym: &str,
    timeout_s: u64,
) -> handmocap_session::assessment::PatientProgress {
    let link = format!("All sessions of {pseudonym}");
    for _ in 0..6000 {
        if h.query_by_label_contains(&link).is_some() {
            break;
        }
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    h.get_by_label(&link).click();
    h.run_steps(2);
    assert_eq!(h.state().settings.screen, Screen::Patient);
    step_until(h, "the sessions scored", timeout_s, |a| !a.patient_busy());
    h.run_steps(3);
    h.state()
        .patient_progress()
        .unwrap()
        .as_ref()
        .unwrap()
        .clone()
}

#[test]
fn snapshot_the_patient_screen_with_three_improving_sessions() {
    if crate::common::skip_slow("snapshot_the_patient_screen_with_three_improving_sessions") {
        return;
    }
    if !gpu() {
        return;
    }
    let store = tempfile::tempdir().unwrap();
    crate::assessment_cli::improving_patient(store.path(), "P21");
    // Fixed dates two weeks apart, so the picture does not change with the day it is made.
    let mut dirs: Vec<std::path::PathBuf> = std::fs::read_dir(store.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    dirs.sort();
    for (k, d) in dirs.iter().enumerate() {
        let mut m = SessionMeta::read(d).unwrap();
        m.created_utc = format!("2026-11-{:02}T10:00:00Z", 2 + 14 * k);
        m.write(d).unwrap();
    }
    let mut h = harness(options(store.path(), None));
    let config = SimConfig::default();
    let (status, frames) = replay_offline(&config, config.strip_fingers, 1.0).unwrap();
    h.state_mut().show_fixed(status, frames);
    // Review opens a session of the patient and links to the Patient screen.
    h.state_mut().review_open(dirs[0].clone());
    h.state_mut().settings.screen = Screen::Review;
    step_until(&mut h, "the session in Review", 60, |_| true);
    let p = review_to_patient(&mut h, "P21", 120);
    assert_eq!(p.sessions.len(), 3);
    let index: Vec<f64> = p
        .sessions
        .iter()
        .map(|s| s.tam_deg["index"].unwrap())
        .collect();
    assert!(index[0] < index[1] && index[1] < index[2], "{index:?}");
    assert!(
        h.query_by_label_contains("Change since the first")
            .is_some()
    );
    assert!(
        h.query_all_by_label_contains(&format!("{:+.0}°", index[2] - index[0]))
            .next()
            .is_some()
    );
    snapshot(&mut h, "patient");
}

#[test]
fn snapshot_the_assessment_screen_at_the_fist_task() {
    if !gpu() {
        return;
    }
    let config = SimConfig {
        scenario: ScenarioKind::Fist,
        ..SimConfig::default()
    };
    let mut h = fixed(&config, 12.0, Screen::Assessment);
    assert!(
        h.query_by_label_contains("composite fist and full extension")
            .is_some()
    );
    // The status is frozen: the recording is made to run by hand. The run shows its first task;
    // Next (once the task has run 1.5 s) the fist.
    h.get_by_label("Start assessment").click();
    h.run_steps(2);
    let recording_at = |elapsed_s: f64| {
        let (mut status, frames) = replay_offline(&config, config.strip_fingers, 12.0).unwrap();
        status.recording = Some(handmocap_session::acquisition::RecordingStatus {
            dir: std::env::temp_dir(),
            started_stream_s: 0.0,
            elapsed_s,
            bytes: 0,
            markers: 0,
            notes: Vec::new(),
            error: None,
        });
        (status, frames)
    };
    let (status, frames) = recording_at(0.0);
    h.state_mut().show_fixed(status, frames);
    h.run_steps(2);
    assert!(h.query_by_label_contains("Hand flat").is_some());
    let (status, _) = recording_at(2.0);
    h.state_mut().show_fixed(status, []);
    h.run_steps(2);
    h.get_by_label("Next").click();
    h.run_steps(2);
    // Starting cleared the plots' history (a recording restarts stream time): the same replayed
    // frames again, as the live stream would bring them.
    let (status, frames) = recording_at(12.0);
    h.state_mut().show_fixed(status, frames);
    h.run_steps(3);
    assert!(h.query_by_label_contains("Make a full fist").is_some());
    assert!(h.query_by_label_contains("Repetitions:").is_some());
    snapshot(&mut h, "assessment");
}

#[test]
fn on_a_restless_simulator_movement_the_check_says_why_it_waits_and_offers_the_check_movement() {
    if crate::common::skip_slow(
        "on_a_restless_simulator_movement_the_check_says_why_it_waits_and_offers_the_check_movement",
    ) {
        return;
    }
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    // The default movement (mixed) never rests.
    let mut h = streaming(root.path(), None);
    assert_eq!(h.state().settings.scenario, ScenarioKind::Mixed);
    h.get_by_label("4 Attachment check").click();
    h.run_steps(2);
    h.get_by_label("Start check").click();
    h.run_steps(2);
    let deadline = Instant::now() + Duration::from_secs(30);
    while h.query_by_label_contains("never rests").is_none() {
        assert!(Instant::now() < deadline, "no hint after 30 s");
        h.step();
        std::thread::sleep(Duration::from_millis(15));
    }
    assert!(
        h.query_by_label_contains("Waiting for the hand to be still for")
            .is_some()
    );
    h.get_by_label("Use the attachment-check movement").click();
    h.run_steps(2);
    assert_eq!(h.state().settings.scenario, ScenarioKind::AttachmentCheck);
    step_until(&mut h, "the check's verdict", 45, |a| {
        a.check_result().is_some()
    });
    let r = h.state().check_result().cloned().unwrap();
    assert!(r.passed, "{r:#?}");
    step_until(&mut h, "the live calibration", 5, |a| {
        matches!(a.status().mounting, LiveMounting::FromCheck { .. })
    });
}

/// The magnetised index strip, the hand turned through all directions.
fn magnetised_strip_turning() -> SimConfig {
    SimConfig {
        scenario: ScenarioKind::RotateAll,
        seed: 22,
        magnetised_sensors: MAGNETISED_INDEX_STRIP_UT
            .into_iter()
            .zip(StripPosition::ALL)
            .map(|(ut, p)| (ImuId::strip(1, p).unwrap(), ut))
            .collect(),
        ..SimConfig::default()
    }
}

#[test]
fn snapshot_the_magnetometer_calibration_with_its_sphere() {
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap().keep();
    let mut h = Harness::builder()
        .with_size(egui::vec2(1280.0, 1500.0))
        .wgpu()
        .build_eframe(move |cc| HandmocapApp::new(cc, options(&root, None)));
    h.state_mut().settings.screen = Screen::Setup;
    let (status, frames) =
        replay_offline_calibrating_magnetometers(&magnetised_strip_turning(), 40.0).unwrap();
    let m = status.mag_calibration.clone().unwrap();
    assert_eq!(m.sensors.len(), ImuId::COUNT);
    assert!(!m.collecting);
    h.state_mut().show_fixed(status, frames);
    h.run_steps(3);
    h.get_by_label("Sphere of port 2/middle").click();
    h.run_steps(3);
    assert!(
        h.query_by_label_contains("Directions covered: port 2/middle")
            .is_some()
    );
    snapshot(&mut h, "setup_magnetometer");
}

/// The app on a simulator whose device time runs only as the test advances `clock`.
fn stepped(
    root: &Path,
    config: SimConfig,
    clock: &SimClock,
    size: egui::Vec2,
) -> Harness<'static, HandmocapApp> {
    let mut o = options(root, Some(Source::Sim(config)));
    o.sim_pacing = Pacing::Stepped(clock.clone());
    let mut h = Harness::builder()
        .with_size(size)
        .wgpu()
        .build_eframe(move |cc| HandmocapApp::new(cc, o));
    advance_until(&mut h, clock, "streaming", 20, |a| {
        a.status().connection == Connection::Streaming
    });
    h
}

/// Lets device time run 100 ms per UI step until `ok` holds.
fn advance_until(
    h: &mut Harness<'_, HandmocapApp>,
    clock: &SimClock,
    what: &str,
    timeout_s: u64,
    ok: impl Fn(&HandmocapApp) -> bool,
) {
    step_with(h, what, timeout_s, ok, || clock.advance_ms(100));
}

#[test]
fn the_setup_screen_calibrates_the_magnetometers_and_writes_a_strip_after_confirmation() {
    if !gpu() {
        return;
    }
    let root = tempfile::tempdir().unwrap();
    let clock = SimClock::new();
    let config = magnetised_strip_turning();
    let mut h = stepped(root.path(), config, &clock, egui::vec2(1280.0, 1500.0));
    h.state_mut().settings.screen = Screen::Setup;
    h.run_steps(2);
    // The strips table: every strip's calibration from its flash.
    assert_eq!(h.query_all_by_label("strip's flash").count(), 5);
    calibrate_every_sensor(&mut h, &clock);
    let s = save_calibration(&mut h, &clock, root.path());
    write_port_2_after_confirmation(&mut h, &clock, &s);
}

/// Starts the magnetometer calibration and turns the hand until every sensor is good, then stops.
fn calibrate_every_sensor(h: &mut Harness<'_, HandmocapApp>, clock: &SimClock) {
    h.get_by_label("Start magnetometer calibration").click();
    let good = |a: &HandmocapApp| a.status().mag_calibration.as_ref().map_or(0, |m| m.good());
    advance_until(h, clock, "the first sensors", 60, |a| {
        a.status()
            .mag_calibration
            .as_ref()
            .is_some_and(|m| m.sensors.len() == ImuId::COUNT)
    });
    assert!(h.query_all_by_label_contains("turn further").count() > 0);
    advance_until(h, clock, "every sensor good", 120, |a| {
        good(a) == ImuId::COUNT
    });
    h.get_by_label("Stop").click();
    step_until(h, "stopped", 10, |a| {
        a.status()
            .mag_calibration
            .as_ref()
            .is_some_and(|m| !m.collecting)
    });
}

/// Saves the calibration: all 17 sensors into the store (7 units), the strips then use it; the
/// status after saving.
fn save_calibration(
    h: &mut Harness<'_, HandmocapApp>,
    clock: &SimClock,
    root: &Path,
) -> handmocap_session::acquisition::Status {
    h.get_by_label("Save calibration (17 good)").click();
    advance_until(h, clock, "saved", 30, |a| {
        a.status()
            .mag_calibration
            .as_ref()
            .is_some_and(|m| m.saved.is_some())
            && a.status().connection == Connection::Streaming
    });
    let s = h.state().status().clone();
    let saved = s.mag_calibration.clone().unwrap().saved.unwrap().unwrap();
    assert!(saved.contains("Saved for 17 sensors"), "{saved}");
    assert!(h.query_by_label_contains("Saved for 17 sensors").is_some());
    assert_eq!(s.calibration_store.len(), 7);
    assert_eq!(h.query_all_by_label("stored on this PC").count(), 5);
    let files = std::fs::read_dir(root.join("calibration")).unwrap().count();
    assert_eq!(files, 7);
    s
}

/// Writing into a strip's flash asks first; Cancel writes nothing, the confirmation writes port 2.
fn write_port_2_after_confirmation(
    h: &mut Harness<'_, HandmocapApp>,
    clock: &SimClock,
    s: &handmocap_session::acquisition::Status,
) {
    let port2 = s
        .units
        .iter()
        .filter(|u| u.present)
        .position(|u| u.slot == UnitSlot::Port(1))
        .unwrap();
    h.get_all_by_label("Write into its flash…")
        .nth(port2)
        .unwrap()
        .click();
    h.run_steps(2);
    assert!(h.query_by_label_contains("Write into the flash?").is_some());
    assert!(
        h.query_by_label_contains("for the port 2 strip (index finger)")
            .is_some()
    );
    h.get_by_label("Cancel").click();
    h.run_steps(2);
    assert!(h.query_by_label_contains("Write into the flash?").is_none());
    assert!(
        h.state()
            .status()
            .mag_calibration
            .as_ref()
            .unwrap()
            .flash
            .is_none()
    );
    h.get_all_by_label("Write into its flash…")
        .nth(port2)
        .unwrap()
        .click();
    h.run_steps(2);
    h.get_by_label("Write into flash").click();
    advance_until(h, clock, "written", 30, |a| {
        a.status()
            .mag_calibration
            .as_ref()
            .is_some_and(|m| m.flash.is_some())
    });
    let flash = h
        .state()
        .status()
        .mag_calibration
        .clone()
        .unwrap()
        .flash
        .unwrap();
    assert!(
        flash.as_ref().is_ok_and(|f| f.contains("port 2")),
        "{flash:?}"
    );
}

#[test]
fn the_mag_column_of_a_disturbed_sensor_fits_the_side_panel() {
    if !gpu() {
        return;
    }
    let config = SimConfig {
        scenario: ScenarioKind::Fist,
        magnetic_disturbance: true,
        disturbance_closest_m: Some(0.04),
        ..SimConfig::default()
    };
    // The magnet comes near in the middle third of the 30 s movement.
    let h = fixed(&config, 14.0, Screen::Live);
    // Every "disturbed" in the sensor table is whole on screen (the column came after "Sat." and
    // its "not trusted" was cut at the window's edge).
    let disturbed: Vec<egui::Rect> = h
        .query_all_by_label("disturbed")
        .map(|n| n.rect())
        .collect();
    assert!(
        disturbed.len() > 3,
        "the magnet disturbs several sensors' field: {disturbed:?}"
    );
    for r in &disturbed {
        assert!(r.max.x <= SIZE.x - 4.0, "'disturbed' cut at {r:?}");
    }
}

#[test]
fn an_imported_recording_opens_in_review_and_on_the_patient_screen() {
    if !gpu() {
        return;
    }
    let store = tempfile::tempdir().unwrap();
    let work = tempfile::tempdir().unwrap();
    let foreign = crate::import_cli::foreign_dataset(work.path());
    crate::common::output_ok(
        std::process::Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .arg("import")
            .arg(&foreign)
            .arg("--map")
            .arg(foreign.join("map.tsv"))
            .arg("--sessions")
            .arg(store.path()),
    );
    let dir = std::fs::read_dir(store.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.join("session.json").is_file())
        .unwrap();
    let mut h = harness(options(store.path(), None));
    h.state_mut().settings.screen = Screen::Review;
    step_until(&mut h, "the imported session listed", 30, |a| {
        a.review_listed().contains(&dir)
    });
    h.state_mut().review_open(dir.clone());
    // 20 s at the output rate: its angles are in Review.
    step_until(&mut h, "the imported session in Review", 60, |a| {
        a.review_loaded()
            .is_some_and(|(d, n)| d == dir && n >= 1900)
    });
    let p = review_to_patient(&mut h, "lab07", 60);
    assert_eq!(p.sessions.len(), 1);
}
