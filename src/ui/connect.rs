//! Connect: USB base units (found live, every second) and the simulated base unit with its scenario
//! and an optional simulated attachment problem.

use super::{Actions, Screen, ScreenContext, Settings, big_state};
use handmocap_core::anatomy::{Finger, StripPosition};
use handmocap_protocol::ImuId;
use handmocap_session::acquisition::{Command, Connection, Source, SourceKind, Status};
use handmocap_session::device::sim::{PatientKind, Realism, ScenarioKind, SimConfig};

/// A problem the simulator can be told to have, to practise or test the attachment check.
/// Saved in the settings as the name the picker shows, a string (see its `Serialize`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SimProblem {
    #[default]
    None,
    /// The index finger's middle sensor turned 40° about the finger.
    RotatedSensor,
    /// The thumb and index strips swapped between their fingers.
    SwappedStrips,
    /// A ferromagnetic object near the hand for the middle third, 8 cm from the wrist at its closest.
    MagneticDisturbance,
    /// The same object coming within 4 cm of the wrist (`record --disturbance-cm 4`).
    StrongMagneticDisturbance,
    /// The index strip magnetised since its factory calibration (a magnetometer calibration on the
    /// Setup screen finds it).
    MagnetisedStrip,
}

/// Written as its name, a string. eframe keeps the settings in RON, where an enum variant is written
/// as an identifier, and an identifier cannot hold the names' spaces: with a problem chosen, every
/// save of the settings failed ("Invalid identifier").
impl serde::Serialize for SimProblem {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for SimProblem {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(SimProblemName)
    }
}

/// Reads a [`SimProblem`] from its name.
struct SimProblemName;

impl serde::de::Visitor<'_> for SimProblemName {
    type Value = SimProblem;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the name of a simulated problem, such as \"rotated sensor\"")
    }

    fn visit_str<E: serde::de::Error>(self, name: &str) -> Result<SimProblem, E> {
        SimProblem::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| E::custom(format!("no simulated problem is called '{name}'")))
    }

    /// Settings saved in RON before the problem was written as a string hold a bare identifier, which
    /// RON reads as a unit; the only problem RON could write then was `none`.
    fn visit_unit<E: serde::de::Error>(self) -> Result<SimProblem, E> {
        Ok(SimProblem::None)
    }
}

impl SimProblem {
    pub const ALL: [SimProblem; 6] = [
        SimProblem::None,
        SimProblem::RotatedSensor,
        SimProblem::SwappedStrips,
        SimProblem::MagneticDisturbance,
        SimProblem::StrongMagneticDisturbance,
        SimProblem::MagnetisedStrip,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SimProblem::None => "none",
            SimProblem::RotatedSensor => "rotated sensor",
            SimProblem::SwappedStrips => "swapped strips",
            SimProblem::MagneticDisturbance => "magnetic disturbance",
            SimProblem::StrongMagneticDisturbance => "strong magnetic disturbance",
            SimProblem::MagnetisedStrip => "magnetised strip",
        }
    }

    fn describe(self) -> &'static str {
        match self {
            SimProblem::None => "sensors taped on correctly",
            SimProblem::RotatedSensor => "index finger middle sensor turned 40° around the finger",
            SimProblem::SwappedStrips => "the thumb's strip is on the index finger and vice versa",
            SimProblem::MagneticDisturbance => {
                "a metal object comes near the hand for a while (8 cm from the wrist)"
            }
            SimProblem::StrongMagneticDisturbance => {
                "a metal object comes within 4 cm of the wrist for a while"
            }
            SimProblem::MagnetisedStrip => {
                "the index strip was magnetised after its calibration (calibrate on Setup)"
            }
        }
    }
}

/// The extra hard iron of the "magnetised strip" problem's three sensors, µT.
pub const MAGNETISED_INDEX_STRIP_UT: [[f64; 3]; 3] =
    [[18.0, -12.0, 9.0], [-15.0, 6.0, 14.0], [10.0, 20.0, -8.0]];

