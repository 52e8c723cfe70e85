//! The assessment app (egui/eframe). Seven screens, in the order a session goes through them:
//! Connect, Setup, Live (with recording), Attachment check, Assessment, Review and Patient. Each is a
//! type owning its state with `fn ui(&mut self, ctx: &mut ScreenContext, ui) -> Actions`
//! ([`screens`]); the [`ScreenContext`] gives only what screens share. Device IO, fusion and file IO
//! run on other threads (the session crate's acquisition service, the review loader); the UI thread
//! reads snapshots and drains a bounded channel of live frames into a bounded [`History`](history::History). Screens
//! do not act on the device or on each other: each returns the [`Actions`] it wants, and the app
//! ([`HandmocapApp`], which only routes) carries them out in one place.
//!
//! Settings hold enums, not strings, for the simulator's movement and problem. Every 3D view goes
//! through `live::hand_view` (preset and hold buttons, framing that follows the hand until the user
//! moves the camera).

mod actions;
mod app;
mod assessment;
mod check;
mod connect;
mod context;
pub use actions::Actions;
pub use app::HandmocapApp;
pub use connect::{MAGNETISED_INDEX_STRIP_UT, SimProblem};
pub use context::{HandModels, ScreenContext};
pub mod history;
mod live;
mod magnetometer;
mod patient;
mod plot;
mod review;
mod screens;
mod setup;

use std::collections::BTreeMap;
use std::path::PathBuf;

use handmocap_session::acquisition::{Connection, Source, Status};

use handmocap_core::anatomy::{Finger, Joint, JointDof};
use handmocap_session::device::sim::{Pacing, PatientKind, Realism, ScenarioKind};
use handmocap_session::recording::calibration_store::CalibrationStore;

/// Opens the app window and blocks until it is closed; `remote`: listen for remote control there.
pub fn run_app(remote: Option<String>, sim_realism: Option<Realism>) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("handmocap")
            .with_inner_size([1280.0, 800.0])
            .with_min_inner_size([900.0, 600.0]),
        ..Default::default()
    };
    eframe::run_native(
        "handmocap",
        options,
        Box::new(|cc| {
            let options = AppOptions {
                remote,
                sim_realism,
                ..AppOptions::default()
            };
            Ok(Box::new(HandmocapApp::new(cc, options)))
        }),
    )
    .map_err(|e| anyhow::anyhow!("cannot open the window: {e}"))
}

/// How the app starts.
#[derive(Clone, Debug)]
pub struct AppOptions {
    /// Connect to this at start; `None`: a USB base unit if one is found, else the simulator.
    pub connect: Option<Source>,
    /// Where sessions are stored (default `HANDMOCAP_SESSIONS`, else the per-user data directory).
    pub sessions_root: PathBuf,
    /// Restore and save settings through eframe's storage.
    pub persist: bool,
    /// Listen for remote control on this address from the start (`--remote`), whatever the settings.
    pub remote: Option<String>,
    /// The local calibration store (default `$XDG_CONFIG_HOME/handmocap/calibration`): its
    /// calibrations replace the units' flash contents, and the Setup screen saves into it.
    pub calibration_store: Option<PathBuf>,
    /// How the simulator's device time runs (real time; tests step it).
    pub sim_pacing: Pacing,
    /// The simulator records its ground truth, written beside each recording as `truth.csv`
    /// (tests and validation: the scores are checked against it).
    pub sim_truth: bool,
    /// The simulator's seed (its patient's reaction times, pace and extra repetitions; its sensor
    /// noise) instead of the default: tests vary the simulated patient with it.
    pub sim_seed: Option<u64>,
    /// The simulator's realism level instead of the Connect screen's last choice (`--realism`).
    pub sim_realism: Option<Realism>,
}

impl Default for AppOptions {
    fn default() -> Self {
        AppOptions {
            connect: None,
            sessions_root: handmocap_session::recording::store::default_root(),
            persist: true,
            remote: None,
            calibration_store: CalibrationStore::default_dir(),
            sim_pacing: Pacing::RealTime,
            sim_truth: false,
            sim_seed: None,
            sim_realism: None,
        }
    }
}

/// The screens, in the order a session goes through them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Screen {
    #[default]
    Connect,
    Setup,
    Live,
    Check,
    Assessment,
    Review,
    Patient,
}

impl Screen {
    const ALL: [Screen; 7] = [
        Screen::Connect,
        Screen::Setup,
        Screen::Live,
        Screen::Check,
        Screen::Assessment,
        Screen::Review,
        Screen::Patient,
    ];

    fn title(self) -> &'static str {
        match self {
            Screen::Connect => "1 Connect",
            Screen::Setup => "2 Setup",
            Screen::Live => "3 Live & record",
            Screen::Check => "4 Attachment check",
            Screen::Assessment => "5 Assessment",
            Screen::Review => "6 Review",
            Screen::Patient => "7 Patient",
        }
    }
}

