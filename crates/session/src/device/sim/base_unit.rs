//! The simulated base unit: the firmware core (`handmocap-firmware`) running on a simulated board. The
//! board ([`SimBoard`]) implements the core's hardware traits on register-level chip models
//! ([`ImuChip`]), strip presence lines driven by the fault plan, unit flash records and a USB IN
//! endpoint that the simulated bus drains; the hand the unit is strapped to moves the chips.
//!
//! The core's finite resources (a 16 KiB transmit queue of which data frames may fill 12 KiB,
//! back-pressure that stops FIFO reads while the queue is full, frames thrown away while the USB link
//! is down) are the firmware's own; the board's probe turns every sample the core hands over or throws
//! away into the simulator's log, so the log accounts for every sample.

use std::collections::VecDeque;

use glam::DQuat;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::SimConfig;
use super::faults::FaultPlan;
use super::field::MagneticDisturbance;
use super::imu_chip::{ImuChip, SensorErrors, SensorRealism, WARM_UP_C};
use super::motion::{HandMotion, SegmentTruth};
use super::sim_log::SimLog;
use super::truth::{TruthLog, TruthRow};
use handmocap_core::anatomy::{Finger, PerSegment, Segment, SensorLayout, StripPosition};
use handmocap_firmware::flash::{MAX_RECORD_LEN, UnitRecord};
use handmocap_firmware::hal::{
    Clock, Discard, FlashError, ForearmLink, FrameMeta, ImuBus, Probe, SpiSpeed, StripPorts,
    UnitFlash, UsbBulk,
};
use handmocap_firmware::{Firmware, Identity};
use handmocap_protocol::{GapCause, ImuCalibrations, ImuId, UnitSlot};

pub use handmocap_firmware::{POLL_TICKS, TX_DATA_LIMIT};

/// The base unit was switched on this long before the simulation's first tick.
const BOOT_OFFSET_US: u64 = 2_345_000;

/// The simulated hardware under the firmware core.
#[derive(Debug)]
pub struct SimBoard {
    chips: Vec<Option<ImuChip>>,
    /// The finger each port's strip is taped to (`None`: nothing plugged into the port).
    strip_fingers: [Option<Finger>; 5],
    forearm: bool,
    faults: FaultPlan,
    /// Presence lines now (the fault plan at the current stream time).
    connected: [bool; 5],
    port_power: [bool; 5],
    /// Each unit's flash record area (erased: `None`, no flash there).
    flash: [Option<Vec<u8>>; 7],
    ticks_since_boot: u64,
    /// Host-to-device bytes waiting at the OUT endpoint.
    usb_out: VecDeque<u8>,
    /// Device-to-host bytes the bus takes during one transfer, and room left in it.
    bus: Vec<u8>,
    bus_room: usize,
    /// Where in `bus` a frame ended, and what it carried.
    frame_ends: Vec<(usize, Option<FrameMeta>)>,
    log: SimLog,
    /// SPI bytes moved in all transactions, for the work-per-period figures.
    spi_bytes: u64,
    /// The base unit's clock: its microseconds per microsecond of true time (1: exact).
    clock_ratio: f64,
}

impl SimBoard {
    fn chip_powered(&self, imu: ImuId) -> bool {
        match imu.slot() {
            UnitSlot::Port(p) => self.connected[usize::from(p)] && self.port_power[usize::from(p)],
            UnitSlot::Base => true,
            UnitSlot::Forearm => self.forearm,
        }
    }

    fn update_power(&mut self) {
        for imu in ImuId::all() {
            let on = self.chip_powered(imu);
            if let Some(chip) = &mut self.chips[imu.index()] {
                chip.set_powered(on);
            }
        }
    }

    /// Presence lines at stream time `t_s`, from the fault plan's unplug windows.
    fn update_presence(&mut self, t_s: f64) {
        for port in 0..5 {
            self.connected[port] = self.strip_fingers[port].is_some_and(|f| {
                !self
                    .faults
                    .unplug
                    .iter()
                    .any(|(g, w)| *g == f && w.contains(t_s))
            });
        }
        self.update_power();
    }

