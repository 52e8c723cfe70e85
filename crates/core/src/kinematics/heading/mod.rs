//! Relative heading of every joint from the kinematic chain, with the magnetometer as an anchor only
//! where its field can be trusted (after Laidig, Schauer, Seel 2017 for hinge joints and Laidig,
//! Lehmann, Bégin, Seel 2019 for joints with two degrees of freedom).
//!
//! Joint angles depend only on the relative orientation of adjacent segments. Their inclinations come
//! from the accelerometers and are unaffected by iron; their relative heading is what a magnetic
//! disturbance spoils. So each joint `j` gets one state, its **relative heading** `b_j`: the heading
//! (about world up) between its two sensors' gyroscope-held (6D) frames. It is estimated by a scalar
//! Kalman filter:
//! - **prediction**: `b_j` is constant up to the slow relative drift of two 6D filters (a random walk);
//! - **magnetometer**: the two fused (9D) headings say `b_j = δ_d − δ_p`, where `δ` is how far a
//!   sensor's filter has turned its 6D frame towards magnetic north. Used only while neither sensor's
//!   field is disturbed: its magnitude or dip differs from the Earth field the hand's sensors agree on
//!   (all sensors of a hand see the same field, and magnitude and dip do not depend on heading); VQF's
//!   own rejection already holds `δ` still. Its noise is correlated over VQF's magnetometer time
//!   constant, so it anchors `b_j` over tens of seconds and cannot pull it quickly;
//! - **constraints**: a hinge (PIP, DIP, thumb IP) has no ab/adduction and no axial rotation, a joint
//!   with two degrees of freedom (finger MCP, thumb CMC and MCP, wrist) no axial rotation beyond a
//!   small range. The constrained Euler angles (seed paper eqs. 3–5) as a function of `b_j`,
//!   linearised, are the measurement; their sensitivity to `b_j` is the observability, so a posture
//!   in which heading cannot be seen (a hinge axis that is vertical, a flat finger) gives no update;
//! - **reference pose**: in the flat-hand pose every angle is zero (the mounting calibration's
//!   definition), so whichever angle turns with `b_j` there measures it. Offline for every joint;
//!   online only for a joint with a sensor without magnetometer, whose 6D heading is its own and
//!   for which nothing else measures `b_j` (such a joint also gets no magnetometer update).
//!
//! The relative orientation of a joint does not depend on the heading of its proximal segment, so the
//! joints' filters are independent; the chain only composes the output: the hand keeps its fused
//! orientation and every other segment gets its 6D orientation turned by its parent's heading plus
//! the joint's `b_j`. The filter's standard deviation is the joint's **heading confidence**. The
//! offline path runs the same filter forward and backward over a recording and combines the two
//! (two-filter smoother; for a joint with a sensor without magnetometer, a Rauch–Tung–Striebel
//! pass over the forward estimates instead); the live path runs it forward.

use std::ops::Range;

use glam::DQuat;

use super::euler::zxy_from_quat;
use super::joint_angles::JointFrames;
use crate::anatomy::{Joint, PerJoint, PerSegment, Segment};
use crate::fusion::{FieldReading, MagHeading};

/// Tuning of the joint heading filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadingParams {
    /// Random walk of the relative heading of two gyroscope-held frames, rad/√s.
    pub drift_rad_per_sqrt_s: f64,
    /// σ of the magnetometer's relative heading (hard-iron residuals, field inhomogeneity), rad.
    pub mag_sd_rad: f64,
    /// Correlation time of that error (the fusion filter's magnetometer time constant), s.
    pub mag_correlation_s: f64,
    /// Correlation time of the constrained angles' real motion (how long a few degrees of real
    /// axial rotation or hinge ab/adduction last), s.
    pub constraint_correlation_s: f64,
    /// σ of the relative heading when a joint's filter starts, rad.
    pub initial_sd_rad: f64,
    /// A sensor's field is disturbed when its magnitude differs from the hand's Earth field by more
    /// than this fraction…
    pub field_norm_tolerance: f64,
    /// …or its dip by more than this, rad.
    pub field_dip_tolerance_rad: f64,
    /// A sensor stays disturbed this long after its field looked right again, s.
    pub disturbed_hold_s: f64,
    /// Whether the sensors' headings come from their magnetometers. `false` (6D orientations): no
    /// magnetometer update, every joint's relative heading from the reference pose and its
    /// constraints.
    pub use_magnetometer: bool,
}

impl Default for HeadingParams {
    fn default() -> Self {
        HeadingParams {
            drift_rad_per_sqrt_s: 0.15f64.to_radians(),
            mag_sd_rad: 0.7f64.to_radians(),
            mag_correlation_s: 9.0,
            constraint_correlation_s: 0.5,
            initial_sd_rad: 10f64.to_radians(),
            field_norm_tolerance: 0.04,
            field_dip_tolerance_rad: 3f64.to_radians(),
            disturbed_hold_s: 25.0,
            use_magnetometer: true,
        }
    }
}

