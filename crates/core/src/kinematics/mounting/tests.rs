//! Tests of the mounting calibration: the still period, the settled online heading, TRIAD and the
//! hinge-axis fit, on synthetic series.

use glam::{DQuat, DVec3};

use super::rotations::triad;
use super::*;
use crate::anatomy::{JointAnglesRad, compose_segments};
use crate::fusion::FieldReading;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

#[test]
fn the_still_period_is_the_second_half_of_the_first_still_second() {
    let mut series = SensorSeries {
        dt_s: 0.01,
        samples: Vec::new(),
        mag: Vec::new(),
        restarts: PerSegment::default(),
    };
    let hand = Segment::Hand;
    for k in 0..1000 {
        let t = k as f64 * 0.01;
        // Moving for 2 s, still from 2 s to 4.5 s, moving again.
        let angle = if t < 2.0 {
            0.5 * t
        } else if t < 4.5 {
            1.0
        } else {
            1.0 + (t - 4.5)
        };
        let mut row = PerSegment::splat(None);
        row[hand] = Some(DQuat::from_rotation_z(angle));
        series.samples.push(row);
    }
    let r = find_still_period(&series).unwrap();
    // Still from sample 200 to 450 (the rate between 449 and 450 is the last zero one).
    assert_eq!((r.start, r.end), (325, 450));
    // Never still: nothing found.
    let moving = SensorSeries {
        dt_s: 0.01,
        samples: (0..1000)
            .map(|k| {
                let mut row = PerSegment::splat(None);
                row[hand] = Some(DQuat::from_rotation_z(0.2 * k as f64 * 0.01));
                row
            })
            .collect(),
        mag: Vec::new(),
        restarts: PerSegment::default(),
    };
    assert_eq!(find_still_period(&moving), None);
}

/// Field magnitudes (× the Earth's) of the synthetic recording below, per stretch.
#[derive(Clone, Copy)]
struct Fields {
    forearm_in_pose: f64,
    forearm_in_window: f64,
    hand_in_window: f64,
}

const EARTH_EVERYWHERE: Fields = Fields {
    forearm_in_pose: 1.0,
    forearm_in_window: 1.0,
    hand_in_window: 1.0,
};

/// A flat hand, forearm and index finger on the table, still for 13 s: the forearm sensor sits
/// 4° off its nominal mounting about the vertical, and until 5 s its online filter's heading is
/// 6° off the one it settles on (the hand's 3°, the finger's right throughout).
fn flat_then_settled(fields: Fields) -> (SensorSeries, PerSegment<DQuat>) {
    let layout = SensorLayout::nominal().unwrap();
    let model = HandModel::average().unwrap();
    let flat = compose_segments(&model, DQuat::IDENTITY, &JointAnglesRad::default());
    let mut mounting = PerSegment::from_fn(|s| layout.segment_from_sensor(s).inverse());
    // In the composed flat pose up is −x (palm down); the table's world has it at z.
    let up_in_forearm = flat[Segment::Forearm].inverse() * DVec3::NEG_X;
    let world_from_flat = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
    mounting[Segment::Forearm] *= DQuat::from_axis_angle(up_in_forearm, 4f64.to_radians());
    let earth = FieldReading {
        norm_ut: 50.0,
        dip_rad: 60f64.to_radians(),
    };
    let index = Segment::Digit(Finger::Index, crate::anatomy::StripPosition::Proximal);
    let dt = 0.01;
    let mut series = SensorSeries {
        dt_s: dt,
        samples: Vec::new(),
        mag: Vec::new(),
        restarts: PerSegment::default(),
    };
    for k in 0..1300 {
        let t = k as f64 * dt;
        let (mut row, mut mags) = (PerSegment::splat(None), PerSegment::splat(None));
        for (s, early_deg, gyro_frame) in [
            (Segment::Hand, 3.0, 0.2),
            (Segment::Forearm, 6.0, -0.3),
            (index, 0.0, 1.1),
        ] {
            let truth =
                DQuat::from_rotation_z(0.4) * world_from_flat * flat[s] * mounting[s].inverse();
            // The fused heading's error, until the filter has settled.
            let error = if t < 5.0 {
                f64::to_radians(early_deg)
            } else {
                0.0
            };
            let (in_pose, in_window) = (t < 1.5, t >= 10.0);
            let norm = match s {
                Segment::Forearm if in_pose => fields.forearm_in_pose,
                Segment::Forearm if in_window => fields.forearm_in_window,
                Segment::Hand if in_window => fields.hand_in_window,
                _ => 1.0,
            };
            row[s] = Some(DQuat::from_rotation_z(error) * truth);
            // Each 6D frame sits at a heading of its own; the magnetometer turns it by `δ`.
            mags[s] = Some(SensorMag {
                heading_rad: error - gyro_frame,
                field: Some(FieldReading {
                    norm_ut: earth.norm_ut * norm,
                    ..earth
                }),
            });
        }
        series.samples.push(row);
        series.mag.push(mags);
    }
    (series, mounting)
}

