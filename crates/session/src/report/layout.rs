//! What goes where in the report: the pages' flow (headings, key-value blocks, wrapped text, tables,
//! plots, page breaks that never split a row or a plot, a footer with the page count) and the wording
//! of every section, from a [`Report`].

use super::font::{Font, fit, fully_encodable, wrap};
use super::pdf::{Canvas, DocInfo, PAGE_H, PAGE_W, Rgb, Stroke, write_document};
use super::plot::{self, Curve, PlotSpec};
use super::rom::DofRange;
use super::{RenderedPdf, Report, SessionData};
use crate::derive::reprocess::ReprocessMode;
use crate::recording::{SessionMeta, SessionSource};
use handmocap_core::anatomy::{Finger, Joint, JointDof};
use handmocap_core::assessment::scores::normal_flexion_deg;

const MARGIN_X: f32 = 50.0;
const TOP: f32 = 48.0;
const BOTTOM: f32 = PAGE_H - 56.0;
const CONTENT_W: f32 = PAGE_W - 2.0 * MARGIN_X;
const BODY: f32 = 9.0;
const LINE: f32 = 12.5;
const KEY_W: f32 = 120.0;
const ROW_H: f32 = 13.5;

/// Colours of a finger's three joints and of its first joint's ab/adduction in the plots
/// (distinguishable with the common colour-vision deficiencies).
const JOINT_COLOURS: [Rgb; 3] = [
    Rgb(0.00, 0.45, 0.70),
    Rgb(0.90, 0.50, 0.00),
    Rgb(0.00, 0.60, 0.45),
];
const ABDUCTION_COLOUR: Rgb = Rgb(0.80, 0.40, 0.65);

/// Pages filled top to bottom.
struct Flow {
    pages: Vec<Canvas>,
    y: f32,
}

impl Flow {
    fn new() -> Flow {
        Flow {
            pages: vec![Canvas::new()],
            y: TOP,
        }
    }

    fn canvas(&mut self) -> &mut Canvas {
        if self.pages.is_empty() {
            self.pages.push(Canvas::new());
        }
        let last = self.pages.len() - 1;
        &mut self.pages[last]
    }

    fn new_page(&mut self) {
        self.pages.push(Canvas::new());
        self.y = TOP;
    }

    /// Starts a new page unless `h` more points fit on this one.
    fn ensure(&mut self, h: f32) {
        if self.y + h > BOTTOM && self.y > TOP {
            self.new_page();
        }
    }

    fn gap(&mut self, h: f32) {
        self.y += h;
    }