/// The range of motion a joint has in the degrees of freedom its constraint forbids, σ (rad) of
/// `[ab/adduction, axial rotation]`; `None` where the joint moves freely. Hinges ab/adduct and
/// rotate by a degree or two; finger MCPs rotate axially by a few degrees, the thumb's saddle joint
/// (CMC) by most.
fn constraint_sd_rad(joint: Joint) -> [Option<f64>; 2] {
    let d = f64::to_radians;
    match joint {
        Joint::Pip(_) | Joint::Dip(_) => [Some(d(0.7)), Some(d(0.7))],
        // The thumb IP's axis is near vertical in most postures, and what the constraint learns in
        // the others turns into flexion error there (docs/KINEMATICS.md): magnetometer and gyroscope only.
        Joint::ThumbIp => [None, None],
        Joint::Mcp(_) => [None, Some(d(2.5))],
        Joint::ThumbMcp => [None, Some(d(3.0))],
        Joint::Wrist => [None, Some(d(4.5))],
        Joint::ThumbCmc => [None, Some(d(5.0))],
    }
}

/// One joint's relative heading estimate: mean and variance (rad, rad²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointHeading {
    pub b_rad: f64,
    pub var_rad2: f64,
    /// Time since both sensors' magnetometers were last usable, s.
    pub unanchored_s: f64,
}

/// How fast the heading confidence falls while a joint has no magnetometer anchor, rad/√s. The
/// filter's own variance knows the gyroscopes' drift but not what the constraints' own errors (a
/// finger's real axial rotation, what the mounting calibration left) add while they alone hold a
/// heading; on the simulator they add about this much.
const UNANCHORED_RAD_PER_SQRT_S: f64 = 0.4 * std::f64::consts::PI / 180.0;

impl JointHeading {
    /// The heading confidence: one standard deviation, degrees (the filter's variance, plus what
    /// holding the heading without a magnetometer anchor adds).
    pub fn sd_deg(&self) -> f64 {
        let extra = UNANCHORED_RAD_PER_SQRT_S.powi(2) * self.unanchored_s;
        (self.var_rad2.max(0.0) + extra).sqrt().to_degrees()
    }

    /// Combines a forward and a backward estimate of the same instant (two-filter smoother).
    pub fn combine(self, other: JointHeading) -> JointHeading {
        let (wa, wb) = (
            1.0 / self.var_rad2.max(1e-12),
            1.0 / other.var_rad2.max(1e-12),
        );
        let b = self.b_rad + wrap(other.b_rad - self.b_rad) * wb / (wa + wb);
        JointHeading {
            b_rad: wrap(b),
            var_rad2: 1.0 / (wa + wb),
            unanchored_s: self.unanchored_s.min(other.unanchored_s),
        }
    }
}

/// One joint's filter state: its estimate, and how long its segments have been missing.
#[derive(Clone, Copy, Debug, PartialEq)]
struct JointFilter {
    h: JointHeading,
    /// Time since either segment last had an orientation, s.
    missing_s: f64,
}

/// A joint missing for longer than this starts its estimate again, s.
const MAX_GAP_S: f64 = 1.0;

/// The longest time one instant's measurements stand for, s (the live view's instants are 10 ms
/// apart; after a gap the next one is still a single reading).
const MAX_READING_S: f64 = 0.1;

impl JointHeading {
    /// A scalar measurement with sensitivity `h` to `b`, `innovation` (measured − predicted) and
    /// variance `r`.
    fn update(&mut self, h: f64, innovation: f64, r: f64) {
        let s = h * h * self.var_rad2 + r;
        if !(s.is_finite() && s > 0.0 && innovation.is_finite()) {
            return;
        }
        let k = self.var_rad2 * h / s;
        self.b_rad = wrap(self.b_rad + k * innovation);
        self.var_rad2 *= 1.0 - k * h;
    }
}

impl JointHeading {
    /// The joint's constraints (see [`constraint_sd_rad`]) as measurements: each constrained Euler
    /// angle of the 6D orientations, linearised in `b`, should be zero; `r_of_sd` gives a
    /// constraint's measurement variance from its σ.
    fn apply_constraints(
        &mut self,
        joint: Joint,
        inputs: (&SegmentHeadingInput, &SegmentHeadingInput),
        frames: &JointFrames,
        r_of_sd: impl Fn(f64) -> f64,
    ) {
        let constrained = constraint_sd_rad(joint)
            .into_iter()
            .enumerate()
            .filter_map(|(dof, sd)| Some((dof + 1, r_of_sd(sd?))));
        self.angles_are_zero(joint, inputs, frames, constrained, 0.0);
    }

