//! Joint angles over a recording: mounting calibration over the whole series, then the joint heading
//! filter (forward and backward over the series), then eqs. 1-5 at each instant.

use glam::DQuat;

use super::heading::{self, HeadingConfidence, HeadingParams};
use super::mounting::{
    MountingEstimate, MountingOptions, ReferencePose, SensorSeries, estimate_mounting,
};
use super::{JointAngles, joint_angles};
use crate::anatomy::{HandModel, PerSegment, SensorLayout};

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
    let mounting = match &options.mounting {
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
            reference: mounting.reference.clone(),
        };
        let states = heading::over_series(&samples, &mag, &restarts, model, dt_s, &heading_options);
        confidence.reserve_exact(states.len());
        for (k, (row, state)) in samples.iter_mut().zip(&states).enumerate() {
            *row = heading::compose(&heading::inputs(row, mag.get(k)), &state.joints);
            confidence.push(state.confidence());
        }
    }
    let angles = samples
        .iter()
        .map(|segs| joint_angles(segs, model, model.side))
        .collect();
    AngleEstimate {
        mounting,
        world_from_segment: samples,
        angles,
        heading: confidence,
    }
}
