//! Ground truth of a simulated recording (joint angles and segment orientations at 100 Hz) and its
//! `truth.csv` file: `t_s`, one `<joint>_<flexion|adduction|rotation>_deg` column per joint angle, then
//! `<segment>_qw/qx/qy/qz` (world_from_segment, ENU, scalar first).

use std::io::Write;

use glam::{DQuat, DVec3};

use handmocap_core::anatomy::{Joint, JointDof, PerJoint, PerSegment, Segment};

/// One instant of truth.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthRow {
    pub t_s: f64,
    pub joint_angles_rad: PerJoint<[f64; 3]>,
    pub world_from_segment: PerSegment<DQuat>,
    /// Where each sensor's carrier is: the bone moved by skin, strip and cable (equal to the bone
    /// at the `ideal` level). A sensor's true orientation is this times its mounting.
    pub world_from_carrier: PerSegment<DQuat>,
    /// The subject's fingertips (thumb first), world, m.
    pub fingertips_m: [DVec3; 5],
}

/// All truth rows of a recording, in time order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TruthLog {
    pub rows: Vec<TruthRow>,
}

impl TruthLog {
    /// The true joint angles as a series the scores are computed on: (times, angles).
    pub fn angle_series(&self) -> (Vec<f64>, Vec<handmocap_core::kinematics::JointAngles>) {
        let t = self.rows.iter().map(|r| r.t_s).collect();
        let angles = self
            .rows
            .iter()
            .map(|r| handmocap_core::kinematics::JointAngles {
                rad: PerJoint::from_fn(|j| Some(r.joint_angles_rad[j])),
            })
            .collect();
        (t, angles)
    }

    /// The truth of a recording: the rows of the current stream (after the last time the stream
    /// time went back), on the session's time line when the recording joined the stream at
    /// stream time `origin_s` (its rows before that left out).
    pub fn of_recording(&self, origin_s: f64) -> TruthLog {
        let start = self
            .rows
            .windows(2)
            .rposition(|w| w[1].t_s < w[0].t_s)
            .map_or(0, |k| k + 1);
        let rows = &self.rows[start..];
        let joined = rows.first().is_some_and(|r| r.t_s <= origin_s);
        TruthLog {
            rows: rows
                .iter()
                .filter(|r| !joined || r.t_s >= origin_s - 1e-9)
                .map(|r| TruthRow {
                    t_s: if joined { r.t_s - origin_s } else { r.t_s },
                    ..r.clone()
                })
                .collect(),
        }
    }
}

/// The header of `truth.csv`.
pub fn truth_columns() -> Vec<String> {
    let mut cols = vec!["t_s".to_owned()];
    for j in Joint::all() {
        for dof in JointDof::ALL {
            cols.push(dof.column(j));
        }
    }
    for s in Segment::all() {
        for c in ["qw", "qx", "qy", "qz"] {
            cols.push(format!("{}_{c}", s.name()));
        }
    }
    cols
}

impl TruthLog {
    /// Writes the log as RFC 4180 CSV.
    pub fn write_csv(&self, out: impl Write) -> csv::Result<()> {
        let mut w = csv::Writer::from_writer(out);
        w.write_record(truth_columns())?;
        let mut rec: Vec<String> = Vec::with_capacity(1 + 3 * Joint::COUNT + 4 * Segment::COUNT);
        for row in &self.rows {
            rec.clear();
            rec.push(format!("{:.3}", row.t_s));
            for a in row.joint_angles_rad.values().flatten() {
                rec.push(format!("{:.4}", a.to_degrees()));
            }
            for q in row.world_from_segment.values() {
                for v in [q.w, q.x, q.y, q.z] {
                    rec.push(format!("{v:.8}"));
                }
            }
            w.write_record(&rec)?;
        }
        w.flush()?;
        Ok(())
    }
}
