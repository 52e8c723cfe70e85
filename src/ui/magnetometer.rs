//! The Setup screen's magnetometer calibration: which sensors, the directions covered so far on a
//! sphere, each sensor's verdict in words, Save into the local calibration store (the live view and
//! recordings use it from then on) and, after a confirmation, writing a unit's calibration into its
//! own flash.

use super::Actions;
use handmocap_core::anatomy::Finger;
use handmocap_core::imu::LiveMagProgress;
use handmocap_protocol::{ImuId, UnitSlot};
use handmocap_session::acquisition::{
    Command, Connection, MagCalibrationCommand, MagCalibrationStatus, Status,
};

const GREEN: egui::Color32 = egui::Color32::from_rgb(60, 170, 90);
const AMBER: egui::Color32 = egui::Color32::from_rgb(220, 160, 40);
const RED: egui::Color32 = egui::Color32::from_rgb(220, 70, 60);

/// Which sensors a calibration takes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MagTarget {
    #[default]
    All,
    Unit(UnitSlot),
}

/// The section's own state.
#[derive(Clone, Debug, Default)]
pub struct MagState {
    pub target: MagTarget,
    /// The sensor whose sphere is shown (`None`: the one with the fewest directions covered).
    pub sphere: Option<ImuId>,
    /// A write into this unit's flash waits for the clinician's confirmation.
    pub confirm_flash: Option<UnitSlot>,
}

/// "port 2 strip (index finger)", "base unit", "forearm sensor".
pub fn unit_words(slot: UnitSlot, fingers: &[Option<Finger>; 5]) -> String {
    match slot {
        UnitSlot::Port(p) => match fingers.get(usize::from(p)).copied().flatten() {
            Some(Finger::Thumb) => format!("port {} strip (thumb)", p + 1),
            Some(f) => format!("port {} strip ({} finger)", p + 1, f.name()),
            None => format!("port {} strip", p + 1),
        },
        UnitSlot::Base => "base unit".into(),
        UnitSlot::Forearm => "forearm sensor".into(),
    }
}

pub fn section(state: &mut MagState, ui: &mut egui::Ui, status: &Status, out: &mut Actions) {
    ui.heading("Magnetometer calibration");
    ui.label(
        "Needed for a new strip, after a strip was near a magnet, or when the Live screen reports \
         a disturbed field in a room without metal. Hold the hand (or the strip alone) an arm's \
         length from metal and electronics and turn it slowly through all directions: palm down \
         and up, fingers up and down, to each side. It takes about a minute.",
    );
    let present: Vec<UnitSlot> = status
        .units
        .iter()
        .filter(|u| u.present)
        .map(|u| u.slot)
        .collect();
    if let MagTarget::Unit(slot) = state.target
        && !present.contains(&slot)
    {
        state.target = MagTarget::All;
    }
    ui.horizontal(|ui| {
        target_choice(ui, status, state, &present);
        run_buttons(ui, status, state, &present, out);
    });
    let streaming = status.connection == Connection::Streaming;
    if !streaming {
        ui.weak("Connect a base unit to calibrate its magnetometers.");
    } else if status.recording.is_some() {
        ui.colored_label(
            AMBER,
            "Stop the recording to calibrate: saving a calibration restarts the stream.",
        );
    }
    if let Some(m) = &status.mag_calibration {
        progress_and_outcomes(ui, m, state);
    }
    if let Some(e) = &status.calibration_store_error {
        ui.colored_label(AMBER, e);
    }
    stored_units(ui, status, state);
    confirm_flash(ui, status, state, out);
}

/// The drop-down of what to calibrate: all sensors, or one present unit.
fn target_choice(ui: &mut egui::Ui, status: &Status, state: &mut MagState, present: &[UnitSlot]) {
    let fingers = status.setup.strip_fingers;
    ui.label("Calibrate");
    let words = |t: MagTarget| match t {
        MagTarget::All => "all sensors at once".to_owned(),
        MagTarget::Unit(slot) => unit_words(slot, &fingers),
    };
    egui::ComboBox::from_id_salt("mag_target")
        .selected_text(words(state.target))
        .show_ui(ui, |ui| {
            ui.selectable_value(&mut state.target, MagTarget::All, words(MagTarget::All));
            for slot in present {
                let t = MagTarget::Unit(*slot);
                ui.selectable_value(&mut state.target, t, words(t));
            }
        })
        .response
        .accessible_name("Sensors to calibrate");
}

