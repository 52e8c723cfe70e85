//! Joint angles over a recording: mounting calibration over the whole series, then for each instant
//! segment orientations, the hinge heading correction and eqs. 1-5.

use glam::DQuat;

use super::hinge_heading::HingeHeadingCorrector;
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
    pub hinge_heading: bool,
}

impl Default for KinematicsOptions {
    fn default() -> Self {
        KinematicsOptions {
            mounting: Some(MountingOptions::default()),
            hinge_heading: true,
        }
    }
}

impl KinematicsOptions {
    /// The seed paper's pipeline: nominal mounting, no constraint corrections.
    pub fn plain() -> KinematicsOptions {
        KinematicsOptions {
            mounting: None,
            hinge_heading: false,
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
    let mut heading = HingeHeadingCorrector::default();
    let SensorSeries { dt_s, mut samples } = series;
    let mut angles = Vec::with_capacity(samples.len());
    // Each instant's sensor orientations are replaced by its segment orientations, so the series
    // is held once, not twice.
    for row in &mut samples {
        let mut segs = mounting.segments(row);
        if options.hinge_heading {
            heading.correct(&mut segs, dt_s);
        }
        angles.push(joint_angles(&segs, model, model.side));
        *row = segs;
    }
    AngleEstimate {
        mounting,
        world_from_segment: samples,
        angles,
    }
}
