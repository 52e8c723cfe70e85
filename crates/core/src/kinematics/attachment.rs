//! The guided attachment check: from segment orientations while the hand lies flat and then slowly
//! makes a fist, decide per segment whether its sensor sits as expected.
//!
//! What is checked, and why it can be told apart:
//! - **Not moving**: a digit segment whose orientation relative to the hand (to its parent, for the
//!   thumb) changes by less than [`MIN_MOTION_DEG`] during the fist: loose sensor, strip not on a
//!   finger, or a finger that did not bend.
//! - **Rotated about the finger**: during a fist the finger joints are hinges about the segment z axis
//!   (flexion, ISB). The motion of a segment relative to a reference segment, `q_ref⁻¹ q_seg`, taken
//!   from its flat value, is a rotation whose axis is expressed in the segment's own (estimated) frame,
//!   so the reference segment's mounting error cancels: a tilt of that axis away from z is this
//!   sensor's roll about the finger.
//! - **Angle offsets in the flat pose**: flat means every joint near zero. A sensor sitting tilted on
//!   its segment shows as an offset of its proximal joint and the opposite offset of its distal joint;
//!   the segment between them is blamed once.
//! - **Wrong finger**: a strip on another finger than assigned points sideways in the flat pose (the
//!   thumb by some 40°, neighbouring fingers by less): a large ab/adduction offset of the proximal
//!   joint. Neighbouring fingers that point the same way cannot be told apart by this check.

use glam::{DQuat, DVec3};

use super::{JointAngles, joint_angles};
use crate::anatomy::{
    Finger, HandModel, Joint, PerSegment, Segment, StripPosition, rotation_vector,
};

/// Least rotation (°) a digit segment must show during the fist to count as moving.
pub const MIN_MOTION_DEG: f64 = 15.0;
/// Tilt (°) of the bending axis from the segment's flexion axis above which a sensor is rotated.
pub const MAX_AXIS_TILT_DEG: f64 = 25.0;
/// Flat-pose flexion or rotation offset (°) above which a sensor sits tilted.
pub const MAX_FLAT_OFFSET_DEG: f64 = 20.0;
/// Flat-pose ab/adduction offset (°) of a proximal digit segment above which the strip may be on
/// another finger.
pub const MAX_FLAT_SPREAD_DEG: f64 = 25.0;
/// Flat-pose offset (°) of any angle of a digit's first joint so large that the strip is more likely on
/// another digit than tilted on this one.
pub const WRONG_DIGIT_DEG: f64 = 45.0;

/// What is wrong with one segment's sensor.
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    /// The setup expects a sensor here but none delivered data.
    NoData,
    /// The segment hardly moved during the fist.
    NotMoving { max_deg: f64 },
    /// The sensor is rotated about the finger's long axis by about `deg`.
    RotatedAboutFinger { deg: f64 },
    /// In the flat pose the joint into this segment reads `deg` in `what` (flexion/rotation).
    FlatOffset {
        joint: Joint,
        what: &'static str,
        deg: f64,
    },
    /// In the flat pose the segment sits far from where this digit's first segment sits
    /// (flexion, ab/adduction, rotation of its proximal joint, °): the strip may be on another digit.
    WrongDigit { deg: [f64; 3] },
}

impl Problem {
    /// Plain-language finding and what to do about it.
    pub fn message(&self, segment: Segment) -> String {
        let name = segment_words(segment);
        match self {
            Problem::NoData => {
                format!("No data from the {name} sensor: check that the strip is plugged in.")
            }
            Problem::NotMoving { max_deg } => format!(
                "The {name} sensor hardly moved ({max_deg:.0}°) during the fist: the strip may be \
                 loose or not on this finger, or the finger did not bend. Re-tape it and repeat."
            ),
            Problem::RotatedAboutFinger { deg } => format!(
                "The {name} sensor is turned about {deg:.0}° around the finger: re-tape the strip \
                 straight along the back of the finger."
            ),
            Problem::FlatOffset { joint, what, deg } => format!(
                "With the hand flat the {} reads {deg:+.0}° {what}: the {name} sensor sits tilted, \
                 or the finger is not flat. Press the strip flat onto the finger.",
                joint_words(*joint)
            ),
            Problem::WrongDigit { deg } => format!(
                "With the hand flat the {name} sensor sits far from where it should ({:+.0}° \
                 flexion, {:+.0}° ab/adduction, {:+.0}° rotation): is this strip on the right \
                 finger? Check the finger assignment in Setup.",
                deg[0], deg[1], deg[2]
            ),
        }
    }
}

