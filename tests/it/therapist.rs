//! A therapist's session, start to finish, at a person's pace (issue #30): the app on a simulator
//! whose device time runs only as the test lets it, driven by label through Connect (a stroke-mild
//! patient), Setup (pseudonym and hand size), the attachment check, the whole active range-of-motion
//! assessment, Review and Patient, with the delays of a person: 0.5-5 s to react, now and then a
//! late click on a task that already went on, and a double click. The delays are simulated time,
//! so a run takes seconds of the machine's time per minute of the session's.
//!
//! The app runs without a GPU here (no 3D view is drawn): these tests are about what happens
//! between the screens, which the snapshot tests in `gui` do not see.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::Duration;

use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use handmocap::ui::{AppOptions, HandmocapApp, Screen};
use handmocap_core::anatomy::{Finger, Joint, PerJoint, Side};
use handmocap_core::assessment::protocol::shipped;
use handmocap_core::kinematics::JointAngles;
use handmocap_session::acquisition::Connection;
use handmocap_session::assessment::{SessionMetrics, metrics_of};
use handmocap_session::device::sim::{Pacing, SimClock};
use handmocap_session::recording::SessionMeta;

/// The person at the keyboard: the app, the simulator's clock and the seed of their delays.
pub struct Therapist {
    pub h: Harness<'static, HandmocapApp>,
    clock: SimClock,
    pub rng: Xoshiro256PlusPlus,
    /// Simulated seconds spent so far.
    pub elapsed_s: f64,
}

/// Device time runs in steps this long, one UI frame each (a 5 Hz screen at worst).
const STEP_MS: u64 = 200;

impl Therapist {
    /// The app started as the README starts it (the simulator when no base unit is plugged in),
    /// on a stepped clock, sessions into `root`, the simulator's truth beside each recording.
    pub fn new(root: &Path, seed: u64) -> Therapist {
        let clock = SimClock::new();
        let options = AppOptions {
            connect: None,
            sessions_root: root.to_owned(),
            persist: false,
            remote: None,
            calibration_store: Some(root.join("calibration")),
            sim_pacing: Pacing::Stepped(clock.clone()),
            sim_truth: true,
            // The simulated patient varies with the seed too (reaction, pace, extra repetitions).
            sim_seed: Some(100 + seed),
            sim_realism: None,
        };
        let h = Harness::builder()
            .with_size(egui::vec2(1280.0, 800.0))
            .build_eframe(move |cc| HandmocapApp::new(cc, options));
        let mut t = Therapist {
            h,
            clock,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            elapsed_s: 0.0,
        };
        t.wait_until("streaming", 30.0, |a| {
            a.status().connection == Connection::Streaming
        });
        t
    }

    /// `s` seconds of the session pass: device time runs, the screen is redrawn every step.
    pub fn wait(&mut self, s: f64) {
        let steps = (s * 1000.0 / STEP_MS as f64).ceil() as u64;
        for _ in 0..steps {
            self.step();
        }
    }

    /// One step of device time and one UI frame. The device thread runs device time several
    /// times faster than the UI draws here, so it is never far behind the clock; while it waits
    /// for the unit (a reconfiguration at a recording's start) the clock goes on, as it would for
    /// a person watching.
    fn step(&mut self) {
        self.advance(STEP_MS);
        std::thread::sleep(Duration::from_millis(6));
        self.h.step();
    }

    fn advance(&mut self, ms: u64) {
        self.clock.advance_ms(ms);
        self.elapsed_s += ms as f64 * 1e-3;
    }

    /// Lets the session run until `ok` holds, at most `max_s` simulated seconds.
    pub fn wait_until(&mut self, what: &str, max_s: f64, ok: impl Fn(&HandmocapApp) -> bool) {
        let until = self.elapsed_s + max_s;
        while !ok(self.h.state()) {
            assert!(
                self.elapsed_s < until,
                "waited {max_s} s of the session for {what}: {:?}",
                self.h.state().status().connection
            );
            self.step();
        }
    }

