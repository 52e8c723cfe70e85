//! One simulated MPU9250 + AK8963 at register level, as the firmware core sees it over SPI: sensor
//! errors, noise, DLPF, rate divider, int16 quantisation with saturation, the 512-byte FIFO
//! (stop-when-full mode), the 100 Hz magnetometer behind the MPU's I2C master, and the registers that
//! set them (`handmocap_firmware::mpu9250`).
//!
//! The I2C master reads the AK8963's ST1..ST2 into EXT_SENS_DATA_00..07 at every sample (slave 0),
//! which clears the AK8963's DRDY, so exactly one sample after each measurement shows ST1.DRDY; with
//! FIFO_EN's SLV_0 bit those 8 bytes follow the 14 of ACC/TEMP/GYR in each FIFO record (22 bytes, 23
//! records). Single AK8963 accesses (slave 4) complete at once and set I2C_SLV4_DONE.
//!
//! Simplifications of the model: the AK8963 measures every 10 ms of stream time from a per-chip phase
//! (0-9 ms), kept across a strip's power cycle; slave 4 transfers finish at once instead of at the next
//! sample; the low-pass filters start from the first sample when FIFO writes are switched on; the
//! FIFO, once full, takes no further record until FIFO_RST.
//!
//! Datasheet figures used: gyroscope noise 0.01 °/s/√Hz, accelerometer noise 300 µg/√Hz, temperature
//! sensitivity 333.87 LSB/°C with 0 LSB at 21 °C, AK8963 16-bit output at 0.15 µT/LSB with the fuse-ROM
//! sensitivity adjustment `H_adj = H · ((ASA − 128)/256 + 1)` applied by the host.

use std::collections::VecDeque;

use glam::{DMat3, DQuat, DVec3};
use handmocap_firmware::mpu9250::{FIFO_RECORD, ak8963, bits, reg};
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::motion::{GRAVITY_M_S2, SegmentTruth};
use handmocap_protocol::message::FIFO_RECORD_LEN;
use handmocap_protocol::{
    AccRange, Dlpf, GyrRange, ImuCalibration, ImuConfig, RawAccGyr, RawMag, SensorCalibration,
};

/// FIFO capacity in whole records (512 bytes / 22 bytes per record of ACC/TEMP/GYR and MAG).
pub const FIFO_RECORDS: usize = handmocap_firmware::mpu9250::FIFO_RECORDS;
/// AK8963 16-bit sensitivity.
pub const MAG_UT_PER_LSB: f64 = 0.15;

/// How much the chips warm up after power-on, °C (the board's temperature model).
pub const WARM_UP_C: f64 = 3.0;

