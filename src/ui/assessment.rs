//! The Assessment screen: runs a protocol (docs/ASSESSMENT.md) task by task while recording. The
//! current task in big words with a picture of its pose (the 3D hand posed as the task asks), a
//! progress bar for the task and for the protocol, the repetitions seen, the live plot of the
//! joints it assesses, and Next / Redo / Skip. Each task's start and end go into the recording as
//! typed markers; when the protocol ends the session is scored and the results shown.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError};

use glam::DVec3;

use super::history::History;
use super::live::hand_view;
use super::plot::{PlotSpec, dof_title, plot_frames};
use super::{Actions, ScreenContext, big_state};
use crate::render3d::{Camera, HandScene, palm_down};
use handmocap_core::anatomy::{Finger, Joint, JointDof, PerJoint};
use handmocap_core::assessment::protocol::{
    Protocol, Task, parse_angle_name, shipped_all, shipped_ref,
};
use handmocap_core::kinematics::{JointAngles, reconstruct};
use handmocap_session::acquisition::{Command, Connection, Status};
use handmocap_session::assessment::{STOPPED_LABEL, SessionMetrics, score_session};
use handmocap_session::device::sim::Instruction;
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::session::TaskEdge;

/// A protocol being run.
#[derive(Debug)]
struct Run {
    protocol: Protocol,
    tasks: Vec<Task>,
    index: usize,
    /// Recording time the current task started at (`None`: waiting for the recording to start).
    started_s: Option<f64>,
    /// The last task ended and the recording was asked to stop.
    finished: bool,
    /// Recording time since which the current task's repetitions are all seen and the hand is
    /// back: the task ends by itself [`SETTLE_S`] later.
    done_since: Option<f64>,
    /// A question asked before going on (Next with fewer repetitions seen than asked, Skip with
    /// none seen).
    asking: Option<Ask>,
}

/// What the screen asks before it goes on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ask {
    /// Next on a task in which fewer repetitions than asked were seen, before the screen says
    /// they fall short.
    Next,
    /// Skip on a task in which no repetition was seen.
    Skip,
}

/// Seconds after a task's start in which Next and Skip do nothing: a click meant for the task
/// before (a double click, a late click) cannot end the new one.
pub const MIN_TASK_S: f64 = 1.5;
/// Seconds the hand rests after the last repetition before the task ends by itself.
pub const SETTLE_S: f64 = 1.0;

/// The Assessment screen: the protocol chosen, the run, its scoring and the pose view's camera.
#[derive(Debug)]
pub struct AssessmentScreen {
    pub protocol_id: String,
    run: Option<Run>,
    scoring: Option<Receiver<Result<(PathBuf, SessionMetrics), String>>>,
    results: Option<Result<(PathBuf, SessionMetrics), String>>,
    camera: Option<Camera>,
}

impl Default for AssessmentScreen {
    fn default() -> Self {
        AssessmentScreen {
            protocol_id: "arom".into(),
            run: None,
            scoring: None,
            results: None,
            camera: None,
        }
    }
}

impl AssessmentScreen {
    /// Whether a protocol runs (for tests).
    pub fn running(&self) -> bool {
        self.run.is_some()
    }

    /// The scores shown when the protocol ended (for tests).
    pub fn results(&self) -> Option<&Result<(PathBuf, SessionMetrics), String>> {
        self.results.as_ref()
    }

    pub fn is_busy(&self) -> bool {
        self.scoring.is_some()
    }

    fn poll(&mut self) {
        if let Some(rx) = &self.scoring {
            match rx.try_recv() {
                Ok(r) => {
                    self.results = Some(r);
                    self.scoring = None;
                }
                Err(TryRecvError::Empty) => {}
                Err(TryRecvError::Disconnected) => {
                    self.results = Some(Err("scoring the assessment stopped unexpectedly".into()));
                    self.scoring = None;
                }
            }
        }
    }

