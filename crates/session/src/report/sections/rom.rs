//! The Range of motion section: the table of each joint's smallest and largest angle and their
//! range, with the share of the time measured. It prints what `report::rom` computed.

use super::{deg, dof_colour, joint_rows, not_measured, printed_range};
use crate::report::SessionData;
use crate::report::flow::{BODY, Columns, Flow, ROW_H, table_header};
use crate::report::font::Font;
use crate::report::pdf::{Canvas, Rgb};
use crate::report::rom::{DofRange, JointRom};
use handmocap_core::anatomy::{Joint, JointDof};

pub(super) fn rom_section(flow: &mut Flow, s: &SessionData) {
    // The whole table stays on one page: intro, two header rows, 16 joints.
    flow.heading("Range of motion", 40.0 + 18.0 * ROW_H + 24.0);
    let first = s.input.series.t_s.first().copied().unwrap_or(0.0);
    let last = s.input.series.t_s.last().copied().unwrap_or(0.0);
    flow.paragraph(&format!(
        "Smallest and largest angle and their difference (range of motion) over the whole session, \
         {first:.1}-{last:.1} s, in degrees (°). Flexion is positive, extension negative; adduction is \
         positive, abduction negative. Values are rounded to whole degrees; range = max - min. Joints \
         without a sensor on both sides are not measured."
    ));
    flow.gap(4.0);
    let cols = Columns::new(&[107.0, 54.0, 54.0, 54.0, 54.0, 54.0, 54.0, 64.0]);
    table_header(
        flow,
        &cols,
        ["Flexion / extension (°)", "Adduction / abduction (°)"],
        ["min", "max", "range"],
        Some(("measured", "of the time")),
    );
    joint_rows(flow, &cols, |canvas, joint, base| {
        rom_row(canvas, &cols, joint, &s.rom[joint], base)
    });
    flow.gap(3.0);
    flow.muted("Grey: ab/adduction of hinge joints (PIP, DIP, thumb IP) is anatomically near 0; it shows measurement error.");
}

/// One joint's row after its name, on the text line at `base`: min, max and range of flexion and of
/// ab/adduction and the share of the time measured, or "not measured".
fn rom_row(c: &mut Canvas, cols: &Columns, joint: Joint, rom: &JointRom, base: f32) {
    if !rom.is_measured() {
        not_measured(c, cols, 0, base);
        return;
    }
    for (g, dof) in [JointDof::Flexion, JointDof::Adduction]
        .into_iter()
        .enumerate()
    {
        let colour = dof_colour(joint, g);
        match rom.dof(dof) {
            Some(d) => dof_cells(c, cols, g, &d, colour, base),
            None => not_measured(c, cols, g, base),
        }
    }
    let coverage = format!("{:.0} %", (rom.coverage() * 100.0).floor());
    let colour = if rom.coverage() < 0.9 {
        Rgb::WARN
    } else {
        Rgb::MUTED
    };
    c.text_right(
        cols.right(7) - 4.0,
        base,
        Font::Regular,
        8.0,
        colour,
        &coverage,
    );
}

/// Min, max and range of one degree of freedom in column group `g`, the range in bold unless
/// greyed.
fn dof_cells(c: &mut Canvas, cols: &Columns, g: usize, d: &DofRange, colour: Rgb, base: f32) {
    let values = [d.min_deg, d.max_deg, printed_range(d)];
    for (k, v) in values.into_iter().enumerate() {
        let font = if k == 2 && colour == Rgb::TEXT {
            Font::Bold
        } else {
            Font::Regular
        };
        c.text_right(
            cols.right(1 + 3 * g + k) - 8.0,
            base,
            font,
            BODY,
            colour,
            &deg(v),
        );
    }
}
