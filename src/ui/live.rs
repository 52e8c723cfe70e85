//! Live & record: joint-angle plots (selectable joints, time window, pause, min/max decimation),
//! current values, the 3D hand, per-sensor health, and the recording controls.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use glam::DVec3;

use super::history::Frame;
use super::plot::{PlotSpec, dof_title, plot_frames, short_joint};
use super::{Actions, ScreenContext, Settings, big_state, side_frame, split_right};
use crate::render3d::{Camera, HandScene, Hold, SceneOptions, SensorState, ViewPreset, held_hand};
use handmocap_core::anatomy::{Finger, Joint, JointDof, Segment};
use handmocap_core::kinematics::attachment::{joint_words, segment_words};
use handmocap_core::kinematics::{HeadingConfidence, JointAngles, reconstruct};
use handmocap_session::acquisition::{
    Command, Connection, ImuHealth, LiveMounting, LiveSkips, RecordingStatus,
};
use handmocap_session::recording::SessionMeta;

/// Plot windows offered, s.
pub const WINDOWS_S: [f64; 5] = [5.0, 10.0, 30.0, 60.0, 120.0];

/// Latency samples of the last two seconds.
#[derive(Clone, Debug, Default)]
pub struct LatencyStats {
    samples: VecDeque<(Instant, f64)>,
}

impl LatencyStats {
    pub fn push(&mut self, ms: f64) {
        let now = Instant::now();
        self.samples.push_back((now, ms));
        while self
            .samples
            .front()
            .is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_secs(2))
        {
            self.samples.pop_front();
        }
    }

    pub fn p50(&self) -> Option<f64> {
        let mut v: Vec<f64> = self.samples.iter().map(|(_, ms)| *ms).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    }
}

/// The digit groups of the plots, with their joints.
pub fn joint_groups() -> Vec<(&'static str, Vec<Joint>)> {
    let mut g = vec![("Wrist", vec![Joint::Wrist])];
    for f in Finger::ALL {
        let name = match f {
            Finger::Thumb => "Thumb",
            Finger::Index => "Index",
            Finger::Middle => "Middle",
            Finger::Ring => "Ring",
            Finger::Little => "Little",
        };
        g.push((name, f.joints().to_vec()));
    }
    g
}

/// The digit groups with joints among `selected` (by name), each with those joints only.
pub fn selected_groups(selected: &[String]) -> Vec<(&'static str, Vec<Joint>)> {
    joint_groups()
        .into_iter()
        .map(|(n, js)| {
            let sel: Vec<Joint> = js
                .into_iter()
                .filter(|j| selected.contains(&j.name()))
                .collect();
            (n, sel)
        })
        .filter(|(_, js)| !js.is_empty())
        .collect()
}

/// The Live screen: its plots' pause and its 3D view's camera.
#[derive(Debug, Default)]
pub struct LiveScreen {
    /// The plots stopped at this stream time (the history then takes no new frames).
    paused: Option<f64>,
    /// The 3D view's camera once the user turned it.
    camera: Option<Camera>,
    /// The name typed for the next marker.
    marker_name: String,
}

impl LiveScreen {
    /// Whether the plots are paused (the app then keeps live frames out of the history).
    pub fn is_paused(&self) -> bool {
        self.paused.is_some()
    }

    pub fn ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) -> Actions {
        let mut out = Actions::default();
        egui::Panel::left("live_controls")
            .frame(side_frame())
            .resizable(false)
            .default_size(230.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| {
                    record_controls(ctx, ui, &mut out, &mut self.marker_name);
                    ui.separator();
                    mounting_controls(ctx, ui, &mut out);
                    ui.separator();
                    self.plot_controls(ctx, ui);
                });
            });
        egui::CentralPanel::default().show(ui, |ui| {
            let (mut main, mut side) = split_right(ui);
            self.plots(ctx, &mut main);
            egui::ScrollArea::vertical().show(&mut side, |ui| {
                self.hand_3d(ctx, ui);
                ui.separator();
                health_table(ui, &ctx.status.health);
                ui.separator();
                values_table(ctx, ui);
            });
        });
        out
    }
}

/// Where the live angles' sensor mounting comes from, and the way back to the nominal layout.
fn mounting_controls(ctx: &ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
    ui.label("Sensor mounting");
    mounting_line(ui, &ctx.status.mounting);
    if matches!(ctx.status.mounting, LiveMounting::FromCheck { .. })
        && ui.small_button("Use nominal layout").clicked()
    {
        out.device(Command::UseNominalMounting);
    }
    if let Some(h) = ctx.latest.and_then(|f| f.heading.as_ref()) {
        ui.separator();
        ui.label("Joint headings");
        heading_line(ui, h);
    }
}

