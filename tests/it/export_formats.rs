//! The OpenSim (`sto`, `mot`), C3D and BVH exports of two simulated sessions (a right hand pinching
//! with every sensor, a left hand making fists with strips on thumb and index only and no forearm
//! sensor), each read back by a parser that is not ours where one exists (c3dio's reader, bvh_anim)
//! and checked for content: quaternions against the angle series, angles against the CSV export and
//! the simulator's truth, markers and BVH forward kinematics against `kinematics::reconstruct`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use glam::{DQuat, DVec3};
use handmocap_core::anatomy::{
    Finger, Joint, JointDof, PerJoint, PerSegment, Segment, Side, StripPosition,
};
use handmocap_core::kinematics::{
    HandReconstruction, JointFrames, KinematicsOptions, joint_angles_in, reconstruct,
};
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::angles::write_angles_csv;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::export;

struct Session {
    _dir: tempfile::TempDir,
    session: PathBuf,
    input: DerivedSession,
    /// Library exports by extension (`sto`, `mot`, `c3d`, `bvh`, `csv`, `json`).
    files: HashMap<&'static str, PathBuf>,
}

impl Session {
    fn file(&self, ext: &str) -> &Path {
        &self.files[ext]
    }

    fn text(&self, ext: &str) -> String {
        std::fs::read_to_string(self.file(ext)).unwrap()
    }

    /// The posed hand at instant `k` (every instant of these sessions has a hand orientation).
    fn pose(&self, k: usize) -> HandReconstruction {
        let s = &self.input.series;
        let hand = s.world_from_segment[k][Segment::Hand].unwrap();
        reconstruct(&s.model, hand, &s.angles[k], DVec3::ZERO)
    }
}

fn record_and_export(record_args: &[&str]) -> Session {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("s");
    let ok = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .env("XDG_CONFIG_HOME", crate::common::NO_USER_CONFIG)
        .args(["record", "--sim"])
        .args(record_args)
        .arg("--out")
        .arg(&session)
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(ok.success());
    let input = DerivedSession::load(
        &session,
        ReprocessMode::Offline,
        100.0,
        &KinematicsOptions::default(),
        &|_| {},
    )
    .unwrap();
    let mut files = HashMap::new();
    for ext in ["sto", "mot", "c3d", "bvh", "csv", "json"] {
        let path = dir.path().join(format!("out.{ext}"));
        match ext {
            "sto" => export::opensim::write_sto(&input, &path).unwrap(),
            "mot" => export::opensim::write_mot(&input, &path).unwrap(),
            "c3d" => export::c3d::write_c3d(&input, &path).unwrap(),
            "bvh" => export::bvh::write_bvh(&input, &path).unwrap(),
            "json" => export::json::write_json(&input, &path).unwrap(),
            _ => write_angles_csv(&input.series, export::create(&path).unwrap()).unwrap(),
        }
        files.insert(ext, path);
    }
    Session {
        _dir: dir,
        session,
        input,
        files,
    }
}

/// Right hand, every strip and the forearm sensor, the pinch scenario.
fn right() -> &'static Session {
    static S: OnceLock<Session> = OnceLock::new();
    S.get_or_init(|| record_and_export(&["--scenario", "pinch", "--seconds", "8"]))
}

/// Left hand, strips on thumb and index only, no forearm sensor, the fist scenario.
fn left() -> &'static Session {
    static S: OnceLock<Session> = OnceLock::new();
    S.get_or_init(|| {
        record_and_export(&[
            "--scenario",
            "fist",
            "--seconds",
            "6",
            "--side",
            "left",
            "--strips",
            "index,thumb",
            "--no-forearm",
        ])
    })
}

/// An OpenSim table: header lines (up to `endheader`), column labels, rows of tab-separated cells.
struct Table {
    header: Vec<String>,
    labels: Vec<String>,
    rows: Vec<Vec<String>>,
}

fn read_table(text: &str) -> Table {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .by_ref()
        .take_while(|l| *l != "endheader")
        .map(str::to_owned)
        .collect();
    let labels: Vec<String> = lines
        .next()
        .unwrap()
        .split('\t')
        .map(str::to_owned)
        .collect();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split('\t').map(str::to_owned).collect())
        .collect();
    for r in &rows {
        assert_eq!(r.len(), labels.len(), "row length");
    }
    Table {
        header,
        labels,
        rows,
    }
}

fn col(t: &Table, label: &str) -> usize {
    t.labels.iter().position(|l| l == label).unwrap()
}

