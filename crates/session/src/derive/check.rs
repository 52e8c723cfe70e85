//! The attachment check run on a recorded session (`handmocap check`): the session replayed through
//! the live chain on the nominal layout, as the app sees it before a check; the same steps
//! (`kinematics::check_steps`) and analysis as the app's Attachment check screen; the calibration the
//! app would then make live (`pipeline::live_calibration`); the result stored in `session.json`
//! exactly as a check run live stores it.

use std::path::Path;

use handmocap_core::anatomy::{PerSegment, Segment};
use handmocap_core::kinematics::MountingEstimate;
use handmocap_core::kinematics::attachment::{SegmentCheck, expected_sensors};
use handmocap_core::kinematics::check_steps::{CheckSteps, Step};
use handmocap_core::pipeline::live_calibration::{SensorWindow, WINDOW_S};

use super::angles::session_model;
use super::replay::{LiveChainOptions, replay_live_angles};
use super::reprocess::ReprocessError;
use crate::recording::session::{AttachmentCheckResult, SessionMeta};

/// Rate of the live angles the check follows (the app's).
const RATE_HZ: f64 = 100.0;

/// Why a recorded session could not be checked.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    #[error(transparent)]
    Session(#[from] ReprocessError),
    #[error(
        "the session holds no complete attachment check: {0} (record one with `record --sim \
         --scenario attachment-check`, or run the check in the app while recording)"
    )]
    NoCheck(String),
    #[error("storing the result in session.json failed: {0}")]
    Store(#[source] std::io::Error),
}

/// A recorded session's check: per segment findings, the stored result and the calibration.
#[derive(Clone, Debug)]
pub struct SessionCheck {
    pub checks: Vec<SegmentCheck>,
    pub result: AttachmentCheckResult,
    /// The live calibration a passed check gives (`None` after a failed one: the app then stays on
    /// the nominal layout).
    pub mounting: Option<MountingEstimate>,
}

/// Runs the check on the session at `dir` and stores the result in its `session.json`.
pub fn check_session(dir: &Path) -> Result<SessionCheck, CheckError> {
    let mut meta = SessionMeta::read(dir).map_err(ReprocessError::from)?;
    let model = session_model(&meta).map_err(ReprocessError::from)?;
    let replay = replay_live_angles(dir, LiveChainOptions::nominal(RATE_HZ))?;
    let mut steps = CheckSteps::default();
    steps.start();
    let mut window = SensorWindow::new(RATE_HZ, WINDOW_S);
    let mut delivered = PerSegment::splat(false);
    for (s, _) in &replay.samples {
        for seg in Segment::all() {
            delivered[seg] |= s.world_from_sensor[seg].is_some();
        }
        if steps.step != Step::Done {
            window.push(s.t_s, s.world_from_sensor);
            steps.push(s.t_s, &s.world_from_segment, &s.angles);
        }
    }
    if steps.step != Step::Done {
        let why = steps
            .note
            .clone()
            .or_else(|| steps.waiting_for())
            .unwrap_or_else(|| "the recording ends before the fist".to_owned());
        return Err(CheckError::NoCheck(why));
    }
    // The sensors the setup expects: the session's strips, the hand, and the forearm if it streamed.
    let expected = expected_sensors(&meta.strip_fingers, delivered[Segment::Forearm]);
    let checks = steps
        .analyse(&model, expected)
        .ok_or_else(|| CheckError::NoCheck("no flat hand was found".to_owned()))?;
    let result = AttachmentCheckResult::from_checks(&checks, steps.flat_s, steps.fist_s);
    let mounting = match (result.passed, steps.flat_s) {
        (true, Some(flat)) => window.calibrate(flat, steps.fist_s, &model).ok(),
        _ => None,
    };
    meta.attachment_check = Some(result.clone());
    meta.write(dir).map_err(CheckError::Store)?;
    Ok(SessionCheck {
        checks,
        result,
        mounting,
    })
}