#[test]
fn a_settled_online_heading_gives_the_forearm_its_rotation_about_the_vertical() {
    let layout = SensorLayout::nominal().unwrap();
    let model = HandModel::average().unwrap();
    let error_deg = |series: &SensorSeries, truth: &PerSegment<DQuat>, heading| {
        let options = MountingOptions {
            hinge_axes: false,
            reference: ReferencePose::Samples(50..150),
            reference_heading: heading,
            motion: None,
        };
        let est = estimate_mounting(series, &layout, &model, &options);
        let f = Segment::Forearm;
        est.sensor_from_segment[f]
            .angle_between(truth[f])
            .to_degrees()
    };
    let (series, truth) = flat_then_settled(EARTH_EVERYWHERE);
    // The headings settled 9-11 s after the pose, carried back by the gyroscopes: right.
    let settled = error_deg(&series, &truth, ReferenceHeading::Settled);
    assert!(settled < 0.01, "{settled}");
    // As fused at the pose: the filters' early errors (6° against 3°); not trusted: the
    // layout's 4°.
    let fused = error_deg(&series, &truth, ReferenceHeading::Fused);
    assert!((fused - 3.0).abs() < 0.01, "{fused}");
    let untrusted = error_deg(&series, &truth, ReferenceHeading::Untrusted);
    assert!((untrusted - 4.0).abs() < 0.01, "{untrusted}");
    let layout_deg = |series: &SensorSeries, why: &str| {
        let e = error_deg(series, &truth, ReferenceHeading::Settled);
        assert!((e - 4.0).abs() < 0.01, "{why}: {e}");
    };
    // Iron near the forearm sensor while its heading settles, or in the pose (its field 20 %
    // strong): its settled heading is not used, the layout is.
    for fields in [
        Fields {
            forearm_in_window: 1.2,
            ..EARTH_EVERYWHERE
        },
        Fields {
            forearm_in_pose: 1.2,
            ..EARTH_EVERYWHERE
        },
    ] {
        layout_deg(&flat_then_settled(fields).0, "forearm near iron");
    }
    // Iron near the hand's sensor: no sensor's heading is carried back, the others' are
    // relative to it.
    let hand_near_iron = Fields {
        hand_in_window: 1.2,
        ..EARTH_EVERYWHERE
    };
    layout_deg(&flat_then_settled(hand_near_iron).0, "hand near iron");
    // The forearm's filter started afresh between the pose and the window: its 6D heading
    // there is another. Before the pose it does not matter.
    let mut restarted = series.clone();
    restarted.restarts[Segment::Forearm] = vec![600];
    layout_deg(&restarted, "restart");
    restarted.restarts[Segment::Forearm] = vec![10];
    let e = error_deg(&restarted, &truth, ReferenceHeading::Settled);
    assert!(e < 0.01, "{e}");
    // Magnetometer readings at too few of the window's instants (stale: no field).
    let mut stale = series.clone();
    for m in &mut stale.mag[1050..1110] {
        if let Some(f) = m[Segment::Forearm].as_mut() {
            f.field = None;
        }
    }
    layout_deg(&stale, "stale magnetometer");
    // Two sensors only: no Earth field the hand's sensors agree on.
    let mut two = series.clone();
    let index = Segment::Digit(Finger::Index, crate::anatomy::StripPosition::Proximal);
    for (q, m) in two.samples.iter_mut().zip(&mut two.mag) {
        q[index] = None;
        m[index] = None;
    }
    layout_deg(&two, "two sensors");
    // A recording that ends before the heading has settled.
    let mut short = series.clone();
    short.samples.truncate(1200);
    short.mag.truncate(1200);
    layout_deg(&short, "short recording");
}

