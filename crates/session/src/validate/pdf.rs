//! The validation as a PDF: a first page with what was compared and the table of every joint
//! angle's agreement, then a page per digit (and one for the wrist) with, per joint, the session's
//! and the reference's flexion over time and the Bland–Altman plot of their differences.

use handmocap_core::anatomy::{Finger, Joint, JointDof};

use super::{Agreement, Paired, Validation};
use crate::report::font::Font;
use crate::report::pdf::{Canvas, DocInfo, PAGE_H, PAGE_W, Rgb, Stroke, write_document};
use crate::report::plot::{self, Curve, PlotSpec};

const MARGIN: f32 = 50.0;
const TOP: f32 = 56.0;
const ROW: f32 = 13.0;
const SESSION: Rgb = Rgb(0.05, 0.30, 0.55);
const REFERENCE: Rgb = Rgb(0.80, 0.35, 0.05);

/// The whole document.
pub fn document(v: &Validation) -> Vec<u8> {
    let mut pages = vec![summary_page(v)];
    let groups: Vec<(String, Vec<Joint>)> =
        std::iter::once(("Wrist".to_owned(), vec![Joint::Wrist]))
            .chain(Finger::ALL.map(|f| {
                let mut name = f.name().to_owned();
                name[..1].make_ascii_uppercase();
                (name, f.joints().to_vec())
            }))
            .collect();
    for (name, joints) in groups {
        pages.push(finger_page(v, &name, &joints));
    }
    let n = pages.len();
    for (k, page) in pages.iter_mut().enumerate() {
        page.text_right(
            PAGE_W - MARGIN,
            PAGE_H - 30.0,
            Font::Regular,
            8.0,
            Rgb::MUTED,
            &format!("handmocap validation - page {} of {n}", k + 1),
        );
    }
    let info = DocInfo {
        title: format!("Agreement of {} with {}", v.session, v.reference),
        subject: "Joint angles against a reference".to_owned(),
    };
    write_document(pages, &[], &info)
}

fn summary_page(v: &Validation) -> Canvas {
    let mut c = Canvas::new();
    let mut y = TOP;
    c.text(
        MARGIN,
        y,
        Font::Bold,
        16.0,
        Rgb::TEXT,
        "Agreement with a reference",
    );
    y += 24.0;
    let (from, to) = v.compared_s();
    let lines = [
        ("Session", format!("{} ({} angles)", v.session, v.mode)),
        (
            "Reference",
            format!(
                "{} ({} instants, {:.2}-{:.2} s)",
                v.reference, v.reference_instants, v.reference_span_s.0, v.reference_span_s.1
            ),
        ),
        ("Alignment", v.alignment_words()),
        (
            "Compared",
            format!("{from:.2}-{to:.2} s session time; differences are session - reference"),
        ),
    ];
    for (key, value) in lines {
        c.text(MARGIN, y, Font::Bold, 9.0, Rgb::TEXT, key);
        let value =
            crate::report::font::fit(&value, Font::Regular, 9.0, PAGE_W - 2.0 * MARGIN - 70.0);
        c.text(MARGIN + 70.0, y, Font::Regular, 9.0, Rgb::TEXT, &value);
        y += ROW;
    }
    table(&mut c, v, y + 10.0);
    c
}