/// One line on the joints' heading confidence: which joints are uncertain now, if any.
pub fn heading_line(ui: &mut egui::Ui, heading: &HeadingConfidence) {
    let low: Vec<String> = Joint::all()
        .filter(|j| heading.low(*j))
        .map(joint_words)
        .collect();
    let text = if low.is_empty() {
        egui::RichText::new("All anchored (magnetometers and joint constraints).").weak()
    } else {
        egui::RichText::new(heading_summary(&low, Joint::all().count()))
            .color(egui::Color32::from_rgb(0xd9, 0x8c, 0x00))
    };
    let help = if low.len() > FEW_UNCERTAIN {
        format!("Uncertain: {}.\n\n{HEADING_HELP}", low.join(", "))
    } else {
        HEADING_HELP.to_owned()
    };
    ui.add(egui::Label::new(text).wrap()).on_hover_text(help);
}

/// Up to this many uncertain joints are named in the line; more are summed up (a strong magnet).
const FEW_UNCERTAIN: usize = 3;

/// The heading line's words for the `low` joints of `all`: named when few, summed up when many.
pub fn heading_summary(low: &[String], all: usize) -> String {
    if low.len() <= FEW_UNCERTAIN {
        format!(
            "Uncertain: {}. A magnetic field is disturbed; ab/adduction there is held by the \
             gyroscopes and constraints.",
            low.join(", ")
        )
    } else {
        format!(
            "A strong magnetic disturbance: {} of {all} joints uncertain (hover for which). \
             Move metal, magnets and phones away from the hand. Flexion is unaffected; \
             ab/adduction is held by the gyroscopes and constraints and may drift.",
            low.len()
        )
    }
}

/// One line on the live angles' mounting (Live and Attachment check screens).
pub fn mounting_line(ui: &mut egui::Ui, mounting: &LiveMounting) {
    match mounting {
        LiveMounting::Nominal => {
            ui.add(
                egui::Label::new(
                    egui::RichText::new(
                        "Nominal strip layout. A passed attachment check calibrates it.",
                    )
                    .weak(),
                )
                .wrap(),
            );
        }
        LiveMounting::FromCheck {
            largest_correction_deg,
            segment,
            ..
        } => {
            ui.add(
                egui::Label::new(format!(
                    "Live angles calibrated by the attachment check (largest correction \
                     {largest_correction_deg:.1}° at the {}).",
                    segment_words(*segment)
                ))
                .wrap(),
            );
        }
        LiveMounting::NotCalibrated(why) => {
            ui.add(
                egui::Label::new(
                    egui::RichText::new(format!("Nominal strip layout: {why}."))
                        .color(egui::Color32::from_rgb(230, 160, 60)),
                )
                .wrap(),
            );
        }
    }
}

fn record_controls(
    ctx: &mut ScreenContext<'_>,
    ui: &mut egui::Ui,
    out: &mut Actions,
    marker_name: &mut String,
) {
    ui.heading("Record");
    let status = ctx.status;
    let streaming = matches!(
        status.connection,
        Connection::Streaming | Connection::Reconnecting(_)
    );
    // The primary button keeps its place between states (a second click at the same place stops
    // what the first started): the task row and the button come first, the recording's state below.
    let recording = status.recording.as_ref();
    ui.add_enabled_ui(recording.is_none(), |ui| {
        ui.horizontal(|ui| {
            ui.label("Task");
            ui.add(egui::TextEdit::singleline(&mut ctx.settings.task).desired_width(140.0))
                .accessible_name("Task");
        });
    });
    let refused = super::pseudonym_problem(ctx.pseudonym);
    let (label, enabled) = match recording {
        None => ("Start recording", streaming && refused.is_none()),
        Some(_) => ("Stop recording", true),
    };
    let primary = ui.add_enabled(
        enabled,
        egui::Button::new(egui::RichText::new(label).size(18.0)).min_size(egui::vec2(170.0, 0.0)),
    );
    match recording {
        None => {
            if primary.clicked() {
                start_recording(ctx, out);
            }
            if !streaming {
                ui.weak("Connect a base unit to record.");
            }
            if let Some(e) = &refused {
                ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
            }
        }
        Some(r) => {
            if primary.clicked() {
                out.device(Command::StopRecording);
            }
            recording_state(ui, r, out, marker_name);
        }
    }
    skipped_note(ui, status.live_skips);
    udp_controls(ctx, ui, out);
    saved_state(ui, &status.saved, out);
}