    pub fn log(&self) -> &SimLog {
        &self.log
    }

    /// SPI bytes the firmware has moved since boot.
    pub fn spi_bytes(&self) -> u64 {
        self.spi_bytes
    }
}

impl ImuBus for SimBoard {
    fn transfer(&mut self, imu: ImuId, _speed: SpiSpeed, buf: &mut [u8]) {
        self.spi_bytes += buf.len() as u64;
        match &mut self.chips[imu.index()] {
            Some(chip) => chip.spi(buf),
            None => buf.iter_mut().skip(1).for_each(|b| *b = 0),
        }
    }
}

impl StripPorts for SimBoard {
    fn present(&mut self, port: u8) -> bool {
        self.connected
            .get(usize::from(port))
            .copied()
            .unwrap_or(false)
    }

    fn set_power(&mut self, port: u8, on: bool) {
        if let Some(p) = self.port_power.get_mut(usize::from(port)) {
            *p = on;
        }
        self.update_power();
    }
}

impl UnitFlash for SimBoard {
    fn flash_read(
        &mut self,
        slot: UnitSlot,
        offset: u32,
        buf: &mut [u8],
    ) -> Result<(), FlashError> {
        let data = self.flash[usize::from(slot.code())]
            .as_ref()
            .ok_or(FlashError::NoDevice)?;
        for (i, b) in buf.iter_mut().enumerate() {
            *b = data.get(offset as usize + i).copied().unwrap_or(0xFF);
        }
        Ok(())
    }

    fn flash_write(&mut self, slot: UnitSlot, data: &[u8]) -> Result<(), FlashError> {
        let area = self.flash[usize::from(slot.code())]
            .as_mut()
            .ok_or(FlashError::NoDevice)?;
        area.clear();
        area.extend_from_slice(data);
        Ok(())
    }
}

impl Clock for SimBoard {
    fn now_us(&self) -> u64 {
        if self.clock_ratio == 1.0 {
            BOOT_OFFSET_US + self.ticks_since_boot * 1000
        } else {
            let us = (self.ticks_since_boot as f64 * 1000.0 * self.clock_ratio).round();
            BOOT_OFFSET_US + us as u64
        }
    }

    /// The simulated chips are ready at once: waiting takes no simulated time.
    fn delay_us(&mut self, _us: u32) {}
}

impl UsbBulk for SimBoard {
    fn send(&mut self, bytes: &[u8]) -> usize {
        let n = bytes.len().min(self.bus_room);
        self.bus.extend_from_slice(&bytes[..n]);
        self.bus_room -= n;
        n
    }

    fn receive(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.usb_out.len());
        for (d, s) in buf.iter_mut().zip(self.usb_out.drain(..n)) {
            *d = s;
        }
        n
    }
}

impl ForearmLink for SimBoard {
    fn linked(&mut self) -> bool {
        self.forearm
    }
}

impl Probe for SimBoard {
    fn frame_sent(&mut self, meta: Option<FrameMeta>) {
        self.frame_ends.push((self.bus.len(), meta));
    }

    fn discarded(&mut self, imu: ImuId, acc_gyr: u64, mag: u64, why: Discard) {
        let cause = match why {
            Discard::TxFull => GapCause::DeviceTxOverflow,
            Discard::LinkDown => GapCause::LinkLost,
            Discard::Overflow => GapCause::FifoOverflow,
            Discard::Unplugged => GapCause::Unplugged,
        };
        self.log.lost(imu, cause, acc_gyr, mag);
    }
}

/// The simulated base unit (firmware core on the simulated board, plus the hand it is strapped to).
#[derive(Debug)]
pub struct SimBaseUnit {
    firmware: Box<Firmware<SimBoard>>,
    segment_of: Vec<Option<Segment>>,
    motion: HandMotion,
    /// A frame partly on the bus had a byte corrupted.
    front_corrupted: bool,
    truth: Option<TruthLog>,
    /// The hand moves on the unit's own clock, streaming or not (`SimConfig::live`).
    live: bool,
}

