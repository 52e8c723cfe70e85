//! The host side of the protocol over any [`Transport`]: handshake, configuration, start/stop, and a
//! poll loop that feeds received bytes to the decoder and survives link loss by reconnecting and
//! re-synchronising with the device. Every byte received is handed to the caller before decoding, so
//! a recorder can store exactly what arrived.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use super::{Transport, TransportError};
use handmocap_protocol::{
    AckStatus, Command, Decoded, DeviceInfo, DeviceMessage, ImuConfig, ImuId, StreamDecoder,
    UnitInfo, UnitSlot,
};

/// Something the link reports to its caller while polling.
#[derive(Debug)]
pub enum LinkItem<'a> {
    /// Raw bytes as received, before decoding.
    Received(&'a [u8]),
    Decoded(Decoded),
    /// The link went down; the decoder has been told.
    LinkLost(TransportError),
    /// A reconnection attempt failed; the link keeps trying on every poll.
    Retrying(TransportError),
    LinkRestored,
    /// A transfer failed without losing the link (e.g. an endpoint stall).
    TransportFault(TransportError),
}

/// A command could not be carried out.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("the base unit did not answer {command} within {waited_ms} ms ({attempts} attempts)")]
    Timeout {
        command: &'static str,
        waited_ms: u64,
        attempts: u32,
    },
    #[error("the base unit refused {command}: {status:?}")]
    Refused {
        command: &'static str,
        status: AckStatus,
    },
    #[error("the base unit speaks protocol version {device}, this software version {host}")]
    ProtocolVersion { device: u8, host: u8 },
    #[error("{count} calibration records for the {slot:?} unit: a unit holds at most 3 IMUs")]
    TooManyCalibrations { slot: UnitSlot, count: usize },
}

fn command_name(c: &Command) -> &'static str {
    match c {
        Command::GetInfo => "GetInfo",
        Command::Configure { .. } => "Configure",
        Command::StartStream => "StartStream",
        Command::StopStream => "StopStream",
        Command::SetPortPower { .. } => "SetPortPower",
        Command::WriteCalibration { .. } => "WriteCalibration",
    }
}

/// What the device said about itself at the handshake.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DeviceSnapshot {
    pub device: DeviceInfo,
    /// One entry per slot in [`UnitSlot::all`] order.
    pub units: Vec<UnitInfo>,
}

const ATTEMPTS: u32 = 3;
const ATTEMPT_TIMEOUT: Duration = Duration::from_millis(600);

/// The host's end of one base unit.
#[derive(Debug)]
pub struct Link<T: Transport> {
    transport: T,
    decoder: StreamDecoder,
    rx: Vec<u8>,
    next_token: u8,
    connected: bool,
    streaming_wanted: bool,
    resync_pending: bool,
    configs: Vec<(ImuId, ImuConfig)>,
    acks: HashMap<u8, AckStatus>,
    info: Option<(u8, DeviceInfo)>,
    units: Vec<Option<(u8, UnitInfo)>>,
}

impl<T: Transport> Link<T> {
    pub fn new(transport: T) -> Link<T> {
        Link {
            transport,
            decoder: StreamDecoder::new(),
            rx: Vec::with_capacity(64 * 1024),
            next_token: 1,
            connected: true,
            streaming_wanted: false,
            resync_pending: false,
            configs: Vec::new(),
            acks: HashMap::new(),
            info: None,
            units: vec![None; 7],
        }
    }

    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, once the link is done with (e.g. the simulator with its truth and own log).
    pub fn into_transport(self) -> T {
        self.transport
    }

    pub fn is_connected(&self) -> bool {
        self.connected
    }

    /// Whether the unit was told to stream (and not told to stop since).
    pub fn is_streaming(&self) -> bool {
        self.streaming_wanted
    }

    /// Units as last reported (handshake, plug events).
    pub fn units(&self) -> Vec<UnitInfo> {
        UnitSlot::all()
            .map(|s| match &self.units[usize::from(s.code())] {
                Some((_, u)) => u.clone(),
                None => UnitInfo::absent(s),
            })
            .collect()
    }

    fn token(&mut self) -> u8 {
        let t = self.next_token;
        self.next_token = self.next_token.checked_add(1).unwrap_or(1);
        t
    }

    fn send(&mut self, cmd: &Command) -> Result<u8, LinkError> {
        let token = self.token();
        let mut bytes = Vec::new();
        cmd.encode(token, &mut bytes);
        self.transport.write(&bytes)?;
        Ok(token)
    }