/// Start recording: the session's patient and task from the context, the history cleared.
fn start_recording(ctx: &ScreenContext<'_>, out: &mut Actions) {
    let pseudonym = ctx.pseudonym.trim();
    let task = ctx.settings.task.trim();
    let meta = SessionMeta {
        patient_pseudonym: (!pseudonym.is_empty()).then(|| pseudonym.to_owned()),
        task: (!task.is_empty()).then(|| task.to_owned()),
        ..SessionMeta::default()
    };
    out.clear_history();
    out.device(Command::StartRecording {
        root: ctx.sessions_root.to_owned(),
        meta: Box::new(meta),
    });
}

/// The running recording: time, size, markers, folder, Add marker (with its name) and its error.
fn recording_state(
    ui: &mut egui::Ui,
    r: &RecordingStatus,
    out: &mut Actions,
    marker_name: &mut String,
) {
    big_state(
        ui,
        format!("Recording {:.0} s", r.elapsed_s),
        egui::Color32::from_rgb(220, 60, 60),
    );
    let markers = match r.markers {
        1 => "1 marker".to_owned(),
        n => format!("{n} markers"),
    };
    ui.label(format!("{:.1} MB, {markers}", r.bytes as f64 / 1e6));
    ui.weak(r.dir.display().to_string());
    let mut add = false;
    ui.horizontal(|ui| {
        let field = ui
            .add(
                egui::TextEdit::singleline(marker_name)
                    .hint_text(format!("marker {}", r.markers + 1))
                    .desired_width(110.0)
                    .char_limit(60),
            )
            .accessible_name("Marker name");
        let entered = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
        add = ui.button("Add marker").clicked() || entered;
    });
    if add {
        let typed = marker_name.trim();
        let label = if typed.is_empty() {
            format!("marker {}", r.markers + 1)
        } else {
            typed.to_owned()
        };
        marker_name.clear();
        out.device(Command::Marker(label));
    }
    if let Some(e) = &r.error {
        ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
    }
}

/// How much the live view skipped to stay current, once it did.
fn skipped_note(ui: &mut egui::Ui, skips: LiveSkips) {
    if skips.times > 0 {
        ui.add(
            egui::Label::new(
                egui::RichText::new(format!(
                    "The live view fell behind and skipped {:.1} s of data ({} time{}) to stay \
                     current. Recordings keep every sample.",
                    skips.stream_s,
                    skips.times,
                    if skips.times == 1 { "" } else { "s" }
                ))
                .color(egui::Color32::from_rgb(230, 160, 60)),
            )
            .wrap(),
        );
    }
}

/// Where the last recording was saved (with the way to Review), or why it failed.
fn saved_state(ui: &mut egui::Ui, saved: &Option<Result<PathBuf, String>>, out: &mut Actions) {
    match saved {
        Some(Ok(dir)) => {
            ui.colored_label(
                egui::Color32::from_rgb(60, 170, 90),
                format!("Saved: {}", dir.display()),
            );
            if ui.button("Open in Review").clicked() {
                out.review(dir.clone());
            }
        }
        Some(Err(e)) => {
            ui.colored_label(egui::Color32::from_rgb(220, 70, 60), e);
        }
        None => {}
    }
}

/// The real-time output: target field and start/stop (docs/STREAM.md).
fn udp_controls(ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
    let status = ctx.status;
    ui.separator();
    ui.label("Joint angles over UDP (OSC)").on_hover_text(
        "Sends every live joint-angle sample (100 Hz) as one datagram, for a closed-loop controller \
         such as an FES stimulator. Add ?format=binary or &quaternions=1; see docs/STREAM.md.",
    );
    let on = status.udp.as_ref().is_some_and(|u| u.is_sending());
    ui.add_enabled(
        !on,
        egui::TextEdit::singleline(&mut ctx.settings.udp_target).desired_width(200.0),
    )
    .accessible_name("UDP target");
    if on {
        if ui.button("Stop sending").clicked() {
            out.device(Command::SetUdp(None));
        }
    } else if ui.button("Start sending").clicked() {
        let target = ctx.settings.udp_target.trim().to_owned();
        out.device(Command::SetUdp(Some(target)));
    }
    if let Some(u) = &status.udp {
        ui.add(egui::Label::new(u.to_string()).wrap());
    }
    // Remote control before LSL: LSL's status can take two lines, and nothing may move under the
    // pointer when a box is ticked.
    remote_controls(ctx, ui, out);
    lsl_controls(ctx.settings, ui, status, out);
}

