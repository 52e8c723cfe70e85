//! The assessment app (egui/eframe). Screens: Connect, Setup, Live (with recording), Attachment check,
//! Review. Device IO, fusion and file IO run on other threads (the session crate's acquisition
//! service, the review loader); the UI thread reads snapshots and drains a bounded channel of live
//! frames into a bounded [`History`]. Screens do not act on the device: each returns the [`Actions`]
//! it wants, and [`HandmocapApp::apply`] carries them out in one place.

mod assessment;
mod check;
mod connect;
pub use connect::{MAGNETISED_INDEX_STRIP_UT, SimProblem};
pub mod history;
mod live;
mod magnetometer;
mod patient;
mod review;
mod setup;

use std::collections::BTreeMap;
use std::path::PathBuf;

use handmocap_session::acquisition::{
    Backend, Command, Connection, LiveFrame, RemoteControl, Source, Status, UiRequest,
};
use history::{Frame, History};

use crate::render3d::Camera;
use handmocap_core::anatomy::{Finger, Joint, JointDof};
use handmocap_session::device::DeviceKind;
use handmocap_session::device::sim::{Pacing, ScenarioKind};
use handmocap_session::recording::calibration_store::CalibrationStore;

/// Opens the app window and blocks until it is closed; `remote`: listen for remote control there.
pub fn run_app(remote: Option<String>) -> anyhow::Result<()> {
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

/// What a screen asks for in one frame. Screens return it instead of acting, so every command to the
/// acquisition service goes through [`HandmocapApp::apply`].
#[must_use = "a screen's actions do nothing until the app applies them"]
#[derive(Debug, Default)]
pub struct Actions(Vec<Action>);

/// One thing a screen asks for.
#[derive(Debug)]
enum Action {
    /// A command for the acquisition service.
    Device(Box<Command>),
    /// Forget the live plot history (a new source, setup or recording restarts stream time).
    ClearHistory,
}

impl Actions {
    fn device(&mut self, command: Command) {
        self.0.push(Action::Device(Box::new(command)));
    }

    fn clear_history(&mut self) {
        self.0.push(Action::ClearHistory);
    }
}

/// A hand model and the (length, breadth, side) it was built for.
type HandModelFor = (
    (Option<f64>, Option<f64>, handmocap_core::anatomy::Side),
    handmocap_core::anatomy::HandModel,
);

/// The app: the backend, the live history and each screen's state.
pub struct HandmocapApp {
    backend: Backend,
    options: AppOptions,
    pub settings: Settings,
    status: Status,
    /// The revision of `status` as the backend counts them.
    status_revision: u64,
    /// The live view's hand model and the (length, breadth, side) it was built for.
    hand_model: Option<HandModelFor>,
    history: History,
    latest: Option<LiveFrame>,
    paused: Option<f64>,
    camera: Option<Camera>,
    setup: setup::SetupState,
    check: check::CheckState,
    review: review::ReviewState,
    patient: patient::PatientState,
    assessment: assessment::AssessmentState,
    /// The UI's own latency record: sample arrival to the frame that shows it, ms.
    latency_ms: live::LatencyStats,
    /// A wgpu render state is there (the 3D view can draw).
    has_3d: bool,
    /// Showing a fixed status and frames instead of the backend's (snapshots, benchmark).
    frozen: bool,
    /// A recording was running at the last frame (its start and end refresh Review's list).
    was_recording: bool,
    /// Remote control, while it listens, or why it cannot.
    remote: Option<RemoteControl>,
    remote_error: Option<String>,
    /// What the support log said last: connection, recording folder, saved result.
    logged: (
        Option<Connection>,
        Option<PathBuf>,
        Option<Result<PathBuf, String>>,
    ),
}

impl std::fmt::Debug for HandmocapApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HandmocapApp")
            .field("screen", &self.settings.screen)
            .finish_non_exhaustive()
    }
}

