//! Tests of the joint heading filter.
use super::*;
use crate::anatomy::{Finger, HandModel, StripPosition, quat_from_zxy};
use glam::DVec3;

fn earth() -> DVec3 {
    let dip = 68f64.to_radians();
    DVec3::new(0.0, 49.8 * dip.cos(), -49.8 * dip.sin())
}

fn input(q: DQuat, heading_rad: f64, field_world: DVec3) -> Option<SegmentHeadingInput> {
    Some(SegmentHeadingInput {
        world_from_segment: q,
        mag: Some(SensorMag {
            heading_rad,
            field: FieldReading::of(field_world),
        }),
    })
}

#[test]
fn a_disturbed_finger_gets_its_heading_from_the_axial_rotation_constraint() {
    let model = HandModel::average().unwrap();
    let finger = Segment::Digit(Finger::Index, StripPosition::Proximal);
    let thumb = Segment::Digit(Finger::Thumb, StripPosition::Proximal);
    // Palm down (segment x, volar, points down); the finger flexes and ab/adducts at its MCP.
    let hand = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
    // A magnet pulls the finger's fused heading 12° off, and its field is visibly not the Earth's.
    let pull = 12f64.to_radians();
    let mut filter = HeadingFilter::default();
    let mut last = None;
    let mut sd_at_5_s = 0.0;
    for k in 0..3000 {
        let t = k as f64 * 0.01;
        let (flex, abd) = (0.6 + 0.6 * (t * 1.3).sin(), 0.15 * (t * 0.4).sin());
        let truth = hand * quat_from_zxy(flex, abd, 0.0);
        let mut inputs = PerSegment::splat(None);
        inputs[Segment::Forearm] = input(hand, 0.0, earth());
        inputs[Segment::Hand] = input(hand, 0.0, earth());
        inputs[thumb] = input(hand, 0.0, earth());
        let disturbed_field = earth() + DVec3::new(12.0, 0.0, 4.0);
        inputs[finger] = input(DQuat::from_rotation_z(pull) * truth, pull, disturbed_field);
        let state = filter.update(
            &inputs,
            &JointFrames::nominal(&model),
            if k == 0 { 0.0 } else { 0.01 },
        );
        if k == 500 {
            sd_at_5_s = state.joints[Joint::Mcp(Finger::Index)].unwrap().sd_deg();
        }
        last = Some((compose(&inputs, &state.joints), truth, state));
    }
    let (segs, truth, state) = last.unwrap();
    // The magnetometer says 0 (the fused heading's own 12° pull is in δ); the constraint finds
    // the real relative heading of the two gyroscope-held frames.
    assert!(state.disturbed[finger] && !state.disturbed[Segment::Hand]);
    let got = segs[finger].unwrap();
    assert!(
        got.angle_between(truth).to_degrees() < 0.5,
        "{}",
        got.angle_between(truth).to_degrees()
    );
    assert_eq!(segs[Segment::Hand], Some(hand));
    // Without a magnetometer anchor the confidence keeps falling.
    let sd = state.joints[Joint::Mcp(Finger::Index)].unwrap().sd_deg();
    assert!(
        sd > sd_at_5_s && sd > f64::from(HeadingConfidence::LOW_SD_DEG),
        "{sd_at_5_s} {sd}"
    );
    assert!(state.confidence().low(Joint::Mcp(Finger::Index)));
}

/// A still, flat finger (the constraint sees nothing) whose fusion filter starts afresh halfway:
/// its 6D frame jumps by 50°, and its fused orientation, right throughout, carries the jump in δ.
#[test]
fn a_restarted_fusion_filter_starts_its_joints_again() {
    let model = HandModel::average().unwrap();
    let finger = Segment::Digit(Finger::Ring, StripPosition::Proximal);
    let hand = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
    let truth = hand * quat_from_zxy(0.0, 0.05, 0.0);
    let (mut segments, mut mag) = (Vec::new(), Vec::new());
    for k in 0..2000 {
        let (mut q, mut m) = (PerSegment::splat(None), PerSegment::splat(None));
        for s in [
            Segment::Forearm,
            Segment::Hand,
            Segment::Digit(Finger::Thumb, StripPosition::Proximal),
            finger,
        ] {
            let heading_deg = match s {
                _ if s == finger && k < 1000 => 30.0,
                _ if s == finger => -20.0,
                _ => 0.0,
            };
            let i = input(
                if s == finger { truth } else { hand },
                f64::to_radians(heading_deg),
                earth(),
            )
            .unwrap();
            q[s] = Some(i.world_from_segment);
            m[s] = i.mag;
        }
        segments.push(q);
        mag.push(m);
    }
    let worst_deg = |restarts: &PerSegment<Vec<usize>>, both_ways| {
        let states = over_series(
            &segments,
            &mag,
            restarts,
            &JointFrames::nominal(&model),
            0.01,
            &SeriesOptions {
                params: HeadingParams::default(),
                both_ways,
                pose_for_all: both_ways,
                reference: None,
            },
        );
        (0..segments.len())
            .map(|k| {
                let segs = compose(&inputs(&segments[k], mag.get(k)), &states[k].joints);
                segs[finger].unwrap().angle_between(truth).to_degrees()
            })
            .fold(0.0, f64::max)
    };
    let mut restarts = PerSegment::default();
    restarts[finger] = vec![1000];
    for both_ways in [false, true] {
        let with = worst_deg(&restarts, both_ways);
        let without = worst_deg(&PerSegment::default(), both_ways);
        assert!(with < 0.01, "both ways {both_ways}: {with}°");
        // Unknown to the filter, the old relative heading would hold the finger off for seconds.
        assert!(without > 10.0, "both ways {both_ways}: {without}°");
    }
}

