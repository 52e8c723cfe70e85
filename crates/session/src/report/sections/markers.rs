//! The Markers and Notes sections: the recording's markers with their times, and the session's
//! notes, with a note where the standard font cannot show a character.

use crate::recording::SessionMeta;
use crate::report::flow::{BODY, CONTENT_W, Columns, Flow, LINE, MARGIN_X, ROW_H};
use crate::report::font::{Font, fully_encodable, wrap};
use crate::report::pdf::{Rgb, Stroke};

pub(super) fn markers_and_notes(flow: &mut Flow, meta: &SessionMeta) {
    flow.heading("Markers", 2.0 * ROW_H);
    if meta.markers.is_empty() {
        flow.paragraph("No markers were set.");
    } else {
        let cols = Columns::new(&[40.0, 70.0, CONTENT_W - 110.0]);
        let y = flow.y;
        let c = flow.canvas();
        c.text(
            cols.left(0) + 2.0,
            y + 10.0,
            Font::Bold,
            8.5,
            Rgb::TEXT,
            "Marker",
        );
        c.text_right(
            cols.right(1) - 12.0,
            y + 10.0,
            Font::Bold,
            8.5,
            Rgb::TEXT,
            "Time (s)",
        );
        c.text(cols.left(2), y + 10.0, Font::Bold, 8.5, Rgb::TEXT, "Label");
        c.line(
            MARGIN_X,
            y + ROW_H,
            MARGIN_X + CONTENT_W,
            y + ROW_H,
            Stroke::solid(0.8, Rgb::TEXT),
        );
        flow.y = y + ROW_H + 1.0;
        for (k, m) in meta.markers.iter().enumerate() {
            let lines = wrap(&m.label, Font::Regular, BODY, cols.right(2) - cols.left(2));
            for (i, line) in lines.iter().enumerate() {
                flow.ensure(ROW_H);
                let y = flow.y;
                let c = flow.canvas();
                if i == 0 {
                    c.text(
                        cols.left(0) + 2.0,
                        y + 10.0,
                        Font::Bold,
                        BODY,
                        Rgb::TEXT,
                        &format!("M{}", k + 1),
                    );
                    c.text_right(
                        cols.right(1) - 12.0,
                        y + 10.0,
                        Font::Regular,
                        BODY,
                        Rgb::TEXT,
                        &format!("{:.1}", m.t_s),
                    );
                }
                c.text(cols.left(2), y + 10.0, Font::Regular, BODY, Rgb::TEXT, line);
                flow.y = y + ROW_H;
            }
        }
    }
    flow.heading("Notes", 2.0 * LINE);
    if meta.notes.trim().is_empty() {
        flow.paragraph("No notes.");
    } else {
        flow.paragraph(meta.notes.trim());
    }
    let texts = std::iter::once(meta.notes.as_str())
        .chain(meta.markers.iter().map(|m| m.label.as_str()))
        .chain(meta.patient_pseudonym.as_deref())
        .chain(meta.task.as_deref());
    if !texts.into_iter().all(fully_encodable) {
        flow.gap(3.0);
        flow.muted("Characters that the report's standard font cannot show are printed as '?'.");
    }
}
