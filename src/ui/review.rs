//! Review: open a session (the list of the session store, a folder dialog, or a typed path), offline
//! re-processing with progress on a worker thread, timeline scrub and play, plots and the 3D hand
//! replayed, and export/report buttons. Every file operation runs off the UI thread.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use glam::DVec3;

use super::history::Frame;
use super::live::{angles_grid, hand_view, selected_groups};
use super::plot::{PlotSpec, plot_frames};
use super::{Actions, ScreenContext, big_state, side_frame, split_right};
use crate::render3d::{Camera, HandScene, Hold};
use handmocap_core::anatomy::Segment;
use handmocap_core::kinematics::{HeadingConfidence, JointAngles, KinematicsOptions, reconstruct};
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::export::Format;
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::store::{SessionEntry, list_sessions};

/// Export formats offered, as (button, file name, format, what).
const EXPORTS: [(&str, &str, Format, &str); 5] = [
    (
        "CSV",
        "angles.csv",
        Format::AnglesCsv,
        "joint angles, one column per joint and angle (spreadsheets)",
    ),
    (
        "JSON",
        "angles.json",
        Format::Json,
        "angles with units and metadata (scripts)",
    ),
    (
        "OpenSim .mot",
        "angles.mot",
        Format::Mot,
        "motion file for OpenSim",
    ),
    (
        "C3D",
        "hand.c3d",
        Format::C3d,
        "3D joint positions for biomechanics tools",
    ),
    (
        "BVH",
        "hand.bvh",
        Format::Bvh,
        "animation skeleton (Blender and others)",
    ),
];

/// The rate the Review screen derives a session's angles at, Hz.
const REVIEW_RATE_HZ: f64 = 100.0;

/// A loaded session.
struct Loaded {
    input: DerivedSession,
    frames: Vec<Frame>,
}

/// What a worker thread reports.
enum Done {
    /// The store's sessions (or why it cannot be read) and the examples that ship with the program.
    Sessions(Result<Vec<SessionEntry>, String>, Vec<SessionEntry>),
    Loaded(Box<Result<DerivedSession, String>>),
    Wrote(Result<PathBuf, String>),
    Picked(Option<PathBuf>),
}

/// The Review screen: the session list, the loaded session, the timeline and the workers that read
/// and write files.
pub struct ReviewScreen {
    root: PathBuf,
    sessions: Option<Result<Vec<SessionEntry>, String>>,
    examples: Vec<SessionEntry>,
    /// When the store was last looked at, and its modification time then: a session added or
    /// removed on disk refreshes the list.
    store_checked: Instant,
    store_stamp: Option<std::time::SystemTime>,
    typed_path: String,
    loaded: Option<Loaded>,
    /// Directory being loaded, with progress 0..1 (as f64 bits).
    loading: Option<(PathBuf, Arc<AtomicU64>)>,
    busy: usize,
    worker: Receiver<Done>,
    sender: std::sync::mpsc::Sender<Done>,
    t_s: f64,
    playing: Option<(Instant, f64)>,
    camera: Option<Camera>,
    message: Option<Result<String, String>>,
    /// The file the last export or report wrote, to open it or its folder.
    written: Option<PathBuf>,
}

impl ReviewScreen {
    pub fn new(root: &Path) -> ReviewScreen {
        let (sender, worker) = channel();
        let mut s = ReviewScreen {
            root: root.to_owned(),
            sessions: None,
            examples: Vec::new(),
            store_checked: Instant::now(),
            store_stamp: store_stamp(root),
            typed_path: String::new(),
            loaded: None,
            loading: None,
            busy: 0,
            worker,
            sender,
            t_s: 0.0,
            playing: None,
            written: None,
            camera: None,
            message: None,
        };
        s.refresh();
        s
    }

    pub fn is_playing(&self) -> bool {
        self.playing.is_some()
    }

    pub fn is_busy(&self) -> bool {
        self.busy > 0
    }

