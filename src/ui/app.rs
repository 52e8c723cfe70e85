//! The app itself ([`HandmocapApp`]): it only routes. Each frame it pulls from the acquisition
//! service, builds the [`ScreenContext`], calls the current screen's `ui` and applies the
//! [`Actions`] it returns. It never draws a screen's content itself (only the top and status bars).

use std::path::PathBuf;

use handmocap_session::acquisition::{
    Backend, Command, Connection, LiveFrame, RemoteControl, Source, Status, UiRequest,
};
use handmocap_session::device::DeviceKind;
use handmocap_session::device::sim::{Instruction, SimConfig};
use handmocap_session::recording::calibration_store::CalibrationStore;

use super::actions::{Action, Actions};
use super::context::{HandModels, RemoteState, ScreenContext};
use super::history::{Frame, History};
use super::screens::Screens;
use super::{AppOptions, SETTINGS_KEY, Screen, Settings, connect, connection_words, live};

/// The app: the backend, what the screens share and the screens themselves.
pub struct HandmocapApp {
    backend: Backend,
    options: AppOptions,
    pub settings: Settings,
    status: Status,
    /// The revision of `status` as the backend counts them.
    status_revision: u64,
    /// The patient's pseudonym (typed on Setup, recorded by Live and Assessment).
    pseudonym: String,
    hand: HandModels,
    history: History,
    latest: Option<LiveFrame>,
    screens: Screens,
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

/// The settings eframe kept from the last run (when `persist`), with `--remote` on top.
fn starting_settings(cc: &eframe::CreationContext<'_>, options: &AppOptions) -> Settings {
    let mut settings: Settings = if options.persist {
        cc.storage
            .and_then(|s| eframe::get_value(s, SETTINGS_KEY))
            .unwrap_or_default()
    } else {
        Settings::default()
    };
    if let Some(addr) = &options.remote {
        settings.remote = true;
        settings.remote_address.clone_from(addr);
    }
    if let Some(level) = options.sim_realism {
        settings.sim_realism = level;
    }
    settings
}

/// What to connect to at start: the options' source, else a USB base unit, else the simulator.
fn starting_source(options: &AppOptions, settings: &Settings) -> Source {
    if let Some(source) = &options.connect {
        return source.clone();
    }
    let listing = handmocap_session::device::list_devices();
    match listing.devices.iter().find(|d| d.kind == DeviceKind::Usb) {
        Some(d) => Source::Usb {
            serial: d.serial.clone(),
        },
        None => {
            let c = connect::sim_config(settings);
            Source::Sim(SimConfig {
                record_truth: options.sim_truth,
                seed: options.sim_seed.unwrap_or(c.seed),
                ..c
            })
        }
    }
}

/// The acquisition service, told the calibration store first (the connection takes its
/// calibrations instead of the units' flash), then what to connect to and whether to publish on LSL.
fn start_backend(options: &AppOptions, settings: &Settings, source: Source) -> Backend {
    let backend = Backend::start_with(None, options.sim_pacing.clone());
    backend.send(Command::SetCalibrationStore(
        options.calibration_store.clone().map(CalibrationStore::new),
    ));
    backend.send(Command::Connect(source));
    if settings.lsl {
        backend.send(Command::SetLsl(Some(settings.lsl_options())));
    }
    backend
}

impl HandmocapApp {
    pub fn new(cc: &eframe::CreationContext<'_>, options: AppOptions) -> HandmocapApp {
        let settings = starting_settings(cc, &options);
        let has_3d = match &cc.wgpu_render_state {
            Some(rs) => {
                crate::render3d::install(rs);
                true
            }
            None => false,
        };
        let source = starting_source(&options, &settings);
        let screens = Screens::new(&options.sessions_root);
        let backend = start_backend(&options, &settings, source);
        let mut app = HandmocapApp {
            backend,
            options,
            settings,
            status: Status::default(),
            status_revision: 0,
            pseudonym: String::new(),
            hand: HandModels::default(),
            history: History::new(),
            latest: None,
            screens,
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
    pub fn remote_state(&self) -> RemoteState {
        match (&self.remote, &self.remote_error) {
            (_, Some(e)) => Err(e.clone()),
            (Some(r), None) => Ok(Some((r.local_addr(), r.answered()))),
            (None, None) => Ok(None),
        }
    }

    /// Opens the Patient screen on `pseudonym`'s sessions in the store.
    pub fn show_patient(&mut self, pseudonym: &str) {
        self.screens
            .patient
            .show(&self.options.sessions_root, pseudonym);
        self.settings.screen = Screen::Patient;
    }

    /// Whether the Patient screen is still scoring sessions, and its result (for tests).
    pub fn patient_busy(&self) -> bool {
        self.screens.patient.is_busy()
    }

    /// Whether the Patient screen lists incomplete and short sessions too (for tests).
    pub fn patient_shows_all(&self) -> bool {
        self.screens.patient.show_all
    }

    pub fn patient_progress(
        &self,
    ) -> Option<&Result<handmocap_session::assessment::PatientProgress, String>> {
        self.screens.patient.progress()
    }

    /// Sets the patient's pseudonym, as on the Setup screen (for tests).
    pub fn set_pseudonym(&mut self, pseudonym: &str) {
        pseudonym.clone_into(&mut self.pseudonym);
    }

    /// Whether an assessment protocol runs, and its results once scored (for tests).
    pub fn assessment_running(&self) -> bool {
        self.screens.assessment.running()
    }

    pub fn assessment_results(
        &self,
    ) -> Option<&Result<(PathBuf, handmocap_session::assessment::SessionMetrics), String>> {
        self.screens.assessment.results()
    }

    /// Whether the guided attachment check is running (for tests).
    pub fn check_running(&self) -> bool {
        self.screens.check.running()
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
            self.screens.check.on_frame(&f);
            self.history.push(Frame::from_angles(f.t_s, &f.angles));
            self.latest = Some(f);
        }
    }

    /// Starts the guided attachment check (what its Start button does).
    pub fn start_check(&mut self) {
        self.screens.check.restart();
        self.backend
            .send(Command::Instruct(Instruction::AttachmentCheck));
    }

    /// The attachment check's result, once both steps are done and the screen has shown it.
    pub fn check_result(
        &self,
    ) -> Option<&handmocap_session::recording::session::AttachmentCheckResult> {
        self.screens.check.result()
    }

    /// The review screen's loaded session and its length in instants.
    pub fn review_loaded(&self) -> Option<(&std::path::Path, usize)> {
        let review = &self.screens.review;
        review.loaded_dir().map(|d| (d, review.loaded_len()))
    }

    /// Opens a session on the Review screen (what clicking it in the list does).
    pub fn review_open(&mut self, dir: PathBuf) {
        self.screens.review.open(dir);
    }

    /// The session directories Review lists from the store (not the examples).
    pub fn review_listed(&self) -> Vec<PathBuf> {
        self.screens.review.listed()
    }

    /// The Review screen's last message (written file or error).
    pub fn review_message(&self) -> Option<String> {
        self.screens.review.message()
    }

    /// The review timeline's instant, s.
    pub fn review_time_s(&self) -> f64 {
        self.screens.review.time_s()
    }

    /// Moves the review timeline to `t_s`.
    pub fn review_seek(&mut self, t_s: f64) {
        self.screens.review.seek(t_s);
    }

    /// Carries out what a screen asked for: the one place the UI commands the acquisition service.
    fn apply(&mut self, actions: Actions) {
        for action in actions.0 {
            match action {
                Action::Device(command) => {
                    let mut command = *command;
                    if let Command::Connect(Source::Sim(c)) = &mut command {
                        c.record_truth = self.options.sim_truth;
                        if let Some(seed) = self.options.sim_seed {
                            c.seed = seed;
                        }
                    }
                    self.backend.send(command);
                }
                Action::ClearHistory => {
                    self.history.clear();
                    self.latest = None;
                }
                Action::Show(screen) => self.settings.screen = screen,
                Action::Review(dir) => {
                    self.screens.review.open(dir);
                    self.settings.screen = Screen::Review;
                }
                Action::Patient(pseudonym) => self.show_patient(&pseudonym),
                Action::SetRemote => self.set_remote(),
            }
        }
    }

    /// Takes the backend's news: its status, remote control's requests and the live frames.
    fn pull(&mut self) {
        self.screens.review.poll();
        if self.frozen {
            return;
        }
        let connections = self.status.connections;
        self.backend
            .refresh_status(&mut self.status, &mut self.status_revision);
        if self.status.connections != connections {
            // A new connection, or the unit back after a loss: the sensors may sit otherwise now.
            self.screens.check.forget();
        }
        self.log_changes();
        let recording = self.status.recording.is_some();
        if recording != self.was_recording {
            // A new session directory, or one just finished: Review shows it without Refresh.
            self.was_recording = recording;
            self.screens.review.refresh();
        }
        self.take_remote_requests();
        self.drain_frames();
    }

    /// What remote control asks of the UI itself (not of the device).
    fn take_remote_requests(&mut self) {
        let requests = self
            .remote
            .as_ref()
            .map(RemoteControl::ui_requests)
            .unwrap_or_default();
        for r in requests {
            match r {
                UiRequest::StartCheck => {
                    self.screens.check.start();
                    self.backend
                        .send(Command::Instruct(Instruction::AttachmentCheck));
                    self.settings.screen = Screen::Check;
                }
            }
        }
    }

    /// Every live frame feeds the attachment check and (unless Live paused its plots) the history.
    fn drain_frames(&mut self) {
        let (history, latest, check) =
            (&mut self.history, &mut self.latest, &mut self.screens.check);
        let paused = self.screens.live.is_paused();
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

    /// The current screen's content, given what the screens share.
    fn screen_ui(&mut self, ui: &mut egui::Ui) -> Actions {
        let remote = self.remote_state();
        let mut ctx = ScreenContext {
            status: &self.status,
            settings: &mut self.settings,
            sessions_root: &self.options.sessions_root,
            pseudonym: &mut self.pseudonym,
            history: &self.history,
            latest: self.latest.as_ref(),
            hand: &mut self.hand,
            has_3d: self.has_3d,
            remote,
        };
        let screen = ctx.settings.screen;
        self.screens.ui(screen, &mut ctx, ui)
    }

    /// Repaints at 60 Hz while something moves (streaming, playing, a worker), else 5 Hz.
    fn repaint_after(&self) -> std::time::Duration {
        let live = matches!(self.status.connection, Connection::Streaming);
        if live || self.screens.is_moving() {
            std::time::Duration::from_millis(16)
        } else {
            std::time::Duration::from_millis(200)
        }
    }
}

impl eframe::App for HandmocapApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.pull();
        egui::Panel::top("top").show(ui, |ui| self.top_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        let actions = egui::CentralPanel::default()
            .show(ui, |ui| self.screen_ui(ui))
            .inner;
        self.apply(actions);
        ui.ctx().request_repaint_after(self.repaint_after());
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
