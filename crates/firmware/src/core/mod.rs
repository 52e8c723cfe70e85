//! The firmware's logic: commands, units and hot-plug, the 1 kHz service (FIFO reads every
//! [`POLL_TICKS`], each record carrying the magnetometer's bytes), events, and the transmit queue with
//! its loss accounting.

mod commands;
mod imu_state;
mod service;
mod transmit;
mod units;

use handmocap_protocol::frame::{FixedBuffer, FrameParser, MAX_FRAME};
use handmocap_protocol::{ImuCalibrations, ImuConfig, ImuId, UnitSlot};

use crate::hal::{Board, Discard};
use crate::mpu9250::Mpu;
use crate::tx::TxQueue;
use imu_state::Imu;
use transmit::HeldEvent;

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

/// The base unit's firmware on a board `B`.
pub struct Firmware<B: Board> {
    board: B,
    identity: Identity,
    units: [Option<Unit>; 7],
    imus: [Imu; ImuId::COUNT],
    streaming: bool,
    stream_tick: u64,
    /// The unit's clock at stream tick 0 (the first tick after StartStream), stamped by that tick.
    stream_start_us: u64,
    /// The stream has started and its first tick has not yet come (StreamStarted waits for it).
    start_due: bool,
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
            start_due: false,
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
        self.start_due = false;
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

    fn mpu(&mut self, imu: ImuId) -> Mpu<'_, B> {
        Mpu {
            bus: &mut self.board,
            imu,
        }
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