/// How close the "strong magnetic disturbance" problem's object comes to the wrist, m.
pub const STRONG_DISTURBANCE_CLOSEST_M: f64 = 0.04;

/// The tremor frequency of a simulated patient whose fingers tremble, Hz (a parkinsonian rest
/// tremor's band is 4-6 Hz).
pub const SIM_TREMOR_HZ: f64 = 5.0;

/// The simulator configuration the settings describe: a live patient (`SimConfig::live`), who
/// follows the Assessment and Attachment check screens and keeps moving when the stream restarts.
pub fn sim_config(settings: &Settings) -> SimConfig {
    let mut c = SimConfig {
        scenario: settings.scenario,
        patient: settings.sim_patient,
        realism_level: settings.sim_realism,
        tremor_hz: settings.sim_tremor.then_some(SIM_TREMOR_HZ),
        live: true,
        ..SimConfig::default()
    };
    match settings.sim_problem {
        SimProblem::None => {}
        SimProblem::RotatedSensor => {
            if let Some(imu) = ImuId::strip(1, StripPosition::Middle) {
                c.rotated_sensors = vec![(imu, 40.0)];
            }
        }
        SimProblem::SwappedStrips => {
            c.strip_fingers[0] = Some(Finger::Index);
            c.strip_fingers[1] = Some(Finger::Thumb);
        }
        SimProblem::MagneticDisturbance => c.magnetic_disturbance = true,
        SimProblem::StrongMagneticDisturbance => {
            c.magnetic_disturbance = true;
            c.disturbance_closest_m = Some(STRONG_DISTURBANCE_CLOSEST_M);
        }
        SimProblem::MagnetisedStrip => {
            c.magnetised_sensors = MAGNETISED_INDEX_STRIP_UT
                .into_iter()
                .zip(StripPosition::ALL)
                .filter_map(|(ut, p)| Some((ImuId::strip(1, p)?, ut)))
                .collect();
        }
    }
    c
}

/// The Connect screen. It has no state of its own: the simulator's choices are settings.
#[derive(Debug, Default)]
pub struct ConnectScreen;

impl ConnectScreen {
    pub fn ui(&mut self, ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui) -> Actions {
        let mut out = Actions::default();
        connection_state(ctx.status, ui, &mut out);
        ui.add_space(12.0);
        ui.separator();
        usb_units(ctx.status, ui, &mut out);
        ui.add_space(12.0);
        ui.separator();
        simulator(ctx, ui, &mut out);
        out
    }
}

/// The connection in big words, and Disconnect while there is something to disconnect.
fn connection_state(status: &Status, ui: &mut egui::Ui, out: &mut Actions) {
    ui.add_space(8.0);
    let (text, color) = super::connection_words(status);
    big_state(ui, text, color);
    if !status.device.is_empty() {
        ui.label(format!("Connected to: {}", status.device));
    }
    if matches!(
        status.connection,
        Connection::Streaming | Connection::Reconnecting(_) | Connection::Connecting
    ) && ui
        .add(egui::Button::new(
            egui::RichText::new("Disconnect").size(16.0),
        ))
        .clicked()
    {
        out.device(Command::Disconnect);
    }
}

/// The base units found on USB, each with its Connect button (which goes on to Setup).
fn usb_units(status: &Status, ui: &mut egui::Ui, out: &mut Actions) {
    ui.heading("Base units on USB");
    match (&status.usb_note, status.usb_devices.is_empty()) {
        (Some(reason), _) => {
            ui.label(format!("USB is not available: {reason}"));
        }
        (None, true) => {
            ui.label("No base unit plugged in. Plug one in: it appears here within a second.");
        }
        (None, false) => {}
    }
    for d in &status.usb_devices {
        ui.horizontal(|ui| {
            ui.label(format!("{} ({})", d.description, d.serial));
            if ui.button(format!("Connect {}", d.serial)).clicked() {
                out.clear_history();
                out.device(Command::Connect(Source::Usb {
                    serial: d.serial.clone(),
                }));
                out.show(Screen::Setup);
            }
        });
    }
}

