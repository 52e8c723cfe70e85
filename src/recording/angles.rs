//! Joint angles of a recorded session over time: orientations re-derived from the raw log (the same code
//! as live), mapped to segments by the session's strip assignment, decomposed into ISB angles at a
//! fixed output rate, and written as CSV with the same columns as the simulator's `truth.csv`.

use std::io::Write;
use std::path::Path;

use glam::DQuat;

use super::reprocess::{ImuOrientations, ReprocessError, ReprocessMode, reprocess_orientations};
use super::session::SessionMeta;
use crate::anatomy::{HandModel, Joint, JointDof, Segment, SensorLayout, Side};
use crate::fusion::FilterParams;
use crate::kinematics::{JointAngles, joint_angles, segment_from_sensors};
use crate::protocol::{ImuId, ImuLocation};

/// Joint angles at evenly spaced instants.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleSeries {
    pub rate_hz: f64,
    pub t_s: Vec<f64>,
    pub angles: Vec<JointAngles>,
}

/// The segment an IMU instruments, given which finger each port's strip is on.
pub fn segment_of(meta: &SessionMeta, imu: ImuId) -> Option<Segment> {
    match imu.location() {
        ImuLocation::Base => Some(Segment::Hand),
        ImuLocation::Forearm => Some(Segment::Forearm),
        ImuLocation::Strip { port, position } => meta
            .strip_fingers
            .get(usize::from(port))
            .copied()
            .flatten()
            .map(|f| Segment::Digit(f, position)),
    }
}

fn orientation_at(o: &ImuOrientations, t_s: f64) -> Option<DQuat> {
    let index = (t_s / o.period_s).round() as u32;
    o.samples
        .binary_search_by_key(&index, |(i, _)| *i)
        .ok()
        .map(|k| o.samples[k].1)
}

/// Joint angles of the session at `rate_hz` (instants with no sample of an IMU leave its joints
/// unmeasured there).
pub fn session_angles(
    dir: &Path,
    mode: ReprocessMode,
    rate_hz: f64,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<AngleSeries, ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    let orientations = reprocess_orientations(dir, mode, &FilterParams::default(), progress)?;
    let layout = SensorLayout::nominal().ok();
    let model = HandModel::average().ok();
    let end_s = orientations
        .iter()
        .filter_map(|o| o.samples.last().map(|(i, _)| f64::from(*i) * o.period_s))
        .fold(0.0, f64::max);
    // A corrupt index far in the future must not make us allocate for it: no more rows than twice
    // the time the IMU with the most samples actually covers (gaps included up to that).
    let covered_s = orientations
        .iter()
        .map(|o| o.samples.len() as f64 * o.period_s)
        .fold(0.0, f64::max);
    let steps = ((end_s.min(2.0 * covered_s + 10.0) * rate_hz).floor() as usize).saturating_add(1);
    let mut series = AngleSeries {
        rate_hz,
        t_s: Vec::with_capacity(steps),
        angles: Vec::with_capacity(steps),
    };
    let (Some(layout), Some(model)) = (layout, model) else {
        return Ok(series);
    };
    for k in 0..steps {
        let t_s = k as f64 / rate_hz;
        let sensors: Vec<(Segment, DQuat)> = orientations
            .iter()
            .filter_map(|o| Some((segment_of(&meta, o.imu?)?, orientation_at(o, t_s)?)))
            .collect();
        let segs = segment_from_sensors(&sensors, &layout);
        series.t_s.push(t_s);
        series.angles.push(joint_angles(&segs, &model, Side::Right));
    }
    Ok(series)
}

/// Header of the angle CSV: `t_s` then `<joint>_<flexion|abduction|rotation>_deg`, as in `truth.csv`.
pub fn angle_columns() -> Vec<String> {
    let mut cols = vec!["t_s".to_owned()];
    for j in Joint::all() {
        for dof in JointDof::ALL {
            cols.push(dof.column(j));
        }
    }
    cols
}

/// Writes the series as RFC 4180 CSV; unmeasured angles are empty fields.
pub fn write_angles_csv(series: &AngleSeries, out: impl Write) -> csv::Result<()> {
    let mut w = csv::Writer::from_writer(out);
    w.write_record(angle_columns())?;
    let mut rec: Vec<String> = Vec::new();
    for (t, a) in series.t_s.iter().zip(&series.angles) {
        rec.clear();
        rec.push(format!("{t:.3}"));
        for j in Joint::all() {
            for dof in JointDof::ALL {
                rec.push(a.deg(j, dof).map(|v| format!("{v:.4}")).unwrap_or_default());
            }
        }
        w.write_record(&rec)?;
    }
    w.flush()?;
    Ok(())
}