fn parse_quat(cell: &str) -> Option<DQuat> {
    let v: Vec<f64> = cell.split(',').map(|c| c.parse().unwrap()).collect();
    assert_eq!(v.len(), 4, "{cell}");
    (!v[0].is_nan()).then(|| DQuat::from_xyzw(v[1], v[2], v[3], v[0]))
}

#[test]
fn sto_holds_the_series_quaternions_and_their_relative_rotations_give_the_mot_angles() {
    for s in [right(), left()] {
        let t = read_table(&s.text("sto"));
        assert_eq!(
            t.header,
            [
                "DataRate=100.000000",
                "DataType=Quaternion",
                "version=3",
                "OpenSimVersion=4.6"
            ]
        );
        let series = &s.input.series;
        assert_eq!(t.rows.len(), series.t_s.len());
        assert_eq!(t.labels[0], "time");
        // One column per segment with a sensor: 17 on the right hand, hand + 2 strips on the left.
        let want: Vec<String> = Segment::all()
            .filter(|seg| series.world_from_segment.iter().any(|r| r[*seg].is_some()))
            .map(|seg| format!("{}_imu", seg.name()))
            .collect();
        assert_eq!(&t.labels[1..], &want[..]);
        let mut worst = 0.0f64;
        for (k, row) in t.rows.iter().enumerate() {
            assert!((row[0].parse::<f64>().unwrap() - series.t_s[k]).abs() < 1e-12);
            for seg in Segment::all() {
                let Some(c) = t
                    .labels
                    .iter()
                    .position(|l| *l == format!("{}_imu", seg.name()))
                else {
                    continue;
                };
                match (parse_quat(&row[c]), series.world_from_segment[k][seg]) {
                    (Some(got), Some(q)) => {
                        worst = worst.max((got - q).length());
                        assert!((got.length() - 1.0).abs() < 1e-8);
                    }
                    (None, None) => {}
                    (got, q) => panic!("{} at {k}: {got:?} vs {q:?}", seg.name()),
                }
            }
        }
        assert!(worst < 1e-8, "quaternion components differ by {worst}");
        println!(
            "sto ({:?} hand): {} rows x {} segments, components within {worst:.1e} of the series",
            series.model.side,
            t.rows.len(),
            t.labels.len() - 1
        );

        // Joint angles recomputed from the file's quaternions and the joint frames the JSON export
        // gives are the .mot's angles.
        let frames = joint_frames_of_json(&s.text("json"));
        let mot = read_table(&s.text("mot"));
        let mut worst_deg = 0.0f64;
        for (row, mrow) in t.rows.iter().zip(&mot.rows) {
            assert_eq!(row[0], mrow[0]);
            let mut segs = PerSegment::splat(None);
            for seg in Segment::all() {
                if let Some(c) = t
                    .labels
                    .iter()
                    .position(|l| *l == format!("{}_imu", seg.name()))
                {
                    segs[seg] = parse_quat(&row[c]);
                }
            }
            let a = joint_angles_in(&segs, &frames, series.model.side);
            for j in [
                Joint::Pip(Finger::Index),
                Joint::ThumbMcp,
                Joint::Mcp(Finger::Index),
            ] {
                for (i, dof) in JointDof::ALL.into_iter().enumerate() {
                    let label = format!("{}_{}", j.name(), dof.name());
                    let from_mot: f64 = mrow[col(&mot, &label)].parse().unwrap();
                    let from_sto = a.get(j).unwrap()[i].to_degrees();
                    worst_deg = worst_deg.max((from_mot - from_sto).abs());
                }
            }
        }
        assert!(worst_deg < 1e-5, "{worst_deg}°");
    }
}