    /// Waits for work the app does on the machine's clock (scoring, a report), at most
    /// `max_wall_s` seconds. Device time stands still meanwhile (the patient waits with the
    /// therapist), so the simulator takes no machine time from the work.
    pub fn wait_for_work(
        &mut self,
        what: &str,
        max_wall_s: u64,
        ok: impl Fn(&HandmocapApp) -> bool,
    ) {
        let deadline = std::time::Instant::now() + Duration::from_secs(max_wall_s);
        while !ok(self.h.state()) {
            assert!(
                std::time::Instant::now() < deadline,
                "waited {max_wall_s} s for {what}"
            );
            std::thread::sleep(Duration::from_millis(20));
            self.h.step();
        }
    }

    /// Writes what happens to the test's output, with the screen's repetition count and the
    /// device's recording time, so that a failure says what the therapist did and saw.
    pub fn note(&self, what: &str) {
        let shown: Vec<String> = self
            .h
            .query_all_by_label_contains("Repetitions:")
            .filter_map(|n| n.accesskit_node().label())
            .collect();
        let recorded = self
            .h
            .state()
            .status()
            .recording
            .as_ref()
            .map_or(0.0, |r| r.elapsed_s);
        eprintln!(
            "{:7.1} s (recorded {recorded:7.1} s): {what} {}",
            self.elapsed_s,
            shown.join(" ")
        );
    }

    /// A person's reaction: 0.5 to 5 s.
    pub fn react(&mut self) {
        let s = self.rng.random_range(0.5..5.0);
        self.wait(s);
    }

    pub fn click(&mut self, label: &str) {
        self.h.get_by_label(label).click();
        self.h.step();
        self.h.step();
    }

    /// Whether a widget with this label is on the screen.
    pub fn sees(&self, label: &str) -> bool {
        self.h.query_all_by_label(label).next().is_some()
    }

    pub fn sees_text(&self, text: &str) -> bool {
        self.h.query_all_by_label_contains(text).next().is_some()
    }

    /// Lets the session run until `text` is on the screen, at most `max_s` simulated seconds.
    pub fn wait_for_text(&mut self, text: &str, max_s: f64) {
        let until = self.elapsed_s + max_s;
        while !self.sees_text(text) {
            assert!(self.elapsed_s < until, "waited {max_s} s for {text:?}");
            self.step();
        }
    }

    /// Types `text` into the field of this name.
    pub fn type_into(&mut self, field: &str, text: &str) {
        // The field itself, after its label in the grid.
        let node = self.h.query_all_by_label(field).last().unwrap();
        node.focus();
        node.type_text(text);
        self.h.step();
        self.h.step();
    }

    /// Clicks the button `label` through accessibility, as a screen reader would: the sessions
    /// table's row buttons sit where egui's grid laid them out a frame before their node says.
    pub fn press(&mut self, label: &str) {
        self.h.get_by_label(label).click_accesskit();
        self.h.step();
        self.h.step();
    }

    /// Opens the combo box `name` and picks `option`.
    pub fn choose(&mut self, name: &str, option: &str) {
        // The box itself (after its label in the grid), then the option in the open list (the
        // last of the labels so named).
        self.h.query_all_by_label(name).last().unwrap().click();
        self.h.step();
        self.h.step();
        self.h.query_all_by_label(option).last().unwrap().click();
        self.h.step();
        self.h.step();
    }
}

/// Connect: the assessment movement and a stroke-mild patient, each applied as it is chosen.
fn connect(t: &mut Therapist) {
    t.click("1 Connect");
    t.react();
    t.choose("Movement", "assessment-arom");
    t.react();
    t.choose("Simulated patient", "stroke-mild");
    t.wait_until("the simulator restarted", 30.0, |a| {
        a.status().connection == Connection::Streaming
    });
}