    /// Sends `cmd` and waits for its reply, retrying; stream items keep flowing to `on` meanwhile.
    fn request(
        &mut self,
        cmd: &Command,
        on: &mut dyn FnMut(LinkItem<'_>),
    ) -> Result<u8, LinkError> {
        let started = Instant::now();
        for _ in 0..ATTEMPTS {
            let token = self.send(cmd)?;
            // A late reply from an earlier command that used the same token must not count.
            self.acks.remove(&token);
            let deadline = Instant::now() + ATTEMPT_TIMEOUT;
            while Instant::now() < deadline {
                self.poll(Duration::from_millis(5), on);
                let done = match cmd {
                    Command::GetInfo => {
                        self.info.as_ref().is_some_and(|(t, _)| *t == token)
                            && self
                                .units
                                .iter()
                                .all(|u| u.as_ref().is_some_and(|(t, _)| *t == token))
                    }
                    _ => self.acks.contains_key(&token),
                };
                if done {
                    if let Some(status) = self.acks.remove(&token)
                        && status != AckStatus::Ok
                    {
                        return Err(LinkError::Refused {
                            command: command_name(cmd),
                            status,
                        });
                    }
                    return Ok(token);
                }
                if !self.connected {
                    break;
                }
            }
        }
        Err(LinkError::Timeout {
            command: command_name(cmd),
            waited_ms: started.elapsed().as_millis() as u64,
            attempts: ATTEMPTS,
        })
    }

    /// Asks the device who it is and what is attached.
    pub fn handshake(
        &mut self,
        on: &mut dyn FnMut(LinkItem<'_>),
    ) -> Result<DeviceSnapshot, LinkError> {
        self.request(&Command::GetInfo, on)?;
        let device = self
            .info
            .as_ref()
            .map(|(_, i)| i.clone())
            .ok_or(LinkError::Timeout {
                command: "GetInfo",
                waited_ms: 0,
                attempts: ATTEMPTS,
            })?;
        if device.protocol_version != handmocap_protocol::PROTOCOL_VERSION {
            return Err(LinkError::ProtocolVersion {
                device: device.protocol_version,
                host: handmocap_protocol::PROTOCOL_VERSION,
            });
        }
        Ok(DeviceSnapshot {
            device,
            units: self.units(),
        })
    }

    /// Sends per-IMU configuration (only while not streaming).
    pub fn configure(
        &mut self,
        configs: &[(ImuId, ImuConfig)],
        on: &mut dyn FnMut(LinkItem<'_>),
    ) -> Result<(), LinkError> {
        for &(imu, config) in configs {
            self.request(&Command::Configure { imu, config }, on)?;
        }
        self.configs = configs.to_vec();
        Ok(())
    }

    pub fn start(&mut self, on: &mut dyn FnMut(LinkItem<'_>)) -> Result<(), LinkError> {
        self.request(&Command::StartStream, on)?;
        self.streaming_wanted = true;
        Ok(())
    }

    pub fn stop(&mut self, on: &mut dyn FnMut(LinkItem<'_>)) -> Result<(), LinkError> {
        self.streaming_wanted = false;
        self.request(&Command::StopStream, on)?;
        Ok(())
    }

    /// Switches a strip port's power (off then on resets its IMUs).
    pub fn set_port_power(
        &mut self,
        port: u8,
        on_off: bool,
        on: &mut dyn FnMut(LinkItem<'_>),
    ) -> Result<(), LinkError> {
        self.request(&Command::SetPortPower { port, on: on_off }, on)?;
        Ok(())
    }

    /// Writes calibration into a unit's flash (the strip keeps it when moved to another base unit).
    pub fn write_calibration(
        &mut self,
        slot: UnitSlot,
        imus: Vec<handmocap_protocol::ImuCalibration>,
        on: &mut dyn FnMut(LinkItem<'_>),
    ) -> Result<(), LinkError> {
        let count = imus.len();
        let imus = handmocap_protocol::ImuCalibrations::from_slice(&imus)
            .ok_or(LinkError::TooManyCalibrations { slot, count })?;
        self.request(&Command::WriteCalibration { slot, imus }, on)?;
        Ok(())
    }

    /// Reads once (waiting at most `timeout`) and reports everything that happened to `on`. While the
    /// link is down each call makes one reconnection attempt instead.
    pub fn poll(&mut self, timeout: Duration, on: &mut dyn FnMut(LinkItem<'_>)) {
        if !self.connected {
            match self.transport.reconnect() {
                Ok(()) => {
                    self.connected = true;
                    on(LinkItem::LinkRestored);
                    // The device may have been power-cycled: ask, and restart streaming if it stopped.
                    self.resync_pending = self.streaming_wanted;
                    if let Err(e) = self.send(&Command::GetInfo) {
                        self.on_transport_error(e_transport(e), on);
                    }
                }
                Err(e) => {
                    on(LinkItem::Retrying(e));
                    let backoff = self.transport.reconnect_backoff();
                    if !backoff.is_zero() {
                        std::thread::sleep(backoff);
                    }
                }
            }
            return;
        }
        self.rx.clear();
        let result = self.transport.read(&mut self.rx, timeout);
        // Bytes that arrived with a failed transfer are still data: record and decode them first.
        if !self.rx.is_empty() {
            on(LinkItem::Received(&self.rx));
            self.decoder.push(&self.rx);
            self.drain(on);
        }
        if let Err(e) = result {
            self.on_transport_error(e, on);
        }
    }

    fn on_transport_error(&mut self, e: TransportError, on: &mut dyn FnMut(LinkItem<'_>)) {
        if matches!(e, TransportError::Disconnected(_)) {
            self.connected = false;
            self.decoder.link_reset();
            self.drain(on);
            on(LinkItem::LinkLost(e));
        } else {
            on(LinkItem::TransportFault(e));
        }
    }

    fn drain(&mut self, on: &mut dyn FnMut(LinkItem<'_>)) {
        while let Some(item) = self.decoder.next_item() {
            let mut restart = false;
            if let Decoded::Message(m) = &item {
                match m {
                    DeviceMessage::Ack { token, status, .. } => {
                        self.acks.insert(*token, *status);
                    }
                    DeviceMessage::DeviceInfo { token, info } => {
                        restart = self.resync_pending && !info.streaming;
                        self.resync_pending = false;
                        self.info = Some((*token, info.clone()));
                    }
                    DeviceMessage::UnitInfo { token, info } => {
                        self.units[usize::from(info.slot.code())] = Some((*token, info.clone()));
                    }
                    _ => {}
                }
            }
            on(LinkItem::Decoded(item));
            if restart {
                // Fire and forget: replies arrive through later polls.
                let configs = self.configs.clone();
                for (imu, config) in configs {
                    let _ = self.send(&Command::Configure { imu, config });
                }
                let _ = self.send(&Command::StartStream);
            }
        }
    }
}

fn e_transport(e: LinkError) -> TransportError {
    match e {
        LinkError::Transport(t) => t,
        other => TransportError::Io(other.to_string()),
    }
}