/// The MPU-9250's sample clock is within ±1 % of nominal over temperature (PS-MPU-9250A-01, clock
/// source PLL): no simulated chip is further off.
pub const CLOCK_BOUND: f64 = 0.01;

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
    /// Gyroscope bias change per °C from the chip's temperature at power-on (30 °C), rad/s/°C.
    pub gyr_bias_per_c: DVec3,
    /// The chip's sample clock: internal samples per millisecond of true time (1: exact), and
    /// where in its period it starts when sampling is switched on (0..1 of a period).
    pub clock_ratio: f64,
    pub clock_phase: f64,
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
            gyr_bias_per_c: DVec3::ZERO,
            clock_ratio: 1.0,
            clock_phase: 0.0,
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
            gyr_bias_per_c: DVec3::ZERO,
            clock_ratio: 1.0,
            clock_phase: 0.0,
        }
    }

    /// The chip of a realism level: cross-axis sensitivity up to the level's (the datasheet's ±2 %
    /// at `harsh`) and a gyroscope bias that drifts as the chip warms up. Draws nothing at `ideal`,
    /// so its chips are those of the simulator before the levels.
    pub fn at_level(
        mut self,
        p: &super::realism::RealismParams,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Self {
        let base = 0.005f64;
        if p.cross_axis > base {
            let extra = (p.cross_axis * p.cross_axis - base * base).sqrt();
            let cross = |rng: &mut Xoshiro256PlusPlus| gain(rng, 0.0, extra) - DMat3::IDENTITY;
            self.gyr_gain += cross(rng);
            self.acc_gain += cross(rng);
        }
        if p.gyr_warmup_dps > 0.0 {
            self.gyr_bias_per_c = normal_vec(rng, p.gyr_warmup_dps.to_radians() / WARM_UP_C);
        }
        self
    }

    /// The chip's sample clock at a level: off nominal by the level's spread, within the
    /// datasheet's ±1 %, from a random phase. Draws nothing from `rng` at `ideal`.
    pub fn with_clock(
        mut self,
        p: &super::realism::RealismParams,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Self {
        if p.chip_clock > 0.0 {
            let off = (normal(rng) * p.chip_clock).clamp(-CLOCK_BOUND, CLOCK_BOUND);
            self.clock_ratio = 1.0 + off;
            self.clock_phase = rng.random_range(0.0..1.0);
        }
        self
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

/// One step of a first-order low-pass filter with coefficient `alpha`, starting from the first input.
fn low_pass(state: &mut Option<DVec3>, input: DVec3, alpha: f64) -> DVec3 {
    let y = match *state {
        Some(y) => y + alpha * (input - y),
        None => input,
    };
    *state = Some(y);
    y
}

/// Samples this chip produced during one tick, for the simulator's own log: up to two of each, as
/// a chip whose clock runs fast takes two samples in some ticks (and a slow one none).
#[derive(Clone, Copy, Debug, Default)]
pub struct TickOutput {
    pub acc_gyr: [Option<(u32, RawAccGyr)>; 2],
    pub mag: [Option<(u32, RawMag)>; 2],
}

/// Puts `s` into the first free slot (a tick takes at most two samples of each).
fn put<T>(slots: &mut [Option<T>; 2], s: T) {
    if let Some(slot) = slots.iter_mut().find(|x| x.is_none()) {
        *slot = Some(s);
    }
}

/// The chip's evolving state.
#[derive(Clone, Debug)]
pub struct ImuChip {
    pub errors: SensorErrors,
    rng: Xoshiro256PlusPlus,
    gyr_bias_rad_s: DVec3,
    acc_lp: Option<DVec3>,
    gyr_lp: Option<DVec3>,
    /// The filtered signals at the previous tick, which the chip's own sample instants fall between.
    prev_lp: Option<(DVec3, DVec3)>,
    /// The chip's own sample count on the stream's tick scale (set to the stream tick when sampling
    /// starts, then one per internal sample) and how far into its next period it is.
    chip_tick: Option<u64>,
    clock_phase: f64,
    /// Supply on (strip connected and its port switched on).
    powered: bool,
    regs: [u8; reg::COUNT],
    /// Records, each with whether it is a sample of the host's rate.
    fifo: VecDeque<([u8; FIFO_RECORD], bool)>,
    /// Bytes of the front record already clocked out through FIFO_R_W.
    fifo_byte: usize,
    /// Overflowed: no record is written until FIFO_RST.
    fifo_blocked: bool,
    /// Samples of the host's rate and magnetometer measurements lost since the FIFO blocked.
    blocked: (u64, u64),
    /// The AK8963 is in continuous measurement mode / fuse ROM access mode.
    ak_running: bool,
    ak_fuse: bool,
    /// I2C slave 0 reads the AK8963's measurement registers at every sample.
    ak_mirrored: bool,
    /// The AK8963's latest measurement (ST1..ST2) and whether it is new (DRDY).
    ak_data: [u8; 8],
    ak_new: bool,
    ext_sens: [u8; 8],
    /// The AK8963 measures on ticks where `(tick + mag_phase) % 10 == 0`.
    mag_phase: u64,
}

impl ImuChip {
    pub fn new(errors: SensorErrors, seed: u64) -> ImuChip {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mag_phase = rng.random_range(0..10);
        let mut chip = ImuChip {
            gyr_bias_rad_s: errors.gyr_bias_rad_s,
            errors,
            rng,
            acc_lp: None,
            gyr_lp: None,
            prev_lp: None,
            chip_tick: None,
            clock_phase: 0.0,
            powered: true,
            regs: [0; reg::COUNT],
            fifo: VecDeque::with_capacity(FIFO_RECORDS),
            fifo_byte: 0,
            fifo_blocked: false,
            blocked: (0, 0),
            ak_running: false,
            ak_fuse: false,
            ak_mirrored: false,
            ak_data: [0; 8],
            ak_new: false,
            ext_sens: [0; 8],
            mag_phase,
        };
        chip.reset();
        chip
    }

    /// Power-on / H_RESET: registers at their reset values, FIFO empty, the AK8963 powered down.
    fn reset(&mut self) {
        self.regs = [0; reg::COUNT];
        self.regs[usize::from(reg::PWR_MGMT_1)] = 0x01;
        self.regs[usize::from(reg::WHO_AM_I)] = bits::MPU9250_ID;
        self.clear_fifo();
        self.ak_running = false;
        self.ak_fuse = false;
        self.ak_mirrored = false;
        self.ak_new = false;
        self.ext_sens = [0; 8];
    }

    fn clear_fifo(&mut self) {
        self.fifo.clear();
        self.fifo_byte = 0;
        self.fifo_blocked = false;
        self.blocked = (0, 0);
    }

    /// Switches the chip's supply; off loses registers, FIFO and the magnetometer's state.
    pub fn set_powered(&mut self, on: bool) {
        if on != self.powered {
            self.powered = on;
            self.reset();
        }
    }

    pub fn powered(&self) -> bool {
        self.powered
    }

    fn reg(&self, r: u8) -> u8 {
        self.regs[usize::from(r)]
    }

    /// The configuration the registers hold now (the chip's own divider).
    pub fn config(&self) -> ImuConfig {
        let field = |r: u8| (self.reg(r) >> 3) & 0x03;
        ImuConfig {
            enabled: self.sampling(),
            rate_divider: self.reg(reg::SMPLRT_DIV),
            dlpf: Dlpf::from_code(self.reg(reg::CONFIG) & 0x07).unwrap_or(Dlpf::Hz184),
            acc_range: AccRange::from_code(field(reg::ACCEL_CONFIG)).unwrap_or(AccRange::G8),
            gyr_range: GyrRange::from_code(field(reg::GYRO_CONFIG)).unwrap_or(GyrRange::Dps2000),
        }
    }

    /// FIFO writes on: the chip samples into its FIFO.
    fn sampling(&self) -> bool {
        self.powered
            && self.reg(reg::FIFO_EN) == bits::FIFO_EN_RECORD
            && self.reg(reg::USER_CTRL) & bits::USER_FIFO_EN != 0
    }

    /// What the FIFO holds and what it could not take since it filled: (host samples, magnetometer
    /// measurements), lost when the power goes.
    pub fn unread(&self) -> (u64, u64) {
        let kept = self.fifo.iter().filter(|(_, kept)| *kept).count() as u64;
        let mags = self
            .fifo
            .iter()
            .filter(|(r, _)| r[FIFO_RECORD_LEN] & ak8963::ST1_DRDY != 0)
            .count() as u64;
        (kept + self.blocked.0, mags + self.blocked.1)
    }

    /// One SPI transaction with this chip's chip select asserted (full duplex, in place).
    pub fn spi(&mut self, buf: &mut [u8]) {
        let Some((&mut first, data)) = buf.split_first_mut() else {
            return;
        };
        if !self.powered {
            // MISO floats low without a powered chip.
            data.fill(0);
            return;
        }
        let addr = first & !bits::READ;
        if first & bits::READ != 0 {
            for (i, b) in data.iter_mut().enumerate() {
                *b = if addr == reg::FIFO_R_W {
                    self.pop_fifo_byte()
                } else {
                    self.read_register(addr.wrapping_add(i as u8))
                };
            }
        } else {
            for (i, &b) in data.iter().enumerate() {
                self.write_register(addr.wrapping_add(i as u8), b);
            }
        }
    }

    fn pop_fifo_byte(&mut self) -> u8 {
        let Some(front) = self.fifo.front() else {
            return 0;
        };
        let b = front.0[self.fifo_byte];
        self.fifo_byte += 1;
        if self.fifo_byte == FIFO_RECORD {
            self.fifo_byte = 0;
            self.fifo.pop_front();
        }
        b
    }

    fn read_register(&mut self, r: u8) -> u8 {
        let fifo_bytes = (self.fifo.len() * FIFO_RECORD - self.fifo_byte) as u16;
        match r {
            reg::INT_STATUS | reg::I2C_MST_STATUS => {
                let v = self.reg(r);
                self.regs[usize::from(r)] = 0;
                v
            }
            reg::FIFO_COUNTH => (fifo_bytes >> 8) as u8,
            0x73 => fifo_bytes as u8,
            r if (reg::EXT_SENS_DATA_00..reg::EXT_SENS_DATA_00 + 8).contains(&r) => {
                self.ext_sens[usize::from(r - reg::EXT_SENS_DATA_00)]
            }
            r => self.regs.get(usize::from(r)).copied().unwrap_or(0),
        }
    }

    fn write_register(&mut self, r: u8, v: u8) {
        if usize::from(r) >= reg::COUNT {
            return;
        }
        let was_sampling = self.sampling();
        match r {
            reg::WHO_AM_I | reg::INT_STATUS | reg::I2C_MST_STATUS | reg::FIFO_COUNTH | 0x73 => {}
            reg::PWR_MGMT_1 if v & bits::H_RESET != 0 => self.reset(),
            reg::USER_CTRL => {
                self.regs[usize::from(r)] = v & !(bits::FIFO_RST | bits::I2C_MST_RST);
                if v & bits::FIFO_RST != 0 {
                    self.clear_fifo();
                }
            }
            reg::I2C_SLV0_CTRL => {
                self.regs[usize::from(r)] = v;
                let addr = self.reg(reg::I2C_SLV0_ADDR);
                self.ak_mirrored = v & bits::SLV_EN != 0
                    && addr == bits::READ | ak8963::I2C_ADDR
                    && self.reg(reg::I2C_SLV0_REG) == ak8963::ST1;
            }
            reg::I2C_SLV4_CTRL => {
                self.regs[usize::from(r)] = v;
                if v & bits::SLV_EN != 0 {
                    self.slave4_transfer();
                }
            }
            _ => self.regs[usize::from(r)] = v,
        }
        if self.sampling() && !was_sampling {
            self.acc_lp = None;
            self.gyr_lp = None;
            self.prev_lp = None;
            self.chip_tick = None;
            self.clock_phase = self.errors.clock_phase;
        }
    }

    /// One I2C slave 4 access to the AK8963 (done at once; I2C_SLV4_DONE tells the firmware).
    fn slave4_transfer(&mut self) {
        let addr = self.reg(reg::I2C_SLV4_ADDR);
        let register = self.reg(reg::I2C_SLV4_REG);
        self.regs[usize::from(reg::I2C_SLV4_CTRL)] &= !bits::SLV_EN;
        if addr & 0x7F != ak8963::I2C_ADDR {
            return;
        }
        if addr & bits::READ != 0 {
            let asa = self.errors.mag_asa;
            self.regs[usize::from(reg::I2C_SLV4_DI)] = match register {
                ak8963::WIA => ak8963::DEVICE_ID,
                r if self.ak_fuse && (ak8963::ASAX..ak8963::ASAX + 3).contains(&r) => {
                    asa[usize::from(r - ak8963::ASAX)]
                }
                _ => 0,
            };
        } else {
            let value = self.reg(reg::I2C_SLV4_DO);
            match register {
                ak8963::CNTL1 => {
                    self.ak_running = value == ak8963::CONTINUOUS_100HZ_16BIT;
                    self.ak_fuse = value == ak8963::FUSE_ROM;
                }
                ak8963::CNTL2 if value & ak8963::SRST != 0 => {
                    self.ak_running = false;
                    self.ak_fuse = false;
                }
                _ => {}
            }
        }
        self.regs[usize::from(reg::I2C_MST_STATUS)] |= bits::I2C_SLV4_DONE;
    }

    /// Advances one 1 kHz tick of stream time: the filters, then each of the chip's own sample
    /// instants that fall in this tick (one at an exact clock; none or two now and then when it runs
    /// slow or fast), each with its signals interpolated between the previous tick and this one.
    /// Nothing while FIFO writes are off. `host_period` is the configured sample period in ticks
    /// (the firmware keeps the records on it), for the simulator's log.
    pub fn tick(
        &mut self,
        tick: u64,
        truth: &SegmentTruth,
        temperature_c: f64,
        host_period: u64,
    ) -> TickOutput {
        let mut out = TickOutput::default();
        if !self.sampling() {
            return out;
        }
        let config = self.config();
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
            + e.gyr_bias_per_c * (temperature_c - 30.0)
            + normal_vec(&mut self.rng, e.gyr_noise_rad_s);
        let alpha = |fc: f64| 1.0 - (-std::f64::consts::TAU * fc * dt).exp();
        let (a_acc, a_gyr) = (
            alpha(config.dlpf.acc_bandwidth_hz()),
            alpha(config.dlpf.gyr_bandwidth_hz()),
        );
        let now = (
            low_pass(&mut self.acc_lp, acc, a_acc),
            low_pass(&mut self.gyr_lp, gyr, a_gyr),
        );
        let before = self.prev_lp.replace(now).unwrap_or(now);
        let ratio = self.errors.clock_ratio;
        let p0 = self.clock_phase;
        let p1 = p0 + ratio;
        let due = p1.floor();
        self.clock_phase = p1 - due;
        let mut chip_tick = *self.chip_tick.get_or_insert(tick);
        for m in 1..=(due as u32) {
            // The instant of this sample within the tick (1: at its end, as with an exact clock).
            let f = (f64::from(m) - p0) / ratio;
            let at = |a: DVec3, b: DVec3| a * (1.0 - f) + b * f;
            let lp = (at(before.0, now.0), at(before.1, now.1));
            self.sample(
                &config,
                chip_tick,
                lp,
                truth,
                temperature_c,
                host_period,
                &mut out,
            );
            chip_tick += 1;
        }
        self.chip_tick = Some(chip_tick);
        out
    }

    /// One of the chip's own sample instants, `chip_tick` on the stream's tick scale: the
    /// magnetometer on its phase, and on the chip's divider a sample: the I2C master's read of the
    /// AK8963 and a FIFO record.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &mut self,
        config: &ImuConfig,
        chip_tick: u64,
        (acc_lp, gyr_lp): (DVec3, DVec3),
        truth: &SegmentTruth,
        temperature_c: f64,
        host_period: u64,
        out: &mut TickOutput,
    ) {
        let div = 1 + u64::from(config.rate_divider);
        let sample = chip_tick.is_multiple_of(div).then(|| {
            let acc_lsb = acc_lp / GRAVITY_M_S2 * config.acc_range.lsb_per_g();
            let gyr_lsb = gyr_lp * 180.0 / std::f64::consts::PI * config.gyr_range.lsb_per_dps();
            RawAccGyr {
                acc: acc_lsb.to_array().map(quantise),
                temp: quantise((temperature_c - 21.0) * 333.87),
                gyr: gyr_lsb.to_array().map(quantise),
            }
        });
        if self.ak_running && (chip_tick + self.mag_phase).is_multiple_of(10) {
            self.measure_mag(chip_tick, truth, out);
        }
        let Some(rec) = sample else {
            return;
        };
        let kept = chip_tick.is_multiple_of(host_period);
        if kept {
            put(&mut out.acc_gyr, ((chip_tick / host_period) as u32, rec));
        }
        // The I2C master's read of ST1..ST2: DRDY once per measurement.
        if self.ak_mirrored {
            self.ext_sens = self.ak_data;
            if !self.ak_new {
                self.ext_sens[0] &= !ak8963::ST1_DRDY;
            }
            self.ak_new = false;
        }
        let mut record = [0u8; FIFO_RECORD];
        record[..FIFO_RECORD_LEN].copy_from_slice(&rec.to_fifo_bytes());
        record[FIFO_RECORD_LEN..].copy_from_slice(&self.ext_sens);
        if self.fifo.len() < FIFO_RECORDS && !self.fifo_blocked {
            self.fifo.push_back((record, kept));
        } else {
            // FIFO_MODE = 1: once full, further samples are not written.
            self.fifo_blocked = true;
            self.regs[usize::from(reg::INT_STATUS)] |= bits::FIFO_OFLOW_INT;
            self.blocked.0 += u64::from(kept);
            self.blocked.1 += u64::from(self.ext_sens[0] & ak8963::ST1_DRDY != 0);
        }
        self.regs[usize::from(reg::INT_STATUS)] |= bits::RAW_RDY_INT;
    }

    /// The AK8963 measures (on the chip's clock): the record the next sample carries.
    fn measure_mag(&mut self, chip_tick: u64, truth: &SegmentTruth, out: &mut TickOutput) {
        let e = &self.errors;
        let sensor_from_segment = e.segment_from_sensor.inverse();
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
        // Measurements before this one since stream tick 0.
        let phase = self.mag_phase;
        let index = ((chip_tick + phase).div_ceil(10) - phase.div_ceil(10)) as u32;
        put(&mut out.mag, (index, rec));
        self.ak_data = rec.to_bytes();
        self.ak_new = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::sim::realism::Realism;

    /// Cross-axis sensitivity and the warm-up drift of the gyroscope bias at each level, over 300
    /// chips: the off-diagonal terms spread by the level's figure (0.5 % as before at `ideal`, 2 %,
    /// the datasheet's bound, at `harsh`), and the bias moves by the level's spread over the 3 °C
    /// warm-up.
    #[test]
    fn chips_get_the_cross_axis_and_warm_up_drift_of_their_level() {
        for level in Realism::ALL {
            let p = level.params();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
            let mut level_rng = Xoshiro256PlusPlus::seed_from_u64(8);
            let (mut cross, mut drift) = (Vec::new(), Vec::new());
            for _ in 0..300 {
                let e = SensorErrors::realistic(&mut rng, DQuat::IDENTITY, 3.0)
                    .at_level(&p, &mut level_rng);
                let m = e.gyr_gain.to_cols_array_2d();
                for (c, col) in m.iter().enumerate() {
                    for (r, v) in col.iter().enumerate() {
                        if r != c {
                            cross.push(*v);
                        }
                    }
                }
                let warm = e.gyr_bias_per_c * WARM_UP_C;
                drift.extend(warm.to_array().map(f64::to_degrees));
            }
            let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
            let (c, d) = (rms(&cross), rms(&drift));
            assert!(
                (c / p.cross_axis - 1.0).abs() < 0.1,
                "{level:?}: cross-axis {c}"
            );
            if p.gyr_warmup_dps == 0.0 {
                assert_eq!(d, 0.0);
            } else {
                assert!(
                    (d / p.gyr_warmup_dps - 1.0).abs() < 0.1,
                    "{level:?}: drift {d} °/s"
                );
            }
        }
    }
}