/// Setup: the pseudonym and the hand size, typed and left (no Apply).
fn setup(t: &mut Therapist) {
    t.click("2 Setup");
    t.react();
    t.type_into("Pseudonym", "P-031");
    t.react();
    t.type_into("Hand length (mm)", "185");
    t.type_into("Hand breadth (mm)", "85");
    t.react();
    let setup = &t.h.state().status().setup;
    assert_eq!(
        (setup.hand_length_m, setup.hand_breadth_m),
        (Some(0.185), Some(0.085)),
        "the hand size is kept as typed"
    );
    // A side clicked by mistake and put right: each takes effect at once, without Apply.
    for (label, side) in [("Left hand", Side::Left), ("Right hand", Side::Right)] {
        t.click(label);
        t.wait_until(label, 10.0, |a| {
            let s = a.status();
            s.setup.side == side && s.connection == Connection::Streaming
        });
        assert!(!t.sees_text("Changes not applied yet"), "{label}");
        t.react();
    }
    // 100 Hz for every sensor (ample for a range-of-motion assessment), then Apply.
    t.choose("base rate", "100 Hz");
    t.h.query_all_by_label("same for all")
        .next()
        .unwrap()
        .click();
    t.h.step();
    t.react();
    t.click("Apply to device");
    t.wait_until("the new rates", 30.0, |a| {
        let s = a.status();
        s.connection == Connection::Streaming
            && matches!(&s.applied, Some(Ok(_)))
            && s.setup
                .configs
                .iter()
                .all(|(_, c)| (c.rate_hz() - 100.0).abs() < 1e-9)
    });
}

/// The attachment check, which passes.
fn check(t: &mut Therapist) {
    t.click("4 Attachment check");
    t.react();
    t.click("Start check");
    t.wait_until("the check's verdict", 60.0, |a| a.check_result().is_some());
    let r = t.h.state().check_result().cloned().unwrap();
    assert!(r.passed, "{r:#?}");
    t.react();
}

/// The whole `arom` assessment: started, then watched, with a late click on a task that already
/// went on now and then (answered "Keep waiting") and one double click.
fn assess(t: &mut Therapist) -> std::path::PathBuf {
    t.click("5 Assessment");
    t.react();
    // A double click: the second lands on Next of the first task, which must not end it.
    t.click("Start assessment");
    t.wait(0.2);
    if t.sees("Next") {
        t.click("Next");
    }
    let mut last_task = String::new();
    let began = t.elapsed_s;
    while t.h.state().assessment_running() {
        assert!(t.elapsed_s < began + 600.0, "the assessment did not end");
        t.wait(0.4);
        let task = current_task(t);
        if task != last_task {
            t.note(&format!("{task} on the screen"));
            last_task = task;
            // A late click, meant for the task that just went on.
            if t.rng.random_bool(0.3) && t.sees("Next") {
                let late = t.rng.random_range(0.0..1.2);
                t.wait(late);
                t.note(&format!("a late click on Next, {late:.2} s on"));
                t.click("Next");
            }
        }
        if t.sees("Keep waiting") {
            t.react();
            // The question may have gone meanwhile (the repetitions came).
            if t.sees("Keep waiting") {
                t.note("Keep waiting");
                t.click("Keep waiting");
            }
        }
        // Next, when the screen says the repetitions fall short.
        if t.sees_text("Fewer repetitions seen than asked") {
            t.react();
            t.note("Next on fewer repetitions than asked");
            t.click("Next");
        }
    }
    t.wait_for_work("the scores", 120, |a| a.assessment_results().is_some());
    let (dir, m) =
        t.h.state()
            .assessment_results()
            .unwrap()
            .clone()
            .expect("scored");
    assert!(!m.incomplete(), "{:?}", m.completion);
    dir
}

/// The name of the task the Assessment screen shows.
fn current_task(t: &Therapist) -> String {
    let protocol = shipped("arom").unwrap();
    protocol
        .tasks
        .iter()
        .map(|k| k.name.clone())
        .find(|n| t.sees(n))
        .unwrap_or_default()
}

/// The scores of the simulator's truth of the session at `dir`, over its task markers.
fn truth_metrics(dir: &Path, meta: &SessionMeta) -> SessionMetrics {
    let mut reader = csv::Reader::from_path(dir.join("truth.csv")).unwrap();
    let (mut t, mut angles) = (Vec::new(), Vec::new());
    for row in reader.records() {
        let row = row.unwrap();
        let v: Vec<f64> = row.iter().map(|x| x.parse().unwrap()).collect();
        t.push(v[0]);
        let mut rad = PerJoint::splat(Some([0.0; 3]));
        for (k, j) in Joint::all().enumerate() {
            rad[j] = Some([0, 1, 2].map(|d| v[1 + 3 * k + d].to_radians()));
        }
        angles.push(JointAngles { rad });
    }
    let protocol = shipped("arom").unwrap();
    let model = handmocap_core::anatomy::HandModel::average().unwrap();
    metrics_of(&t, &angles, &meta.task_intervals(), Some(&protocol), &model)
}

