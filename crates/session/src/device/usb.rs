//! The real base unit over USB (nusb): find it by VID/PID, claim interface 0, keep several bulk IN
//! transfers queued, and re-open the same unit (by serial number) after it was unplugged.
//!
//! Kept thin on purpose: everything protocol-related is above the [`Transport`] trait and is tested with
//! the simulator. Re-plug is detected by re-enumerating on each `reconnect` attempt (the link retries
//! every few hundred milliseconds), which needs no async runtime and works the same on every platform.

use std::time::Duration;

use nusb::MaybeFuture;
use nusb::transfer::{Bulk, In, Out, TransferError};

use super::{DeviceEntry, Transport, TransportError};
use handmocap_protocol::{USB_PID, USB_VID};

/// Bulk OUT endpoint address of the base unit's vendor interface.
pub const EP_OUT: u8 = handmocap_protocol::USB_EP_OUT;
/// Bulk IN endpoint address.
pub const EP_IN: u8 = handmocap_protocol::USB_EP_IN;
/// Bytes per queued IN transfer (a multiple of the 64-byte full-speed packet size).
pub(crate) const IN_TRANSFER_LEN: usize = 4096;
/// IN transfers kept queued so the host never leaves the bus idle while it processes data. Together
/// they hold 128 KiB: at the full rate of 17 IMUs at 1 kHz (about 240 KB/s) the unit keeps sending for
/// about half a second while the host does not read, before its own 16 KiB queue and then the chips'
/// FIFOs fill. The simulator's transport models the same buffers.
pub(crate) const IN_TRANSFERS: usize = 32;
const WRITE_TIMEOUT: Duration = Duration::from_millis(500);

fn usb_unavailable_reason() -> Option<String> {
    #[cfg(target_os = "linux")]
    {
        if !std::path::Path::new("/sys/bus/usb").exists() {
            return Some("this machine has no USB subsystem (/sys/bus/usb is missing)".into());
        }
    }
    None
}

fn map_transfer_error(e: TransferError) -> TransportError {
    match e {
        TransferError::Disconnected => TransportError::Disconnected("base unit unplugged".into()),
        other => TransportError::Io(format!("bulk transfer failed: {other}")),
    }
}

