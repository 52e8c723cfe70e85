//! The firmware's logic: commands, units and hot-plug, the 1 kHz service (FIFO reads every
//! [`POLL_TICKS`], each record carrying the magnetometer's bytes), events, and the transmit queue with
//! its loss accounting.

use handmocap_protocol::frame::{FixedBuffer, FrameParser, MAX_FRAME, ParsedFrame, SliceSink};
use handmocap_protocol::message::{MAX_MAGS_PER_FRAME, MessageError};
use handmocap_protocol::{
    AckStatus, Command, DeviceEvent, DeviceMessageRef, ImuCalibration, ImuCalibrations, ImuConfig,
    ImuId, PROTOCOL_VERSION, RawMag, UnitSlot,
};

use crate::flash::{MAX_RECORD_LEN, UnitRecord};
use crate::hal::{Board, Discard, FrameMeta};
use crate::mpu9250::{FIFO_RECORD, Mpu};
use crate::tx::{TX_CAPACITY, TxQueue};
use handmocap_protocol::message::{FIFO_RECORD_LEN, MAG_RECORD_LEN};

/// The FIFOs are read every this many ticks (1 ms each).
pub const POLL_TICKS: u64 = 10;
/// Data frames may fill this much of the transmit queue; the rest is kept for replies and events.
pub const TX_DATA_LIMIT: usize = 12 * 1024;
/// Events kept while the link is down.
pub const EVENT_QUEUE: usize = 64;
/// A strip's IMUs are initialised this long after its power comes on.
pub const POWER_UP_TICKS: u64 = 50;
/// Magnetometer samples buffered per IMU between the FIFO read that finds them and the frame that
/// sends them.
pub const MAG_BUFFER: usize = 64;
/// Whole records (ACC/TEMP/GYR and the magnetometer's bytes) the 512-byte FIFO holds.
pub const FIFO_RECORDS: usize = crate::mpu9250::FIFO_RECORDS;
/// Time from power-on or reset until the chips take registers (MPU9250 start-up, at most 100 ms).
const START_UP_US: u32 = 100_000;
/// Longest event frame (StreamStopped: 8 + 1 + 17 × 8 payload bytes).
const MAX_EVENT_FRAME: usize = 160;
const SERIAL_LEN: usize = 16;

/// What the unit says about itself.
#[derive(Clone, Copy, Debug)]
pub struct Identity {
    serial: [u8; SERIAL_LEN],
    serial_len: usize,
    pub firmware: [u8; 3],
    pub hardware_revision: u8,
}

impl Identity {
    /// `serial` is cut to 16 bytes.
    pub fn new(serial: &str, firmware: [u8; 3], hardware_revision: u8) -> Identity {
        let mut s = [0u8; SERIAL_LEN];
        let n = serial.len().min(SERIAL_LEN);
        s[..n].copy_from_slice(&serial.as_bytes()[..n]);
        Identity {
            serial: s,
            serial_len: n,
            firmware,
            hardware_revision,
        }
    }

    pub fn serial(&self) -> &str {
        core::str::from_utf8(&self.serial[..self.serial_len]).unwrap_or("")
    }
}

#[derive(Clone, Copy, Debug)]
struct Unit {
    unit_id: u32,
    imus: ImuCalibrations,
    /// Physically there (presence line, forearm link).
    connected: bool,
    /// Initialised: its IMUs sample.
    running: bool,
    /// Port power as the host set it (strips).
    power_on: bool,
    power_up_at_tick: Option<u64>,
}

/// The firmware's state of one IMU.
#[derive(Clone, Copy, Debug)]
struct Imu {
    config: ImuConfig,
    /// WHO_AM_I and the AK8963 answered at the last initialisation.
    chip: bool,
    seq: u16,
    /// The chip's sample period in ticks, and every how many of its records the configured rate keeps
    /// (`mpu9250::chip_divider`).
    chip_period: u64,
    ratio: u32,
    /// The chip's index of the next FIFO record to be read (one per `chip_period` ticks).
    next_record: u32,
    mags: [RawMag; MAG_BUFFER],
    mag_head: usize,
    mag_len: usize,
    mag_first_index: u32,
    next_mag_index: u32,
    mag_overflow: Option<(u32, u32)>,
    /// A magnetometer measurement's sample tick and index: measurement `k` is in the record of tick
    /// `tick + 10 (k − index)`. Set from the first measurement after a (re)start.
    mag_ref: Option<(u64, u32)>,
}

