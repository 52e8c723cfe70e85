//! The Session section: who, when, which hand and task, how long, recorded from what. It reads
//! the session's metadata only.

use super::{pseudonym, session_date, task};
use crate::recording::{SessionMeta, SessionSource};
use crate::report::Report;
use crate::report::flow::Flow;
use crate::report::pdf::Rgb;

pub(super) fn session_section(flow: &mut Flow, report: &Report) {
    let s = &report.session;
    let meta = s.meta();
    flow.heading("Session", 60.0);
    flow.key_value("Patient (pseudonym)", &pseudonym(meta), Rgb::TEXT);
    flow.key_value("Date", &session_date(meta), Rgb::TEXT);
    flow.key_value("Hand", &hand(meta), Rgb::TEXT);
    flow.key_value("Task", &task(meta), Rgb::TEXT);
    let duration = meta
        .duration_s
        .or_else(|| s.input.series.t_s.last().copied())
        .map_or("unknown".to_owned(), |d| format!("{d:.1} s"));
    let closed = if meta.closed_cleanly {
        ""
    } else {
        " (recording was not closed cleanly)"
    };
    flow.key_value("Duration", &format!("{duration}{closed}"), Rgb::TEXT);
    flow.key_value("Recorded from", &source(meta), Rgb::TEXT);
    let folder = s.input.dir.file_name().map_or_else(
        || s.input.dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    flow.key_value("Session folder", &folder, Rgb::TEXT);
}

fn source(meta: &SessionMeta) -> String {
    let mut s = match &meta.source {
        Some(SessionSource::Sim { config }) => format!(
            "simulated base unit (scenario '{}', seed {})",
            config.scenario.name(),
            config.seed
        ),
        Some(SessionSource::Usb { serial }) => match serial {
            Some(serial) => format!("base unit on USB, serial {serial}"),
            None => "base unit on USB".to_owned(),
        },
        Some(SessionSource::Import(i)) => format!(
            "imported from {} ({}, {} sensors)",
            i.name,
            if i.format == "bids" { "BIDS" } else { "CSV" },
            i.sensors.len()
        ),
        None => "unknown".to_owned(),
    };
    if let Some(d) = meta.device.as_ref().filter(|d| d.serial != "import") {
        s.push_str(&format!(
            "; firmware {}.{}.{}, hardware revision {}",
            d.firmware[0], d.firmware[1], d.firmware[2], d.hardware_revision
        ));
    }
    s
}

fn hand(meta: &SessionMeta) -> String {
    let size = match (meta.hand_length_m, meta.hand_breadth_m) {
        (Some(l), Some(b)) => format!("length {:.0} mm, breadth {:.0} mm", l * 1000.0, b * 1000.0),
        (Some(l), None) => format!("length {:.0} mm", l * 1000.0),
        (None, Some(b)) => format!("breadth {:.0} mm", b * 1000.0),
        (None, None) => "size not entered (average hand)".to_owned(),
    };
    format!("{} hand; {size}", meta.side.name())
}
