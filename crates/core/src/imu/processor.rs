//! Per-IMU conversion of decoded data frames into time-stamped, calibrated SI samples in the MPU's axes.

use glam::DVec3;

use super::calibration::ImuCalibrationSet;
use super::clock::SampleClock;
use super::units::{acc_gyr_to_si, mag_to_si};
use handmocap_protocol::config::MAG_RATE_HZ;
use handmocap_protocol::{ImuConfig, ImuData, ImuId, RawMag};

/// One calibrated ACC/GYR sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AccGyrSample {
    /// The sample's slot on the stream's time line: the chip's samples are resampled onto
    /// `index × period` of the base unit's clock ([`SampleClock`]).
    pub index: u32,
    /// Stream time: `index × period`.
    pub t_s: f64,
    pub acc_m_s2: DVec3,
    pub gyr_rad_s: DVec3,
    pub temp_c: f64,
    pub acc_saturated: bool,
    pub gyr_saturated: bool,
}

/// One calibrated magnetometer sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MagSample {
    pub index: u32,
    /// Stream time when the AK8963 measured it: `mag_offset_s + index / 100 Hz` of the chip's clock,
    /// on the base unit's.
    pub t_s: f64,
    pub mag_ut: DVec3,
}

/// Counters for the UI and reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ProcessorCounts {
    pub acc_gyr_samples: u64,
    pub mag_samples: u64,
    pub acc_saturated: u64,
    pub gyr_saturated: u64,
    /// Magnetometer samples dropped because the AK8963 reported an overflow or no new data.
    pub mag_rejected: u64,
}

/// Converts one IMU's frames.
#[derive(Clone, Debug)]
pub struct ImuProcessor {
    pub imu: ImuId,
    pub config: ImuConfig,
    pub calibration: ImuCalibrationSet,
    /// Stream time of MAG sample 0, s (the `MagTiming` event; 0 until the unit says).
    pub mag_offset_s: f64,
    counts: ProcessorCounts,
    clock: SampleClock,
    /// The chip's previous sample and its stream time, which the next lies beyond.
    previous: Option<(f64, AccGyrSample)>,
    /// The next slot of the stream's time line to fill.
    next_slot: Option<u32>,
}

/// A chip sample on the time line between two slots is worth this many slots' samples at most
/// (more: the time jumped, and the next sample starts afresh).
const MAX_SLOTS_PER_SAMPLE: u32 = 4;

impl ImuProcessor {
    pub fn new(imu: ImuId, config: ImuConfig, calibration: ImuCalibrationSet) -> ImuProcessor {
        ImuProcessor {
            imu,
            config,
            calibration,
            mag_offset_s: 0.0,
            counts: ProcessorCounts::default(),
            clock: SampleClock::new(config.period_s()),
            previous: None,
            next_slot: None,
        }
    }

    /// A new stream started at the unit's clock `t_dev_us`: the chip's clock is learnt afresh.
    pub fn start_stream(&mut self, t_dev_us: u64) {
        self.clock.start(t_dev_us);
        self.previous = None;
        self.next_slot = None;
    }

    /// The chip's clock as learnt so far.
    pub fn clock(&self) -> &SampleClock {
        &self.clock
    }

    pub fn counts(&self) -> ProcessorCounts {
        self.counts
    }