/// What the run left: a complete session whose tasks hold their repetitions, TAM per finger within
/// 8° of the truth's, and a report that says the check was done and the hand size entered.
fn assert_session(dir: &Path, m: &SessionMetrics) {
    let meta = SessionMeta::read(dir).unwrap();
    assert_eq!(meta.patient_pseudonym.as_deref(), Some("P-031"));
    assert_eq!(
        (meta.hand_length_m, meta.hand_breadth_m),
        (Some(0.185), Some(0.085))
    );
    assert!(meta.attachment_check.as_ref().is_some_and(|c| c.passed));
    let protocol = shipped("arom").unwrap();
    for task in protocol.tasks_for(true).filter(|k| !k.poses.is_empty()) {
        let run = m.tasks.iter().rfind(|k| k.id == task.id).unwrap();
        assert!(
            run.movements >= task.repetitions as usize,
            "{}: {} movements for {} repetitions",
            task.id,
            run.movements,
            task.repetitions
        );
    }
    let truth = truth_metrics(dir, &meta);
    for f in Finger::ALL {
        let (a, b) = (
            m.fingers[f.name()].tam_deg.unwrap(),
            truth.fingers[f.name()].tam_deg.unwrap(),
        );
        assert!(
            (a - b).abs() <= 8.0,
            "{}: TAM {a:.1}° vs truth {b:.1}°",
            f.name()
        );
        eprintln!("{}: TAM {a:.1}° (truth {b:.1}°)", f.name());
    }
}

/// Review: the session opened, the report written; the report names the check and the hand size.
fn review_and_report(t: &mut Therapist, dir: &Path) {
    t.click("6 Review");
    t.react();
    t.h.state_mut().review_open(dir.to_owned());
    t.wait_for_work("the session loaded", 120, |a| a.review_loaded().is_some());
    t.react();
    // Playback runs on the clock, whatever the frame rate: Play turns into Pause.
    t.click("Play");
    let (wall, from) = (std::time::Instant::now(), t.h.state().review_time_s());
    t.wait_for_work("a second of playback", 10, |_| {
        wall.elapsed().as_secs_f64() > 1.0
    });
    assert!(t.sees("Pause"));
    let played = t.h.state().review_time_s() - from;
    assert!(
        played >= 0.9 * wall.elapsed().as_secs_f64() - 0.1,
        "{played:.2} s played"
    );
    t.click("Pause");
    assert!(t.sees("Play"));
    t.click("Report (PDF)");
    t.wait_for_work("the report", 120, |a| {
        a.review_message().is_some_and(|m| m.contains("report.pdf"))
    });
    let text = pdf_extract::extract_text_from_mem_by_pages(
        &std::fs::read(dir.join("exports").join("report.pdf")).unwrap(),
    )
    .unwrap()
    .concat();
    assert!(t.sees("Open report") && t.sees("Open folder"));
    assert!(text.contains("passed"), "the report names the check");
    assert!(text.contains("185"), "the report names the hand length");
}