/// Remote control over OSC/UDP: on/off and the address (docs/STREAM.md).
fn remote_controls(ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
    let settings = &mut *ctx.settings;
    let before = settings.remote;
    ui.horizontal(|ui| {
        ui.checkbox(&mut settings.remote, "Remote control on")
            .on_hover_text(
                "Lets another program start and stop recordings, set markers, start the \
                 attachment check and ask for the status, by OSC messages over UDP \
                 (docs/STREAM.md). Loopback (127.0.0.1) accepts programs on this computer only.",
            );
        ui.add_enabled(
            !settings.remote,
            egui::TextEdit::singleline(&mut settings.remote_address).desired_width(130.0),
        )
        .accessible_name("Remote control address");
    });
    if settings.remote != before {
        out.set_remote();
    }
    match ctx.remote.clone() {
        Ok(Some((addr, answered))) => {
            ui.label(format!(
                "Listening on udp://{addr}: {answered} command{} answered",
                if answered == 1 { "" } else { "s" }
            ));
        }
        // A line either way, so switching it on moves nothing below it (a click meant for the
        // next control would miss).
        Ok(None) => {
            ui.weak("Remote control is off.");
        }
        Err(e) => {
            ui.add(
                egui::Label::new(
                    egui::RichText::new(e).color(egui::Color32::from_rgb(220, 70, 60)),
                )
                .wrap(),
            );
        }
    }
}

/// The Lab Streaming Layer outlets: on/off and the quaternions (docs/STREAM.md).
fn lsl_controls(
    settings: &mut Settings,
    ui: &mut egui::Ui,
    status: &handmocap_session::acquisition::Status,
    out: &mut Actions,
) {
    let before = (settings.lsl, settings.lsl_quaternions);
    ui.checkbox(&mut settings.lsl, "Publish on Lab Streaming Layer")
        .on_hover_text(
            "Joint angles (100 Hz) and markers (recording start and stop, task, markers, \
             attachment check) as LSL streams named 'handmocap …' with the unit's serial as source \
             id, for LabRecorder. Timestamps come from the sensors' sample clock.",
        );
    ui.add_enabled(
        settings.lsl,
        egui::Checkbox::new(&mut settings.lsl_quaternions, "with segment quaternions"),
    );
    if (settings.lsl, settings.lsl_quaternions) != before {
        let options = settings.lsl.then(|| settings.lsl_options());
        out.device(Command::SetLsl(options));
    }
    // A line either way, so ticking the box moves nothing below it (Remote control).
    match &status.lsl {
        Some(l) => {
            ui.add(egui::Label::new(l.to_string()).wrap());
        }
        None => {
            ui.weak("Not publishing on LSL.");
        }
    }
}

impl LiveScreen {
    fn plot_controls(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) {
        ui.heading("Plots");
        let label = if self.paused.is_some() {
            "Resume"
        } else {
            "Pause"
        };
        if ui.button(label).clicked() {
            self.paused = match self.paused {
                Some(_) => None,
                None => Some(ctx.history.latest().map_or(0.0, |f| f.t_s)),
            };
        }
        ui.horizontal(|ui| {
            ui.label("Window");
            for w in WINDOWS_S {
                ui.selectable_value(&mut ctx.settings.window_s, w, format!("{w:.0} s"));
            }
        });
        ui.horizontal(|ui| {
            for d in JointDof::ALL {
                ui.selectable_value(&mut ctx.settings.dof, d, dof_title(d));
            }
        });
        for (name, joints) in joint_groups() {
            ui.horizontal(|ui| {
                ui.label(egui::RichText::new(name).strong());
                for j in joints {
                    let key = j.name();
                    let mut on = ctx.settings.joints.contains(&key);
                    if ui.checkbox(&mut on, short_joint(j)).changed() {
                        ctx.settings.joints.retain(|k| *k != key);
                        if on {
                            ctx.settings.joints.push(key);
                        }
                    }
                }
            });
        }
    }

