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

/// How a live chain makes its angles.
#[derive(Clone, Debug)]
pub struct LiveChainOptions {
    /// The strips' mounting (`None`: the nominal layout).
    pub mounting: Option<MountingEstimate>,
    /// Whether the joint heading filter holds each joint's heading to its constraint.
    pub heading_constraints: bool,
    /// The angles' rate, Hz (at most the hand sensor's).
    pub rate_hz: f64,
}

impl LiveChainOptions {
    /// The nominal mounting with the joint heading constraints (as the app's live view starts),
    /// angles at `rate_hz`.
    pub fn nominal(rate_hz: f64) -> LiveChainOptions {
        LiveChainOptions {
            mounting: None,
            heading_constraints: true,
            rate_hz,
        }
    }

    /// These options with the strips' mounting `mounting` (`None`: nominal).
    pub fn with_mounting(self, mounting: Option<MountingEstimate>) -> LiveChainOptions {
        LiveChainOptions { mounting, ..self }
    }
}

/// The live chain a session's metadata describes: its configuration, strip calibrations, side and
/// hand size, with the mounting, heading constraints and rate of `options`.
pub fn live_chain_for(
    meta: &SessionMeta,
    options: LiveChainOptions,
) -> Result<LiveChain, ReprocessError> {
    let LiveChainOptions {
        mounting,
        heading_constraints,
        rate_hz,
    } = options;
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
    // A recording begun in a running stream came after the stream's start and its MAG timing
    // events: the chips' clocks are learnt from its first frame on.
    for imu in ImuId::all() {
        if let Some(origin) = &meta.stream_origin {
            pipeline.channel_mut(imu).start_clock(origin.t_dev_start_us);
        }
        if let Some(offset_s) = meta.origin_mag_offset_s(imu) {
            pipeline.channel_mut(imu).set_mag_offset_s(offset_s);
        }
    }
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
/// damaged if it is. Times are session times: a recording begun in a running stream has its
/// origin taken off (and its samples before session time 0 left out).
#[derive(Clone, Debug, Default)]
pub struct LiveReplay {
    pub samples: Vec<(LiveAngleSample, u64)>,
    pub damage: Option<String>,
}

/// The session's raw log replayed through the live chain of `options`.
pub fn replay_live_angles(
    dir: &Path,
    options: LiveChainOptions,
) -> Result<LiveReplay, ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    let mut chain = live_chain_for(&meta, options)?;
    let mut samples = Vec::new();
    let origin_s = meta.origin_s();
    let outcome = replay_raw_log(&dir.join(&meta.raw_log), &mut |item| {
        chain.push(&item, &mut |s, t| {
            let mut s = s.clone();
            s.t_s -= origin_s;
            if s.t_s >= 0.0 {
                samples.push((s, t));
            }
        });
    });
    Ok(LiveReplay {
        samples,
        damage: outcome.damage,
    })
}
