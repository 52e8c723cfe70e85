//! `--format json`: the session's metadata plus its data as arrays, one self-describing document
//! (schema in docs/EXPORTS.md, `"format": "handmocap-export"`, `"version": 1`). Unmeasured values are
//! `null`; angles in degrees, quaternions `world_from_segment` (ENU, scalar first).

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::ExportError;
use crate::derive::DerivedSession;
use crate::derive::angles::AngleSeries;
use crate::recording::SessionMeta;
use handmocap_core::anatomy::{Joint, JointDof, Segment};

pub const FORMAT: &str = "handmocap-export";
pub const VERSION: u32 = 1;

#[derive(Serialize)]
struct Document<'a> {
    format: &'static str,
    version: u32,
    session: &'a SessionMeta,
    rate_hz: f64,
    hand: Hand,
    mounting: Option<Mounting>,
    /// `used`, `switched-off` or `none-recorded` (docs/EXPORTS.md).
    magnetometer: crate::derive::angles::MagnetometerUse,
    t_s: &'a [f64],
    joints: Vec<JointData<'a>>,
    segments: Vec<SegmentData<'a>>,
}

#[derive(Serialize)]
struct Hand {
    side: &'static str,
    length_m: f64,
    breadth_m: f64,
}

#[derive(Serialize)]
struct Mounting {
    /// Session time range of the reference pose used, s.
    reference_pose_s: Option<[f64; 2]>,
    hinge_axes: Vec<HingeAxis>,
    /// Per segment: how far the estimated mounting is from the nominal strip layout, degrees.
    correction_deg: Vec<(String, f64)>,
    /// Per joint, the frames its angles are measured in, in its two segments.
    joint_frames: Vec<JointFrame>,
}

/// One joint's frames: `segment_from_joint` in its proximal and its distal segment, `[w, x, y, z]`.
/// The joint's angles are the z-x'-y'' Euler angles of `(proximal · p)⁻¹ · (distal · d)`, with the
/// segments' `world_from_segment`.
#[derive(Serialize)]
struct JointFrame {
    joint: String,
    proximal: [f64; 4],
    distal: [f64; 4],
}

#[derive(Serialize)]
struct HingeAxis {
    joint: String,
    used: bool,
    deviation_from_nominal_deg: [f64; 2],
    rms_residual_rad_s: f64,
}

#[derive(Serialize)]
struct JointData<'a> {
    name: String,
    flexion_deg: AngleColumn<'a>,
    adduction_deg: AngleColumn<'a>,
    rotation_deg: AngleColumn<'a>,
}

#[derive(Serialize)]
struct SegmentData<'a> {
    name: String,
    /// `[w, x, y, z]` per instant, `null` where the segment has no sensor.
    world_from_segment: QuatColumn<'a>,
}

/// One angle of one joint over the series, written as it is serialised (the document is never
/// built in memory: an hour at 100 Hz would be about half a gigabyte of columns).
struct AngleColumn<'a> {
    series: &'a AngleSeries,
    joint: Joint,
    dof: JointDof,
}

impl Serialize for AngleColumn<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(
            self.series
                .angles
                .iter()
                .map(|a| a.deg(self.joint, self.dof).map(|v| round(v, 4))),
        )
    }
}

/// One segment's orientation over the series, written as it is serialised.
struct QuatColumn<'a> {
    series: &'a AngleSeries,
    segment: Segment,
}

impl Serialize for QuatColumn<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(
            self.series
                .world_from_segment
                .iter()
                .map(|row| row[self.segment].map(|q| [q.w, q.x, q.y, q.z].map(|v| round(v, 7)))),
        )
    }
}

/// Rounds to a fixed number of decimals so the file stays readable and diffable.
fn round(v: f64, decimals: i32) -> f64 {
    let f = 10f64.powi(decimals);
    (v * f).round() / f
}

pub fn write_json(input: &DerivedSession, path: &Path) -> Result<(), ExportError> {
    let s = &input.series;
    let angle = |joint: Joint, dof: JointDof| AngleColumn {
        series: s,
        joint,
        dof,
    };
    let joints = Joint::all()
        .map(|j| JointData {
            name: j.name(),
            flexion_deg: angle(j, JointDof::Flexion),
            adduction_deg: angle(j, JointDof::Adduction),
            rotation_deg: angle(j, JointDof::Rotation),
        })
        .collect();
    let segments = Segment::all()
        .map(|seg| SegmentData {
            name: seg.name(),
            world_from_segment: QuatColumn {
                series: s,
                segment: seg,
            },
        })
        .collect();
    let mounting = s.mounting.as_ref().map(|m| Mounting {
        reference_pose_s: m
            .reference
            .as_ref()
            .map(|r| [r.start as f64 / s.rate_hz, r.end as f64 / s.rate_hz]),
        hinge_axes: m
            .hinge_fits
            .iter()
            .map(|f| HingeAxis {
                joint: f.joint.name(),
                used: f.used,
                deviation_from_nominal_deg: f.deviation_from_nominal_deg.map(|d| round(d, 3)),
                rms_residual_rad_s: round(f.rms_residual_rad_s, 5),
            })
            .collect(),
        correction_deg: Segment::all()
            .map(|seg| (seg.name(), round(m.correction_deg[seg], 3)))
            .collect(),
        joint_frames: {
            let frames = m.joint_frames(&s.model);
            let wxyz = |q: glam::DQuat| [q.w, q.x, q.y, q.z].map(|v| round(v, 9));
            Joint::all()
                .map(|j| JointFrame {
                    joint: j.name(),
                    proximal: wxyz(frames.proximal[j]),
                    distal: wxyz(frames.distal[j]),
                })
                .collect()
        },
    });
    let doc = Document {
        format: FORMAT,
        version: VERSION,
        session: &input.meta,
        rate_hz: s.rate_hz,
        hand: Hand {
            side: s.model.side.name(),
            length_m: s.model.hand_length_m,
            breadth_m: s.model.hand_breadth_m,
        },
        mounting,
        magnetometer: s.magnetometer,
        t_s: &s.t_s,
        joints,
        segments,
    };
    let mut out = super::create(path)?;
    serde_json::to_writer(&mut out, &doc).map_err(|e| ExportError::format(path, e))?;
    out.flush().map_err(|e| ExportError::io(path, e))
}