    fn spawn(&mut self, job: impl FnOnce() -> Done + Send + 'static) {
        let tx = self.sender.clone();
        self.busy += 1;
        let spawned = std::thread::Builder::new()
            .name("review".into())
            .spawn(move || {
                let _ = tx.send(job());
            });
        if let Err(e) = spawned {
            self.busy -= 1;
            self.message = Some(Err(format!("cannot start a worker thread: {e}")));
        }
    }

    /// The store's session directories in the current list.
    pub fn listed(&self) -> Vec<PathBuf> {
        match &self.sessions {
            Some(Ok(list)) => list.iter().map(|e| e.dir.clone()).collect(),
            _ => Vec::new(),
        }
    }

    /// Reads the session list again (a recording started or ended, the store changed).
    pub fn refresh(&mut self) {
        let root = self.root.clone();
        self.spawn(move || {
            let sessions = match list_sessions(&root) {
                Ok(list) => Ok(list),
                // No store yet: nothing recorded yet, not an error.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
                Err(e) => Err(format!(
                    "The session store {} cannot be read ({e}). Choose another folder with \
                     Open folder…, or set HANDMOCAP_SESSIONS.",
                    root.display()
                )),
            };
            let examples = list_sessions(&examples_dir())
                .unwrap_or_default()
                .into_iter()
                .filter(|e| {
                    e.dir
                        .file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with("example"))
                        && !e.dir.starts_with(&root)
                })
                .collect();
            Done::Sessions(sessions, examples)
        });
    }

    /// Starts loading (and offline re-processing) a session. An example that ships with the
    /// program is copied into the store first (once), so that what is written for it (exports, a
    /// report) goes there and the program's own files stay as shipped.
    pub fn open(&mut self, dir: PathBuf) {
        let progress = Arc::new(AtomicU64::new(0f64.to_bits()));
        self.loading = Some((dir.clone(), progress.clone()));
        let root = self.root.clone();
        self.spawn(move || {
            let p = progress;
            let dir = match into_store(&dir, &root) {
                Ok(d) => d,
                Err(e) => return Done::Loaded(Box::new(Err(e))),
            };
            let result = DerivedSession::load(
                &dir,
                ReprocessMode::Offline,
                REVIEW_RATE_HZ,
                &KinematicsOptions::default(),
                &move |x| p.store(x.to_bits(), Ordering::Relaxed),
            )
            .map_err(|e| format!("cannot open {}: {e}", dir.display()));
            Done::Loaded(Box::new(result))
        });
    }

    /// Takes what the workers finished, and every 2 s whether the store changed on disk.
    pub fn poll(&mut self) {
        if self.store_checked.elapsed() >= Duration::from_secs(2) {
            self.store_checked = Instant::now();
            let stamp = store_stamp(&self.root);
            if stamp != self.store_stamp {
                self.store_stamp = stamp;
                self.refresh();
            }
        }
        while let Ok(done) = self.worker.try_recv() {
            self.busy = self.busy.saturating_sub(1);
            match done {
                Done::Sessions(s, examples) => {
                    self.sessions = Some(s);
                    self.examples = examples;
                }
                Done::Loaded(result) => {
                    self.loading = None;
                    match *result {
                        Ok(input) => {
                            let frames = input
                                .series
                                .t_s
                                .iter()
                                .zip(&input.series.angles)
                                .map(|(t, a)| Frame::from_angles(*t, a))
                                .collect();
                            self.message = input
                                .series
                                .damage
                                .as_ref()
                                .map(|d| Err(format!("{d}; showing the data before it")));
                            self.loaded = Some(Loaded { input, frames });
                            self.written = None;
                            self.t_s = 0.0;
                            self.playing = None;
                            self.camera = None;
                        }
                        Err(e) => self.message = Some(Err(e)),
                    }
                }
                Done::Wrote(r) => {
                    self.written = r.as_ref().ok().cloned();
                    self.message = Some(r.map(|p| format!("written: {}", p.display())));
                }
                Done::Picked(Some(dir)) => self.open(dir),
                Done::Picked(None) => {}
            }
        }
    }

    fn export(&mut self, index: usize) {
        let Some(l) = &self.loaded else {
            return;
        };
        let input = l.input.clone();
        let (_, file, format, _) = EXPORTS[index];
        let path = input.dir.join("exports").join(file);
        self.spawn(move || {
            let r = handmocap_session::export::write(format, &input, &path);
            Done::Wrote(r.map(|()| path.clone()).map_err(|e| e.to_string()))
        });
    }

    fn report(&mut self) {
        let Some(l) = &self.loaded else {
            return;
        };
        let dir = l.input.dir.clone();
        let out = dir.join("exports").join("report.pdf");
        self.spawn(move || {
            let r = handmocap_session::report::generate_with_hands(
                &dir,
                None,
                &out,
                &handmocap_session::report::ReportOptions::default(),
                &crate::pictures::report_pictures,
            );
            Done::Wrote(r.map(|_| out.clone()).map_err(|e| e.to_string()))
        });
    }

    fn pick_folder(&mut self) {
        let start = self.root.clone();
        self.spawn(move || {
            Done::Picked(
                rfd::FileDialog::new()
                    .set_title("Open a handmocap session folder")
                    .set_directory(start)
                    .pick_folder(),
            )
        });
    }

    /// The loaded session's directory, if any.
    pub fn loaded_dir(&self) -> Option<&Path> {
        self.loaded.as_ref().map(|l| l.input.dir.as_path())
    }

    /// Instants in the loaded session.
    pub fn loaded_len(&self) -> usize {
        self.loaded.as_ref().map_or(0, |l| l.frames.len())
    }

    /// The last message (written file or error).
    pub fn message(&self) -> Option<String> {
        self.message.as_ref().map(|m| match m {
            Ok(t) | Err(t) => t.clone(),
        })
    }

    /// Moves the timeline to `t_s`.
    /// The timeline's instant, s.
    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    pub fn seek(&mut self, t_s: f64) {
        self.t_s = t_s;
    }
}

