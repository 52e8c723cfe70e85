//! One simulated MPU9250 + AK8963: sensor errors, noise, DLPF, rate divider, int16 quantisation with
//! saturation, the 512-byte FIFO (stop-when-full mode) and the 100 Hz magnetometer.
//!
//! Datasheet figures used: gyroscope noise 0.01 °/s/√Hz, accelerometer noise 300 µg/√Hz, temperature
//! sensitivity 333.87 LSB/°C with 0 LSB at 21 °C, AK8963 16-bit output at 0.15 µT/LSB with the fuse-ROM
//! sensitivity adjustment `H_adj = H · ((ASA − 128)/256 + 1)` applied by the host.

use std::collections::VecDeque;

use glam::{DMat3, DQuat, DVec3};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::motion::{GRAVITY_M_S2, SegmentTruth};
use handmocap_protocol::message::FIFO_RECORD_LEN;
use handmocap_protocol::{ImuCalibration, ImuConfig, RawAccGyr, RawMag, SensorCalibration};

/// FIFO capacity in whole records (512 bytes / 14 bytes per record).
pub const FIFO_RECORDS: usize = 512 / FIFO_RECORD_LEN;
/// Magnetometer samples the MCU buffers per IMU between two FIFO reads.
pub const MAG_BUFFER: usize = 64;
/// AK8963 16-bit sensitivity.
pub const MAG_UT_PER_LSB: f64 = 0.15;

/// How imperfect the simulated sensors are.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SensorRealism {
    /// No noise, bias, gain error or mounting error (quantisation and saturation remain).
    Ideal,
    /// Datasheet-level noise, factory-calibration residuals, bias drift and mounting errors.
    #[default]
    Realistic,
}

/// The true (unknown to the host) errors of one sensor chip and how it sits on its segment.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorErrors {
    /// True mounting: nominal layout times a small rotation.
    pub segment_from_sensor: DQuat,
    /// `measured = gain · true + bias` per sensor, in the MPU's axes.
    pub acc_gain: DMat3,
    pub acc_bias_m_s2: DVec3,
    pub gyr_gain: DMat3,
    pub gyr_bias_rad_s: DVec3,
    pub mag_gain: DMat3,
    pub mag_bias_ut: DVec3,
    pub mag_asa: [u8; 3],
    pub acc_noise_m_s2: f64,
    pub gyr_noise_rad_s: f64,
    pub mag_noise_ut: f64,
    /// Gyroscope bias random walk, rad/s per √s.
    pub gyr_bias_walk: f64,
}

fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    rng.sample(StandardNormal)
}

fn normal_vec(rng: &mut Xoshiro256PlusPlus, sigma: f64) -> DVec3 {
    DVec3::new(normal(rng), normal(rng), normal(rng)) * sigma
}

/// A gain matrix `I + diag(scale) + off-diagonal(misalignment)`.
fn gain(rng: &mut Xoshiro256PlusPlus, scale_sigma: f64, misalignment_sigma: f64) -> DMat3 {
    let mut cols = [DVec3::X, DVec3::Y, DVec3::Z];
    for (c, col) in cols.iter_mut().enumerate() {
        for r in 0..3 {
            let sigma = if r == c {
                scale_sigma
            } else {
                misalignment_sigma
            };
            col[r] += normal(rng) * sigma;
        }
    }
    DMat3::from_cols(cols[0], cols[1], cols[2])
}

fn to_f32_cal(bias: DVec3, matrix: DMat3) -> SensorCalibration {
    let rows = matrix.transpose().to_cols_array_2d();
    SensorCalibration {
        bias: bias.to_array().map(|v| v as f32),
        matrix: rows.map(|r| r.map(|v| v as f32)),
    }
}

impl SensorErrors {
    pub fn ideal(nominal: DQuat) -> SensorErrors {
        SensorErrors {
            segment_from_sensor: nominal,
            acc_gain: DMat3::IDENTITY,
            acc_bias_m_s2: DVec3::ZERO,
            gyr_gain: DMat3::IDENTITY,
            gyr_bias_rad_s: DVec3::ZERO,
            mag_gain: DMat3::IDENTITY,
            mag_bias_ut: DVec3::ZERO,
            mag_asa: [128; 3],
            acc_noise_m_s2: 0.0,
            gyr_noise_rad_s: 0.0,
            mag_noise_ut: 0.0,
            gyr_bias_walk: 0.0,
        }
    }

