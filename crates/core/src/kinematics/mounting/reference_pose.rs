//! The reference pose (hand flat on a level table, every angle zero): where it is in a series, and
//! the sensors' orientations in it, their headings optionally carried back from once an online filter
//! has settled. Never combines them into mountings.

use std::ops::Range;

use glam::{DQuat, DVec3};

use super::super::heading::{HeadingParams, SensorMag, earth_consensus, field_close};
use super::{ReferencePose, SensorSeries};
use crate::anatomy::{PerSegment, Segment};
use crate::fusion::FieldReading;

/// Angular rate below which a sensor counts as still, rad/s (≈ 3°/s: well above gyro noise after
/// fusion, well below any deliberate movement).
const STILL_RAD_S: f64 = 0.05;

/// The reference pose's samples as the options place them, clamped to the series; `None` if there
/// is none.
pub(super) fn locate_reference_pose(
    series: &SensorSeries,
    reference: &ReferencePose,
) -> Option<Range<usize>> {
    match reference {
        ReferencePose::Auto => find_still_period(series),
        ReferencePose::Samples(r) => {
            Some(r.start.min(series.samples.len())..r.end.min(series.samples.len()))
                .filter(|r| !r.is_empty())
        }
        ReferencePose::None => None,
    }
}

/// Finds the reference pose for [`ReferencePose::Auto`]: the first ≥ 1 s stretch within the first
/// 20 s in which every sensor present is still.
pub fn find_still_period(series: &SensorSeries) -> Option<Range<usize>> {
    let dt = series.dt_s;
    if !(dt.is_finite() && dt > 0.0) {
        return None;
    }
    let need = (1.0 / dt).ceil() as usize;
    let search = ((20.0 / dt) as usize).min(series.samples.len());
    let rates = PerSegment::from_fn(|s| series.angular_rates(s));
    let mut run_start = None;
    let mut best: Option<Range<usize>> = None;
    for k in 0..search {
        let present = series.samples[k].values().any(Option::is_some);
        let still = present
            && rates.iter().all(|(s, r)| {
                series.samples[k][s].is_none() || r[k].is_some_and(|w| w.length() < STILL_RAD_S)
            });
        match (still, run_start) {
            (true, None) => run_start = Some(k),
            (false, Some(s)) => {
                if k - s >= need {
                    best = Some(s..k);
                    break;
                }
                run_start = None;
            }
            _ => {}
        }
    }
    if best.is_none()
        && let Some(s) = run_start
        && search - s >= need
    {
        best = Some(s..search);
    }
    // Skip the first half of the stretch: orientation filters settle there.
    best.map(|r| (r.start + r.end) / 2..r.end)
}

/// How long after the reference pose an online filter's heading counts as settled, s: VQF averages
/// its first magnetometer readings over `tau_mag` (9 s) before its time constant takes over, so a
/// heading read at the reference pose itself rests on the first second's readings only.
const SETTLE_AFTER_S: f64 = 9.0;
/// Over how long the settled heading is averaged, s.
const SETTLE_MEAN_S: f64 = 2.0;

/// Each sensor's magnetometer heading (how far its filter turned the 6D orientation, rad) averaged
/// over [`SETTLE_MEAN_S`] from [`SETTLE_AFTER_S`] after the reference pose, for the sensors whose
/// heading can be carried back to the pose; `None` for the others:
/// - a sensor whose filter started afresh between the pose and the window's end (its 6D heading
///   in the window is not the one in the pose);
/// - a sensor with a magnetometer reading at fewer than three quarters of the window's instants;
/// - a sensor whose mean field in the pose or in the window is not the Earth field the hand's
///   sensors agree on (the median over the sensors' fields in the pose, once three quarters of at
///   least three sensors are within the heading filter's tolerances of it; without such agreement,
///   every sensor);
/// - every sensor, when the recording ends before the window does or the hand's own sensor has
///   none (the others' headings are taken relative to it).
pub(super) fn settled_headings(
    series: &SensorSeries,
    reference: &Range<usize>,
) -> PerSegment<Option<f64>> {
    let none = PerSegment::splat(None);
    let dt = series.dt_s;
    if !(dt.is_finite() && dt > 0.0) {
        return none;
    }
    let steps = |s: f64| (s / dt).round().max(1.0) as usize;
    let from = reference.end.saturating_add(steps(SETTLE_AFTER_S));
    let to = from.saturating_add(steps(SETTLE_MEAN_S));
    let (Some(window), Some(pose)) = (series.mag.get(from..to), series.mag.get(reference.clone()))
    else {
        return none;
    };
    // Each sensor's mean field in the pose and in the window (magnitude and dip do not depend on
    // heading, so all sensors can be compared).
    let mean_field = |rows: &[PerSegment<Option<SensorMag>>], s: Segment| {
        let (mut norm, mut dip, mut n) = (0.0, 0.0, 0usize);
        for f in rows.iter().filter_map(|m| m[s]?.field) {
            norm += f.norm_ut;
            dip += f.dip_rad;
            n += 1;
        }
        (n > 0).then(|| FieldReading {
            norm_ut: norm / n as f64,
            dip_rad: dip / n as f64,
        })
    };
    let fields = PerSegment::from_fn(|s| Some((mean_field(pose, s)?, mean_field(window, s)?)));
    let in_pose: Vec<FieldReading> = fields.values().flatten().map(|(p, _)| *p).collect();
    let tolerances = HeadingParams::default();
    let Some(earth) = earth_consensus(&in_pose, &tolerances) else {
        return none;
    };
    let settled = PerSegment::from_fn(|s| {
        let (in_pose, in_window) = fields[s]?;
        // A magnetometer near iron in either stretch: its filter's heading there is not the Earth's.
        if !(field_close(&in_pose, &earth, &tolerances)
            && field_close(&in_window, &earth, &tolerances))
        {
            return None;
        }
        if series.restarts[s]
            .iter()
            .any(|&k| k > reference.start && k < to)
        {
            return None;
        }
        let (mut c, mut n) = (DVec3::ZERO, 0usize);
        for m in window
            .iter()
            .filter_map(|m| m[s])
            .filter(|m| m.field.is_some())
        {
            c += DVec3::new(m.heading_rad.cos(), m.heading_rad.sin(), 0.0);
            n += 1;
        }
        (n * 4 >= window.len() * 3 && c.length() > 1e-9).then(|| c.y.atan2(c.x))
    });
    if settled[Segment::Hand].is_none() {
        return none;
    }
    settled
}

/// The sensors' orientations at each instant of the reference pose `r`, each turned about the
/// vertical from its heading then to its `settled` one (where known): the gyroscopes carry the
/// settled heading back to the pose.
pub(super) fn reference_orientations(
    series: &SensorSeries,
    r: &Range<usize>,
    settled: &PerSegment<Option<f64>>,
) -> Vec<PerSegment<Option<DQuat>>> {
    (r.clone())
        .map(|k| {
            PerSegment::from_fn(|s| {
                let q = series.samples[k][s]?;
                let now = series.mag.get(k).and_then(|m| m[s]).map(|m| m.heading_rad);
                Some(match (settled[s], now) {
                    (Some(later), Some(now)) => DQuat::from_rotation_z(later - now) * q,
                    _ => q,
                })
            })
        })
        .collect()
}
