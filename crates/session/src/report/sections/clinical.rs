//! The clinical summary: TAM per finger, flexion against normal values and movement quality per
//! task, each with its change since the previous session. It prints scores `assessment` computed.

use super::{capitalised, delta, joint_label};
use crate::assessment::SessionMetrics;
use crate::report::Clinical;
use crate::report::flow::{Columns, Flow, ROW_H, Stripes, bold_row, row};
use crate::report::pdf::{Rgb, Stroke};
use handmocap_core::anatomy::Joint;
use handmocap_core::assessment::scores::normal_flexion_deg;

/// The clinical summary: TAM per finger with grade and % of normal, individuation and thumb
/// opposition; each joint's flexion against its normal value; smoothness and speed per task; each
/// with the change since the patient's previous session of the same protocol.
pub(super) fn clinical_section(flow: &mut Flow, c: &Clinical) {
    let m = &c.metrics;
    let prev = c.previous.as_ref().map(|(_, p)| p);
    clinical_intro(flow, c);
    let passive = m.mode == Some(handmocap_core::assessment::Mode::Passive);
    let motion = if passive { "TPM" } else { "TAM" };
    finger_table(flow, m, prev, motion);
    other_hand_note(flow, m, motion);
    flow.gap(3.0);
    flow.muted(&format!(
        "{motion}: sum of MCP, PIP and DIP flexion (thumb: MCP and IP) minus their extension deficits          (ASSH); grade excellent at least 95 % of normal, good above 75 %, fair above 50 %, poor at most 50 %.          Individuation: 1 = the other fingers stay still (Lang & Schieber 2004). Opposition: the          smallest thumb-tip to fingertip distance."
    ));

    flexion_against_normal(flow, m, prev);
    movement_quality(flow, m, prev);
}

/// The heading, the protocol, the session compared with and the source of the normal values.
fn clinical_intro(flow: &mut Flow, c: &Clinical) {
    let m = &c.metrics;
    flow.heading("Clinical summary", 60.0 + 7.0 * ROW_H);
    let protocol = m
        .protocol
        .as_deref()
        .and_then(handmocap_core::assessment::protocol::shipped)
        .map_or("none (the whole session is scored)".to_owned(), |p| p.name);
    flow.key_value("Protocol", &protocol, Rgb::TEXT);
    flow.key_value(
        "Compared with",
        &match &c.previous {
            Some((date, _)) => format!(
                "the patient's previous session with this protocol, {}",
                date.replace('T', " ").trim_end_matches('Z')
            ),
            None => "no earlier session of this patient with this protocol in the store".to_owned(),
        },
        Rgb::TEXT,
    );
    flow.key_value("Normal values", m.normal_source, Rgb::TEXT);
    flow.gap(4.0);
}

/// TAM (TPM) per finger with % of normal and grade, individuation and opposition, each with its
/// change.
fn finger_table(flow: &mut Flow, m: &SessionMetrics, prev: Option<&SessionMetrics>, motion: &str) {
    let cols = Columns::new(&[58.0, 44.0, 48.0, 56.0, 44.0, 74.0, 44.0, 84.0, 43.0]);
    bold_row(
        flow,
        &cols,
        &[
            "Finger".into(),
            format!("{motion} (°)"),
            "% normal".into(),
            "grade".into(),
            "change".into(),
            "individuation".into(),
            "change".into(),
            "opposition (mm)".into(),
            "change".into(),
        ],
    );
    for (k, f) in handmocap_core::anatomy::Finger::ALL.into_iter().enumerate() {
        let Some(s) = m.fingers.get(f.name()) else {
            continue;
        };
        let p = prev.and_then(|p| p.fingers.get(f.name()));
        let tam = s.tam_deg.or(s.tpm_deg);
        let pct = s.tam_percent.or(s.tpm_percent);
        let opt = |v: Option<f64>, d: usize| v.map_or("-".to_owned(), |v| format!("{v:.d$}"));
        row(
            flow,
            &cols,
            &[
                capitalised(f.name()),
                opt(tam, 0),
                opt(pct, 0),
                s.grade.clone().unwrap_or_else(|| "-".into()),
                delta(tam, p.and_then(|p| p.tam_deg.or(p.tpm_deg)), 0, "°"),
                opt(s.individuation, 2),
                delta(s.individuation, p.and_then(|p| p.individuation), 2, ""),
                opt(s.opposition_mm, 0),
                delta(s.opposition_mm, p.and_then(|p| p.opposition_mm), 0, ""),
            ],
            k % 2 == 1,
        );
    }
}