/// The check's outcome for one segment that should carry a sensor.
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentCheck {
    pub segment: Segment,
    /// Largest rotation during the fist (°), relative to the reference segment.
    pub motion_deg: Option<f64>,
    /// Tilt of the bending axis from the flexion axis (°), where there was enough motion.
    pub axis_tilt_deg: Option<f64>,
    pub problems: Vec<Problem>,
}

impl SegmentCheck {
    pub fn ok(&self) -> bool {
        self.problems.is_empty()
    }
}

/// Everything the check looks at: orientations over time and the two steps' time ranges.
#[derive(Clone, Copy, Debug)]
pub struct CheckInput<'a> {
    /// `(t_s, world_from_segment)` in time order.
    pub samples: &'a [(f64, PerSegment<Option<DQuat>>)],
    pub flat_s: [f64; 2],
    pub fist_s: [f64; 2],
    pub model: &'a HandModel,
    /// Which segments the setup says carry a sensor.
    pub expected: PerSegment<bool>,
}

/// Which segments carry a sensor: the back of the hand always, each digit with a strip, and the
/// forearm if its sensor is in use.
pub fn expected_sensors(strip_fingers: &[Option<Finger>; 5], forearm: bool) -> PerSegment<bool> {
    let mut expected = PerSegment::splat(false);
    expected[Segment::Hand] = true;
    expected[Segment::Forearm] = forearm;
    for f in strip_fingers.iter().flatten() {
        for j in f.joints() {
            expected[j.distal()] = true;
        }
    }
    expected
}

/// Runs the check. Segments not expected to carry a sensor are not reported.
pub fn check_attachment(input: &CheckInput<'_>) -> Vec<SegmentCheck> {
    let in_range = |t: f64, [a, b]: [f64; 2]| t >= a && t <= b;
    let flat: Vec<&PerSegment<Option<DQuat>>> = input
        .samples
        .iter()
        .filter(|(t, _)| in_range(*t, input.flat_s))
        .map(|(_, q)| q)
        .collect();
    let fist: Vec<&PerSegment<Option<DQuat>>> = input
        .samples
        .iter()
        .filter(|(t, _)| in_range(*t, input.fist_s))
        .map(|(_, q)| q)
        .collect();
    let flat_mean = PerSegment::from_fn(|seg| mean_orientation(flat.iter().filter_map(|s| s[seg])));
    let flat_angles = joint_angles(&flat_mean, input.model, input.model.side);

    let mut out: Vec<SegmentCheck> = Segment::all()
        .filter(|s| input.expected[*s])
        .map(|segment| {
            let mut c = SegmentCheck {
                segment,
                motion_deg: None,
                axis_tilt_deg: None,
                problems: Vec::new(),
            };
            if flat_mean[segment].is_none() {
                c.problems.push(Problem::NoData);
                return c;
            }
            if let Some(reference) = motion_reference(segment) {
                motion_findings(&mut c, reference, &flat_mean, &fist);
            }
            c
        })
        .collect();
    flat_findings(&mut out, &flat_angles);
    out
}

/// The segment a digit segment's fist motion is measured against: its parent, so the motion is one
/// joint's, a hinge about the segment's z in a fist. `None`: no motion check (hand, forearm, and the
/// thumb's proximal segment, whose CMC joint is not a hinge).
fn motion_reference(segment: Segment) -> Option<Segment> {
    match segment {
        Segment::Digit(Finger::Thumb, StripPosition::Proximal) => None,
        Segment::Digit(_, _) => segment.parent(),
        Segment::Hand | Segment::Forearm => None,
    }
}