#[test]
fn mot_header_counts_its_table_and_its_angles_are_the_csv_export_and_follow_the_pinch() {
    for s in [right(), left()] {
        let text = s.text("mot");
        let t = read_table(&text);
        let n = s.input.series.t_s.len();
        assert_eq!(t.header[0], "Coordinates");
        assert_eq!(t.header[1], "version=1");
        assert_eq!(t.header[2], format!("nRows={}", t.rows.len()));
        assert_eq!(t.header[3], format!("nColumns={}", t.labels.len()));
        assert_eq!(t.header[4], "inDegrees=yes");
        assert_eq!(t.header.len(), 5);
        // No instant of these sessions has a gap, so every one is a row.
        assert_eq!(t.rows.len(), n);
        let measured: Vec<Joint> = if s.input.series.model.side == Side::Right {
            Joint::all().collect()
        } else {
            // Without a forearm sensor the wrist is unmeasured; without strips, middle to little.
            Joint::all()
                .filter(|j| {
                    matches!(
                        j,
                        Joint::ThumbCmc
                            | Joint::ThumbMcp
                            | Joint::ThumbIp
                            | Joint::Mcp(Finger::Index)
                    ) || matches!(j, Joint::Pip(Finger::Index) | Joint::Dip(Finger::Index))
                })
                .collect()
        };
        assert_eq!(t.labels.len(), 1 + 3 * measured.len());

        // Against the CSV export (4 decimals) column by column.
        let mut csv = csv::Reader::from_path(s.file("csv")).unwrap();
        let csv_header: Vec<String> = csv.headers().unwrap().iter().map(str::to_owned).collect();
        let csv_rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
        let mut worst = 0.0f64;
        for j in &measured {
            for dof in JointDof::ALL {
                let mc = col(&t, &format!("{}_{}", j.name(), dof.name()));
                let cc = csv_header
                    .iter()
                    .position(|h| *h == dof.column(*j))
                    .unwrap();
                for (m, c) in t.rows.iter().zip(&csv_rows) {
                    let (a, b): (f64, f64) = (m[mc].parse().unwrap(), c[cc].parse().unwrap());
                    worst = worst.max((a - b).abs());
                }
            }
        }
        assert!(worst <= 5.1e-5, "mot and csv differ by {worst}°");
    }

    // The pinch itself: index PIP flexion follows the simulator's truth (0 to 55°).
    let s = right();
    let t = read_table(&s.text("mot"));
    let mut truth = csv::Reader::from_path(s.session.join("truth.csv")).unwrap();
    let th: Vec<String> = truth.headers().unwrap().iter().map(str::to_owned).collect();
    let tc = th
        .iter()
        .position(|h| h == "index_pip_flexion_deg")
        .unwrap();
    let mc = col(&t, "index_pip_flexion");
    let (mut sq, mut count, mut peak) = (0.0, 0, 0.0f64);
    for (m, r) in t.rows.iter().zip(truth.records().map(Result::unwrap)) {
        assert!((m[0].parse::<f64>().unwrap() - r[0].parse::<f64>().unwrap()).abs() < 1e-9);
        let (a, b): (f64, f64) = (m[mc].parse().unwrap(), r[tc].parse().unwrap());
        if m[0].parse::<f64>().unwrap() >= 2.0 {
            sq += (a - b).powi(2);
            count += 1;
        }
        peak = peak.max(a);
    }
    let rmse = (sq / f64::from(count)).sqrt();
    println!("mot: index_pip_flexion peak {peak:.1}°, RMSE against the truth {rmse:.2}°");
    assert!(peak > 45.0 && rmse < 3.0, "peak {peak}, RMSE {rmse}");
}

fn c3d_point(c: &c3dio::C3d, frame: usize, marker: usize) -> (DVec3, f32) {
    let p = c.points[frame][marker];
    (
        DVec3::new(p[0].into(), p[1].into(), p[2].into()),
        p.residual,
    )
}

