//! Replays a session's raw log through the live chain (`pipeline::LiveChain`: decoding, orientation
//! filters, live joint angles) exactly as it ran while recording, so a replay reproduces what was shown
//! and streamed live, sample for sample.

use std::path::Path;

use super::angles::session_model;
use super::reprocess::ReprocessError;
use crate::recording::SessionMeta;
use crate::recording::summary::replay_raw_log;
use handmocap_core::anatomy::SensorLayout;
use handmocap_core::fusion::FilterParams;
use handmocap_core::kinematics::MountingEstimate;
use handmocap_core::pipeline::{
    LiveAngleSample, LiveAngles, LiveAnglesOptions, LiveChain, Pipeline,
};
use handmocap_protocol::{ImuConfig, ImuId};

/// The live chain a session's metadata describes: its configuration, strip calibrations, side and
/// hand size, the given mounting (nominal if `None`), angles at `rate_hz`.
pub fn live_chain_for(
    meta: &SessionMeta,
    mounting: Option<MountingEstimate>,
    heading_constraints: bool,
    rate_hz: f64,
) -> Result<LiveChain, ReprocessError> {
    let configs: Vec<(ImuId, ImuConfig)> = ImuId::all().map(|i| (i, meta.config_of(i))).collect();
    let mounting = match mounting {
        Some(m) => m,
        None => MountingEstimate::nominal(&SensorLayout::nominal()?),
    };
    let hand_rate_hz = 1.0 / meta.config_of(ImuId::BASE).period_s();
    // The strips' calibration as the handshake gave it (an app recording starts after the
    // handshake, so its raw log does not hold those bytes), and the local store's where it was used.
    let mut pipeline = Pipeline::new(&configs, &meta.units, &FilterParams::default())?;
    pipeline.set_calibration_overrides(meta.calibration_overrides());
    Ok(LiveChain {
        pipeline,
        angles: LiveAngles::new(
            &meta.strip_fingers,
            session_model(meta)?,
            mounting,
            LiveAnglesOptions {
                heading_constraints,
                hand_acc_gyr_rate_hz: hand_rate_hz,
                output_rate_hz: rate_hz.min(hand_rate_hz),
            },
        ),
    })
}

/// Every live angle sample of the session with its frame's device time (µs), and where the log is
/// damaged if it is.
#[derive(Clone, Debug, Default)]
pub struct LiveReplay {
    pub samples: Vec<(LiveAngleSample, u64)>,
    pub damage: Option<String>,
}

pub fn replay_live_angles(
    dir: &Path,
    mounting: Option<MountingEstimate>,
    heading_constraints: bool,
    rate_hz: f64,
) -> Result<LiveReplay, ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    let mut chain = live_chain_for(&meta, mounting, heading_constraints, rate_hz)?;
    let mut samples = Vec::new();
    let outcome = replay_raw_log(&dir.join(&meta.raw_log), &mut |item| {
        chain.push(&item, &mut |s, t| samples.push((s.clone(), t)));
    });
    Ok(LiveReplay {
        samples,
        damage: outcome.damage,
    })
}
