//! The PDF file itself (through `pdf-writer`): A4 pages drawn with real text in the standard Helvetica
//! fonts and vector paths, in layout coordinates measured in points from the top-left corner, and the
//! document structure (catalog, page tree, fonts, document information) around them.

use pdf_writer::types::LineCapStyle;
use pdf_writer::{Content, Finish, Name, Pdf, Rect, Ref, Str, TextStr};

use super::font::{Font, encode};

/// A4 in points.
pub const PAGE_W: f32 = 595.28;
pub const PAGE_H: f32 = 841.89;

/// A colour, components 0..=1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rgb(pub f32, pub f32, pub f32);

impl Rgb {
    pub const TEXT: Rgb = Rgb(0.10, 0.10, 0.12);
    pub const MUTED: Rgb = Rgb(0.40, 0.40, 0.45);
    pub const RULE: Rgb = Rgb(0.75, 0.75, 0.78);
    pub const GRID: Rgb = Rgb(0.88, 0.88, 0.90);
    pub const STRIPE: Rgb = Rgb(0.95, 0.96, 0.97);
    pub const ACCENT: Rgb = Rgb(0.05, 0.30, 0.55);
    pub const WARN: Rgb = Rgb(0.70, 0.08, 0.05);
    pub const CAUTION: Rgb = Rgb(0.85, 0.55, 0.10);
    pub const WARN_FILL: Rgb = Rgb(1.00, 0.93, 0.91);
    pub const OK: Rgb = Rgb(0.05, 0.45, 0.20);
}

/// Stroke style of a path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stroke {
    pub width: f32,
    pub color: Rgb,
    /// Dash and gap lengths, points; `None` for a solid line.
    pub dash: Option<[f32; 2]>,
}

impl Stroke {
    pub fn solid(width: f32, color: Rgb) -> Stroke {
        Stroke {
            width,
            color,
            dash: None,
        }
    }

    pub fn dashed(width: f32, color: Rgb, dash: [f32; 2]) -> Stroke {
        Stroke {
            width,
            color,
            dash: Some(dash),
        }
    }
}

/// One page's drawing. `y` grows downwards from the top edge; text is placed by its baseline.
pub struct Canvas {
    content: Content,
    /// Indices (into the document's images) of the images this page draws.
    images: Vec<usize>,
}

/// An RGB picture placed in the document (e.g. a rendered hand), 8 bits per channel, rows top first.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

impl std::fmt::Debug for Canvas {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Canvas")
            .field("content_bytes", &self.content.len())
            .finish()
    }
}

impl Default for Canvas {
    fn default() -> Self {
        Canvas::new()
    }
}

fn flip(y: f32) -> f32 {
    PAGE_H - y
}

impl Canvas {
    pub fn new() -> Canvas {
        Canvas {
            content: Content::new(),
            images: Vec::new(),
        }
    }

    /// `text` with its left end at `x` and its baseline at `y`.
    pub fn text(&mut self, x: f32, y: f32, font: Font, size: f32, color: Rgb, text: &str) {
        if text.is_empty() {
            return;
        }
        let bytes = encode(text);
        let c = &mut self.content;
        c.set_fill_rgb(color.0, color.1, color.2);
        c.begin_text();
        c.set_font(Name(font.resource().as_bytes()), size);
        c.set_text_matrix([1.0, 0.0, 0.0, 1.0, x, flip(y)]);
        c.show(Str(&bytes));
        c.end_text();
    }

    /// `text` with its right end at `x`.
    pub fn text_right(&mut self, x: f32, y: f32, font: Font, size: f32, color: Rgb, text: &str) {
        let w = font.width(text, size);
        self.text(x - w, y, font, size, color, text);
    }

    /// `text` centred on `x`.
    pub fn text_centred(&mut self, x: f32, y: f32, font: Font, size: f32, color: Rgb, text: &str) {
        let w = font.width(text, size);
        self.text(x - w / 2.0, y, font, size, color, text);
    }

    fn set_stroke(&mut self, s: Stroke) {
        let c = &mut self.content;
        c.set_line_width(s.width);
        c.set_stroke_rgb(s.color.0, s.color.1, s.color.2);
        match s.dash {
            Some(d) => c.set_dash_pattern(d, 0.0),
            None => c.set_dash_pattern([], 0.0),
        };
    }

    pub fn line(&mut self, x1: f32, y1: f32, x2: f32, y2: f32, stroke: Stroke) {
        self.set_stroke(stroke);
        let c = &mut self.content;
        c.move_to(x1, flip(y1));
        c.line_to(x2, flip(y2));
        c.stroke();
    }

    /// Strokes connected runs of points, each run one subpath (runs of one point are dropped).
    pub fn polylines(&mut self, runs: &[Vec<(f32, f32)>], stroke: Stroke) {
        let drawable: Vec<&Vec<(f32, f32)>> = runs.iter().filter(|r| r.len() >= 2).collect();
        if drawable.is_empty() {
            return;
        }
        self.set_stroke(stroke);
        let c = &mut self.content;
        c.set_line_cap(LineCapStyle::RoundCap);
        for run in drawable {
            let (x0, y0) = run[0];
            c.move_to(x0, flip(y0));
            for &(x, y) in &run[1..] {
                c.line_to(x, flip(y));
            }
        }
        c.stroke();
        c.set_line_cap(LineCapStyle::ButtCap);
    }