    /// Each of the joint's Euler angles `i` of `measured` (with its measurement variance), of the
    /// 6D orientations and linearised in `b`, should be zero; one whose sensitivity to `b` is at
    /// most `min_sensitivity` is left out.
    fn angles_are_zero(
        &mut self,
        joint: Joint,
        (a, b): (&SegmentHeadingInput, &SegmentHeadingInput),
        frames: &JointFrames,
        measured: impl Iterator<Item = (usize, f64)>,
        min_sensitivity: f64,
    ) {
        let (p6, d6) = (a.world_from_segment_6d(), b.world_from_segment_6d());
        let angles =
            |h: f64| zxy_from_quat(frames.relative(joint, p6, DQuat::from_rotation_z(h) * d6));
        for (i, r) in measured {
            // Evaluated at the estimate as the previous angle left it.
            let now = angles(self.b_rad);
            // Near gimbal lock the angles are not defined.
            if now[1].abs() >= 70f64.to_radians() {
                break;
            }
            const EPS: f64 = 1e-4;
            let h = wrap(angles(self.b_rad + EPS)[i] - now[i]) / EPS;
            if h.abs() > min_sensitivity {
                self.update(h, -now[i], r);
            }
        }
    }
}

/// σ of a joint's angles in the reference pose against zero (the mounting calibration takes that
/// pose as zero, so only the hand's stillness in it is left), rad, and the correlation time of that
/// error, s.
const POSE_SD_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;
const POSE_CORRELATION_S: f64 = 0.5;

impl JointHeading {
    /// The reference pose as a measurement: each of the joint's three angles, linearised in `b`,
    /// is zero there. Whichever of them turns with the heading in that pose sees it (a finger's
    /// ab/adduction, the thumb's flexion, whose axis is near vertical on the table).
    fn apply_pose(
        &mut self,
        joint: Joint,
        inputs: (&SegmentHeadingInput, &SegmentHeadingInput),
        frames: &JointFrames,
        r: f64,
    ) {
        // An angle that hardly turns with the heading says nothing of it.
        self.angles_are_zero(joint, inputs, frames, (0..3).map(|i| (i, r)), 0.2);
    }
}

/// One instant as every joint's filter sees it.
struct Instant<'a> {
    inputs: &'a PerSegment<Option<SegmentHeadingInput>>,
    /// Time since the previous instant, s.
    dt_s: f64,
    /// How long this instant's readings stand for, s (never a gap's worth).
    dt_reading_s: f64,
    /// Whose field could be compared with the Earth field.
    checked: PerSegment<bool>,
    /// Whose magnetometer is not to be used.
    disturbed: PerSegment<bool>,
    /// Whose 6D frame is another from this instant on.
    restarted: PerSegment<bool>,
    /// The instant is in the reference pose (every angle zero).
    pose: bool,
}

impl Instant<'_> {
    /// The variance per sample of a continuous-time measurement error of σ `sd` correlated over
    /// `correlation_s`, sampled every instant: it grows as 1/dt, and is never below one sample's
    /// (instants further apart than the correlation time).
    fn per_sample(&self, sd: f64, correlation_s: f64) -> f64 {
        sd * sd * (correlation_s / self.dt_reading_s.max(1e-4)).max(1.0)
    }

    /// Whether the sensor's magnetometer read the field at this instant.
    fn has_field(&self, s: Segment) -> bool {
        self.inputs[s]
            .and_then(|i| i.mag)
            .is_some_and(|m| m.field.is_some())
    }
}

/// Per instant: every joint's relative heading and every sensor's field state.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadingState {
    pub joints: PerJoint<Option<JointHeading>>,
    /// The sensor's magnetometer is not used: its field is, or was within the hold time, not the
    /// Earth's.
    pub disturbed: PerSegment<bool>,
}

impl HeadingState {
    /// The compact summary kept per instant of a recording or shown live.
    pub fn confidence(&self) -> HeadingConfidence {
        HeadingConfidence {
            sd_deg: PerJoint::from_fn(|j| self.joints[j].map(|h| h.sd_deg() as f32)),
            disturbed: self.disturbed,
        }
    }
}

/// How well each joint's relative heading is known at one instant: one standard deviation in
/// degrees (`None`: the joint is not measured), and which sensors' magnetometers were not used.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadingConfidence {
    pub sd_deg: PerJoint<Option<f32>>,
    pub disturbed: PerSegment<bool>,
}

impl HeadingConfidence {
    /// Above this standard deviation a joint's heading, and so its ab/adduction (and the flexion of a
    /// joint whose axis is near vertical), is flagged as uncertain, degrees: after about 14 s
    /// without a magnetometer anchor.
    pub const LOW_SD_DEG: f32 = 1.5;