impl Imu {
    const NEW: Imu = Imu {
        config: ImuConfig {
            enabled: true,
            rate_divider: 0,
            dlpf: handmocap_protocol::Dlpf::Hz184,
            acc_range: handmocap_protocol::AccRange::G8,
            gyr_range: handmocap_protocol::GyrRange::Dps2000,
        },
        chip: false,
        seq: 0,
        chip_period: 1,
        ratio: 1,
        next_record: 0,
        mags: [RawMag {
            st1: 0,
            raw: [0; 3],
            st2: 0,
        }; MAG_BUFFER],
        mag_head: 0,
        mag_len: 0,
        mag_first_index: 0,
        next_mag_index: 0,
        mag_overflow: None,
        mag_ref: None,
    };

    fn set_config(&mut self, config: ImuConfig) {
        self.config = config;
        let (div, ratio) = crate::mpu9250::chip_divider(config.rate_divider);
        self.chip_period = 1 + u64::from(div);
        self.ratio = ratio;
    }

    /// The configured sample index of a chip record index, rounded up (the first kept record at or
    /// after it).
    fn index_of_record(&self, record: u32) -> u32 {
        record.div_ceil(self.ratio)
    }

    /// Chip records taken at stream ticks before `tick`.
    fn records_before(&self, tick: u64) -> u32 {
        tick.div_ceil(self.chip_period) as u32
    }

    /// Index of the next ACC/GYR sample the host gets.
    fn next_index(&self) -> u32 {
        self.index_of_record(self.next_record)
    }

    /// Magnetometer measurements whose records are at stream ticks before `tick`.
    fn mags_before(&self, tick: u64) -> u32 {
        match self.mag_ref {
            Some((t0, j0)) if tick > t0 => j0 + (tick - t0).div_ceil(10) as u32,
            Some((t0, j0)) => j0.saturating_sub(((t0 - tick) / 10) as u32),
            // Not seen yet: counted as if measuring on the tens of milliseconds.
            None => (tick / 10) as u32,
        }
    }

    fn first_unread_mag(&self) -> u32 {
        if self.mag_len == 0 {
            self.next_mag_index
        } else {
            self.mag_first_index
        }
    }

    /// Restarts the indices at stream tick `tick`; returns the ACC/GYR and MAG samples that will never be
    /// read (slots skipped while the unit was away plus what its FIFO and buffer still held).
    fn resume_at(&mut self, tick: u64) -> (u64, u64) {
        let acc_slot = self.index_of_record(self.records_before(tick));
        let mag_slot = self.mags_before(tick);
        let lost_acc = u64::from(acc_slot.saturating_sub(self.next_index()));
        let lost_mag = u64::from(mag_slot.saturating_sub(self.first_unread_mag()));
        self.next_record = acc_slot * self.ratio;
        self.next_mag_index = mag_slot;
        self.mag_first_index = mag_slot;
        self.mag_head = 0;
        self.mag_len = 0;
        self.mag_overflow = None;
        (lost_acc, lost_mag)
    }

    /// A measurement found in the record of stream tick `tick`, into the MCU's buffer (or counted as
    /// lost when it is full).
    /// Returns the magnetometer's timing reference when this measurement set it.
    fn push_mag(&mut self, tick: u64, mag: RawMag) -> Option<(u64, u32)> {
        let index = self.next_mag_index;
        let new_ref = self.mag_ref.is_none().then_some((tick, index));
        self.mag_ref.get_or_insert((tick, index));
        self.next_mag_index = index.wrapping_add(1);
        if self.mag_len < MAG_BUFFER && self.mag_overflow.is_none() {
            if self.mag_len == 0 {
                self.mag_first_index = index;
            }
            self.mags[(self.mag_head + self.mag_len) % MAG_BUFFER] = mag;
            self.mag_len += 1;
        } else {
            self.mag_overflow.get_or_insert((index, 0)).1 += 1;
        }
        new_ref
    }
}

/// What one FIFO read found, held until its frame is sent.
#[derive(Clone, Copy, Debug)]
struct FifoRead {
    t_dev_us: u64,
    first_index: u32,
    records: [u8; FIFO_RECORDS * FIFO_RECORD_LEN],
    n: usize,
    overflow: Option<(u32, u32)>,
}

impl FifoRead {
    const EMPTY: FifoRead = FifoRead {
        t_dev_us: 0,
        first_index: 0,
        records: [0; FIFO_RECORDS * FIFO_RECORD_LEN],
        n: 0,
        overflow: None,
    };
}

/// A queued event while the link is down.
#[derive(Clone, Copy, Debug)]
struct HeldEvent {
    bytes: [u8; MAX_EVENT_FRAME],
    len: usize,
}