    /// Errors of a typical chip on a strip: mounting within a few degrees, uncalibrated biases and
    /// gains as the MPU9250 datasheet tolerances allow.
    pub fn realistic(
        rng: &mut Xoshiro256PlusPlus,
        nominal: DQuat,
        mounting_sigma_deg: f64,
    ) -> SensorErrors {
        let axis = normal_vec(rng, 1.0).normalize_or(DVec3::X);
        let angle = normal(rng) * mounting_sigma_deg.to_radians();
        let nd_to_sigma = (500.0f64).sqrt(); // white noise density over the 1 kHz Nyquist band
        SensorErrors {
            segment_from_sensor: (nominal * DQuat::from_axis_angle(axis, angle)).normalize(),
            acc_gain: gain(rng, 0.01, 0.005),
            acc_bias_m_s2: normal_vec(rng, 0.3),
            gyr_gain: gain(rng, 0.01, 0.005),
            gyr_bias_rad_s: normal_vec(rng, 1.5f64.to_radians()),
            mag_gain: gain(rng, 0.03, 0.01),
            mag_bias_ut: normal_vec(rng, 8.0),
            mag_asa: [0; 3].map(|_: u8| rng.random_range(165..=190)),
            acc_noise_m_s2: 300e-6 * GRAVITY_M_S2 * nd_to_sigma,
            gyr_noise_rad_s: 0.01f64.to_radians() * nd_to_sigma,
            mag_noise_ut: 0.3,
            gyr_bias_walk: 0.003f64.to_radians(),
        }
    }

    /// What the strip's factory calibration stores: the inverse of the gains and the biases, each
    /// measured with a realistic residual error (exact for ideal sensors).
    pub fn flash_calibration(
        &self,
        rng: &mut Xoshiro256PlusPlus,
        realism: SensorRealism,
    ) -> ImuCalibration {
        let (gain_res, acc_res, gyr_res, mag_res) = match realism {
            SensorRealism::Ideal => (0.0, 0.0, 0.0, 0.0),
            SensorRealism::Realistic => (0.001, 0.02, 0.3f64.to_radians(), 0.5),
        };
        let mut cal = |g: DMat3, b: DVec3, bias_res: f64| {
            let measured_gain = g * gain(rng, gain_res, gain_res * 0.5);
            to_f32_cal(b + normal_vec(rng, bias_res), measured_gain.inverse())
        };
        ImuCalibration {
            acc: cal(self.acc_gain, self.acc_bias_m_s2, acc_res),
            gyr: cal(self.gyr_gain, self.gyr_bias_rad_s, gyr_res),
            mag: cal(self.mag_gain, self.mag_bias_ut, mag_res),
            mag_asa: self.mag_asa,
        }
    }
}

fn quantise(v: f64) -> i16 {
    let r = v.round();
    if r >= f64::from(i16::MAX) {
        i16::MAX
    } else if r <= f64::from(i16::MIN) {
        i16::MIN
    } else {
        r as i16
    }
}

/// Samples this chip produced during one tick, for the simulator's own log.
#[derive(Clone, Copy, Debug, Default)]
pub struct TickOutput {
    pub acc_gyr: Option<(u32, RawAccGyr)>,
    pub mag: Option<(u32, RawMag)>,
    /// An ACC/GYR sample found the FIFO full.
    pub acc_gyr_overflowed: bool,
    /// A MAG sample found the MCU's buffer full.
    pub mag_overflowed: bool,
}

/// What the firmware gets from one FIFO read.
#[derive(Clone, Debug, Default)]
pub struct FifoRead {
    pub first_index: u32,
    pub records: Vec<RawAccGyr>,
    pub mag_first_index: u32,
    pub mags: Vec<RawMag>,
    /// (first lost index, count) when the FIFO overflowed since the last read.
    pub overflow: Option<(u32, u32)>,
    pub mag_overflow: Option<(u32, u32)>,
}

/// The chip's evolving state.
#[derive(Clone, Debug)]
pub struct ImuChip {
    pub errors: SensorErrors,
    pub config: ImuConfig,
    rng: Xoshiro256PlusPlus,
    gyr_bias_rad_s: DVec3,
    acc_lp: Option<DVec3>,
    gyr_lp: Option<DVec3>,
    fifo: VecDeque<RawAccGyr>,
    fifo_first_index: u32,
    next_index: u32,
    overflow: Option<(u32, u32)>,
    mags: VecDeque<RawMag>,
    mag_first_index: u32,
    next_mag_index: u32,
    mag_overflow: Option<(u32, u32)>,
    /// The AK8963 measures on ticks where `(tick + mag_phase) % 10 == 0`.
    mag_phase: u64,
}

