//! Device access: the [`Transport`] trait (bytes to and from a base unit), the simulated base unit, the
//! nusb USB transport, and [`link::Link`], the host side of the protocol (handshake, configuration,
//! streaming, reconnection). Decoding itself lives in `protocol`.

pub mod link;
pub mod sim;
pub mod usb;

use std::time::Duration;

/// A transport failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TransportError {
    /// The link went away (unplugged, reset); `reconnect` may bring it back.
    #[error("device disconnected: {0}")]
    Disconnected(String),
    /// No matching device is there (yet).
    #[error("device not found: {0}")]
    NotFound(String),
    /// USB is not available on this machine at all.
    #[error("USB unavailable: {0}")]
    Unavailable(String),
    #[error("USB I/O error: {0}")]
    Io(String),
}

/// Bytes to and from one base unit. Implementations: [`sim::SimTransport`], [`usb::UsbTransport`].
pub trait Transport: Send + std::fmt::Debug {
    /// A human-readable name, e.g. "simulated base unit SIM-00000001".
    fn describe(&self) -> String;
    /// Sends bytes on bulk OUT.
    fn write(&mut self, bytes: &[u8]) -> Result<(), TransportError>;
    /// Appends bytes from bulk IN to `buf`, waiting at most `timeout`; `Ok(0)` on timeout.
    fn read(&mut self, buf: &mut Vec<u8>, timeout: Duration) -> Result<usize, TransportError>;
    /// After `Disconnected`, one attempt to re-open the same device.
    fn reconnect(&mut self) -> Result<(), TransportError>;
    /// How long to wait between two reconnection attempts.
    fn reconnect_backoff(&self) -> Duration {
        Duration::from_millis(100)
    }
    /// The device's clock, where the transport knows it (the simulator does).
    fn device_time_s(&self) -> Option<f64> {
        None
    }
}

/// What kind of base unit a [`DeviceEntry`] is (`sim` or `usb` in `devices --json`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceKind {
    /// The simulated base unit.
    Sim,
    /// A base unit on USB.
    Usb,
}

impl std::fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(match self {
            DeviceKind::Sim => "sim",
            DeviceKind::Usb => "usb",
        })
    }
}

/// A base unit that can be opened.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct DeviceEntry {
    pub kind: DeviceKind,
    pub serial: String,
    pub description: String,
}

/// What `devices` lists: USB base units (or why there are none) and the simulator.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct DeviceListing {
    pub devices: Vec<DeviceEntry>,
    /// Why USB devices could not be listed, if they could not.
    pub usb_unavailable: Option<String>,
}

/// Lists base units over USB plus the simulated one. Never fails: a machine without USB gets a reason.
pub fn list_devices() -> DeviceListing {
    let mut devices = Vec::new();
    let usb_unavailable = match usb::list_base_units() {
        Ok(found) => {
            devices.extend(found);
            None
        }
        Err(TransportError::Unavailable(reason)) => Some(reason),
        Err(e) => Some(e.to_string()),
    };
    devices.push(DeviceEntry {
        kind: DeviceKind::Sim,
        serial: "SIM".into(),
        description: "simulated base unit (5 strips, forearm sensor, scripted hand motion)".into(),
    });
    DeviceListing {
        devices,
        usb_unavailable,
    }
}

/// Default timeout for one read in the streaming loop.
pub const READ_TIMEOUT: Duration = Duration::from_millis(20);