/// What persists between runs (eframe storage; the window size persists through eframe itself).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Settings {
    pub screen: Screen,
    /// The simulated base unit's movement and problem (Connect screen).
    pub scenario: ScenarioKind,
    pub sim_problem: connect::SimProblem,
    /// Who the simulated patient is, and whether their fingers tremble (Connect screen).
    #[serde(default)]
    pub sim_patient: PatientKind,
    #[serde(default)]
    pub sim_tremor: bool,
    /// How far the simulated subject departs from the model (docs/SIMULATOR.md).
    pub sim_realism: Realism,
    pub window_s: f64,
    /// Joints shown in the live plots, by name.
    pub joints: Vec<String>,
    pub dof: JointDof,
    pub task: String,
    /// The finger each strip (by strip ID) was on last time, to notice swapped strips.
    pub strip_memory: BTreeMap<u32, Finger>,
    pub udp_target: String,
    /// Publish on the Lab Streaming Layer (docs/STREAM.md), with or without the quaternions.
    pub lsl: bool,
    pub lsl_quaternions: bool,
    /// Remote control over OSC/UDP (docs/STREAM.md): off by default, on loopback.
    pub remote: bool,
    pub remote_address: String,
    /// The 3D views' preset and how they hold the hand.
    pub hand_view: live::HandViewSettings,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            screen: Screen::Connect,
            scenario: ScenarioKind::Mixed,
            sim_problem: connect::SimProblem::None,
            sim_patient: PatientKind::Healthy,
            sim_tremor: false,
            sim_realism: Realism::Typical,
            window_s: 10.0,
            joints: [
                Joint::Mcp(Finger::Index),
                Joint::Pip(Finger::Index),
                Joint::Dip(Finger::Index),
                Joint::ThumbMcp,
                Joint::Wrist,
            ]
            .iter()
            .map(|j| j.name())
            .collect(),
            dof: JointDof::Flexion,
            task: "fist".into(),
            strip_memory: BTreeMap::new(),
            udp_target: "udp://127.0.0.1:9000".into(),
            lsl: false,
            lsl_quaternions: false,
            remote: false,
            remote_address: format!(
                "127.0.0.1:{}",
                handmocap_session::acquisition::DEFAULT_REMOTE_PORT
            ),
            hand_view: live::HandViewSettings::default(),
        }
    }
}

impl Settings {
    pub fn lsl_options(&self) -> handmocap_session::stream::lsl::LslOptions {
        handmocap_session::stream::lsl::LslOptions {
            quaternions: self.lsl_quaternions,
        }
    }
}

const SETTINGS_KEY: &str = "handmocap-settings";

/// Plain words and a colour for the connection state.
fn connection_words(s: &Status) -> (String, egui::Color32) {
    let green = egui::Color32::from_rgb(60, 170, 90);
    let amber = egui::Color32::from_rgb(220, 160, 40);
    let red = egui::Color32::from_rgb(220, 70, 60);
    match &s.connection {
        Connection::Disconnected => ("Not connected".into(), amber),
        Connection::Connecting => ("Connecting…".into(), amber),
        Connection::Streaming => ("Streaming".into(), green),
        Connection::Reconnecting(e) => (format!("Connection lost, retrying: {e}"), red),
        Connection::Failed(e) => (format!("Failed: {e}"), red),
    }
}

/// The frame of a side panel inside a screen: a margin, so its content never touches the neighbour.
fn side_frame() -> egui::Frame {
    egui::Frame::new().inner_margin(egui::Margin::symmetric(10, 4))
}

/// The right column of [`split_right_by`]: its share of the width and its limits (points).
#[derive(Clone, Copy, Debug)]
struct RightColumn {
    share: f32,
    min_pt: f32,
    max_pt: f32,
}

/// Splits the space into a main area and a right column (a third of the width, 280-460 points) with
/// a line between them; returns a child Ui for each, clipped to its rect.
fn split_right(ui: &mut egui::Ui) -> (egui::Ui, egui::Ui) {
    let column = RightColumn {
        share: 0.33,
        // The joint table (joint, three angles, heading ±σ) whole.
        min_pt: 340.0,
        max_pt: 460.0,
    };
    split_right_by(ui, column)
}

/// As [`split_right`] with another right column.
fn split_right_by(ui: &mut egui::Ui, column: RightColumn) -> (egui::Ui, egui::Ui) {
    let RightColumn {
        share,
        min_pt: min,
        max_pt: max,
    } = column;
    let all = ui.available_rect_before_wrap();
    let right_w = (all.width() * share).clamp(min, max).min(0.6 * all.width());
    let gap = 14.0;
    let x = all.max.x - right_w;
    let child = |ui: &mut egui::Ui, rect: egui::Rect| {
        let mut c = ui.new_child(egui::UiBuilder::new().max_rect(rect));
        c.set_clip_rect(rect.intersect(ui.clip_rect()));
        c
    };
    let main = child(
        ui,
        egui::Rect::from_min_max(all.min, egui::pos2(x - gap, all.max.y)),
    );
    let right = child(
        ui,
        egui::Rect::from_min_max(egui::pos2(x, all.min.y), all.max),
    );
    let stroke = ui.visuals().widgets.noninteractive.bg_stroke;
    ui.painter().vline(x - 0.5 * gap, all.y_range(), stroke);
    ui.allocate_rect(all, egui::Sense::hover());
    (main, right)
}