impl ImuChip {
    pub fn new(errors: SensorErrors, seed: u64) -> ImuChip {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mag_phase = rng.random_range(0..10);
        ImuChip {
            gyr_bias_rad_s: errors.gyr_bias_rad_s,
            errors,
            config: ImuConfig::default(),
            rng,
            acc_lp: None,
            gyr_lp: None,
            fifo: VecDeque::with_capacity(FIFO_RECORDS),
            fifo_first_index: 0,
            next_index: 0,
            overflow: None,
            mags: VecDeque::new(),
            mag_first_index: 0,
            next_mag_index: 0,
            mag_overflow: None,
            mag_phase,
        }
    }

    /// Stream start: FIFO reset, sample counters to zero.
    pub fn reset_stream(&mut self) {
        self.resume_at(0);
    }

    /// The chip starts sampling again at stream tick `tick` (after power-up): counters continue from the
    /// sample slot of that tick so indices stay tied to stream time. Returns the numbers of ACC/GYR and
    /// MAG sample slots skipped since the last sample and of samples dropped from the FIFO and buffer.
    pub fn resume_at(&mut self, tick: u64) -> (u64, u64) {
        let div = 1 + u64::from(self.config.rate_divider);
        let acc_slot = tick.div_ceil(div) as u32;
        // Measurements happen at ticks 10k − phase ≥ 0; count those before `tick`.
        let mag_slot = ((tick + self.mag_phase).div_ceil(10) - self.mag_phase.div_ceil(10)) as u32;
        let lost_acc = u64::from(acc_slot.saturating_sub(self.next_index)) + self.fifo.len() as u64;
        let lost_mag =
            u64::from(mag_slot.saturating_sub(self.next_mag_index)) + self.mags.len() as u64;
        self.fifo.clear();
        self.mags.clear();
        self.next_index = acc_slot;
        self.fifo_first_index = acc_slot;
        self.next_mag_index = mag_slot;
        self.mag_first_index = mag_slot;
        self.overflow = None;
        self.mag_overflow = None;
        self.acc_lp = None;
        self.gyr_lp = None;
        (lost_acc, lost_mag)
    }

    /// Advances one 1 kHz tick of stream time: filters, samples on the divider, writes to the FIFO.
    pub fn tick(&mut self, tick: u64, truth: &SegmentTruth, temperature_c: f64) -> TickOutput {
        let e = &self.errors;
        let sensor_from_segment = e.segment_from_sensor.inverse();
        let dt: f64 = 1e-3;
        if e.gyr_bias_walk > 0.0 {
            let walk = normal_vec(&mut self.rng, e.gyr_bias_walk * dt.sqrt());
            self.gyr_bias_rad_s += walk;
        }
        let acc = e.acc_gain * (sensor_from_segment * truth.acc_m_s2)
            + e.acc_bias_m_s2
            + normal_vec(&mut self.rng, e.acc_noise_m_s2);
        let gyr = e.gyr_gain * (sensor_from_segment * truth.gyr_rad_s)
            + self.gyr_bias_rad_s
            + normal_vec(&mut self.rng, e.gyr_noise_rad_s);
        let alpha = |fc: f64| 1.0 - (-std::f64::consts::TAU * fc * dt).exp();
        let (a_acc, a_gyr) = (
            alpha(self.config.dlpf.acc_bandwidth_hz()),
            alpha(self.config.dlpf.gyr_bandwidth_hz()),
        );
        let acc_lp = match self.acc_lp {
            Some(y) => y + a_acc * (acc - y),
            None => acc,
        };
        let gyr_lp = match self.gyr_lp {
            Some(y) => y + a_gyr * (gyr - y),
            None => gyr,
        };
        self.acc_lp = Some(acc_lp);
        self.gyr_lp = Some(gyr_lp);

        let mut out = TickOutput::default();
        let div = 1 + u64::from(self.config.rate_divider);
        if tick.is_multiple_of(div) {
            let acc_lsb = acc_lp / GRAVITY_M_S2 * self.config.acc_range.lsb_per_g();
            let gyr_lsb =
                gyr_lp * 180.0 / std::f64::consts::PI * self.config.gyr_range.lsb_per_dps();
            let rec = RawAccGyr {
                acc: acc_lsb.to_array().map(quantise),
                temp: quantise((temperature_c - 21.0) * 333.87),
                gyr: gyr_lsb.to_array().map(quantise),
            };
            let index = self.next_index;
            self.next_index = self.next_index.wrapping_add(1);
            out.acc_gyr = Some((index, rec));
            if self.fifo.len() < FIFO_RECORDS && self.overflow.is_none() {
                if self.fifo.is_empty() {
                    self.fifo_first_index = index;
                }
                self.fifo.push_back(rec);
            } else {
                // FIFO_MODE = 1: once full, further samples are not written.
                let o = self.overflow.get_or_insert((index, 0));
                o.1 += 1;
                out.acc_gyr_overflowed = true;
            }
        }
        if (tick + self.mag_phase).is_multiple_of(10) {
            let e = &self.errors;
            let m = e.mag_gain * (sensor_from_segment * truth.mag_ut)
                + e.mag_bias_ut
                + normal_vec(&mut self.rng, e.mag_noise_ut);
            // AK8963 axes: x = MPU y, y = MPU x, z = −MPU z; the host multiplies by the ASA factor.
            let ak = DVec3::new(m.y, m.x, -m.z);
            let adj = e.mag_asa.map(|a| (f64::from(a) - 128.0) / 256.0 + 1.0);
            let counts = [ak.x / adj[0], ak.y / adj[1], ak.z / adj[2]].map(|v| v / MAG_UT_PER_LSB);
            let hofl = counts.iter().any(|c| c.abs() > 32760.0);
            let rec = RawMag {
                st1: RawMag::ST1_DRDY,
                raw: counts.map(quantise),
                st2: RawMag::ST2_BITM | if hofl { RawMag::ST2_HOFL } else { 0 },
            };
            let index = self.next_mag_index;
            self.next_mag_index = self.next_mag_index.wrapping_add(1);
            out.mag = Some((index, rec));
            if self.mags.len() < MAG_BUFFER && self.mag_overflow.is_none() {
                if self.mags.is_empty() {
                    self.mag_first_index = index;
                }
                self.mags.push_back(rec);
            } else {
                let o = self.mag_overflow.get_or_insert((index, 0));
                o.1 += 1;
                out.mag_overflowed = true;
            }
        }
        out
    }

