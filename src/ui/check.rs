//! The guided attachment check: hand flat and still, then one slow fist; per segment a plain-language
//! verdict, stored with the session (`session.json` `attachment_check`).
//!
//! Each sensor is coloured by the check's verdict, and the pose the step asks for is drawn as a
//! ghost.

use glam::{DQuat, DVec3};

use super::{Actions, ScreenContext, big_state};
use crate::render3d::{
    Camera, HandScene, SceneOptions, SensorState, ViewPreset, held_hand, palm_down,
};
use handmocap_core::anatomy::{HandModel, Joint, PerJoint, PerSegment, Segment};
use handmocap_core::kinematics::attachment::{
    Problem, SegmentCheck, expected_sensors, segment_words,
};
use handmocap_core::kinematics::check_steps::{CheckSteps, FIST_MIN_DEG, FLAT_HOLD_S};
use handmocap_core::kinematics::{JointAngles, reconstruct};
use handmocap_protocol::ImuId;
use handmocap_session::acquisition::{Command, LiveFrame, Source, SourceKind};
use handmocap_session::device::sim::{Instruction, ScenarioKind};
use handmocap_session::recording::session::{AttachmentCheckResult, problems_text};

pub use handmocap_core::kinematics::check_steps::Step;

/// The Attachment check screen: the steps (shared with `handmocap check`), the analysis and its
/// stored form, and the 3D view's camera. It takes every live frame, whatever screen is shown.
#[derive(Clone, Debug, Default)]
pub struct CheckScreen {
    pub steps: CheckSteps,
    /// The 3D view's camera once the user turned it.
    pub camera: Option<crate::render3d::Camera>,
    pub checks: Vec<SegmentCheck>,
    pub result: Option<AttachmentCheckResult>,
    pub note: Option<String>,
}

impl CheckScreen {
    pub fn start(&mut self) {
        let camera = self.camera;
        *self = CheckScreen {
            camera,
            ..CheckScreen::default()
        };
        self.steps.start();
    }

    /// Starts, and tells the patient (a simulated one begins the steps: flat, then slow fists).
    pub fn begin(&mut self, out: &mut Actions) {
        self.start();
        out.device(Command::Instruct(Instruction::AttachmentCheck));
    }

    /// Forgets the verdict (a new connection: the sensors may sit otherwise now); the camera stays.
    /// A check already running was started for the new connection (the check movement's restart).
    pub fn forget(&mut self) {
        if self.running() {
            return;
        }
        let camera = self.camera;
        *self = CheckScreen {
            camera,
            ..CheckScreen::default()
        };
    }

    /// Forgets everything, the camera too, and starts (what the app's `start_check` does).
    pub fn restart(&mut self) {
        *self = CheckScreen::default();
        self.start();
    }

    pub fn step(&self) -> Step {
        self.steps.step
    }

    /// Whether one of the two steps runs.
    pub fn running(&self) -> bool {
        matches!(self.step(), Step::Flat | Step::Fist)
    }

    /// The result, once both steps are done and the screen has shown it.
    pub fn result(&self) -> Option<&AttachmentCheckResult> {
        self.result.as_ref()
    }

    /// Takes one live frame (called for every frame, whatever screen is shown).
    pub fn on_frame(&mut self, f: &LiveFrame) {
        self.steps.push(f.t_s, &f.world_from_segment, &f.angles);
        if self.steps.step == Step::Idle
            && let Some(n) = self.steps.note.take()
        {
            self.note = Some(n);
        }
    }

    /// Runs the analysis once the steps are done.
    fn finish(&mut self, model: &HandModel, expected: PerSegment<bool>, recording: bool) {
        let Some(checks) = self.steps.analyse(model, expected) else {
            return;
        };
        self.checks = checks;
        let (flat, fist) = (self.steps.flat_s, self.steps.fist_s);
        self.result = Some(AttachmentCheckResult::from_checks(
            &self.checks,
            flat.filter(|_| recording),
            fist.filter(|_| recording),
        ));
    }
}

