//! The base unit's firmware core (docs/HARDWARE.md): everything the firmware does that does not depend
//! on a board. `no_std`, no allocator.
//!
//! - [`hal`]: the small traits a board implements (SPI with a chip select per IMU, strip presence and
//!   power, unit flash, a clock, USB bulk IN/OUT, the forearm link, and a probe for loss accounting).
//! - [`mpu9250`]: MPU9250/AK8963 registers and the register sequences (set-up, configuration, FIFO and
//!   magnetometer reads).
//! - [`flash`]: the unit record in each unit's flash (ID and calibration).
//! - [`tx`]: the transmit queue.
//! - [`Firmware`]: commands, units and hot-plug, the 1 kHz service, events, loss accounting.
//!
//! The simulator (`handmocap-session`, `device/sim`) runs this core on register-level chip models; the
//! board crate (`firmware/board-f411`) runs it on an STM32F411.

#![no_std]

mod core;
pub mod flash;
pub mod hal;
pub mod mpu9250;
pub mod tx;

pub use crate::core::{
    EVENT_QUEUE, FIFO_RECORDS, Firmware, Identity, MAG_BUFFER, POLL_TICKS, POWER_UP_TICKS,
    TX_DATA_LIMIT,
};
pub use hal::Board;
pub use tx::TX_CAPACITY;
