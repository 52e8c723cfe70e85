//! Sensor-to-segment calibration: how each IMU actually sits on its segment, estimated from the recording
//! itself instead of trusting the nominal strip layout.
//!
//! Two independent sources are combined per segment:
//! - **Hinge axes from ordinary motion** (Seel, Schauer, Raisch 2012): for an approximate hinge joint
//!   (PIP, DIP, thumb IP) the angular rates of the two segments differ only by a rotation about the
//!   joint axis, so `‖ω₁ × j₁‖ = ‖ω₂ × j₂‖` at every instant. Solving for the unit vectors `j₁`, `j₂`
//!   (Gauss-Newton/Levenberg-Marquardt on the tangent planes of the two spheres) gives the flexion axis
//!   in both sensors' coordinates without any pose, magnetometer or heading. It needs motion of the
//!   proximal segment in more than one direction; where the fit is not observable it is not used.
//! - **A reference pose**: a stretch with the hand flat on a level table and all joint angles zero. The
//!   fused inclination (unaffected by magnetic disturbances) then gives each segment's "up" direction
//!   in sensor coordinates, which fixes the rotation about the flexion axis — the flexion offset that no
//!   motion constraint can see — and, for segments without a hinge fit, two of the three degrees of
//!   freedom.
//!
//! - **Joint axes from a deliberate motion** (the attachment check's slow fist): the orientation of
//!   the distal sensor relative to the proximal one, taken against its value in the reference pose,
//!   turns about the joint's axis, expressed in the distal sensor's coordinates (and, the other way
//!   round, in the proximal sensor's). The axis is the angle-weighted mean of those rotation axes.
//!   Unlike the angular-rate fit it stays determined when every joint flexes in proportion (in a fist
//!   the two segments' rates are parallel, and `‖ω₁ × j₁‖ = ‖ω₂ × j₂‖` then holds for a whole family
//!   of tilted axes, which moved fitted axes by up to 10°); it relies only on the relative heading
//!   staying put during the motion, not on it being right.
//!
//! Both are combined by the TRIAD construction: the more trusted vector exactly, the other one as
//! closely as orthogonality allows.

use std::ops::Range;

use glam::{DQuat, DVec3};
use nalgebra::{Matrix4, Vector4};

use super::heading::{HeadingParams, SensorMag, earth_consensus, field_close};
use crate::anatomy::{
    Finger, HandModel, Joint, JointAnglesRad, PerSegment, Segment, SensorLayout, compose_segments,
    rotation_vector,
};
use crate::fusion::FieldReading;

/// World orientations of every segment's sensor at evenly spaced instants (`None`: no sample there).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SensorSeries {
    pub dt_s: f64,
    /// `world_from_sensor` by [`Segment::index`].
    pub samples: Vec<PerSegment<Option<DQuat>>>,
    /// What the magnetometer did to each of those orientations (empty: not known), for the joint
    /// heading filter.
    pub mag: Vec<PerSegment<Option<SensorMag>>>,
    /// Per sensor, the instants from which its orientations come from a filter started afresh (a
    /// new run after a gap, a re-initialisation), in time order: its 6D heading there is unrelated
    /// to the one before. Empty: none known.
    pub restarts: PerSegment<Vec<usize>>,
}

impl SensorSeries {
    /// Body-frame angular rate of one sensor between consecutive instants, rad/s, of its
    /// gyroscope-held (6D) orientation where the magnetometer's part is known (the magnetometer's
    /// corrections turn the fused one about the vertical, which is no rotation of the sensor: a new
    /// filter's first reading turns it at once); `None` where an instant is missing or the
    /// sensor's filter started afresh at the second one (its orientation jumps there).
    pub fn angular_rates(&self, segment: Segment) -> Vec<Option<DVec3>> {
        let i = segment;
        let six_d = |k: usize| {
            let q = self.samples[k][i]?;
            Some(match self.mag.get(k).and_then(|m| m[i]) {
                Some(m) => DQuat::from_rotation_z(-m.heading_rad) * q,
                None => q,
            })
        };
        let mut out: Vec<Option<DVec3>> = (1..self.samples.len())
            .map(|k| match (six_d(k - 1), six_d(k)) {
                (Some(a), Some(b)) => Some(rotation_vector(a.inverse() * b) / self.dt_s),
                _ => None,
            })
            .collect();
        for &k in &self.restarts[i] {
            if let Some(r) = k.checked_sub(1).and_then(|k| out.get_mut(k)) {
                *r = None;
            }
        }
        out.push(None);
        out
    }
}