    /// Scores the saved session on a worker thread.
    fn score(&mut self, dir: PathBuf) {
        let (tx, rx) = std::sync::mpsc::channel();
        let spawned = std::thread::Builder::new()
            .name("assessment-scores".into())
            .spawn(move || {
                let r = score_session(&dir)
                    .map(|(_, m)| (dir.clone(), m))
                    .map_err(|e| format!("cannot score {}: {e}", dir.display()));
                let _ = tx.send(r);
            });
        match spawned {
            Ok(_) => self.scoring = Some(rx),
            Err(e) => self.results = Some(Err(format!("cannot start a worker thread: {e}"))),
        }
    }
}

/// How a task ended, as its end marker says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ending {
    /// Ran to its end (or it is a start marker).
    Ran,
    Skipped,
    /// Cut short by Stop assessment.
    Stopped,
}

fn task_marker(task: &Task, edge: TaskEdge, ending: Ending) -> Command {
    Command::TaskMarker {
        id: task.id.clone(),
        name: match ending {
            Ending::Ran => task.name.clone(),
            Ending::Skipped => format!(
                "{}{}",
                task.name,
                handmocap_session::assessment::SKIPPED_LABEL
            ),
            Ending::Stopped => format!("{}{STOPPED_LABEL}", task.name),
        },
        edge,
    }
}

/// The task's start: its marker, and the instruction to the patient (a simulated one plays it).
fn start_task(task: &Task, out: &mut Actions) {
    out.device(task_marker(task, TaskEdge::Start, Ending::Ran));
    out.device(Command::Instruct(Instruction::Task(task.id.clone())));
}

/// The hand posed as the task's first pose asks, palm down, fingers away from the viewer.
fn target_angles(task: &Task) -> JointAngles {
    let mut rad = PerJoint::splat(Some([0.0; 3]));
    if let Some(pose) = task.poses.first() {
        for (name, deg) in pose {
            if let Some((j, d)) = parse_angle_name(name)
                && let Some(a) = rad[j].as_mut()
            {
                a[d as usize] = deg.to_radians();
            }
        }
    }
    JointAngles { rad }
}

/// The angles a task moves (see `Task::moved_angles`), with the degree of freedom as an index.
fn moved_angles(task: &Task) -> Vec<(Joint, usize, f64)> {
    task.moved_angles()
        .into_iter()
        .map(|(j, d, sign)| (j, d as usize, sign))
        .collect()
}

/// The smallest swing (°) of the moved angles' mean that counts as a movement at all.
const SMALLEST_SWING_DEG: f64 = 5.0;