    /// The plots: one per digit group that has selected joints, sharing the time axis.
    fn plots(&self, ctx: &ScreenContext<'_>, ui: &mut egui::Ui) {
        let end = match (self.paused, ctx.history.latest()) {
            (Some(t), _) => t,
            (None, Some(f)) => f.t_s,
            (None, None) => 0.0,
        };
        let window = ctx.settings.window_s;
        let groups = selected_groups(&ctx.settings.joints);
        if groups.is_empty() {
            ui.label("Select joints on the left to plot them.");
            return;
        }
        if ctx.history.is_empty() {
            ui.label("Waiting for joint angles…");
        }
        let h =
            ((ui.available_height() - 8.0 * groups.len() as f32) / groups.len() as f32).max(80.0);
        let width_px = ui.available_width().max(100.0) as usize;
        let frames: Vec<&Frame> = ctx.history.window(end, window).collect();
        // The recording's markers, on the plots' stream time.
        let markers: Vec<(f64, String)> =
            ctx.status.recording.as_ref().map_or_else(Vec::new, |r| {
                r.notes
                    .iter()
                    .map(|(t, l)| (r.started_stream_s + t, l.clone()))
                    .collect()
            });
        for (name, joints) in groups {
            let id = format!("plot_{name}");
            let spec = PlotSpec {
                id: &id,
                name,
                joints: &joints,
                dof: ctx.settings.dof,
                x_s: [end - window, end],
                cursor_s: None,
                markers: &markers,
                height: h,
                width_px,
            };
            plot_frames(ui, &frames, spec);
        }
    }
}

/// The preset and hold of the 3D views (persisted).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct HandViewSettings {
    pub preset: ViewPreset,
    pub hold: Hold,
}

/// The posed hand from the newest live frame. The hand model is built once per hand size and side,
/// not every frame.
fn live_scene(ctx: &mut ScreenContext<'_>) -> Option<HandScene> {
    let f = ctx.latest?;
    let world_from_hand = f.world_from_segment[Segment::Hand]?;
    let model = ctx.hand.for_setup(&ctx.status.setup)?;
    let hold = ctx.settings.hand_view.hold;
    let q = held_hand(hold, model.side, world_from_hand, &f.angles);
    let r = reconstruct(model, q, &f.angles, DVec3::ZERO);
    let mut options = SceneOptions::measured(&r);
    for h in &ctx.status.health {
        let Some(seg) = h.segment else { continue };
        if let Some(mark) = options.sensors[seg].as_mut() {
            mark.state = live_sensor_state(h);
        }
    }
    Some(HandScene::new(model, &r, &options))
}

/// A streaming sensor's colour: what is wrong with it now, else ok.
pub fn live_sensor_state(h: &ImuHealth) -> SensorState {
    if h.expected_hz > 0.0 && h.rate_hz < 0.5 * h.expected_hz {
        SensorState::Lost
    } else if h.saturated_recent > 0 {
        SensorState::Saturated
    } else if h.mag_disturbed && !h.mag_learning {
        SensorState::Disturbed
    } else if h.mag_learning {
        // Nothing wrong: the field is accepted once the hand has moved a little.
        SensorState::Plain
    } else {
        SensorState::Ok
    }
}

impl LiveScreen {
    fn hand_3d(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) {
        ui.heading("Hand");
        let Some(scene) = live_scene(ctx) else {
            ui.label("No hand pose yet (the back-of-hand sensor must stream).");
            return;
        };
        let _ = hand_view(
            ui,
            "live",
            scene,
            &mut self.camera,
            &mut ctx.settings.hand_view,
            ctx.has_3d,
        );
    }
}

/// Width / height of the 3D views.
pub const VIEW_ASPECT: f32 = 4.0 / 3.0;