impl CheckScreen {
    pub fn ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) -> Actions {
        let column = super::RightColumn {
            share: 0.5,
            min_pt: 320.0,
            max_pt: 760.0,
        };
        let (mut main, mut side) = super::split_right_by(ui, column);
        self.hand(ctx, &mut side);
        self.steps_ui(ctx, &mut main)
    }

    /// The check's 3D view: the live hand, large, each sensor coloured by where the check is
    /// (waiting, ok, needs fixing; a problem sensor drawn larger, turned as found and labelled), and
    /// the pose the current step asks for as a translucent ghost over it.
    fn hand(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) {
        ui.heading("The hand");
        let Some((frame, world_from_hand)) = ctx
            .latest
            .and_then(|f| Some((f, f.world_from_segment[Segment::Hand]?)))
        else {
            ui.label("No hand pose yet (the back-of-hand sensor must stream).");
            return;
        };
        // Borrowed, not copied, every frame (the model is built once per setup).
        let Some(model) = ctx.hand.for_setup(&ctx.status.setup) else {
            ui.label("No hand model for this setup.");
            return;
        };
        let q = held_hand(
            ctx.settings.hand_view.hold,
            model.side,
            world_from_hand,
            &frame.angles,
        );
        let (scene, labels) = self.scene(model, q, &frame.angles);
        let shown = super::live::hand_view(
            ui,
            "check",
            scene,
            &mut self.camera,
            &mut ctx.settings.hand_view,
            ctx.has_3d,
        );
        if let Some((rect, camera)) = shown {
            fix_labels(ui, rect, camera, labels);
        }
        legend(ui, self.ghost_angles().is_some());
    }

    /// The pose the current step asks for, as the ghost shows it.
    fn ghost_angles(&self) -> Option<PerJoint<[f64; 3]>> {
        match self.step() {
            Step::Flat => Some(PerJoint::splat([0.0; 3])),
            Step::Fist => Some(fist_angles()),
            Step::Idle | Step::Done => None,
        }
    }

    /// The live hand with its sensors coloured by the check, the ghost, and where each problem
    /// sensor's label goes.
    fn scene(
        &self,
        model: &HandModel,
        q: DQuat,
        live: &JointAngles,
    ) -> (HandScene, Vec<(Segment, DVec3)>) {
        let r = reconstruct(model, q, live, DVec3::ZERO);
        let mut options = SceneOptions::measured(&r);
        options.ghost = self.ghost_angles().map(|rad| {
            let angles = JointAngles { rad: rad.map(Some) };
            reconstruct(model, q, &angles, DVec3::ZERO)
        });
        let mut labels = Vec::new();
        for s in Segment::all() {
            let Some(mark) = options.sensors[s].as_mut() else {
                continue;
            };
            match self.step() {
                Step::Flat | Step::Fist => mark.state = SensorState::Waiting,
                Step::Idle => {}
                Step::Done => {
                    if let Some(c) = self.checks.iter().find(|c| c.segment == s) {
                        mark_found(mark, c);
                        if !c.ok() {
                            labels.push((s, r.positions.sensors_m[s]));
                        }
                    }
                }
            }
        }
        (HandScene::new(model, &r, &options), labels)
    }
}

/// A sensor's mark as the finished check found it: ok, or larger, turned as found, to fix.
fn mark_found(mark: &mut crate::render3d::SensorMark, c: &SegmentCheck) {
    if c.ok() {
        mark.state = SensorState::Ok;
        return;
    }
    mark.state = SensorState::NeedsFixing;
    mark.highlight = true;
    for p in &c.problems {
        if let Problem::RotatedAboutFinger { deg } = p {
            mark.correction = DQuat::from_rotation_y(deg.to_radians());
        }
    }
}

/// "fix: …" beside each problem sensor, where the camera shows it.
fn fix_labels(ui: &egui::Ui, rect: egui::Rect, camera: Camera, labels: Vec<(Segment, DVec3)>) {
    let vp = camera.view_proj(rect.aspect_ratio());
    for (s, at) in labels {
        let ndc = vp.project_point3(at.as_vec3());
        if ndc.z > 0.0 && ndc.z < 1.0 {
            let pos = egui::pos2(
                rect.min.x + (ndc.x + 1.0) * 0.5 * rect.width(),
                rect.min.y + (1.0 - ndc.y) * 0.5 * rect.height(),
            );
            ui.painter().text(
                pos + egui::vec2(10.0, -10.0),
                egui::Align2::LEFT_BOTTOM,
                format!("fix: {}", segment_words(s)),
                egui::FontId::proportional(14.0),
                egui::Color32::from_rgb(255, 120, 120),
            );
        }
    }
}

/// The colours' legend under the 3D view.
fn legend(ui: &mut egui::Ui, ghost: bool) {
    ui.horizontal_wrapped(|ui| {
        for st in [
            SensorState::Waiting,
            SensorState::Ok,
            SensorState::NeedsFixing,
        ] {
            swatch(ui, st.srgb());
            ui.label(st.words());
        }
        if ghost {
            swatch(ui, crate::render3d::GHOST_SRGB);
            ui.label("the pose this step asks for");
        }
    });
}

/// A small square of a legend's colour.
fn swatch(ui: &mut egui::Ui, [r, g, b]: [u8; 3]) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(12.0, 12.0), egui::Sense::hover());
    ui.painter()
        .rect_filled(rect, 2.0, egui::Color32::from_rgb(r, g, b));
}