/// The repetitions seen so far: rising crossings of the middle of the moved angles' signed mean
/// since the task started; and whether the hand is in one now (past the middle, not yet back).
fn repetitions(history: &History, since_s: f64, moved: &[(Joint, usize, f64)]) -> (usize, bool) {
    let values: Vec<f64> = history
        .frames()
        .filter(|f| f.t_s >= since_s)
        .filter_map(|f| {
            let v: Vec<f64> = moved
                .iter()
                .map(|(j, d, sign)| sign * f64::from(f.deg[*j][*d]))
                .collect();
            (!v.is_empty() && v.iter().all(|x| x.is_finite()))
                .then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect();
    let (lo, hi) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    if values.is_empty() || hi - lo <= SMALLEST_SWING_DEG {
        return (0, false);
    }
    let (up, down) = (lo + 0.6 * (hi - lo), lo + 0.4 * (hi - lo));
    let mut high = false;
    let mut count = 0;
    for v in values {
        if !high && v > up {
            high = true;
            count += 1;
        } else if high && v < down {
            high = false;
        }
    }
    (count, high)
}

impl AssessmentScreen {
    pub fn ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) -> Actions {
        let mut out = Actions::default();
        self.poll();
        let status = ctx.status;
        self.follow_recording(status, &mut out);
        let Some(run) = &self.run else {
            self.idle_ui(ctx, ui, &mut out);
            return out;
        };
        let now = RunNow::of(run, status, ctx.history);
        let advanced = self.follow_task(&now, &mut out);
        let Some(run) = &self.run else {
            return out;
        };
        // The repetitions are counted over the history once a frame, again only for a new task.
        let now = if advanced {
            RunNow::of(run, status, ctx.history)
        } else {
            now
        };
        progress_line(ui, run, &now);
        if run.finished {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("Saving the recording…");
            });
            return out;
        }
        let (mut main, mut side) = super::split_right(ui);
        self.task_ui(ctx, &mut main, &now, &mut out);
        self.pose_ui(ctx, &mut side, &now.task);
        out
    }

    /// The recording runs: the first task starts with it; after the last, its saved folder is
    /// scored.
    fn follow_recording(&mut self, status: &Status, out: &mut Actions) {
        let Some(run) = &mut self.run else {
            return;
        };
        match (&status.recording, run.started_s, run.finished) {
            (Some(r), None, false) => {
                run.started_s = Some(r.elapsed_s);
                start_task(&run.tasks[run.index], out);
            }
            (None, _, true) => {
                if let Some(Ok(dir)) = &status.saved {
                    let dir = dir.clone();
                    self.run = None;
                    self.score(dir);
                } else if let Some(Err(e)) = &status.saved {
                    self.results = Some(Err(e.clone()));
                    self.run = None;
                }
            }
            (None, Some(_), false) => {
                // The recording ended under the run (the unit went away, the disk filled up).
                self.results = Some(Err(
                    "The recording stopped before the assessment ended; the part recorded is saved \
                     and marked incomplete."
                        .into(),
                ));
                self.run = None;
            }
            _ => {}
        }
    }

    /// A task whose repetitions are all seen ends by itself once the hand has rested a moment; the
    /// reference ends once it has been held long enough.
    /// Whether the task ended.
    fn follow_task(&mut self, now: &RunNow, out: &mut Actions) -> bool {
        let Some(run) = &mut self.run else {
            return false;
        };
        // Next asked about repetitions that have come meanwhile: the question is moot.
        if run.asking == Some(Ask::Next)
            && now
                .seen
                .is_some_and(|(n, _)| n >= now.task.repetitions as usize)
        {
            run.asking = None;
        }
        if run.finished || now.started_s.is_none() || run.asking.is_some() {
            return false;
        }
        let done = match now.seen {
            Some((count, high)) => count >= now.task.repetitions as usize && !high,
            None => {
                now.task_s >= now.task.hold_s + handmocap_session::assessment::REFERENCE_SETTLE_S
            }
        };
        if !done {
            run.done_since = None;
            return false;
        }
        let since = *run.done_since.get_or_insert(now.elapsed_s);
        let ends = now.elapsed_s - since >= SETTLE_S || now.seen.is_none();
        if ends {
            self.advance(now.elapsed_s, out, Ending::Ran);
        }
        ends
    }

    /// The current task: its name and instruction, its progress and repetitions, the buttons and
    /// the plot of the joints it assesses.
    fn task_ui(
        &mut self,
        ctx: &ScreenContext<'_>,
        ui: &mut egui::Ui,
        now: &RunNow,
        out: &mut Actions,
    ) {
        let task = &now.task;
        big_state(ui, &task.name, egui::Color32::from_rgb(70, 140, 230));
        ui.add(egui::Label::new(egui::RichText::new(&task.instruction).size(22.0)).wrap());
        ui.add_space(6.0);
        ui.horizontal(|ui| {
            ui.label("This task");
            ui.add(
                egui::ProgressBar::new((now.task_s / now.expected_s).min(1.0) as f32)
                    .desired_width(200.0)
                    .text(format!(
                        "{:.0} of about {:.0} s",
                        now.task_s, now.expected_s
                    )),
            );
            if let Some((seen, _)) = now.seen {
                ui.label(format!("Repetitions: {seen} of {}", task.repetitions));
            }
        });
        if now.overdue() {
            ui.colored_label(
                egui::Color32::from_rgb(230, 160, 60),
                "Fewer repetitions seen than asked. Next goes on with what was seen; Redo asks for \
                 the task again.",
            );
        }
        ui.horizontal(|ui| self.task_buttons(ui, now, out));
        ui.add_space(6.0);
        task_plot(ui, ctx.history, &task.assessed_joints(), task.main_dof());
    }

    /// Next (Finish after the last), Redo, Skip and Stop assessment; or the question asked before
    /// going on without a repetition.
    fn task_buttons(&mut self, ui: &mut egui::Ui, now: &RunNow, out: &mut Actions) {
        let Some(run) = &mut self.run else {
            return;
        };
        if let Some(ask) = run.asking {
            self.ask_ui(ui, ask, now, out);
            return;
        }
        let last = now.index + 1 == now.tasks;
        let next = egui::RichText::new(if last { "Finish" } else { "Next" }).size(18.0);
        let next = if now.overdue() {
            egui::Button::new(next.strong()).fill(egui::Color32::from_rgb(60, 120, 200))
        } else {
            egui::Button::new(next)
        };
        // A click within MIN_TASK_S of the task's start was meant for the task before.
        let settled = now.task_s >= MIN_TASK_S;
        let none_seen = now.seen.is_some_and(|(n, _)| n == 0);
        // Next before the repetitions asked for are seen, and before the screen says they fall
        // short, may be a click meant for the task before: it asks first.
        let short = now
            .seen
            .is_some_and(|(n, _)| n < now.task.repetitions as usize)
            && !now.overdue();
        if ui.add(next).clicked() && settled {
            if none_seen || short {
                run.asking = Some(Ask::Next);
            } else {
                self.advance(now.elapsed_s, out, Ending::Ran);
            }
        }
        if ui.button("Redo").clicked() && settled {
            self.redo(now.elapsed_s, out);
        }
        if ui.button("Skip").clicked()
            && settled
            && let Some(run) = &mut self.run
        {
            if none_seen {
                run.asking = Some(Ask::Skip);
            } else {
                self.advance(now.elapsed_s, out, Ending::Skipped);
            }
        }
        ui.add_space(24.0);
        if ui.button("Stop assessment").clicked()
            && let Some(run) = &mut self.run
        {
            out.device(task_marker(
                &run.tasks[run.index],
                TaskEdge::End,
                Ending::Stopped,
            ));
            out.device(Command::StopRecording);
            run.finished = true;
        }
    }

    /// "No repetition was seen": go on (the task counts as done, or skipped) or keep waiting. The
    /// answers sit apart from Next, so a double click on Next cannot answer.
    fn ask_ui(&mut self, ui: &mut egui::Ui, ask: Ask, now: &RunNow, out: &mut Actions) {
        let seen = now.seen.map_or(0, |(n, _)| n);
        let (question, yes, ending) = match ask {
            Ask::Next if seen > 0 => (
                format!(
                    "Only {seen} of the {} repetitions asked for were seen. Go on to the next \
                     task with {}?",
                    now.task.repetitions,
                    if seen == 1 { "it" } else { "them" }
                ),
                "Go on with what was seen",
                Ending::Ran,
            ),
            Ask::Next => (
                "No repetition of this task was seen. Go on to the next task anyway?".to_owned(),
                "Go on without it",
                Ending::Ran,
            ),
            Ask::Skip => (
                "No repetition of this task was seen. Skip it? The assessment will be marked \
                 incomplete and not graded."
                    .to_owned(),
                "Skip the task",
                Ending::Skipped,
            ),
        };
        ui.vertical(|ui| {
            ui.colored_label(egui::Color32::from_rgb(230, 160, 60), question);
            ui.horizontal(|ui| {
                if ui.button("Keep waiting").clicked()
                    && let Some(run) = &mut self.run
                {
                    run.asking = None;
                }
                ui.add_space(80.0);
                if ui.button(yes).clicked() {
                    if let Some(run) = &mut self.run {
                        run.asking = None;
                    }
                    self.advance(now.elapsed_s, out, ending);
                }
            });
        });
    }

    /// The task again: its markers and the instruction.
    fn redo(&mut self, elapsed_s: f64, out: &mut Actions) {
        let Some(run) = &mut self.run else {
            return;
        };
        out.device(task_marker(
            &run.tasks[run.index],
            TaskEdge::End,
            Ending::Ran,
        ));
        start_task(&run.tasks[run.index], out);
        run.started_s = Some(elapsed_s);
        run.done_since = None;
    }

    /// The hand posed as the task asks.
    fn pose_ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, task: &Task) {
        ui.heading("The pose");
        let posed = ctx.hand.for_setup(&ctx.status.setup).map(|model| {
            let r = reconstruct(model, palm_down(), &target_angles(task), DVec3::ZERO);
            HandScene::from_reconstruction(model, &r)
        });
        match posed {
            Some(scene) => {
                // A pose that bends the fingers far (a fist, an opposition) reads best from the
                // thumb's side, until the clinician turns the view.
                let bends = task
                    .poses
                    .iter()
                    .flat_map(|p| p.values())
                    .any(|deg| *deg >= 45.0);
                if bends && self.camera.is_none() {
                    self.camera = Some(Camera::framed(
                        &scene,
                        crate::render3d::ViewPreset::Radial,
                        super::live::VIEW_ASPECT,
                    ));
                }
                let _ = hand_view(
                    ui,
                    "assessment",
                    scene,
                    &mut self.camera,
                    &mut ctx.settings.hand_view,
                    ctx.has_3d,
                );
            }
            None => {
                ui.label("No hand model for this setup.");
            }
        }
        ui.label(match task.kind {
            handmocap_core::assessment::TaskKind::Reference => {
                "Held still: the zero of every angle."
            }
            _ => "Move to this pose and back, as often as asked.",
        });
    }
}