#[test]
fn c3d_markers_are_the_reconstructed_hand_in_mm_and_points_past_an_unmeasured_segment_are_invalid()
{
    for s in [right(), left()] {
        let c = c3dio::C3d::load_path(s.file("c3d").to_owned()).unwrap();
        let n = s.input.series.t_s.len();
        assert_eq!(c.points.rows(), n);
        assert_eq!(c.points.frame_rate, 100.0);
        assert_eq!(c.points.units.iter().collect::<String>().trim(), "mm");
        let labels: Vec<String> = c
            .points
            .labels
            .iter()
            .map(|l| l.trim().to_owned())
            .collect();
        let sites = export::c3d::Site::all();
        assert_eq!(labels.len(), 22);
        for (l, site) in labels.iter().zip(&sites) {
            assert_eq!(*l, site.label());
        }
        assert_eq!(
            labels[2..6],
            ["thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip"]
        );
        let invalid: Vec<&str> = if s.input.series.model.side == Side::Right {
            vec![]
        } else {
            let mut v = vec!["elbow"];
            for f in ["middle", "ring", "little"] {
                v.extend(
                    labels
                        .iter()
                        .filter(|l| l.starts_with(f) && !l.ends_with("mcp"))
                        .map(String::as_str),
                );
            }
            v
        };
        let model = &s.input.series.model;
        let (mut worst, mut worst_bone) = (0.0f64, 0.0f64);
        for k in 0..n {
            let pose = s.pose(k);
            for (m, site) in sites.iter().enumerate() {
                let (p, residual) = c3d_point(&c, k, m);
                if invalid.contains(&labels[m].as_str()) {
                    assert!(residual < 0.0 && p == DVec3::ZERO, "{} at {k}", labels[m]);
                    continue;
                }
                assert!(residual > 0.0, "{} at {k}", labels[m]);
                let want = site.position_m(&pose.positions) * 1000.0;
                worst = worst.max((p - want).length());
            }
            // Geometry: the distal phalanx of the index is as long as the model's, every frame.
            let (tip, _) = c3d_point(&c, k, 2 + 4 * Finger::Index.index() + 3);
            let (dip, _) = c3d_point(&c, k, 2 + 4 * Finger::Index.index() + 2);
            let length = model.digit(Finger::Index).lengths_m[2] * 1000.0;
            worst_bone = worst_bone.max(((tip - dip).length() - length).abs());
        }
        println!(
            "c3d ({:?} hand): {n} frames x 22 markers, worst {worst:.4} mm from reconstruct, \
             distal index phalanx length within {worst_bone:.4} mm",
            model.side
        );
        assert!(worst < 0.02 && worst_bone < 0.03, "{worst} {worst_bone}");
    }
}

/// World positions of every joint and end site of a parsed BVH at `frame`, by forward kinematics as
/// the format defines it: a joint sits at its parent's position plus the parent's rotation applied
/// to its offset; its rotation is its parent's times its channels' rotations in the listed order.
fn bvh_forward_kinematics(
    bvh: &bvh_anim::Bvh,
    frame: usize,
) -> (HashMap<String, DVec3>, HashMap<String, DVec3>) {
    use bvh_anim::ChannelType as C;
    let f = bvh.frames().nth(frame).unwrap();
    let mut rot: Vec<DQuat> = Vec::new();
    let mut pos: Vec<DVec3> = Vec::new();
    let (mut joints, mut ends) = (HashMap::new(), HashMap::new());
    macro_rules! v {
        ($m:expr) => {{
            let m = $m;
            DVec3::new(m.x.into(), m.y.into(), m.z.into())
        }};
    }
    for j in bvh.joints() {
        let d = j.data();
        let (mut r, mut p) = match d.parent_index() {
            Some(parent) => (rot[parent], pos[parent] + rot[parent] * v!(d.offset())),
            None => (DQuat::IDENTITY, v!(d.offset())),
        };
        for ch in d.channels() {
            let x = f64::from(*f.get(ch).unwrap());
            match ch.channel_type() {
                C::PositionX => p.x += x,
                C::PositionY => p.y += x,
                C::PositionZ => p.z += x,
                C::RotationX => r *= DQuat::from_rotation_x(x.to_radians()),
                C::RotationY => r *= DQuat::from_rotation_y(x.to_radians()),
                C::RotationZ => r *= DQuat::from_rotation_z(x.to_radians()),
            }
        }
        assert_eq!(rot.len(), d.index());
        rot.push(r);
        pos.push(p);
        let name = d.name().to_string();
        if let Some(e) = d.end_site() {
            ends.insert(name.clone(), p + r * v!(e));
        }
        joints.insert(name, p);
    }
    (joints, ends)
}

