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

mod hinge_fit;
mod joint_frames;
mod motion_axes;
mod reference_pose;
mod rotations;
mod segment_mounting;
#[cfg(test)]
mod tests;

use std::ops::Range;

use glam::{DQuat, DVec3};

pub use hinge_fit::fit_hinge_axes;
use motion_axes::{motion_axes, motion_joints};
pub use reference_pose::find_still_period;
use reference_pose::locate_reference_pose;
pub(crate) use rotations::mean_rotation;
use segment_mounting::SegmentMountings;

use super::heading::SensorMag;
use super::joint_angles::JointFrames;
use crate::anatomy::{
    Finger, HandModel, Joint, PerJoint, PerSegment, Segment, SensorLayout, rotation_vector,
};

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
    /// No magnetometer: each sensor's 6D heading is its own, unrelated to the others', so the
    /// relative orientations in the pose say nothing about the rotations about the vertical (the
    /// strip layout does; the joint heading filter takes the sensors' relative headings from the
    /// pose).
    NoMagnetometer,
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
    /// Per joint, how its frames sit in its proximal and distal segments against the model's
    /// nominal ones (identity where nothing was found; see [`MountingEstimate::joint_frames`]).
    pub joint_corrections: PerJoint<[DQuat; 2]>,
}

impl MountingEstimate {
    /// The nominal layout, nothing estimated.
    pub fn nominal(layout: &SensorLayout) -> MountingEstimate {
        MountingEstimate {
            sensor_from_segment: PerSegment::from_fn(|s| layout.segment_from_sensor(s).inverse()),
            hinge_fits: Vec::new(),
            reference: None,
            correction_deg: PerSegment::splat(0.0),
            joint_corrections: PerJoint::splat([DQuat::IDENTITY; 2]),
        }
    }

    /// The frames every joint's angles are measured in: the model's, turned onto each joint's own
    /// axes and zeroed in the reference pose where the calibration found them.
    pub fn joint_frames(&self, model: &HandModel) -> JointFrames {
        JointFrames::corrected(model, &self.joint_corrections)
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

/// A fitted axis further than this from the nominal one is not a mounting error but a strip worn the
/// wrong way (the attachment check says so); it is not used.
const MAX_DEVIATION_DEG: f64 = 30.0;

/// Estimates every sensor's mounting from the series (see the module docs): the joint axes from
/// ordinary motion and from a deliberate one, the reference pose, then each segment's mounting
/// from them, the hand's first.
pub fn estimate_mounting(
    series: &SensorSeries,
    layout: &SensorLayout,
    model: &HandModel,
    options: &MountingOptions,
) -> MountingEstimate {
    let mut est = MountingEstimate::nominal(layout);
    let nominals = est.sensor_from_segment;
    let mut fits = AxisFits::default();
    if options.hinge_axes {
        fits.fit_hinges_from_rates(series, &nominals);
    }
    let reference = locate_reference_pose(series, &options.reference);
    if let (Some(motion), Some(r)) = (&options.motion, &reference) {
        fits.fit_joints_from_motion(series, r, motion, &nominals);
    }
    let mountings = SegmentMountings::new(
        series,
        model,
        reference.as_ref(),
        options.reference_heading,
        nominals,
        &fits.axes,
    );
    let hand_mounting = mountings.hand_from_fingers(mountings.hand_from_axes());
    for segment in Segment::all() {
        if let Some(q) = mountings.of(segment, hand_mounting) {
            est.sensor_from_segment[segment] = q;
        }
    }
    mountings.correct_forearm_by_wrist(&fits.fits, &mut est.sensor_from_segment);
    est.joint_corrections = joint_frames::axis_corrections(
        &fits.fits,
        &est.sensor_from_segment,
        &JointFrames::nominal(model),
    );
    for segment in Segment::all() {
        est.correction_deg[segment] = est.sensor_from_segment[segment]
            .angle_between(nominals[segment])
            .to_degrees();
    }
    est.hinge_fits = fits.fits;
    est.reference = reference;
    est
}

/// The joint-axis fits of one calibration, and the used ones' axes per segment.
#[derive(Default)]
struct AxisFits {
    /// Per segment, its sensor's axes from the used fits.
    axes: PerSegment<Vec<DVec3>>,
    fits: Vec<HingeFit>,
}

impl AxisFits {
    /// Keeps a fit, and its axes if it is good enough to be used.
    fn add(&mut self, fit: HingeFit) {
        if fit.used {
            self.axes[fit.joint.proximal()].push(fit.axis_in_proximal_sensor);
            self.axes[fit.joint.distal()].push(fit.axis_in_distal_sensor);
        }
        self.fits.push(fit);
    }

    /// Hinge axes from ordinary motion: every hinge joint's axis from the two segments' angular
    /// rates ([`fit_hinge_axes`]), starting from the `nominals`' flexion axes.
    fn fit_hinges_from_rates(&mut self, series: &SensorSeries, nominals: &PerSegment<DQuat>) {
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
            let (j1, j2) = (nominals[p] * DVec3::Z, nominals[d] * DVec3::Z);
            if let Some(fit) = fit_hinge_axes(joint, &pairs, j1, j2) {
                self.add(fit);
            }
        }
    }

    /// Joint axes from a deliberate motion out of the reference pose ([`motion_axes`]).
    fn fit_joints_from_motion(
        &mut self,
        series: &SensorSeries,
        reference: &Range<usize>,
        motion: &Range<usize>,
        nominals: &PerSegment<DQuat>,
    ) {
        for joint in motion_joints() {
            let (p, d) = (joint.proximal(), joint.distal());
            let (j1, j2) = (nominals[p] * DVec3::Z, nominals[d] * DVec3::Z);
            if let Some(fit) = motion_axes(joint, series, reference, motion, j1, j2) {
                self.add(fit);
            }
        }
    }
}