    /// The joint's heading is uncertain at this instant.
    pub fn low(&self, joint: Joint) -> bool {
        self.sd_deg[joint].is_some_and(|sd| sd > Self::LOW_SD_DEG)
    }
}

/// What the magnetometer did to one sensor's orientation at one instant (compact, so a recording's
/// worth can be held beside its orientations).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorMag {
    /// How far the magnetometer turned the fused orientation from the 6D one, rad about world up.
    pub heading_rad: f64,
    pub field: Option<FieldReading>,
}

impl SensorMag {
    /// Of a sensor whose fused orientation is `world_from_sensor`.
    pub fn of(world_from_sensor: DQuat, mag: &MagHeading) -> SensorMag {
        SensorMag {
            heading_rad: mag.heading_rad(world_from_sensor),
            field: mag.field,
        }
    }
}

/// What the filter reads of one segment at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentHeadingInput {
    /// The segment's fused orientation (mounting applied).
    pub world_from_segment: DQuat,
    /// `None`: nothing is known of the magnetometer's part (the fused orientation is taken as
    /// gyroscope-held, never as disturbed, and never as anchoring the heading).
    pub mag: Option<SensorMag>,
}

impl SegmentHeadingInput {
    fn mag_heading_rad(&self) -> f64 {
        self.mag.map_or(0.0, |m| m.heading_rad)
    }

    /// The segment's gyroscope-held orientation.
    fn world_from_segment_6d(&self) -> DQuat {
        DQuat::from_rotation_z(-self.mag_heading_rad()) * self.world_from_segment
    }
}

/// The inputs of one instant: segment orientations and their sensors' magnetometer parts.
pub fn inputs(
    world_from_segment: &PerSegment<Option<DQuat>>,
    mag: Option<&PerSegment<Option<SensorMag>>>,
) -> PerSegment<Option<SegmentHeadingInput>> {
    PerSegment::from_fn(|s| {
        world_from_segment[s].map(|q| SegmentHeadingInput {
            world_from_segment: q,
            mag: mag.and_then(|m| m[s]),
        })
    })
}

/// What is known of an instant besides its readings.
#[derive(Clone, Copy, Debug, Default)]
struct Flags {
    /// The sensors' field state given (the smoother's, extended over a recording) instead of
    /// checked.
    disturbed: Option<PerSegment<bool>>,
    /// The sensors whose 6D frame is another from this instant on (a fusion filter started
    /// afresh): their joints start again.
    restarted: PerSegment<bool>,
    /// The instant is in the reference pose.
    pose: bool,
}

/// The causal joint heading filter.
#[derive(Clone, Debug, PartialEq)]
pub struct HeadingFilter {
    params: HeadingParams,
    joints: PerJoint<Option<JointFilter>>,
    /// Per joint, how long ago a sensor's fusion filter started afresh, while the joint waits for
    /// both magnetometers to have a reading in the new frame.
    restarting_s: PerJoint<Option<f64>>,
    /// The Earth field the hand's sensors agree on.
    earth: Option<FieldReading>,
    /// Each sensor's field readings, low-passed against the magnetometer's noise.
    field: PerSegment<Option<FieldReading>>,
    /// Stream time until which each sensor counts as disturbed.
    disturbed_until_s: PerSegment<f64>,
    t_s: f64,
    /// The sensors that have no magnetometer (all of them when `params.use_magnetometer` is
    /// off): their 6D heading is their own, and no joint of theirs has a magnetometer update.
    magless: PerSegment<bool>,
    /// Whether the reference pose is a measurement for every joint, not only for those with a
    /// sensor without magnetometer (see [`SeriesOptions::both_ways`]).
    pose_for_all: bool,
}

impl Default for HeadingFilter {
    fn default() -> Self {
        HeadingFilter::new(HeadingParams::default())
    }
}

impl HeadingFilter {
    pub fn new(params: HeadingParams) -> HeadingFilter {
        HeadingFilter {
            params,
            joints: PerJoint::splat(None),
            restarting_s: PerJoint::splat(None),
            earth: None,
            field: PerSegment::splat(None),
            disturbed_until_s: PerSegment::splat(f64::NEG_INFINITY),
            t_s: 0.0,
            magless: PerSegment::splat(!params.use_magnetometer),
            pose_for_all: false,
        }
    }

    /// The filter for sensors of which those marked in `magless` have no magnetometer.
    pub fn with_sensors_without_magnetometer(mut self, magless: PerSegment<bool>) -> Self {
        let all = !self.params.use_magnetometer;
        self.magless = PerSegment::from_fn(|s| all || magless[s]);
        self
    }

    /// Whether either of the joint's sensors has no magnetometer.
    fn magless(&self, joint: Joint) -> bool {
        self.magless[joint.proximal()] || self.magless[joint.distal()]
    }

    /// The Earth field the hand's sensors agree on, once they have.
    pub fn earth_field(&self) -> Option<FieldReading> {
        self.earth
    }

