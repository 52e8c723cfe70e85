//! Joint-angle plots as vector graphics: axes with "nice" ticks and labels, one polyline per angle
//! (thinned to the page's resolution without losing peaks, broken where the angle was not measured),
//! markers as labelled vertical lines, and a legend.

use super::font::{Font, fit};
use super::pdf::{Canvas, Rgb, Stroke};

/// One curve of a plot.
#[derive(Clone, Debug)]
pub struct Curve {
    pub label: String,
    pub color: Rgb,
    pub dashed: bool,
    /// One value per instant of the plot's time axis, `None` where not measured.
    pub values: Vec<Option<f64>>,
}

/// What one plot shows.
#[derive(Clone, Debug)]
pub struct PlotSpec<'a> {
    pub title: String,
    pub t_s: &'a [f64],
    pub curves: Vec<Curve>,
    /// (session time s, short label) of each marker.
    pub markers: Vec<(f64, String)>,
    pub y_label: String,
    /// Below the time axis ("time (s)", or "session" for a patient's progress).
    pub x_label: String,
}

/// The step of 1, 2 or 5 times a power of ten that cuts `span` into about `target` intervals.
pub fn nice_step(span: f64, target: usize) -> f64 {
    if !span.is_finite() || span <= 0.0 {
        return 1.0;
    }
    let raw = span / target.max(1) as f64;
    let magnitude = 10f64.powf(raw.log10().floor());
    let residual = raw / magnitude;
    let factor = if residual <= 1.0 {
        1.0
    } else if residual <= 2.0 {
        2.0
    } else if residual <= 5.0 {
        5.0
    } else {
        10.0
    };
    factor * magnitude
}

/// Multiples of `step` from `lo` to `hi` (both included when they are multiples).
pub fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    if !(step > 0.0 && lo.is_finite() && hi.is_finite() && hi >= lo) {
        return Vec::new();
    }
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// The y-axis of angles `lo..hi`: always including 0, at least 20° tall, padded to whole ticks.
pub fn angle_axis(lo: f64, hi: f64) -> (f64, f64, f64) {
    let (mut lo, mut hi) = (lo.min(0.0), hi.max(0.0));
    if hi - lo < 20.0 {
        // Centred on a multiple of 5 so the padded axis ends on ticks: near-still angles get ±10°.
        let mid = ((hi + lo) / 10.0).round() * 5.0;
        lo = lo.min(mid - 10.0);
        hi = hi.max(mid + 10.0);
    }
    let step = nice_step(hi - lo, 5);
    ((lo / step).floor() * step, (hi / step).ceil() * step, step)
}

