//! The live processing chain after decoding, one channel per IMU: decoded frames → calibrated SI samples
//! (`imu`) → orientation (`fusion`). The same code runs on live data and on replayed sessions, so both
//! give identical results. Pure: no IO, no clock.

mod channel;
mod live_angles;
pub mod live_calibration;

pub use channel::{ChannelStatus, ImuChannel, OrientationUpdate, mag_pairs_with};
pub use live_angles::{LiveAngleSample, LiveAngles, LiveAnglesOptions, segment_for};

use crate::fusion::{FilterParams, FusionError};
use crate::imu::ImuCalibrationSet;
use handmocap_protocol::{
    Decoded, DeviceEvent, DeviceMessage, ImuCalibration, ImuConfig, ImuId, UnitInfo,
};

/// The calibration a unit's IMUs get: the override for its unit ID when there is one for as many
/// IMUs (a local calibration store's), else what the unit reports.
pub fn unit_calibration<'a>(
    overrides: &'a [(u32, Vec<ImuCalibration>)],
    unit: &'a UnitInfo,
) -> &'a [ImuCalibration] {
    overrides
        .iter()
        .find(|(id, cals)| *id == unit.unit_id && cals.len() == unit.imus.len())
        .map_or(&unit.imus, |(_, cals)| cals)
}

/// All 17 channels.
#[derive(Debug)]
pub struct Pipeline {
    channels: Vec<ImuChannel>,
    /// Calibrations by unit ID that replace what a unit reports (a local calibration store's).
    overrides: Vec<(u32, Vec<ImuCalibration>)>,
}

impl Pipeline {
    /// Channels for every IMU with the given configuration; calibration from the units (handshake).
    pub fn new(
        configs: &[(ImuId, ImuConfig)],
        units: &[UnitInfo],
        params: &FilterParams,
    ) -> Result<Pipeline, FusionError> {
        let mut channels = Vec::with_capacity(ImuId::COUNT);
        for imu in ImuId::all() {
            let config = configs
                .iter()
                .find(|(i, _)| *i == imu)
                .map(|(_, c)| *c)
                .unwrap_or_default();
            channels.push(ImuChannel::new(
                imu,
                config,
                ImuCalibrationSet::identity(),
                params,
            )?);
        }
        let mut p = Pipeline {
            channels,
            overrides: Vec::new(),
        };
        for u in units {
            p.apply_unit(u);
        }
        Ok(p)
    }

    /// From now on, a unit with one of these IDs gets this calibration instead of the one it
    /// reports (when it has as many IMUs), also after it is plugged in again.
    pub fn set_calibration_overrides(&mut self, overrides: Vec<(u32, Vec<ImuCalibration>)>) {
        self.overrides = overrides;
    }

    /// Takes the calibration of a unit's IMUs (from the handshake or after a re-plug).
    pub fn apply_unit(&mut self, unit: &UnitInfo) {
        if !unit.present {
            return;
        }
        let imus = unit_calibration(&self.overrides, unit);
        for (imu, cal) in unit.slot.imus().into_iter().zip(imus) {
            self.channels[imu.index()].set_calibration(ImuCalibrationSet::from_stored(cal));
        }
    }

    pub fn channel(&self, imu: ImuId) -> &ImuChannel {
        &self.channels[imu.index()]
    }

    /// `samples` of `imu` were not processed (live processing skipped ahead to catch up): the
    /// filter treats them as a gap.
    pub fn skipped(&mut self, imu: ImuId, samples: u64) {
        self.channels[imu.index()].on_missing(samples);
    }

    pub fn channel_mut(&mut self, imu: ImuId) -> &mut ImuChannel {
        &mut self.channels[imu.index()]
    }

    /// Feeds one decoded item; every new orientation goes to `on`.
    pub fn push(&mut self, item: &Decoded, on: &mut dyn FnMut(&OrientationUpdate)) {
        match item {
            Decoded::Message(DeviceMessage::ImuData(d)) => {
                self.channels[d.imu.index()].push_frame(d, on)
            }
            Decoded::Message(DeviceMessage::UnitInfo { info, .. }) => self.apply_unit(info),
            Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted { t_dev_us })) => {
                for c in &mut self.channels {
                    c.reset(*t_dev_us);
                }
            }
            Decoded::Message(DeviceMessage::Event(DeviceEvent::MagTiming {
                imu,
                offset_us,
                ..
            })) => self.channels[imu.index()].set_mag_offset_s(f64::from(*offset_us) * 1e-6),
            Decoded::Gap(g) => self.channels[g.imu.index()].on_gap(g),
            _ => {}
        }
    }
}

/// The whole live chain after decoding: orientations ([`Pipeline`]) and joint angles ([`LiveAngles`]).
#[derive(Debug)]
pub struct LiveChain {
    pub pipeline: Pipeline,
    pub angles: LiveAngles,
}

impl LiveChain {
    /// Feeds one decoded item; every new angle sample goes to `on` with the device time (µs) of the
    /// frame it came from.
    pub fn push(&mut self, item: &Decoded, on: &mut dyn FnMut(&LiveAngleSample, u64)) {
        let t_dev_us = match item {
            Decoded::Message(DeviceMessage::ImuData(d)) => d.t_dev_us,
            Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted { .. })) => {
                self.angles.reset();
                0
            }
            _ => 0,
        };
        let angles = &mut self.angles;
        self.pipeline
            .push(item, &mut |u| angles.push(u, &mut |s| on(s, t_dev_us)));
    }
}
