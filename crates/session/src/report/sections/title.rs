//! The report's head: the title line with patient, hand, task and date, and the warning box. It
//! draws on the first page only.

use super::{pseudonym, session_date, task};
use crate::report::Report;
use crate::report::flow::{BODY, CONTENT_W, Flow, LINE, MARGIN_X, TOP};
use crate::report::font::{Font, fit, wrap};
use crate::report::pdf::{Rgb, Stroke};

pub(super) fn title(flow: &mut Flow, report: &Report) {
    let meta = report.session.meta();
    let c = flow.canvas();
    c.text(
        MARGIN_X,
        TOP + 16.0,
        Font::Bold,
        18.0,
        Rgb::TEXT,
        "Hand and finger motion report",
    );
    c.text_right(
        MARGIN_X + CONTENT_W,
        TOP + 16.0,
        Font::Regular,
        8.0,
        Rgb::MUTED,
        "handmocap",
    );
    let sub = format!(
        "Patient {}  ·  {} hand  ·  task {}  ·  {}",
        pseudonym(meta),
        meta.side.name(),
        task(meta),
        session_date(meta)
    );
    let sub = fit(&sub, Font::Regular, 10.0, CONTENT_W);
    c.text(MARGIN_X, TOP + 32.0, Font::Regular, 10.0, Rgb::MUTED, &sub);
    flow.y = TOP + 40.0;
}

pub(super) fn warnings(flow: &mut Flow, warnings: &[String]) {
    if warnings.is_empty() {
        return;
    }
    let pad = 8.0;
    let width = CONTENT_W - 2.0 * pad;
    let lines: Vec<Vec<String>> = warnings
        .iter()
        .map(|w| wrap(w, Font::Bold, BODY, width - 10.0))
        .collect();
    let count: usize = lines.iter().map(Vec::len).sum();
    let h = 2.0 * pad + 14.0 + count as f32 * LINE + (warnings.len() - 1) as f32 * 3.0;
    flow.gap(8.0);
    flow.ensure(h);
    let top = flow.y;
    let c = flow.canvas();
    c.fill_rect(MARGIN_X, top, CONTENT_W, h, Rgb::WARN_FILL);
    c.stroke_rect(MARGIN_X, top, CONTENT_W, h, Stroke::solid(1.2, Rgb::WARN));
    c.text(
        MARGIN_X + pad,
        top + pad + 9.0,
        Font::Bold,
        10.0,
        Rgb::WARN,
        "WARNING",
    );
    let mut y = top + pad + 14.0;
    for block in &lines {
        for (k, line) in block.iter().enumerate() {
            if k == 0 {
                c.text(MARGIN_X + pad, y + BODY, Font::Bold, BODY, Rgb::WARN, "!");
            }
            c.text(
                MARGIN_X + pad + 10.0,
                y + BODY,
                Font::Bold,
                BODY,
                Rgb::WARN,
                line,
            );
            y += LINE;
        }
        y += 3.0;
    }
    flow.y = top + h + 4.0;
}
