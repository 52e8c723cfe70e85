//! The report's layout engine: pages filled top to bottom with headings, key-value blocks, wrapped
//! text, table rows and plots, breaking pages so that no row or plot is split. It knows no section
//! and no session: what goes on the pages is `sections`'.

use super::font::{Font, fit, wrap};
use super::pdf::{Canvas, PAGE_H, PAGE_W, Rgb, Stroke};
use super::plot::{self, PlotSpec};

pub(super) const MARGIN_X: f32 = 50.0;
pub(super) const TOP: f32 = 48.0;
pub(super) const BOTTOM: f32 = PAGE_H - 56.0;
pub(super) const CONTENT_W: f32 = PAGE_W - 2.0 * MARGIN_X;
pub(super) const BODY: f32 = 9.0;
pub(super) const LINE: f32 = 12.5;
pub(super) const KEY_W: f32 = 120.0;
pub(super) const ROW_H: f32 = 13.5;

/// Pages filled top to bottom.
pub(super) struct Flow {
    pub(super) pages: Vec<Canvas>,
    pub(super) y: f32,
}

impl Flow {
    pub(super) fn new() -> Flow {
        Flow {
            pages: vec![Canvas::new()],
            y: TOP,
        }
    }

    pub(super) fn canvas(&mut self) -> &mut Canvas {
        if self.pages.is_empty() {
            self.pages.push(Canvas::new());
        }
        let last = self.pages.len() - 1;
        &mut self.pages[last]
    }

    pub(super) fn new_page(&mut self) {
        self.pages.push(Canvas::new());
        self.y = TOP;
    }

    /// Starts a new page unless `h` more points fit on this one.
    pub(super) fn ensure(&mut self, h: f32) {
        if self.y + h > BOTTOM && self.y > TOP {
            self.new_page();
        }
    }

    pub(super) fn gap(&mut self, h: f32) {
        self.y += h;
    }

    /// A section heading, kept on a page with at least `keep` points of what follows.
    pub(super) fn heading(&mut self, text: &str, keep: f32) {
        self.ensure(34.0 + keep);
        if self.y > TOP {
            self.y += 10.0;
        }
        let y = self.y + 13.0;
        self.canvas()
            .text(MARGIN_X, y, Font::Bold, 13.0, Rgb::ACCENT, text);
        self.canvas().line(
            MARGIN_X,
            y + 5.0,
            MARGIN_X + CONTENT_W,
            y + 5.0,
            Stroke::solid(0.6, Rgb::ACCENT),
        );
        self.y = y + 14.0;
    }

    /// Wrapped text from `x` (page coordinates) to the right margin, one page break per line if needed.
    pub(super) fn text_block(&mut self, x: f32, text: &str, font: Font, size: f32, colour: Rgb) {
        let width = MARGIN_X + CONTENT_W - x;
        for line in wrap(text, font, size, width) {
            self.ensure(LINE);
            let y = self.y + size;
            self.canvas().text(x, y, font, size, colour, &line);
            self.y += LINE * size / BODY;
        }
    }

    pub(super) fn paragraph(&mut self, text: &str) {
        self.text_block(MARGIN_X, text, Font::Regular, BODY, Rgb::TEXT);
    }

    pub(super) fn muted(&mut self, text: &str) {
        self.text_block(MARGIN_X, text, Font::Regular, 8.0, Rgb::MUTED);
    }

    /// Starts a table row of `cols`: on a new page unless it fits, with the stripe behind it if
    /// `stripe`. Returns the row's top; the caller sets `y` below the row.
    pub(super) fn row_top(&mut self, cols: &Columns, stripe: bool) -> f32 {
        self.ensure(ROW_H + 2.0);
        let y = self.y;
        if stripe {
            let end = cols.end();
            self.canvas()
                .fill_rect(MARGIN_X, y, end - MARGIN_X, ROW_H, Rgb::STRIPE);
        }
        y
    }

    /// A plot of height `h` across the content width, after a gap and on a new page unless it
    /// fits whole.
    pub(super) fn plot(&mut self, h: f32, spec: &PlotSpec) {
        let block = plot::block_height(h);
        self.gap(10.0);
        self.ensure(block);
        let y = self.y;
        plot::draw(self.canvas(), MARGIN_X, y, CONTENT_W, h, spec);
        self.y = y + block;
    }

    /// The thin rule under a group of a table's rows.
    pub(super) fn group_rule(&mut self, cols: &Columns) {
        let y = self.y;
        let end = cols.end();
        self.canvas()
            .line(MARGIN_X, y, end, y, Stroke::solid(0.4, Rgb::RULE));
    }