    /// Appends the frame's samples, in time order, to `acc_gyr` and `mag`: the ACC/GYR samples on
    /// the stream's slots (interpolated between the chip's own samples where its clock is off), the
    /// magnetometer's at their stream times.
    pub fn process(
        &mut self,
        frame: &ImuData,
        acc_gyr: &mut Vec<AccGyrSample>,
        mag: &mut Vec<MagSample>,
    ) {
        self.clock.observe(frame);
        let period_s = self.config.period_s();
        for (k, raw) in frame.records.iter().enumerate() {
            let index = frame.first_index.wrapping_add(k as u32);
            let si = acc_gyr_to_si(raw, &self.config);
            self.counts.acc_gyr_samples += 1;
            self.counts.acc_saturated += u64::from(si.acc_saturated);
            self.counts.gyr_saturated += u64::from(si.gyr_saturated);
            let cal = &self.calibration;
            let sample = AccGyrSample {
                index,
                t_s: f64::from(index) * period_s,
                acc_m_s2: cal.acc.apply(si.acc_m_s2),
                gyr_rad_s: cal.gyr.apply(si.gyr_rad_s),
                temp_c: si.temp_c,
                acc_saturated: si.acc_saturated,
                gyr_saturated: si.gyr_saturated,
            };
            self.resample(sample, acc_gyr);
        }
        let cal = &self.calibration;
        for (k, raw) in frame.mags.iter().enumerate() {
            let index = frame.mag_first_index.wrapping_add(k as u32);
            let si = mag_to_si(raw, cal.mag_asa);
            if si.overflow || raw.st1 & RawMag::ST1_DRDY == 0 {
                self.counts.mag_rejected += 1;
                continue;
            }
            self.counts.mag_samples += 1;
            let nominal_s = self.mag_offset_s + f64::from(index) / MAG_RATE_HZ;
            mag.push(MagSample {
                index,
                t_s: self.clock.stream_time_s(nominal_s),
                mag_ut: cal.mag.apply(si.mag_ut),
            });
        }
    }

    /// The stream's slots up to the chip sample `s` (at its stream time), each interpolated between
    /// the previous chip sample and this one. A chip sample after a gap starts afresh at its nearest
    /// slot. An exact clock fills slot `i` with sample `i` unchanged.
    fn resample(&mut self, s: AccGyrSample, out: &mut Vec<AccGyrSample>) {
        let period_s = self.config.period_s();
        let t = self.clock.stream_time_s(s.t_s);
        let previous = self
            .previous
            .replace((t, s))
            .filter(|(t0, p)| p.index.wrapping_add(1) == s.index && t > *t0);
        let next = self.next_slot.unwrap_or(0);
        let Some((t0, p)) = previous else {
            let nearest = (t / period_s).round();
            if !(0.0..=f64::from(u32::MAX)).contains(&nearest) {
                return;
            }
            let slot = nearest as u32;
            if self.next_slot.is_none_or(|n| slot >= n) {
                out.push(AccGyrSample {
                    index: slot,
                    t_s: f64::from(slot) * period_s,
                    ..s
                });
                self.next_slot = Some(slot.wrapping_add(1));
            }
            return;
        };
        let mut slot = next;
        let mut filled = 0;
        while f64::from(slot) * period_s <= t {
            if filled == MAX_SLOTS_PER_SAMPLE {
                // The time line jumped: start again from this sample.
                self.previous = None;
                self.next_slot = None;
                self.resample(s, out);
                return;
            }
            let at = f64::from(slot) * period_s;
            let w = (at - t0) / (t - t0);
            out.push(between(&p, &s, w, slot, at));
            slot = slot.wrapping_add(1);
            filled += 1;
        }
        self.next_slot = Some(slot);
    }
}

/// The sample at fraction `w` of the way from `a` to `b`, in slot `slot` at time `t_s`.
fn between(a: &AccGyrSample, b: &AccGyrSample, w: f64, slot: u32, t_s: f64) -> AccGyrSample {
    let base = AccGyrSample {
        index: slot,
        t_s,
        ..*b
    };
    if w >= 1.0 {
        return base;
    }
    if w <= 0.0 {
        return AccGyrSample {
            index: slot,
            t_s,
            ..*a
        };
    }
    let lerp = |x: f64, y: f64| x * (1.0 - w) + y * w;
    AccGyrSample {
        acc_m_s2: a.acc_m_s2 * (1.0 - w) + b.acc_m_s2 * w,
        gyr_rad_s: a.gyr_rad_s * (1.0 - w) + b.gyr_rad_s * w,
        temp_c: lerp(a.temp_c, b.temp_c),
        acc_saturated: a.acc_saturated || b.acc_saturated,
        gyr_saturated: a.gyr_saturated || b.gyr_saturated,
        ..base
    }
}
