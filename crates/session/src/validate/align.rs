//! Putting a reference on the session's time line: by a shared clock (the reference's time is
//! session time), by events both have (the median offset of same-named markers), or by
//! cross-correlation of the flexion signals (the offset within `±max_lag_s` where the joints'
//! flexions agree best, coarse at 20 Hz on at most 2000 instants, then at the session's rate, then to a fraction of a sample).

use serde::Serialize;

use handmocap_core::anatomy::{Joint, JointDof};

use super::ValidateError;
use super::reference::Reference;
use crate::derive::angles::AngleSeries;

/// How the two time lines were matched.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlignMethod {
    Clock,
    Events,
    CrossCorrelation,
}

impl AlignMethod {
    pub fn words(self) -> &'static str {
        match self {
            AlignMethod::Clock => "shared clock",
            AlignMethod::Events => "events",
            AlignMethod::CrossCorrelation => "cross-correlation of the flexion signals",
        }
    }
}

/// The result: reference time + `offset_s` = session time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Alignment {
    pub method: AlignMethod,
    pub offset_s: f64,
    /// Cross-correlation: the mean correlation of the flexions at the offset found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub correlation: Option<f64>,
    /// Events: how many pairs of same-named events were matched, and the largest difference of
    /// one pair's offset from the median, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub events_matched: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub events_spread_s: Option<f64>,
}

impl Alignment {
    pub fn clock() -> Alignment {
        Alignment {
            method: AlignMethod::Clock,
            offset_s: 0.0,
            correlation: None,
            events_matched: None,
            events_spread_s: None,
        }
    }
}

/// Longest interval of the reference still interpolated across, in reference periods.
pub const MAX_GAP_PERIODS: f64 = 3.0;

/// Offset by events: `session` and `reference` as (time s, label) lists; the k-th event of a label
/// in one is paired with the k-th of the same label in the other.
pub fn by_events(
    session: &[(f64, String)],
    reference: &[(f64, String)],
) -> Result<Alignment, ValidateError> {
    let mut offsets = Vec::new();
    let mut used = vec![false; session.len()];
    for (t_ref, label) in reference {
        let hit = session
            .iter()
            .enumerate()
            .find(|(k, (_, l))| !used[*k] && l == label);
        if let Some((k, (t_sess, _))) = hit {
            used[k] = true;
            offsets.push(t_sess - t_ref);
        }
    }
    if offsets.is_empty() {
        return Err(ValidateError::Align(
            "no event of the reference has the name of a session marker; name them alike, or use \
             --align clock or --align xcorr"
                .to_owned(),
        ));
    }
    offsets.sort_by(f64::total_cmp);
    let median = offsets[offsets.len() / 2];
    let spread = offsets
        .iter()
        .map(|o| (o - median).abs())
        .fold(0.0, f64::max);
    Ok(Alignment {
        method: AlignMethod::Events,
        offset_s: median,
        correlation: None,
        events_matched: Some(offsets.len()),
        events_spread_s: Some(spread),
    })
}