#[test]
fn an_undisturbed_magnetometer_keeps_a_still_joint_on_its_relative_heading() {
    let model = HandModel::average().unwrap();
    let finger = Segment::Digit(Finger::Ring, StripPosition::Proximal);
    let hand = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
    let mut filter = HeadingFilter::default();
    let mut state = None;
    // The finger's 6D frame is 30° off (gyroscope-held headings start anywhere); its fused
    // orientation is right, so δ carries the 30°. A flat, still finger shows the constraint nothing.
    let truth = hand * quat_from_zxy(0.0, 0.05, 0.0);
    for k in 0..2000 {
        let mut inputs = PerSegment::splat(None);
        for s in [
            Segment::Forearm,
            Segment::Hand,
            Segment::Digit(Finger::Thumb, StripPosition::Proximal),
        ] {
            inputs[s] = input(hand, 0.0, earth());
        }
        inputs[finger] = input(truth, 30f64.to_radians(), earth());
        let s = filter.update(
            &inputs,
            &JointFrames::nominal(&model),
            if k == 0 { 0.0 } else { 0.01 },
        );
        let segs = compose(&inputs, &s.joints);
        assert!(segs[finger].unwrap().angle_between(truth).to_degrees() < 0.01);
        state = Some(s);
    }
    let s = state.unwrap();
    assert!(!s.disturbed[finger]);
    let j = s.joints[Joint::Mcp(Finger::Ring)].unwrap();
    assert!(
        (j.b_rad.to_degrees() - 30.0).abs() < 1e-6 && j.sd_deg() < 1.0,
        "{j:?}"
    );
    assert!(
        filter
            .earth_field()
            .is_some_and(|e| (e.norm_ut - 49.8).abs() < 1e-6)
    );
}

/// Without magnetometers a thumb metacarpal's 6D frame is turned 40° about the vertical against
/// the hand's (its filter started with a heading of its own): the reference pose says so, the
/// saddle joint's constraint could not. Offline the pose's heading reaches back to the instants
/// before it; forward only, those are off until the pose comes.
#[test]
fn without_magnetometers_the_reference_pose_gives_a_joints_relative_heading() {
    let model = HandModel::average().unwrap();
    let metacarpal = Segment::Digit(Finger::Thumb, StripPosition::Proximal);
    let hand = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
    let neutral = hand * model.digit(Finger::Thumb).hand_from_neutral;
    let truth = |k: usize| {
        let t = k as f64 * 0.01;
        let (flexion, adduction) = match k {
            0..100 => (0.35 * (1.0 - t), 0.0),
            100..300 => (0.0, 0.0),
            _ => (0.5 * (1.3 * t).sin().abs(), 0.25 * (0.7 * t).sin()),
        };
        neutral * quat_from_zxy(flexion, adduction, 0.0)
    };
    let own_frame = DQuat::from_rotation_z(40f64.to_radians());
    let segments: Vec<PerSegment<Option<DQuat>>> = (0..2000)
        .map(|k| {
            let mut q = PerSegment::splat(None);
            q[Segment::Hand] = Some(hand);
            q[metacarpal] = Some(own_frame * truth(k));
            q
        })
        .collect();
    let error_deg = |both_ways: bool| -> Vec<f64> {
        let states = over_series(
            &segments,
            &[],
            &PerSegment::default(),
            &JointFrames::nominal(&model),
            0.01,
            &SeriesOptions {
                params: HeadingParams {
                    use_magnetometer: false,
                    ..HeadingParams::default()
                },
                both_ways,
                pose_for_all: both_ways,
                reference: Some(100..300),
            },
        );
        (0..segments.len())
            .map(|k| {
                let segs = compose(&inputs(&segments[k], None), &states[k].joints);
                segs[metacarpal]
                    .unwrap()
                    .angle_between(truth(k))
                    .to_degrees()
            })
            .collect()
    };
    let offline = error_deg(true);
    let worst = offline.iter().copied().fold(0.0, f64::max);
    eprintln!("offline worst {worst:.3}°");
    assert!(worst < 0.5, "offline: {worst:.2}°");
    let live = error_deg(false);
    // Half a second into the pose (its measurement is correlated over that long).
    let after_pose = live[150..].iter().copied().fold(0.0, f64::max);
    assert!(
        after_pose < 0.5,
        "forward, after the pose: {after_pose:.2}°"
    );
    assert!(
        live[50] > 30.0,
        "forward, before the pose: {:.1}°",
        live[50]
    );
}
