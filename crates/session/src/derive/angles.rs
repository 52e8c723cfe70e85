//! Joint angles of a recorded session over time: orientations re-derived from the raw log (the same code
//! as live), mapped to segments by the session's strip assignment, decomposed into ISB angles at a
//! fixed output rate, and written as CSV with the same columns as the simulator's `truth.csv`.

use std::io::Write;
use std::path::Path;

use glam::DQuat;

use super::reprocess::{ImuOrientations, ReprocessError, ReprocessMode, reprocess_session_at};
use crate::recording::session::SessionMeta;
use handmocap_core::anatomy::{
    HandModel, HandModelError, Joint, JointDof, PerSegment, Segment, SensorLayout,
};
use handmocap_core::fusion::FilterParams;
use handmocap_core::kinematics::{
    HeadingConfidence, JointAngles, KinematicsOptions, MountingEstimate, ReferenceHeading,
    ReferencePose, SensorSeries, estimate_angles,
};
use handmocap_protocol::ImuId;

/// Joint angles at evenly spaced instants, and how the sensors' mounting was estimated.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleSeries {
    pub rate_hz: f64,
    pub t_s: Vec<f64>,
    pub angles: Vec<JointAngles>,
    /// Segment orientations behind the angles (after mounting calibration and corrections).
    pub world_from_segment: Vec<PerSegment<Option<DQuat>>>,
    pub mounting: Option<MountingEstimate>,
    /// Each instant's heading confidence (`kinematics::heading`); empty without the heading
    /// constraints.
    pub heading: Vec<HeadingConfidence>,
    /// The (scaled, sided) hand model the angles refer to.
    pub model: HandModel,
    /// Where the raw log is damaged, if it is: the series ends there.
    pub damage: Option<String>,
    /// Whether the orientations had a magnetometer.
    pub magnetometer: MagnetometerUse,
}

/// What the magnetometers contributed to a series.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum MagnetometerUse {
    /// Every sensor's heading had its magnetometer (where its field was undisturbed).
    Used,
    /// Switched off (`--no-magnetometer`): 6D orientations and the joint constraints.
    SwitchedOff,
    /// No sensor recorded a magnetometer sample.
    NoneRecorded,
}

impl MagnetometerUse {
    /// What a reader of the angles must know, if anything: the sentence `info`, the report and
    /// the exports carry.
    pub fn words(self) -> Option<&'static str> {
        match self {
            MagnetometerUse::Used => None,
            MagnetometerUse::SwitchedOff => Some(
                "magnetometers switched off: joint angles from the reference pose and the joint \
                 constraints; the hand's heading drifts",
            ),
            MagnetometerUse::NoneRecorded => Some(
                "no magnetometer: joint angles from the reference pose and the joint constraints; \
                 the hand's heading drifts",
            ),
        }
    }
}

/// The segment an IMU instruments, given which finger each port's strip is on.
pub fn segment_of(meta: &SessionMeta, imu: ImuId) -> Option<Segment> {
    handmocap_core::pipeline::segment_for(imu, &meta.strip_fingers)
}

/// The hand model a session's angles refer to: the average hand scaled to the entered size, on the
/// session's side (out-of-range sizes fall back to the average hand).
pub fn session_model(meta: &SessionMeta) -> Result<HandModel, HandModelError> {
    let avg = HandModel::average()?;
    let l = meta.hand_length_m.unwrap_or(avg.hand_length_m);
    let b = meta.hand_breadth_m.unwrap_or(avg.hand_breadth_m);
    Ok(HandModel::scaled(l, b).unwrap_or(avg).for_side(meta.side))
}

/// The kinematics options for a session: the given ones, with the session's stored reference pose
/// (if any) in place of automatic detection.
fn options_for(meta: &SessionMeta, options: &KinematicsOptions, rate_hz: f64) -> KinematicsOptions {
    // An explicit reference pose, else the attachment check's flat-hand step.
    let stored = meta
        .reference_pose_s
        .or_else(|| meta.attachment_check.as_ref().and_then(|c| c.flat_pose_s));
    match (stored, &options.mounting) {
        (Some([a, b]), Some(m)) if m.reference == ReferencePose::Auto && a.is_finite() && b > a => {
            let k = |t: f64| (t.max(0.0) * rate_hz).round() as usize;
            options
                .clone()
                .with_reference(ReferencePose::Samples(k(a)..k(b)))
        }
        _ => options.clone(),
    }
}