/// The fist the second step asks for (the ghost's pose).
fn fist_angles() -> PerJoint<[f64; 3]> {
    let d = f64::to_radians;
    PerJoint::from_fn(|j| match j {
        Joint::Wrist => [0.0; 3],
        Joint::ThumbCmc => [d(25.0), d(-5.0), 0.0],
        Joint::ThumbMcp => [d(45.0), 0.0, 0.0],
        Joint::ThumbIp => [d(55.0), 0.0, 0.0],
        Joint::Mcp(_) => [d(80.0), 0.0, 0.0],
        Joint::Pip(_) => [d(95.0), 0.0, 0.0],
        Joint::Dip(_) => [d(60.0), 0.0, 0.0],
    })
}

/// A picture of the pose a step asks for: the patient's hand model in it, seen from the thumb side.
fn pose_picture(ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, id: &str, rad: PerJoint<[f64; 3]>) {
    if !ctx.has_3d {
        return;
    }
    let Some(model) = ctx.hand.for_setup(&ctx.status.setup) else {
        return;
    };
    let angles = JointAngles { rad: rad.map(Some) };
    let r = reconstruct(model, palm_down(), &angles, DVec3::ZERO);
    let scene = HandScene::new(model, &r, &SceneOptions::measured(&r));
    let size = egui::vec2(240.0, 150.0);
    let camera = Camera::framed(&scene, ViewPreset::Radial, size.x / size.y);
    let (rect, response) = ui.allocate_exact_size(size, egui::Sense::hover());
    response.widget_info(|| {
        egui::WidgetInfo::labeled(egui::Role::Image, true, "picture of the pose to hold")
    });
    crate::render3d::paint_with_id(ui, ui.scope_id().with(id), rect, scene, camera);
}

const GREEN: egui::Color32 = egui::Color32::from_rgb(60, 170, 90);
const RED: egui::Color32 = egui::Color32::from_rgb(220, 70, 60);
const BLUE: egui::Color32 = egui::Color32::from_rgb(80, 150, 230);

impl CheckScreen {
    /// After a while in one step: what it is still waiting for, and on a simulator whose movement
    /// never rests, the offer to switch to the check's movement.
    fn waiting_hint(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
        let Some(hint) = self.steps.waiting_for() else {
            return;
        };
        ui.colored_label(egui::Color32::from_rgb(230, 170, 60), hint);
        let restless = !matches!(
            ctx.settings.scenario,
            ScenarioKind::AttachmentCheck | ScenarioKind::Rest
        );
        if ctx.status.source == Some(SourceKind::Sim) && restless {
            ui.label(format!(
                "The simulator's movement \u{201c}{}\u{201d} never rests, so the check cannot see a \
                 still, flat hand.",
                ctx.settings.scenario.name()
            ));
            if ui.button("Use the attachment-check movement").clicked() {
                ctx.settings.scenario = ScenarioKind::AttachmentCheck;
                out.clear_history();
                out.device(Command::Connect(Source::Sim(super::connect::sim_config(
                    ctx.settings,
                ))));
                self.begin(out);
            }
        }
    }