/// Patient: the patient's sessions, this one among them, counted.
fn patient(t: &mut Therapist) {
    t.click("7 Patient");
    t.react();
    t.click("Show sessions");
    t.wait_for_work("the sessions scored", 120, |a| {
        !a.patient_busy() && a.patient_progress().is_some()
    });
    let p = t.h.state().patient_progress().unwrap().clone().unwrap();
    assert_eq!(p.pseudonym, "P-031");
    assert_eq!(p.sessions.len(), 1);
    assert!(p.sessions[0].counted);
    let dir = p.sessions[0].dir.clone();
    let scored = |t: &mut Therapist, what: &str| {
        t.wait_for_work(what, 60, |a| {
            !a.patient_busy() && a.patient_progress().is_some()
        });
        t.h.state().patient_progress().unwrap().clone().unwrap()
    };
    // Only this protocol's sessions: the same one (its scores come from the store's cache).
    t.choose("Protocol", "Active range of motion");
    t.react();
    assert_eq!(scored(t, "arom only").sessions.len(), 1);
    // Hidden: out of the list until asked for, then marked; shown again, counted again.
    t.react();
    t.press("Hide session 1");
    t.react();
    assert!(scored(t, "hidden").sessions.is_empty());
    assert!(
        t.sees_text("hidden"),
        "the empty list says what is left out"
    );
    t.click("Also incomplete, hidden and under 5 s");
    t.react();
    let p = scored(t, "all listed");
    assert!(p.sessions[0].hidden && !p.sessions[0].counted);
    assert!(t.sees_text("hidden: not counted"));
    t.press("Unhide session 1");
    t.react();
    let p = scored(t, "unhidden");
    assert!(p.sessions[0].counted, "{:?}", p.sessions[0]);
    // Delete asks; "Keep it" keeps it, "Move to trash" moves it whole to the store's trash.
    t.press("Delete session 1");
    t.react();
    assert!(t.sees_text("It moves whole to"));
    t.click("Keep it");
    assert!(dir.join("session.json").is_file());
    t.react();
    t.press("Delete session 1");
    t.react();
    t.click("Move to trash");
    t.react();
    assert!(scored(t, "deleted").sessions.is_empty());
    let name = dir.file_name().unwrap();
    let trashed = dir.parent().unwrap().join(".trash").join(name);
    assert!(trashed.join("session.json").is_file() && !dir.exists());
}

fn therapist_session(seed: u64) {
    let root = tempfile::tempdir().unwrap();
    let mut t = Therapist::new(root.path(), seed);
    connect(&mut t);
    setup(&mut t);
    check(&mut t);
    let dir = assess(&mut t);
    let m = t.h.state().assessment_results().unwrap().clone().unwrap().1;
    assert_session(&dir, &m);
    review_and_report(&mut t, &dir);
    patient(&mut t);
    assert_eq!(t.h.state().settings.screen, Screen::Patient);
    eprintln!(
        "seed {seed}: the session took {:.0} s of simulated time",
        t.elapsed_s
    );
}

#[test]
fn a_therapist_runs_a_whole_session_at_a_persons_pace_seed_1() {
    therapist_session(1);
}

#[test]
fn a_therapist_runs_a_whole_session_at_a_persons_pace_seed_2() {
    if crate::common::skip_slow("therapist seed 2") {
        return;
    }
    therapist_session(2);
}

#[test]
fn a_therapist_runs_a_whole_session_at_a_persons_pace_seed_3() {
    if crate::common::skip_slow("therapist seed 3") {
        return;
    }
    therapist_session(3);
}

/// Next pressed while fewer repetitions are seen than asked (a click meant for the task before, or
/// a therapist in a hurry) asks first and ends nothing: left unanswered, the question goes once the
/// repetitions are all seen and the task ends by itself; answered, the run goes on with what was
/// seen.
#[test]
fn next_before_the_repetitions_are_seen_asks_first() {
    let root = tempfile::tempdir().unwrap();
    let mut t = Therapist::new(root.path(), 9);
    connect(&mut t);
    t.click("2 Setup");
    t.type_into("Pseudonym", "P-009");
    t.click("5 Assessment");
    t.react();
    t.click("Start assessment");
    // The fist: Next at the first repetition of three, past the first 1.5 s in which a click
    // counts as meant for the task before, asks and ends nothing.
    t.wait_for_text("Repetitions: 1 of 3", 120.0);
    t.wait(1.6);
    assert!(t.sees_text("Fist and extension") && t.sees_text("Repetitions: 1 of 3"));
    t.click("Next");
    assert!(
        t.sees_text("Only 1 of the 3 repetitions asked for were seen"),
        "Next at one of three asks"
    );
    assert!(t.sees_text("Fist and extension"), "and ends nothing");
    // Unanswered: the patient goes on, the question goes, the task ends by itself.
    t.wait_for_text("Finger spread", 120.0);
    assert!(!t.sees_text("Only 1 of the 3"));
    // Finger spread: Next at the first repetition, answered "Go on with what was seen".
    t.wait_for_text("Repetitions: 1 of 3", 120.0);
    t.wait(1.6);
    t.click("Next");
    assert!(t.sees_text("Finger spread"));
    t.react();
    t.click("Go on with what was seen");
    t.wait(0.4);
    assert!(t.sees_text("Index finger alone"), "the run went on");
}