/// The 3D view with its preset and hold choices: framed by the preset (and following the hand) until
/// the user turns, moves or zooms it, which `camera` then keeps; a note without a GPU renderer.
pub fn hand_view(
    ui: &mut egui::Ui,
    id: &str,
    scene: HandScene,
    camera: &mut Option<Camera>,
    view: &mut HandViewSettings,
    has_3d: bool,
) -> Option<(egui::Rect, Camera)> {
    if !has_3d {
        ui.label("3D view unavailable: no wgpu renderer.");
        return None;
    }
    ui.horizontal_wrapped(|ui| {
        for p in ViewPreset::ALL {
            if ui.selectable_label(view.preset == p, p.words()).clicked() {
                view.preset = p;
                *camera = None;
            }
        }
    });
    ui.horizontal(|ui| {
        for h in Hold::ALL {
            if ui.selectable_label(view.hold == h, h.words()).clicked() {
                view.hold = h;
                *camera = None;
            }
        }
        if camera.is_some() && ui.small_button("Reset view").clicked() {
            *camera = None;
        }
    });
    let w = ui.available_width().clamp(200.0, 600.0);
    let fresh = Camera::framed(&scene, view.preset, VIEW_ASPECT);
    let mut cam = camera.unwrap_or(fresh);
    let before = cam;
    let response = ui
        .push_id(id, |ui| {
            crate::render3d::hand_view(ui, egui::vec2(w, w / VIEW_ASPECT), scene, &mut cam)
        })
        .inner;
    if response.double_clicked() {
        *camera = None;
    } else if cam != before {
        *camera = Some(cam);
    }
    let shown = Some((response.rect, cam));
    response.on_hover_text(
        "Skin-coloured segments are measured; grey ones have no sensor and are drawn straight. \
         The boxes are the sensors where the software believes they sit: green ok, amber disturbed \
         magnetic field, orange at full scale, red no data. Drag to turn, shift-drag to move, \
         scroll to zoom, double-click to return to the preset.",
    );
    shown
}

fn values_table(ctx: &ScreenContext<'_>, ui: &mut egui::Ui) {
    ui.heading("Current angles (°)");
    let Some(f) = ctx.latest else {
        ui.label("—");
        return;
    };
    angles_grid(ui, "values", &f.angles, f.heading.as_ref());
}

/// What the heading column means, for its header's tooltip.
const HEADING_HELP: &str = "How well the joint's relative heading is known (one standard \
    deviation). Its ab/adduction, and the flexion of the thumb, depend on it. It comes from the \
    joint's constraint (a finger does not turn about its own long axis) and from the \
    magnetometers where their field is the Earth's. Amber: no usable magnetometer for a while (a \
    metal object or device near the hand); the angle is held by the gyroscopes and constraints, so \
    treat small ab/adduction differences with care until it turns back.";

/// Joints × (flexion, ab/adduction, rotation), measured joints only, with each joint's heading
/// confidence when it is known.
pub fn angles_grid(
    ui: &mut egui::Ui,
    id: &str,
    angles: &JointAngles,
    heading: Option<&HeadingConfidence>,
) {
    let amber = egui::Color32::from_rgb(0xd9, 0x8c, 0x00);
    egui::Grid::new(id)
        .striped(true)
        .num_columns(if heading.is_some() { 5 } else { 4 })
        .show(ui, |ui| {
            for h in ["Joint", "Flex", "Abd", "Rot"] {
                ui.strong(h);
            }
            if heading.is_some() {
                ui.strong("Heading").on_hover_text(HEADING_HELP);
            }
            ui.end_row();
            for j in Joint::all() {
                if let Some(a) = angles.get(j) {
                    ui.label(joint_words(j));
                    for v in a {
                        // −0.04° reads 0.0, not −0.0.
                        let deg = v.to_degrees();
                        let deg = if (deg * 10.0).round() == 0.0 {
                            0.0
                        } else {
                            deg
                        };
                        ui.monospace(format!("{deg:6.1}"));
                    }
                    if let Some(h) = heading {
                        match h.sd_deg[j] {
                            Some(sd) if h.low(j) => {
                                ui.colored_label(amber, format!("±{sd:.1} uncertain"))
                                    .on_hover_text(HEADING_HELP);
                            }
                            Some(sd) => {
                                ui.monospace(format!("±{sd:.1}"))
                                    .on_hover_text(HEADING_HELP);
                            }
                            None => {
                                ui.label("—");
                            }
                        }
                    }
                    ui.end_row();
                }
            }
        });
}

/// A gyroscope bias estimate with less uncertainty than this (1σ, °/s) counts as learned.
const BIAS_LEARNED_DEG_S: f64 = 0.1;