impl ReviewScreen {
    pub fn ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) -> Actions {
        let mut out = Actions::default();
        self.poll();
        egui::Panel::left("review_sessions")
            .frame(side_frame())
            .default_size(300.0)
            .resizable(true)
            .show(ui, |ui| self.sessions_panel(ui));
        if self.loaded.is_none() {
            egui::CentralPanel::default().show(ui, |ui| self.nothing_loaded(ui));
            return out;
        }
        let duration = self.play();
        let Some(shown) = self.at_instant(ctx.settings.hand_view.hold) else {
            return out;
        };
        egui::CentralPanel::default().show(ui, |ui| {
            let (mut main, mut side) = split_right(ui);
            self.session_ui(ctx, &mut main, duration, &mut out);
            self.hand_ui(ctx, &mut side, shown);
        });
        out
    }

    /// No session yet: the one being re-processed with its progress, or where to open one.
    fn nothing_loaded(&self, ui: &mut egui::Ui) {
        if let Some((dir, p)) = &self.loading {
            ui.label(format!("Re-processing {}…", dir.display()));
            loading_bar(ui, p);
        } else {
            ui.label("Open a session on the left.");
        }
        message(ui, &self.message);
    }

    /// Moves the timeline on while playing (stopping at the end); the session's duration, s.
    fn play(&mut self) -> f64 {
        let duration = self
            .loaded
            .as_ref()
            .and_then(|l| l.frames.last())
            .map_or(0.0, |f| f.t_s);
        if let Some((since, from)) = self.playing {
            self.t_s = from + since.elapsed().as_secs_f64();
            if self.t_s >= duration {
                self.t_s = duration;
                self.playing = None;
            }
        }
        duration
    }

    /// The hand, the angles and the headings at the timeline's instant.
    fn at_instant(&self, hold: Hold) -> Option<Shown> {
        let loaded = self.loaded.as_ref()?;
        let series = &loaded.input.series;
        let n = loaded.frames.len();
        let k = ((self.t_s * series.rate_hz).round().max(0.0) as usize).min(n.saturating_sub(1));
        let scene = series.world_from_segment.get(k).and_then(|segs| {
            let hand = segs[Segment::Hand]?;
            let angles = series.angles.get(k)?;
            let model = &series.model;
            let q = crate::render3d::held_hand(hold, model.side, hand, angles);
            let r = reconstruct(model, q, angles, DVec3::ZERO);
            Some(HandScene::from_reconstruction(model, &r))
        });
        Some(Shown {
            scene,
            angles: series.angles.get(k).cloned(),
            heading: series.heading.get(k).cloned(),
        })
    }

    /// The session's title, the way to its patient, the timeline, the buttons and the plots.
    fn session_ui(
        &mut self,
        ctx: &ScreenContext<'_>,
        ui: &mut egui::Ui,
        duration: f64,
        out: &mut Actions,
    ) {
        if let Some(loaded) = &self.loaded {
            title(ui, &loaded.input.meta, out);
        }
        ui.horizontal(|ui| self.timeline(ui, duration));
        ui.horizontal_wrapped(|ui| self.file_buttons(ui));
        if let Some((_, p)) = &self.loading {
            loading_bar(ui, p);
        }
        message(ui, &self.message);
        self.open_written(ui);
        self.plots(ctx, ui, duration);
    }

    /// Play or Pause, and the time slider.
    fn timeline(&mut self, ui: &mut egui::Ui, duration: f64) {
        let label = if self.playing.is_some() {
            "Pause"
        } else {
            "Play"
        };
        if ui.button(label).clicked() {
            self.playing = match self.playing {
                Some(_) => None,
                None => {
                    if self.t_s >= duration {
                        self.t_s = 0.0;
                    }
                    Some((Instant::now(), self.t_s))
                }
            };
        }
        let slider = ui.add(
            egui::Slider::new(&mut self.t_s, 0.0..=duration.max(0.01))
                .text("time (s)")
                .fixed_decimals(2),
        );
        // Only the user's hand on the slider stops playback: the slider itself rounds the value
        // it shows (two decimals), which egui also reports as a change.
        let by_hand = slider.dragged() || slider.clicked() || slider.has_focus();
        if slider.changed() && by_hand {
            self.playing = None;
        }
    }

    /// The exports, the report and Re-process.
    fn file_buttons(&mut self, ui: &mut egui::Ui) {
        for (i, (name, _, _, what)) in EXPORTS.iter().enumerate() {
            if ui
                .button(format!("Export {name}"))
                .on_hover_text(*what)
                .clicked()
            {
                self.export(i);
            }
        }
        if ui.button("Report (PDF)").clicked() {
            self.report();
        }
        if ui
            .button("Re-process")
            .on_hover_text("Run the offline sensor fusion and kinematics again")
            .clicked()
            && let Some(dir) = self.loaded_dir().map(Path::to_owned)
        {
            self.open(dir);
        }
    }

    /// The side column: the 3D hand and the angles at the instant.
    fn hand_ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, shown: Shown) {
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.heading("Hand");
            match shown.scene {
                Some(s) => {
                    let _ = hand_view(
                        ui,
                        "review",
                        s,
                        &mut self.camera,
                        &mut ctx.settings.hand_view,
                        ctx.has_3d,
                    );
                }
                None => {
                    ui.label("No hand pose at this instant.");
                }
            }
            if let Some(a) = &shown.angles {
                angles_grid(ui, "review_values", a, shown.heading.as_ref());
            }
        });
    }

    /// The selected joints' plots over the whole session, with the timeline's cursor.
    fn plots(&self, ctx: &ScreenContext<'_>, ui: &mut egui::Ui, duration: f64) {
        let Some(loaded) = &self.loaded else {
            return;
        };
        let selected = selected_groups(&ctx.settings.joints);
        if selected.is_empty() {
            ui.label("Select joints on the Live screen to plot them.");
            return;
        }
        let h = ((ui.available_height() - 8.0 * selected.len() as f32) / selected.len() as f32)
            .max(80.0);
        let width_px = ui.available_width().max(100.0) as usize;
        let frames: Vec<&Frame> = loaded.frames.iter().collect();
        let markers = loaded.input.meta.notes();
        for (name, joints) in selected {
            let id = format!("review_{name}");
            let spec = PlotSpec {
                id: &id,
                name,
                joints: &joints,
                dof: ctx.settings.dof,
                x_s: [0.0, duration.max(0.01)],
                cursor_s: Some(self.t_s),
                markers: &markers,
                height: h,
                width_px,
            };
            plot_frames(ui, &frames, spec);
        }
    }
}