/// What the factory writes into a unit's flash: its ID and its IMUs' calibration.
fn factory_record(slot: UnitSlot, seed: u64, imus: ImuCalibrations) -> Vec<u8> {
    let unit_id = match slot {
        UnitSlot::Port(p) => 0x5354_0000 | ((seed as u32 & 0xFF) << 8) | u32::from(p),
        UnitSlot::Base => 0xBA5E_0001,
        UnitSlot::Forearm => 0xF0AE_0001,
    };
    let mut record = [0u8; MAX_RECORD_LEN];
    let n = UnitRecord { unit_id, imus }.encode(&mut record);
    record[..n].to_vec()
}

impl SimBaseUnit {
    pub fn new(config: &SimConfig) -> Result<SimBaseUnit, super::SimError> {
        let model = config.model()?;
        let layout = SensorLayout::nominal()?;
        let scenario = config.scenario()?;
        let disturbance = config.magnetic_disturbance.then(|| {
            MagneticDisturbance::for_duration(scenario.duration_s(), config.disturbance_closest_m)
        });
        let motion = HandMotion::of_body(model, config.body()?, scenario, disturbance, 1e-3);
        let level = config.level_params();
        let mut level_rng = Xoshiro256PlusPlus::seed_from_u64(config.seed ^ 0x1E7E_1000);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);
        // Clocks from a stream of their own, so the other draws stay as they were before clocks.
        let mut clock_rng = Xoshiro256PlusPlus::seed_from_u64(config.seed ^ 0xC10C_0000);
        let clock_ratio = 1.0
            + clock_rng.sample::<f64, _>(rand_distr::StandardNormal) * level.unit_clock_ppm * 1e-6;

