//! The simulated base unit's firmware: answers commands, samples every attached chip on the 1 kHz clock,
//! reads FIFOs every 10 ms, frames the data and queues it for USB exactly as the real base unit does.
//!
//! Finite resources are modelled because the faults depend on them: a 16 KiB USB transmit queue of
//! which data frames may fill 12 KiB (the rest is kept for replies and events), back-pressure that
//! stops FIFO reads while the queue is full (so a stalled host overflows the IMU FIFOs), and frames
//! that are thrown away while the USB link is down.

use std::collections::VecDeque;

use glam::DQuat;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::SimConfig;
use super::faults::FaultPlan;
use super::imu_chip::{FIFO_RECORDS, FifoRead, ImuChip, SensorErrors, SensorRealism};
use super::motion::{HandMotion, MagneticDisturbance, SegmentTruth};
use super::scenario::Scenario;
use super::sim_log::SimLog;
use super::truth::{TruthLog, TruthRow};
use handmocap_core::anatomy::{
    Finger, HandModel, PerSegment, Segment, SensorLayout, StripPosition,
};
use handmocap_protocol::frame::{FrameParser, ParsedFrame};
use handmocap_protocol::message::MAX_MAGS_PER_FRAME;
use handmocap_protocol::{
    AckStatus, Command, DeviceEvent, DeviceInfo, DeviceMessage, GapCause, ImuCalibration,
    ImuConfig, ImuData, ImuId, PROTOCOL_VERSION, UnitInfo, UnitSlot,
};

/// The firmware reads every FIFO this often (ticks of 1 ms).
pub const POLL_TICKS: u64 = 10;
const TX_CAPACITY: usize = 16 * 1024;
/// Events the firmware keeps while the link is down.
const EVENT_QUEUE: usize = 64;
/// Data frames the unit queues for the host at most (the rest of its 16 KiB queue is kept for replies
/// and events).
pub const TX_DATA_LIMIT: usize = 12 * 1024;
/// Time a strip needs after power-on before its IMUs sample.
const POWER_UP_TICKS: u64 = 50;
/// The base unit was switched on this long before the simulation's first tick.
const BOOT_OFFSET_US: u64 = 2_345_000;

#[derive(Clone, Copy, Debug)]
struct FrameMeta {
    imu: ImuId,
    acc_gyr: u64,
    mag: u64,
}

#[derive(Debug)]
struct TxFrame {
    bytes: Vec<u8>,
    sent: usize,
    corrupted: bool,
    meta: Option<FrameMeta>,
}

#[derive(Clone, Debug)]
struct SimUnit {
    unit_id: u32,
    /// Strips: the finger the strip is taped to.
    finger: Option<Finger>,
    calibration: Vec<ImuCalibration>,
    /// Physically connected (strip in its connector, forearm sensor in radio range).
    connected: bool,
    /// Powered and initialised, i.e. its IMUs sample.
    running: bool,
    /// Port switched on by the host (strips only).
    power_on: bool,
    power_up_at_tick: Option<u64>,
}

/// The simulated base unit (firmware plus the hand it is strapped to).
#[derive(Debug)]
pub struct SimBaseUnit {
    serial: String,
    units: Vec<Option<SimUnit>>,
    chips: Vec<Option<ImuChip>>,
    segment_of: Vec<Option<Segment>>,
    configs: Vec<ImuConfig>,
    motion: HandMotion,
    faults: FaultPlan,
    streaming: bool,
    ticks_since_boot: u64,
    stream_tick: u64,
    seq: Vec<u16>,
    parser: FrameParser,
    tx: VecDeque<TxFrame>,
    tx_bytes: usize,
    tx_dropped: u32,
    link_up: bool,
    /// Events raised while the link was down, sent first when it is back (the MCU's RAM holds them).
    pending_events: VecDeque<Vec<u8>>,
    log: SimLog,
    truth: Option<TruthLog>,
}

