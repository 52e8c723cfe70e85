//! Joint axes from a deliberate motion out of the reference pose (the attachment check's slow
//! fist): the angle-weighted mean axis of the distal sensor's rotation relative to the proximal one.
//! Relies on the relative heading staying put during the motion, never on it being right.

use std::ops::Range;

use glam::{DQuat, DVec3};

use super::rotations::mean_rotation;
use super::{HingeFit, MAX_DEVIATION_DEG, SensorSeries};
use crate::anatomy::{Finger, Joint, PerSegment, rotation_vector};

/// Relative rotations smaller than this carry too little of the axis (rad, ≈ 14°).
const MIN_MOTION_RAD: f64 = 0.25;
/// The wrist bends less in a fist (about 10°): its axis is taken from smaller rotations (rad, ≈ 6°).
const MIN_WRIST_MOTION_RAD: f64 = 0.1;
/// A joint's motion axis needs at least this much angle summed over its samples (rad·samples).
const MIN_MOTION_WEIGHT: f64 = 20.0;

/// Joints whose axis a deliberate flexion shows: every digit joint but the thumb's CMC (which moves
/// about two axes at once in a fist), and the wrist.
pub(super) fn motion_joints() -> impl Iterator<Item = Joint> {
    Finger::ALL
        .into_iter()
        .flat_map(Finger::joints)
        .filter(|j| *j != Joint::ThumbCmc)
        .chain(std::iter::once(Joint::Wrist))
}

/// One joint's axis from a motion against the reference pose: unit axis in the proximal and the
/// distal sensor's coordinates, signed like `j1_nominal` / `j2_nominal`, as a [`HingeFit`] whose
/// residual is the RMS angle (rad) of the single instants' axes from the mean and whose observability
/// is the mean angle turned (rad).
pub fn motion_axes(
    joint: Joint,
    series: &SensorSeries,
    reference: &Range<usize>,
    motion: &Range<usize>,
    j1_nominal: DVec3,
    j2_nominal: DVec3,
) -> Option<HingeFit> {
    let (p, d) = (joint.proximal(), joint.distal());
    let clamp =
        |r: &Range<usize>| r.start.min(series.samples.len())..r.end.min(series.samples.len());
    let rel = |s: &PerSegment<Option<DQuat>>| Some((s[p]?.inverse() * s[d]?).normalize());
    let rel_ref = mean_rotation(series.samples[clamp(reference)].iter().filter_map(rel))?;
    let mut instants: Vec<(DVec3, DVec3, f64)> = Vec::new();
    for s in &series.samples[clamp(motion)] {
        let Some(r) = rel(s) else { continue };
        let in_distal = rotation_vector(rel_ref.inverse() * r);
        let in_proximal = rotation_vector(r * rel_ref.inverse());
        let angle = in_distal.length();
        let least = if joint == Joint::Wrist {
            MIN_WRIST_MOTION_RAD
        } else {
            MIN_MOTION_RAD
        };
        if angle.is_finite() && angle > least {
            let a2 = in_distal / angle;
            let a1 = in_proximal / angle;
            let sign = if a2.dot(j2_nominal) < 0.0 { -1.0 } else { 1.0 };
            instants.push((sign * a1, sign * a2, angle));
        }
    }
    let weight: f64 = instants.iter().map(|i| i.2).sum();
    if weight < MIN_MOTION_WEIGHT {
        return None;
    }
    let mut j1 = instants
        .iter()
        .map(|(a, _, w)| *a * *w)
        .sum::<DVec3>()
        .try_normalize()?;
    let j2 = instants
        .iter()
        .map(|(_, b, w)| *b * *w)
        .sum::<DVec3>()
        .try_normalize()?;
    if j1.dot(j1_nominal) < 0.0 {
        j1 = -j1;
    }
    let spread = (instants
        .iter()
        .map(|(_, b, w)| w * b.angle_between(j2).powi(2))
        .sum::<f64>()
        / weight)
        .sqrt();
    let dev = |a: DVec3, b: DVec3| a.angle_between(b.normalize()).to_degrees();
    let deviation_from_nominal_deg = [dev(j1, j1_nominal), dev(j2, j2_nominal)];
    Some(HingeFit {
        joint,
        axis_in_proximal_sensor: j1,
        axis_in_distal_sensor: j2,
        rms_residual_rad_s: spread,
        observability: weight / instants.len() as f64,
        samples: instants.len(),
        deviation_from_nominal_deg,
        // A joint that turned about a wandering axis (not a hinge motion) is not used.
        used: spread < 0.15
            && deviation_from_nominal_deg
                .iter()
                .all(|d| *d < MAX_DEVIATION_DEG),
    })
}