    /// Takes one instant (`dt_s` after the previous one) and returns every joint's estimate.
    pub fn update(
        &mut self,
        inputs: &PerSegment<Option<SegmentHeadingInput>>,
        frames: &JointFrames,
        dt_s: f64,
    ) -> HeadingState {
        let flags = Flags::default();
        self.update_with(inputs, frames, dt_s, &flags)
    }

    /// [`update`](Self::update) where the sensors `restarted` have a new 6D frame from this instant
    /// on (their fusion filter was re-initialised): their joints start again.
    pub fn update_after_restarts(
        &mut self,
        inputs: &PerSegment<Option<SegmentHeadingInput>>,
        frames: &JointFrames,
        dt_s: f64,
        restarted: PerSegment<bool>,
    ) -> HeadingState {
        let flags = Flags {
            restarted,
            ..Flags::default()
        };
        self.update_with(inputs, frames, dt_s, &flags)
    }

    /// [`update`](Self::update) with what is known of the instant besides its readings (see
    /// [`Flags`]).
    fn update_with(
        &mut self,
        inputs: &PerSegment<Option<SegmentHeadingInput>>,
        frames: &JointFrames,
        dt_s: f64,
        flags: &Flags,
    ) -> HeadingState {
        let dt_s = if dt_s.is_finite() { dt_s.max(0.0) } else { 0.0 };
        self.t_s += dt_s;
        let (checked, disturbed_now) = self.field_check(inputs, dt_s);
        let now = Instant {
            inputs,
            dt_s,
            // An instant after a gap (the live view's after a lost stretch of the stream) is one
            // reading, not the gap's worth of them.
            dt_reading_s: dt_s.min(MAX_READING_S),
            checked,
            disturbed: flags.disturbed.unwrap_or(disturbed_now),
            restarted: flags.restarted,
            pose: flags.pose,
        };
        for joint in Joint::all() {
            if self.awaits_new_frame(joint, &now) {
                continue;
            }
            let (Some(a), Some(b)) = (inputs[joint.proximal()], inputs[joint.distal()]) else {
                self.hold_through_gap(joint, dt_s);
                continue;
            };
            self.joints[joint] = Some(self.step_joint(joint, (a, b), frames, &now));
        }
        HeadingState {
            joints: PerJoint::from_fn(|j| self.joints[j].map(|f| f.h)),
            disturbed: now.disturbed,
        }
    }

    /// A new 6D frame on either side of the joint: the relative heading held so far is of the old
    /// one. It starts again once both magnetometers have read the field in the new frame (a new
    /// fusion filter has no magnetometer heading before its first reading), or after `MAX_GAP_S`
    /// without one. Whether the joint still waits at this instant.
    fn awaits_new_frame(&mut self, joint: Joint, now: &Instant) -> bool {
        let (pi, di) = (joint.proximal(), joint.distal());
        let restarts_now = now.restarted[pi] || now.restarted[di];
        if restarts_now {
            self.joints[joint] = None;
            self.restarting_s[joint] = Some(0.0);
        }
        let Some(waited) = &mut self.restarting_s[joint] else {
            return false;
        };
        // The wait starts at the new frame's first instant, not before it (the time since the
        // previous instant may be the gap that restarted the filter).
        if !restarts_now {
            *waited += now.dt_s;
        }
        // Without magnetometers no reading will come: the new frame's heading is the
        // constraints' to find from the start.
        if (now.has_field(pi) && now.has_field(di)) || *waited > MAX_GAP_S || self.magless(joint) {
            self.restarting_s[joint] = None;
            false
        } else {
            true
        }
    }

    /// A segment of the joint is missing: a short gap (a lost packet) keeps the estimate, a long
    /// one starts it again.
    fn hold_through_gap(&mut self, joint: Joint, dt_s: f64) {
        let slot = &mut self.joints[joint];
        if let Some(s) = slot {
            s.missing_s += dt_s;
            if s.missing_s > MAX_GAP_S {
                *slot = None;
            }
        }
    }