/// The table of every joint angle's agreement from `y` down.
fn table(c: &mut Canvas, v: &Validation, mut y: f32) {
    let cols: [(&str, f32); 9] = [
        ("joint", 0.0),
        ("angle", 70.0),
        ("n", 155.0),
        ("RMSE", 200.0),
        ("bias", 245.0),
        ("95% limits", 315.0),
        ("max |e|", 370.0),
        ("at s", 415.0),
        ("r", 455.0),
    ];
    for (k, (name, x)) in cols.iter().enumerate() {
        if k < 2 {
            c.text(MARGIN + x, y, Font::Bold, 8.5, Rgb::TEXT, name);
        } else {
            c.text_right(MARGIN + x + 30.0, y, Font::Bold, 8.5, Rgb::TEXT, name);
        }
    }
    y += 4.0;
    c.line(MARGIN, y, PAGE_W - MARGIN, y, Stroke::solid(0.6, Rgb::RULE));
    y += ROW - 2.0;
    for (k, (a, _)) in v.comparison.agreements.iter().enumerate() {
        if y > PAGE_H - 70.0 {
            c.text(
                MARGIN,
                y,
                Font::Regular,
                8.0,
                Rgb::MUTED,
                "(the JSON output lists the rest)",
            );
            break;
        }
        if k % 2 == 1 {
            c.fill_rect(MARGIN, y - 9.5, PAGE_W - 2.0 * MARGIN, ROW, Rgb::STRIPE);
        }
        let r = a.correlation.map_or("-".to_owned(), |r| format!("{r:.3}"));
        let cells = [
            a.joint.clone(),
            a.dof.name().to_owned(),
            a.n.to_string(),
            format!("{:.2}°", a.rmse_deg),
            format!("{:+.2}°", a.bias_deg),
            format!("{:.1} … {:.1}°", a.loa_low_deg, a.loa_high_deg),
            format!("{:.2}°", a.max_abs_deg),
            format!("{:.2}", a.max_at_s),
            r,
        ];
        for (k, ((_, x), text)) in cols.iter().zip(&cells).enumerate() {
            if k < 2 {
                c.text(MARGIN + x, y, Font::Regular, 8.5, Rgb::TEXT, text);
            } else {
                c.text_right(MARGIN + x + 30.0, y, Font::Regular, 8.5, Rgb::TEXT, text);
            }
        }
        y += ROW;
    }
    if !v.comparison.unmeasured.is_empty() {
        y += 6.0;
        let text = format!(
            "Not measured by the session: {}",
            v.comparison.unmeasured.join(", ")
        );
        let text = crate::report::font::fit(&text, Font::Regular, 8.5, PAGE_W - 2.0 * MARGIN);
        c.text(MARGIN, y, Font::Regular, 8.5, Rgb::WARN, &text);
    }
}

fn finger_page(v: &Validation, name: &str, joints: &[Joint]) -> Canvas {
    let mut c = Canvas::new();
    c.text(
        MARGIN,
        TOP,
        Font::Bold,
        14.0,
        Rgb::TEXT,
        &format!("{name}: flexion"),
    );
    let curves_w = 300.0;
    let ba_x = MARGIN + curves_w + 20.0;
    let ba_w = PAGE_W - MARGIN - ba_x;
    let plot_h = 150.0;
    let mut y = TOP + 16.0;
    for &joint in joints {
        let found = v
            .comparison
            .agreements
            .iter()
            .find(|(a, _)| a.joint == joint.name() && a.dof == JointDof::Flexion);
        match found {
            Some((a, p)) => {
                let spec = PlotSpec {
                    title: format!(
                        "{} flexion (RMSE {:.2}°)",
                        crate::report::joint_label(joint),
                        a.rmse_deg
                    ),
                    t_s: &v.comparison.t_s,
                    curves: vec![
                        Curve {
                            label: "session".to_owned(),
                            color: SESSION,
                            dashed: false,
                            values: p.session_deg.clone(),
                        },
                        Curve {
                            label: "reference".to_owned(),
                            color: REFERENCE,
                            dashed: true,
                            values: p.reference_deg.clone(),
                        },
                    ],
                    markers: Vec::new(),
                    y_label: "deg".to_owned(),
                    x_label: "time (s)".to_owned(),
                };
                plot::draw(&mut c, MARGIN, y, curves_w, plot_h, &spec);
                bland_altman(&mut c, ba_x, y, ba_w, plot_h, a, p);
            }
            None => {
                c.text(
                    MARGIN,
                    y + 20.0,
                    Font::Regular,
                    9.0,
                    Rgb::MUTED,
                    &format!(
                        "{}: not compared (not measured by both)",
                        crate::report::joint_label(joint)
                    ),
                );
            }
        }
        y += plot::block_height(plot_h) + 14.0;
    }
    c
}