    /// A filled rectangle with its top-left corner at (`x`, `y`).
    pub fn fill_rect(&mut self, x: f32, y: f32, w: f32, h: f32, color: Rgb) {
        let c = &mut self.content;
        c.set_fill_rgb(color.0, color.1, color.2);
        c.rect(x, flip(y + h), w, h);
        c.fill_nonzero();
    }

    pub fn stroke_rect(&mut self, x: f32, y: f32, w: f32, h: f32, stroke: Stroke) {
        self.set_stroke(stroke);
        let c = &mut self.content;
        c.rect(x, flip(y + h), w, h);
        c.stroke();
    }

    /// Runs `draw` with everything outside the rectangle clipped away.
    pub fn clipped(&mut self, x: f32, y: f32, w: f32, h: f32, draw: impl FnOnce(&mut Canvas)) {
        self.content.save_state();
        self.content.rect(x, flip(y + h), w, h);
        self.content.clip_nonzero();
        self.content.end_path();
        draw(self);
        self.content.restore_state();
    }
}

impl Canvas {
    /// Draws the document's image `index` into the box with its top-left corner at (`x`, `y`).
    pub fn image(&mut self, index: usize, x: f32, y: f32, w: f32, h: f32) {
        self.content.save_state();
        self.content.transform([w, 0.0, 0.0, h, x, flip(y + h)]);
        self.content.x_object(Name(format!("Im{index}").as_bytes()));
        self.content.restore_state();
        if !self.images.contains(&index) {
            self.images.push(index);
        }
    }
}

/// Document information shown by PDF viewers.
#[derive(Clone, Debug, Default)]
pub struct DocInfo {
    pub title: String,
    pub subject: String,
}

/// Writes `pages` as one PDF document.
pub fn write_document(pages: Vec<Canvas>, images: &[RgbImage], info: &DocInfo) -> Vec<u8> {
    let mut pdf = Pdf::new();
    let catalog = Ref::new(1);
    let tree = Ref::new(2);
    let info_ref = Ref::new(3);
    let fonts: Vec<(Font, Ref)> = Font::ALL
        .iter()
        .enumerate()
        .map(|(i, &f)| (f, Ref::new(4 + i as i32)))
        .collect();
    // Images right after the fonts, the pages after them.
    let image_ref = |k: usize| Ref::new(4 + fonts.len() as i32 + k as i32);
    let first_page = 4 + fonts.len() as i32 + images.len() as i32;
    // Page k is object first_page + 2k, its content stream the object after it.
    let page_ref = |k: usize| Ref::new(first_page + 2 * k as i32);

    pdf.catalog(catalog).pages(tree);
    pdf.pages(tree)
        .kids((0..pages.len()).map(page_ref))
        .count(pages.len() as i32);
    pdf.document_info(info_ref)
        .title(TextStr(&info.title))
        .subject(TextStr(&info.subject))
        .creator(TextStr("handmocap"))
        .producer(TextStr(concat!("handmocap ", env!("CARGO_PKG_VERSION"))));
    for &(font, id) in &fonts {
        pdf.type1_font(id)
            .base_font(Name(font.base_font().as_bytes()))
            .encoding_predefined(Name(b"WinAnsiEncoding"));
    }
    for (k, img) in images.iter().enumerate() {
        let want = img.width as usize * img.height as usize * 3;
        let data = if img.rgb.len() == want {
            miniz_oxide::deflate::compress_to_vec_zlib(&img.rgb, 6)
        } else {
            // A malformed picture is drawn as one grey pixel rather than breaking the document.
            miniz_oxide::deflate::compress_to_vec_zlib(&[128, 128, 128], 6)
        };
        let (w, h) = if img.rgb.len() == want {
            (img.width as i32, img.height as i32)
        } else {
            (1, 1)
        };
        let mut x = pdf.image_xobject(image_ref(k), &data);
        x.filter(pdf_writer::Filter::FlateDecode);
        x.width(w);
        x.height(h);
        x.color_space().device_rgb();
        x.bits_per_component(8);
        x.finish();
    }
    for (k, canvas) in pages.into_iter().enumerate() {
        let id = page_ref(k);
        let content_id = Ref::new(id.get() + 1);
        let mut page = pdf.page(id);
        page.parent(tree)
            .media_box(Rect::new(0.0, 0.0, PAGE_W, PAGE_H))
            .contents(content_id);
        let mut resources = page.resources();
        let mut dict = resources.fonts();
        for &(font, fid) in &fonts {
            dict.pair(Name(font.resource().as_bytes()), fid);
        }
        dict.finish();
        if !canvas.images.is_empty() {
            let mut xo = resources.x_objects();
            for &i in canvas.images.iter().filter(|&&i| i < images.len()) {
                xo.pair(Name(format!("Im{i}").as_bytes()), image_ref(i));
            }
            xo.finish();
        }
        resources.finish();
        page.finish();
        pdf.stream(content_id, &canvas.content.finish());
    }
    pdf.finish()
}