impl SimBaseUnit {
    pub fn new(config: &SimConfig) -> Result<SimBaseUnit, super::SimError> {
        let model =
            HandModel::scaled(config.hand_length_m, config.hand_breadth_m)?.for_side(config.side);
        let layout = SensorLayout::nominal()?;
        let scenario = Scenario::new(config.scenario, config.seed, &model);
        let disturbance = config
            .magnetic_disturbance
            .then(|| MagneticDisturbance::for_duration(config.scenario.natural_duration_s()));
        let motion = HandMotion::new(model, scenario, disturbance, 1e-3);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(config.seed);

        let mut units: Vec<Option<SimUnit>> = vec![None; 7];
        let mut chips: Vec<Option<ImuChip>> = (0..ImuId::COUNT).map(|_| None).collect();
        let mut segment_of = vec![None; ImuId::COUNT];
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
            let mut calibration = Vec::new();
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
                };
                for (_, deg) in config.rotated_sensors.iter().filter(|(i, _)| *i == imu) {
                    errors.segment_from_sensor =
                        DQuat::from_rotation_y(deg.to_radians()) * errors.segment_from_sensor;
                }
                calibration.push(errors.flash_calibration(&mut rng, config.realism));
                let chip_seed =
                    config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ u64::from(imu.raw());
                chips[imu.index()] = Some(ImuChip::new(errors, chip_seed));
                segment_of[imu.index()] = Some(segment);
            }
            let unit_id = match slot {
                UnitSlot::Port(p) => {
                    0x5354_0000 | ((config.seed as u32 & 0xFF) << 8) | u32::from(p)
                }
                UnitSlot::Base => 0xBA5E_0001,
                UnitSlot::Forearm => 0xF0AE_0001,
            };
            units[usize::from(slot.code())] = Some(SimUnit {
                unit_id,
                finger,
                calibration,
                connected: true,
                running: true,
                power_on: true,
                power_up_at_tick: None,
            });
        }
        Ok(SimBaseUnit {
            serial: format!("SIM-{:08X}", config.seed as u32),
            units,
            chips,
            segment_of,
            configs: vec![ImuConfig::default(); ImuId::COUNT],
            motion,
            faults: config.faults.clone(),
            streaming: false,
            ticks_since_boot: 0,
            stream_tick: 0,
            seq: vec![0; ImuId::COUNT],
            parser: FrameParser::new(),
            tx: VecDeque::new(),
            tx_bytes: 0,
            tx_dropped: 0,
            link_up: true,
            pending_events: VecDeque::new(),
            log: SimLog::new(config.keep_raw),
            truth: config.record_truth.then(TruthLog::default),
        })
    }

    pub fn serial(&self) -> &str {
        &self.serial
    }

    pub fn log(&self) -> &SimLog {
        &self.log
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
        self.streaming.then_some(self.stream_tick as f64 * 1e-3)
    }

    pub fn device_time_us(&self) -> u64 {
        BOOT_OFFSET_US + self.ticks_since_boot * 1000
    }

    /// Bytes waiting for the host.
    pub fn tx_pending(&self) -> usize {
        self.tx_bytes
    }

    /// Host-to-device bytes (bulk OUT).
    pub fn receive(&mut self, bytes: &[u8]) {
        self.parser.push(bytes);
        let mut commands = Vec::new();
        while let Some(item) = self.parser.next_frame() {
            if let ParsedFrame::Frame { kind, payload, .. } = item {
                // A command that does not parse is still answered, with its token where there is one.
                let token = payload.first().copied().unwrap_or(0);
                commands.push(Command::parse(kind, payload).map_err(|e| (kind, token, e)));
            }
        }
        for c in commands {
            match c {
                Ok((token, cmd)) => self.handle(token, cmd),
                Err((k, token, e)) => self.reply(DeviceMessage::Ack {
                    token,
                    command: k,
                    status: match e {
                        handmocap_protocol::message::MessageError::UnknownKind(_) => {
                            AckStatus::UnknownCommand
                        }
                        _ => AckStatus::BadArgument,
                    },
                }),
            }
        }
    }

    fn ack(&mut self, token: u8, command: u8, status: AckStatus) {
        self.reply(DeviceMessage::Ack {
            token,
            command,
            status,
        });
    }

    fn unit_info(&self, slot: UnitSlot) -> UnitInfo {
        match &self.units[usize::from(slot.code())] {
            Some(u) if u.connected && u.running => UnitInfo {
                slot,
                present: true,
                unit_id: u.unit_id,
                imus: u.calibration.clone(),
            },
            _ => UnitInfo::absent(slot),
        }
    }

    fn handle(&mut self, token: u8, cmd: Command) {
        let k = cmd.kind();
        match cmd {
            Command::GetInfo => {
                self.reply(DeviceMessage::DeviceInfo {
                    token,
                    info: DeviceInfo {
                        protocol_version: PROTOCOL_VERSION,
                        firmware: [1, 0, 0],
                        hardware_revision: 2,
                        serial: self.serial.clone(),
                        streaming: self.streaming,
                    },
                });
                for slot in UnitSlot::all() {
                    let info = self.unit_info(slot);
                    self.reply(DeviceMessage::UnitInfo { token, info });
                }
            }
            Command::Configure { imu, config } => {
                if self.streaming {
                    return self.ack(token, k, AckStatus::Busy);
                }
                self.configs[imu.index()] = config;
                if let Some(chip) = &mut self.chips[imu.index()] {
                    chip.config = config;
                }
                self.ack(token, k, AckStatus::Ok);
            }
            Command::StartStream => {
                self.ack(token, k, AckStatus::Ok);
                if !self.streaming {
                    self.streaming = true;
                    self.stream_tick = 0;
                    self.motion.restart();
                    for chip in self.chips.iter_mut().flatten() {
                        chip.reset_stream();
                    }
                    self.seq.fill(0);
                    let t_dev_us = self.device_time_us();
                    self.reply(DeviceMessage::Event(DeviceEvent::StreamStarted {
                        t_dev_us,
                    }));
                    // When each magnetometer samples, measured by the firmware from its DRDY line.
                    let timings: Vec<(ImuId, u64)> = ImuId::all()
                        .filter_map(|imu| {
                            Some((imu, self.chips[imu.index()].as_ref()?.mag_first_tick()))
                        })
                        .collect();
                    for (imu, tick) in timings {
                        self.reply(DeviceMessage::Event(DeviceEvent::MagTiming {
                            t_dev_us,
                            imu,
                            offset_us: (tick * 1000) as u32,
                        }));
                    }
                }
            }
            Command::StopStream => {
                self.ack(token, k, AckStatus::Ok);
                if self.streaming {
                    // Send what is still in the FIFOs, then say where every IMU stopped.
                    self.poll_fifos(true);
                    self.streaming = false;
                    let mut next_index = [(0, 0); ImuId::COUNT];
                    for imu in ImuId::all() {
                        let running = self.unit_running(imu.slot());
                        if let (true, Some(chip)) = (running, &self.chips[imu.index()]) {
                            next_index[imu.index()] = chip.next_indices();
                        }
                    }
                    self.flush_tx_overflow();
                    let t_dev_us = self.device_time_us();
                    self.reply(DeviceMessage::Event(DeviceEvent::StreamStopped {
                        t_dev_us,
                        next_index,
                    }));
                }
            }
            Command::SetPortPower { port, on } => {
                let slot = UnitSlot::Port(port);
                let tick = self.stream_tick;
                let Some(unit) = self.units[usize::from(port)].as_mut() else {
                    return self.ack(token, k, AckStatus::NotPresent);
                };
                unit.power_on = on;
                if !on {
                    unit.power_up_at_tick = None;
                }
                let was_running = unit.running;
                if on && !was_running && unit.connected {
                    unit.power_up_at_tick = Some(tick + POWER_UP_TICKS);
                }
                self.ack(token, k, AckStatus::Ok);
                if !on && was_running {
                    self.stop_unit(slot);
                }
            }
            Command::WriteCalibration { slot, imus } => {
                let status = match self.units[usize::from(slot.code())].as_mut() {
                    Some(u) if u.connected && u.calibration.len() == imus.len() => {
                        u.calibration = imus;
                        AckStatus::Ok
                    }
                    Some(u) if u.connected => AckStatus::BadArgument,
                    _ => AckStatus::NotPresent,
                };
                self.ack(token, k, status);
            }
        }
    }

    fn stop_unit(&mut self, slot: UnitSlot) {
        if let Some(u) = self.units[usize::from(slot.code())].as_mut() {
            u.running = false;
            u.power_up_at_tick = None;
        }
        let t_dev_us = self.device_time_us();
        // What is still in the chips never reaches the host; say from where, per IMU.
        let mut next_index = [(0, 0); 3];
        for (k, imu) in slot.imus().into_iter().enumerate() {
            if let Some(chip) = &self.chips[imu.index()] {
                next_index[k] = chip.first_unread();
            }
        }
        let next_index = self.streaming.then_some(next_index);
        self.reply(DeviceMessage::Event(DeviceEvent::UnitUnplugged {
            t_dev_us,
            slot,
            next_index,
        }));
    }

    fn start_unit(&mut self, slot: UnitSlot) {
        let tick = self.stream_tick;
        if let Some(u) = self.units[usize::from(slot.code())].as_mut() {
            u.running = true;
            u.power_up_at_tick = None;
        }
        let mut first_index = [(0, 0); 3];
        for (k, imu) in slot.imus().into_iter().enumerate() {
            let config = self.configs[imu.index()];
            if let Some(chip) = &mut self.chips[imu.index()] {
                chip.config = config;
                let (lost_acc, lost_mag) = chip.resume_at(tick);
                self.log.lost(imu, GapCause::Unplugged, lost_acc, lost_mag);
                first_index[k] = chip.next_indices();
            }
        }
        let t_dev_us = self.device_time_us();
        let first_index = self.streaming.then_some(first_index);
        self.reply(DeviceMessage::Event(DeviceEvent::UnitPlugged {
            t_dev_us,
            slot,
            first_index,
        }));
        let info = self.unit_info(slot);
        self.reply(DeviceMessage::UnitInfo { token: 0, info });
    }

    /// Applies the fault plan's strip connections and pending power-ups for the current stream time.
    fn update_connections(&mut self) {
        let t_s = self.stream_tick as f64 * 1e-3;
        let tick = self.stream_tick;
        for port in 0..UnitSlot::STRIP_PORTS {
            let slot = UnitSlot::Port(port);
            let Some(unit) = self.units[usize::from(port)].as_mut() else {
                continue;
            };
            let unplugged = unit.finger.is_some_and(|f| {
                self.faults
                    .unplug
                    .iter()
                    .any(|(g, w)| *g == f && w.contains(t_s))
            });
            if unplugged && unit.connected {
                unit.connected = false;
                if unit.running {
                    self.stop_unit(slot);
                }
            } else if !unplugged && !unit.connected {
                unit.connected = true;
                if unit.power_on {
                    unit.power_up_at_tick = Some(tick + POWER_UP_TICKS);
                }
            } else if unit.power_up_at_tick == Some(tick) {
                self.start_unit(slot);
            }
        }
    }

    /// One tick (1 ms) of device time.
    pub fn tick(&mut self) {
        self.ticks_since_boot += 1;
        if !self.streaming {
            return;
        }
        self.update_connections();
        let tick = self.stream_tick;
        let t_s = tick as f64 * 1e-3;
        let temperature_c = 30.0 + 3.0 * (1.0 - (-t_s / 600.0).exp());
        let mut truth_cache: PerSegment<Option<SegmentTruth>> = PerSegment::splat(None);
        for imu in ImuId::all() {
            if !self.unit_running(imu.slot()) {
                continue;
            }
            let (Some(chip), Some(segment)) =
                (&mut self.chips[imu.index()], self.segment_of[imu.index()])
            else {
                continue;
            };
            if !self.configs[imu.index()].enabled {
                continue;
            }
            let truth =
                *truth_cache[segment].get_or_insert_with(|| self.motion.segment_truth(segment));
            let out = chip.tick(tick, &truth, temperature_c);
            self.log.produced(imu, tick, out.acc_gyr, out.mag);
            self.log.lost(
                imu,
                GapCause::FifoOverflow,
                u64::from(out.acc_gyr_overflowed),
                u64::from(out.mag_overflowed),
            );
        }
        if let Some(truth) = &mut self.truth
            && tick.is_multiple_of(10)
        {
            truth.rows.push(TruthRow {
                t_s,
                joint_angles_rad: self.motion.pose().joint_angles_rad,
                world_from_segment: *self.motion.world_from_segments(),
            });
        }
        if tick % POLL_TICKS == POLL_TICKS - 1 {
            self.poll_fifos(false);
        }
        self.motion.advance();
        self.stream_tick += 1;
    }

    fn unit_running(&self, slot: UnitSlot) -> bool {
        self.units[usize::from(slot.code())]
            .as_ref()
            .is_some_and(|u| u.connected && u.running)
    }

    /// Reads every FIFO into data frames. `final_read` ignores back-pressure and also sends every
    /// buffered magnetometer sample (stream stop).
    fn poll_fifos(&mut self, final_read: bool) {
        // Start each round at another IMU so back-pressure does not always starve the same ones.
        let first = (self.stream_tick / POLL_TICKS) as usize;
        for k in 0..ImuId::COUNT {
            let Some(imu) = ImuId::new(((first + k) % ImuId::COUNT) as u8) else {
                continue;
            };
            if !self.unit_running(imu.slot()) || !self.configs[imu.index()].enabled {
                continue;
            }
            // Back-pressure: leave the FIFO alone while the queue cannot take a full frame.
            if !final_read && self.tx_bytes + handmocap_protocol::frame::MAX_FRAME > TX_DATA_LIMIT {
                continue;
            }
            loop {
                let t_dev_us = self.device_time_us();
                let Some(chip) = &mut self.chips[imu.index()] else {
                    break;
                };
                let read = chip.read(FIFO_RECORDS, MAX_MAGS_PER_FRAME);
                let more = final_read && chip.mags_buffered() > 0;
                self.send_read(imu, read, t_dev_us);
                if !more {
                    break;
                }
            }
        }
    }

    /// Frames one FIFO read (if it holds anything) and reports its overflows.
    fn send_read(&mut self, imu: ImuId, read: FifoRead, t_dev_us: u64) {
        if !read.records.is_empty() || !read.mags.is_empty() {
            let seq = self.seq[imu.index()];
            self.seq[imu.index()] = seq.wrapping_add(1);
            let meta = FrameMeta {
                imu,
                acc_gyr: read.records.len() as u64,
                mag: read.mags.len() as u64,
            };
            let data = ImuData {
                imu,
                seq,
                t_dev_us,
                first_index: read.first_index,
                records: read.records,
                mag_first_index: read.mag_first_index,
                mags: read.mags,
            };
            self.enqueue(DeviceMessage::ImuData(data), Some(meta));
        }
        for (mag, ovf) in [(false, read.overflow), (true, read.mag_overflow)] {
            if let Some((first_lost_index, lost)) = ovf {
                self.reply(DeviceMessage::Event(DeviceEvent::FifoOverflow {
                    t_dev_us,
                    imu,
                    mag,
                    first_lost_index,
                    lost,
                }));
            }
        }
    }

    fn reply(&mut self, msg: DeviceMessage) {
        self.enqueue(msg, None);
    }

    fn enqueue(&mut self, msg: DeviceMessage, meta: Option<FrameMeta>) {
        if !self.link_up {
            match (meta, &msg) {
                (Some(m), _) => self.log.lost(m.imu, GapCause::LinkLost, m.acc_gyr, m.mag),
                // An event keeps its cause for the host: it waits for the link.
                (None, DeviceMessage::Event(_)) if self.pending_events.len() < EVENT_QUEUE => {
                    let mut bytes = Vec::with_capacity(64);
                    msg.encode(&mut bytes);
                    self.pending_events.push_back(bytes);
                }
                _ => {}
            }
            return;
        }
        let mut bytes = Vec::with_capacity(256);
        msg.encode(&mut bytes);
        let limit = if meta.is_some() {
            TX_DATA_LIMIT
        } else {
            TX_CAPACITY
        };
        if self.tx_bytes + 64 + bytes.len() <= limit {
            self.flush_tx_overflow();
        }
        if self.tx_bytes + bytes.len() > limit {
            self.tx_dropped += 1;
            if let Some(m) = meta {
                self.log
                    .lost(m.imu, GapCause::DeviceTxOverflow, m.acc_gyr, m.mag);
            }
            return;
        }
        self.push_tx(bytes, meta);
    }

    /// Tells the host about frames dropped for a full queue, before anything else is sent.
    fn flush_tx_overflow(&mut self) {
        if self.tx_dropped == 0 || !self.link_up {
            return;
        }
        let mut ev = Vec::new();
        DeviceMessage::Event(DeviceEvent::TxOverflow {
            t_dev_us: self.device_time_us(),
            frames_dropped: self.tx_dropped,
        })
        .encode(&mut ev);
        if self.tx_bytes + ev.len() <= TX_CAPACITY {
            self.tx_dropped = 0;
            self.push_tx(ev, None);
        }
    }

    fn push_tx(&mut self, bytes: Vec<u8>, meta: Option<FrameMeta>) {
        self.tx_bytes += bytes.len();
        self.tx.push_back(TxFrame {
            bytes,
            sent: 0,
            corrupted: false,
            meta,
        });
    }

    /// Moves up to `max` queued bytes onto the bus. `corrupt` may alter each chunk in place and returns
    /// whether it did, so the log knows which frames reached the host damaged.
    pub fn take_tx(
        &mut self,
        max: usize,
        out: &mut Vec<u8>,
        corrupt: &mut dyn FnMut(&mut [u8]) -> bool,
    ) {
        let limit = out.len() + max;
        while out.len() < limit {
            let Some(front) = self.tx.front_mut() else {
                break;
            };
            let n = (limit - out.len()).min(front.bytes.len() - front.sent);
            let start = out.len();
            out.extend_from_slice(&front.bytes[front.sent..front.sent + n]);
            if corrupt(&mut out[start..]) {
                front.corrupted = true;
            }
            front.sent += n;
            if front.sent == front.bytes.len() {
                self.tx_bytes -= front.bytes.len();
                let done = self.tx.pop_front();
                if let Some(TxFrame {
                    meta: Some(m),
                    corrupted,
                    ..
                }) = done
                {
                    if corrupted {
                        self.log.lost(m.imu, GapCause::Corrupted, m.acc_gyr, m.mag);
                    } else {
                        self.log.delivered(m.imu, m.acc_gyr, m.mag);
                    }
                }
            }
        }
    }

    /// The USB link went down: queued frames (and the one half sent) are gone.
    pub fn set_link(&mut self, up: bool) {
        if !up && self.link_up {
            for f in self.tx.drain(..) {
                if let Some(m) = f.meta {
                    self.log.lost(m.imu, GapCause::LinkLost, m.acc_gyr, m.mag);
                }
            }
            self.tx_bytes = 0;
            self.parser = FrameParser::new();
        }
        if up && !self.link_up {
            while let Some(ev) = self.pending_events.pop_front() {
                self.push_tx(ev, None);
            }
        }
        self.link_up = up;
    }

    /// The unit loses power (its USB cable pulled): what its chips and its queue held is lost with the
    /// link, and it forgets the stream, the configuration and its clock, as a real MCU does.
    pub fn power_cut(&mut self) {
        self.set_link(false);
        if self.streaming {
            for imu in ImuId::all() {
                if let Some(chip) = &mut self.chips[imu.index()] {
                    let r = chip.read(usize::MAX, usize::MAX);
                    self.log.lost(
                        imu,
                        GapCause::LinkLost,
                        r.records.len() as u64,
                        r.mags.len() as u64,
                    );
                }
            }
        }
        for chip in self.chips.iter_mut().flatten() {
            chip.config = ImuConfig::default();
        }
        self.configs = vec![ImuConfig::default(); ImuId::COUNT];
        self.streaming = false;
        self.seq.fill(0);
        self.tx_dropped = 0;
        self.pending_events.clear();
        self.ticks_since_boot = 0;
    }

    /// The true (hidden) errors of an IMU's sensors, for tests.
    pub fn true_errors(&self, imu: ImuId) -> Option<&SensorErrors> {
        Some(&self.chips[imu.index()].as_ref()?.errors)
    }

    /// The true mounting of an IMU on its segment (nominal layout times its mounting error), for tests.
    pub fn true_segment_from_sensor(&self, imu: ImuId) -> Option<DQuat> {
        Some(self.chips[imu.index()].as_ref()?.errors.segment_from_sensor)
    }

    /// The true orientation of a sensor, for tests: world_from_segment · segment_from_sensor.
    pub fn true_world_from_sensor(&self, imu: ImuId) -> Option<DQuat> {
        let seg = self.segment_of[imu.index()]?;
        let chip = self.chips[imu.index()].as_ref()?;
        Some(self.motion.world_from_segments()[seg] * chip.errors.segment_from_sensor)
    }
}
