//! Joint angles over a recording: mounting calibration over the whole series, then the joint heading
//! filter (forward and backward over the series), then eqs. 1-5 at each instant.

use glam::DQuat;

use super::JointAngles;
use super::heading::{self, HeadingConfidence, HeadingParams};
use super::heading::{JointHeading, SensorMag};
use super::joint_angles::joint_angles_in;
use super::mounting::mean_rotation;
use super::mounting::{
    MountingEstimate, MountingOptions, ReferenceHeading, ReferencePose, SensorSeries,
    estimate_mounting,
};
use crate::anatomy::{HandModel, Joint, PerJoint, PerSegment, SensorLayout};

/// Which corrections beyond the paper's plain pipeline are applied.
#[derive(Clone, Debug, PartialEq)]
pub struct KinematicsOptions {
    /// `None`: the nominal strip layout (the paper's method).
    pub mounting: Option<MountingOptions>,
    /// Relative heading of every joint from its kinematic constraint, the magnetometer only where
    /// its field is undisturbed (`kinematics::heading`).
    pub heading_constraints: bool,
    /// Run that filter forward and backward over the series (a recording's best estimate); `false`:
    /// forward only, as the live view does.
    pub smooth_heading: bool,
    /// Whether the sensors' fusion uses their magnetometers (the session layer reads it when it
    /// runs the filters). `false`: 6D orientations, every joint's relative heading from its
    /// constraints alone, and the hand's own heading free (it drifts).
    pub use_magnetometer: bool,
}

impl Default for KinematicsOptions {
    fn default() -> Self {
        KinematicsOptions {
            mounting: Some(MountingOptions::default()),
            heading_constraints: true,
            smooth_heading: true,
            use_magnetometer: true,
        }
    }
}

impl KinematicsOptions {
    /// The seed paper's pipeline: nominal mounting, no constraint corrections.
    pub fn plain() -> KinematicsOptions {
        KinematicsOptions {
            mounting: None,
            heading_constraints: false,
            smooth_heading: false,
            use_magnetometer: true,
        }
    }

    /// The defaults with a given reference pose.
    pub fn with_reference(mut self, reference: ReferencePose) -> KinematicsOptions {
        if let Some(m) = &mut self.mounting {
            m.reference = reference;
        }
        self
    }
}

/// Estimated joint angles (and the segment orientations they came from) at each instant of a series.
#[derive(Clone, Debug, PartialEq)]
pub struct AngleEstimate {
    pub mounting: MountingEstimate,
    pub world_from_segment: Vec<PerSegment<Option<DQuat>>>,
    pub angles: Vec<JointAngles>,
    /// Each instant's heading confidence; empty without the heading constraints.
    pub heading: Vec<HeadingConfidence>,
}

pub fn estimate_angles(
    series: SensorSeries,
    layout: &SensorLayout,
    model: &HandModel,
    options: &KinematicsOptions,
) -> AngleEstimate {
    let mut mounting = match &options.mounting {
        Some(m) => estimate_mounting(&series, layout, model, m),
        None => MountingEstimate::nominal(layout),
    };
    let SensorSeries {
        dt_s,
        mut samples,
        mag,
        restarts,
    } = series;
    // Each instant's sensor orientations are replaced by its segment orientations, so the series
    // is held once, not twice.
    for row in &mut samples {
        *row = mounting.segments(row);
    }
    let mut confidence = Vec::new();
    if options.heading_constraints {
        let heading_options = heading::SeriesOptions {
            params: HeadingParams {
                use_magnetometer: options.use_magnetometer,
                ..HeadingParams::default()
            },
            both_ways: options.smooth_heading,
            pose_for_all: options.smooth_heading,
            reference: mounting.reference.clone(),
        };
        // Online, a calibration that does not trust the pose's relative headings (the live
        // view's, from the attachment check) zeroes nothing there: `export --online` of such a
        // session gives what the live view showed.
        let untrusted = options
            .mounting
            .as_ref()
            .is_some_and(|m| m.reference_heading == ReferenceHeading::Untrusted);
        if options.smooth_heading || !untrusted {
            zero_in_pose(
                &samples,
                &mag,
                &restarts,
                model,
                &mut mounting,
                dt_s,
                &heading_options,
            );
        }
        let states = heading::over_series(
            &samples,
            &mag,
            &restarts,
            &mounting.joint_frames(model),
            dt_s,
            &heading_options,
        );
        confidence.reserve_exact(states.len());
        for (k, (row, state)) in samples.iter_mut().zip(&states).enumerate() {
            *row = heading::compose(&heading::inputs(row, mag.get(k)), &state.joints);
            confidence.push(state.confidence());
        }
    }
    let frames = mounting.joint_frames(model);
    let angles = samples
        .iter()
        .map(|segs| joint_angles_in(segs, &frames, model.side))
        .collect();
    AngleEstimate {
        mounting,
        world_from_segment: samples,
        angles,
        heading: confidence,
    }
}