impl HandmocapApp {
    pub fn new(cc: &eframe::CreationContext<'_>, options: AppOptions) -> HandmocapApp {
        let settings: Settings = if options.persist {
            cc.storage
                .and_then(|s| eframe::get_value(s, SETTINGS_KEY))
                .unwrap_or_default()
        } else {
            Settings::default()
        };
        let has_3d = match &cc.wgpu_render_state {
            Some(rs) => {
                crate::render3d::install(rs);
                true
            }
            None => false,
        };
        let initial = options.connect.clone().or_else(|| {
            let listing = handmocap_session::device::list_devices();
            Some(
                match listing.devices.iter().find(|d| d.kind == DeviceKind::Usb) {
                    Some(d) => Source::Usb {
                        serial: d.serial.clone(),
                    },
                    None => Source::Sim(connect::sim_config(&settings)),
                },
            )
        });
        let review = review::ReviewState::new(&options.sessions_root);
        let mut settings = settings;
        if let Some(addr) = &options.remote {
            settings.remote = true;
            settings.remote_address.clone_from(addr);
        }
        // The store first: the connection takes its calibrations instead of the units' flash.
        let backend = Backend::start_with(None, options.sim_pacing.clone());
        backend.send(Command::SetCalibrationStore(
            options.calibration_store.clone().map(CalibrationStore::new),
        ));
        if let Some(source) = initial {
            backend.send(Command::Connect(source));
        }
        if settings.lsl {
            backend.send(Command::SetLsl(Some(settings.lsl_options())));
        }
        let mut app = HandmocapApp {
            backend,
            options,
            settings,
            status: Status::default(),
            status_revision: 0,
            hand_model: None,
            history: History::new(),
            latest: None,
            paused: None,
            camera: None,
            setup: setup::SetupState::default(),
            check: check::CheckState::default(),
            review,
            patient: patient::PatientState::default(),
            assessment: assessment::AssessmentState::default(),
            latency_ms: live::LatencyStats::default(),
            has_3d,
            frozen: false,
            was_recording: false,
            remote: None,
            remote_error: None,
            logged: Default::default(),
        };
        app.set_remote();
        app
    }

    /// Writes what changed in the status to the support log (connection, recording, saved).
    fn log_changes(&mut self) {
        // Compared in place every frame; text is made only for a change.
        if self.logged.0.as_ref() != Some(&self.status.connection) {
            let words = connection_words(&self.status).0;
            log::info!("connection: {words} ({})", self.status.device);
            self.logged.0 = Some(self.status.connection.clone());
        }
        let recording = self.status.recording.as_ref().map(|r| &r.dir);
        if recording != self.logged.1.as_ref() {
            if let Some(dir) = recording {
                log::info!("recording into {}", dir.display());
            }
            self.logged.1 = recording.cloned();
        }
        if self.status.saved != self.logged.2 {
            match &self.status.saved {
                Some(Ok(dir)) => log::info!("saved {}", dir.display()),
                Some(Err(e)) => log::error!("recording: {e}"),
                None => {}
            }
            self.logged.2.clone_from(&self.status.saved);
        }
    }

    /// Starts or stops remote control as the settings say.
    pub fn set_remote(&mut self) {
        self.remote = None;
        self.remote_error = None;
        if !self.settings.remote {
            return;
        }
        let text = self.settings.remote_address.trim();
        let addr = match text.parse::<std::net::SocketAddr>() {
            Ok(a) => a,
            Err(_) => {
                self.remote_error = Some(format!(
                    "'{text}' is not an address and port such as 127.0.0.1:{}",
                    handmocap_session::acquisition::DEFAULT_REMOTE_PORT
                ));
                return;
            }
        };
        match self
            .backend
            .remote_control(addr, self.options.sessions_root.clone())
        {
            Ok(r) => {
                log::info!("remote control listening on udp://{}", r.local_addr());
                self.remote = Some(r);
            }
            Err(e) => {
                log::error!("{e}");
                self.remote_error = Some(e.to_string());
            }
        }
    }

    /// Where remote control listens, and how many commands it answered; or why it cannot listen.
    pub fn remote_state(&self) -> Result<Option<(std::net::SocketAddr, u64)>, String> {
        match (&self.remote, &self.remote_error) {
            (_, Some(e)) => Err(e.clone()),
            (Some(r), None) => Ok(Some((r.local_addr(), r.answered()))),
            (None, None) => Ok(None),
        }
    }