    /// Magnetometer samples waiting in the MCU buffer.
    pub fn mags_buffered(&self) -> usize {
        self.mags.len()
    }

    /// Index of the first ACC/GYR and MAG sample still in the chip (the FIFO and the MCU's buffer),
    /// i.e. not yet read by the firmware.
    pub fn first_unread(&self) -> (u32, u32) {
        (
            if self.fifo.is_empty() {
                self.next_index
            } else {
                self.fifo_first_index
            },
            if self.mags.is_empty() {
                self.next_mag_index
            } else {
                self.mag_first_index
            },
        )
    }

    /// Stream time of MAG sample 0, ms: the AK8963 measures every 10 ms on its own phase.
    pub fn mag_first_tick(&self) -> u64 {
        (10 - self.mag_phase % 10) % 10
    }

    /// Index of the next ACC/GYR sample and of the next MAG sample this chip will produce.
    pub fn next_indices(&self) -> (u32, u32) {
        (self.next_index, self.next_mag_index)
    }

    /// The firmware's read: all whole records in the FIFO and the buffered magnetometer samples. An
    /// overflowed FIFO is reset afterwards (FIFO_RST), so sampling continues at the current index.
    pub fn read(&mut self, max_records: usize, max_mags: usize) -> FifoRead {
        let n = self.fifo.len().min(max_records);
        let records: Vec<RawAccGyr> = self.fifo.drain(..n).collect();
        let first_index = self.fifo_first_index;
        self.fifo_first_index = self.fifo_first_index.wrapping_add(n as u32);
        let m = self.mags.len().min(max_mags);
        let mags: Vec<RawMag> = self.mags.drain(..m).collect();
        let mag_first_index = self.mag_first_index;
        self.mag_first_index = self.mag_first_index.wrapping_add(mags.len() as u32);
        let overflow = if self.fifo.is_empty() {
            self.overflow.take()
        } else {
            None
        };
        if let Some((first, lost)) = overflow {
            self.fifo_first_index = first.wrapping_add(lost);
        }
        let mag_overflow = if self.mags.is_empty() {
            self.mag_overflow.take()
        } else {
            None
        };
        if let Some((first, lost)) = mag_overflow {
            self.mag_first_index = first.wrapping_add(lost);
        }
        FifoRead {
            first_index,
            records,
            mag_first_index,
            mags,
            overflow,
            mag_overflow,
        }
    }
}