    /// One joint's filter carried over this instant (a new one started from the magnetometer's
    /// relative heading if it has none): prediction over the time since its last update, the
    /// magnetometer where neither field is disturbed, then the constraints.
    fn step_joint(
        &self,
        joint: Joint,
        (a, b): (SegmentHeadingInput, SegmentHeadingInput),
        frames: &JointFrames,
        now: &Instant,
    ) -> JointFilter {
        let p = self.params;
        let (pi, di) = (joint.proximal(), joint.distal());
        let z_mag = wrap(b.mag_heading_rad() - a.mag_heading_rad());
        let mut f = self.joints[joint].unwrap_or(JointFilter {
            h: JointHeading {
                b_rad: z_mag,
                var_rad2: p.initial_sd_rad.powi(2),
                unanchored_s: 0.0,
            },
            missing_s: 0.0,
        });
        let elapsed_s = now.dt_s + std::mem::take(&mut f.missing_s);
        let s = &mut f.h;
        s.var_rad2 += p.drift_rad_per_sqrt_s.powi(2) * elapsed_s;
        let magless = self.magless(joint);
        if !magless && !now.disturbed[pi] && !now.disturbed[di] {
            let r_mag = now.per_sample(p.mag_sd_rad, p.mag_correlation_s);
            s.update(1.0, wrap(z_mag - s.b_rad), r_mag);
        }
        // Anchored only by a magnetometer whose field was checked against the Earth's.
        if !magless
            && !now.disturbed[pi]
            && !now.disturbed[di]
            && now.checked[pi]
            && now.checked[di]
        {
            s.unanchored_s = 0.0;
        } else {
            s.unanchored_s += elapsed_s;
        }
        let r_constraint = |sd: f64| now.per_sample(sd, p.constraint_correlation_s);
        s.apply_constraints(joint, (&a, &b), frames, r_constraint);
        // The reference pose, in which every angle is zero, says what the joint's relative
        // heading is: without a magnetometer (a sensor's 6D heading is its own) the only
        // measurement of it; with them, offline, a check on what the field says in that pose.
        if now.pose && (magless || self.pose_for_all) {
            let r_pose = now.per_sample(POSE_SD_RAD, POSE_CORRELATION_S);
            s.apply_pose(joint, (&a, &b), frames, r_pose);
        }
        f
    }

    /// Which sensors' fields could be compared with the Earth field at this instant, and which
    /// sensors' magnetometers are not to be used; learns the Earth field from instants at which most
    /// sensors agree.
    fn field_check(
        &mut self,
        inputs: &PerSegment<Option<SegmentHeadingInput>>,
        dt_s: f64,
    ) -> (PerSegment<bool>, PerSegment<bool>) {
        let p = self.params;
        let k = (dt_s / FIELD_SMOOTHING_S).min(1.0);
        for s in Segment::all() {
            let now = inputs[s].and_then(|i| i.mag).and_then(|m| m.field);
            self.field[s] = match (self.field[s], now) {
                (Some(f), Some(n)) => Some(FieldReading {
                    norm_ut: f.norm_ut + k * (n.norm_ut - f.norm_ut),
                    dip_rad: f.dip_rad + k * (n.dip_rad - f.dip_rad),
                }),
                (_, n) => n,
            };
        }
        // Runs at the live view's rate: the readings stay on the stack.
        let mut buf = [FieldReading {
            norm_ut: 0.0,
            dip_rad: 0.0,
        }; Segment::COUNT];
        let mut count = 0;
        for f in self.field.values().flatten() {
            buf[count] = *f;
            count += 1;
        }
        if let Some(m) = earth_consensus(&buf[..count], &p) {
            let e = self.earth.get_or_insert(m);
            let k = (dt_s / 5.0).min(1.0);
            e.norm_ut += k * (m.norm_ut - e.norm_ut);
            e.dip_rad += k * (m.dip_rad - e.dip_rad);
        }
        let (t, hold, earth) = (self.t_s, p.disturbed_hold_s, self.earth);
        let checked = PerSegment::from_fn(|s| {
            inputs[s].is_some_and(|i| i.mag.is_some()) && self.field[s].is_some() && earth.is_some()
        });
        let disturbed = PerSegment::from_fn(|s| {
            let Some(i) = inputs[s] else { return false };
            if i.mag.is_none() {
                return false;
            }
            let off = match (self.field[s], earth) {
                (Some(f), Some(e)) => !field_close(&f, &e, &p),
                // Without a reading to compare there is nothing to say. The fusion filter's own
                // rejection is not used here: it already holds the filter's heading (so `δ` stays
                // put), and it is also raised while a filter has not yet learned the field, at the
                // start of every stream.
                _ => false,
            };
            if off {
                self.disturbed_until_s[s] = t + hold;
            }
            t < self.disturbed_until_s[s]
        });
        (checked, disturbed)
    }
}

/// Time constant of the low-pass on each sensor's field readings, s: the magnetometer's noise
/// (about 0.6 µT per axis at 100 Hz) would otherwise cross the tolerances now and then.
const FIELD_SMOOTHING_S: f64 = 0.3;

