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
use super::live::{angles_grid, hand_view, joint_groups};
use super::{HandmocapApp, big_state, side_frame, split_right};
use crate::render3d::{Camera, HandScene};
use handmocap_core::anatomy::{Joint, Segment};
use handmocap_core::kinematics::{KinematicsOptions, reconstruct};
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::export::Format;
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

pub struct ReviewState {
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
    pub t_s: f64,
    playing: Option<(Instant, f64)>,
    camera: Option<Camera>,
    pub message: Option<Result<String, String>>,
}

impl ReviewState {
    pub fn new(root: &Path) -> ReviewState {
        let (sender, worker) = channel();
        let mut s = ReviewState {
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

    /// Starts loading (and offline re-processing) a session.
    pub fn open(&mut self, dir: PathBuf) {
        let progress = Arc::new(AtomicU64::new(0f64.to_bits()));
        self.loading = Some((dir.clone(), progress.clone()));
        self.spawn(move || {
            let p = progress;
            let result = DerivedSession::load(
                &dir,
                ReprocessMode::Offline,
                100.0,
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
                            self.t_s = 0.0;
                            self.playing = None;
                            self.camera = None;
                        }
                        Err(e) => self.message = Some(Err(e)),
                    }
                }
                Done::Wrote(r) => {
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
}

pub fn review_ui(app: &mut HandmocapApp, ui: &mut egui::Ui) {
    app.review.poll();
    egui::Panel::left("review_sessions")
        .frame(side_frame())
        .default_size(300.0)
        .resizable(true)
        .show(ui, |ui| sessions_panel(app, ui));
    let Some(loaded) = &app.review.loaded else {
        egui::CentralPanel::default().show(ui, |ui| {
            if let Some((dir, p)) = &app.review.loading {
                ui.label(format!("Re-processing {}…", dir.display()));
                ui.add(
                    egui::ProgressBar::new(f64::from_bits(p.load(Ordering::Relaxed)) as f32)
                        .show_percentage(),
                );
            } else {
                ui.label("Open a session on the left.");
            }
            message(ui, &app.review.message);
        });
        return;
    };
    let duration = loaded.frames.last().map_or(0.0, |f| f.t_s);
    let n = loaded.frames.len();
    let rate = loaded.input.series.rate_hz;
    if let Some((since, from)) = app.review.playing {
        app.review.t_s = from + since.elapsed().as_secs_f64();
        if app.review.t_s >= duration {
            app.review.t_s = duration;
            app.review.playing = None;
        }
    }
    let k = ((app.review.t_s * rate).round().max(0.0) as usize).min(n.saturating_sub(1));
    let meta = loaded.input.meta.clone();
    let scene = loaded
        .input
        .series
        .world_from_segment
        .get(k)
        .and_then(|segs| {
            let hand = segs[Segment::Hand]?;
            let angles = loaded.input.series.angles.get(k)?;
            let model = &loaded.input.series.model;
            let q =
                crate::render3d::held_hand(app.settings.hand_view.hold, model.side, hand, angles);
            let r = reconstruct(model, q, angles, DVec3::ZERO);
            Some(HandScene::from_reconstruction(model, &r))
        });
    let angles = loaded.input.series.angles.get(k).cloned();
    let heading = loaded.input.series.heading.get(k).cloned();
    let has_3d = app.has_3d;
    let mut open_patient: Option<String> = None;
    egui::CentralPanel::default().show(ui, |ui| {
        let (mut main, mut side) = split_right(ui);
        {
            let ui = &mut main;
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
                    .on_hover_text(
                        "The Patient screen: TAM per finger and ranges over the sessions",
                    )
                    .clicked()
            {
                open_patient = Some(who.to_owned());
            }
            ui.horizontal(|ui| {
                let label = if app.review.playing.is_some() {
                    "Pause"
                } else {
                    "Play"
                };
                if ui.button(label).clicked() {
                    app.review.playing = match app.review.playing {
                        Some(_) => None,
                        None => {
                            if app.review.t_s >= duration {
                                app.review.t_s = 0.0;
                            }
                            Some((Instant::now(), app.review.t_s))
                        }
                    };
                }
                let slider = ui.add(
                    egui::Slider::new(&mut app.review.t_s, 0.0..=duration.max(0.01))
                        .text("time (s)")
                        .fixed_decimals(2),
                );
                if slider.changed() {
                    app.review.playing = None;
                }
            });
            ui.horizontal_wrapped(|ui| {
                for (i, (name, _, _, what)) in EXPORTS.iter().enumerate() {
                    if ui
                        .button(format!("Export {name}"))
                        .on_hover_text(*what)
                        .clicked()
                    {
                        app.review.export(i);
                    }
                }
                if ui.button("Report (PDF)").clicked() {
                    app.review.report();
                }
                if ui
                    .button("Re-process")
                    .on_hover_text("Run the offline sensor fusion and kinematics again")
                    .clicked()
                    && let Some(dir) = app.review.loaded_dir().map(Path::to_owned)
                {
                    app.review.open(dir);
                }
            });
            if let Some((_, p)) = &app.review.loading {
                ui.add(
                    egui::ProgressBar::new(f64::from_bits(p.load(Ordering::Relaxed)) as f32)
                        .show_percentage(),
                );
            }
            message(ui, &app.review.message);
            review_plots(app, ui, duration);
        }
        let ui = &mut side;
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.heading("Hand");
            match scene {
                Some(s) => {
                    let _ = hand_view(
                        ui,
                        "review",
                        s,
                        &mut app.review.camera,
                        &mut app.settings.hand_view,
                        has_3d,
                    );
                }
                None => {
                    ui.label("No hand pose at this instant.");
                }
            }
            if let Some(a) = &angles {
                angles_grid(ui, "review_values", a, heading.as_ref());
            }
        });
    });
    if let Some(who) = open_patient {
        app.show_patient(&who);
    }
}

fn review_plots(app: &HandmocapApp, ui: &mut egui::Ui, duration: f64) {
    let Some(loaded) = &app.review.loaded else {
        return;
    };
    let selected: Vec<(&str, Vec<Joint>)> = joint_groups()
        .into_iter()
        .map(|(n, js)| {
            (
                n,
                js.into_iter()
                    .filter(|j| app.settings.joints.contains(&j.name()))
                    .collect::<Vec<_>>(),
            )
        })
        .filter(|(_, js)| !js.is_empty())
        .collect();
    if selected.is_empty() {
        ui.label("Select joints on the Live screen to plot them.");
        return;
    }
    let h =
        ((ui.available_height() - 8.0 * selected.len() as f32) / selected.len() as f32).max(80.0);
    let width_px = ui.available_width().max(100.0) as usize;
    let frames: Vec<&Frame> = loaded.frames.iter().collect();
    for (name, joints) in selected {
        super::live::plot_frames(
            ui,
            &frames,
            &format!("review_{name}"),
            name,
            &joints,
            app.settings.dof,
            [0.0, duration.max(0.01)],
            Some(app.review.t_s),
            h,
            width_px,
        );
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

fn sessions_panel(app: &mut HandmocapApp, ui: &mut egui::Ui) {
    ui.heading("Sessions");
    ui.horizontal(|ui| {
        if ui.button("Refresh").clicked() {
            app.review.refresh();
        }
        if ui
            .button("Open folder…")
            .on_hover_text("Pick a session folder with the system's file dialog")
            .clicked()
        {
            app.review.pick_folder();
        }
    });
    ui.horizontal(|ui| {
        ui.add(
            egui::TextEdit::singleline(&mut app.review.typed_path)
                .hint_text("or type a session path")
                .desired_width(200.0),
        )
        .accessible_name("Session path");
        if ui.button("Open").clicked() && !app.review.typed_path.trim().is_empty() {
            let p = PathBuf::from(app.review.typed_path.trim());
            app.review.open(p);
        }
    });
    let root_name = app.review.root.file_name().map_or_else(
        || app.review.root.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    ui.weak(format!("Session store: {root_name}"))
        .on_hover_text(app.review.root.display().to_string());
    ui.separator();
    let mut open = None;
    egui::ScrollArea::vertical().show(ui, |ui| match &app.review.sessions {
        None => {
            ui.label("Reading the session list…");
        }
        Some(Err(e)) => {
            ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
            open = session_buttons(ui, &app.review, &app.review.examples, true);
        }
        Some(Ok(list)) => {
            if list.is_empty() {
                ui.label(format!(
                    "No sessions yet in {}. Record one on the Live screen, or open a folder.",
                    app.review.root.display()
                ));
            }
            open = session_buttons(ui, &app.review, list, false);
            if let Some(d) = session_buttons(ui, &app.review, &app.review.examples, true) {
                open = Some(d);
            }
        }
    });
    if let Some(d) = open {
        app.review.open(d);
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

/// A button per session (examples under their own heading); the one clicked.
fn session_buttons(
    ui: &mut egui::Ui,
    review: &ReviewState,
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
