//! `--format bvh`: the session's scaled hand model as a BVH skeleton (one joint per segment at its
//! proximal joint centre, offsets in metres) and the posed hand (`kinematics::reconstruct`) as
//! per-frame `Zrotation Xrotation Yrotation` channels, Y-up world for Blender (docs/EXPORTS.md).

use std::io::Write;
use std::path::Path;

use glam::{DQuat, DVec3};

use super::{ExportError, check_series, reconstruction};
use crate::derive::DerivedSession;
use handmocap_core::anatomy::{Finger, HandModel, Segment, StripPosition};
use handmocap_core::kinematics::zxy_from_quat;

/// Decimals of offsets and positions (m) and of angles (degrees).
const DECIMALS: usize = 6;

/// BVH world from the ENU world: a rotation of −90° about x, so that up (ENU +z) is BVH +Y, east is
/// +X and north is −Z (Blender's default BVH import, forward −Z and up Y, turns that back into ENU).
pub fn bvh_from_enu() -> DQuat {
    DQuat::from_rotation_x(-std::f64::consts::FRAC_PI_2)
}

/// The joints of the skeleton in BVH (depth-first) order: forearm (root, at the elbow), hand (at the
/// wrist), then each digit's three segments, each at its proximal joint centre.
pub fn joint_order() -> Vec<Segment> {
    let mut out = vec![Segment::Forearm, Segment::Hand];
    for f in Finger::ALL {
        out.extend(StripPosition::ALL.map(|p| Segment::Digit(f, p)));
    }
    out
}

/// Offset of a segment's joint from its parent's joint, in the parent's segment frame, m.
pub fn offset_m(model: &HandModel, segment: Segment) -> DVec3 {
    match segment {
        Segment::Forearm => DVec3::ZERO,
        Segment::Hand => DVec3::new(0.0, -model.forearm_length_m, 0.0),
        Segment::Digit(f, StripPosition::Proximal) => model.digit(f).base_in_hand_m,
        Segment::Digit(f, p) => DVec3::new(0.0, -model.digit(f).lengths_m[p.index() - 1], 0.0),
    }
}

/// End site of a digit's distal segment (the fingertip), in that segment's frame, m.
pub fn tip_offset_m(model: &HandModel, finger: Finger) -> DVec3 {
    DVec3::new(0.0, -model.digit(finger).lengths_m[2], 0.0)
}

/// `Zrotation Xrotation Yrotation` values in degrees with `R_z · R_x · R_y = q`.
pub fn zxy_deg(q: DQuat) -> [f64; 3] {
    zxy_from_quat(q).map(f64::to_degrees)
}

/// Of the equivalent `Zrotation Xrotation Yrotation` triples of one rotation — `(z, x, y)` and
/// `(z + 180°, 180° − x, y + 180°)`, each up to whole turns — the one nearest `previous`, so that a
/// root turning through ±180° does not jump by a turn (or flip to the other solution) in the file.
pub fn nearest_equivalent(zxy: [f64; 3], previous: [f64; 3]) -> [f64; 3] {
    let unwrap = |v: f64, p: f64| v + 360.0 * ((p - v) / 360.0).round();
    let distance = |c: &[f64; 3]| {
        c.iter()
            .zip(&previous)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
    };
    let [z, x, y] = zxy;
    let [a, b] = [[z, x, y], [z + 180.0, 180.0 - x, y + 180.0]]
        .map(|c| [0, 1, 2].map(|i| unwrap(c[i], previous[i])));
    if distance(&b) < distance(&a) { b } else { a }
}

fn vec3(v: DVec3) -> String {
    format!("{:.p$} {:.p$} {:.p$}", v.x, v.y, v.z, p = DECIMALS)
}

fn hierarchy(model: &HandModel) -> String {
    const ROT: &str = "Zrotation Xrotation Yrotation";
    let mut h = String::from("HIERARCHY\n");
    let line = |h: &mut String, depth: usize, text: &str| {
        h.push_str(&"\t".repeat(depth));
        h.push_str(text);
        h.push('\n');
    };
    line(&mut h, 0, "ROOT forearm");
    line(&mut h, 0, "{");
    line(&mut h, 1, &format!("OFFSET {}", vec3(DVec3::ZERO)));
    line(
        &mut h,
        1,
        &format!("CHANNELS 6 Xposition Yposition Zposition {ROT}"),
    );
    line(&mut h, 1, "JOINT hand");
    line(&mut h, 1, "{");
    line(
        &mut h,
        2,
        &format!("OFFSET {}", vec3(offset_m(model, Segment::Hand))),
    );
    line(&mut h, 2, &format!("CHANNELS 3 {ROT}"));
    for f in Finger::ALL {
        for (depth, p) in (2..).zip(StripPosition::ALL) {
            let seg = Segment::Digit(f, p);
            line(&mut h, depth, &format!("JOINT {}", seg.name()));
            line(&mut h, depth, "{");
            line(
                &mut h,
                depth + 1,
                &format!("OFFSET {}", vec3(offset_m(model, seg))),
            );
            line(&mut h, depth + 1, &format!("CHANNELS 3 {ROT}"));
        }
        line(&mut h, 5, "End Site");
        line(&mut h, 5, "{");
        line(
            &mut h,
            6,
            &format!("OFFSET {}", vec3(tip_offset_m(model, f))),
        );
        line(&mut h, 5, "}");
        for depth in (2..5).rev() {
            line(&mut h, depth, "}");
        }
    }
    line(&mut h, 1, "}");
    line(&mut h, 0, "}");
    h
}