fn health_table(ui: &mut egui::Ui, health: &[ImuHealth]) {
    ui.heading("Sensors");
    if health.is_empty() {
        ui.label("No sensor data yet.");
        return;
    }
    let green = egui::Color32::from_rgb(60, 170, 90);
    let amber = egui::Color32::from_rgb(220, 160, 40);
    let red = egui::Color32::from_rgb(220, 70, 60);
    // Seven columns do not fit the side column on a small screen: they scroll sideways.
    egui::ScrollArea::horizontal().id_salt("health_scroll").show(ui, |ui| {
    egui::Grid::new("health").striped(true).num_columns(7).show(ui, |ui| {
        for (h, tip) in [
            ("Sensor", "Where the IMU is, by the finger assignment in Setup."),
            ("Rate", "ACC/GYR samples per second arriving, against the configured rate."),
            ("Lost", "Samples lost in transfer in the last second (total in brackets)."),
            ("Mag", "Magnetic field: OK, learning (not yet seen under rotation), disturbed (a metal object near; heading is held by the gyroscope, inclination is unaffected), or no data."),
            ("Sat.", "Samples at the accelerometer's or gyroscope's full scale in all: increase the range in Setup if this grows during normal movement."),
            ("Rest", "The sensor is still (the gyroscope bias is learned then)."),
            ("Gyro bias", "The gyroscope's bias as the live filter has learned it, from every rest it saw; subtracted from the live angles and stored with recordings. Grey while still uncertain."),
        ] {
            ui.strong(h).on_hover_text(tip);
        }
        ui.end_row();
        for h in health {
            let name = h.segment.map_or_else(|| h.location.clone(), segment_words);
            ui.label(name).on_hover_text(format!("IMU {} at {}", h.imu, h.location));
            let ok_rate = h.rate_hz >= 0.9 * h.expected_hz;
            ui.colored_label(if ok_rate { green } else { red }, format!("{:.0} Hz", h.rate_hz))
                .on_hover_text(if ok_rate {
                    format!("Full rate ({:.0} Hz configured).", h.expected_hz)
                } else {
                    format!("Fewer samples than the {:.0} Hz configured: check the cable and USB port.", h.expected_hz)
                });
            ui.colored_label(if h.lost_recent == 0 { green } else { red }, format!("{} ({})", h.lost_recent, h.lost_total))
                .on_hover_text("Lost samples are marked as gaps in recordings; nothing is interpolated.");
            let (m, c, tip) = if h.mag_stale {
                ("no data", amber, "No magnetometer samples: heading relies on the gyroscope and drifts slowly.")
            } else if h.mag_learning {
                ("learning", egui::Color32::GRAY, "No field accepted yet: the filter takes the Earth's field once the sensor has turned a little (a still hand keeps it learning). Heading is held by the gyroscope meanwhile; inclination stays correct.")
            } else if h.mag_disturbed {
                ("disturbed", amber, "The field is not the Earth's it learned: a metal object or device is near. Heading is held by the gyroscope meanwhile; inclination stays correct.")
            } else {
                ("OK", green, "The magnetic field looks like the Earth's.")
            };
            ui.colored_label(c, m).on_hover_text(tip);
            ui.colored_label(if h.saturated_recent == 0 { green } else { amber }, h.saturated_recent.to_string())
                .on_hover_text("Full-scale samples: the true value was larger than the range.");
            ui.label(if h.at_rest { "still" } else { "moving" });
            let [x, y, z] = h.gyr_bias_deg_s;
            let bias = (x * x + y * y + z * z).sqrt();
            let text = format!("{bias:.2} °/s");
            let tip = format!(
                "x {x:+.2}, y {y:+.2}, z {z:+.2} °/s (±{:.2} °/s)",
                h.gyr_bias_sigma_deg_s
            );
            if h.gyr_bias_sigma_deg_s < BIAS_LEARNED_DEG_S {
                ui.label(text).on_hover_text(tip);
            } else {
                ui.weak(text)
                    .on_hover_text(format!("{tip}: still being learned; let the hand rest."));
            }
            ui.end_row();
        }
    });
    });
}

#[cfg(test)]
mod tests {
    use super::heading_summary;

    #[test]
    fn a_few_uncertain_joints_are_named_and_many_summed_up() {
        let few = ["index MCP joint".to_owned(), "middle MCP joint".to_owned()];
        let line = heading_summary(&few, 16);
        assert!(
            line.starts_with("Uncertain: index MCP joint, middle MCP joint."),
            "{line}"
        );
        let many: Vec<String> = (0..9).map(|k| format!("joint {k}")).collect();
        let line = heading_summary(&many, 16);
        assert!(line.contains("9 of 16 joints uncertain"), "{line}");
        assert!(
            !line.contains("joint 3"),
            "the list is in the tooltip: {line}"
        );
    }
}