    /// A label in the key column and its wrapped value beside it.
    pub(super) fn key_value(&mut self, key: &str, value: &str, colour: Rgb) {
        let lines = wrap(value, Font::Regular, BODY, CONTENT_W - KEY_W);
        self.ensure(LINE * lines.len().min(3) as f32);
        let y = self.y + BODY;
        self.canvas()
            .text(MARGIN_X, y, Font::Bold, BODY, Rgb::MUTED, key);
        for line in lines {
            self.ensure(LINE);
            let y = self.y + BODY;
            self.canvas()
                .text(MARGIN_X + KEY_W, y, Font::Regular, BODY, colour, &line);
            self.y += LINE;
        }
    }
}

/// Left edges of a table's columns and the table's right edge.
pub(super) struct Columns {
    pub(super) x: Vec<f32>,
}

impl Columns {
    pub(super) fn new(widths: &[f32]) -> Columns {
        let mut x = vec![MARGIN_X];
        for w in widths {
            let last = x[x.len() - 1];
            x.push(last + w);
        }
        Columns { x }
    }

    pub(super) fn left(&self, i: usize) -> f32 {
        self.x[i]
    }

    pub(super) fn right(&self, i: usize) -> f32 {
        self.x[i + 1]
    }

    /// The table's right edge.
    pub(super) fn end(&self) -> f32 {
        self.x[self.x.len() - 1]
    }

    pub(super) fn centre(&self, from: usize, to: usize) -> f32 {
        (self.x[from] + self.x[to + 1]) / 2.0
    }
}

/// The two header rows of a table with a joint column and two groups of three number columns.
pub(super) fn table_header(
    flow: &mut Flow,
    cols: &Columns,
    groups: [&str; 2],
    sub: [&str; 3],
    extra: Option<(&str, &str)>,
) {
    flow.ensure(2.0 * ROW_H + ROW_H * 4.0);
    let y = flow.y;
    let c = flow.canvas();
    for (g, label) in groups.iter().enumerate() {
        let (a, b) = (1 + 3 * g, 3 + 3 * g);
        c.text_centred(
            cols.centre(a, b),
            y + 10.0,
            Font::Bold,
            8.5,
            Rgb::TEXT,
            label,
        );
        c.line(
            cols.left(a) + 4.0,
            y + 13.5,
            cols.right(b) - 4.0,
            y + 13.5,
            Stroke::solid(0.5, Rgb::RULE),
        );
        for (k, s) in sub.iter().enumerate() {
            c.text_right(
                cols.right(a + k) - 8.0,
                y + ROW_H + 10.0,
                Font::Bold,
                8.0,
                Rgb::MUTED,
                s,
            );
        }
    }
    c.text(
        cols.left(0),
        y + ROW_H + 10.0,
        Font::Bold,
        8.5,
        Rgb::TEXT,
        "Joint",
    );
    if let Some((top, bottom)) = extra {
        c.text_right(
            cols.right(7) - 4.0,
            y + 10.0,
            Font::Bold,
            8.0,
            Rgb::MUTED,
            top,
        );
        c.text_right(
            cols.right(7) - 4.0,
            y + ROW_H + 10.0,
            Font::Bold,
            8.0,
            Rgb::MUTED,
            bottom,
        );
    }
    let end = cols.end();
    c.line(
        MARGIN_X,
        y + 2.0 * ROW_H + 3.0,
        end,
        y + 2.0 * ROW_H + 3.0,
        Stroke::solid(0.8, Rgb::TEXT),
    );
    flow.y = y + 2.0 * ROW_H + 4.0;
}

/// A table's header row in bold, unstriped.
pub(super) fn bold_row(flow: &mut Flow, cols: &Columns, cells: &[String]) {
    row_in(flow, cols, cells, Font::Bold, false);
}

/// One row of a table, striped if `stripe`.
pub(super) fn row(flow: &mut Flow, cols: &Columns, cells: &[String], stripe: bool) {
    row_in(flow, cols, cells, Font::Regular, stripe);
}

/// Texts at the columns in `font`, the first left-aligned, the rest right-aligned.
fn row_in(flow: &mut Flow, cols: &Columns, cells: &[String], font: Font, stripe: bool) {
    let y = flow.row_top(cols, stripe);
    let c = flow.canvas();
    for (k, cell) in cells.iter().enumerate() {
        let text = fit(cell, font, BODY, cols.right(k) - cols.left(k) - 6.0);
        if k == 0 {
            c.text(cols.left(0) + 2.0, y + 10.0, font, BODY, Rgb::TEXT, &text);
        } else {
            c.text_right(cols.right(k) - 4.0, y + 10.0, font, BODY, Rgb::TEXT, &text);
        }
    }
    flow.y = y + ROW_H;
}

/// Every second row of a table striped, starting unstriped.
#[derive(Default)]
pub(super) struct Stripes(bool);

impl Stripes {
    /// Whether the next row is striped.
    pub(super) fn next_row(&mut self) -> bool {
        let stripe = self.0;
        self.0 = !stripe;
        stripe
    }
}