/// Start (again), Stop, and once there are results Save and Discard.
fn run_buttons(
    ui: &mut egui::Ui,
    status: &Status,
    state: &mut MagState,
    present: &[UnitSlot],
    out: &mut Actions,
) {
    let m = status.mag_calibration.as_ref();
    let collecting = m.is_some_and(|m| m.collecting);
    let results = m.is_some_and(|m| !m.sensors.is_empty());
    let streaming = status.connection == Connection::Streaming;
    let recording = status.recording.is_some();
    let start = if results {
        "Start again"
    } else {
        "Start magnetometer calibration"
    };
    if ui
        .add_enabled(
            streaming && !recording && !collecting,
            egui::Button::new(start),
        )
        .clicked()
    {
        let imus: Vec<ImuId> = status
            .setup
            .configs
            .iter()
            .filter(|(i, c)| c.enabled && present.contains(&i.slot()))
            .filter(|(i, _)| match state.target {
                MagTarget::All => true,
                MagTarget::Unit(slot) => i.slot() == slot,
            })
            .map(|(i, _)| *i)
            .collect();
        state.sphere = None;
        out.device(Command::MagCalibration(MagCalibrationCommand::Start(imus)));
    }
    if collecting && ui.button("Stop").clicked() {
        out.device(Command::MagCalibration(MagCalibrationCommand::Stop));
    }
    if results {
        let good = m.map_or(0, |m| m.good());
        if ui
            .add_enabled(
                good > 0 && !recording,
                egui::Button::new(format!("Save calibration ({good} good)")),
            )
            .on_hover_text("Keep the sensors whose verdict is good; the others keep theirs")
            .clicked()
        {
            out.device(Command::MagCalibration(MagCalibrationCommand::Save));
        }
        if ui.button("Discard").clicked() {
            out.device(Command::MagCalibration(MagCalibrationCommand::Discard));
        }
    }
}

/// The sensors' progress beside one sensor's sphere, then what Save and the flash write said.
fn progress_and_outcomes(ui: &mut egui::Ui, m: &MagCalibrationStatus, state: &mut MagState) {
    if !m.sensors.is_empty() {
        ui.horizontal_top(|ui| {
            progress_table(ui, &m.sensors, &mut state.sphere);
            let shown = state
                .sphere
                .and_then(|i| m.sensors.iter().find(|(s, _)| *s == i))
                .or_else(|| {
                    m.sensors
                        .iter()
                        .min_by(|a, b| a.1.coverage_fraction.total_cmp(&b.1.coverage_fraction))
                });
            if let Some((imu, p)) = shown {
                ui.vertical(|ui| {
                    ui.strong(format!("Directions covered: {}", imu.label()));
                    sphere(ui, p);
                    ui.weak("Green: directions the sensor has pointed in. Turn until both halves are green.");
                });
            }
        });
    }
    for (outcome, what) in [(&m.saved, "Not saved"), (&m.flash, "Not written")] {
        match outcome {
            Some(Ok(text)) => {
                ui.colored_label(GREEN, text);
            }
            Some(Err(e)) => {
                ui.colored_label(RED, format!("{what}: {e}"));
            }
            None => {}
        }
    }
}

/// Sensor, samples, directions covered and verdict; a click on a sensor shows its sphere.
fn progress_table(
    ui: &mut egui::Ui,
    sensors: &[(ImuId, LiveMagProgress)],
    shown: &mut Option<ImuId>,
) {
    egui::Grid::new("mag_progress")
        .striped(true)
        .num_columns(5)
        .show(ui, |ui| {
            for h in ["Sensor", "Samples", "Directions", "Offset found", "Verdict"] {
                ui.strong(h);
            }
            ui.end_row();
            for (imu, p) in sensors {
                if ui
                    .selectable_label(*shown == Some(*imu), imu.label())
                    .on_hover_text("Show this sensor's sphere")
                    .accessible_name(format!("Sphere of {}", imu.label()))
                    .clicked()
                {
                    *shown = Some(*imu);
                }
                ui.label(p.samples.to_string());
                ui.add(
                    egui::ProgressBar::new(p.coverage_fraction as f32)
                        .desired_width(110.0)
                        .text(format!("{:.0}%", 100.0 * p.coverage_fraction)),
                );
                // What the calibration in use missed: large on a magnetised strip.
                match &p.fit {
                    Some(f) => ui
                        .label(format!("{:.1} µT", f.calibration.bias_ut.length()))
                        .on_hover_text(
                            "The field offset the calibration in use had not removed (hard iron)",
                        ),
                    None => ui.weak("–"),
                };
                let (text, color) = if p.is_good() {
                    ("good".to_owned(), GREEN)
                } else if p.fit.is_some()
                    && !matches!(
                        p.verdict,
                        handmocap_core::imu::MagCalibrationVerdict::NeedMoreRotation { .. }
                    )
                {
                    (p.message.clone(), RED)
                } else {
                    ("turn further".to_owned(), AMBER)
                };
                ui.colored_label(color, text).on_hover_text(&p.message);
                ui.end_row();
            }
        });
}