/// Where a run is in this frame.
struct RunNow {
    task: Task,
    /// The current task's index and the protocol's number of tasks.
    index: usize,
    tasks: usize,
    /// Recording time the task started at, the recording's time now and the task's time so far, s.
    started_s: Option<f64>,
    elapsed_s: f64,
    task_s: f64,
    /// How long the task should take at a healthy pace, s.
    expected_s: f64,
    /// Repetitions seen and whether the hand is in one now (`None`: a task without repetitions).
    seen: Option<(usize, bool)>,
}

impl RunNow {
    fn of(run: &Run, status: &Status, history: &History) -> RunNow {
        let task = run.tasks[run.index].clone();
        let elapsed_s = status.recording.as_ref().map_or(0.0, |r| r.elapsed_s);
        let task_s = run.started_s.map_or(0.0, |s| (elapsed_s - s).max(0.0));
        let expected_s = task.duration_s(1.0);
        let seen = (!task.poses.is_empty()).then(|| {
            run.started_s.map_or((0, false), |s| {
                repetitions(history, elapsed_to_stream(status, s), &moved_angles(&task))
            })
        });
        RunNow {
            task,
            index: run.index,
            tasks: run.tasks.len(),
            started_s: run.started_s,
            elapsed_s,
            task_s,
            expected_s,
            seen,
        }
    }