/// The Earth field the sensors' readings agree on: their median magnitude and dip, once at least
/// three readings are there and three quarters of them are within the tolerances of `p` of it.
/// Takes at most [`Segment::COUNT`] readings (the rest are ignored) and does not allocate: it runs
/// at the live view's rate.
pub(crate) fn earth_consensus(fields: &[FieldReading], p: &HeadingParams) -> Option<FieldReading> {
    let fields = &fields[..fields.len().min(Segment::COUNT)];
    if fields.len() < 3 {
        return None;
    }
    let median = |f: &dyn Fn(&FieldReading) -> f64| {
        let mut v = [0.0f64; Segment::COUNT];
        for (x, r) in v.iter_mut().zip(fields) {
            *x = f(r);
        }
        let v = &mut v[..fields.len()];
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let m = FieldReading {
        norm_ut: median(&|f| f.norm_ut),
        dip_rad: median(&|f| f.dip_rad),
    };
    let agree = fields.iter().filter(|f| field_close(f, &m, p)).count();
    (4 * agree >= 3 * fields.len()).then_some(m)
}

/// Whether a field reading matches `reference` within the tolerances of `p`.
pub(crate) fn field_close(f: &FieldReading, reference: &FieldReading, p: &HeadingParams) -> bool {
    (f.norm_ut / reference.norm_ut - 1.0).abs() <= p.field_norm_tolerance
        && (f.dip_rad - reference.dip_rad).abs() <= p.field_dip_tolerance_rad
}

/// Turns every segment's orientation so that each joint has the relative heading `joints` gives it:
/// the hand keeps its fused orientation, a segment whose joint to its parent is estimated gets its
/// 6D orientation turned by its parent's heading plus that joint's, any other keeps its own.
pub fn compose(
    inputs: &PerSegment<Option<SegmentHeadingInput>>,
    joints: &PerJoint<Option<JointHeading>>,
) -> PerSegment<Option<DQuat>> {
    let mut heading: PerSegment<Option<f64>> =
        PerSegment::from_fn(|s| inputs[s].map(|i| i.mag_heading_rad()));
    let mut out: PerSegment<Option<DQuat>> =
        PerSegment::from_fn(|s| inputs[s].map(|i| i.world_from_segment));
    // Joint::ALL lists each digit's joints proximal first, so a parent is done before its child.
    for joint in Joint::all() {
        let Some(j) = joints[joint] else { continue };
        let (pi, di) = (joint.proximal(), joint.distal());
        // The wrist's distal segment is the hand, the root: the forearm turns instead.
        let (fixed, moving, sign) = if joint.distal() == Segment::Hand {
            (di, pi, -1.0)
        } else {
            (pi, di, 1.0)
        };
        let (Some(h), Some(i)) = (heading[fixed], inputs[moving]) else {
            continue;
        };
        let psi = wrap(h + sign * j.b_rad);
        heading[moving] = Some(psi);
        out[moving] = Some((DQuat::from_rotation_z(psi) * i.world_from_segment_6d()).normalize());
    }
    out
}

/// How [`over_series`] runs.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesOptions {
    pub params: HeadingParams,
    /// Forward and backward combined per instant (a recording's best estimate); `false`: the
    /// causal filter forward, as the live view makes them.
    pub both_ways: bool,
    /// The reference pose a measurement of every joint's relative heading (offline); `false`:
    /// only where a sensor has no magnetometer (the live view has no such measurement, and nothing
    /// else gives one there).
    pub pose_for_all: bool,
    /// The instants of the reference pose, if known: without magnetometers they say each joint's
    /// relative heading.
    pub reference: Option<Range<usize>>,
}