/// The simulated base unit: its movement, its problem, its patient and (re)connecting it. A change
/// applies at once (the simulator restarts with it), except during a recording.
fn simulator(ctx: &mut ScreenContext<'_>, ui: &mut egui::Ui, out: &mut Actions) {
    ui.heading("Simulated base unit");
    ui.label(
        "A base unit with five strips and the forearm sensor on a simulated patient's hand. It \
         speaks the same protocol as the hardware; use it to try the app or to train. The patient \
         follows the Assessment and Attachment check screens as a person would.",
    );
    let before = sim_config(ctx.settings);
    let recording = ctx.status.recording.is_some();
    ui.add_enabled_ui(!recording, |ui| sim_choices(ctx.settings, ui));
    if recording {
        ui.weak("Stop the recording to change the simulated patient or movement.");
    }
    let on_sim = ctx.status.source == Some(SourceKind::Sim);
    let changed = sim_config(ctx.settings) != before;
    let label = if on_sim {
        "Restart simulator"
    } else {
        "Connect simulator"
    };
    let clicked = ui
        .add(egui::Button::new(egui::RichText::new(label).size(16.0)))
        .clicked();
    if clicked || (changed && on_sim && !recording) {
        out.clear_history();
        out.device(Command::Connect(Source::Sim(sim_config(ctx.settings))));
    }
}

/// The simulator's movement, problem, patient and tremor.
fn sim_choices(settings: &mut Settings, ui: &mut egui::Ui) {
    egui::Grid::new("sim").num_columns(2).show(ui, |ui| {
        ui.label("Movement");
        egui::ComboBox::from_id_salt("scenario")
            .selected_text(settings.scenario.name())
            .show_ui(ui, |ui| {
                for s in ScenarioKind::ALL {
                    ui.selectable_value(&mut settings.scenario, s, s.name())
                        .on_hover_text(s.description());
                }
            })
            .response
            .accessible_name("Movement");
        ui.end_row();
        ui.label("Simulated problem");
        egui::ComboBox::from_id_salt("sim_problem")
            .selected_text(settings.sim_problem.name())
            .show_ui(ui, |ui| {
                for p in SimProblem::ALL {
                    ui.selectable_value(&mut settings.sim_problem, p, p.name())
                        .on_hover_text(p.describe());
                }
            })
            .response
            .accessible_name("Simulated problem");
        ui.end_row();
        ui.label("Simulated patient");
        egui::ComboBox::from_id_salt("sim_patient")
            .selected_text(settings.sim_patient.name())
            .show_ui(ui, |ui| {
                for p in PatientKind::ALL {
                    ui.selectable_value(&mut settings.sim_patient, p, p.name())
                        .on_hover_text(patient_words(p));
                }
            })
            .response
            .accessible_name("Simulated patient");
        ui.end_row();
        ui.label("Realism");
        egui::ComboBox::from_id_salt("sim_realism")
            .selected_text(settings.sim_realism.name())
            .show_ui(ui, |ui| {
                for r in Realism::ALL {
                    ui.selectable_value(&mut settings.sim_realism, r, r.name())
                        .on_hover_text(r.description());
                }
            })
            .response
            .on_hover_text("How far the simulated hand departs from the model the app assumes")
            .accessible_name("Realism");
        ui.end_row();
        ui.label("");
        ui.checkbox(
            &mut settings.sim_tremor,
            format!("Tremor of the fingers ({SIM_TREMOR_HZ:.0} Hz)"),
        );
        ui.end_row();
    });
}

/// What each simulated patient's hand does (docs/ASSESSMENT.md, the impairment model).
fn patient_words(p: PatientKind) -> &'static str {
    match p {
        PatientKind::Healthy => "full range of motion, fingers move on their own",
        PatientKind::StrokeMild => {
            "after a mild stroke: 85 % of the flexion, small extension deficits, some coupling \
             of the fingers, slower"
        }
        PatientKind::StrokeModerate => {
            "after a moderate stroke: 60 % of the flexion, extension deficits up to 25°, strong \
             coupling, much slower"
        }
    }
}