    /// The steps' side: what to do now, how far it is, and the verdict at the end.
    fn steps_ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) -> Actions {
        let mut out = Actions::default();
        ui.heading("Attachment check");
        ui.label(
            "Checks that every sensor sits where the software expects it: two steps, under a minute. \
             Run it while recording to keep the flat hand as the session's reference pose.",
        );
        ui.add_space(8.0);
        match self.step() {
            Step::Idle => self.idle(ui, &mut out),
            Step::Flat => self.flat(ctx, ui, &mut out),
            Step::Fist => self.fist(ctx, ui, &mut out),
            Step::Done => {
                if self.result.is_none() {
                    self.analyse(ctx, &mut out);
                }
                self.done(ctx, ui, &mut out);
            }
        }
        out
    }

    /// Before the check: the last note, and Start.
    fn idle(&mut self, ui: &mut egui::Ui, out: &mut Actions) {
        if let Some(n) = &self.note {
            ui.label(n);
        }
        if ui
            .add(egui::Button::new(
                egui::RichText::new("Start check").size(18.0),
            ))
            .clicked()
        {
            self.begin(out);
        }
    }

    /// Step 1: the flat hand held still.
    fn flat(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
        big_state(
            ui,
            "Step 1 of 2: lay the hand flat on the table, fingers straight and together, and keep it still.",
            BLUE,
        );
        pose_picture(ctx, ui, "check_pose_flat", PerJoint::splat([0.0; 3]));
        ui.add(
            egui::ProgressBar::new(self.steps.progress() as f32)
                .text(format!("still for {FLAT_HOLD_S:.1} s"))
                .desired_width(320.0),
        );
        match self.steps.bent_deg {
            Some(deg) => ui.label(format!(
                "The fingers read {deg:.0}° flexed: straighten them flat on the table."
            )),
            None => ui.label("Waiting for the hand to be still…"),
        };
        self.waiting_hint(ctx, ui, out);
    }

    /// Step 2: one slow fist.
    fn fist(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
        big_state(
            ui,
            "Step 2 of 2: now slowly make a fist, then open the hand again.",
            BLUE,
        );
        pose_picture(ctx, ui, "check_pose_fist", fist_angles());
        ui.add(
            egui::ProgressBar::new(self.steps.progress() as f32)
                .text(format!(
                    "fist {:.0}° of {FIST_MIN_DEG:.0}°",
                    self.steps.peak_deg.max(0.0)
                ))
                .desired_width(320.0),
        );
        ui.label(format!(
            "Fist so far: {:.0}° (at least {FIST_MIN_DEG:.0}° needed)",
            self.steps.peak_deg
        ));
        self.waiting_hint(ctx, ui, out);
    }

    /// Both steps done: the analysis against the setup's sensors, its result sent to be stored and
    /// to calibrate the live angles.
    fn analyse(&mut self, ctx: &ScreenContext<'_>, out: &mut Actions) {
        let status = ctx.status;
        let setup = &status.setup;
        let forearm = setup
            .configs
            .iter()
            .any(|(i, c)| *i == ImuId::FOREARM && c.enabled)
            && status
                .units
                .iter()
                .any(|u| u.slot == ImuId::FOREARM.slot() && u.present);
        let expected = expected_sensors(&setup.strip_fingers, forearm);
        let recording = status.recording.is_some();
        match handmocap_session::derive::angles::session_model(&setup.meta()) {
            Ok(model) => self.finish(&model, expected, recording),
            Err(e) => self.note = Some(format!("cannot check: {e}")),
        }
        if let Some(r) = &self.result {
            out.device(Command::AttachmentCheck(Box::new(r.clone())));
            if let Some(flat_s) = self.steps.flat_s {
                out.device(Command::CalibrateLive {
                    flat_s,
                    fist_s: self.steps.fist_s,
                    passed: r.passed,
                });
            }
        }
    }

    /// The verdict, where it is stored, the live mounting and each segment's finding.
    fn done(&mut self, ctx: &ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
        if let Some(r) = &self.result {
            big_state(ui, &r.verdict, if r.passed { GREEN } else { RED });
            ui.label(if ctx.status.recording.is_some() {
                "Stored with the running recording."
            } else {
                "Stored with the recordings that follow on this connection (until the unit \
                 reconnects)."
            });
            super::live::mounting_line(ui, &ctx.status.mounting);
            findings(ui, &self.checks);
        } else if let Some(n) = &self.note {
            ui.label(n);
        }
        if ui.button("Run the check again").clicked() {
            self.begin(out);
        }
    }
}

/// OK or FIX per segment, with what was found in words.
fn findings(ui: &mut egui::Ui, checks: &[SegmentCheck]) {
    egui::Grid::new("check_findings")
        .striped(true)
        .num_columns(3)
        .show(ui, |ui| {
            for c in checks {
                ui.colored_label(
                    if c.ok() { GREEN } else { RED },
                    if c.ok() { "OK" } else { "FIX" },
                );
                ui.label(segment_words(c.segment));
                let text = if c.ok() {
                    match c.motion_deg {
                        Some(m) => format!("sits as expected (moved {m:.0}°)"),
                        None => "sits as expected".into(),
                    }
                } else {
                    problems_text(c)
                };
                ui.add(egui::Label::new(text).wrap());
                ui.end_row();
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_session::device::sim::SimConfig;

    #[test]
    fn a_still_fist_is_not_taken_for_the_flat_hand() {
        // The check starts while the simulated hand is closing into its first fist (6-8.5 s, held
        // to 10 s); the hand is flat again from about 12.5 s (its last degrees are slow) to 15 s.
        let config = SimConfig {
            scenario: ScenarioKind::AttachmentCheck,
            ..SimConfig::default()
        };
        let (_, frames) =
            handmocap_session::acquisition::replay_offline(&config, config.strip_fingers, 25.0)
                .unwrap();
        let mut check = CheckScreen::default();
        check.start();
        let mut hinted = false;
        for f in frames.iter().filter(|f| f.t_s >= 7.0) {
            check.on_frame(f);
            hinted |= check.steps.bent_deg.is_some_and(|d| d > 70.0);
        }
        assert!(hinted, "the held fist was not pointed out");
        let [a, b] = check.steps.flat_s.unwrap();
        assert!(a >= 12.0 && b <= 15.0, "flat hand taken at {a:.2}-{b:.2} s");
        assert_eq!(check.step(), Step::Done);
        let model = handmocap_session::derive::angles::session_model(
            &handmocap_session::recording::SessionMeta::default(),
        )
        .unwrap();
        check.finish(&model, PerSegment::splat(true), false);
        let r = check.result.unwrap();
        assert!(r.passed, "{r:#?}");
    }
}
