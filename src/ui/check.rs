//! The guided attachment check: hand flat and still, then one slow fist; per segment a plain-language
//! verdict, stored with the session (`session.json` `attachment_check`).

use glam::{DQuat, DVec3};

use super::{Actions, HandmocapApp, big_state};
use crate::render3d::{HandScene, SceneOptions, SensorState, held_hand};
use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint, PerSegment, Segment};
use handmocap_core::kinematics::attachment::{
    CheckInput, Problem, SegmentCheck, check_attachment, segment_words,
};
use handmocap_core::kinematics::{JointAngles, reconstruct};
use handmocap_protocol::ImuId;
use handmocap_session::acquisition::{Command, LiveFrame};
use handmocap_session::recording::session::{AttachmentCheckResult, AttachmentFinding};

/// Stillness needed for the flat step, s.
const FLAT_HOLD_S: f64 = 1.5;
/// Fastest segment rotation (°/s) that still counts as still.
const STILL_DEG_S: f64 = 12.0;
/// Mean finger flexion (°) the fist must reach to count.
const FIST_MIN_DEG: f64 = 35.0;
/// Mean finger flexion (°) above which a still hand is not taken for flat (a held fist reads about
/// 90°; one tilted strip moves its MCP and PIP readings in opposite directions).
const FLAT_MAX_DEG: f64 = 45.0;
/// Stream time before which the flat step does not start (orientation filters settle), s.
const SETTLE_S: f64 = 3.0;
/// The check gives up waiting for a fist after this long, s.
const FIST_TIMEOUT_S: f64 = 20.0;
/// The step ends after this much data at most, s.
const MAX_SAMPLES: usize = 6000;

#[derive(Clone, Debug, Default, PartialEq)]
pub enum Step {
    #[default]
    Idle,
    Flat,
    Fist,
    Done,
}

#[derive(Clone, Debug, Default)]
pub struct CheckState {
    pub step: Step,
    /// The 3D view's camera once the user turned it.
    pub camera: Option<crate::render3d::Camera>,
    samples: Vec<(f64, PerSegment<Option<DQuat>>)>,
    flexion: Vec<f64>,
    flat_s: Option<[f64; 2]>,
    still_since: Option<f64>,
    fist_start: f64,
    peak_deg: f64,
    /// The fingers' mean flexion (°) while the hand is still but not flat, for the hint.
    pub bent_deg: Option<f64>,
    pub checks: Vec<SegmentCheck>,
    pub result: Option<AttachmentCheckResult>,
    pub note: Option<String>,
}

/// Mean flexion (°) of the measured long-finger MCP and PIP joints.
fn finger_flexion(a: &JointAngles) -> Option<f64> {
    let v: Vec<f64> = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little]
        .into_iter()
        .flat_map(|f| [Joint::Mcp(f), Joint::Pip(f)])
        .filter_map(|j| a.get(j).map(|x| x[0].to_degrees()))
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

impl CheckState {
    pub fn start(&mut self) {
        *self = CheckState {
            step: Step::Flat,
            ..CheckState::default()
        };
    }

    /// Takes one live frame (called for every frame, whatever screen is shown).
    pub fn on_frame(&mut self, f: &LiveFrame) {
        if !matches!(self.step, Step::Flat | Step::Fist) {
            return;
        }
        if let Some((t, _)) = self.samples.last()
            && f.t_s < *t
        {
            // A new stream (configuration applied, recording started): times restart.
            if self.step == Step::Flat {
                self.samples.clear();
                self.flexion.clear();
                self.still_since = None;
            } else {
                self.step = Step::Idle;
                self.note = Some(
                    "The stream restarted (new configuration or recording) during the fist: \
                     start the check again."
                        .into(),
                );
                return;
            }
        }
        let speed = self.samples.last().map(|(t, prev)| {
            let dt = (f.t_s - t).max(1e-3);
            prev.values()
                .zip(f.world_from_segment.values())
                .filter_map(|(a, b)| Some(a.as_ref()?.angle_between(*b.as_ref()?)))
                .fold(0.0, f64::max)
                .to_degrees()
                / dt
        });
        self.samples.push((f.t_s, f.world_from_segment));
        let flex = finger_flexion(&f.angles);
        self.flexion.push(flex.unwrap_or(0.0));
        match self.step {
            Step::Flat => {
                let still = f.t_s >= SETTLE_S && speed.is_some_and(|s| s < STILL_DEG_S);
                let bent = flex.filter(|x| x.abs() > FLAT_MAX_DEG);
                self.bent_deg = bent.filter(|_| still);
                if !still || bent.is_some() {
                    self.still_since = None;
                } else {
                    let since = *self.still_since.get_or_insert(f.t_s);
                    if f.t_s - since >= FLAT_HOLD_S {
                        self.flat_s = Some([since, f.t_s]);
                        self.step = Step::Fist;
                        self.fist_start = f.t_s;
                    }
                }
            }
            Step::Fist => {
                let flat = self.flat_flexion();
                let rel = flex.unwrap_or(flat) - flat;
                self.peak_deg = self.peak_deg.max(rel);
                let opened = self.peak_deg >= FIST_MIN_DEG && rel < 0.3 * self.peak_deg;
                if opened || f.t_s - self.fist_start > FIST_TIMEOUT_S {
                    self.step = Step::Done;
                }
            }
            Step::Idle | Step::Done => {}
        }
        if self.samples.len() > MAX_SAMPLES {
            self.step = Step::Done;
        }
    }