#[test]
fn triad_matches_the_primary_vector_exactly() {
    let r = DQuat::from_euler(glam::EulerRot::ZXY, 0.3, -0.7, 1.9);
    let (a1, a2) = (DVec3::new(0.2, 0.3, 0.9), DVec3::new(1.0, -0.4, 0.1));
    let got = triad(a1, a2, r * a1, r * a2 + DVec3::new(0.0, 0.02, 0.0)).unwrap();
    assert!((got * a1.normalize() - (r * a1).normalize()).length() < 1e-12);
    assert!(got.angle_between(r) < 0.05);
    assert!(triad(a1, 2.0 * a1, a1, a1).is_none());
}

/// Synthetic hinge: random rotation of the proximal segment plus flexion about the axis; the rates
/// are seen through known mountings.
#[test]
fn hinge_axes_are_recovered_from_angular_rates_alone() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let m1 = DQuat::from_scaled_axis(DVec3::new(0.08, -0.05, 0.03));
    let m2 = DQuat::from_scaled_axis(DVec3::new(-0.04, 0.09, -0.06));
    let axis = DVec3::Z;
    let mut rates = Vec::new();
    for k in 0..4000 {
        let t = k as f64 * 0.01;
        let w_prox = DVec3::new((0.7 * t).sin(), (1.1 * t).cos(), 0.5 * (0.3 * t).sin());
        let flex_rate = 1.5 * (0.9 * t).cos();
        let flex = 1.5 / 0.9 * (0.9 * t).sin();
        // Distal rate in distal coordinates: the proximal rate seen from the distal frame plus flexion.
        let distal_from_prox = DQuat::from_axis_angle(axis, flex).inverse();
        let w_dist = distal_from_prox * w_prox + axis * flex_rate;
        let noise = |rng: &mut Xoshiro256PlusPlus| {
            DVec3::new(
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.01..0.01),
            )
        };
        // Sensor coordinates: sensor_from_segment = m.
        rates.push((m1 * w_prox + noise(&mut rng), m2 * w_dist + noise(&mut rng)));
    }
    let fit = fit_hinge_axes(Joint::Pip(Finger::Index), &rates, DVec3::Z, DVec3::Z).unwrap();
    let e1 = fit
        .axis_in_proximal_sensor
        .angle_between(m1 * axis)
        .to_degrees();
    let e2 = fit
        .axis_in_distal_sensor
        .angle_between(m2 * axis)
        .to_degrees();
    assert!(fit.used, "{fit:?}");
    assert!(e1 < 0.3 && e2 < 0.3, "axis errors {e1}° {e2}°");
    // Only flexion, the proximal segment still: the proximal axis is not observable.
    let flex_only: Vec<(DVec3, DVec3)> = (0..4000)
        .map(|k| (DVec3::ZERO, m2 * axis * (0.01 * k as f64).cos()))
        .collect();
    let fit = fit_hinge_axes(Joint::Pip(Finger::Index), &flex_only, DVec3::Z, DVec3::Z);
    assert!(fit.is_none_or(|f| !f.used), "{fit:?}");
}