    /// The task has run well past its time without all its repetitions seen.
    fn overdue(&self) -> bool {
        self.seen
            .is_some_and(|(n, _)| n < self.task.repetitions as usize)
            && self.task_s > 1.5 * self.expected_s + 5.0
    }
}

/// "protocol: task k of n" with the protocol's progress.
fn progress_line(ui: &mut egui::Ui, run: &Run, now: &RunNow) {
    let n = now.tasks;
    ui.horizontal(|ui| {
        ui.label(format!(
            "{}: task {} of {n}",
            run.protocol.name,
            now.index + 1
        ));
        ui.add(
            egui::ProgressBar::new(
                ((now.index as f64 + (now.task_s / now.expected_s).min(1.0)) / n as f64) as f32,
            )
            .desired_width(260.0)
            .show_percentage(),
        );
    });
}

/// The last 15 s of the assessed joints in the degree of freedom the task moves.
fn task_plot(ui: &mut egui::Ui, history: &History, joints: &[Joint], dof: JointDof) {
    if joints.is_empty() {
        return;
    }
    let t1 = history.latest().map_or(0.0, |f| f.t_s);
    let t0 = (t1 - 15.0).max(0.0);
    let frames: Vec<&super::history::Frame> = history.frames().filter(|f| f.t_s >= t0).collect();
    let h = (ui.available_height() - 10.0).max(120.0);
    let w = ui.available_width().max(100.0) as usize;
    let spec = PlotSpec {
        id: "assessment_plot",
        name: dof_title(dof),
        joints,
        dof,
        x_s: [t0, t1.max(t0 + 15.0)],
        cursor_s: None,
        markers: &[],
        height: h,
        width_px: w,
    };
    plot_frames(ui, &frames, spec);
}

