//! What the firmware core needs from a board, as small traits of its own. A board crate implements them
//! on its MCU's peripherals; the simulator implements them on register-level chip models. The core holds
//! one value of a type that implements [`Board`] (all of them) and calls nothing else.

use handmocap_protocol::{ImuId, UnitSlot};

/// SPI clock for a transaction: the MPU9250 takes 1 MHz for every register and up to 20 MHz for the
/// sensor, interrupt-status and FIFO registers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpiSpeed {
    /// 1 MHz.
    Register,
    /// 20 MHz.
    Data,
}

impl SpiSpeed {
    pub const fn hz(self) -> u32 {
        match self {
            SpiSpeed::Register => 1_000_000,
            SpiSpeed::Data => 20_000_000,
        }
    }
}

/// SPI to the IMUs, one chip select per IMU: `transfer` asserts the IMU's chip select, clocks `buf` out
/// and replaces it with the bytes clocked in (full duplex), and releases the chip select. An absent chip
/// reads as whatever the bus floats to (the core checks WHO_AM_I). The forearm IMU is reached over its
/// wireless link through the same call ([`ForearmLink`] says whether it is there).
pub trait ImuBus {
    fn transfer(&mut self, imu: ImuId, speed: SpiSpeed, buf: &mut [u8]);
}

/// The strip connectors: a presence line per port and a high-side power switch per port.
pub trait StripPorts {
    /// The port's presence line (pulled to ground by a plugged strip).
    fn present(&mut self, port: u8) -> bool;
    fn set_power(&mut self, port: u8, on: bool);
}

/// Why a flash access failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlashError {
    /// Nothing answered (no strip, or no flash on it).
    NoDevice,
    /// The write did not verify.
    WriteFailed,
}

/// Non-volatile storage of each unit's record ([`crate::flash`]): a strip's SPI flash, the base unit's
/// and the forearm sensor's own. Offsets are within the unit's record area.
pub trait UnitFlash {
    fn flash_read(&mut self, slot: UnitSlot, offset: u32, buf: &mut [u8])
    -> Result<(), FlashError>;
    /// Erases the record area and writes `data` from offset 0.
    fn flash_write(&mut self, slot: UnitSlot, data: &[u8]) -> Result<(), FlashError>;
}

/// Monotonic time since power-on, and waiting (only at start-up and for a strip plugged in while
/// idle: never while streaming).
pub trait Clock {
    fn now_us(&self) -> u64;
    fn delay_us(&mut self, us: u32);
}

/// USB bulk endpoints: IN (device to host) and OUT.
pub trait UsbBulk {
    /// Offers bytes to the IN endpoint; returns how many it took (0 when its buffers are full).
    fn send(&mut self, bytes: &[u8]) -> usize;
    /// Takes bytes the host sent to the OUT endpoint; returns how many were copied into `buf`.
    fn receive(&mut self, buf: &mut [u8]) -> usize;
}

/// The wireless forearm sensor.
pub trait ForearmLink {
    /// Whether the forearm sensor is linked (its IMU then answers on [`ImuBus`]).
    fn linked(&mut self) -> bool;
}

/// Data the core hands over or throws away, for a board that accounts for it (the simulator's log
/// does; a real board may blink an LED or do nothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameMeta {
    pub imu: ImuId,
    pub acc_gyr: u16,
    pub mag: u8,
}

/// Why samples never left the unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Discard {
    /// The transmit queue was full.
    TxFull,
    /// The USB link was down.
    LinkDown,
    /// The IMU's FIFO or the MCU's magnetometer buffer was full (reported with its `FifoOverflow`).
    Overflow,
    /// The unit was unplugged or powered off with samples still in its chips and buffers.
    Unplugged,
}

pub trait Probe {
    /// A frame's last byte went to the IN endpoint (`meta` for data frames).
    fn frame_sent(&mut self, _meta: Option<FrameMeta>) {}
    /// Samples that will never reach the host.
    fn discarded(&mut self, _imu: ImuId, _acc_gyr: u64, _mag: u64, _why: Discard) {}
}

/// Everything a board provides.
pub trait Board: ImuBus + StripPorts + UnitFlash + Clock + UsbBulk + ForearmLink + Probe {}

impl<T: ImuBus + StripPorts + UnitFlash + Clock + UsbBulk + ForearmLink + Probe> Board for T {}
