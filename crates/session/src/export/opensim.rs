//! `--format sto` and `--format mot`: OpenSim tables. `.sto` is an OpenSense orientation table (one
//! quaternion column `<segment>_imu` per instrumented segment, `world_from_segment`, ENU world);
//! `.mot` is a motion file with the joint angles in degrees (`<joint>_<flexion|adduction|rotation>`).
//! Header conventions and the world-frame rotation a user applies in OpenSim: docs/EXPORTS.md.

use std::io::Write;
use std::path::Path;

use super::{ExportError, check_series};
use crate::derive::DerivedSession;
use handmocap_core::anatomy::{Joint, JointDof, Segment};

/// Written as `OpenSimVersion=` in `.sto` headers: the OpenSim release whose readers these files were
/// checked with (`TimeSeriesTableQuaternion`, `Storage`).
pub const OPENSIM_VERSION: &str = "4.6";

/// First line of the `.mot` header, the table name OpenSim's inverse kinematics gives its output.
pub const MOT_NAME: &str = "Coordinates";

/// Decimals of the quaternion components in `.sto` cells.
const QUAT_DECIMALS: usize = 9;
/// Decimals of the angles (degrees) in `.mot` cells.
const ANGLE_DECIMALS: usize = 6;

/// Column label of a segment in the `.sto` table: OpenSense maps `<body>_imu` to the model body
/// `<body>` by name.
pub fn sto_column(segment: Segment) -> String {
    format!("{}_imu", segment.name())
}

/// Column label of one joint angle in the `.mot` table (the CSV column without its `_deg`).
pub fn mot_column(joint: Joint, dof: JointDof) -> String {
    format!("{}_{}", joint.name(), dof.name())
}

pub fn write_sto(input: &DerivedSession, path: &Path) -> Result<(), ExportError> {
    let s = &input.series;
    check_series(s, path)?;
    let segments: Vec<Segment> = Segment::all()
        .filter(|seg| s.world_from_segment.iter().any(|r| r[*seg].is_some()))
        .collect();
    if segments.is_empty() {
        return Err(ExportError::format(
            path,
            "no segment has an orientation at any instant: nothing to write",
        ));
    }
    let mut out = super::create(path)?;
    let io = |e| ExportError::io(path, e);
    write!(
        out,
        "DataRate={:.6}\nDataType=Quaternion\nversion=3\nOpenSimVersion={OPENSIM_VERSION}\nendheader\ntime",
        s.rate_hz
    )
    .map_err(io)?;
    for seg in &segments {
        write!(out, "\t{}", sto_column(*seg)).map_err(io)?;
    }
    writeln!(out).map_err(io)?;
    for (t, row) in s.t_s.iter().zip(&s.world_from_segment) {
        write!(out, "{t}").map_err(io)?;
        for seg in &segments {
            match row[*seg] {
                Some(q) => write!(
                    out,
                    "\t{:.p$},{:.p$},{:.p$},{:.p$}",
                    q.w,
                    q.x,
                    q.y,
                    q.z,
                    p = QUAT_DECIMALS
                ),
                None => write!(out, "\tnan,nan,nan,nan"),
            }
            .map_err(io)?;
        }
        writeln!(out).map_err(io)?;
    }
    out.flush().map_err(io)
}