/// Joint angles of the session at `rate_hz` (instants with no sample of an IMU leave its joints
/// unmeasured there).
pub fn session_angles(
    dir: &Path,
    mode: ReprocessMode,
    rate_hz: f64,
    options: &KinematicsOptions,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<AngleSeries, ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    let params = FilterParams {
        use_magnetometer: options.use_magnetometer,
        ..FilterParams::default()
    };
    let reprocessed = reprocess_session_at(dir, mode, &params, progress, rate_hz)?;
    let magnetometer = if !options.use_magnetometer {
        MagnetometerUse::SwitchedOff
    } else if reprocessed
        .orientations
        .iter()
        .all(|o| o.mag.iter().all(|m| m.field.is_none()))
    {
        MagnetometerUse::NoneRecorded
    } else {
        MagnetometerUse::Used
    };
    let model = session_model(&meta)?;
    let layout = SensorLayout::nominal()?;
    let (t_s, sensors) = sensors_at_instants(&meta, reprocessed.orientations, rate_hz);
    // Sensors without magnetometers are processed as with them switched off.
    let options = KinematicsOptions {
        use_magnetometer: magnetometer == MagnetometerUse::Used,
        ..options.clone()
    };
    let options = estimation_options(&meta, &options, mode, rate_hz);
    let est = estimate_angles(sensors, &layout, &model, &options);
    Ok(AngleSeries {
        rate_hz,
        t_s,
        angles: est.angles,
        world_from_segment: est.world_from_segment,
        mounting: options.mounting.as_ref().map(|_| est.mounting),
        heading: est.heading,
        model,
        damage: reprocessed.damage,
        magnetometer,
    })
}

/// The instants at `rate_hz` and the segments' orientations (and magnetometer readings) at them.
fn sensors_at_instants(
    meta: &SessionMeta,
    orientations: Vec<ImuOrientations>,
    rate_hz: f64,
) -> (Vec<f64>, SensorSeries) {
    let end_s = orientations
        .iter()
        .filter_map(|o| o.samples.last().map(|(i, _)| f64::from(*i) * o.period_s))
        .fold(0.0, f64::max);
    // A corrupt index far in the future must not make us allocate for it: no more rows than twice
    // the time the IMU with the most samples actually covers (gaps included up to that).
    // Orientations are kept at the instants of `rate_hz` only.
    let covered_s = orientations
        .iter()
        .map(|o| o.samples.len() as f64 * o.period_s.max(1.0 / rate_hz))
        .fold(0.0, f64::max);
    let steps = ((end_s.min(2.0 * covered_s + 10.0) * rate_hz).floor() as usize).saturating_add(1);
    let mut sensors = SensorSeries {
        dt_s: 1.0 / rate_hz,
        samples: Vec::with_capacity(steps),
        mag: Vec::with_capacity(steps),
        restarts: PerSegment::default(),
    };
    let t_s: Vec<f64> = (0..steps).map(|k| k as f64 / rate_hz).collect();
    sensors.samples.resize(steps, PerSegment::splat(None));
    sensors.mag.resize(steps, PerSegment::splat(None));
    // Each IMU's orientations go to the instants that read them: instant k takes the sample index
    // nearest k / rate_hz, if that sample is there. Each IMU's list is dropped once placed.
    for o in orientations {
        let Some(segment) = o.imu.and_then(|imu| segment_of(meta, imu)) else {
            continue;
        };
        // Sample i is read by the instants k with k / rate_hz within half a period of i's time:
        // one instant when the angle rate is lower, several when it is higher.
        let per_sample = o.period_s * rate_hz;
        // A filter started afresh at sample i: the instant nearest it is the first to see it.
        sensors.restarts[segment] = o
            .restarts
            .iter()
            .map(|&i| (f64::from(i) * per_sample).round())
            .filter(|k| *k < steps as f64)
            .map(|k| k as usize)
            .collect();
        let mags = o.mag.iter().map(Some).chain(std::iter::repeat(None));
        for ((index, q), m) in o.samples.into_iter().zip(mags) {
            let i = f64::from(index);
            let first = ((i - 0.5) * per_sample).ceil().max(0.0);
            let last = ((i + 0.5) * per_sample).floor();
            let mut k = first;
            while k <= last && (k as usize) < steps {
                if (k / rate_hz / o.period_s).round() as u32 == index {
                    sensors.samples[k as usize][segment] = Some(q);
                    sensors.mag[k as usize][segment] = m.copied();
                }
                k += 1.0;
            }
        }
    }
    (t_s, sensors)
}