pub fn write_bvh(input: &DerivedSession, path: &Path) -> Result<(), ExportError> {
    let s = &input.series;
    check_series(s, path)?;
    let n = s.t_s.len();
    // Where the base unit has no orientation the previous pose is held (before the first one, the
    // first): a BVH frame cannot be left empty.
    let Some(mut held) = (0..n).find_map(|k| reconstruction(s, k)) else {
        return Err(ExportError::format(
            path,
            "the hand (base unit) has no orientation at any instant: nothing to pose",
        ));
    };
    let c = bvh_from_enu();
    let order = joint_order();
    let mut out = super::create(path)?;
    let io = |e| ExportError::io(path, e);
    out.write_all(hierarchy(&s.model).as_bytes()).map_err(io)?;
    write!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {:.9}\n",
        n,
        1.0 / s.rate_hz
    )
    .map_err(io)?;
    let mut root_previous: Option<[f64; 3]> = None;
    let mut values: Vec<String> = Vec::with_capacity(3 + 3 * order.len());
    for k in 0..n {
        if let Some(p) = reconstruction(s, k) {
            held = p;
        }
        let w = &held.world_from_segment;
        values.clear();
        let elbow = c * held.positions.elbow_m;
        values.extend([elbow.x, elbow.y, elbow.z].map(|v| format!("{v:.p$}", p = DECIMALS)));
        for seg in &order {
            let channels = match seg.parent() {
                None => {
                    let raw = zxy_deg((c * w[*seg]).normalize());
                    let root = nearest_equivalent(raw, root_previous.unwrap_or(raw));
                    root_previous = Some(root);
                    root
                }
                // The joint's rotation relative to its parent segment: for every joint but the thumb
                // CMC (whose parent frame is the palm, not the thumb's neutral) exactly the joint
                // angles, composed the same way.
                Some(parent) => zxy_deg((w[parent].inverse() * w[*seg]).normalize()),
            };
            values.extend(channels.map(|v| format!("{v:.p$}", p = DECIMALS)));
        }
        writeln!(out, "{}", values.join(" ")).map_err(io)?;
    }
    out.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_core::anatomy::quat_from_zxy;

    #[test]
    fn channels_recompose_every_orientation_including_gimbal_lock() {
        let mut worst = 0.0f64;
        for k in 0..2000 {
            let t = k as f64 * 0.37;
            let q = DQuat::from_rotation_z(t)
                * DQuat::from_rotation_x(1.3 * t.sin() * 1.3)
                * DQuat::from_rotation_y(2.1 * t);
            let [z, x, y] = zxy_deg(q);
            let back = quat_from_zxy(z.to_radians(), x.to_radians(), y.to_radians());
            worst = worst.max(back.angle_between(q));
        }
        for lock in [90.0f64, -90.0] {
            let q = quat_from_zxy(0.4, lock.to_radians(), -1.1);
            let [z, x, y] = zxy_deg(q);
            let back = quat_from_zxy(z.to_radians(), x.to_radians(), y.to_radians());
            worst = worst.max(back.angle_between(q));
        }
        assert!(worst < 1e-7, "{worst} rad");
    }

    #[test]
    fn the_nearest_equivalent_triple_is_the_same_rotation_and_unwraps_turns() {
        let q = |[z, x, y]: [f64; 3]| quat_from_zxy(z.to_radians(), x.to_radians(), y.to_radians());
        let raw = [-179.0, 20.0, 175.0];
        let near = nearest_equivalent(raw, [178.0, 19.0, -178.0]);
        assert!(
            (near[0] - 181.0).abs() < 1e-9 && (near[2] + 185.0).abs() < 1e-9,
            "{near:?}"
        );
        assert!(q(near).angle_between(q(raw)) < 1e-9);
        let flipped = nearest_equivalent([10.0, 85.0, -30.0], [-165.0, 96.0, 145.0]);
        assert!((flipped[0] + 170.0).abs() < 1e-9 && (flipped[1] - 95.0).abs() < 1e-9);
        assert!(q(flipped).angle_between(q([10.0, 85.0, -30.0])) < 1e-9);
    }

    #[test]
    fn an_instant_without_a_hand_orientation_holds_the_previous_pose() {
        let mut inp = crate::export::test_support::input(5, 100.0);
        inp.series.world_from_segment[2][Segment::Hand] = None;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.bvh");
        write_bvh(&inp, &path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let motion: Vec<&str> = text
            .lines()
            .skip_while(|l| *l != "MOTION")
            .skip(3)
            .collect();
        assert_eq!(motion.len(), 5);
        assert_eq!(motion[2], motion[1]);
        assert_ne!(motion[3], motion[2]);
        assert_eq!(motion[0].split(' ').count(), 3 + 3 * 17);

        for row in &mut inp.series.world_from_segment {
            row[Segment::Hand] = None;
        }
        let err = write_bvh(&inp, &path).unwrap_err().to_string();
        assert!(
            err.contains("h.bvh") && err.contains("no orientation"),
            "{err}"
        );
    }

    #[test]
    fn hierarchy_lists_seventeen_joints_with_their_channels_and_five_end_sites() {
        let model = HandModel::average().unwrap();
        let h = hierarchy(&model);
        assert_eq!(h.matches("JOINT ").count() + h.matches("ROOT ").count(), 17);
        assert_eq!(
            h.matches("CHANNELS 3 Zrotation Xrotation Yrotation")
                .count(),
            16
        );
        assert_eq!(h.matches("End Site").count(), 5);
        assert_eq!(h.matches('{').count(), h.matches('}').count());
        assert_eq!(joint_order().len(), 17);
    }
}