fn map_error(what: &str, e: nusb::Error) -> TransportError {
    let e_kind = e.kind();
    let e = crate::words::chain_words(std::iter::once(&e as &(dyn std::error::Error + 'static)));
    match e_kind {
        nusb::ErrorKind::Disconnected => TransportError::Disconnected(format!("{what}: {e}")),
        nusb::ErrorKind::NotFound => TransportError::NotFound(format!("{what}: {e}")),
        nusb::ErrorKind::PermissionDenied => TransportError::Io(format!(
            "{what}: permission denied: this user may not open the base unit; install the udev \
             rule (docs/HARDWARE.md, Access without root) and plug the unit in again"
        )),
        nusb::ErrorKind::Busy => TransportError::Io(format!(
            "{what}: another program has the base unit open; close it and connect again"
        )),
        _ => TransportError::Io(format!("{what}: {e}")),
    }
}

/// Base units currently enumerated, or why USB cannot be used here.
pub fn list_base_units() -> Result<Vec<DeviceEntry>, TransportError> {
    if let Some(reason) = usb_unavailable_reason() {
        return Err(TransportError::Unavailable(reason));
    }
    let devices = nusb::list_devices()
        .wait()
        .map_err(|e| TransportError::Unavailable(format!("cannot enumerate USB devices: {e}")))?;
    Ok(devices
        .filter(|d| d.vendor_id() == USB_VID && d.product_id() == USB_PID)
        .map(|d| DeviceEntry {
            kind: super::DeviceKind::Usb,
            serial: d.serial_number().unwrap_or("(no serial)").to_owned(),
            description: format!(
                "{} on bus {} ({:04x}:{:04x})",
                d.product_string().unwrap_or("handmocap base unit"),
                d.bus_id(),
                d.vendor_id(),
                d.product_id()
            ),
        })
        .collect())
}

struct Connection {
    serial: String,
    ep_in: nusb::Endpoint<Bulk, In>,
    ep_out: nusb::Endpoint<Bulk, Out>,
}

impl std::fmt::Debug for Connection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Connection")
            .field("serial", &self.serial)
            .finish_non_exhaustive()
    }
}

/// A base unit on USB.
#[derive(Debug)]
pub struct UsbTransport {
    /// The unit to (re)open; `None` takes the first one found and then sticks to its serial.
    wanted_serial: Option<String>,
    conn: Option<Connection>,
}

impl UsbTransport {
    /// Opens the base unit with this serial number, or the first one found.
    pub fn open(serial: Option<&str>) -> Result<UsbTransport, TransportError> {
        let mut t = UsbTransport {
            wanted_serial: serial.map(str::to_owned),
            conn: None,
        };
        t.connect()?;
        Ok(t)
    }

    fn connect(&mut self) -> Result<(), TransportError> {
        if let Some(reason) = usb_unavailable_reason() {
            return Err(TransportError::Unavailable(reason));
        }
        let info = nusb::list_devices()
            .wait()
            .map_err(|e| map_error("enumerating USB devices", e))?
            .find(|d| {
                d.vendor_id() == USB_VID
                    && d.product_id() == USB_PID
                    && self
                        .wanted_serial
                        .as_deref()
                        .is_none_or(|s| d.serial_number() == Some(s))
            })
            .ok_or_else(|| {
                TransportError::NotFound(match &self.wanted_serial {
                    Some(s) => {
                        format!("no base unit with serial {s} ({USB_VID:04x}:{USB_PID:04x})")
                    }
                    None => format!("no base unit ({USB_VID:04x}:{USB_PID:04x}) is plugged in"),
                })
            })?;
        let serial = info.serial_number().unwrap_or("").to_owned();
        let device = info
            .open()
            .wait()
            .map_err(|e| map_error("opening the base unit", e))?;
        let interface = device
            .claim_interface(handmocap_protocol::USB_INTERFACE)
            .wait()
            .map_err(|e| map_error("claiming interface 0", e))?;
        let mut ep_in = interface
            .endpoint::<Bulk, In>(EP_IN)
            .map_err(|e| map_error("opening bulk IN endpoint 0x81", e))?;
        let ep_out = interface
            .endpoint::<Bulk, Out>(EP_OUT)
            .map_err(|e| map_error("opening bulk OUT endpoint 0x01", e))?;
        while ep_in.pending() < IN_TRANSFERS {
            let buf = ep_in.allocate(IN_TRANSFER_LEN);
            ep_in.submit(buf);
        }
        if self.wanted_serial.is_none() && !serial.is_empty() {
            self.wanted_serial = Some(serial.clone());
        }
        self.conn = Some(Connection {
            serial,
            ep_in,
            ep_out,
        });
        Ok(())
    }

    fn lost(&mut self, e: TransportError) -> TransportError {
        if matches!(e, TransportError::Disconnected(_)) {
            self.conn = None;
        }
        e
    }
}

impl Transport for UsbTransport {
    fn describe(&self) -> String {
        match &self.conn {
            Some(c) => format!("base unit {} (USB)", c.serial),
            None => "base unit (USB, disconnected)".into(),
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let Some(conn) = self.conn.as_mut() else {
            return Err(TransportError::Disconnected(
                "base unit not connected".into(),
            ));
        };
        let mut buf = nusb::transfer::Buffer::new(bytes.len());
        buf.extend_from_slice(bytes);
        conn.ep_out.submit(buf);
        let result = match conn.ep_out.wait_next_complete(WRITE_TIMEOUT) {
            Some(c) => c.status.map_err(map_transfer_error),
            None => {
                conn.ep_out.cancel_all();
                let _ = conn.ep_out.wait_next_complete(Duration::from_millis(100));
                Err(TransportError::Io("bulk OUT timed out after 500 ms".into()))
            }
        };
        result.map_err(|e| self.lost(e))
    }

    fn read(&mut self, buf: &mut Vec<u8>, timeout: Duration) -> Result<usize, TransportError> {
        let Some(conn) = self.conn.as_mut() else {
            return Err(TransportError::Disconnected(
                "base unit not connected".into(),
            ));
        };
        let Some(c) = conn.ep_in.wait_next_complete(timeout) else {
            return Ok(0);
        };
        let n = c.actual_len.min(c.buffer.len());
        buf.extend_from_slice(&c.buffer[..n]);
        let status = c.status;
        let mut again = c.buffer;
        again.clear();
        match status {
            Ok(()) => {
                conn.ep_in.submit(again);
                Ok(n)
            }
            Err(TransferError::Disconnected) => {
                Err(self.lost(map_transfer_error(TransferError::Disconnected)))
            }
            Err(e) => {
                // Keep the queue depth; the caller reports the fault and carries on.
                conn.ep_in.submit(again);
                Err(map_transfer_error(e))
            }
        }
    }

    fn reconnect_backoff(&self) -> Duration {
        Duration::from_millis(250)
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        if self.conn.is_some() {
            return Ok(());
        }
        self.connect()
    }
}
