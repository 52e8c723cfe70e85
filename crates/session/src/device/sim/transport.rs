//! [`SimTransport`]: the simulated base unit behind the same [`Transport`] trait as USB, with the host-side
//! faults (link drops, corrupted bytes, read stalls) and the USB full-speed bandwidth limit.
//!
//! Three clocks: `AsFastAsPossible` advances device time whenever the host waits for data (tests, headless
//! recording), `RealTime` keeps device time locked to the wall clock (the app), and `Stepped` lets its
//! owner set how far device time may run ([`SimClock`]: deterministic tests of threaded code).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::SimConfig;
use super::base_unit::SimBaseUnit;
use super::faults::FaultPlan;
use crate::device::{Transport, TransportError};

/// Bulk bytes USB full speed moves per 1 ms frame at most (19 packets of 64 bytes).
const USB_BYTES_PER_MS: usize = 19 * 64;
/// How long the host waits between reconnection attempts, in device ticks (virtual clock).
const RECONNECT_TICKS: u64 = 100;

/// How device time advances.
#[derive(Clone, Debug)]
pub enum Pacing {
    AsFastAsPossible,
    RealTime,
    /// Device time runs up to what the clock allows, then the unit waits as if the host were idle.
    Stepped(SimClock),
}

/// The device time a [`Pacing::Stepped`] simulator may reach, set by its owner; shared by clones.
#[derive(Clone, Debug, Default)]
pub struct SimClock(Arc<AtomicU64>);

impl SimClock {
    pub fn new() -> SimClock {
        SimClock::default()
    }

    /// Lets device time run `ms` milliseconds further.
    pub fn advance_ms(&self, ms: u64) {
        self.0.fetch_add(ms, Ordering::Relaxed);
    }