    /// Opens the Patient screen on `pseudonym`'s sessions in the store.
    pub fn show_patient(&mut self, pseudonym: &str) {
        let root = self.options.sessions_root.clone();
        self.patient.show(&root, pseudonym);
        self.settings.screen = Screen::Patient;
    }

    /// Whether the Patient screen is still scoring sessions, and its result (for tests).
    pub fn patient_busy(&self) -> bool {
        self.patient.is_busy()
    }

    pub fn patient_progress(
        &self,
    ) -> Option<&Result<handmocap_session::assessment::PatientProgress, String>> {
        self.patient.progress()
    }

    /// Sets the patient's pseudonym, as on the Setup screen (for tests).
    pub fn set_pseudonym(&mut self, pseudonym: &str) {
        self.setup.pseudonym = pseudonym.to_owned();
    }

    /// Whether an assessment protocol runs, and its results once scored (for tests).
    pub fn assessment_running(&self) -> bool {
        self.assessment.running()
    }

    pub fn assessment_results(
        &self,
    ) -> Option<&Result<(PathBuf, handmocap_session::assessment::SessionMetrics), String>> {
        self.assessment.results()
    }

    /// Whether the guided attachment check is running (for tests).
    pub fn check_running(&self) -> bool {
        matches!(self.check.step(), check::Step::Flat | check::Step::Fist)
    }

    /// The device thread's last status (for tests).
    pub fn status(&self) -> &Status {
        &self.status
    }

    pub fn sessions_root(&self) -> &std::path::Path {
        &self.options.sessions_root
    }

    /// Live frames in the plot history (for tests and the benchmark).
    pub fn history(&self) -> &History {
        &self.history
    }

    /// Adds frames to the history as if they had arrived live (the benchmark's 30 s window).
    pub fn preload_history(&mut self, frames: impl IntoIterator<Item = Frame>) {
        for f in frames {
            self.history.push(f);
        }
    }

    /// Stops reading the backend and shows `status` and `frames` as if they had arrived live: a
    /// known state for snapshot tests and the benchmark. The frames also feed a running attachment
    /// check.
    pub fn show_fixed(&mut self, status: Status, frames: impl IntoIterator<Item = LiveFrame>) {
        self.frozen = true;
        self.status = status;
        self.latency_ms = live::LatencyStats::default();
        for f in frames {
            self.check.on_frame(&f);
            self.history.push(Frame::from_angles(f.t_s, &f.angles));
            self.latest = Some(f);
        }
    }

    /// Starts the guided attachment check (what its Start button does).
    pub fn start_check(&mut self) {
        self.check = check::CheckState::default();
        self.check.start();
    }

    /// The attachment check's result, once both steps are done and the screen has shown it.
    pub fn check_result(
        &self,
    ) -> Option<&handmocap_session::recording::session::AttachmentCheckResult> {
        self.check.result.as_ref()
    }

    /// The review screen's loaded session and its length in instants.
    pub fn review_loaded(&self) -> Option<(&std::path::Path, usize)> {
        self.review
            .loaded_dir()
            .map(|d| (d, self.review.loaded_len()))
    }

    /// Opens a session on the Review screen (what clicking it in the list does).
    pub fn review_open(&mut self, dir: PathBuf) {
        self.review.open(dir);
    }

    /// The Review screen's last message (written file or error).
    /// The session directories Review lists from the store (not the examples).
    pub fn review_listed(&self) -> Vec<PathBuf> {
        self.review.listed()
    }

    pub fn review_message(&self) -> Option<String> {
        self.review.message.as_ref().map(|m| match m {
            Ok(t) | Err(t) => t.clone(),
        })
    }

    /// Moves the review timeline to `t_s`.
    pub fn review_seek(&mut self, t_s: f64) {
        self.review.t_s = t_s;
    }

    /// Carries out what a screen asked for: the one place the UI commands the acquisition service.
    fn apply(&mut self, actions: Actions) {
        for action in actions.0 {
            match action {
                Action::Device(command) => self.backend.send(*command),
                Action::ClearHistory => {
                    self.history.clear();
                    self.latest = None;
                }
            }
        }
    }