/// The rotation in the reference pose of every joint with two or three degrees of freedom (finger
/// MCPs, the thumb's CMC and MCP, the wrist), with the relative headings the joint heading filter
/// finds without that pose, is taken as zero (the pose's definition) by turning the joint's distal
/// frame. No fitted hinge axis fixes where such a joint's ab/adduction is zero (its distal
/// segment's frame follows the next joint's axis, its proximal the digit's neutral direction in the
/// model, both a few degrees off the person's), and the fused headings in the pose carry the
/// magnetometers' errors there. Offline the headings are the filter's forward and backward over
/// the whole recording; online (forward only, as the live view) its mean over the 10 s from 9 s
/// after the pose (the magnetometers' time constant), when their headings have settled, carried
/// back to the pose (a relative heading of two gyroscope-held frames moves little in seconds). A
/// joint with a sensor without magnetometer keeps the pose as its heading measurement (nothing
/// else measures it there), so what gravity sees of its rotation in the pose is what is taken out.
fn zero_in_pose(
    samples: &[PerSegment<Option<DQuat>>],
    mag: &[PerSegment<Option<SensorMag>>],
    restarts: &PerSegment<Vec<usize>>,
    model: &HandModel,
    mounting: &mut MountingEstimate,
    dt_s: f64,
    options: &heading::SeriesOptions,
) {
    let Some(pose) = mounting.reference.clone() else {
        return;
    };
    let magless = heading::joints_without_magnetometer(options.params, samples, mag);
    let frames = mounting.joint_frames(model);
    let without_pose = heading::SeriesOptions {
        pose_for_all: false,
        reference: Some(pose.clone()),
        ..options.clone()
    };
    let states = heading::over_series(samples, mag, restarts, &frames, dt_s, &without_pose);
    let settled = (!options.both_ways).then(|| settled_headings(&states, restarts, &pose, dt_s));
    // The heading that zeroes joint `j` at instant `k` of the pose: the pose's own for a joint
    // without magnetometer (the pose measures it), otherwise the settled one online.
    let heading_at = |k: usize, j: Joint| match &settled {
        Some(later) if !magless[j] => later[j],
        _ => states.get(k).and_then(|s| s.joints[j]),
    };
    let mid = (pose.start + pose.end) / 2;
    let composed: Vec<PerSegment<Option<DQuat>>> = pose
        .filter_map(|k| {
            let joints = PerJoint::from_fn(|j| heading_at(k, j));
            Some(heading::compose(
                &heading::inputs(samples.get(k)?, mag.get(k)),
                &joints,
            ))
        })
        .collect();
    for joint in Joint::all().filter(|j| !j.is_hinge()) {
        // None, or one the filter is not sure of (the heading confidence's low mark), zeroes
        // nothing, unless the pose measures it.
        let sure = heading_at(mid, joint)
            .is_some_and(|h| h.sd_deg() <= f64::from(HeadingConfidence::LOW_SD_DEG));
        if !magless[joint] && !sure {
            continue;
        }
        let (p, d) = (joint.proximal(), joint.distal());
        let rel = mean_rotation(
            composed
                .iter()
                .filter_map(|s| Some(frames.relative(joint, s[p]?, s[d]?))),
        );
        if let Some(rel) = rel {
            let c = &mut mounting.joint_corrections[joint][1];
            *c = (*c * rel.inverse()).normalize();
        }
    }
}

/// How long after the reference pose the online filter's relative headings count as settled, and
/// over how long they are averaged, s (the sensors' magnetometer time constant is 9 s).
const SETTLE_AFTER_S: f64 = 9.0;
const SETTLE_MEAN_S: f64 = 10.0;

/// Every joint's relative heading as the forward filter has it once settled: the mean over
/// [`SETTLE_MEAN_S`] from [`SETTLE_AFTER_S`] after the reference `pose` (`None` where the joint has
/// none there, either sensor's filter started afresh since the pose, so its 6D frame is another,
/// or the recording ends before).
fn settled_headings(
    states: &[heading::HeadingState],
    restarts: &PerSegment<Vec<usize>>,
    pose: &std::ops::Range<usize>,
    dt_s: f64,
) -> PerJoint<Option<JointHeading>> {
    let steps = |s: f64| (s / dt_s.max(1e-6)).round() as usize;
    let from = pose.end.saturating_add(steps(SETTLE_AFTER_S));
    let to = from.saturating_add(steps(SETTLE_MEAN_S)).min(states.len());
    let window = states.get(from..to);
    let restarted =
        |s: crate::anatomy::Segment| restarts[s].iter().any(|k| (pose.start..to).contains(k));
    PerJoint::from_fn(|j| {
        if restarted(j.proximal()) || restarted(j.distal()) {
            return None;
        }
        let hs: Vec<JointHeading> = window?.iter().filter_map(|s| s.joints[j]).collect();
        let first = *hs.first()?;
        let mean = hs
            .iter()
            .map(|h| heading::wrap(h.b_rad - first.b_rad))
            .sum::<f64>()
            / hs.len() as f64;
        Some(JointHeading {
            b_rad: heading::wrap(first.b_rad + mean),
            ..first
        })
    })
}