/// What the loaded session shows at the timeline's instant.
struct Shown {
    scene: Option<HandScene>,
    angles: Option<JointAngles>,
    heading: Option<HeadingConfidence>,
}

/// Who, what and when the session is, its attachment check, and the way to the patient's sessions.
fn title(ui: &mut egui::Ui, meta: &SessionMeta, out: &mut Actions) {
    ui.horizontal(|ui| {
        big_state(
            ui,
            format!(
                "{} · {} · {}",
                meta.patient_pseudonym.as_deref().unwrap_or("no pseudonym"),
                meta.task.as_deref().unwrap_or("no task"),
                meta.created_utc
            ),
            ui.visuals().text_color(),
        );
    });
    if let Some(c) = &meta.attachment_check {
        ui.label(format!("Attachment check: {}", c.verdict));
    }
    if let Some(who) = meta
        .patient_pseudonym
        .as_deref()
        .filter(|p| !p.trim().is_empty())
        && ui
            .button(format!("All sessions of {who}"))
            .on_hover_text("The Patient screen: TAM per finger and ranges over the sessions")
            .clicked()
    {
        out.patient(who.to_owned());
    }
}

/// The re-processing's progress (0..1 as f64 bits, written by the loader).
fn loading_bar(ui: &mut egui::Ui, progress: &AtomicU64) {
    ui.add(
        egui::ProgressBar::new(f64::from_bits(progress.load(Ordering::Relaxed)) as f32)
            .show_percentage(),
    );
}

