//! Pure byte-level wire protocol between the PC and the base unit (docs/PROTOCOL.md); never touches USB.
//!
//! Layers, each in its own file: [`frame`] (sync, length, header check, CRC-32, resynchronising parser),
//! [`message`] (typed commands, responses, data frames and events, encoded and parsed), [`decoder`]
//! (the host's streaming decoder that turns received bytes into typed items and reports every
//! discontinuity with the exact number of samples lost per sensor). The simulated base unit encodes
//! with the same code the host decodes with, so both ends share one definition of every byte.

//!
//! `no_std`: nothing here needs an operating system, so the base unit's firmware (`crates/firmware`)
//! links the same definitions. Without the default `alloc` feature the crate needs no allocator
//! either: commands parse into fixed-size values, device messages encode from borrowed parts
//! ([`DeviceMessageRef`]) into any [`frame::Sink`], and [`frame::FrameParser`] runs on a fixed
//! buffer. The host's owned message types and the [`decoder`] need `alloc`. CI builds the crate both
//! ways for `thumbv7em-none-eabihf`. Tests use `std`.

#![cfg_attr(not(test), no_std)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod calibration;
pub mod config;
#[cfg(feature = "alloc")]
pub mod decoder;
pub mod frame;
pub mod imu_id;
pub mod message;

#[cfg(feature = "alloc")]
pub use calibration::UnitInfo;
pub use calibration::{ImuCalibration, SensorCalibration, UnitKind};
pub use config::{AccRange, Dlpf, GyrRange, ImuConfig};
#[cfg(feature = "alloc")]
pub use decoder::{Decoded, Gap, GapCause, RejectReason, Rejected, Sensor, StreamDecoder};
pub use imu_id::{ImuId, ImuLocation, NoSuchSlot, StripPosition, UnitSlot};
pub use message::{
    AckStatus, Command, DeviceEvent, DeviceMessageRef, ImuCalibrations, RawAccGyr, RawMag,
};
#[cfg(feature = "alloc")]
pub use message::{DeviceInfo, DeviceMessage, ImuData};

/// USB vendor ID of the base unit (pid.codes open-source range).
pub const USB_VID: u16 = 0x1209;
/// USB product ID of the base unit (pid.codes test PID until one is allocated).
pub const USB_PID: u16 = 0x0001;
/// The base unit's vendor interface (class 0xFF) and its bulk endpoints, 64-byte packets.
pub const USB_INTERFACE: u8 = 0;
pub const USB_EP_OUT: u8 = 0x01;
pub const USB_EP_IN: u8 = 0x81;
/// Protocol version the host speaks; the device reports its own in [`DeviceInfo`].
pub const PROTOCOL_VERSION: u8 = 1;