/// The sphere of directions as two discs, the upper and the lower half seen from outside, each
/// cell green once covered.
fn sphere(ui: &mut egui::Ui, p: &LiveMagProgress) {
    let r = 64.0;
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(4.0 * r + 36.0, 2.0 * r + 24.0),
        egui::Sense::hover(),
    );
    let painter = ui.painter_at(rect);
    let visuals = ui.visuals();
    let dot = r * 0.12;
    for (k, (name, sign)) in [("upper half", 1.0), ("lower half", -1.0)]
        .into_iter()
        .enumerate()
    {
        let centre = egui::pos2(
            rect.left() + r + 6.0 + k as f32 * (2.0 * r + 24.0),
            rect.top() + r + 2.0,
        );
        painter.circle(
            centre,
            r,
            visuals.extreme_bg_color,
            visuals.widgets.noninteractive.bg_stroke,
        );
        for (c, hit) in &p.cells {
            if c.z * sign < 0.0 {
                continue;
            }
            // The lower half seen from below: mirrored so that neighbours stay neighbours.
            let pos = centre + egui::vec2((c.x * sign) as f32, -(c.y as f32)) * (r - dot);
            let fill = if *hit {
                GREEN
            } else {
                visuals.widgets.inactive.bg_fill
            };
            painter.circle_filled(pos, dot * 0.8, fill);
        }
        painter.text(
            centre + egui::vec2(0.0, r + 4.0),
            egui::Align2::CENTER_TOP,
            name,
            egui::FontId::proportional(12.0),
            visuals.weak_text_color(),
        );
    }
}

/// The units whose calibration comes from this PC's store, each with its flash button.
fn stored_units(ui: &mut egui::Ui, status: &Status, state: &mut MagState) {
    let fingers = status.setup.strip_fingers;
    for u in status.units.iter().filter(|u| u.present) {
        let Some(used) = status
            .calibration_store
            .iter()
            .find(|s| s.unit_id == u.unit_id)
        else {
            continue;
        };
        ui.horizontal(|ui| {
            ui.label(format!(
                "{} ({:08X}): calibration of {} from this PC, used instead of its flash.",
                unit_words(u.slot, &fingers),
                u.unit_id,
                used.created_utc.get(..10).unwrap_or(&used.created_utc)
            ))
            .on_hover_text(&used.note);
            if ui
                .add_enabled(
                    status.recording.is_none() && status.connection == Connection::Streaming,
                    egui::Button::new("Write into its flash…"),
                )
                .on_hover_text("The unit then carries this calibration to any PC")
                .clicked()
            {
                state.confirm_flash = Some(u.slot);
            }
        });
    }
}

/// Asks before a unit's flash is written.
fn confirm_flash(ui: &mut egui::Ui, status: &Status, state: &mut MagState, out: &mut Actions) {
    let Some(slot) = state.confirm_flash else {
        return;
    };
    let Some(unit) = status.units.iter().find(|u| u.slot == slot && u.present) else {
        state.confirm_flash = None;
        return;
    };
    let words = unit_words(slot, &status.setup.strip_fingers);
    let modal = egui::Modal::new(ui.scope_id().with("confirm_flash")).show(ui.ctx(), |ui| {
        ui.heading("Write into the flash?");
        ui.label(format!(
            "The calibration stored on this PC for the {words} (unit {:08X}) replaces what its \
             flash holds. Every PC the unit is used with will then use it. The stream pauses for \
             a moment.",
            unit.unit_id
        ));
        ui.horizontal(|ui| {
            if ui.button("Write into flash").clicked() {
                out.device(Command::MagCalibration(
                    MagCalibrationCommand::WriteToFlash(slot),
                ));
                state.confirm_flash = None;
            }
            if ui.button("Cancel").clicked() {
                state.confirm_flash = None;
            }
        });
    });
    if modal.should_close() {
        state.confirm_flash = None;
    }
}
