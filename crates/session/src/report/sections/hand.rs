//! The hand section: the pictures of the 3D hand the app rendered, two to a row with captions. It
//! never renders.

use crate::report::flow::{CONTENT_W, Flow, MARGIN_X};
use crate::report::font::{Font, wrap};
use crate::report::pdf::Rgb;

/// The 3D hand at chosen instants (rendered by the app): side by side, two to a row, each with its
/// caption.
pub(super) fn hand_section(flow: &mut Flow, hands: &[crate::report::HandPicture]) {
    if hands.is_empty() {
        return;
    }
    let gap = 14.0;
    let w = (CONTENT_W - gap) / 2.0;
    let h_of =
        |p: &crate::report::HandPicture| w * p.image.height as f32 / p.image.width.max(1) as f32;
    let row_h = hands.iter().map(h_of).fold(0.0, f32::max) + 30.0;
    flow.heading("The hand", row_h);
    for (row, pair) in hands.chunks(2).enumerate() {
        flow.ensure(row_h);
        let top = flow.y;
        for (k, p) in pair.iter().enumerate() {
            let x = MARGIN_X + k as f32 * (w + gap);
            let index = row * 2 + k;
            let h = h_of(p);
            flow.canvas().image(index, x, top, w, h);
            let lines = wrap(&p.caption, Font::Regular, 8.0, w);
            for (l, line) in lines.iter().enumerate() {
                flow.canvas().text(
                    x,
                    top + h + 11.0 + 10.0 * l as f32,
                    Font::Regular,
                    8.0,
                    Rgb::MUTED,
                    line,
                );
            }
        }
        flow.y = top + row_h;
    }
}