    fn flat_flexion(&self) -> f64 {
        let Some([a, b]) = self.flat_s else {
            return 0.0;
        };
        let v: Vec<f64> = self
            .samples
            .iter()
            .zip(&self.flexion)
            .filter(|((t, _), _)| *t >= a && *t <= b)
            .map(|(_, f)| *f)
            .collect();
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    }

    /// Runs the analysis once the steps are done.
    fn finish(&mut self, model: &HandModel, expected: PerSegment<bool>, recording: bool) {
        let Some(flat_s) = self.flat_s else {
            return;
        };
        let end = self.samples.last().map_or(flat_s[1], |(t, _)| *t);
        self.checks = check_attachment(&CheckInput {
            samples: &self.samples,
            flat_s,
            fist_s: [flat_s[1], end],
            model,
            expected,
        });
        self.result = Some(to_result(&self.checks, recording.then_some(flat_s)));
    }
}

/// Every finding of one segment, in plain words.
fn problems_text(c: &SegmentCheck) -> String {
    c.problems
        .iter()
        .map(|p| p.message(c.segment))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The stored form of the check.
pub fn to_result(checks: &[SegmentCheck], flat_pose_s: Option<[f64; 2]>) -> AttachmentCheckResult {
    let bad: Vec<&SegmentCheck> = checks.iter().filter(|c| !c.ok()).collect();
    let verdict = if bad.is_empty() {
        format!("All {} sensors sit as expected.", checks.len())
    } else {
        let names: Vec<String> = bad.iter().map(|c| segment_words(c.segment)).collect();
        format!(
            "{} of {} sensors need attention: {}.",
            bad.len(),
            checks.len(),
            names.join(", ")
        )
    };
    AttachmentCheckResult {
        flat_pose_s,
        passed: bad.is_empty(),
        verdict,
        findings: checks
            .iter()
            .map(|c| AttachmentFinding {
                segment: c.segment.name(),
                ok: c.ok(),
                message: if c.ok() {
                    "sits as expected".into()
                } else {
                    problems_text(c)
                },
            })
            .collect(),
    }
}

/// The check's 3D view: the live hand, large, each sensor coloured by where the check is (waiting,
/// ok, needs fixing; a problem sensor drawn larger, turned as found and labelled), and the pose the
/// current step asks for as a translucent ghost over it.
fn check_hand(app: &mut HandmocapApp, ui: &mut egui::Ui) {
    ui.heading("The hand");
    let Some(frame) = app.latest.clone() else {
        ui.label("No hand pose yet (the back-of-hand sensor must stream).");
        return;
    };
    let Some(world_from_hand) = frame.world_from_segment[Segment::Hand] else {
        ui.label("No hand pose yet (the back-of-hand sensor must stream).");
        return;
    };
    let Some(model) = super::live::model_for_setup(app).cloned() else {
        ui.label("No hand model for this setup.");
        return;
    };
    let hold = app.settings.hand_view.hold;
    let q = held_hand(hold, model.side, world_from_hand, &frame.angles);
    let r = reconstruct(&model, q, &frame.angles, DVec3::ZERO);
    let mut options = SceneOptions::measured(&r);
    let ghost_angles = match app.check.step {
        Step::Flat => Some(PerJoint::splat([0.0; 3])),
        Step::Fist => Some(fist_angles()),
        Step::Idle | Step::Done => None,
    };
    options.ghost = ghost_angles.map(|rad| {
        let angles = JointAngles { rad: rad.map(Some) };
        reconstruct(&model, q, &angles, DVec3::ZERO)
    });
    let mut labels = Vec::new();
    for s in Segment::all() {
        let Some(mark) = options.sensors[s].as_mut() else {
            continue;
        };
        match app.check.step {
            Step::Flat | Step::Fist => mark.state = SensorState::Waiting,
            Step::Idle => {}
            Step::Done => {
                if let Some(c) = app.check.checks.iter().find(|c| c.segment == s) {
                    if c.ok() {
                        mark.state = SensorState::Ok;
                    } else {
                        mark.state = SensorState::NeedsFixing;
                        mark.highlight = true;
                        for p in &c.problems {
                            if let Problem::RotatedAboutFinger { deg } = p {
                                mark.correction = DQuat::from_rotation_y(deg.to_radians());
                            }
                        }
                        labels.push((s, r.positions.sensors_m[s]));
                    }
                }
            }
        }
    }
    let scene = HandScene::new(&model, &r, &options);
    let has_3d = app.has_3d;
    let shown = super::live::hand_view(
        ui,
        "check",
        scene,
        &mut app.check.camera,
        &mut app.settings.hand_view,
        has_3d,
    );
    if let Some((rect, camera)) = shown {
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
    ui.horizontal_wrapped(|ui| {
        for st in [
            SensorState::Waiting,
            SensorState::Ok,
            SensorState::NeedsFixing,
        ] {
            swatch(ui, st.srgb());
            ui.label(st.words());
        }
        if ghost_angles.is_some() {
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

pub fn check_ui(app: &mut HandmocapApp, ui: &mut egui::Ui) -> Actions {
    let (mut main, mut side) = super::split_right_by(ui, 0.5, 320.0, 760.0);
    check_hand(app, &mut side);
    check_steps(app, &mut main)
}

fn check_steps(app: &mut HandmocapApp, ui: &mut egui::Ui) -> Actions {
    let mut out = Actions::default();
    let green = egui::Color32::from_rgb(60, 170, 90);
    let red = egui::Color32::from_rgb(220, 70, 60);
    let blue = egui::Color32::from_rgb(80, 150, 230);
    ui.heading("Attachment check");
    ui.label(
        "Checks that every sensor sits where the software expects it: two steps, under a minute. \
         Run it while recording to keep the flat hand as the session's reference pose.",
    );
    ui.add_space(8.0);
    let recording = app.status.recording.is_some();
    match app.check.step {
        Step::Idle => {
            if let Some(n) = &app.check.note {
                ui.label(n);
            }
            if ui
                .add(egui::Button::new(
                    egui::RichText::new("Start check").size(18.0),
                ))
                .clicked()
            {
                app.check.start();
            }
        }
        Step::Flat => {
            big_state(
                ui,
                "Step 1 of 2: lay the hand flat on the table, fingers straight and together, and keep it still.",
                blue,
            );
            match app.check.bent_deg {
                Some(deg) => ui.label(format!(
                    "The fingers read {deg:.0}° flexed: straighten them flat on the table."
                )),
                None => ui.label("Waiting for the hand to be still…"),
            };
        }
        Step::Fist => {
            big_state(
                ui,
                "Step 2 of 2: now slowly make a fist, then open the hand again.",
                blue,
            );
            ui.label(format!(
                "Fist so far: {:.0}° (at least {FIST_MIN_DEG:.0}° needed)",
                app.check.peak_deg
            ));
        }
        Step::Done => {
            if app.check.result.is_none() {
                let setup = app.status.setup.clone();
                let mut expected = PerSegment::splat(false);
                expected[Segment::Hand] = true;
                expected[Segment::Forearm] = setup
                    .configs
                    .iter()
                    .any(|(i, c)| *i == ImuId::FOREARM && c.enabled)
                    && app
                        .status
                        .units
                        .iter()
                        .any(|u| u.slot == ImuId::FOREARM.slot() && u.present);
                for f in setup.strip_fingers.iter().flatten() {
                    for j in f.joints() {
                        expected[j.distal()] = true;
                    }
                }
                match handmocap_session::derive::angles::session_model(&setup.meta()) {
                    Ok(model) => app.check.finish(&model, expected, recording),
                    Err(e) => app.check.note = Some(format!("cannot check: {e}")),
                }
                if let Some(r) = &app.check.result {
                    out.device(Command::AttachmentCheck(Box::new(r.clone())));
                    if let Some(flat_s) = app.check.flat_s {
                        out.device(Command::CalibrateLive {
                            flat_s,
                            passed: r.passed,
                        });
                    }
                }
            }
            if let Some(r) = app.check.result.clone() {
                big_state(ui, &r.verdict, if r.passed { green } else { red });
                ui.label(if recording {
                    "Stored with the running recording."
                } else {
                    "Stored with the next recording."
                });
                super::live::mounting_line(ui, &app.status.mounting);
                egui::Grid::new("check_findings")
                    .striped(true)
                    .num_columns(3)
                    .show(ui, |ui| {
                        for c in &app.check.checks {
                            ui.colored_label(
                                if c.ok() { green } else { red },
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
            } else if let Some(n) = &app.check.note {
                ui.label(n);
            }
            if ui.button("Run the check again").clicked() {
                app.check.start();
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_session::device::sim::{ScenarioKind, SimConfig};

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
        let mut check = CheckState::default();
        check.start();
        let mut hinted = false;
        for f in frames.iter().filter(|f| f.t_s >= 7.0) {
            check.on_frame(f);
            hinted |= check.bent_deg.is_some_and(|d| d > 70.0);
        }
        assert!(hinted, "the held fist was not pointed out");
        let [a, b] = check.flat_s.unwrap();
        assert!(a >= 12.0 && b <= 15.0, "flat hand taken at {a:.2}-{b:.2} s");
        assert_eq!(check.step, Step::Done);
        let model = handmocap_session::derive::angles::session_model(
            &handmocap_session::recording::SessionMeta::default(),
        )
        .unwrap();
        check.finish(&model, PerSegment::splat(true), false);
        let r = check.result.unwrap();
        assert!(r.passed, "{r:#?}");
    }
}