/// Stream time of recording time `s` (the live plots run on stream time).
fn elapsed_to_stream(status: &Status, s: f64) -> f64 {
    status
        .recording
        .as_ref()
        .map_or(s, |r| r.started_stream_s + s)
}

impl AssessmentScreen {
    /// Ends the current task and starts the next, or stops the recording after the last.
    fn advance(&mut self, elapsed_s: f64, out: &mut Actions, ending: Ending) {
        let Some(run) = &mut self.run else {
            return;
        };
        out.device(task_marker(&run.tasks[run.index], TaskEdge::End, ending));
        self.camera = None;
        run.done_since = None;
        run.asking = None;
        if run.index + 1 < run.tasks.len() {
            run.index += 1;
            start_task(&run.tasks[run.index], out);
            run.started_s = Some(elapsed_s);
        } else {
            out.device(Command::StopRecording);
            run.finished = true;
        }
    }

    /// No run: the protocol choice, Start assessment, and the last run's scores.
    fn idle_ui(&mut self, ctx: &ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
        let status = ctx.status;
        let streaming = matches!(status.connection, Connection::Streaming);
        let forearm = status.setup.configs.iter().any(|(imu, c)| {
            c.enabled && matches!(imu.location(), handmocap_protocol::ImuLocation::Forearm)
        });
        ui.heading("Assessment");
        ui.horizontal(|ui| {
            ui.label("Protocol");
            egui::ComboBox::from_id_salt("assessment-protocol")
                .selected_text(
                    shipped_ref(&self.protocol_id)
                        .map_or(self.protocol_id.as_str(), |p| p.name.as_str()),
                )
                .show_ui(ui, |ui| {
                    for p in shipped_all() {
                        ui.selectable_value(&mut self.protocol_id, p.id.clone(), &p.name);
                    }
                });
        });
        let Some(protocol) = shipped_ref(&self.protocol_id) else {
            ui.label("This protocol cannot be read.");
            return;
        };
        ui.add(egui::Label::new(&protocol.description).wrap());
        let tasks: Vec<Task> = protocol.tasks_for(forearm).cloned().collect();
        protocol_summary(ui, &tasks, forearm);
        let pseudonym = ctx.pseudonym.trim().to_owned();
        if pseudonym.is_empty() {
            ui.colored_label(
                egui::Color32::from_rgb(230, 160, 60),
                "Enter the patient's pseudonym on the Setup screen, so the assessment joins their progress.",
            );
        }
        let refused = super::pseudonym_problem(&pseudonym);
        if let Some(e) = &refused {
            ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
        }
        let start = ui.add_enabled(
            streaming && status.recording.is_none() && refused.is_none(),
            egui::Button::new(egui::RichText::new("Start assessment").size(18.0)),
        );
        if !streaming {
            ui.weak("Connect a base unit to run an assessment.");
        }
        if start.clicked() {
            self.start(protocol, tasks, pseudonym, ctx.sessions_root, out);
            return;
        }
        ui.separator();
        self.scores_ui(ui);
    }

    /// Starts the recording of `protocol` and its run.
    fn start(
        &mut self,
        protocol: &Protocol,
        tasks: Vec<Task>,
        pseudonym: String,
        sessions_root: &std::path::Path,
        out: &mut Actions,
    ) {
        let meta = SessionMeta {
            patient_pseudonym: (!pseudonym.is_empty()).then_some(pseudonym),
            task: Some(protocol.name.clone()),
            protocol: Some(protocol.id.clone()),
            ..SessionMeta::default()
        };
        out.clear_history();
        out.device(Command::StartRecording {
            root: sessions_root.to_owned(),
            meta: Box::new(meta),
        });
        self.results = None;
        self.run = Some(Run {
            protocol: protocol.clone(),
            tasks,
            index: 0,
            started_s: None,
            finished: false,
            done_since: None,
            asking: None,
        });
    }

    /// Scoring, or the last run's scores or error.
    fn scores_ui(&self, ui: &mut egui::Ui) {
        if self.is_busy() {
            ui.horizontal(|ui| {
                ui.spinner();
                ui.label("Scoring the assessment…");
            });
        }
        match &self.results {
            Some(Ok((dir, m))) => results_ui(ui, dir, m),
            Some(Err(e)) => {
                ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
            }
            None => {}
        }
    }
}