        let mut chips: Vec<Option<ImuChip>> = (0..ImuId::COUNT).map(|_| None).collect();
        let mut segment_of = vec![None; ImuId::COUNT];
        let mut flash: [Option<Vec<u8>>; 7] = Default::default();
        for slot in UnitSlot::all() {
            let (finger, present) = match slot {
                UnitSlot::Port(p) => {
                    let f = config.strip_fingers.get(usize::from(p)).copied().flatten();
                    (f, f.is_some())
                }
                UnitSlot::Base => (None, true),
                UnitSlot::Forearm => (None, config.forearm),
            };
            if !present {
                continue;
            }
            let mut calibration = ImuCalibrations::EMPTY;
            for (k, imu) in slot.imus().into_iter().enumerate() {
                let segment = match (slot, finger) {
                    (UnitSlot::Base, _) => Segment::Hand,
                    (UnitSlot::Forearm, _) => Segment::Forearm,
                    (UnitSlot::Port(_), Some(f)) => Segment::Digit(f, StripPosition::ALL[k]),
                    (UnitSlot::Port(_), None) => continue,
                };
                let nominal = layout.segment_from_sensor(segment);
                let mut errors = match config.realism {
                    SensorRealism::Ideal => SensorErrors::ideal(nominal),
                    SensorRealism::Realistic => {
                        let sigma = if slot == UnitSlot::Base { 2.0 } else { 3.0 };
                        SensorErrors::realistic(&mut rng, nominal, sigma)
                    }
                }
                .at_level(&level, &mut level_rng)
                .with_clock(&level, &mut clock_rng);
                for (_, deg) in config.rotated_sensors.iter().filter(|(i, _)| *i == imu) {
                    errors.segment_from_sensor =
                        DQuat::from_rotation_y(deg.to_radians()) * errors.segment_from_sensor;
                }
                calibration.push(errors.flash_calibration(&mut rng, config.realism));
                // Magnetised after the factory calibration: the flash does not know.
                for (_, ut) in config.magnetised_sensors.iter().filter(|(i, _)| *i == imu) {
                    errors.mag_bias_ut += glam::DVec3::from_array(*ut);
                }
                let chip_seed =
                    config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ u64::from(imu.raw());
                chips[imu.index()] = Some(ImuChip::new(errors, chip_seed));
                segment_of[imu.index()] = Some(segment);
            }
            flash[usize::from(slot.code())] = Some(factory_record(slot, config.seed, calibration));
        }
        let board = SimBoard {
            chips,
            strip_fingers: config.strip_fingers,
            forearm: config.forearm,
            faults: config.faults.clone(),
            connected: config.strip_fingers.map(|f| f.is_some()),
            port_power: [true; 5],
            flash,
            ticks_since_boot: 0,
            usb_out: VecDeque::new(),
            bus: Vec::new(),
            bus_room: 0,
            frame_ends: Vec::new(),
            log: SimLog::new(config.keep_raw),
            spi_bytes: 0,
            clock_ratio,
        };
        let identity = Identity::new(&format!("SIM-{:08X}", config.seed as u32), [1, 0, 0], 2);
        Ok(SimBaseUnit {
            firmware: Box::new(Firmware::new(board, identity)),
            segment_of,
            motion,
            front_corrupted: false,
            truth: config.record_truth.then(TruthLog::default),
            live: config.live,
        })
    }

    fn board(&self) -> &SimBoard {
        self.firmware.board()
    }

    pub fn serial(&self) -> &str {
        self.firmware.identity().serial()
    }

    pub fn log(&self) -> &SimLog {
        self.board().log()
    }

    /// SPI bytes the firmware core has moved since the unit was made.
    pub fn spi_bytes(&self) -> u64 {
        self.board().spi_bytes()
    }

    pub fn truth(&self) -> Option<&TruthLog> {
        self.truth.as_ref()
    }

    pub fn motion(&self) -> &HandMotion {
        &self.motion
    }

    /// The segment each IMU is on, `None` where no chip is attached.
    pub fn segment_of(&self, imu: ImuId) -> Option<Segment> {
        self.segment_of[imu.index()]
    }

    /// Stream time in seconds, while streaming.
    pub fn stream_time_s(&self) -> Option<f64> {
        self.firmware
            .streaming()
            .then_some(self.firmware.stream_tick() as f64 * 1e-3)
    }

    /// The unit's clock: its microseconds per microsecond of true time.
    pub fn clock_ratio(&self) -> f64 {
        self.firmware.board().clock_ratio
    }

    pub fn device_time_us(&self) -> u64 {
        self.board().now_us()
    }

    /// Bytes waiting for the host.
    pub fn tx_pending(&self) -> usize {
        self.firmware.tx_pending()
    }

    /// Host-to-device bytes (bulk OUT).
    pub fn receive(&mut self, bytes: &[u8]) {
        let was_streaming = self.firmware.streaming();
        self.firmware.board_mut().usb_out.extend(bytes);
        self.firmware.poll_usb_out();
        if self.firmware.streaming() && !was_streaming && !self.live {
            self.motion.restart();
        }
    }

    /// The therapist's instruction to a live simulated patient (`SimConfig::live`); `false` if the
    /// patient does not follow it (a scripted scenario, another movement).
    pub fn instruct(&mut self, instruction: &super::Instruction) -> bool {
        self.live && self.motion.instruct(instruction)
    }

    /// One tick (1 ms) of device time: the firmware's tick start (hot-plug), the chips sample the
    /// moving hand, the firmware's tick end (magnetometer and FIFO reads).
    pub fn tick(&mut self) {
        self.firmware.board_mut().ticks_since_boot += 1;
        if !self.firmware.streaming() {
            // A live patient goes on moving while the host restarts the stream (a new setup).
            if self.live {
                self.motion.advance();
            }
            return;
        }
        let tick = self.firmware.stream_tick();
        let t_s = tick as f64 * 1e-3;
        self.firmware.board_mut().update_presence(t_s);
        self.firmware.tick_start();
        let temperature_c = 30.0 + WARM_UP_C * (1.0 - (-t_s / 600.0).exp());
        let mut truth_cache: PerSegment<Option<SegmentTruth>> = PerSegment::splat(None);
        // The configured sample periods (the chips' log keeps those samples), without allocating.
        let mut periods = [1u64; ImuId::COUNT];
        for imu in ImuId::all() {
            periods[imu.index()] = self.firmware.config(imu).period_ticks();
        }
        let board = self.firmware.board_mut();
        for imu in ImuId::all() {
            let (Some(chip), Some(segment)) =
                (&mut board.chips[imu.index()], self.segment_of[imu.index()])
            else {
                continue;
            };
            if !chip.powered() {
                continue;
            }
            let motion = &self.motion;
            let truth = *truth_cache[segment].get_or_insert_with(|| motion.segment_truth(segment));
            let out = chip.tick(tick, &truth, temperature_c, periods[imu.index()]);
            for (acc_gyr, mag) in out.acc_gyr.into_iter().zip(out.mag) {
                board.log.produced(imu, tick, acc_gyr, mag);
            }
        }
        if let Some(truth) = &mut self.truth
            && tick.is_multiple_of(10)
        {
            truth.rows.push(TruthRow {
                t_s,
                joint_angles_rad: self.motion.pose().joint_angles_rad,
                world_from_segment: *self.motion.world_from_segments(),
                world_from_carrier: *self.motion.world_from_carriers(),
                fingertips_m: self.motion.fingertips_m(),
            });
        }
        self.firmware.tick_end();
        self.motion.advance();
    }

    /// Moves up to `max` queued bytes onto the bus. `corrupt` may alter each frame's bytes in place and
    /// returns whether it did, so the log knows which frames reached the host damaged.
    pub fn take_tx(
        &mut self,
        max: usize,
        out: &mut Vec<u8>,
        corrupt: &mut dyn FnMut(&mut [u8]) -> bool,
    ) {
        let board = self.firmware.board_mut();
        board.bus.clear();
        board.frame_ends.clear();
        board.bus_room = max;
        self.firmware.pump_usb(max);
        let board = self.firmware.board_mut();
        let mut at = 0;
        for &(end, meta) in &board.frame_ends {
            if corrupt(&mut board.bus[at..end]) {
                self.front_corrupted = true;
            }
            if let Some(m) = meta {
                let (acc, mag) = (u64::from(m.acc_gyr), u64::from(m.mag));
                if self.front_corrupted {
                    board.log.lost(m.imu, GapCause::Corrupted, acc, mag);
                } else {
                    board.log.delivered(m.imu, acc, mag);
                }
            }
            self.front_corrupted = false;
            at = end;
        }
        let len = board.bus.len();
        if at < len && corrupt(&mut board.bus[at..len]) {
            self.front_corrupted = true;
        }
        out.extend_from_slice(&board.bus);
    }

    /// The USB link went down (queued frames, and the one half sent, are gone) or came back.
    pub fn set_link(&mut self, up: bool) {
        if !up {
            self.front_corrupted = false;
        }
        self.firmware.set_link(up);
    }

    /// The unit loses power (its USB cable pulled): what its chips, its buffers and its queue held is
    /// lost with the link, and the firmware boots again (configuration, stream and clock forgotten).
    pub fn power_cut(&mut self) {
        let streaming = self.firmware.streaming();
        let board = self.firmware.board_mut();
        if streaming {
            for imu in ImuId::all() {
                if let Some(chip) = &board.chips[imu.index()] {
                    let (acc, mag) = chip.unread();
                    board.log.lost(imu, GapCause::LinkLost, acc, mag);
                }
            }
        }
        for chip in board.chips.iter_mut().flatten() {
            chip.set_powered(false);
        }
        board.ticks_since_boot = 0;
        board.usb_out.clear();
        self.front_corrupted = false;
        self.firmware.power_cycle();
    }

    /// The true (hidden) errors of an IMU's sensors, for tests.
    pub fn true_errors(&self, imu: ImuId) -> Option<&SensorErrors> {
        Some(&self.board().chips[imu.index()].as_ref()?.errors)
    }

    /// The true mounting of an IMU on its segment (nominal layout times its mounting error), for tests.
    pub fn true_segment_from_sensor(&self, imu: ImuId) -> Option<DQuat> {
        Some(self.true_errors(imu)?.segment_from_sensor)
    }

    /// The true orientation of a sensor, for tests: where its carrier is (the bone moved by the
    /// skin) times its mounting on the carrier.
    pub fn true_world_from_sensor(&self, imu: ImuId) -> Option<DQuat> {
        let seg = self.segment_of[imu.index()]?;
        Some(self.motion.world_from_carriers()[seg] * self.true_segment_from_sensor(imu)?)
    }
}