/// The base unit's firmware on a board `B`.
pub struct Firmware<B: Board> {
    board: B,
    identity: Identity,
    units: [Option<Unit>; 7],
    imus: [Imu; ImuId::COUNT],
    streaming: bool,
    stream_tick: u64,
    stream_start_us: u64,
    /// The stream's first FIFO read has not yet happened (it reads every FIFO before sending, so the
    /// MagTiming events come first).
    timing_due: bool,
    parser: FrameParser<FixedBuffer<{ 2 * MAX_FRAME }>>,
    tx: TxQueue,
    tx_dropped: u32,
    link_up: bool,
    held: [HeldEvent; EVENT_QUEUE],
    held_first: usize,
    held_len: usize,
}

impl<B: Board> core::fmt::Debug for Firmware<B> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Firmware")
            .field("serial", &self.identity.serial())
            .field("streaming", &self.streaming)
            .field("stream_tick", &self.stream_tick)
            .field("tx_pending", &self.tx.pending())
            .finish_non_exhaustive()
    }
}

/// An owned outcome of parsing one received frame (the parser's borrow ends before handling). Large,
/// and held only for the moment between parsing and handling.
#[allow(clippy::large_enum_variant)]
enum Received {
    Command(u8, Command),
    Bad(u8, u8, MessageError),
}

impl<B: Board> Firmware<B> {
    /// Boots: finds the units, reads their flash records, initialises their IMUs.
    pub fn new(board: B, identity: Identity) -> Firmware<B> {
        let mut fw = Firmware {
            board,
            identity,
            units: [None; 7],
            imus: [Imu::NEW; ImuId::COUNT],
            streaming: false,
            stream_tick: 0,
            stream_start_us: 0,
            timing_due: false,
            parser: FrameParser::with_buffer(),
            tx: TxQueue::default(),
            tx_dropped: 0,
            link_up: true,
            held: [HeldEvent {
                bytes: [0; MAX_EVENT_FRAME],
                len: 0,
            }; EVENT_QUEUE],
            held_first: 0,
            held_len: 0,
        };
        fw.boot();
        fw
    }

    /// Power-on: every state back to its start, strips powered, units found and initialised.
    fn boot(&mut self) {
        // Field by field, in place: the queue and buffers are tens of KiB, too big for an MCU's stack.
        self.units = [None; 7];
        for imu in self.imus.iter_mut() {
            *imu = Imu::NEW;
        }
        self.streaming = false;
        self.stream_tick = 0;
        self.timing_due = false;
        self.parser.reset();
        self.tx.reset();
        self.tx_dropped = 0;
        self.link_up = true;
        self.held_first = 0;
        self.held_len = 0;
        for port in 0..UnitSlot::STRIP_PORTS {
            self.board.set_power(port, true);
        }
        // Supplies up, then every chip reset and given its start-up time.
        self.board.delay_us(START_UP_US);
        for imu in ImuId::all() {
            self.mpu(imu).reset();
        }
        self.board.delay_us(START_UP_US);
        for slot in UnitSlot::all() {
            if self.slot_connected(slot) {
                self.detect(slot);
            }
        }
    }

    pub fn board(&self) -> &B {
        &self.board
    }

    pub fn board_mut(&mut self) -> &mut B {
        &mut self.board
    }

    pub fn identity(&self) -> &Identity {
        &self.identity
    }

    pub fn streaming(&self) -> bool {
        self.streaming
    }

    /// Ticks since the stream started.
    pub fn stream_tick(&self) -> u64 {
        self.stream_tick
    }

    /// Bytes waiting for the host.
    pub fn tx_pending(&self) -> usize {
        self.tx.pending()
    }

    /// The configuration the host set for an IMU.
    pub fn config(&self, imu: ImuId) -> ImuConfig {
        self.imus[imu.index()].config
    }

    fn imu_active(&self, imu: ImuId) -> bool {
        let s = &self.imus[imu.index()];
        self.unit_running(imu.slot()) && s.config.enabled && s.chip
    }

    fn unit_running(&self, slot: UnitSlot) -> bool {
        self.units[usize::from(slot.code())].is_some_and(|u| u.connected && u.running)
    }

    fn slot_connected(&mut self, slot: UnitSlot) -> bool {
        match slot {
            UnitSlot::Port(p) => self.board.present(p),
            UnitSlot::Base => true,
            UnitSlot::Forearm => self.board.linked(),
        }
    }

    /// A unit's record from its flash, if it has a valid one.
    fn read_record(&mut self, slot: UnitSlot) -> Option<UnitRecord> {
        let mut buf = [0xFFu8; MAX_RECORD_LEN];
        self.board.flash_read(slot, 0, &mut buf).ok()?;
        UnitRecord::decode(&buf).ok()
    }

    /// Reads a newly found unit's record and initialises its IMUs (fresh from power-on or reset).
    fn detect(&mut self, slot: UnitSlot) {
        let mut unit = Unit {
            unit_id: 0,
            imus: ImuCalibrations::EMPTY,
            connected: true,
            running: true,
            power_on: true,
            power_up_at_tick: None,
        };
        for imu in slot.imu_ids() {
            self.init_imu(imu);
        }
        self.load_record(slot, &mut unit);
        self.units[usize::from(slot.code())] = Some(unit);
    }