/// Offset by cross-correlation of every joint's flexion both have, searched within `±max_lag_s`.
pub fn by_cross_correlation(
    series: &AngleSeries,
    reference: &Reference,
    max_lag_s: f64,
) -> Result<Alignment, ValidateError> {
    let max_gap = MAX_GAP_PERIODS * reference.median_period_s();
    let joints: Vec<(Joint, &super::reference::RefColumn)> = Joint::all()
        .filter_map(|j| reference.column(j, JointDof::Flexion).map(|c| (j, c)))
        .collect();
    if joints.is_empty() {
        return Err(ValidateError::Align(
            "the reference has no flexion column to correlate; use --align clock or --align events"
                .to_owned(),
        ));
    }
    let period = 1.0 / series.rate_hz;
    let score = |offset: f64, limit: usize| -> Option<f64> {
        let stride = (series.t_s.len() / limit).max(1);
        let mut r_sum = 0.0;
        let mut n_sum = 0usize;
        for &(j, col) in &joints {
            let mut acc = Moments::default();
            for k in (0..series.t_s.len()).step_by(stride) {
                let Some(s) = series.angles[k].get(j) else {
                    continue;
                };
                let Some(r) = reference.at(col, series.t_s[k] - offset, max_gap) else {
                    continue;
                };
                acc.add(s[0].to_degrees(), r);
            }
            if let Some(r) = acc.correlation() {
                r_sum += r * acc.n as f64;
                n_sum += acc.n;
            }
        }
        // At least 2 s of pairs (at the strided rate) across the joints, else no score.
        let needed = (2.0 * series.rate_hz / stride as f64).max(10.0) as usize;
        (n_sum >= needed).then(|| r_sum / n_sum as f64)
    };
    let best = |offsets: &mut dyn Iterator<Item = f64>, limit: usize| {
        offsets
            .filter_map(|o| score(o, limit).map(|r| (o, r)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    };
    let coarse_step = period.max(0.05);
    let n_coarse = (max_lag_s / coarse_step).ceil() as i64;
    let (coarse, _) = best(
        &mut (-n_coarse..=n_coarse).map(|k| k as f64 * coarse_step),
        2000,
    )
    .ok_or_else(no_overlap)?;
    let n_fine = (coarse_step / period).ceil() as i64 + 1;
    let (fine, r0) = best(
        &mut (-n_fine..=n_fine).map(|k| coarse + k as f64 * period),
        20_000,
    )
    .ok_or_else(no_overlap)?;
    // A parabola through the best offset and its two neighbours.
    let offset = match (score(fine - period, 20_000), score(fine + period, 20_000)) {
        (Some(rm), Some(rp)) if rm - 2.0 * r0 + rp < 0.0 => {
            fine + 0.5 * (rm - rp) / (rm - 2.0 * r0 + rp) * period
        }
        _ => fine,
    };
    Ok(Alignment {
        method: AlignMethod::CrossCorrelation,
        offset_s: offset,
        correlation: Some(r0),
        events_matched: None,
        events_spread_s: None,
    })
}

fn no_overlap() -> ValidateError {
    ValidateError::Align(
        "the reference and the session share less than 2 s of flexion at every offset searched; \
         widen the search with --max-lag or align by --align clock or --align events"
            .to_owned(),
    )
}

/// Running sums for a Pearson correlation.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Moments {
    pub n: usize,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
}

impl Moments {
    pub fn add(&mut self, x: f64, y: f64) {
        self.n += 1;
        self.sx += x;
        self.sy += y;
        self.sxx += x * x;
        self.syy += y * y;
        self.sxy += x * y;
    }

    /// Pearson's r; `None` with fewer than 3 pairs or a constant signal.
    pub fn correlation(&self) -> Option<f64> {
        if self.n < 3 {
            return None;
        }
        let n = self.n as f64;
        let cxx = self.sxx - self.sx * self.sx / n;
        let cyy = self.syy - self.sy * self.sy / n;
        let cxy = self.sxy - self.sx * self.sy / n;
        let d = (cxx * cyy).sqrt();
        (d > 1e-12 * n && d.is_finite()).then(|| cxy / d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn events(list: &[(f64, &str)]) -> Vec<(f64, String)> {
        list.iter().map(|&(t, l)| (t, l.to_owned())).collect()
    }

    #[test]
    fn events_pair_by_name_in_order_and_take_the_median_offset() {
        let session = events(&[(10.0, "fist"), (20.0, "pinch"), (30.0, "fist")]);
        let reference = events(&[
            (3.0, "other"),
            (7.5, "fist"),
            (17.52, "pinch"),
            (27.49, "fist"),
        ]);
        let a = by_events(&session, &reference).unwrap();
        assert_eq!(a.method, AlignMethod::Events);
        assert!((a.offset_s - 2.5).abs() < 1e-12, "{a:?}");
        assert_eq!(a.events_matched, Some(3));
        assert!((a.events_spread_s.unwrap() - 0.02).abs() < 1e-9);
        let none = by_events(&session, &events(&[(1.0, "tap")])).unwrap_err();
        assert!(
            none.to_string().contains("no event of the reference"),
            "{none}"
        );
    }

    #[test]
    fn pearson_of_a_line_is_one_and_of_a_constant_is_undefined() {
        let mut m = Moments::default();
        let mut flat = Moments::default();
        for k in 0..50 {
            m.add(k as f64, 3.0 - 2.0 * k as f64);
            flat.add(k as f64, 4.0);
        }
        assert!((m.correlation().unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(flat.correlation(), None);
    }
}
