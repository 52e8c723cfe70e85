//! The Change in range of motion section: each joint's range in an earlier session and in this one,
//! and the change. It prints the comparison `report` made.

use super::{
    change, deg, dof_colour, joint_rows, not_measured, printed_range, pseudonym, session_date, task,
};
use crate::report::Report;
use crate::report::flow::{BODY, Columns, Flow, MARGIN_X, ROW_H, table_header};
use crate::report::font::Font;
use crate::report::pdf::{Canvas, Rgb};
use crate::report::rom::RomChange;
use handmocap_core::anatomy::Joint;

pub(super) fn comparison_section(flow: &mut Flow, report: &Report, c: &crate::report::Comparison) {
    let earlier = c.earlier.meta();
    flow.heading("Change in range of motion", 80.0 + 18.0 * ROW_H);
    flow.key_value(
        "Compared with",
        &format!(
            "session of {} (patient {}, {} hand, task {}, folder {})",
            session_date(earlier),
            pseudonym(earlier),
            earlier.side.name(),
            task(earlier),
            c.earlier.input.dir.file_name().map_or_else(
                || c.earlier.input.dir.display().to_string(),
                |n| n.to_string_lossy().into_owned()
            )
        ),
        Rgb::TEXT,
    );
    for w in report
        .warnings
        .iter()
        .filter(|w| w.starts_with("Different") || w.contains("pseudonym"))
    {
        flow.text_block(MARGIN_X, w, Font::Bold, BODY, Rgb::WARN);
    }
    for n in &c.notes {
        flow.text_block(MARGIN_X, n, Font::Regular, BODY, Rgb::MUTED);
    }
    flow.paragraph(
        "Range of motion (max - min, degrees) in the comparison session and in this one, and the \
         change: this session minus the comparison session (positive: the range grew).",
    );
    flow.gap(4.0);
    let cols = Columns::new(&[107.0, 64.0, 64.0, 64.0, 64.0, 64.0, 64.0]);
    table_header(
        flow,
        &cols,
        [
            "Flexion / extension range (°)",
            "Adduction / abduction range (°)",
        ],
        ["earlier", "this", "change"],
        None,
    );
    joint_rows(flow, &cols, |canvas, joint, base| {
        change_row(canvas, &cols, joint, &c.changes[joint], base)
    });
}

/// One joint's row after its name, on the text line at `base`: the earlier and this range and the
/// change, for flexion and for ab/adduction.
fn change_row(canvas: &mut Canvas, cols: &Columns, joint: Joint, ch: &RomChange, base: f32) {
    for (g, rc) in [ch.flexion, ch.adduction].into_iter().enumerate() {
        let colour = dof_colour(joint, g);
        if rc.earlier.is_none() && rc.this.is_none() {
            not_measured(canvas, cols, g, base);
            continue;
        }
        let (earlier, this) = (
            rc.earlier.map(|d| printed_range(&d)),
            rc.this.map(|d| printed_range(&d)),
        );
        let cells = [
            earlier.map(deg),
            this.map(deg),
            earlier.zip(this).map(|(e, t)| change(t - e)),
        ];
        for (k, text) in cells.iter().enumerate() {
            let x = cols.right(1 + 3 * g + k) - 8.0;
            match (text, k) {
                (Some(t), 2) if colour == Rgb::TEXT => {
                    canvas.text_right(x, base, Font::Bold, BODY, colour, t)
                }
                (Some(t), _) => canvas.text_right(x, base, Font::Regular, BODY, colour, t),
                (None, 2) => canvas.text_right(x, base, Font::Regular, BODY, Rgb::MUTED, "-"),
                (None, _) => {
                    canvas.text_right(x, base, Font::Regular, 8.0, Rgb::MUTED, "not measured")
                }
            }
        }
    }
}