/// Thins `(t, v)` to at most about `2 * buckets` points per run for a plot spanning `t0..t1`: each
/// bucket keeps its first, lowest, highest and last points in time order, so peaks and
/// troughs survive. A `None` ends the current run.
pub fn decimate(
    t_s: &[f64],
    values: &[Option<f64>],
    t0: f64,
    t1: f64,
    buckets: usize,
) -> Vec<Vec<(f64, f64)>> {
    let span = (t1 - t0).max(f64::MIN_POSITIVE);
    let bucket_of = |t: f64| (((t - t0) / span) * buckets as f64).floor() as i64;
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    let mut bucket: Vec<(f64, f64)> = Vec::new();
    let mut current = i64::MIN;
    let flush = |bucket: &mut Vec<(f64, f64)>, run: &mut Vec<(f64, f64)>| {
        if bucket.is_empty() {
            return;
        }
        let first = 0;
        let last = bucket.len() - 1;
        let lowest = (0..bucket.len())
            .min_by(|&a, &b| bucket[a].1.total_cmp(&bucket[b].1))
            .unwrap_or(first);
        let highest = (0..bucket.len())
            .max_by(|&a, &b| bucket[a].1.total_cmp(&bucket[b].1))
            .unwrap_or(first);
        let mut keep = vec![first, lowest, highest, last];
        keep.sort_unstable();
        keep.dedup();
        run.extend(keep.into_iter().map(|k| bucket[k]));
        bucket.clear();
    };
    for (&t, v) in t_s.iter().zip(values) {
        match v.filter(|v| v.is_finite()) {
            Some(v) if (t0..=t1).contains(&t) => {
                let b = bucket_of(t);
                if b != current {
                    flush(&mut bucket, &mut run);
                    current = b;
                }
                bucket.push((t, v));
            }
            _ => {
                flush(&mut bucket, &mut run);
                if !run.is_empty() {
                    runs.push(std::mem::take(&mut run));
                }
                current = i64::MIN;
            }
        }
    }
    flush(&mut bucket, &mut run);
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

fn tick_label(v: f64, step: f64) -> String {
    let v = if v.abs() < step * 1e-6 { 0.0 } else { v };
    if step >= 1.0 {
        format!("{v:.0}")
    } else if step >= 0.1 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// Height of the block [`draw`] fills for a plot area of height `plot_h`.
pub fn block_height(plot_h: f32) -> f32 {
    TITLE_H + plot_h + AXIS_H
}

const TITLE_H: f32 = 28.0;
const AXIS_H: f32 = 26.0;
const Y_AXIS_W: f32 = 40.0;
const TICK_SIZE: f32 = 7.5;

/// Draws the plot in the block `x..x+w` from `y` down, with a plot area `plot_h` tall.
pub fn draw(canvas: &mut Canvas, x: f32, y: f32, w: f32, plot_h: f32, spec: &PlotSpec) {
    title_and_legend(canvas, x, y + 11.0, w, spec);
    let frame = Frame::of(x, y, w, plot_h, spec);
    frame.grid_and_ticks(canvas);
    frame.axis_labels(canvas, x, spec);
    // Markers, then curves on top, all clipped to the plot area.
    canvas.clipped(frame.area_x, frame.area_y, frame.area_w, plot_h, |c| {
        frame.markers(c, spec);
        frame.curves(c, spec);
    });
    frame.border(canvas);
    if spec
        .curves
        .iter()
        .all(|c| c.values.iter().all(Option::is_none))
    {
        frame.not_measured(canvas);
    }
}

/// The title on the left of the line at `title_y`, the curves' legend on its right.
fn title_and_legend(canvas: &mut Canvas, x: f32, title_y: f32, w: f32, spec: &PlotSpec) {
    canvas.text(x, title_y, Font::Bold, 10.0, Rgb::TEXT, &spec.title);
    let mut legend_x = x + w;
    for curve in spec.curves.iter().rev() {
        let label_w = Font::Regular.width(&curve.label, 8.0);
        legend_x -= label_w;
        canvas.text(
            legend_x,
            title_y,
            Font::Regular,
            8.0,
            Rgb::TEXT,
            &curve.label,
        );
        legend_x -= 20.0;
        let stroke = curve_stroke(curve);
        canvas.line(
            legend_x,
            title_y - 3.0,
            legend_x + 16.0,
            title_y - 3.0,
            stroke,
        );
        legend_x -= 10.0;
    }
}

/// The plot area on the page and the data ranges its edges stand for.
struct Frame {
    area_x: f32,
    area_y: f32,
    area_w: f32,
    plot_h: f32,
    t0: f64,
    t1: f64,
    y_lo: f64,
    y_hi: f64,
    y_step: f64,
}

impl Frame {
    /// The area below the title line and right of the y axis, spanning the spec's times (from 0
    /// at least, 1 s at least) and its values' range.
    fn of(x: f32, y: f32, w: f32, plot_h: f32, spec: &PlotSpec) -> Frame {
        let t0 = spec.t_s.first().copied().unwrap_or(0.0).min(0.0);
        let t1 = spec.t_s.last().copied().unwrap_or(1.0).max(t0 + 1.0);
        let (lo, hi) = spec
            .curves
            .iter()
            .flat_map(|c| c.values.iter().flatten())
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 0.0) };
        let (y_lo, y_hi, y_step) = angle_axis(lo, hi);
        Frame {
            area_x: x + Y_AXIS_W,
            area_y: y + TITLE_H,
            area_w: w - Y_AXIS_W,
            plot_h,
            t0,
            t1,
            y_lo,
            y_hi,
            y_step,
        }
    }

    fn px(&self, t: f64) -> f32 {
        self.area_x + ((t - self.t0) / (self.t1 - self.t0)) as f32 * self.area_w
    }

    fn py(&self, v: f64) -> f32 {
        self.area_y + self.plot_h - ((v - self.y_lo) / (self.y_hi - self.y_lo)) as f32 * self.plot_h
    }

    /// Horizontal grid lines with the y ticks, then vertical ones with the time ticks.
    fn grid_and_ticks(&self, canvas: &mut Canvas) {
        let (area_x, area_y, area_w, plot_h) = (self.area_x, self.area_y, self.area_w, self.plot_h);
        for v in ticks(self.y_lo, self.y_hi, self.y_step) {
            let yy = self.py(v);
            let grid = if v == 0.0 { Rgb::RULE } else { Rgb::GRID };
            canvas.line(area_x, yy, area_x + area_w, yy, Stroke::solid(0.5, grid));
            canvas.text_right(
                area_x - 4.0,
                yy + 2.6,
                Font::Regular,
                TICK_SIZE,
                Rgb::MUTED,
                &tick_label(v, self.y_step),
            );
        }
        let x_step = nice_step(self.t1 - self.t0, 10);
        for t in ticks(self.t0, self.t1, x_step) {
            let xx = self.px(t);
            canvas.line(
                xx,
                area_y,
                xx,
                area_y + plot_h,
                Stroke::solid(0.5, Rgb::GRID),
            );
            canvas.line(
                xx,
                area_y + plot_h,
                xx,
                area_y + plot_h + 3.0,
                Stroke::solid(0.5, Rgb::MUTED),
            );
            canvas.text_centred(
                xx,
                area_y + plot_h + 11.0,
                Font::Regular,
                TICK_SIZE,
                Rgb::MUTED,
                &tick_label(t, x_step),
            );
        }
    }

    /// The x label under the time ticks, the y label above the y axis at `x`.
    fn axis_labels(&self, canvas: &mut Canvas, x: f32, spec: &PlotSpec) {
        canvas.text_centred(
            self.area_x + self.area_w / 2.0,
            self.area_y + self.plot_h + 22.0,
            Font::Regular,
            8.0,
            Rgb::MUTED,
            &spec.x_label,
        );
        canvas.text(
            x,
            self.area_y - 5.0,
            Font::Regular,
            7.5,
            Rgb::MUTED,
            &spec.y_label,
        );
    }

    /// A dashed line at each marker in the time range, its label beside it near the top.
    fn markers(&self, c: &mut Canvas, spec: &PlotSpec) {
        let (area_x, area_y, area_w) = (self.area_x, self.area_y, self.area_w);
        let mut last_label: Option<(f32, f32)> = None;
        for (t, label) in &spec.markers {
            if !(self.t0..=self.t1).contains(t) {
                continue;
            }
            let xx = self.px(*t);
            c.line(
                xx,
                area_y,
                xx,
                area_y + self.plot_h,
                Stroke::dashed(0.6, Rgb::MUTED, [2.0, 2.0]),
            );
            // Labels that would collide step down a line.
            let ly = match last_label {
                Some((lx, ly)) if xx - lx < 16.0 && ly < area_y + 30.0 => ly + 8.0,
                _ => area_y + 8.0,
            };
            // Beside the line, on its left where the right would run out of the plot.
            let w = Font::Bold.width(label, 6.5);
            let lx = if xx + 2.0 + w > area_x + area_w {
                xx - 2.0 - w
            } else {
                xx + 2.0
            };
            c.text(lx, ly, Font::Bold, 6.5, Rgb::MUTED, label);
            last_label = Some((xx, ly));
        }
    }

    /// Each curve, decimated to about one point per point of width.
    fn curves(&self, c: &mut Canvas, spec: &PlotSpec) {
        let buckets = (self.area_w as usize).max(2);
        for curve in &spec.curves {
            let runs: Vec<Vec<(f32, f32)>> =
                decimate(spec.t_s, &curve.values, self.t0, self.t1, buckets)
                    .into_iter()
                    .map(|r| {
                        r.into_iter()
                            .map(|(t, v)| (self.px(t), self.py(v)))
                            .collect()
                    })
                    .collect();
            c.polylines(&runs, curve_stroke(curve));
        }
    }

    fn border(&self, canvas: &mut Canvas) {
        canvas.stroke_rect(
            self.area_x,
            self.area_y,
            self.area_w,
            self.plot_h,
            Stroke::solid(0.6, Rgb::MUTED),
        );
    }

    /// "not measured" in the middle of an empty plot.
    fn not_measured(&self, canvas: &mut Canvas) {
        let msg = fit("not measured", Font::Regular, 9.0, self.area_w);
        canvas.text_centred(
            self.area_x + self.area_w / 2.0,
            self.area_y + self.plot_h / 2.0,
            Font::Regular,
            9.0,
            Rgb::MUTED,
            &msg,
        );
    }
}