/// Opens `path` with the desktop's program for it (a PDF viewer, a spreadsheet, a file manager).
fn open_with_desktop(path: &Path) -> Result<(), String> {
    let program = if cfg!(target_os = "macos") {
        "open"
    } else if cfg!(windows) {
        "explorer"
    } else {
        "xdg-open"
    };
    std::process::Command::new(program)
        .arg(path)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map(|_| ())
        .map_err(|e| {
            format!(
                "cannot open {} ({program}: {}); open it from the file manager",
                path.display(),
                handmocap_session::words::io_words(&e)
            )
        })
}

impl ReviewScreen {
    /// "Open report" (or the exported file) and "Open folder" after a file was written.
    fn open_written(&mut self, ui: &mut egui::Ui) {
        let Some(path) = self.written.clone() else {
            return;
        };
        let is_report = path.extension().is_some_and(|e| e == "pdf");
        ui.horizontal(|ui| {
            let file = if is_report {
                "Open report"
            } else {
                "Open file"
            };
            let mut opened = None;
            if ui.button(file).clicked() {
                opened = Some(open_with_desktop(&path));
            }
            if ui.button("Open folder").clicked()
                && let Some(folder) = path.parent()
            {
                opened = Some(open_with_desktop(folder));
            }
            if let Some(Err(e)) = opened {
                self.message = Some(Err(e));
            }
        });
    }
}

fn message(ui: &mut egui::Ui, m: &Option<Result<String, String>>) {
    match m {
        Some(Ok(t)) => {
            ui.colored_label(egui::Color32::from_rgb(60, 170, 90), t);
        }
        Some(Err(e)) => {
            ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
        }
        None => {}
    }
}