/// How many tasks, and how long at a healthy pace.
fn protocol_summary(ui: &mut egui::Ui, tasks: &[Task], forearm: bool) {
    let minutes: f64 = tasks.iter().map(|t| t.duration_s(1.0)).sum::<f64>() / 60.0;
    ui.label(format!(
        "{} tasks, about {minutes:.0} minutes at a healthy pace{}.",
        tasks.len(),
        if forearm {
            ""
        } else {
            " (the wrist tasks need the forearm sensor)"
        }
    ));
}

fn r_normal(j: Joint) -> Option<f64> {
    handmocap_core::assessment::scores::normal_flexion_deg(j)
}

/// The scores of the finished assessment.
fn results_ui(ui: &mut egui::Ui, dir: &std::path::Path, m: &SessionMetrics) {
    ui.heading(if m.incomplete() {
        "Results of an incomplete run"
    } else {
        "Results"
    });
    ui.weak(dir.display().to_string());
    if let Some(c) = m.completion.as_ref().filter(|c| !c.complete) {
        ui.colored_label(
            egui::Color32::from_rgb(230, 160, 60),
            format!(
                "{}. These are the scores of the tasks that ran: they are not graded, and the \
                 session counts in no progress and in no comparison. Run the assessment again to \
                 grade them.",
                super::capitalised(&c.words())
            ),
        );
    }
    egui::Grid::new("assessment-results")
        .striped(true)
        .show(ui, |ui| {
            for h in [
                "Finger",
                "TAM",
                "% normal",
                "Grade",
                "Individuation",
                "Opposition",
            ] {
                ui.strong(h);
            }
            ui.end_row();
            for f in Finger::ALL {
                let Some(s) = m.fingers.get(f.name()) else {
                    continue;
                };
                let opt = |v: Option<f64>, unit: &str, d: usize| {
                    v.map_or("—".to_owned(), |v| format!("{v:.d$}{unit}"))
                };
                ui.label(f.name());
                ui.label(opt(s.tam_deg.or(s.tpm_deg), "°", 0));
                ui.label(opt(s.tam_percent.or(s.tpm_percent), " %", 0));
                ui.label(s.grade.as_deref().unwrap_or("—"));
                ui.label(opt(s.individuation, "", 2));
                ui.label(opt(s.opposition_mm, " mm", 0));
                ui.end_row();
            }
        });
    ui.add_space(4.0);
    ui.label(format!(
        "Largest flexion against normal ({})",
        m.normal_source
    ));
    egui::Grid::new("assessment-normal").show(ui, |ui| {
        for j in Joint::all() {
            let (Some(r), Some(normal)) = (m.joints.get(&j.name()), r_normal(j)) else {
                continue;
            };
            let share = r.flexion_max_deg / normal;
            ui.label(handmocap_session::report::joint_label(j));
            let colour = if share >= 0.95 {
                egui::Color32::from_rgb(60, 170, 90)
            } else if share > 0.5 {
                egui::Color32::from_rgb(230, 160, 60)
            } else {
                egui::Color32::from_rgb(220, 70, 60)
            };
            ui.add(
                egui::ProgressBar::new(share.clamp(0.0, 1.0) as f32)
                    .desired_width(220.0)
                    .fill(colour)
                    .text(format!(
                        "{:.0}° of {normal:.0}° ({:.0} %)",
                        r.flexion_max_deg,
                        100.0 * share
                    )),
            );
            ui.label(&r.extension);
            ui.end_row();
        }
    });
    ui.add_space(4.0);
    let deficits: Vec<String> = Joint::all()
        .filter_map(|j| m.joints.get(&j.name()).map(|r| (j, r)))
        .filter(|(_, r)| r.extension_deficit_deg >= 5.0)
        .map(|(j, r)| {
            format!(
                "{}: {}",
                handmocap_session::report::joint_label(j),
                r.extension
            )
        })
        .collect();
    if !deficits.is_empty() {
        ui.add(egui::Label::new(deficits.join(" · ")).wrap());
    }
}