/// The kinematics options the estimation runs with: the stored reference pose, the heading filter
/// forward only online, and online after a passed check the calibration the app made live.
fn estimation_options(
    meta: &SessionMeta,
    options: &KinematicsOptions,
    mode: ReprocessMode,
    rate_hz: f64,
) -> KinematicsOptions {
    let asked_auto = options
        .mounting
        .as_ref()
        .is_some_and(|m| m.reference == ReferencePose::Auto && meta.reference_pose_s.is_none());
    let mut options = options_for(meta, options, rate_hz);
    // Online: what the live view showed, so the heading filter runs forward only.
    options.smooth_heading &= mode == ReprocessMode::Offline;
    if let Some(m) = &mut options.mounting {
        // The offline estimator's backward pass has converged heading at the reference pose; the
        // online filter's is settled some seconds later.
        m.reference_heading = match mode {
            _ if !options.use_magnetometer => ReferenceHeading::NoMagnetometer,
            ReprocessMode::Offline => ReferenceHeading::Fused,
            ReprocessMode::Online => ReferenceHeading::Settled,
        };
        // The live view after a passed check: the same calibration the app made live.
        if mode == ReprocessMode::Online
            && asked_auto
            && let Some(check) = meta.attachment_check.as_ref().filter(|c| c.passed)
            && let (Some(flat), Some(fist)) = (check.flat_pose_s, check.fist_pose_s)
        {
            let k = |t: f64| (t.max(0.0) * rate_hz).round() as usize;
            *m = handmocap_core::pipeline::live_calibration::check_options(
                k(flat[0])..k(flat[1]) + 1,
                Some(k(fist[0])..k(fist[1]) + 1),
            );
        }
    }
    options
}

/// Stretches of at least `min_s` during which a joint's heading confidence was low
/// ([`HeadingConfidence::low`]): (joint, from s, to s), in time order per joint, joints in
/// [`Joint::ALL`] order.
pub fn low_heading_stretches(series: &AngleSeries, min_s: f64) -> Vec<(Joint, f64, f64)> {
    let mut out = Vec::new();
    for j in Joint::all() {
        let mut start: Option<f64> = None;
        let close = |from: f64, to: f64, out: &mut Vec<(Joint, f64, f64)>| {
            if to - from >= min_s {
                out.push((j, from, to));
            }
        };
        for (t, h) in series.t_s.iter().zip(&series.heading) {
            match (h.low(j), start) {
                (true, None) => start = Some(*t),
                (false, Some(from)) => {
                    close(from, *t, &mut out);
                    start = None;
                }
                _ => {}
            }
        }
        if let (Some(from), Some(end)) = (
            start,
            series.t_s.get(series.heading.len().saturating_sub(1)),
        ) {
            close(from, *end, &mut out);
        }
    }
    out
}

/// Header of the angle CSV: `t_s` then `<joint>_<flexion|adduction|rotation>_deg`, as in `truth.csv`.
pub fn angle_columns() -> Vec<String> {
    let mut cols = vec!["t_s".to_owned()];
    for j in Joint::all() {
        for dof in JointDof::ALL {
            cols.push(dof.column(j));
        }
    }
    cols
}

/// The heading-confidence column of a joint: one standard deviation of its relative heading, degrees.
pub fn heading_column(joint: Joint) -> String {
    format!("{}_heading_sd_deg", joint.name())
}

/// Writes the series as RFC 4180 CSV; unmeasured angles are empty fields. With the heading
/// constraints, each joint's heading confidence follows the angles (`<joint>_heading_sd_deg`).
pub fn write_angles_csv(series: &AngleSeries, out: impl Write) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    let with_heading = !series.heading.is_empty();
    let mut header = angle_columns();
    if with_heading {
        header.extend(Joint::all().map(heading_column));
    }
    w.write_record(header)?;
    let mut rec: Vec<String> = Vec::new();
    for (k, (t, a)) in series.t_s.iter().zip(&series.angles).enumerate() {
        rec.clear();
        rec.push(format!("{t:.3}"));
        for j in Joint::all() {
            for dof in JointDof::ALL {
                rec.push(a.deg(j, dof).map(|v| format!("{v:.4}")).unwrap_or_default());
            }
        }
        if with_heading {
            let h = series.heading.get(k);
            for j in Joint::all() {
                let sd = h.and_then(|h| h.sd_deg[j]).filter(|_| a.get(j).is_some());
                rec.push(sd.map(|v| format!("{v:.2}")).unwrap_or_default());
            }
        }
        w.write_record(&rec)?;
    }
    w.flush()?;
    Ok(())
}