    fn pull(&mut self) {
        self.review.poll();
        if self.frozen {
            return;
        }
        self.backend
            .refresh_status(&mut self.status, &mut self.status_revision);
        self.log_changes();
        let recording = self.status.recording.is_some();
        if recording != self.was_recording {
            // A new session directory, or one just finished: Review shows it without Refresh.
            self.was_recording = recording;
            self.review.refresh();
        }
        let requests = self
            .remote
            .as_ref()
            .map(RemoteControl::ui_requests)
            .unwrap_or_default();
        for r in requests {
            match r {
                UiRequest::StartCheck => {
                    self.check.start();
                    self.settings.screen = Screen::Check;
                }
            }
        }
        let (history, latest, check) = (&mut self.history, &mut self.latest, &mut self.check);
        let paused = self.paused.is_some();
        self.backend.drain_frames(|f| {
            check.on_frame(&f);
            if !paused {
                history.push(Frame::from_angles(f.t_s, &f.angles));
            }
            *latest = Some(f);
        });
        if let Some(f) = &self.latest {
            self.latency_ms
                .push(f.arrived.elapsed().as_secs_f64() * 1e3);
        }
    }
}

impl eframe::App for HandmocapApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.pull();
        egui::Panel::top("top").show(ui, |ui| self.top_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        let actions = egui::CentralPanel::default()
            .show(ui, |ui| match self.settings.screen {
                Screen::Connect => connect::connect_ui(self, ui),
                Screen::Setup => setup::setup_ui(self, ui),
                Screen::Live => live::live_ui(self, ui),
                Screen::Check => check::check_ui(self, ui),
                Screen::Assessment => assessment::assessment_ui(self, ui),
                Screen::Review => {
                    review::review_ui(self, ui);
                    Actions::default()
                }
                Screen::Patient => {
                    patient::patient_ui(self, ui);
                    Actions::default()
                }
            })
            .inner;
        self.apply(actions);
        let live = matches!(self.status.connection, Connection::Streaming);
        let busy = self.review.is_busy() || self.patient.is_busy() || self.assessment.is_busy();
        let repaint = if live || self.review.is_playing() || busy {
            std::time::Duration::from_millis(16)
        } else {
            std::time::Duration::from_millis(200)
        };
        ui.ctx().request_repaint_after(repaint);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.options.persist {
            eframe::set_value(storage, SETTINGS_KEY, &self.settings);
        }
    }
}

impl HandmocapApp {
    fn top_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.heading("handmocap");
            ui.separator();
            for s in Screen::ALL {
                let selected = self.settings.screen == s;
                if ui
                    .add(egui::Button::selectable(
                        selected,
                        egui::RichText::new(s.title()).size(16.0),
                    ))
                    .clicked()
                {
                    self.settings.screen = s;
                }
            }
        });
    }

    fn status_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let (text, color) = connection_words(&self.status);
            ui.colored_label(color, text);
            if !self.status.device.is_empty() {
                ui.separator();
                ui.label(&self.status.device);
            }
            ui.separator();
            ui.label(format!("stream {:.1} s", self.status.stream_time_s));
            if let Some(r) = &self.status.recording {
                ui.separator();
                ui.colored_label(
                    egui::Color32::from_rgb(220, 60, 60),
                    format!("REC {:.0} s", r.elapsed_s),
                );
            }
            if let Some(p) = self.latency_ms.p50() {
                ui.separator();
                ui.label(format!("latency {p:.0} ms")).on_hover_text(
                    "From the arrival of a sample's bytes from the base unit to the UI frame \
                         that shows it (median of the last 2 s). The base unit's FIFO and USB \
                         transfer add a few ms before arrival.",
                );
            }
        });
    }
}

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

/// Splits the space into a main area and a right column (a third of the width, 280-460 points) with
/// a line between them; returns a child Ui for each, clipped to its rect.
fn split_right(ui: &mut egui::Ui) -> (egui::Ui, egui::Ui) {
    split_right_by(ui, 0.33, 280.0, 460.0)
}

/// As [`split_right`] with the right column's share of the width and its limits (points).
fn split_right_by(ui: &mut egui::Ui, share: f32, min: f32, max: f32) -> (egui::Ui, egui::Ui) {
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