/// A large, coloured state line.
fn big_state(ui: &mut egui::Ui, text: impl Into<String>, color: egui::Color32) {
    ui.label(
        egui::RichText::new(text.into())
            .size(20.0)
            .color(color)
            .strong(),
    );
}

/// `text` with its first letter upper case ("Index PIP joint").
pub(crate) fn capitalised(text: &str) -> String {
    let mut c = text.chars();
    c.next()
        .map(|f| f.to_uppercase().collect::<String>() + c.as_str())
        .unwrap_or_default()
}

/// Colours of the fingers' lines wherever several fingers share a plot, thumb to little.
pub(crate) const FINGER_COLOURS: [egui::Color32; 5] = [
    egui::Color32::from_rgb(230, 120, 50),
    egui::Color32::from_rgb(70, 140, 230),
    egui::Color32::from_rgb(80, 190, 110),
    egui::Color32::from_rgb(200, 90, 200),
    egui::Color32::from_rgb(220, 190, 60),
];

/// Why the pseudonym as typed cannot be recorded, if it cannot (empty is allowed: no patient).
pub(crate) fn pseudonym_problem(pseudonym: &str) -> Option<String> {
    let p = pseudonym.trim();
    if p.is_empty() {
        return None;
    }
    handmocap_session::recording::store::check_pseudonym(p)
        .err()
        .map(|e| format!("Cannot record: {e}."))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_saved_with_names_load_into_the_enums_and_unknown_ones_fall_back() {
        // How settings were saved when the movement and the problem were strings.
        let old = r#"{"screen":"Check","scenario":"attachment-check","sim_problem":"rotated sensor",
                      "window_s":30.0,"task":"fist"}"#;
        let s: Settings = serde_json::from_str(old).unwrap();
        assert_eq!(s.scenario, ScenarioKind::AttachmentCheck);
        assert_eq!(s.sim_problem, connect::SimProblem::RotatedSensor);
        assert_eq!((s.screen, s.window_s), (Screen::Check, 30.0));
        // Saved again, they read the same.
        let again: Settings = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(again, s);
        // A name this version does not know is refused, and eframe's loader then starts from
        // the defaults instead of failing.
        assert!(serde_json::from_str::<Settings>(r#"{"scenario":"juggling"}"#).is_err());
    }

    /// eframe saves the settings in RON: every movement and every problem must survive it (a problem
    /// whose name holds a space once made every save fail).
    #[test]
    fn settings_with_any_movement_and_problem_are_saved_and_read_back_by_eframes_format() {
        for scenario in ScenarioKind::ALL {
            for sim_problem in connect::SimProblem::ALL {
                for sim_patient in PatientKind::ALL {
                    let settings = Settings {
                        scenario,
                        sim_problem,
                        sim_patient,
                        sim_tremor: true,
                        ..Settings::default()
                    };
                    let saved = ron::ser::to_string(&settings)
                        .unwrap_or_else(|e| panic!("{scenario:?}, {sim_problem:?}: {e}"));
                    let read: Settings = ron::from_str(&saved).unwrap();
                    assert_eq!(read, settings, "{saved}");
                }
            }
        }
        // Settings saved before the problem was written as a string hold `none` as an identifier.
        let old = ron::ser::to_string(&Settings::default())
            .unwrap()
            .replace("sim_problem:\"none\"", "sim_problem:none");
        assert!(old.contains("sim_problem:none"), "{old}");
        let read: Settings = ron::from_str(&old).unwrap();
        assert_eq!(read.sim_problem, connect::SimProblem::None);
        // A name this version does not know is refused, so eframe starts from the defaults.
        let unknown = old.replace("sim_problem:none", "sim_problem:\"juggling\"");
        assert!(ron::from_str::<Settings>(&unknown).is_err());
    }

    #[test]
    fn every_simulated_problem_is_saved_under_its_name_and_sets_up_the_simulator() {
        for p in connect::SimProblem::ALL {
            let saved = serde_json::to_string(&p).unwrap();
            assert_eq!(saved, format!("\"{}\"", p.name()));
            assert_eq!(
                serde_json::from_str::<connect::SimProblem>(&saved).unwrap(),
                p
            );
        }
        let config = |p| {
            connect::sim_config(&Settings {
                sim_problem: p,
                ..Settings::default()
            })
        };
        let (normal, strong) = (
            config(connect::SimProblem::MagneticDisturbance),
            config(connect::SimProblem::StrongMagneticDisturbance),
        );
        assert!(normal.magnetic_disturbance && strong.magnetic_disturbance);
        // The simulator's default distance (8 cm) and `record --disturbance-cm 4`.
        assert_eq!(normal.disturbance_closest_m, None);
        assert_eq!(strong.disturbance_closest_m, Some(0.04));
        assert!(!config(connect::SimProblem::None).magnetic_disturbance);
    }
}