pub fn write_mot(input: &DerivedSession, path: &Path) -> Result<(), ExportError> {
    let s = &input.series;
    check_series(s, path)?;
    let joints: Vec<Joint> = Joint::all()
        .filter(|j| s.angles.iter().any(|a| a.get(*j).is_some()))
        .collect();
    if joints.is_empty() {
        return Err(ExportError::format(
            path,
            "no joint is measured at any instant: nothing to write",
        ));
    }
    // OpenSim's Storage reader (the GUI's Load Motion) reads `nan` as 0 and stops at that row, so
    // an instant at which any written joint is unmeasured is left out; the time column shows the gap.
    let rows: Vec<usize> = (0..s.t_s.len())
        .filter(|&k| joints.iter().all(|j| s.angles[k].get(*j).is_some()))
        .collect();
    if rows.is_empty() {
        return Err(ExportError::format(
            path,
            "no instant has all of the session's measured joints: nothing to write",
        ));
    }
    let mut out = super::create(path)?;
    let io = |e| ExportError::io(path, e);
    write!(
        out,
        "{MOT_NAME}\nversion=1\nnRows={}\nnColumns={}\ninDegrees=yes\nendheader\ntime",
        rows.len(),
        1 + JointDof::ALL.len() * joints.len()
    )
    .map_err(io)?;
    for j in &joints {
        for dof in JointDof::ALL {
            write!(out, "\t{}", mot_column(*j, dof)).map_err(io)?;
        }
    }
    writeln!(out).map_err(io)?;
    for k in rows {
        write!(out, "{}", s.t_s[k]).map_err(io)?;
        for j in &joints {
            // Every joint of the row is measured (see `rows`).
            let a = s.angles[k].get(*j).unwrap_or([f64::NAN; 3]);
            for v in a {
                write!(out, "\t{:.p$}", v.to_degrees(), p = ANGLE_DECIMALS).map_err(io)?;
            }
        }
        writeln!(out).map_err(io)?;
    }
    out.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::test_support::{input, text};
    use handmocap_core::anatomy::{Finger, PerJoint};

    #[test]
    fn sto_has_columns_only_for_instrumented_segments_and_nan_in_their_gaps() {
        let mut inp = input(3, 50.0);
        let little = Segment::Digit(
            Finger::Little,
            handmocap_core::anatomy::StripPosition::Distal,
        );
        for row in &mut inp.series.world_from_segment {
            row[little] = None;
        }
        let ring = Segment::Digit(Finger::Ring, handmocap_core::anatomy::StripPosition::Middle);
        inp.series.world_from_segment[1][ring] = None;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("o.sto");
        write_sto(&inp, &path).unwrap();
        let t = text(&path);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(
            &lines[..5],
            &[
                "DataRate=50.000000",
                "DataType=Quaternion",
                "version=3",
                "OpenSimVersion=4.6",
                "endheader"
            ]
        );
        let header: Vec<&str> = lines[5].split('\t').collect();
        assert_eq!(header.len(), 1 + Segment::COUNT - 1);
        assert!(!header.contains(&"little_distal_imu"));
        let col = header.iter().position(|h| *h == "ring_middle_imu").unwrap();
        assert_eq!(lines.len(), 6 + 3);
        assert_eq!(lines[7].split('\t').nth(col), Some("nan,nan,nan,nan"));
        assert_eq!(lines[7].split('\t').next(), Some("0.02"));
        let cell = lines[8].split('\t').nth(col).unwrap();
        let q = inp.series.world_from_segment[2][ring].unwrap();
        let want = format!("{:.9},{:.9},{:.9},{:.9}", q.w, q.x, q.y, q.z);
        assert_eq!(cell, want);
    }

    #[test]
    fn mot_counts_columns_with_time_and_refuses_a_session_without_angles() {
        let mut inp = input(4, 100.0);
        for a in &mut inp.series.angles {
            a.rad[Joint::Wrist] = None;
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mot");
        write_mot(&inp, &path).unwrap();
        let t = text(&path);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[0], "Coordinates");
        assert_eq!(lines[2], "nRows=4");
        assert_eq!(lines[3], format!("nColumns={}", 1 + 3 * (Joint::COUNT - 1)));
        assert_eq!(lines[6].split('\t').count(), 1 + 3 * (Joint::COUNT - 1));
        assert!(!lines[6].contains("wrist_flexion"));
        assert_eq!(lines.len(), 7 + 4);
        let deg: f64 = lines[8].split('\t').nth(1).unwrap().parse().unwrap();
        let want = inp.series.angles[1]
            .deg(Joint::ThumbCmc, JointDof::Flexion)
            .unwrap();
        assert!((deg - want).abs() < 1e-6, "{deg} {want}");

        // An instant with one joint unmeasured is left out, the others keep their times.
        inp.series.angles[2].rad[Joint::Pip(Finger::Ring)] = None;
        write_mot(&inp, &path).unwrap();
        let t = text(&path);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines[2], "nRows=3");
        let times: Vec<&str> = lines[7..]
            .iter()
            .map(|l| l.split('\t').next().unwrap())
            .collect();
        assert_eq!(times, ["0", "0.01", "0.03"]);

        for a in &mut inp.series.angles {
            a.rad = PerJoint::splat(None);
        }
        let err = write_mot(&inp, &path).unwrap_err().to_string();
        assert!(err.contains("a.mot") && err.contains("no joint"), "{err}");
    }
}