/// The fingers' TAM as a share of the other hand's, where the store holds a session of it.
fn other_hand_note(flow: &mut Flow, m: &SessionMetrics, motion: &str) {
    if let Some((date, side)) = &m.other_hand {
        let shares: Vec<String> = handmocap_core::anatomy::Finger::ALL
            .iter()
            .filter_map(|f| {
                let p = m.fingers.get(f.name())?.percent_of_other_hand?;
                Some(format!("{} {p:.0} %", f.name()))
            })
            .collect();
        flow.gap(3.0);
        flow.paragraph(&format!(
            "{motion} as a share of the {side} hand (session of {}): {}.",
            date.replace('T', " ").trim_end_matches('Z'),
            shares.join(", ")
        ));
    }
}

/// Each joint's largest flexion against its normal value, as a bar.
fn flexion_against_normal(flow: &mut Flow, m: &SessionMetrics, prev: Option<&SessionMetrics>) {
    flow.heading("Flexion against normal", 30.0 + 8.0 * ROW_H);
    let cols = Columns::new(&[90.0, 52.0, 52.0, 46.0, 150.0, 105.0]);
    bold_row(
        flow,
        &cols,
        &[
            "Joint".into(),
            "flexion (°)".into(),
            "normal (°)".into(),
            "%".into(),
            String::new(),
            "extension".into(),
        ],
    );
    let mut stripes = Stripes::default();
    for j in Joint::all() {
        let (Some(r), Some(normal)) = (m.joints.get(&j.name()), normal_flexion_deg(j)) else {
            continue;
        };
        let pct = 100.0 * r.flexion_max_deg / normal;
        let before = prev
            .and_then(|p| p.joints.get(&j.name()))
            .map(|p| p.flexion_max_deg);
        let change = match before {
            Some(b) => format!(
                "  ({}°)",
                super::super::signed_change(r.flexion_max_deg - b, 0)
            ),
            None => String::new(),
        };
        row(
            flow,
            &cols,
            &[
                joint_label(j),
                format!("{:.0}{change}", r.flexion_max_deg),
                format!("{normal:.0}"),
                format!("{pct:.0}"),
                String::new(),
                r.extension.clone(),
            ],
            stripes.next_row(),
        );
        flexion_bar(flow, &cols, pct);
    }
    flow.gap(3.0);
    flow.muted(
        "Bars: the joint's largest flexion as a share of the normal value (the line marks 100 %).",
    );
}

/// The bar in column 4 of the row just drawn: the share `pct` of normal, with 100 % marked.
fn flexion_bar(flow: &mut Flow, cols: &Columns, pct: f64) {
    // The bar: the share of normal, with the normal value marked.
    let y = flow.y - ROW_H;
    let (x0, w) = (cols.left(4) + 6.0, cols.right(4) - cols.left(4) - 12.0);
    let full = w / 1.25;
    let c = flow.canvas();
    let colour = if pct >= 95.0 {
        Rgb::OK
    } else if pct > 50.0 {
        Rgb::CAUTION
    } else {
        Rgb::WARN
    };
    c.fill_rect(
        x0,
        y + 3.5,
        (pct as f32 / 100.0).clamp(0.0, 1.25) * full,
        7.0,
        colour,
    );
    c.line(
        x0 + full,
        y + 1.5,
        x0 + full,
        y + ROW_H - 1.5,
        Stroke::solid(0.8, Rgb::TEXT),
    );
}

/// Smoothness, speed, time and tremor of each task, with the change of its smoothness (nothing
/// without tasks).
fn movement_quality(flow: &mut Flow, m: &SessionMetrics, prev: Option<&SessionMetrics>) {
    if !m.tasks.is_empty() {
        flow.heading("Movement quality per task", 30.0 + 6.0 * ROW_H);
        let cols = Columns::new(&[150.0, 58.0, 50.0, 50.0, 66.0, 60.0, 61.0]);
        bold_row(
            flow,
            &cols,
            &[
                "Task".into(),
                "movements".into(),
                "SPARC".into(),
                "change".into(),
                "peak (°/s)".into(),
                "time (s)".into(),
                "tremor (%)".into(),
            ],
        );
        for (k, t) in m.tasks.iter().enumerate() {
            let before = prev
                .and_then(|p| p.tasks.iter().find(|b| b.id == t.id))
                .and_then(|b| b.sparc);
            let opt = |v: Option<f64>, d: usize| v.map_or("-".to_owned(), |v| format!("{v:.d$}"));
            row(
                flow,
                &cols,
                &[
                    t.name.clone(),
                    format!("{}", t.movements),
                    opt(t.sparc, 2),
                    delta(t.sparc, before, 2, ""),
                    opt(t.peak_speed_deg_s, 0),
                    opt(t.movement_time_s, 2),
                    opt(t.tremor_ratio.map(|r| 100.0 * r), 0),
                ],
                k % 2 == 1,
            );
        }
        flow.gap(3.0);
        flow.muted(
        "SPARC: spectral arc length of each movement's speed (Balasubramanian et al. 2015);              closer to 0 is smoother (healthy about -1.4 to -1.6). Tremor: share of the speed's              power in 4-12 Hz.",
    );
    }
}