    /// A section heading, kept on a page with at least `keep` points of what follows.
    fn heading(&mut self, text: &str, keep: f32) {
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
    fn text_block(&mut self, x: f32, text: &str, font: Font, size: f32, colour: Rgb) {
        let width = MARGIN_X + CONTENT_W - x;
        for line in wrap(text, font, size, width) {
            self.ensure(LINE);
            let y = self.y + size;
            self.canvas().text(x, y, font, size, colour, &line);
            self.y += LINE * size / BODY;
        }
    }

    fn paragraph(&mut self, text: &str) {
        self.text_block(MARGIN_X, text, Font::Regular, BODY, Rgb::TEXT);
    }

    fn muted(&mut self, text: &str) {
        self.text_block(MARGIN_X, text, Font::Regular, 8.0, Rgb::MUTED);
    }

    /// A label in the key column and its wrapped value beside it.
    fn key_value(&mut self, key: &str, value: &str, colour: Rgb) {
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

/// The 3D hand at chosen instants (rendered by the app): side by side, two to a row, each with its
/// caption.
fn hand_section(flow: &mut Flow, hands: &[super::HandPicture]) {
    if hands.is_empty() {
        return;
    }
    let gap = 14.0;
    let w = (CONTENT_W - gap) / 2.0;
    let h_of = |p: &super::HandPicture| w * p.image.height as f32 / p.image.width.max(1) as f32;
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

// ---------------------------------------------------------------------------------------------------
// Wording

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

/// A signed change in whole degrees: `+12`, `-3`, `0`.
fn change(v: f64) -> String {
    let r = v.round();
    if r == 0.0 {
        "0".to_owned()
    } else {
        format!("{r:+.0}")
    }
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
        None => "unknown".to_owned(),
    };
    if let Some(d) = &meta.device {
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

/// The units that were connected, by where they sit.
fn sensors(meta: &SessionMeta) -> Vec<String> {
    let mut out = Vec::new();
    let mut without_strip = Vec::new();
    // Slot codes: 0..=4 the strip ports, 5 the base unit, 6 the forearm sensor.
    for u in &meta.units {
        let code = u.slot.code();
        let finger = meta.strip_fingers.get(usize::from(code)).copied().flatten();
        match (code, u.present) {
            (0..=4, true) => out.push(format!(
                "{} strip on port {} (ID {:08X})",
                finger.map_or("unassigned", Finger::name),
                code + 1,
                u.unit_id
            )),
            (0..=4, false) => without_strip.push(format!("{}", code + 1)),
            (5, true) => out.push(format!(
                "base unit on the back of the hand (ID {:08X})",
                u.unit_id
            )),
            (6, true) => out.push(format!("forearm sensor (ID {:08X})", u.unit_id)),
            (6, false) => out.push("no forearm sensor (wrist not measured)".to_owned()),
            _ => {}
        }
    }
    if meta.units.is_empty() {
        for (port, finger) in meta.strip_fingers.iter().enumerate() {
            if let Some(f) = finger {
                out.push(format!("{} strip on port {}", f.name(), port + 1));
            }
        }
    }
    if !without_strip.is_empty() {
        out.push(format!("no strip on port {}", without_strip.join(", ")));
    }
    out
}

/// Sampling settings of the IMUs of connected units, identical settings counted together.
fn sampling(meta: &SessionMeta) -> Vec<String> {
    let mut groups: Vec<(String, usize)> = Vec::new();
    for u in meta.units.iter().filter(|u| u.present) {
        for imu in u.slot.imus() {
            let c = meta.config_of(imu);
            let text = if c.enabled {
                format!(
                    "{:.0} Hz, accelerometer ±{:.0} g, gyroscope ±{:.0} °/s, low-pass {:.0} Hz",
                    c.rate_hz(),
                    c.acc_range.full_scale_g(),
                    c.gyr_range.full_scale_dps(),
                    c.dlpf.gyr_bandwidth_hz()
                )
            } else {
                "disabled".to_owned()
            };
            match groups.iter_mut().find(|(t, _)| *t == text) {
                Some((_, n)) => *n += 1,
                None => groups.push((text, 1)),
            }
        }
    }
    groups
        .into_iter()
        .map(|(t, n)| format!("{n} IMU{}: {t}", if n == 1 { "" } else { "s" }))
        .collect()
}

// ---------------------------------------------------------------------------------------------------
// Sections

fn title(flow: &mut Flow, report: &Report) {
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

fn warnings(flow: &mut Flow, warnings: &[String]) {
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

fn session_section(flow: &mut Flow, report: &Report) {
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

fn configuration_section(flow: &mut Flow, report: &Report) {
    let s = &report.session;
    let meta = s.meta();
    flow.heading("Configuration", 40.0);
    flow.key_value("Sensors", &sensors(meta).join("; "), Rgb::TEXT);
    let sampling = sampling(meta);
    if !sampling.is_empty() {
        flow.key_value("Sampling", &sampling.join("; "), Rgb::TEXT);
    }
    let o = &report.options;
    let estimator = match o.mode {
        ReprocessMode::Offline => "offline estimator (whole recording, forward and backward)",
        ReprocessMode::Online => "live filter replayed (as shown while recording)",
    };
    let corrections = match (&o.kinematics.mounting, o.kinematics.heading_constraints) {
        (Some(_), true) => "mounting calibration and joint heading constraints",
        (Some(_), false) => "mounting calibration",
        (None, true) => "joint heading constraints, nominal mounting",
        (None, false) => "nominal mounting, no corrections",
    };
    flow.key_value(
        "Joint angles",
        &format!(
            "{estimator}; {corrections}; {:.0} Hz",
            s.input.series.rate_hz
        ),
        Rgb::TEXT,
    );
    let rate = s.input.series.rate_hz;
    let calibration = match &s.input.series.mounting {
        None => "not calibrated (nominal sensor mounting)".to_owned(),
        Some(m) => {
            let reference = match &m.reference {
                Some(r) => format!(
                    "reference pose (hand flat, all angles 0) {:.1}-{:.1} s",
                    r.start as f64 / rate,
                    r.end as f64 / rate
                ),
                None => "no reference pose found: flexion offsets are not calibrated".to_owned(),
            };
            let used = m.hinge_fits.iter().filter(|f| f.used).count();
            format!(
                "{reference}; hinge axes estimated for {used} of {} hinge joints",
                m.hinge_fits.len()
            )
        }
    };
    let colour = match &s.input.series.mounting {
        Some(m) if m.reference.is_none() => Rgb::WARN,
        _ => Rgb::TEXT,
    };
    flow.key_value("Calibration", &calibration, colour);
    if o.kinematics.heading_constraints {
        let (text, colour) = heading_note(&s.input.series);
        flow.key_value("Heading", &text, colour);
    }
}

/// The report's note on the joints' heading confidence: where it was low for a second or more.
fn heading_note(series: &crate::derive::angles::AngleSeries) -> (String, Rgb) {
    const SHOWN: usize = 6;
    let stretches = crate::derive::angles::low_heading_stretches(series, 1.0);
    if stretches.is_empty() {
        return (
            "anchored throughout (magnetometers where the field was the Earth's, joint constraints)"
                .to_owned(),
            Rgb::TEXT,
        );
    }
    // Overlapping stretches of different joints are one episode (one magnet, one table).
    let mut sorted = stretches.clone();
    sorted.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut episodes: Vec<(f64, f64, Vec<Joint>)> = Vec::new();
    for (j, a, b) in sorted {
        match episodes.last_mut() {
            Some(e) if a <= e.1 => {
                e.1 = e.1.max(b);
                if !e.2.contains(&j) {
                    e.2.push(j);
                }
            }
            _ => episodes.push((a, b, vec![j])),
        }
    }
    let measured = Joint::all()
        .filter(|j| series.angles.iter().any(|a| a.get(*j).is_some()))
        .count();
    let mut parts: Vec<String> = episodes
        .iter()
        .take(SHOWN)
        .map(|(a, b, joints)| {
            let which = if joints.len() >= measured {
                "all measured joints".to_owned()
            } else {
                let mut joints = joints.clone();
                joints.sort_by_key(|j| Joint::all().position(|k| k == *j));
                joints
                    .iter()
                    .map(|j| handmocap_core::kinematics::attachment::joint_words(*j))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            format!("{a:.1}-{b:.1} s ({which})")
        })
        .collect();
    if episodes.len() > SHOWN {
        parts.push(format!("and {} more", episodes.len() - SHOWN));
    }
    (
        format!(
            "low confidence (magnetic field disturbed, heading held by gyroscopes and constraints; \
             ab/adduction less certain): {}",
            parts.join("; ")
        ),
        Rgb::WARN,
    )
}

fn attachment_section(flow: &mut Flow, meta: &SessionMeta) {
    flow.heading("Attachment check", 30.0);
    match &meta.attachment_check {
        None => flow.key_value("Result", "not performed", Rgb::MUTED),
        Some(check) => {
            let (text, colour) = if check.passed {
                ("passed", Rgb::OK)
            } else {
                ("NOT passed", Rgb::WARN)
            };
            flow.key_value("Result", text, colour);
            if !check.verdict.trim().is_empty() {
                flow.key_value("Verdict", &check.verdict, Rgb::TEXT);
            }
            if let Some([a, b]) = check.flat_pose_s {
                flow.key_value("Flat-hand step", &format!("{a:.1}-{b:.1} s"), Rgb::TEXT);
            }
            for f in &check.findings {
                let colour = if f.ok { Rgb::TEXT } else { Rgb::WARN };
                let mark = if f.ok { "ok" } else { "check" };
                flow.key_value(
                    &capitalised(&f.segment.replace('_', " ")),
                    &format!("{mark}: {}", f.message),
                    colour,
                );
            }
        }
    }
}

/// Left edges of a table's columns and the table's right edge.
struct Columns {
    x: Vec<f32>,
}

impl Columns {
    fn new(widths: &[f32]) -> Columns {
        let mut x = vec![MARGIN_X];
        for w in widths {
            let last = x[x.len() - 1];
            x.push(last + w);
        }
        Columns { x }
    }

    fn left(&self, i: usize) -> f32 {
        self.x[i]
    }

    fn right(&self, i: usize) -> f32 {
        self.x[i + 1]
    }

    fn centre(&self, from: usize, to: usize) -> f32 {
        (self.x[from] + self.x[to + 1]) / 2.0
    }
}

/// The two header rows of a table with a joint column and two groups of three number columns.
fn table_header(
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
    let end = cols.x[cols.x.len() - 1];
    c.line(
        MARGIN_X,
        y + 2.0 * ROW_H + 3.0,
        end,
        y + 2.0 * ROW_H + 3.0,
        Stroke::solid(0.8, Rgb::TEXT),
    );
    flow.y = y + 2.0 * ROW_H + 4.0;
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
        (Some(a), Some(b)) => format!("{:+.digits$}{unit}", a - b),
        _ => "-".to_owned(),
    }
}

/// One row of a table: texts at the columns, the first left-aligned, the rest right-aligned.
fn row(flow: &mut Flow, cols: &Columns, cells: &[String], bold: bool, stripe: bool) {
    flow.ensure(ROW_H + 2.0);
    let y = flow.y;
    let end = cols.x[cols.x.len() - 1];
    let c = flow.canvas();
    if stripe {
        c.fill_rect(MARGIN_X, y, end - MARGIN_X, ROW_H, Rgb::STRIPE);
    }
    let font = if bold { Font::Bold } else { Font::Regular };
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

/// The clinical summary: TAM per finger with grade and % of normal, individuation and thumb
/// opposition; each joint's flexion against its normal value; smoothness and speed per task; each
/// with the change since the patient's previous session of the same protocol.
fn clinical_section(flow: &mut Flow, c: &super::Clinical) {
    let m = &c.metrics;
    let prev = c.previous.as_ref().map(|(_, p)| p);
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
    let passive = m.mode == Some(handmocap_core::assessment::Mode::Passive);
    let motion = if passive { "TPM" } else { "TAM" };
    let cols = Columns::new(&[58.0, 44.0, 48.0, 56.0, 44.0, 74.0, 44.0, 84.0, 43.0]);
    row(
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
        true,
        false,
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
            false,
            k % 2 == 1,
        );
    }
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
    flow.gap(3.0);
    flow.muted(&format!(
        "{motion}: sum of MCP, PIP and DIP flexion (thumb: MCP and IP) minus their extension deficits          (ASSH); grade excellent at least 95 % of normal, good above 75 %, fair above 50 %, poor at most 50 %.          Individuation: 1 = the other fingers stay still (Lang & Schieber 2004). Opposition: the          smallest thumb-tip to fingertip distance. docs/ASSESSMENT.md gives the formulas."
    ));

    // Each joint's largest flexion against its normal value, as a bar.
    flow.heading("Flexion against normal", 30.0 + 8.0 * ROW_H);
    let cols = Columns::new(&[90.0, 52.0, 52.0, 46.0, 150.0, 105.0]);
    row(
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
        true,
        false,
    );
    let mut stripe = false;
    for j in Joint::all() {
        let (Some(r), Some(normal)) = (m.joints.get(&j.name()), normal_flexion_deg(j)) else {
            continue;
        };
        let pct = 100.0 * r.flexion_max_deg / normal;
        let before = prev
            .and_then(|p| p.joints.get(&j.name()))
            .map(|p| p.flexion_max_deg);
        let change = match before {
            Some(b) => format!("  ({:+.0}°)", r.flexion_max_deg - b),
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
            false,
            stripe,
        );
        stripe = !stripe;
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
    flow.gap(3.0);
    flow.muted(
        "Bars: the joint's largest flexion as a share of the normal value (the line marks 100 %).",
    );

    if !m.tasks.is_empty() {
        flow.heading("Movement quality per task", 30.0 + 6.0 * ROW_H);
        let cols = Columns::new(&[150.0, 58.0, 50.0, 50.0, 66.0, 60.0, 61.0]);
        row(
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
            true,
            false,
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
                false,
                k % 2 == 1,
            );
        }
        flow.gap(3.0);
        flow.muted(
            "SPARC: spectral arc length of each movement's speed (Balasubramanian et al. 2015);              closer to 0 is smoother (healthy about -1.4 to -1.6). Tremor: share of the speed's              power in 4-12 Hz.",
        );
    }
}

/// The patient's sessions over time: a table of TAM per finger and trend plots of TAM and of the
/// index finger's ranges.
fn progress_section(flow: &mut Flow, p: &crate::assessment::PatientProgress) {
    flow.new_page();
    flow.heading("Progress over the patient's sessions", 60.0);
    flow.paragraph(&format!(
        "All {} sessions of patient {} in the session store, oldest first, each scored as in the \
         clinical summary. TAM in degrees (TPM for passive protocols).",
        p.sessions.len(),
        p.pseudonym
    ));
    flow.gap(4.0);
    let cols = Columns::new(&[22.0, 98.0, 75.0, 40.0, 52.0, 52.0, 52.0, 52.0, 52.0]);
    let mut header = vec![
        "#".to_owned(),
        "date".into(),
        "protocol / task".into(),
        "side".into(),
    ];
    header.extend(Finger::ALL.iter().map(|f| capitalised(f.name())));
    row(flow, &cols, &header, true, false);
    for (k, s) in p.sessions.iter().enumerate() {
        let mut cells = vec![
            format!("{}", k + 1),
            s.date.replace('T', " ").trim_end_matches('Z').to_owned(),
            s.protocol
                .clone()
                .or_else(|| s.task.clone())
                .unwrap_or_else(|| "-".into()),
            s.side.clone(),
        ];
        cells.extend(Finger::ALL.iter().map(|f| {
            s.tam_deg
                .get(f.name())
                .copied()
                .flatten()
                .map_or("-".to_owned(), |v| format!("{v:.0}"))
        }));
        row(flow, &cols, &cells, false, k % 2 == 1);
    }
    let mut change = vec![
        String::new(),
        "since session 1".into(),
        String::new(),
        String::new(),
    ];
    change.extend(Finger::ALL.iter().map(|f| {
        p.change_since_first_deg
            .get(f.name())
            .copied()
            .flatten()
            .map_or("-".to_owned(), |v| format!("{v:+.0}°"))
    }));
    row(flow, &cols, &change, true, false);
    let x: Vec<f64> = (1..=p.sessions.len()).map(|k| k as f64).collect();
    let colours = [Rgb::ACCENT, Rgb::OK, Rgb::CAUTION, Rgb::WARN, Rgb::MUTED];
    let tam_curves: Vec<Curve> = Finger::ALL
        .iter()
        .zip(colours)
        .map(|(f, color)| Curve {
            label: capitalised(f.name()),
            color,
            dashed: *f == Finger::Thumb,
            values: p
                .sessions
                .iter()
                .map(|s| s.tam_deg.get(f.name()).copied().flatten())
                .collect(),
        })
        .collect();
    let range_curves: Vec<Curve> = Finger::Index
        .joints()
        .iter()
        .zip([Rgb::ACCENT, Rgb::OK, Rgb::CAUTION])
        .map(|(j, color)| Curve {
            label: joint_label(*j),
            color,
            dashed: false,
            values: p
                .sessions
                .iter()
                .map(|s| s.range_deg.get(&j.name()).copied())
                .collect(),
        })
        .collect();
    const PLOT_H: f32 = 150.0;
    let block = plot::block_height(PLOT_H);
    for (title, curves, y_label) in [
        ("TAM per finger", tam_curves, "TAM (°)"),
        ("Index finger: range of flexion", range_curves, "range (°)"),
    ] {
        flow.gap(10.0);
        flow.ensure(block);
        let spec = PlotSpec {
            title: title.to_owned(),
            t_s: &x,
            curves,
            markers: Vec::new(),
            y_label: y_label.to_owned(),
            x_label: "session".to_owned(),
        };
        let y = flow.y;
        plot::draw(flow.canvas(), MARGIN_X, y, CONTENT_W, PLOT_H, &spec);
        flow.y = y + block;
    }
}

fn rom_section(flow: &mut Flow, s: &SessionData) {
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
    let end = cols.x[cols.x.len() - 1];
    let mut stripe = false;
    for group in joint_groups() {
        for joint in group.iter().copied() {
            flow.ensure(ROW_H + 2.0);
            let y = flow.y;
            let rom = Some(&s.rom[joint]);
            let c = flow.canvas();
            if stripe {
                c.fill_rect(MARGIN_X, y, end - MARGIN_X, ROW_H, Rgb::STRIPE);
            }
            stripe = !stripe;
            let base = y + 10.0;
            c.text(
                cols.left(0) + 2.0,
                base,
                Font::Regular,
                BODY,
                Rgb::TEXT,
                &joint_label(joint),
            );
            match rom.filter(|r| r.is_measured()) {
                None => {
                    c.text(
                        cols.left(1) + 8.0,
                        base,
                        Font::Regular,
                        BODY,
                        Rgb::MUTED,
                        "not measured",
                    );
                }
                Some(r) => {
                    for (g, dof) in [JointDof::Flexion, JointDof::Adduction]
                        .into_iter()
                        .enumerate()
                    {
                        // The hinge joints' ab/adduction is anatomically about zero: what shows there
                        // is measurement error, so it is greyed.
                        let colour = if dof == JointDof::Adduction && joint.is_hinge() {
                            Rgb::MUTED
                        } else {
                            Rgb::TEXT
                        };
                        match r.dof(dof) {
                            Some(d) => {
                                let values = [d.min_deg, d.max_deg, printed_range(&d)];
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
                            None => {
                                c.text(
                                    cols.left(1 + 3 * g) + 8.0,
                                    base,
                                    Font::Regular,
                                    BODY,
                                    Rgb::MUTED,
                                    "not measured",
                                );
                            }
                        }
                    }
                    let coverage = format!("{:.0} %", (r.coverage() * 100.0).floor());
                    let colour = if r.coverage() < 0.9 {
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
            }
            flow.y = y + ROW_H;
        }
        let y = flow.y;
        flow.canvas()
            .line(MARGIN_X, y, end, y, Stroke::solid(0.4, Rgb::RULE));
    }
    flow.gap(3.0);
    flow.muted("Grey: ab/adduction of hinge joints (PIP, DIP, thumb IP) is anatomically near 0; it shows measurement error.");
}

fn comparison_section(flow: &mut Flow, report: &Report, c: &super::Comparison) {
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
    let end = cols.x[cols.x.len() - 1];
    let mut stripe = false;
    for group in joint_groups() {
        for joint in group.iter().copied() {
            flow.ensure(ROW_H + 2.0);
            let y = flow.y;
            let ch = &c.changes[joint];
            let canvas = flow.canvas();
            if stripe {
                canvas.fill_rect(MARGIN_X, y, end - MARGIN_X, ROW_H, Rgb::STRIPE);
            }
            stripe = !stripe;
            let base = y + 10.0;
            canvas.text(
                cols.left(0) + 2.0,
                base,
                Font::Regular,
                BODY,
                Rgb::TEXT,
                &joint_label(joint),
            );
            for (g, rc) in [ch.flexion, ch.adduction].into_iter().enumerate() {
                let colour = if g == 1 && joint.is_hinge() {
                    Rgb::MUTED
                } else {
                    Rgb::TEXT
                };
                if rc.earlier.is_none() && rc.this.is_none() {
                    canvas.text(
                        cols.left(1 + 3 * g) + 8.0,
                        base,
                        Font::Regular,
                        BODY,
                        Rgb::MUTED,
                        "not measured",
                    );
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
                        (None, 2) => {
                            canvas.text_right(x, base, Font::Regular, BODY, Rgb::MUTED, "-")
                        }
                        (None, _) => canvas.text_right(
                            x,
                            base,
                            Font::Regular,
                            8.0,
                            Rgb::MUTED,
                            "not measured",
                        ),
                    }
                }
            }
            flow.y = y + ROW_H;
        }
        let y = flow.y;
        flow.canvas()
            .line(MARGIN_X, y, end, y, Stroke::solid(0.4, Rgb::RULE));
    }
}

fn markers_and_notes(flow: &mut Flow, meta: &SessionMeta) {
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

/// The plotted curves of a finger: flexion of its three joints, and ab/adduction of the first.
fn finger_curves(s: &SessionData, finger: Finger) -> Vec<Curve> {
    let angles = &s.input.series.angles;
    let values = |j: Joint, dof| angles.iter().map(|a| a.deg(j, dof)).collect::<Vec<_>>();
    let joints = finger.joints();
    let mut curves: Vec<Curve> = joints
        .iter()
        .zip(JOINT_COLOURS)
        .map(|(&j, colour)| Curve {
            label: format!("{} flexion", joint_label(j).split(' ').nth(1).unwrap_or("")),
            color: colour,
            dashed: false,
            values: values(j, JointDof::Flexion),
        })
        .collect();
    curves.push(Curve {
        label: format!(
            "{} ab/adduction",
            joint_label(joints[0]).split(' ').nth(1).unwrap_or("")
        ),
        color: ABDUCTION_COLOUR,
        dashed: true,
        values: values(joints[0], JointDof::Adduction),
    });
    curves
}

fn wrist_curves(s: &SessionData) -> Vec<Curve> {
    let angles = &s.input.series.angles;
    let values = |dof| {
        angles
            .iter()
            .map(|a| a.deg(Joint::Wrist, dof))
            .collect::<Vec<_>>()
    };
    vec![
        Curve {
            label: "flexion / extension".to_owned(),
            color: JOINT_COLOURS[0],
            dashed: false,
            values: values(JointDof::Flexion),
        },
        Curve {
            label: "ab/adduction".to_owned(),
            color: ABDUCTION_COLOUR,
            dashed: true,
            values: values(JointDof::Adduction),
        },
    ]
}

fn plots_section(flow: &mut Flow, s: &SessionData) {
    const PLOT_H: f32 = 150.0;
    let block = plot::block_height(PLOT_H);
    // Kept with its introduction and the first plot.
    flow.heading("Joint angles over time", block + 50.0);
    flow.paragraph(
        "Flexion of each joint (solid lines) and ab/adduction of the finger's first joint (dashed), in \
         degrees. Dashed vertical lines mark the markers M1, M2, ... listed above.",
    );
    let meta = s.meta();
    let markers: Vec<(f64, String)> = meta
        .markers
        .iter()
        .enumerate()
        .map(|(k, m)| (m.t_s, format!("M{}", k + 1)))
        .collect();
    let measured = |joints: &[Joint]| joints.iter().any(|&j| s.rom[j].is_measured());
    let mut panels: Vec<(String, Vec<Curve>)> = Vec::new();
    let mut unmeasured = Vec::new();
    if measured(&[Joint::Wrist]) {
        panels.push(("Wrist".to_owned(), wrist_curves(s)));
    } else {
        unmeasured.push("wrist".to_owned());
    }
    for f in Finger::ALL {
        if measured(&f.joints()) {
            panels.push((capitalised(f.name()), finger_curves(s, f)));
        } else {
            unmeasured.push(f.name().to_owned());
        }
    }
    if !unmeasured.is_empty() {
        flow.text_block(
            MARGIN_X,
            &format!("Not measured (no plot): {}.", unmeasured.join(", ")),
            Font::Regular,
            BODY,
            Rgb::MUTED,
        );
    }
    for (title, curves) in panels {
        flow.gap(10.0);
        flow.ensure(block);
        let spec = PlotSpec {
            title,
            t_s: &s.input.series.t_s,
            curves,
            markers: markers.clone(),
            y_label: "angle (°)".to_owned(),
            x_label: "time (s)".to_owned(),
        };
        let y = flow.y;
        plot::draw(flow.canvas(), MARGIN_X, y, CONTENT_W, PLOT_H, &spec);
        flow.y = y + block;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heading_note_merges_joints_low_at_the_same_time_into_one_episode() {
        use crate::derive::angles::AngleSeries;
        use handmocap_core::anatomy::{HandModel, PerJoint, PerSegment};
        use handmocap_core::kinematics::{HeadingConfidence, JointAngles};
        let n = 600;
        let t_s: Vec<f64> = (0..n).map(|k| k as f64 / 10.0).collect();
        let (index, ring) = (Joint::Mcp(Finger::Index), Joint::Mcp(Finger::Ring));
        let mut rad = PerJoint::splat(None);
        for j in [index, ring, Joint::Wrist] {
            rad[j] = Some([0.0; 3]);
        }
        let heading = t_s
            .iter()
            .map(|t| {
                let mut sd = PerJoint::splat(None);
                sd[Joint::Wrist] = Some(0.5);
                // Index MCP uncertain 20-35 s, ring MCP 25-40 s: one episode, 20-40 s.
                sd[index] = Some(if (20.0..35.0).contains(t) { 2.0 } else { 0.5 });
                sd[ring] = Some(if (25.0..40.0).contains(t) { 2.0 } else { 0.5 });
                HeadingConfidence {
                    sd_deg: sd,
                    disturbed: PerSegment::splat(false),
                }
            })
            .collect();
        let mut series = AngleSeries {
            rate_hz: 10.0,
            t_s,
            angles: vec![JointAngles { rad }; n],
            world_from_segment: vec![PerSegment::splat(None); n],
            mounting: None,
            heading,
            damage: None,
            model: HandModel::average().unwrap(),
        };
        let (text, colour) = heading_note(&series);
        assert_eq!(colour, Rgb::WARN);
        assert!(
            text.ends_with("20.0-40.0 s (index MCP joint, ring MCP joint)"),
            "{text}"
        );
        for h in &mut series.heading {
            h.sd_deg[index] = Some(0.5);
            h.sd_deg[ring] = Some(0.5);
        }
        assert!(heading_note(&series).0.starts_with("anchored throughout"));
    }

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
