//! The Joint angles over time section: one plot per measured finger and the wrist, with the
//! markers. It picks the curves; `plot` draws them.

use super::{capitalised, joint_label};
use crate::report::SessionData;
use crate::report::flow::{BODY, Flow, MARGIN_X};
use crate::report::font::Font;
use crate::report::pdf::Rgb;
use crate::report::plot::{self, Curve, PlotSpec};
use handmocap_core::anatomy::{Finger, Joint, JointDof};

/// Colours of a finger's three joints and of its first joint's ab/adduction in the plots
/// (distinguishable with the common colour-vision deficiencies).
const JOINT_COLOURS: [Rgb; 3] = [
    Rgb(0.00, 0.45, 0.70),
    Rgb(0.90, 0.50, 0.00),
    Rgb(0.00, 0.60, 0.45),
];
const ABDUCTION_COLOUR: Rgb = Rgb(0.80, 0.40, 0.65);

/// The plotted curves of a finger: flexion of its three joints, and ab/adduction of the first.
fn finger_curves(s: &SessionData, finger: Finger) -> Vec<Curve> {
    let angles = &s.input.series.angles;
    let values = |j: Joint, dof| angles.iter().map(|a| a.deg(j, dof)).collect::<Vec<_>>();
    let joints = finger.joints();
    let mut curves: Vec<Curve> = joints
        .iter()
        .zip(JOINT_COLOURS)
        .map(|(&j, colour)| Curve {
            label: format!("{} flexion", joint_label(j).split(' ').nth(1).unwrap_or("")),
            color: colour,
            dashed: false,
            values: values(j, JointDof::Flexion),
        })
        .collect();
    curves.push(Curve {
        label: format!(
            "{} ab/adduction",
            joint_label(joints[0]).split(' ').nth(1).unwrap_or("")
        ),
        color: ABDUCTION_COLOUR,
        dashed: true,
        values: values(joints[0], JointDof::Adduction),
    });
    curves
}

fn wrist_curves(s: &SessionData) -> Vec<Curve> {
    let angles = &s.input.series.angles;
    let values = |dof| {
        angles
            .iter()
            .map(|a| a.deg(Joint::Wrist, dof))
            .collect::<Vec<_>>()
    };
    vec![
        Curve {
            label: "flexion / extension".to_owned(),
            color: JOINT_COLOURS[0],
            dashed: false,
            values: values(JointDof::Flexion),
        },
        Curve {
            label: "ab/adduction".to_owned(),
            color: ABDUCTION_COLOUR,
            dashed: true,
            values: values(JointDof::Adduction),
        },
    ]
}

pub(super) fn plots_section(flow: &mut Flow, s: &SessionData) {
    const PLOT_H: f32 = 150.0;
    let block = plot::block_height(PLOT_H);
    // Kept with its introduction and the first plot.
    flow.heading("Joint angles over time", block + 50.0);
    flow.paragraph(
        "Flexion of each joint (solid lines) and ab/adduction of the finger's first joint (dashed), in \
         degrees. Dashed vertical lines mark the markers M1, M2, ... listed above.",
    );
    let meta = s.meta();
    let markers: Vec<(f64, String)> = meta
        .markers
        .iter()
        .enumerate()
        .map(|(k, m)| (m.t_s, format!("M{}", k + 1)))
        .collect();
    let measured = |joints: &[Joint]| joints.iter().any(|&j| s.rom[j].is_measured());
    let mut panels: Vec<(String, Vec<Curve>)> = Vec::new();
    let mut unmeasured = Vec::new();
    if measured(&[Joint::Wrist]) {
        panels.push(("Wrist".to_owned(), wrist_curves(s)));
    } else {
        unmeasured.push("wrist".to_owned());
    }
    for f in Finger::ALL {
        if measured(&f.joints()) {
            panels.push((capitalised(f.name()), finger_curves(s, f)));
        } else {
            unmeasured.push(f.name().to_owned());
        }
    }
    if !unmeasured.is_empty() {
        flow.text_block(
            MARGIN_X,
            &format!("Not measured (no plot): {}.", unmeasured.join(", ")),
            Font::Regular,
            BODY,
            Rgb::MUTED,
        );
    }
    for (title, curves) in panels {
        let spec = PlotSpec {
            title,
            t_s: &s.input.series.t_s,
            curves,
            markers: markers.clone(),
            y_label: "angle (°)".to_owned(),
            x_label: "time (s)".to_owned(),
        };
        flow.plot(PLOT_H, &spec);
    }
}