/// The example that ships with the program, opened in Review from its Examples heading, is copied
/// into the store once; its exports go into the copy and the program's own files stay as shipped.
#[test]
fn an_example_opened_in_review_is_copied_into_the_store_and_exported_there() {
    let root = tempfile::tempdir().unwrap();
    let mut t = Therapist::new(root.path(), 10);
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/example-pinch");
    let shipped = |dir: &Path| -> Vec<(std::ffi::OsString, u64, std::time::SystemTime)> {
        let mut v: Vec<_> = walk(dir)
            .into_iter()
            .map(|p| {
                let m = std::fs::metadata(&p).unwrap();
                (p.into_os_string(), m.len(), m.modified().unwrap())
            })
            .collect();
        v.sort();
        v
    };
    let before = shipped(&example);
    t.click("6 Review");
    t.react();
    t.h.state_mut().review_open(example.clone());
    t.wait_for_work("the example loaded", 120, |a| a.review_loaded().is_some());
    let copy = root.path().join("example-pinch");
    for f in ["session.json", "raw.hmlog"] {
        assert_eq!(
            std::fs::read(copy.join(f)).unwrap(),
            std::fs::read(example.join(f)).unwrap(),
            "{f}"
        );
    }
    t.react();
    t.click("Export CSV");
    let csv = copy.join("exports").join("angles.csv");
    t.wait_for_work("the CSV", 60, |_| csv.is_file());
    assert!(crate::common::read_csv(&csv).1.len() > 600);
    assert_eq!(
        shipped(&example),
        before,
        "the shipped example is untouched"
    );
}

/// Every file under `dir`.
fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// Issue #30 item 6: with the thumb's and the index finger's strips swapped on the hand, the check
/// run from the Connect screen's problem flags both strips and passes nothing.
#[test]
fn the_check_in_the_app_finds_strips_swapped_between_fingers() {
    let root = tempfile::tempdir().unwrap();
    let mut t = Therapist::new(root.path(), 7);
    t.click("1 Connect");
    t.choose("Movement", "attachment-check");
    t.choose("Simulated problem", "swapped strips");
    t.wait(2.0);
    t.click("4 Attachment check");
    t.click("Start check");
    t.wait_until("the check's verdict", 60.0, |a| a.check_result().is_some());
    let r = t.h.state().check_result().cloned().unwrap();
    assert!(!r.passed, "{r:#?}");
    let flagged: Vec<&str> = r
        .findings
        .iter()
        .filter(|f| !f.ok)
        .map(|f| f.segment.as_str())
        .collect();
    assert!(
        flagged.iter().any(|s| s.starts_with("thumb"))
            && flagged.iter().any(|s| s.starts_with("index")),
        "{flagged:?}"
    );
}

/// Issue #30 item 14: ticking LSL does not move Remote control, so a click meant for it lands.
#[test]
fn ticking_lsl_leaves_remote_control_where_it_was() {
    use egui_kittest::kittest::NodeT;
    let root = tempfile::tempdir().unwrap();
    let mut t = Therapist::new(root.path(), 8);
    t.click("3 Live & record");
    let y = |t: &Therapist| {
        t.h.get_by_label("Remote control on")
            .accesskit_node()
            .bounding_box()
            .map(|b| b.y0)
            .unwrap()
    };
    let before = y(&t);
    t.click("Publish on Lab Streaming Layer");
    t.wait(1.0);
    assert_eq!(y(&t), before, "Remote control moved");
    t.click("Publish on Lab Streaming Layer");
    t.wait(1.0);
    assert_eq!(y(&t), before, "Remote control moved");
}