fn motion_findings(
    c: &mut SegmentCheck,
    reference: Segment,
    flat_mean: &PerSegment<Option<DQuat>>,
    fist: &[&PerSegment<Option<DQuat>>],
) {
    let (Some(ref_flat), Some(seg_flat)) = (flat_mean[reference], flat_mean[c.segment]) else {
        return;
    };
    let rel_flat = ref_flat.inverse() * seg_flat;
    let mut best: Option<DVec3> = None;
    for s in fist {
        let (Some(r), Some(q)) = (s[reference], s[c.segment]) else {
            continue;
        };
        let rv = rotation_vector(rel_flat.inverse() * (r.inverse() * q));
        if best.is_none_or(|b| rv.length() > b.length()) {
            best = Some(rv);
        }
    }
    let Some(rv) = best else {
        c.problems.push(Problem::NoData);
        return;
    };
    let motion = rv.length().to_degrees();
    c.motion_deg = Some(motion);
    if motion < MIN_MOTION_DEG {
        c.problems.push(Problem::NotMoving { max_deg: motion });
        return;
    }
    let axis = rv / rv.length();
    let tilt = axis.z.abs().clamp(0.0, 1.0).acos().to_degrees();
    c.axis_tilt_deg = Some(tilt);
    if tilt > MAX_AXIS_TILT_DEG {
        c.problems.push(Problem::RotatedAboutFinger { deg: tilt });
    }
}

/// Flat-pose offsets, each blamed on one segment: the one between a joint with an offset and the next
/// joint with the opposite offset (a tilted sensor), else the joint's distal segment.
fn flat_findings(out: &mut [SegmentCheck], flat: &JointAngles) {
    let find = |out: &[SegmentCheck], s: Segment| out.iter().position(|c| c.segment == s);
    for finger in Finger::ALL {
        let joints = finger.joints();
        let deg = |j: Joint, k: usize| flat.get(j).map(|a| a[k].to_degrees());
        // A first joint far out in any angle, or spread sideways: the strip is likely on another
        // digit, and the other offsets of this digit follow from that.
        if let Some(a) = flat.get(joints[0]).map(|a| a.map(f64::to_degrees))
            && (a.iter().any(|d| d.abs() > WRONG_DIGIT_DEG) || a[1].abs() > MAX_FLAT_SPREAD_DEG)
        {
            if let Some(i) = find(out, joints[0].distal()) {
                out[i].problems.push(Problem::WrongDigit { deg: a });
            }
            continue;
        }
        for (k, what) in [(0, "flexion"), (2, "rotation")] {
            let mut skip_next = false;
            for (n, &joint) in joints.iter().enumerate() {
                if std::mem::take(&mut skip_next) {
                    continue;
                }
                let Some(d) = deg(joint, k).filter(|d| d.abs() > MAX_FLAT_OFFSET_DEG) else {
                    continue;
                };
                let segment = joint.distal();
                // The same sensor tilts its distal joint the other way.
                if let Some(next) = joints.get(n + 1).and_then(|&j| deg(j, k)) {
                    skip_next = (d + next).abs() < 0.4 * d.abs();
                }
                if let Some(i) = find(out, segment) {
                    // A rotated sensor is already reported from the fist, more precisely.
                    let rotated = out[i]
                        .problems
                        .iter()
                        .any(|p| matches!(p, Problem::RotatedAboutFinger { .. }));
                    if !(rotated && k == 2) {
                        out[i].problems.push(Problem::FlatOffset {
                            joint,
                            what,
                            deg: d,
                        });
                    }
                }
            }
        }
    }
}

/// Mean of unit quaternions (sign-aligned, normalised sum); `None` for none.
fn mean_orientation(qs: impl Iterator<Item = DQuat>) -> Option<DQuat> {
    let mut sum: Option<DQuat> = None;
    for q in qs {
        sum = Some(match sum {
            None => q,
            Some(s) => s + if s.dot(q) < 0.0 { -q } else { q },
        });
    }
    sum.filter(|s| s.length() > 1e-9).map(DQuat::normalize)
}

/// "index finger middle segment", "thumb base segment", "back of the hand", "forearm".
pub fn segment_words(s: Segment) -> String {
    match s {
        Segment::Forearm => "forearm".into(),
        Segment::Hand => "back-of-hand".into(),
        Segment::Digit(f, p) => {
            let part = match p {
                StripPosition::Proximal => "base",
                StripPosition::Middle => "middle",
                StripPosition::Distal => "tip",
            };
            let finger = if f == Finger::Thumb {
                "thumb".to_owned()
            } else {
                format!("{} finger", f.name())
            };
            format!("{finger} {part}")
        }
    }
}

