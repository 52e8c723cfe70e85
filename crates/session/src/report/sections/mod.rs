//! The report's sections in their order, the page footer and the document's metadata, and the
//! wording the sections share (names, dates, whole degrees). Each section owns one file; none of
//! them writes PDF syntax (that is `pdf`'s) or decides page breaks (that is `flow`'s).

mod attachment;
mod clinical;
mod comparison;
mod configuration;
mod hand;
mod markers;
mod plots;
mod progress;
mod rom;
mod session;
mod title;

use attachment::attachment_section;
use clinical::clinical_section;
use comparison::comparison_section;
use configuration::configuration_section;
use hand::hand_section;
use markers::markers_and_notes;
use plots::plots_section;
use progress::progress_section;
use rom::rom_section;
use session::session_section;
use title::{title, warnings};

use crate::recording::SessionMeta;
use crate::report::flow::{BODY, CONTENT_W, Columns, Flow, MARGIN_X, ROW_H, Stripes};
use crate::report::font::{Font, fit};
use crate::report::pdf::{Canvas, DocInfo, PAGE_H, Rgb, Stroke, write_document};
use crate::report::rom::DofRange;
use crate::report::{RenderedPdf, Report};
use handmocap_core::anatomy::{Finger, Joint};

/// Lays out and writes the whole report.
pub fn render(report: &Report) -> RenderedPdf {
    let mut flow = Flow::new();
    title(&mut flow, report);
    warnings(&mut flow, &report.warnings);
    if let Some(c) = &report.clinical {
        clinical_section(&mut flow, c);
    }
    session_section(&mut flow, report);
    configuration_section(&mut flow, report);
    attachment_section(&mut flow, report.session.meta());
    rom_section(&mut flow, &report.session);
    hand_section(&mut flow, &report.hands);
    if let Some(c) = &report.comparison {
        comparison_section(&mut flow, report, c);
    }
    markers_and_notes(&mut flow, report.session.meta());
    plots_section(&mut flow, &report.session);
    if let Some(p) = &report.progress {
        progress_section(&mut flow, p);
    }

    let meta = report.session.meta();
    let total = flow.pages.len();
    let footer_left = format!(
        "handmocap report  ·  patient {}  ·  session {}  ·  task {}",
        pseudonym(meta),
        session_date(meta),
        task(meta)
    );
    for (k, page) in flow.pages.iter_mut().enumerate() {
        let y = PAGE_H - 34.0;
        page.line(
            MARGIN_X,
            y - 10.0,
            MARGIN_X + CONTENT_W,
            y - 10.0,
            Stroke::solid(0.4, Rgb::RULE),
        );
        let right = format!("page {} of {total}", k + 1);
        let right_w = Font::Regular.width(&right, 7.5);
        let left = fit(&footer_left, Font::Regular, 7.5, CONTENT_W - right_w - 12.0);
        page.text(MARGIN_X, y, Font::Regular, 7.5, Rgb::MUTED, &left);
        page.text_right(
            MARGIN_X + CONTENT_W,
            y,
            Font::Regular,
            7.5,
            Rgb::MUTED,
            &right,
        );
    }
    let info = DocInfo {
        title: format!(
            "Hand motion report - {} - {}",
            pseudonym(meta),
            session_date(meta)
        ),
        subject: format!("Range of motion, task {}", task(meta)),
    };
    RenderedPdf {
        pages: total,
        bytes: write_document(
            flow.pages,
            &report
                .hands
                .iter()
                .map(|h| h.image.clone())
                .collect::<Vec<_>>(),
            &info,
        ),
    }
}

fn pseudonym(meta: &SessionMeta) -> String {
    match meta.patient_pseudonym.as_deref().map(str::trim) {
        Some(p) if !p.is_empty() => p.to_owned(),
        _ => "not entered".to_owned(),
    }
}

fn task(meta: &SessionMeta) -> String {
    match meta.task.as_deref().map(str::trim) {
        Some(t) if !t.is_empty() => t.to_owned(),
        _ => "not entered".to_owned(),
    }
}