/// The mean of the two against their difference, with the bias and the 95 % limits.
fn bland_altman(c: &mut Canvas, x: f32, y: f32, w: f32, h: f32, a: &Agreement, p: &Paired) {
    let points: Vec<(f64, f64)> = p
        .session_deg
        .iter()
        .zip(&p.reference_deg)
        .filter_map(|(&s, &r)| Some(((s? + r?) / 2.0, s? - r?)))
        .collect();
    c.text(x, y + 11.0, Font::Bold, 10.0, Rgb::TEXT, "Bland-Altman");
    let f = BaFrame::of(x + 30.0, y + 28.0, w - 30.0, h, &points, a);
    f.axes(c);
    let stride = (points.len() / 800).max(1);
    c.clipped(f.x, f.y, f.w, h, |c| {
        for p in points.iter().step_by(stride) {
            c.fill_rect(f.px(p.0) - 0.7, f.py(p.1) - 0.7, 1.4, 1.4, SESSION);
        }
        let across = |c: &mut Canvas, d: f64, stroke: Stroke| {
            c.line(f.x, f.py(d), f.x + f.w, f.py(d), stroke);
        };
        across(c, a.bias_deg, Stroke::solid(0.9, Rgb::TEXT));
        for l in [a.loa_low_deg, a.loa_high_deg] {
            across(c, l, Stroke::dashed(0.8, REFERENCE, [3.0, 2.0]));
        }
    });
    c.stroke_rect(f.x, f.y, f.w, h, Stroke::solid(0.6, Rgb::MUTED));
    c.text_right(
        f.x + f.w - 2.0,
        f.y + 9.0,
        Font::Regular,
        7.0,
        Rgb::TEXT,
        &format!(
            "bias {:+.2}°, limits {:.1} … {:.1}°",
            a.bias_deg, a.loa_low_deg, a.loa_high_deg
        ),
    );
}

/// The Bland–Altman plot's area and ranges: means on x, differences on y, symmetric about 0.
struct BaFrame {
    x: f32,
    y: f32,
    w: f32,
    h: f32,
    m_lo: f64,
    m_hi: f64,
    m_step: f64,
    d_lim: f64,
    d_step: f64,
}

impl BaFrame {
    fn of(x: f32, y: f32, w: f32, h: f32, points: &[(f64, f64)], a: &Agreement) -> BaFrame {
        let (mut lo, mut hi) = points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.0), hi.max(p.0))
            });
        if !(lo.is_finite() && hi > lo) {
            (lo, hi) = (lo.min(0.0) - 1.0, hi.max(0.0) + 1.0);
        }
        let m_step = plot::nice_step(hi - lo, 4);
        let d_max = points
            .iter()
            .map(|p| p.1.abs())
            .fold(a.loa_high_deg.abs().max(a.loa_low_deg.abs()), f64::max)
            .max(1.0);
        let d_step = plot::nice_step(2.0 * d_max, 4);
        BaFrame {
            x,
            y,
            w,
            h,
            m_lo: (lo / m_step).floor() * m_step,
            m_hi: (hi / m_step).ceil() * m_step,
            m_step,
            d_lim: (d_max / d_step).ceil() * d_step,
            d_step,
        }
    }

    fn px(&self, m: f64) -> f32 {
        self.x + ((m - self.m_lo) / (self.m_hi - self.m_lo)) as f32 * self.w
    }

    fn py(&self, d: f64) -> f32 {
        self.y + self.h / 2.0 - (d / self.d_lim) as f32 * self.h / 2.0
    }

    /// Grid lines and tick labels of both axes, and the axes' caption.
    fn axes(&self, c: &mut Canvas) {
        for t in plot::ticks(-self.d_lim, self.d_lim, self.d_step) {
            let grid = if t == 0.0 { Rgb::RULE } else { Rgb::GRID };
            let yy = self.py(t);
            c.line(self.x, yy, self.x + self.w, yy, Stroke::solid(0.5, grid));
            let label = format!("{t}");
            c.text_right(
                self.x - 3.0,
                yy + 3.0,
                Font::Regular,
                7.0,
                Rgb::MUTED,
                &label,
            );
        }
        let below = self.y + self.h;
        for t in plot::ticks(self.m_lo, self.m_hi, self.m_step) {
            let label = format!("{t}");
            c.text_centred(
                self.px(t),
                below + 10.0,
                Font::Regular,
                7.0,
                Rgb::MUTED,
                &label,
            );
        }
        let caption = "mean of the two (deg); y: session - reference (deg)";
        let mid = self.x + self.w / 2.0;
        c.text_centred(mid, below + 21.0, Font::Regular, 7.5, Rgb::MUTED, caption);
    }
}