/// "index MCP joint", "thumb CMC joint", "wrist".
pub fn joint_words(j: Joint) -> String {
    match j {
        Joint::Wrist => "wrist".into(),
        Joint::ThumbCmc => "thumb CMC joint".into(),
        Joint::ThumbMcp => "thumb MCP joint".into(),
        Joint::ThumbIp => "thumb IP joint".into(),
        Joint::Mcp(f) => format!("{} MCP joint", f.name()),
        Joint::Pip(f) => format!("{} PIP joint", f.name()),
        Joint::Dip(f) => format!("{} DIP joint", f.name()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{PerJoint, Side, compose_segments};

    /// A flat phase then a fist, composed from joint angles; `roll` turns one segment's "sensor" frame.
    fn samples(
        model: &HandModel,
        roll: Option<(Segment, f64)>,
    ) -> Vec<(f64, PerSegment<Option<DQuat>>)> {
        (0..400)
            .map(|k| {
                let t = k as f64 * 0.02;
                let closed = ((t - 3.0) / 3.0).clamp(0.0, 1.0);
                let mut rad = PerJoint::splat([0.0; 3]);
                for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
                    rad[Joint::Mcp(f)][0] = 1.4 * closed;
                    rad[Joint::Pip(f)][0] = 1.6 * closed;
                    rad[Joint::Dip(f)][0] = 1.0 * closed;
                }
                rad[Joint::ThumbMcp][0] = 0.8 * closed;
                rad[Joint::ThumbIp][0] = 0.9 * closed;
                let segs = compose_segments(model, DQuat::from_rotation_z(0.3), &rad);
                let mut out = segs.map(Some);
                if let Some((s, r)) = roll {
                    out[s] = Some(segs[s] * DQuat::from_rotation_y(r));
                }
                (t, out)
            })
            .collect()
    }

    #[test]
    fn a_correct_hand_passes_and_a_rotated_sensor_is_found_and_blamed_alone() {
        for side in [Side::Right, Side::Left] {
            let model = HandModel::average().unwrap().for_side(side);
            let expected = PerSegment::splat(true);
            let run = |roll| {
                let s = samples(&model, roll);
                check_attachment(&CheckInput {
                    samples: &s,
                    flat_s: [0.5, 2.5],
                    fist_s: [2.5, 8.0],
                    model: &model,
                    expected,
                })
            };
            let good = run(None);
            assert_eq!(good.len(), Segment::COUNT);
            for c in &good {
                assert!(c.ok(), "{side:?} {:?}", c);
            }
            let index_mid = Segment::Digit(Finger::Index, StripPosition::Middle);
            let bad = run(Some((index_mid, 40f64.to_radians())));
            for c in &bad {
                if c.segment == index_mid {
                    let tilt = c.axis_tilt_deg.unwrap();
                    assert!((tilt - 40.0).abs() < 3.0, "{tilt}");
                    assert!(matches!(c.problems[0], Problem::RotatedAboutFinger { .. }));
                } else {
                    assert!(c.ok(), "{side:?} blamed {:?}", c);
                }
            }
        }
    }

    #[test]
    fn missing_data_and_a_still_finger_are_reported_in_plain_words() {
        let model = HandModel::average().unwrap();
        let mut s = samples(&model, None);
        let ring_tip = Segment::Digit(Finger::Ring, StripPosition::Distal);
        let little = Finger::Little.joints().map(Joint::distal);
        for (_, q) in &mut s {
            q[ring_tip] = None;
            // The little finger's sensors stay as they were when flat.
            for seg in little {
                q[seg] = q[Segment::Hand];
            }
        }
        let checks = check_attachment(&CheckInput {
            samples: &s,
            flat_s: [0.5, 2.5],
            fist_s: [2.5, 8.0],
            model: &model,
            expected: PerSegment::splat(true),
        });
        let of = |seg: Segment| checks.iter().find(|c| c.segment == seg).unwrap();
        assert_eq!(of(ring_tip).problems, vec![Problem::NoData]);
        let little_base = of(little[0]);
        assert!(matches!(little_base.problems[0], Problem::NotMoving { .. }));
        let text = little_base.problems[0].message(little_base.segment);
        assert!(text.contains("little finger base"), "{text}");
    }
}