    /// The unit's ID and calibration from its flash. A unit without a valid record still streams, with
    /// ID 0, identity calibration and the magnetometers' own sensitivity adjustment (fuse ROM).
    fn load_record(&mut self, slot: UnitSlot, unit: &mut Unit) {
        if let Some(record) = self.read_record(slot) {
            unit.unit_id = record.unit_id;
            unit.imus = record.imus;
            return;
        }
        unit.unit_id = 0;
        unit.imus = ImuCalibrations::EMPTY;
        for imu in slot.imu_ids() {
            let mut c = ImuCalibration::IDENTITY;
            if self.imus[imu.index()].chip
                && let Some(asa) = self.mpu(imu).ak_sensitivity()
            {
                c.mag_asa = asa;
            }
            unit.imus.push(c);
        }
    }

    /// Initialises an IMU fresh from power-on or reset with the stored configuration.
    fn init_imu(&mut self, imu: ImuId) {
        let config = self.imus[imu.index()].config;
        let mut mpu = self.mpu(imu);
        let ok = mpu.init();
        mpu.configure(&config);
        self.imus[imu.index()].chip = ok;
    }

    fn mpu(&mut self, imu: ImuId) -> Mpu<'_, B> {
        Mpu {
            bus: &mut self.board,
            imu,
        }
    }

    // --- host to device ---

    /// Takes what the host sent to the OUT endpoint and answers every command in it.
    pub fn poll_usb_out(&mut self) {
        let mut buf = [0u8; 64];
        loop {
            let n = self.board.receive(&mut buf);
            if n == 0 {
                return;
            }
            self.receive(&buf[..n]);
        }
    }

    /// Bytes from the host (the OUT endpoint's data).
    pub fn receive(&mut self, bytes: &[u8]) {
        self.parser.push(bytes);
        loop {
            let received = match self.parser.next_frame() {
                None => break,
                Some(ParsedFrame::Skipped { .. }) => continue,
                Some(ParsedFrame::Frame { kind, payload, .. }) => {
                    // A command that does not parse is still answered, with its token where it has one.
                    let token = payload.first().copied().unwrap_or(0);
                    match Command::parse(kind, payload) {
                        Ok((token, cmd)) => Received::Command(token, cmd),
                        Err(e) => Received::Bad(kind, token, e),
                    }
                }
            };
            match received {
                Received::Command(token, cmd) => self.handle(token, cmd),
                Received::Bad(kind, token, e) => self.ack(
                    token,
                    kind,
                    match e {
                        MessageError::UnknownKind(_) => AckStatus::UnknownCommand,
                        _ => AckStatus::BadArgument,
                    },
                ),
            }
        }
    }

    fn ack(&mut self, token: u8, command: u8, status: AckStatus) {
        self.reply(&DeviceMessageRef::Ack {
            token,
            command,
            status,
        });
    }

    fn send_unit_info(&mut self, token: u8, slot: UnitSlot) {
        let unit = self.units[usize::from(slot.code())].filter(|u| u.connected && u.running);
        let msg = match &unit {
            Some(u) => DeviceMessageRef::UnitInfo {
                token,
                slot,
                present: true,
                unit_id: u.unit_id,
                imus: u.imus.as_slice(),
            },
            None => DeviceMessageRef::UnitInfo {
                token,
                slot,
                present: false,
                unit_id: 0,
                imus: &[],
            },
        };
        self.reply(&msg);
    }

    fn handle(&mut self, token: u8, cmd: Command) {
        let k = cmd.kind();
        match cmd {
            Command::GetInfo => {
                if !self.streaming {
                    self.refresh_ports();
                }
                let id = self.identity;
                self.reply(&DeviceMessageRef::DeviceInfo {
                    token,
                    protocol_version: PROTOCOL_VERSION,
                    firmware: id.firmware,
                    hardware_revision: id.hardware_revision,
                    serial: id.serial(),
                    streaming: self.streaming,
                });
                for slot in UnitSlot::all() {
                    self.send_unit_info(token, slot);
                }
            }
            Command::Configure { imu, config } => {
                if self.streaming {
                    return self.ack(token, k, AckStatus::Busy);
                }
                self.imus[imu.index()].set_config(config);
                if self.unit_running(imu.slot()) {
                    self.mpu(imu).configure(&config);
                }
                self.ack(token, k, AckStatus::Ok);
            }
            Command::StartStream => {
                self.ack(token, k, AckStatus::Ok);
                if !self.streaming {
                    self.start_stream();
                }
            }
            Command::StopStream => {
                self.ack(token, k, AckStatus::Ok);
                if self.streaming {
                    self.stop_stream();
                }
            }
            Command::SetPortPower { port, on } => {
                let slot = UnitSlot::Port(port);
                let tick = self.stream_tick;
                let streaming = self.streaming;
                let Some(unit) = self.units[usize::from(port)].as_mut() else {
                    return self.ack(token, k, AckStatus::NotPresent);
                };
                unit.power_on = on;
                if !on {
                    unit.power_up_at_tick = None;
                }
                let was_running = unit.running;
                if on && !was_running && unit.connected {
                    // While idle the power-up completes at the next stream's start.
                    unit.power_up_at_tick = Some(if streaming { tick + POWER_UP_TICKS } else { 0 });
                }
                self.board.set_power(port, on);
                self.ack(token, k, AckStatus::Ok);
                if !on && was_running {
                    self.stop_unit(slot);
                }
            }
            Command::WriteCalibration { slot, imus } => {
                // Erasing and programming flash takes the CPU for up to half a second: not while
                // the FIFOs need reading.
                if self.streaming {
                    return self.ack(token, k, AckStatus::Busy);
                }
                let status = match self.units[usize::from(slot.code())] {
                    Some(u) if u.connected && u.imus.len() == imus.len() => {
                        let record = UnitRecord {
                            unit_id: u.unit_id,
                            imus,
                        };
                        let mut buf = [0u8; MAX_RECORD_LEN];
                        let n = record.encode(&mut buf);
                        match self.board.flash_write(slot, &buf[..n]) {
                            Ok(()) => {
                                if let Some(u) = self.units[usize::from(slot.code())].as_mut() {
                                    u.imus = imus;
                                }
                                AckStatus::Ok
                            }
                            Err(_) => AckStatus::FlashError,
                        }
                    }
                    Some(u) if u.connected => AckStatus::BadArgument,
                    _ => AckStatus::NotPresent,
                };
                self.ack(token, k, status);
            }
        }
    }

    /// Idle: strips plugged in since are found, strips pulled out are no longer reported.
    fn refresh_ports(&mut self) {
        for port in 0..UnitSlot::STRIP_PORTS {
            let slot = UnitSlot::Port(port);
            let present = self.board.present(port);
            match self.units[usize::from(port)].as_mut() {
                None if present => {
                    self.board.set_power(port, true);
                    self.board.delay_us(START_UP_US);
                    self.detect(slot);
                }
                Some(u) if !present => u.connected = false,
                Some(u) if !u.connected => {
                    // Back (perhaps another strip): found again from its record.
                    u.connected = true;
                    if u.power_on {
                        self.board.delay_us(START_UP_US);
                        self.detect(slot);
                    }
                }
                _ => {}
            }
        }
    }

    fn start_stream(&mut self) {
        self.streaming = true;
        self.stream_tick = 0;
        self.stream_start_us = self.board.now_us();
        self.timing_due = true;
        for imu in ImuId::all() {
            let state = &mut self.imus[imu.index()];
            state.seq = 0;
            state.mag_ref = None;
            state.next_record = 0;
            state.resume_at(0);
            if self.imu_active(imu) {
                self.mpu(imu).start();
            }
        }
        let t_dev_us = self.stream_start_us;
        self.event(DeviceEvent::StreamStarted { t_dev_us });
    }

    fn stop_stream(&mut self) {
        // Send what is still in the FIFOs (the chips sampled up to the tick before this one), then say
        // where every IMU stopped.
        self.poll_fifos(true, self.stream_tick);
        for imu in ImuId::all() {
            if self.imu_active(imu) {
                self.mpu(imu).stop();
            }
        }
        self.streaming = false;
        let mut next_index = [(0, 0); ImuId::COUNT];
        for imu in ImuId::all() {
            if self.unit_running(imu.slot()) {
                let s = &self.imus[imu.index()];
                next_index[imu.index()] = (s.next_index(), s.next_mag_index);
            }
        }
        self.flush_tx_overflow();
        let t_dev_us = self.board.now_us();
        self.event(DeviceEvent::StreamStopped {
            t_dev_us,
            next_index,
        });
    }

    fn stop_unit(&mut self, slot: UnitSlot) {
        if let Some(u) = self.units[usize::from(slot.code())].as_mut() {
            u.running = false;
            u.power_up_at_tick = None;
        }
        let t_dev_us = self.board.now_us();
        // What is still in the chips never reaches the host; say from where, per IMU.
        let mut next_index = [(0, 0); 3];
        for (k, imu) in slot.imu_ids().enumerate() {
            let s = &self.imus[imu.index()];
            next_index[k] = (s.next_index(), s.first_unread_mag());
        }
        let next_index = self.streaming.then_some(next_index);
        self.event(DeviceEvent::UnitUnplugged {
            t_dev_us,
            slot,
            next_index,
        });
    }

    /// A strip's power has been on for [`POWER_UP_TICKS`]: its chips are past their power-on reset.
    fn start_unit(&mut self, slot: UnitSlot) {
        let tick = self.stream_tick;
        let mut unit = match self.units[usize::from(slot.code())] {
            Some(u) => u,
            None => return,
        };
        unit.running = true;
        unit.power_up_at_tick = None;
        let mut first_index = [(0, 0); 3];
        for (k, imu) in slot.imu_ids().enumerate() {
            self.init_imu(imu);
            let (lost_acc, lost_mag) = self.imus[imu.index()].resume_at(tick);
            self.board
                .discarded(imu, lost_acc, lost_mag, Discard::Unplugged);
            let s = &self.imus[imu.index()];
            first_index[k] = (s.next_index(), s.next_mag_index);
            if self.streaming && s.config.enabled && s.chip {
                self.mpu(imu).start();
            }
        }
        // The strip in the port may be another one than before.
        self.load_record(slot, &mut unit);
        self.units[usize::from(slot.code())] = Some(unit);
        let t_dev_us = self.board.now_us();
        let first_index = self.streaming.then_some(first_index);
        self.event(DeviceEvent::UnitPlugged {
            t_dev_us,
            slot,
            first_index,
        });
        self.send_unit_info(0, slot);
    }

    // --- the 1 kHz service ---

    /// Start of a tick: strips plugged and unplugged (presence lines) and strips whose power-up time
    /// is over. While idle, new strips are found when the host asks (GetInfo).
    pub fn tick_start(&mut self) {
        if !self.streaming {
            return;
        }
        let tick = self.stream_tick;
        for port in 0..UnitSlot::STRIP_PORTS {
            let slot = UnitSlot::Port(port);
            let present = self.board.present(port);
            let Some(unit) = self.units[usize::from(port)].as_mut() else {
                continue;
            };
            if !present && unit.connected {
                unit.connected = false;
                if unit.running {
                    self.stop_unit(slot);
                }
            } else if present && !unit.connected {
                unit.connected = true;
                if unit.power_on {
                    unit.power_up_at_tick = Some(tick + POWER_UP_TICKS);
                }
            } else if unit.power_up_at_tick.is_some_and(|t| t <= tick) {
                self.start_unit(slot);
            }
        }
    }

    /// End of a tick, after the IMUs sampled: every [`POLL_TICKS`] the FIFO reads (the first of a
    /// stream sends the MagTiming events first). Advances the stream tick.
    pub fn tick_end(&mut self) {
        if !self.streaming {
            return;
        }
        let tick = self.stream_tick;
        if tick % POLL_TICKS == POLL_TICKS - 1 {
            self.poll_fifos(false, tick + 1);
        }
        self.stream_tick += 1;
    }

    /// One tick on a board whose IMUs sample on their own (start and end back to back).
    pub fn tick(&mut self) {
        self.tick_start();
        self.tick_end();
    }

    /// When a magnetometer took MAG sample `index`: the record of stream tick `tick`, so sample 0 at
    /// `tick − 10 × index` ms (sent before the first data frame that carries its samples).
    fn send_mag_timing(&mut self, imu: ImuId, tick: u64, index: u32) {
        let offset_ms = tick.saturating_sub(10 * u64::from(index));
        self.event(DeviceEvent::MagTiming {
            t_dev_us: self.stream_start_us,
            imu,
            offset_us: (offset_ms * 1000) as u32,
        });
    }

    /// Reads every FIFO into data frames; the chips have sampled every tick before `ticks_sampled`.
    /// `final_read` ignores back-pressure and also sends every buffered magnetometer sample (stream
    /// stop).
    fn poll_fifos(&mut self, final_read: bool, ticks_sampled: u64) {
        // Start each round at another IMU so back-pressure does not always starve the same ones.
        let first = (self.stream_tick / POLL_TICKS) as usize;
        let order =
            (0..ImuId::COUNT).filter_map(|k| ImuId::new(((first + k) % ImuId::COUNT) as u8));
        if core::mem::take(&mut self.timing_due) {
            // The stream's first read: every FIFO is read, in IMU order, before any data frame is
            // sent, so the MagTiming events of the magnetometers that have measured come first.
            let mut reads = [FifoRead::EMPTY; ImuId::COUNT];
            for imu in ImuId::all() {
                if self.imu_active(imu) {
                    reads[imu.index()] = self.read_fifo(imu, ticks_sampled);
                }
            }
            for imu in order {
                if self.imu_active(imu) {
                    self.send_read(imu, &reads[imu.index()]);
                }
            }
            return;
        }
        for imu in order {
            if !self.imu_active(imu) {
                continue;
            }
            // Back-pressure: leave the FIFO alone while the queue cannot take a full frame.
            if !final_read && self.tx.pending() + MAX_FRAME > TX_DATA_LIMIT {
                continue;
            }
            loop {
                let read = self.read_fifo(imu, ticks_sampled);
                self.send_read(imu, &read);
                if !(final_read && self.imus[imu.index()].mag_len > 0) {
                    break;
                }
            }
        }
    }

    /// One FIFO read: the records the configured rate keeps, the magnetometer measurements into the
    /// MCU's buffer, and what an overflow lost.
    fn read_fifo(&mut self, imu: ImuId, ticks_sampled: u64) -> FifoRead {
        let mut raw = [0u8; 1 + FIFO_RECORDS * FIFO_RECORD];
        let mut read = FifoRead::EMPTY;
        read.t_dev_us = self.board.now_us();
        let mut mpu = self.mpu(imu);
        let n = (mpu.fifo_count() / FIFO_RECORD).min(FIFO_RECORDS);
        if n > 0 {
            mpu.read_fifo(n, &mut raw);
        }
        // After the read: an overflow that came while reading is caught too.
        let overflowed = mpu.int_status() & crate::mpu9250::bits::FIFO_OFLOW_INT != 0;
        if overflowed {
            mpu.reset_fifo();
        }
        let s = &mut self.imus[imu.index()];
        read.first_index = s.next_index();
        let mut timing = None;
        for rec in raw[1..=n * FIFO_RECORD].chunks_exact(FIFO_RECORD) {
            let record = s.next_record;
            s.next_record = s.next_record.wrapping_add(1);
            if record.is_multiple_of(s.ratio) {
                let at = read.n * FIFO_RECORD_LEN;
                read.records[at..at + FIFO_RECORD_LEN].copy_from_slice(&rec[..FIFO_RECORD_LEN]);
                read.n += 1;
            }
            let mut mag = [0u8; MAG_RECORD_LEN];
            mag.copy_from_slice(&rec[FIFO_RECORD_LEN..]);
            if mag[0] & crate::mpu9250::ak8963::ST1_DRDY != 0 {
                let tick = u64::from(record) * s.chip_period;
                if let Some(r) = s.push_mag(tick, RawMag::from_bytes(&mag)) {
                    timing = Some(r);
                }
            }
        }
        if overflowed {
            // Records were not written from the FIFO's filling to its reset, nor the measurements in
            // them: the chip's sample clock says how many.
            let produced = s.records_before(ticks_sampled);
            if produced > s.next_record {
                let first_lost = s.next_index();
                s.next_record = produced.next_multiple_of(s.ratio);
                let lost = s.next_index() - first_lost;
                if lost > 0 {
                    read.overflow = Some((first_lost, lost));
                }
            }
            let mags = s.mags_before(ticks_sampled);
            if mags > s.next_mag_index {
                let (first, lost) = (s.next_mag_index, mags - s.next_mag_index);
                s.next_mag_index = mags;
                s.mag_overflow.get_or_insert((first, 0)).1 += lost;
            }
        }
        // When this magnetometer's samples were measured, before the frame that carries the first.
        if let Some((tick, index)) = timing {
            self.send_mag_timing(imu, tick, index);
        }
        read
    }

    /// The data frame of one read (if there is anything) and its overflow events.
    fn send_read(&mut self, imu: ImuId, read: &FifoRead) {
        let s = &mut self.imus[imu.index()];
        let mut mags = [RawMag::default(); MAX_MAGS_PER_FRAME];
        let m = s.mag_len.min(MAX_MAGS_PER_FRAME);
        for slot in mags.iter_mut().take(m) {
            *slot = s.mags[s.mag_head];
            s.mag_head = (s.mag_head + 1) % MAG_BUFFER;
        }
        s.mag_len -= m;
        let mag_first_index = s.mag_first_index;
        s.mag_first_index = s.mag_first_index.wrapping_add(m as u32);
        let mag_overflow = if s.mag_len == 0 {
            s.mag_overflow.take()
        } else {
            None
        };
        if let Some((first, lost)) = mag_overflow {
            s.mag_first_index = first.wrapping_add(lost);
        }
        if read.n > 0 || m > 0 {
            let seq = s.seq;
            s.seq = seq.wrapping_add(1);
            let msg = DeviceMessageRef::ImuData {
                imu,
                seq,
                t_dev_us: read.t_dev_us,
                first_index: read.first_index,
                fifo: &read.records[..read.n * FIFO_RECORD_LEN],
                mag_first_index,
                mags: &mags[..m],
            };
            let meta = FrameMeta {
                imu,
                acc_gyr: read.n as u16,
                mag: m as u8,
            };
            self.enqueue(&msg, Some(meta));
        }
        for (mag, ovf) in [(false, read.overflow), (true, mag_overflow)] {
            if let Some((first_lost_index, lost)) = ovf {
                let (acc, mags) = if mag { (0, lost) } else { (lost, 0) };
                self.board
                    .discarded(imu, u64::from(acc), u64::from(mags), Discard::Overflow);
                self.event(DeviceEvent::FifoOverflow {
                    t_dev_us: read.t_dev_us,
                    imu,
                    mag,
                    first_lost_index,
                    lost,
                });
            }
        }
    }

    // --- device to host ---

    fn event(&mut self, e: DeviceEvent) {
        self.reply(&DeviceMessageRef::Event(e));
    }

    fn reply(&mut self, msg: &DeviceMessageRef<'_>) {
        self.enqueue(msg, None);
    }

    fn enqueue(&mut self, msg: &DeviceMessageRef<'_>, meta: Option<FrameMeta>) {
        let mut frame = [0u8; MAX_FRAME];
        let mut sink = SliceSink::new(&mut frame);
        msg.encode(&mut sink);
        if sink.overflowed() {
            // Cannot happen with the protocol's sizes; a frame that did not fit is not sent.
            return;
        }
        let len = sink.len();
        let bytes = &frame[..len];
        if !self.link_up {
            match (meta, msg) {
                (Some(m), _) => self.board.discarded(
                    m.imu,
                    u64::from(m.acc_gyr),
                    u64::from(m.mag),
                    Discard::LinkDown,
                ),
                // An event keeps its cause for the host: it waits for the link.
                (None, DeviceMessageRef::Event(_))
                    if self.held_len < EVENT_QUEUE && len <= MAX_EVENT_FRAME =>
                {
                    let h = &mut self.held[(self.held_first + self.held_len) % EVENT_QUEUE];
                    h.bytes[..len].copy_from_slice(bytes);
                    h.len = len;
                    self.held_len += 1;
                }
                _ => {}
            }
            return;
        }
        let limit = if meta.is_some() {
            TX_DATA_LIMIT
        } else {
            TX_CAPACITY
        };
        if self.tx.pending() + 64 + len <= limit {
            self.flush_tx_overflow();
        }
        if !self.tx.push(bytes, meta, limit) {
            self.tx_dropped += 1;
            if let Some(m) = meta {
                self.board.discarded(
                    m.imu,
                    u64::from(m.acc_gyr),
                    u64::from(m.mag),
                    Discard::TxFull,
                );
            }
        }
    }

    /// Tells the host about frames dropped for a full queue, before anything else is sent.
    fn flush_tx_overflow(&mut self) {
        if self.tx_dropped == 0 || !self.link_up {
            return;
        }
        let mut frame = [0u8; MAX_EVENT_FRAME];
        let mut sink = SliceSink::new(&mut frame);
        DeviceMessageRef::Event(DeviceEvent::TxOverflow {
            t_dev_us: self.board.now_us(),
            frames_dropped: self.tx_dropped,
        })
        .encode(&mut sink);
        let len = sink.len();
        if self.tx.push(&frame[..len], None, TX_CAPACITY) {
            self.tx_dropped = 0;
        }
    }

    /// Moves up to `max` queued bytes to the IN endpoint.
    pub fn pump_usb(&mut self, max: usize) -> usize {
        self.tx.pump(&mut self.board, max)
    }

    /// The USB link went down or came back. Down: queued frames (and the one half sent) are gone, and
    /// a half-received command too. Up: the events kept meanwhile go first.
    pub fn set_link(&mut self, up: bool) {
        if !up && self.link_up {
            self.tx.clear(&mut self.board);
            self.parser.reset();
        }
        if up && !self.link_up {
            while self.held_len > 0 {
                let h = self.held[self.held_first];
                self.held_first = (self.held_first + 1) % EVENT_QUEUE;
                self.held_len -= 1;
                self.tx.push(&h.bytes[..h.len], None, TX_CAPACITY);
            }
        }
        self.link_up = up;
    }

    /// Power was cut and came back: what the MCU buffered and queued is lost with it (the board's
    /// chips lose theirs), and the firmware boots again.
    pub fn power_cycle(&mut self) {
        self.set_link(false);
        if self.streaming {
            for imu in ImuId::all() {
                let s = &self.imus[imu.index()];
                let m = s.mag_len as u64 + s.mag_overflow.map_or(0, |(_, n)| u64::from(n));
                if m > 0 {
                    self.board.discarded(imu, 0, m, Discard::LinkDown);
                }
            }
        }
        self.boot();
        self.link_up = false;
    }
}