/// Where the reference pose (hand flat, all angles zero) is in a series.
#[derive(Clone, Debug, PartialEq)]
pub enum ReferencePose {
    /// The first stretch of at least 1 s in the first 20 s during which every sensor is still.
    Auto,
    /// Given sample range (e.g. from the attachment check).
    Samples(Range<usize>),
    /// No reference pose: flexion offsets stay as mounted.
    None,
}

/// The sensors' headings in the reference pose, for their relative orientations there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceHeading {
    /// As fused, trusted: orientations from the offline estimator, whose backward pass has
    /// converged at the reference pose. The hand's own rotation about the vertical then also
    /// follows from the fingers.
    Fused,
    /// Each sensor's heading as its online filter has it once settled, some seconds after the
    /// reference pose (9 s), carried back to the reference pose by its gyroscopes;
    /// trusted for the sensors that have it (a magnetometer that read the hand's Earth field then
    /// and in the pose), as fused otherwise. For an online filter over a whole recording.
    Settled,
    /// As fused, not trusted: an online filter this early, with only what it has seen so far (the
    /// live attachment check). Used only where gravity cannot see a flexion offset (the thumb).
    Untrusted,
}

/// What the calibration may use.
#[derive(Clone, Debug, PartialEq)]
pub struct MountingOptions {
    pub hinge_axes: bool,
    pub reference: ReferencePose,
    /// Where the sensors' relative headings in the reference pose come from, and whether they are
    /// trusted. Trusted, they fix the rotation about the vertical of segments without a hinge fit
    /// (the forearm); otherwise the strip layout does.
    pub reference_heading: ReferenceHeading,
    /// Samples of a deliberate motion from the reference pose (the attachment check's slow fist) to
    /// take each joint's axis from the sensors' relative orientation (see the module docs).
    pub motion: Option<Range<usize>>,
}

impl Default for MountingOptions {
    fn default() -> Self {
        MountingOptions {
            hinge_axes: true,
            reference: ReferencePose::Auto,
            reference_heading: ReferenceHeading::Untrusted,
            motion: None,
        }
    }
}

/// The result of one hinge-axis fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HingeFit {
    pub joint: Joint,
    /// Unit joint axis in the proximal and the distal sensor's coordinates, signed like the nominal
    /// flexion axis.
    pub axis_in_proximal_sensor: DVec3,
    pub axis_in_distal_sensor: DVec3,
    /// RMS of the constraint residual over the samples used, rad/s.
    pub rms_residual_rad_s: f64,
    /// Smallest eigenvalue of JᵀJ / n, (rad/s)²: how well the motion determined the axes.
    pub observability: f64,
    pub samples: usize,
    /// Angles of the two fitted axes from the nominal flexion axes, degrees.
    pub deviation_from_nominal_deg: [f64; 2],
    /// Whether the fit was good enough to be used.
    pub used: bool,
}

/// The estimated mounting of every sensor and how it was found.
#[derive(Clone, Debug, PartialEq)]
pub struct MountingEstimate {
    /// `sensor_from_segment` by [`Segment::index`] (the nominal layout where nothing was estimated).
    pub sensor_from_segment: PerSegment<DQuat>,
    pub hinge_fits: Vec<HingeFit>,
    /// The reference-pose samples used, if any.
    pub reference: Option<Range<usize>>,
    /// How far each estimate is from the nominal mounting, degrees.
    pub correction_deg: PerSegment<f64>,
}