    /// How far device time may run, ms since the simulator started.
    pub fn allowed_ms(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// The simulated base unit as a transport.
#[derive(Debug)]
pub struct SimTransport {
    unit: SimBaseUnit,
    faults: FaultPlan,
    pacing: Pacing,
    rng: Xoshiro256PlusPlus,
    link_up: bool,
    usb_budget: usize,
    wall_start: Instant,
    ticks_run: u64,
}

impl SimTransport {
    pub fn new(config: &SimConfig, pacing: Pacing) -> Result<SimTransport, super::SimError> {
        Ok(SimTransport {
            unit: SimBaseUnit::new(config)?,
            faults: config.faults.clone(),
            pacing,
            rng: Xoshiro256PlusPlus::seed_from_u64(config.seed ^ 0xC0_22_u64),
            link_up: true,
            usb_budget: 64 * 1024,
            wall_start: Instant::now(),
            ticks_run: 0,
        })
    }

    pub fn unit(&self) -> &SimBaseUnit {
        &self.unit
    }

    fn stream_time_s(&self) -> Option<f64> {
        self.unit.stream_time_s()
    }

    /// One device tick; takes the link down when a drop window begins. Returns false if it did.
    fn tick(&mut self) -> bool {
        self.unit.tick();
        self.ticks_run += 1;
        self.usb_budget = (self.usb_budget + USB_BYTES_PER_MS).min(64 * 1024);
        if self.link_up
            && self
                .stream_time_s()
                .is_some_and(|t| self.faults.link_down_at(t))
        {
            self.link_up = false;
            self.unit.set_link(false);
            return false;
        }
        true
    }

    fn stalled(&self) -> bool {
        self.stream_time_s()
            .is_some_and(|t| self.faults.stalled_at(t))
    }

    fn deliver(&mut self, buf: &mut Vec<u8>) -> usize {
        let n = self.unit.tx_pending().min(self.usb_budget).min(16 * 1024);
        if n == 0 {
            return 0;
        }
        let p = if self.stream_time_s().is_some() {
            self.faults.corrupt_per_byte.unwrap_or(0.0)
        } else {
            0.0
        };
        let rng = &mut self.rng;
        let before = buf.len();
        self.unit.take_tx(n, buf, &mut |chunk: &mut [u8]| {
            let mut hit = false;
            if p > 0.0 {
                for b in chunk.iter_mut() {
                    if rng.random::<f64>() < p {
                        *b ^= 1 << rng.random_range(0..8);
                        hit = true;
                    }
                }
            }
            hit
        });
        let got = buf.len() - before;
        self.usb_budget -= got;
        got
    }

    fn disconnected() -> TransportError {
        TransportError::Disconnected(
            "simulated base unit: USB link dropped (usb-drop fault)".into(),
        )
    }

    /// Runs device ticks until the device clock has caught up with the wall clock (or the stepped
    /// clock).
    fn catch_up(&mut self) -> bool {
        let due = match &self.pacing {
            Pacing::Stepped(clock) => clock.allowed_ms(),
            _ => self.wall_start.elapsed().as_millis() as u64,
        };
        while self.ticks_run < due {
            if !self.tick() {
                return false;
            }
        }
        true
    }
}

impl Transport for SimTransport {
    fn describe(&self) -> String {
        format!("simulated base unit {}", self.unit.serial())
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        if !self.link_up {
            return Err(Self::disconnected());
        }
        self.unit.receive(bytes);
        Ok(())
    }

    fn read(&mut self, buf: &mut Vec<u8>, timeout: Duration) -> Result<usize, TransportError> {
        if !self.link_up {
            return Err(Self::disconnected());
        }
        match &self.pacing {
            Pacing::AsFastAsPossible => {
                let budget_ticks = (timeout.as_millis() as u64).max(1);
                for _ in 0..budget_ticks {
                    if !self.stalled() {
                        let n = self.deliver(buf);
                        if n > 0 {
                            return Ok(n);
                        }
                    }
                    if !self.tick() {
                        return Err(Self::disconnected());
                    }
                }
                Ok(0)
            }
            Pacing::RealTime | Pacing::Stepped(_) => {
                let deadline = Instant::now() + timeout;
                loop {
                    if !self.catch_up() {
                        return Err(Self::disconnected());
                    }
                    if !self.stalled() {
                        let n = self.deliver(buf);
                        if n > 0 {
                            return Ok(n);
                        }
                    }
                    if Instant::now() >= deadline {
                        return Ok(0);
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        if self.link_up {
            return Ok(());
        }
        match &self.pacing {
            Pacing::AsFastAsPossible => {
                for _ in 0..RECONNECT_TICKS {
                    self.tick();
                }
            }
            Pacing::RealTime | Pacing::Stepped(_) => {
                self.catch_up();
            }
        }
        if self
            .stream_time_s()
            .is_some_and(|t| self.faults.link_down_at(t))
        {
            return Err(TransportError::NotFound(
                "simulated base unit is not enumerated (usb-drop fault)".into(),
            ));
        }
        self.link_up = true;
        self.unit.set_link(true);
        Ok(())
    }

    fn reconnect_backoff(&self) -> Duration {
        match &self.pacing {
            Pacing::AsFastAsPossible => Duration::ZERO,
            Pacing::RealTime => Duration::from_millis(100),
            Pacing::Stepped(_) => Duration::from_millis(1),
        }
    }

    fn device_time_s(&self) -> Option<f64> {
        Some(self.unit.device_time_us() as f64 * 1e-6)
    }
}

/// The bytes a host receives from a simulated base unit during the handshake and the first `seconds`
/// of device time of streaming with every IMU at `imu_config` (corpora for benchmarks and fuzzing).
pub fn received_bytes(
    config: &SimConfig,
    imu_config: handmocap_protocol::ImuConfig,
    seconds: f64,
) -> Result<Vec<u8>, crate::device::link::LinkError> {
    use crate::device::link::{Link, LinkItem};
    let transport = SimTransport::new(config, Pacing::AsFastAsPossible)
        .map_err(|e| TransportError::Io(e.to_string()))?;
    let mut link = Link::new(transport);
    let mut bytes = Vec::new();
    let mut on = |item: LinkItem<'_>| {
        if let LinkItem::Received(b) = item {
            bytes.extend_from_slice(b);
        }
    };
    link.handshake(&mut on)?;
    let configs: Vec<_> = handmocap_protocol::ImuId::all()
        .map(|i| (i, imu_config))
        .collect();
    link.configure(&configs, &mut on)?;
    link.start(&mut on)?;
    let start_s = link.transport().device_time_s().unwrap_or(0.0);
    while link.transport().device_time_s().unwrap_or(f64::INFINITY) - start_s < seconds {
        link.poll(crate::device::READ_TIMEOUT, &mut on);
    }
    Ok(bytes)
}