#[test]
fn bvh_forward_kinematics_puts_every_joint_and_fingertip_where_reconstruct_does() {
    let bvh_from_enu = export::bvh::bvh_from_enu();
    for s in [right(), left()] {
        let bvh = bvh_anim::from_bytes(std::fs::read(s.file("bvh")).unwrap()).unwrap();
        let series = &s.input.series;
        let n = series.t_s.len();
        assert_eq!(bvh.frames().count(), n);
        assert!((bvh.frame_time().as_secs_f64() - 0.01).abs() < 1e-9);
        let names: Vec<String> = bvh.joints().map(|j| j.data().name().to_string()).collect();
        let want: Vec<String> = export::bvh::joint_order()
            .iter()
            .map(|s| s.name())
            .collect();
        assert_eq!(names, want);
        for j in bvh.joints() {
            let d = j.data();
            let parent = d.parent_index().map(|p| names[p].clone());
            let seg = export::bvh::joint_order()[d.index()];
            assert_eq!(parent, seg.parent().map(|p| p.name()));
            assert_eq!(d.channels().len(), if parent.is_none() { 6 } else { 3 });
            assert_eq!(
                d.end_site().is_some(),
                matches!(seg, Segment::Digit(_, StripPosition::Distal))
            );
        }
        let (mut worst_joint, mut worst_tip) = (0.0f64, 0.0f64);
        for k in 0..n {
            let (joints, ends) = bvh_forward_kinematics(&bvh, k);
            let p = s.pose(k).positions;
            let to_bvh = |m: DVec3| bvh_from_enu * m;
            worst_joint = worst_joint
                .max((joints["hand"] - to_bvh(p.wrist_m)).length())
                .max((joints["forearm"] - to_bvh(p.elbow_m)).length());
            for f in Finger::ALL {
                for (i, pos) in StripPosition::ALL.into_iter().enumerate() {
                    let name = Segment::Digit(f, pos).name();
                    let want = to_bvh(p.digit_points_m[f.index()][i]);
                    worst_joint = worst_joint.max((joints[&name] - want).length());
                }
                let distal = Segment::Digit(f, StripPosition::Distal).name();
                let tip = to_bvh(p.digit_points_m[f.index()][3]);
                worst_tip = worst_tip.max((ends[&distal] - tip).length());
            }
        }
        println!(
            "bvh ({:?} hand): {n} frames, worst joint {:.4} mm, worst fingertip {:.4} mm from reconstruct",
            series.model.side,
            worst_joint * 1000.0,
            worst_tip * 1000.0
        );
        assert!(
            worst_tip < 1e-4 && worst_joint < 1e-4,
            "{worst_tip} {worst_joint} m"
        );

        // Below the root the channels are the joint angles (signs of ab/adduction and rotation
        // mirrored on a left hand), so a BVH curve reads like the .mot column.
        let mot = read_table(&s.text("mot"));
        let sign = if series.model.side == Side::Left {
            -1.0
        } else {
            1.0
        };
        let joint_col = |name: &str| names.iter().position(|x| x == name).unwrap();
        let mut worst_deg = 0.0f64;
        for (frame, row) in bvh.frames().zip(&mot.rows) {
            let mid = bvh.joints().nth(joint_col("index_middle")).unwrap();
            let ch = mid.data().channels();
            let [z, x, y] = [0, 1, 2].map(|i| f64::from(*frame.get(&ch[i]).unwrap()));
            let m = |label: &str| row[col(&mot, label)].parse::<f64>().unwrap();
            worst_deg = worst_deg
                .max((z - m("index_pip_flexion")).abs())
                .max((x - sign * m("index_pip_adduction")).abs())
                .max((y - sign * m("index_pip_rotation")).abs());
        }
        assert!(worst_deg < 1e-4, "{worst_deg}°");
    }
}

#[test]
fn the_cli_writes_each_format_exactly_as_the_library_does() {
    let s = right();
    let dir = tempfile::tempdir().unwrap();
    for ext in ["sto", "mot", "c3d", "bvh"] {
        let out = dir.path().join(format!("cli.{ext}"));
        let ok = Command::new(env!("CARGO_BIN_EXE_handmocap"))
            .args(["export", "--format", ext, "--out"])
            .arg(&out)
            .arg(&s.session)
            .stderr(std::process::Stdio::null())
            .status()
            .unwrap();
        assert!(ok.success(), "{ext}");
        assert!(
            std::fs::read(&out).unwrap() == std::fs::read(s.file(ext)).unwrap(),
            "{ext} differs"
        );
    }
}

/// The joint frames of a JSON export's `mounting.joint_frames`.
fn joint_frames_of_json(text: &str) -> JointFrames {
    let doc: serde_json::Value = serde_json::from_str(text).unwrap();
    let quat = |v: &serde_json::Value| {
        let c: Vec<f64> = v
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        DQuat::from_xyzw(c[1], c[2], c[3], c[0])
    };
    let mut frames = JointFrames {
        proximal: PerJoint::splat(DQuat::IDENTITY),
        distal: PerJoint::splat(DQuat::IDENTITY),
    };
    let list = doc["mounting"]["joint_frames"].as_array().unwrap();
    assert_eq!(list.len(), Joint::COUNT);
    for f in list {
        let j = Joint::all()
            .find(|j| j.name() == f["joint"].as_str().unwrap())
            .unwrap();
        frames.proximal[j] = quat(&f["proximal"]);
        frames.distal[j] = quat(&f["distal"]);
    }
    frames
}