/// `2026-03-10 09:41 UTC` from the stored RFC 3339 time, the stored text if it is not one.
fn session_date(meta: &SessionMeta) -> String {
    match humantime::parse_rfc3339_weak(&meta.created_utc) {
        Ok(t) => {
            let s = humantime::format_rfc3339_seconds(t).to_string();
            match (s.get(0..10), s.get(11..16)) {
                (Some(d), Some(hm)) => format!("{d} {hm} UTC"),
                _ => s,
            }
        }
        Err(_) if meta.created_utc.trim().is_empty() => "unknown".to_owned(),
        Err(_) => meta.created_utc.clone(),
    }
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(first) => first.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

/// The clinical name of a joint: `Index PIP`, `Thumb CMC`, `Wrist`.
pub fn joint_label(joint: Joint) -> String {
    match joint {
        Joint::Wrist => "Wrist".to_owned(),
        Joint::ThumbCmc => "Thumb CMC".to_owned(),
        Joint::ThumbMcp => "Thumb MCP".to_owned(),
        Joint::ThumbIp => "Thumb IP".to_owned(),
        Joint::Mcp(f) => format!("{} MCP", capitalised(f.name())),
        Joint::Pip(f) => format!("{} PIP", capitalised(f.name())),
        Joint::Dip(f) => format!("{} DIP", capitalised(f.name())),
    }
}

/// Whole degrees, never `-0`.
fn deg(v: f64) -> String {
    let r = v.round();
    if r == 0.0 {
        "0".to_owned()
    } else {
        format!("{r:.0}")
    }
}

/// The range as printed: the difference of the printed (rounded) extremes, so every row adds up.
fn printed_range(d: &DofRange) -> f64 {
    d.max_deg.round() - d.min_deg.round()
}

/// "not measured" in the first cell of a joint row's value group `group` (0 flexion, 1 ab/adduction).
fn not_measured(c: &mut Canvas, cols: &Columns, group: usize, base: f32) {
    c.text(
        cols.left(1 + 3 * group) + 8.0,
        base,
        Font::Regular,
        BODY,
        Rgb::MUTED,
        "not measured",
    );
}

/// The colour of a joint's values in `group` (0 flexion, 1 ab/adduction): a hinge joint's
/// ab/adduction is anatomically about zero, so what shows there is measurement error, greyed.
fn dof_colour(joint: Joint, group: usize) -> Rgb {
    if group == 1 && joint.is_hinge() {
        Rgb::MUTED
    } else {
        Rgb::TEXT
    }
}

/// A signed change in whole degrees: `+12`, `-3`, `0`.
fn change(v: f64) -> String {
    super::signed_change(v, 0)
}

/// A table's body of one row per joint, grouped (the wrist, then each finger's joints) with a rule
/// under each group and every second row striped: each row the joint's name, then what `cells`
/// draws on the row's text line.
fn joint_rows(flow: &mut Flow, cols: &Columns, mut cells: impl FnMut(&mut Canvas, Joint, f32)) {
    let mut stripes = Stripes::default();
    for group in joint_groups() {
        for joint in group {
            let y = flow.row_top(cols, stripes.next_row());
            let base = y + 10.0;
            let c = flow.canvas();
            c.text(
                cols.left(0) + 2.0,
                base,
                Font::Regular,
                BODY,
                Rgb::TEXT,
                &joint_label(joint),
            );
            cells(c, joint, base);
            flow.y = y + ROW_H;
        }
        flow.group_rule(cols);
    }
}

/// Joints grouped for tables: the wrist, then each finger's joints.
fn joint_groups() -> Vec<Vec<Joint>> {
    let mut groups = vec![vec![Joint::Wrist]];
    groups.extend(Finger::ALL.iter().map(|f| f.joints().to_vec()));
    groups
}

/// A change against the previous session, signed, or a dash.
fn delta(now: Option<f64>, before: Option<f64>, digits: usize, unit: &str) -> String {
    match (now, before) {
        (Some(a), Some(b)) => format!("{}{unit}", super::signed_change(a - b, digits)),
        _ => "-".to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_labels_are_clinical_names() {
        assert_eq!(joint_label(Joint::Pip(Finger::Index)), "Index PIP");
        assert_eq!(joint_label(Joint::ThumbCmc), "Thumb CMC");
        assert_eq!(joint_label(Joint::Dip(Finger::Little)), "Little DIP");
        assert_eq!(joint_label(Joint::Wrist), "Wrist");
    }

    #[test]
    fn degrees_are_whole_and_never_negative_zero() {
        assert_eq!(deg(-0.4), "0");
        assert_eq!(deg(94.6), "95");
        assert_eq!(deg(-12.5), "-13");
        assert_eq!(change(39.6), "+40");
        assert_eq!(change(-3.2), "-3");
        assert_eq!(change(0.3), "0");
        assert_eq!(change(-0.3), "0");
        assert_eq!(super::super::signed_change(-0.04, 1), "0.0");
        assert_eq!(super::super::signed_change(-0.06, 1), "-0.1");
    }

    #[test]
    fn dates_show_day_and_minute_in_utc() {
        let meta = SessionMeta {
            created_utc: "2026-03-10T09:41:27Z".to_owned(),
            ..SessionMeta::default()
        };
        assert_eq!(session_date(&meta), "2026-03-10 09:41 UTC");
        let odd = SessionMeta {
            created_utc: "last Tuesday".to_owned(),
            ..SessionMeta::default()
        };
        assert_eq!(session_date(&odd), "last Tuesday");
    }
}