/// Estimates over a recording (`segments[k]`, `mag[k]` at instant `k`, `dt_s` apart; `restarts`:
/// per sensor, the instants from which its fusion filter started afresh), as `options` say. A
/// joint starts again where either of its sensors' filters did.
pub fn over_series(
    segments: &[PerSegment<Option<DQuat>>],
    mag: &[PerSegment<Option<SensorMag>>],
    restarts: &PerSegment<Vec<usize>>,
    frames: &JointFrames,
    dt_s: f64,
    options: &SeriesOptions,
) -> Vec<HeadingState> {
    let params = options.params;
    let at = |k: usize| inputs(&segments[k], mag.get(k));
    let dt = |first: bool| if first { 0.0 } else { dt_s };
    let sorted = PerSegment::from_fn(|s| {
        let mut v = restarts[s].clone();
        v.sort_unstable();
        v
    });
    let restarted_at = |k: usize| PerSegment::from_fn(|s| sorted[s].binary_search(&k).is_ok());
    let in_pose = |k: usize| options.reference.as_ref().is_some_and(|r| r.contains(&k));
    let magless = sensors_without_magnetometer(segments, mag);
    let new_filter = || {
        let mut f = HeadingFilter::new(params).with_sensors_without_magnetometer(magless);
        f.pose_for_all = options.pose_for_all;
        f
    };
    let mut filter = new_filter();
    let causal: Vec<HeadingState> = (0..segments.len())
        .map(|k| {
            let flags = Flags {
                disturbed: None,
                restarted: restarted_at(k),
                pose: in_pose(k),
            };
            filter.update_with(&at(k), frames, dt(k == 0), &flags)
        })
        .collect();
    if !options.both_ways {
        return causal;
    }
    // Without a magnetometer a backward pass would start from unrelated 6D headings at the
    // recording's end and learn them only from the constraints (weak for the thumb's saddle
    // joint); the forward pass has the reference pose. So such a joint's forward estimates are
    // smoothed backward (Rauch–Tung–Striebel) instead.
    let q = params.drift_rad_per_sqrt_s.powi(2) * dt_s;
    let probe = new_filter();
    let magless_joint = |j: Joint| probe.magless(j);
    if Joint::all().all(magless_joint) {
        return smooth_backward(causal, q, restarted_at);
    }
    let smoothed = Joint::all()
        .any(magless_joint)
        .then(|| smooth_backward(causal.clone(), q, restarted_at));
    // The backward pass takes the forward pass's field state: a fusion filter that accepted a
    // disturbed field holds it after the iron has gone, in forward time. (Extending each disturbed
    // stretch back by the hold as well, for the backward fusion pass inside an offline orientation,
    // left the joints unanchored for longer and made them worse on the simulator: `mixed` with a
    // magnet, offline worst ab/adduction 2.00° to 3.52° on seed 5.)
    let mask: Vec<PerSegment<bool>> = causal.iter().map(|s| s.disturbed).collect();
    let mut out = causal;
    let mut backward = new_filter();
    for k in (0..segments.len()).rev() {
        // Backward, instant k is the last of the old frame when the new one starts at k + 1.
        let flags = Flags {
            disturbed: Some(mask[k]),
            restarted: restarted_at(k + 1),
            pose: in_pose(k),
        };
        let b = backward.update_with(&at(k), frames, dt(k + 1 == segments.len()), &flags);
        let f = &mut out[k];
        for joint in Joint::all() {
            f.joints[joint] = match (&smoothed, f.joints[joint], b.joints[joint]) {
                (Some(rts), ..) if magless_joint(joint) => rts[k].joints[joint],
                (_, Some(x), Some(y)) => Some(x.combine(y)),
                (_, x, y) => x.or(y),
            };
        }
    }
    out
}

/// The joints of a series with a sensor without magnetometer (every joint when `params` do not use
/// them), as [`over_series`]'s filter treats them.
pub(crate) fn joints_without_magnetometer(
    params: HeadingParams,
    segments: &[PerSegment<Option<DQuat>>],
    mag: &[PerSegment<Option<SensorMag>>],
) -> PerJoint<bool> {
    let filter = HeadingFilter::new(params)
        .with_sensors_without_magnetometer(sensors_without_magnetometer(segments, mag));
    PerJoint::from_fn(|j| filter.magless(j))
}

/// The sensors of a series that have no magnetometer: magnetometer parts are known for the series
/// and none of the sensor's instants has a field reading (a sensor whose magnetometer read at all
/// has one).
pub(crate) fn sensors_without_magnetometer(
    segments: &[PerSegment<Option<DQuat>>],
    mag: &[PerSegment<Option<SensorMag>>],
) -> PerSegment<bool> {
    PerSegment::from_fn(|s| {
        !mag.is_empty()
            && segments.iter().any(|row| row[s].is_some())
            && !mag
                .iter()
                .any(|row| row[s].is_some_and(|m| m.field.is_some()))
    })
}

/// The Rauch–Tung–Striebel smoother of the forward estimates `causal`: each joint's relative
/// heading is a random walk of variance `q_per_instant` per instant, so an instant's estimate takes
/// the part of the later smoothed one that its own variance allows. A joint's chain ends where it
/// was not estimated or where a sensor's filter started afresh (`restarted(k)`: the sensors whose
/// filter did at instant `k`).
fn smooth_backward(
    mut causal: Vec<HeadingState>,
    q_per_instant: f64,
    restarted: impl Fn(usize) -> PerSegment<bool>,
) -> Vec<HeadingState> {
    for k in (0..causal.len().saturating_sub(1)).rev() {
        let anew = restarted(k + 1);
        let next = causal[k + 1].joints;
        for joint in Joint::all() {
            let (Some(f), Some(s)) = (causal[k].joints[joint], next[joint]) else {
                continue;
            };
            if anew[joint.proximal()] || anew[joint.distal()] {
                continue;
            }
            let predicted = f.var_rad2 + q_per_instant;
            let c = f.var_rad2 / predicted.max(1e-12);
            causal[k].joints[joint] = Some(JointHeading {
                b_rad: wrap(f.b_rad + c * wrap(s.b_rad - f.b_rad)),
                var_rad2: (f.var_rad2 + c * c * (s.var_rad2 - predicted)).max(0.0),
                unanchored_s: f.unanchored_s,
            });
        }
    }
    causal
}

pub(crate) fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

#[cfg(test)]
mod tests;