fn curve_stroke(curve: &Curve) -> Stroke {
    if curve.dashed {
        Stroke::dashed(1.1, curve.color, [4.0, 2.0])
    } else {
        Stroke::solid(1.3, curve.color)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_one_two_or_five_times_a_power_of_ten() {
        assert_eq!(nice_step(100.0, 5), 20.0);
        assert_eq!(nice_step(12.0, 10), 2.0);
        assert_eq!(nice_step(30.0, 10), 5.0);
        assert_eq!(nice_step(0.8, 4), 0.2);
        assert_eq!(nice_step(0.0, 5), 1.0);
        assert_eq!(
            ticks(-20.0, 100.0, 20.0),
            vec![-20.0, 0.0, 20.0, 40.0, 60.0, 80.0, 100.0]
        );
        assert_eq!(ticks(0.5, 3.0, 1.0), vec![1.0, 2.0, 3.0]);
    }

    #[test]
    fn the_angle_axis_holds_the_data_and_zero_on_whole_ticks() {
        let (lo, hi, step) = angle_axis(-3.0, 93.0);
        assert_eq!((lo, hi, step), (-20.0, 100.0, 20.0));
        assert_eq!(angle_axis(-0.3, 0.2), (-10.0, 10.0, 5.0));
        let (lo, hi, _) = angle_axis(10.0, 12.0);
        assert_eq!((lo, hi), (-5.0, 15.0));
        let (lo, hi, _) = angle_axis(-45.0, -40.0);
        assert!(lo <= -45.0 && hi >= 0.0);
    }

    #[test]
    fn thinning_keeps_peaks_and_breaks_at_gaps() {
        // 10 000 samples of a sine with a single-sample spike, and a gap in the middle.
        let t: Vec<f64> = (0..10_000).map(|k| k as f64 * 0.001).collect();
        let mut v: Vec<Option<f64>> = t.iter().map(|t| Some((t * 6.0).sin() * 50.0)).collect();
        v[1234] = Some(120.0);
        for x in &mut v[5000..5100] {
            *x = None;
        }
        let runs = decimate(&t, &v, 0.0, 10.0, 400);
        assert_eq!(runs.len(), 2);
        let points: usize = runs.iter().map(Vec::len).sum();
        assert!(points <= 4 * 400 + 8, "{points}");
        let max = runs.iter().flatten().map(|p| p.1).fold(f64::MIN, f64::max);
        let min = runs.iter().flatten().map(|p| p.1).fold(f64::MAX, f64::min);
        assert_eq!(max, 120.0);
        let true_min = v.iter().flatten().copied().fold(f64::MAX, f64::min);
        assert_eq!(min, true_min);
        // No point from inside the gap, and time stays ordered.
        assert!(runs[0].last().unwrap().0 < 5.0 && runs[1][0].0 >= 5.1 - 1e-9);
        assert!(runs.iter().all(|r| r.windows(2).all(|w| w[0].0 <= w[1].0)));
    }
}