impl ReviewScreen {
    /// The session list (the store's, then the examples), Refresh, Open folder… and a typed path.
    fn sessions_panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("Sessions");
        ui.horizontal(|ui| {
            if ui.button("Refresh").clicked() {
                self.refresh();
            }
            if ui
                .button("Open folder…")
                .on_hover_text("Pick a session folder with the system's file dialog")
                .clicked()
            {
                self.pick_folder();
            }
        });
        ui.horizontal(|ui| {
            ui.add(
                egui::TextEdit::singleline(&mut self.typed_path)
                    .hint_text("or type a session path")
                    .desired_width(200.0),
            )
            .accessible_name("Session path");
            if ui.button("Open").clicked() && !self.typed_path.trim().is_empty() {
                let p = PathBuf::from(self.typed_path.trim());
                self.open(p);
            }
        });
        let root_name = self.root.file_name().map_or_else(
            || self.root.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        ui.weak(format!("Session store: {root_name}"))
            .on_hover_text(self.root.display().to_string());
        ui.separator();
        let mut open = None;
        egui::ScrollArea::vertical().show(ui, |ui| match &self.sessions {
            None => {
                ui.label("Reading the session list…");
            }
            Some(Err(e)) => {
                ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
                open = session_buttons(ui, self, &self.examples, true);
            }
            Some(Ok(list)) => {
                if list.is_empty() {
                    ui.label(format!(
                        "No sessions yet in {}. Record one on the Live screen, or open a folder.",
                        self.root.display()
                    ));
                }
                open = session_buttons(ui, self, list, false);
                if let Some(d) = session_buttons(ui, self, &self.examples, true) {
                    open = Some(d);
                }
            }
        });
        if let Some(d) = open {
            self.open(d);
        }
    }
}

/// The store directory's modification time (a session directory added or removed changes it).
fn store_stamp(root: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(root).and_then(|m| m.modified()).ok()
}

/// Where the examples that ship with the program are: the source tree's `sessions/`.
fn examples_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions")
}

/// The session to open for `dir`: itself, or for a shipped example outside the store `root` its
/// copy in the store (made now if there is none: the example's files, not what was written for
/// it).
fn into_store(dir: &Path, root: &Path) -> Result<PathBuf, String> {
    let examples = examples_dir();
    let Some(name) = dir.file_name().filter(|_| dir.starts_with(&examples)) else {
        return Ok(dir.to_owned());
    };
    if root.starts_with(&examples) {
        return Ok(dir.to_owned());
    }
    let copy = root.join(name);
    if copy.join("session.json").is_file() {
        return Ok(copy);
    }
    let failed = |e: std::io::Error| {
        format!(
            "cannot copy the example {} into the session store {} ({e}); choose another \
             store with Open folder…",
            dir.display(),
            root.display()
        )
    };
    std::fs::create_dir_all(&copy).map_err(failed)?;
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(failed)? {
        let path = entry.map_err(failed)?.path();
        if path.is_file() {
            files.push(path);
        }
    }
    // `session.json` last: a copy that has it is whole.
    files.sort_by_key(|p| p.file_name().is_some_and(|n| n == "session.json"));
    for path in files {
        if let Some(file) = path.file_name() {
            std::fs::copy(&path, copy.join(file)).map_err(failed)?;
        }
    }
    Ok(copy)
}

/// A button per session (examples under their own heading); the one clicked.
fn session_buttons(
    ui: &mut egui::Ui,
    review: &ReviewScreen,
    list: &[SessionEntry],
    examples: bool,
) -> Option<PathBuf> {
    let mut open = None;
    if examples && !list.is_empty() {
        ui.add_space(6.0);
        ui.weak("Examples");
    }
    for s in list {
        let name = s.dir.file_name().map_or_else(
            || s.dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        match &s.meta {
            Ok(m) => {
                let text = format!(
                    "{}\n{} · {} · {:.0} s",
                    name,
                    m.patient_pseudonym.as_deref().unwrap_or("—"),
                    m.task.as_deref().unwrap_or("—"),
                    m.duration_s.unwrap_or(0.0)
                );
                let selected = review.loaded_dir() == Some(s.dir.as_path());
                if ui.add(egui::Button::selectable(selected, text)).clicked() {
                    open = Some(s.dir.clone());
                }
            }
            Err(e) => {
                ui.colored_label(egui::Color32::from_rgb(220, 70, 60), format!("{name}: {e}"));
            }
        }
    }
    open
}