impl MountingEstimate {
    /// The nominal layout, nothing estimated.
    pub fn nominal(layout: &SensorLayout) -> MountingEstimate {
        MountingEstimate {
            sensor_from_segment: PerSegment::from_fn(|s| layout.segment_from_sensor(s).inverse()),
            hinge_fits: Vec::new(),
            reference: None,
            correction_deg: PerSegment::splat(0.0),
        }
    }

    /// Segment orientations of one instant: `world_from_segment = world_from_sensor · sensor_from_segment`.
    pub fn segments(
        &self,
        world_from_sensor: &PerSegment<Option<DQuat>>,
    ) -> PerSegment<Option<DQuat>> {
        PerSegment::from_fn(|s| {
            world_from_sensor[s].map(|q| (q * self.sensor_from_segment[s]).normalize())
        })
    }
}

/// Angular rate below which a sensor counts as still, rad/s (≈ 3°/s: well above gyro noise after
/// fusion, well below any deliberate movement).
const STILL_RAD_S: f64 = 0.05;
/// Samples where either segment turns slower than this carry no information on the axis, rad/s.
const MIN_RATE_RAD_S: f64 = 0.1;
/// At most this many samples enter a fit (evenly thinned).
const MAX_FIT_SAMPLES: usize = 6000;
/// A fit is used only if the motion determined both axes at least this well, (rad/s)².
const MIN_OBSERVABILITY: f64 = 0.002;
/// A fitted axis further than this from the nominal one is not a mounting error but a strip worn the
/// wrong way (the attachment check says so); it is not used.
const MAX_DEVIATION_DEG: f64 = 30.0;

/// Relative rotations smaller than this carry too little of the axis (rad, ≈ 14°).
const MIN_MOTION_RAD: f64 = 0.25;
/// The wrist bends less in a fist (about 10°): its axis is taken from smaller rotations (rad, ≈ 6°).
const MIN_WRIST_MOTION_RAD: f64 = 0.1;
/// A joint's motion axis needs at least this much angle summed over its samples (rad·samples).
const MIN_MOTION_WEIGHT: f64 = 20.0;

/// Joints whose axis a deliberate flexion shows: every digit joint but the thumb's CMC (which moves
/// about two axes at once in a fist), and the wrist.
fn motion_joints() -> impl Iterator<Item = Joint> {
    Finger::ALL
        .into_iter()
        .flat_map(Finger::joints)
        .filter(|j| *j != Joint::ThumbCmc)
        .chain(std::iter::once(Joint::Wrist))
}

