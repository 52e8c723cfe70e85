//! One IMU's processing channel: converts its frames to calibrated samples and runs its orientation
//! filter, interleaving the 100 Hz magnetometer with the faster ACC/GYR stream by sample time.

use std::collections::VecDeque;

use glam::DQuat;

use crate::fusion::{
    FilterDiagnostics, FilterParams, FusionError, MagHeading, OrientationFilter, SamplePeriods,
};
use crate::imu::{AccGyrSample, ImuCalibrationSet, ImuProcessor, MagSample, ProcessorCounts};
use handmocap_protocol::config::MAG_RATE_HZ;
use handmocap_protocol::{Gap, ImuConfig, ImuData, ImuId, Sensor};

/// Whether the magnetometer sample of time `mag_t_s` goes with the ACC/GYR row of time `row_t_s`
/// (rows `row_period_s` apart): it came by the row's time and not longer ago than a row and a MAG
/// period, so a sample from before a gap is not taken for the field after it.
pub fn mag_pairs_with(mag_t_s: f64, row_t_s: f64, row_period_s: f64) -> bool {
    mag_t_s <= row_t_s && row_t_s - mag_t_s <= row_period_s + 1.0 / MAG_RATE_HZ
}

/// A new orientation estimate for one IMU.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrientationUpdate {
    pub imu: ImuId,
    pub index: u32,
    pub t_s: f64,
    pub world_from_sensor: DQuat,
    /// What the magnetometer contributed to `world_from_sensor` (for the joint heading filter).
    pub mag: MagHeading,
    pub saturated: bool,
    /// How often this IMU's filter has been re-initialised in the stream so far: when it changes,
    /// the gyroscope-held (6D) heading has started afresh.
    pub reinitialisations: u64,
}

/// What the UI shows per sensor.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize)]
pub struct ChannelStatus {
    pub filter: FilterDiagnostics,
    pub counts: ProcessorCounts,
    /// Stream time of the latest sample.
    pub t_s: f64,
}

/// Processing state of one IMU.
#[derive(Debug)]
pub struct ImuChannel {
    processor: ImuProcessor,
    filter: OrientationFilter,
    params: FilterParams,
    pending_mag: VecDeque<MagSample>,
    acc_gyr: Vec<AccGyrSample>,
    mags: Vec<MagSample>,
    latest: Option<OrientationUpdate>,
}

impl ImuChannel {
    pub fn new(
        imu: ImuId,
        config: ImuConfig,
        calibration: ImuCalibrationSet,
        params: &FilterParams,
    ) -> Result<ImuChannel, FusionError> {
        let periods = SamplePeriods {
            gyr_s: config.period_s(),
            acc_s: config.period_s(),
            mag_s: 1.0 / MAG_RATE_HZ,
        };
        // The filter flags saturation against the ranges this IMU is configured for.
        let mut params = *params;
        params.gyr_full_scale_rad_s = Some(config.gyr_range.full_scale_dps().to_radians());
        params.acc_full_scale_m_s2 =
            Some(config.acc_range.full_scale_g() * crate::imu::STANDARD_GRAVITY_M_S2);
        Ok(ImuChannel {
            processor: ImuProcessor::new(imu, config, calibration),
            filter: OrientationFilter::new(params, periods)?,
            params,
            pending_mag: VecDeque::new(),
            acc_gyr: Vec::with_capacity(64),
            mags: Vec::with_capacity(8),
            latest: None,
        })
    }

    pub fn set_calibration(&mut self, calibration: ImuCalibrationSet) {
        self.processor.calibration = calibration;
    }

    pub fn calibration(&self) -> &ImuCalibrationSet {
        &self.processor.calibration
    }

    pub fn filter_params(&self) -> &FilterParams {
        &self.params
    }

    /// A new stream, started at the unit's clock `t_dev_us`: the filter and the chip's clock start
    /// over (and the MAG timing is unknown until the unit says).
    pub fn reset(&mut self, t_dev_us: u64) {
        self.filter.reset();
        self.pending_mag.clear();
        self.latest = None;
        self.processor.mag_offset_s = 0.0;
        self.processor.start_stream(t_dev_us);
    }

    /// Learns the chip's clock from a stream started at the unit's `t_dev_us` (a chain that joins
    /// a running stream, after its `StreamStarted`).
    pub fn start_clock(&mut self, t_dev_us: u64) {
        self.processor.start_stream(t_dev_us);
    }

    /// The chip's sample clock as learnt so far.
    pub fn clock(&self) -> &crate::imu::SampleClock {
        self.processor.clock()
    }

    /// Stream time of this IMU's MAG sample 0 (the unit's `MagTiming` event), s.
    pub fn set_mag_offset_s(&mut self, offset_s: f64) {
        self.processor.mag_offset_s = offset_s;
    }

    pub fn latest(&self) -> Option<&OrientationUpdate> {
        self.latest.as_ref()
    }

    pub fn status(&self) -> ChannelStatus {
        ChannelStatus {
            filter: self.filter.diagnostics(),
            counts: self.processor.counts(),
            t_s: self.latest.map_or(0.0, |l| l.t_s),
        }
    }

    pub fn on_gap(&mut self, gap: &Gap) {
        if gap.sensor == Sensor::Acc {
            self.filter
                .note_gap(f64::from(gap.lost) * self.processor.config.period_s());
        }
    }

    /// `samples` ACC/GYR rows that will never arrive here (skipped, not lost on the wire).
    pub fn on_missing(&mut self, samples: u64) {
        self.filter
            .note_gap(samples as f64 * self.processor.config.period_s());
    }

    /// The magnetometer samples of the last frame pushed (calibrated µT, sensor axes): what a live
    /// magnetometer calibration collects.
    pub fn frame_mags(&self) -> &[MagSample] {
        &self.mags
    }

    pub fn push_frame(&mut self, frame: &ImuData, on: &mut dyn FnMut(&OrientationUpdate)) {
        self.acc_gyr.clear();
        self.mags.clear();
        self.processor
            .process(frame, &mut self.acc_gyr, &mut self.mags);
        self.pending_mag.extend(self.mags.iter().copied());
        let period_s = self.processor.config.period_s();
        for s in &self.acc_gyr {
            // The magnetometer sample (if any) that arrived by this row's time goes with this row;
            // the offline path in `derive::reprocess` pairs them the same way.
            let mut mag_ut = None;
            while let Some(m) = self.pending_mag.front() {
                if m.t_s > s.t_s {
                    break;
                }
                if mag_pairs_with(m.t_s, s.t_s, period_s) {
                    mag_ut = Some(m.mag_ut);
                }
                self.pending_mag.pop_front();
            }
            self.filter.update(s.gyr_rad_s, s.acc_m_s2, mag_ut);
            let update = OrientationUpdate {
                imu: self.processor.imu,
                index: s.index,
                t_s: s.t_s,
                world_from_sensor: self.filter.world_from_sensor(),
                mag: self.filter.mag_heading(),
                saturated: s.acc_saturated || s.gyr_saturated,
                reinitialisations: self.filter.reinitialisations(),
            };
            on(&update);
            self.latest = Some(update);
        }
    }
}
