//! Either transport behind one type, so the device thread's loop serves the simulator and USB alike;
//! it never reads or decodes bytes itself.

use std::time::Duration;

use crate::device::sim::SimTransport;
use crate::device::usb::UsbTransport;
use crate::device::{Transport, TransportError};

/// Either transport, so one loop serves the simulator and USB (and the simulator can be handed back
/// with its truth after a headless recording).
#[derive(Debug)]
pub(super) enum AnyTransport {
    Sim(Box<SimTransport>),
    Usb(UsbTransport),
}

impl AnyTransport {
    fn inner(&self) -> &dyn Transport {
        match self {
            AnyTransport::Sim(t) => t.as_ref(),
            AnyTransport::Usb(t) => t,
        }
    }

    fn inner_mut(&mut self) -> &mut dyn Transport {
        match self {
            AnyTransport::Sim(t) => t.as_mut(),
            AnyTransport::Usb(t) => t,
        }
    }
}

impl Transport for AnyTransport {
    fn describe(&self) -> String {
        self.inner().describe()
    }
    fn write(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        self.inner_mut().write(bytes)
    }
    fn read(&mut self, buf: &mut Vec<u8>, timeout: Duration) -> Result<usize, TransportError> {
        self.inner_mut().read(buf, timeout)
    }
    fn reconnect(&mut self) -> Result<(), TransportError> {
        self.inner_mut().reconnect()
    }
    fn reconnect_backoff(&self) -> Duration {
        self.inner().reconnect_backoff()
    }
    fn device_time_s(&self) -> Option<f64> {
        self.inner().device_time_s()
    }
}