/// The mean of unit quaternions (signs aligned to the first), normalised.
fn mean_rotation(qs: impl Iterator<Item = DQuat>) -> Option<DQuat> {
    let sum = qs.fold(None::<glam::DVec4>, |acc, q| {
        let v = glam::DVec4::from(q);
        Some(match acc {
            None => v,
            Some(a) => a + if a.dot(v) < 0.0 { -v } else { v },
        })
    });
    sum.and_then(|v| v.try_normalize()).map(DQuat::from_vec4)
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

/// Finds the reference pose for [`ReferencePose::Auto`]: the first ≥ 1 s stretch within the first
/// 20 s in which every sensor present is still.
pub fn find_still_period(series: &SensorSeries) -> Option<Range<usize>> {
    let dt = series.dt_s;
    if !(dt.is_finite() && dt > 0.0) {
        return None;
    }
    let need = (1.0 / dt).ceil() as usize;
    let search = ((20.0 / dt) as usize).min(series.samples.len());
    let rates = PerSegment::from_fn(|s| series.angular_rates(s));
    let mut run_start = None;
    let mut best: Option<Range<usize>> = None;
    for k in 0..search {
        let present = series.samples[k].values().any(Option::is_some);
        let still = present
            && rates.iter().all(|(s, r)| {
                series.samples[k][s].is_none() || r[k].is_some_and(|w| w.length() < STILL_RAD_S)
            });
        match (still, run_start) {
            (true, None) => run_start = Some(k),
            (false, Some(s)) => {
                if k - s >= need {
                    best = Some(s..k);
                    break;
                }
                run_start = None;
            }
            _ => {}
        }
    }
    if best.is_none()
        && let Some(s) = run_start
        && search - s >= need
    {
        best = Some(s..search);
    }
    // Skip the first half of the stretch: orientation filters settle there.
    best.map(|r| (r.start + r.end) / 2..r.end)
}

/// Fits the axis of one hinge joint from the two segments' angular rates (Seel et al. 2012), starting
/// from the nominal axes `j1`, `j2` (sensor coordinates).
pub fn fit_hinge_axes(
    joint: Joint,
    rates: &[(DVec3, DVec3)],
    j1_nominal: DVec3,
    j2_nominal: DVec3,
) -> Option<HingeFit> {
    let moving: Vec<(DVec3, DVec3)> = rates
        .iter()
        .copied()
        .filter(|(a, b)| {
            a.is_finite()
                && b.is_finite()
                && a.length().max(b.length()) > MIN_RATE_RAD_S
                && a.length() < 50.0
                && b.length() < 50.0
        })
        .collect();
    if moving.len() < 200 {
        return None;
    }
    let stride = moving.len().div_ceil(MAX_FIT_SAMPLES);
    let data: Vec<(DVec3, DVec3)> = moving.into_iter().step_by(stride).collect();
    let n = data.len() as f64;
    let (mut j1, mut j2) = (j1_nominal.normalize(), j2_nominal.normalize());
    let eval = |j1: DVec3, j2: DVec3| -> f64 {
        data.iter()
            .map(|(w1, w2)| (w1.cross(j1).length() - w2.cross(j2).length()).powi(2))
            .sum()
    };
    let mut cost = eval(j1, j2);
    let mut lambda = 1e-3;
    let mut jtj = Matrix4::<f64>::zeros();
    for _ in 0..50 {
        let (u1, v1) = tangent_basis(j1);
        let (u2, v2) = tangent_basis(j2);
        jtj = Matrix4::zeros();
        let mut jte = Vector4::<f64>::zeros();
        for (w1, w2) in &data {
            let c1 = w1.cross(j1);
            let c2 = w2.cross(j2);
            let (l1, l2) = (c1.length().max(1e-9), c2.length().max(1e-9));
            let g1 = c1.cross(*w1) / l1;
            let g2 = c2.cross(*w2) / l2;
            let row = Vector4::new(g1.dot(u1), g1.dot(v1), -g2.dot(u2), -g2.dot(v2));
            let e = l1 - l2;
            jtj += row * row.transpose();
            jte += row * e;
        }
        let mut step = None;
        for _ in 0..10 {
            let mut a = jtj;
            for d in 0..4 {
                a[(d, d)] += lambda * (1.0 + jtj[(d, d)]);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = chol.solve(&(-jte));
            let t1 = (j1 + u1 * delta[0] + v1 * delta[1]).normalize();
            let t2 = (j2 + u2 * delta[2] + v2 * delta[3]).normalize();
            let c = eval(t1, t2);
            if c < cost {
                step = Some((t1, t2, c, delta.norm()));
                lambda = (lambda * 0.3).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        let Some((t1, t2, c, size)) = step else {
            break;
        };
        (j1, j2, cost) = (t1, t2, c);
        if size < 1e-10 {
            break;
        }
    }
    if j1.dot(j1_nominal) < 0.0 {
        j1 = -j1;
    }
    if j2.dot(j2_nominal) < 0.0 {
        j2 = -j2;
    }
    let observability = jtj.symmetric_eigenvalues().min() / n;
    let dev = |a: DVec3, b: DVec3| a.angle_between(b.normalize()).to_degrees();
    let deviation_from_nominal_deg = [dev(j1, j1_nominal), dev(j2, j2_nominal)];
    let used = observability.is_finite()
        && observability > MIN_OBSERVABILITY
        && deviation_from_nominal_deg
            .iter()
            .all(|d| *d < MAX_DEVIATION_DEG);
    Some(HingeFit {
        joint,
        axis_in_proximal_sensor: j1,
        axis_in_distal_sensor: j2,
        rms_residual_rad_s: (cost / n).sqrt(),
        observability,
        samples: data.len(),
        deviation_from_nominal_deg,
        used,
    })
}

/// Two unit vectors orthogonal to `j` and to each other.
fn tangent_basis(j: DVec3) -> (DVec3, DVec3) {
    let u = j.any_orthonormal_vector();
    (u, j.cross(u))
}

/// The rotation `R` with `R·a1 = b1` and `R·a2` as close to `b2` as orthogonality allows (TRIAD).
/// `None` if either pair is (nearly) parallel.
pub(crate) fn triad(a1: DVec3, a2: DVec3, b1: DVec3, b2: DVec3) -> Option<DQuat> {
    let frame = |p: DVec3, s: DVec3| -> Option<glam::DMat3> {
        let p = p.try_normalize()?;
        let n = p.cross(s);
        if n.length() < 0.2 * s.length() {
            return None;
        }
        let n = n.normalize();
        Some(glam::DMat3::from_cols(p, n, p.cross(n)))
    };
    let (ta, tb) = (frame(a1, a2)?, frame(b1, b2)?);
    Some(DQuat::from_mat3(&(tb * ta.transpose())).normalize())
}

/// How long after the reference pose an online filter's heading counts as settled, s: VQF averages
/// its first magnetometer readings over `tau_mag` (9 s) before its time constant takes over, so a
/// heading read at the reference pose itself rests on the first second's readings only.
const SETTLE_AFTER_S: f64 = 9.0;
/// Over how long the settled heading is averaged, s.
const SETTLE_MEAN_S: f64 = 2.0;

/// Each sensor's magnetometer heading (how far its filter turned the 6D orientation, rad) averaged
/// over [`SETTLE_MEAN_S`] from [`SETTLE_AFTER_S`] after the reference pose, for the sensors whose
/// heading can be carried back to the pose; `None` for the others:
/// - a sensor whose filter started afresh between the pose and the window's end (its 6D heading
///   in the window is not the one in the pose);
/// - a sensor with a magnetometer reading at fewer than three quarters of the window's instants;
/// - a sensor whose mean field in the pose or in the window is not the Earth field the hand's
///   sensors agree on (the median over the sensors' fields in the pose, once three quarters of at
///   least three sensors are within the heading filter's tolerances of it; without such agreement,
///   every sensor);
/// - every sensor, when the recording ends before the window does or the hand's own sensor has
///   none (the others' headings are taken relative to it).
fn settled_headings(series: &SensorSeries, reference: &Range<usize>) -> PerSegment<Option<f64>> {
    let none = PerSegment::splat(None);
    let dt = series.dt_s;
    if !(dt.is_finite() && dt > 0.0) {
        return none;
    }
    let steps = |s: f64| (s / dt).round().max(1.0) as usize;
    let from = reference.end.saturating_add(steps(SETTLE_AFTER_S));
    let to = from.saturating_add(steps(SETTLE_MEAN_S));
    let (Some(window), Some(pose)) = (series.mag.get(from..to), series.mag.get(reference.clone()))
    else {
        return none;
    };
    // Each sensor's mean field in the pose and in the window (magnitude and dip do not depend on
    // heading, so all sensors can be compared).
    let mean_field = |rows: &[PerSegment<Option<SensorMag>>], s: Segment| {
        let (mut norm, mut dip, mut n) = (0.0, 0.0, 0usize);
        for f in rows.iter().filter_map(|m| m[s]?.field) {
            norm += f.norm_ut;
            dip += f.dip_rad;
            n += 1;
        }
        (n > 0).then(|| FieldReading {
            norm_ut: norm / n as f64,
            dip_rad: dip / n as f64,
        })
    };
    let fields = PerSegment::from_fn(|s| Some((mean_field(pose, s)?, mean_field(window, s)?)));
    let in_pose: Vec<FieldReading> = fields.values().flatten().map(|(p, _)| *p).collect();
    let tolerances = HeadingParams::default();
    let Some(earth) = earth_consensus(&in_pose, &tolerances) else {
        return none;
    };
    let settled = PerSegment::from_fn(|s| {
        let (in_pose, in_window) = fields[s]?;
        // A magnetometer near iron in either stretch: its filter's heading there is not the Earth's.
        if !(field_close(&in_pose, &earth, &tolerances)
            && field_close(&in_window, &earth, &tolerances))
        {
            return None;
        }
        if series.restarts[s]
            .iter()
            .any(|&k| k > reference.start && k < to)
        {
            return None;
        }
        let (mut c, mut n) = (DVec3::ZERO, 0usize);
        for m in window
            .iter()
            .filter_map(|m| m[s])
            .filter(|m| m.field.is_some())
        {
            c += DVec3::new(m.heading_rad.cos(), m.heading_rad.sin(), 0.0);
            n += 1;
        }
        (n * 4 >= window.len() * 3 && c.length() > 1e-9).then(|| c.y.atan2(c.x))
    });
    if settled[Segment::Hand].is_none() {
        return none;
    }
    settled
}

/// Estimates every sensor's mounting from the series (see the module docs).
pub fn estimate_mounting(
    series: &SensorSeries,
    layout: &SensorLayout,
    model: &HandModel,
    options: &MountingOptions,
) -> MountingEstimate {
    let mut est = MountingEstimate::nominal(layout);
    let nominal_axis = |s: Segment| est.sensor_from_segment[s] * DVec3::Z;
    // 1. Hinge axes.
    let mut axes: PerSegment<Vec<DVec3>> = PerSegment::default();
    if options.hinge_axes {
        let hinge_joints = Finger::ALL
            .into_iter()
            .flat_map(Finger::joints)
            .filter(|j| j.is_hinge());
        for joint in hinge_joints {
            let (p, d) = (joint.proximal(), joint.distal());
            let (rp, rd) = (series.angular_rates(p), series.angular_rates(d));
            let pairs: Vec<(DVec3, DVec3)> = rp
                .iter()
                .zip(&rd)
                .filter_map(|(a, b)| Some(((*a)?, (*b)?)))
                .collect();
            let Some(fit) = fit_hinge_axes(joint, &pairs, nominal_axis(p), nominal_axis(d)) else {
                continue;
            };
            if fit.used {
                axes[p].push(fit.axis_in_proximal_sensor);
                axes[d].push(fit.axis_in_distal_sensor);
            }
            est.hinge_fits.push(fit);
        }
    }
    // 2. Reference pose: each sensor's "up" in its own coordinates, and where "up" is in each segment
    //    when the hand lies flat with all angles zero.
    let reference = match &options.reference {
        ReferencePose::Auto => find_still_period(series),
        ReferencePose::Samples(r) => {
            Some(r.start.min(series.samples.len())..r.end.min(series.samples.len()))
                .filter(|r| !r.is_empty())
        }
        ReferencePose::None => None,
    };
    // 1b. Joint axes from a deliberate motion out of the reference pose.
    if let (Some(motion), Some(r)) = (&options.motion, &reference) {
        for joint in motion_joints() {
            let (p, d) = (joint.proximal(), joint.distal());
            let Some(fit) = motion_axes(joint, series, r, motion, nominal_axis(p), nominal_axis(d))
            else {
                continue;
            };
            if fit.used {
                axes[p].push(fit.axis_in_proximal_sensor);
                axes[d].push(fit.axis_in_distal_sensor);
            }
            est.hinge_fits.push(fit);
        }
    }
    let flat = compose_segments(model, DQuat::IDENTITY, &JointAnglesRad::default());
    let mean_over = |r: &Range<usize>, f: &dyn Fn(&PerSegment<Option<DQuat>>) -> Option<DVec3>| {
        series.samples[r.clone()]
            .iter()
            .filter_map(f)
            .sum::<DVec3>()
            .try_normalize()
    };
    let hand = Segment::Hand;
    // "Up" in the hand sensor's coordinates in the reference pose.
    let hand_up = reference
        .as_ref()
        .and_then(|r| mean_over(r, &|s| s[hand].map(|q| q.inverse() * DVec3::Z)));
    let hand_mounting = {
        // The hand first: every other segment's relative reference is taken against it.
        let nominal = est.sensor_from_segment[hand];
        // The hand's flexion axis (its z) in the hand sensor: from the finger MCPs' motion axes if
        // there are any, else from the strip layout.
        let z = axes[hand]
            .iter()
            .copied()
            .sum::<DVec3>()
            .try_normalize()
            .unwrap_or(nominal * DVec3::Z);
        hand_up
            .and_then(|up| triad(DVec3::NEG_X, DVec3::Z, up, z))
            .unwrap_or(nominal)
    };
    // The sensors' orientations in the reference pose, for their relative headings: offline as
    // fused; otherwise each sensor's heading as its filter has it once settled (see
    // `settled_headings`), carried back to the reference pose by its gyroscopes.
    let settled = match (&reference, options.reference_heading) {
        (Some(r), ReferenceHeading::Settled) => settled_headings(series, r),
        _ => PerSegment::splat(None),
    };
    let reference_samples: Vec<PerSegment<Option<DQuat>>> = match &reference {
        None => Vec::new(),
        Some(r) => (r.clone())
            .map(|k| {
                PerSegment::from_fn(|s| {
                    let q = series.samples[k][s]?;
                    let now = series.mag.get(k).and_then(|m| m[s]).map(|m| m.heading_rad);
                    Some(match (settled[s], now) {
                        (Some(later), Some(now)) => DQuat::from_rotation_z(later - now) * q,
                        _ => q,
                    })
                })
            })
            .collect(),
    };
    let heading_trusted = |s: Segment| match options.reference_heading {
        ReferenceHeading::Fused => true,
        // `settled_headings` gives none at all without the hand's.
        ReferenceHeading::Settled => settled[s].is_some(),
        ReferenceHeading::Untrusted => false,
    };
    let nominals = est.sensor_from_segment;
    let estimate_for = |segment: Segment, hand_mounting: DQuat| -> Option<DQuat> {
        let i = segment;
        let nominal = nominals[i];
        let hinge = (!axes[i].is_empty())
            .then(|| {
                axes[i]
                    .iter()
                    .copied()
                    .sum::<DVec3>()
                    .normalize_or(DVec3::ZERO)
            })
            .filter(|a| a.length() > 0.5);
        // Palm down: the hand's volar axis points at the table, so "up" is −x of the hand.
        let up_segment = flat[i].inverse() * DVec3::NEG_X;
        let up_sensor = reference
            .as_ref()
            .and_then(|r| mean_over(r, &|s| s[i].map(|q| q.inverse() * DVec3::Z)));
        // The segment's pose relative to the hand in the reference pose is known (`flat`), which
        // gives a full sensor_from_segment from the two sensors' relative orientation. It relies on
        // their relative heading, so it is used only for what gravity cannot see.
        let relative = match (segment, &reference) {
            (Segment::Hand, _) | (_, None) => None,
            (_, Some(_)) => {
                let hand_from_seg = flat[hand].inverse() * flat[i];
                mean_rotation(reference_samples.iter().filter_map(|s| {
                    let w_seg = s[hand]? * hand_mounting * hand_from_seg;
                    Some(s[i]?.inverse() * w_seg)
                }))
            }
        };
        // Gravity fixes the rotation about an axis only if that axis is far from vertical.
        let gravity_sees = |axis: DVec3| axis.cross(up_segment).length() > 0.5;
        match (segment, hinge, up_sensor) {
            (Segment::Hand, ..) => Some(hand_mounting).filter(|_| up_sensor.is_some()),
            (_, Some(j), Some(up)) if gravity_sees(DVec3::Z) => triad(DVec3::Z, up_segment, j, up),
            (_, Some(j), Some(_)) => {
                relative.and_then(|rel| triad(DVec3::Z, DVec3::X, j, rel * DVec3::X))
            }
            (_, Some(j), None) => Some(DQuat::from_rotation_arc(nominal * DVec3::Z, j) * nominal),
            (_, None, Some(up)) if gravity_sees(DVec3::Z) => {
                // Gravity fixes two degrees of freedom; the rotation about the vertical comes from the
                // relative heading if it can be trusted, else from the strip layout (an online
                // filter's heading this early in a recording is not better than the layout).
                let about = match relative {
                    Some(rel) if heading_trusted(segment) => rel,
                    _ => nominal,
                };
                triad(up_segment, DVec3::Z, up, about * DVec3::Z)
            }
            (_, None, Some(up)) => {
                // The flexion axis is near vertical (the thumb, whose nail faces sideways): gravity
                // cannot see flexion offsets, the relative orientation can.
                let rel = relative.unwrap_or(nominal);
                triad(up_segment, DVec3::X, up, rel * DVec3::X)
            }
            (_, None, None) => None,
        }
    };
    // With trusted relative headings the hand's own rotation about the vertical (which gravity cannot
    // see) follows from the fingers: flat on the table, every finger's flexion axis is the hand's z.
    let mut hand_mounting = hand_mounting;
    if options.reference_heading == ReferenceHeading::Fused
        && let Some(r) = &reference
    {
        let fingers = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little];
        let calibrated: Vec<(Segment, DQuat)> = fingers
            .iter()
            .map(|f| Segment::Digit(*f, crate::anatomy::StripPosition::Proximal))
            .filter(|s| !axes[*s].is_empty())
            .filter_map(|s| Some((s, estimate_for(s, hand_mounting)?)))
            .collect();
        let z_in_hand_sensor = mean_over(r, &|s| {
            let w_hand = s[hand]?;
            let sum: DVec3 = calibrated
                .iter()
                .filter_map(|(i, m)| Some(s[*i]? * *m * DVec3::Z))
                .sum();
            (!calibrated.is_empty()).then(|| w_hand.inverse() * sum)
        });
        if let (Some(z), Some(up)) = (z_in_hand_sensor, hand_up)
            && let Some(q) = triad(DVec3::NEG_X, DVec3::Z, up, z)
        {
            hand_mounting = q;
        }
    }
    for segment in Segment::all() {
        if let Some(q) = estimate_for(segment, hand_mounting) {
            est.sensor_from_segment[segment] = q;
        }
    }
    // The hand's rotation about the vertical came from the finger MCPs' axes in the hand sensor,
    // which carry the constant heading error between hand and finger sensors (so that the MCPs'
    // angles, which see the same error, come out right). The wrist sees the hand against the
    // forearm, whose heading error differs: the wrist's own axis in the hand sensor (the hand
    // moving, the forearm still) says where the hand's z really is, and the forearm's mounting takes
    // the difference, so that the wrist's angles do not get the fingers' heading error.
    let wrist_fit = est
        .hinge_fits
        .iter()
        .find(|f| f.joint == Joint::Wrist && f.used)
        .map(|f| f.axis_in_distal_sensor);
    if let (Some(j2), Some(up)) = (wrist_fit, hand_up)
        && !axes[hand].is_empty()
        && let Some(by_wrist) = triad(DVec3::NEG_X, DVec3::Z, up, j2)
    {
        let c = by_wrist.inverse() * est.sensor_from_segment[hand];
        let r = flat[Segment::Forearm].inverse() * flat[hand];
        let forearm = &mut est.sensor_from_segment[Segment::Forearm];
        *forearm = (*forearm * r * c * r.inverse()).normalize();
    }
    for segment in Segment::all() {
        est.correction_deg[segment] = est.sensor_from_segment[segment]
            .angle_between(nominals[segment])
            .to_degrees();
    }
    est.reference = reference;
    est
}

#[cfg(test)]
mod tests {
    use super::*;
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
}
