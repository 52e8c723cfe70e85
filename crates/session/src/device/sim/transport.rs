//! [`SimTransport`]: the simulated base unit behind the same [`Transport`] trait as USB, with the host-side
//! faults (link drops, corrupted bytes, read stalls) and the USB full-speed bandwidth limit.
//!
//! The unit and the host meet only where hardware meets them: the unit's transmit queue (16 KiB, its
//! RAM) drains over the bus at full speed into the host's queued IN transfers
//! ([`usb::IN_TRANSFERS`](crate::device::usb) × 4 KiB, as the real USB path queues them), and the host's
//! `read` takes completed transfers. A host that reads late only fills those buffers, as with hardware;
//! samples are lost only once both are full and the chips' FIFOs run over.
//!
//! Three clocks: `AsFastAsPossible` advances device time whenever the host waits for data (tests, headless
//! recording), `RealTime` runs the unit on its own thread, locked to the wall clock like an MCU (the app,
//! `record --realtime`), and `Stepped` lets its owner set how far device time may run ([`SimClock`]:
//! deterministic tests of threaded code).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::SimConfig;
use super::base_unit::SimBaseUnit;
use super::faults::FaultPlan;
use crate::device::usb::{IN_TRANSFER_LEN, IN_TRANSFERS};
use crate::device::{Transport, TransportError};

/// Bulk bytes USB full speed moves per 1 ms frame at most (19 packets of 64 bytes).
const USB_BYTES_PER_MS: usize = 19 * 64;
/// What the host's queued IN transfers hold before the bus stops (the host is not reading).
pub const HOST_QUEUE_BYTES: usize = IN_TRANSFERS * IN_TRANSFER_LEN;
/// How long the host waits between reconnection attempts, in device ticks (virtual clock).
const RECONNECT_TICKS: u64 = 100;
/// Most bytes one `read` returns (completed transfers taken at once).
const READ_MAX: usize = 16 * 1024;
/// How far a `Stepped` unit runs per host read at most: it never runs so far ahead of a busy host that
/// its buffers fill, so what a stepped test sees does not depend on how loaded the machine is.
const STEPPED_TICKS_PER_READ: u64 = 50;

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

/// The unit and the bus up to the host's transfer buffers: everything on the device's side of `read`.
#[derive(Debug)]
struct UnitSide {
    unit: SimBaseUnit,
    faults: FaultPlan,
    rng: Xoshiro256PlusPlus,
    /// The USB link is up (the unit is enumerated).
    link_up: bool,
    usb_budget: usize,
    ticks_run: u64,
    /// Completed IN transfers the host has not taken yet.
    host_queue: VecDeque<u8>,
    /// Milliseconds of device time, in all, in which the host queue was full while the unit had data
    /// to send (how close the host came to a loss).
    host_full_ms: u64,
    /// Bytes on their way from the unit's queue to the host's, reused every tick.
    chunk: Vec<u8>,
    /// While the unit has no power (a power-cut fault): the tick at which it boots again.
    power_off_until: Option<u64>,
    /// Power-cut windows already played.
    cuts_done: usize,
}

impl UnitSide {
    fn stream_time_s(&self) -> Option<f64> {
        self.unit.stream_time_s()
    }

    fn stalled(&self) -> bool {
        self.stream_time_s()
            .is_some_and(|t| self.faults.stalled_at(t))
    }

    /// One device tick and one millisecond of bus time; takes the link down when a drop window
    /// begins.
    fn tick(&mut self) {
        self.ticks_run += 1;
        if let Some(until) = self.power_off_until {
            // Off: no device time passes; at `until` it has booted and waits to be enumerated.
            if self.ticks_run >= until {
                self.power_off_until = None;
            }
            return;
        }
        self.unit.tick();
        self.usb_budget = (self.usb_budget + USB_BYTES_PER_MS).min(64 * 1024);
        if let (Some(t), Some(w)) = (
            self.stream_time_s(),
            self.faults.power_cut.get(self.cuts_done),
        ) && t >= w.start_s
        {
            self.cuts_done += 1;
            self.link_up = false;
            self.unit.power_cut();
            self.power_off_until = Some(self.ticks_run + ((w.end_s - w.start_s) * 1000.0) as u64);
            return;
        }
        if self.link_up
            && self
                .stream_time_s()
                .is_some_and(|t| self.faults.link_down_at(t))
        {
            self.link_up = false;
            self.unit.set_link(false);
        }
        if self.link_up {
            self.transfer();
        }
    }

    /// Moves what the bus carries this millisecond from the unit's queue into the host's transfers.
    fn transfer(&mut self) {
        let room = HOST_QUEUE_BYTES.saturating_sub(self.host_queue.len());
        if room == 0 && self.unit.tx_pending() > 0 {
            self.host_full_ms += 1;
        }
        let n = self.unit.tx_pending().min(self.usb_budget).min(room);
        if n == 0 {
            return;
        }
        let p = if self.stream_time_s().is_some() {
            self.faults.corrupt_per_byte.unwrap_or(0.0)
        } else {
            0.0
        };
        let (unit, rng, chunk) = (&mut self.unit, &mut self.rng, &mut self.chunk);
        chunk.clear();
        unit.take_tx(n, chunk, &mut |bytes: &mut [u8]| {
            let mut hit = false;
            if p > 0.0 {
                for b in bytes.iter_mut() {
                    if rng.random::<f64>() < p {
                        *b ^= 1 << rng.random_range(0..8);
                        hit = true;
                    }
                }
            }
            hit
        });
        self.usb_budget -= self.chunk.len();
        self.host_queue.extend(self.chunk.drain(..));
    }

    /// Runs device ticks up to `due_ms` of device time.
    fn run_to(&mut self, due_ms: u64) {
        while self.ticks_run < due_ms {
            self.tick();
        }
    }

    /// Takes completed transfers into `buf`, unless the host is stalled (a fault: it does not read).
    fn take(&mut self, buf: &mut Vec<u8>) -> usize {
        if self.stalled() {
            return 0;
        }
        let n = self.host_queue.len().min(READ_MAX);
        buf.extend(self.host_queue.drain(..n));
        n
    }
}

/// What the unit's own thread shares with the host.
#[derive(Debug)]
struct Shared {
    side: Mutex<UnitSide>,
    /// Signalled when transfers complete.
    data: Condvar,
    stop: AtomicBool,
}

/// The simulated base unit as a transport.
#[derive(Debug)]
pub struct SimTransport {
    shared: Arc<Shared>,
    pacing: Pacing,
    /// The unit's own clock thread ([`Pacing::RealTime`]).
    mcu: Option<JoinHandle<()>>,
}

/// The simulated unit, borrowed from a running simulator.
#[derive(Debug)]
pub struct UnitRef<'a>(MutexGuard<'a, UnitSide>);

impl std::ops::Deref for UnitRef<'_> {
    type Target = SimBaseUnit;
    fn deref(&self) -> &SimBaseUnit {
        &self.0.unit
    }
}

fn lock(shared: &Shared) -> MutexGuard<'_, UnitSide> {
    // A panic while holding the lock leaves the simulated unit as it was; go on with it.
    shared
        .side
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The MCU's main loop: device time follows the wall clock in 1 ms ticks whatever the host does.
fn mcu_loop(shared: Arc<Shared>) {
    let start = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        {
            let mut side = lock(&shared);
            side.run_to(start.elapsed().as_millis() as u64);
            if !side.host_queue.is_empty() || !side.link_up {
                shared.data.notify_all();
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

impl SimTransport {
    pub fn new(config: &SimConfig, pacing: Pacing) -> Result<SimTransport, super::SimError> {
        let side = UnitSide {
            unit: SimBaseUnit::new(config)?,
            faults: config.faults.clone(),
            rng: Xoshiro256PlusPlus::seed_from_u64(config.seed ^ 0xC0_22_u64),
            link_up: true,
            usb_budget: 64 * 1024,
            ticks_run: 0,
            host_queue: VecDeque::with_capacity(HOST_QUEUE_BYTES),
            host_full_ms: 0,
            chunk: Vec::with_capacity(USB_BYTES_PER_MS),
            power_off_until: None,
            cuts_done: 0,
        };
        let shared = Arc::new(Shared {
            side: Mutex::new(side),
            data: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let mcu = match pacing {
            Pacing::RealTime => {
                let s = Arc::clone(&shared);
                Some(
                    std::thread::Builder::new()
                        .name("simulated-mcu".into())
                        .spawn(move || mcu_loop(s))
                        .map_err(|e| super::SimError::Thread(e.to_string()))?,
                )
            }
            _ => None,
        };
        Ok(SimTransport {
            shared,
            pacing,
            mcu,
        })
    }

    /// The simulated unit (its own log of what it produced, its truth), locked while borrowed.
    pub fn unit(&self) -> UnitRef<'_> {
        UnitRef(lock(&self.shared))
    }

    /// The therapist's instruction to the simulated patient (a live one follows it; see
    /// `SimConfig::live`). It is not a USB message: it is what the patient hears.
    pub fn instruct(&self, instruction: &super::Instruction) -> bool {
        lock(&self.shared).unit.instruct(instruction)
    }

    /// Milliseconds of device time, in all, in which the host's transfer buffers were full while the
    /// unit had data to send.
    pub fn host_full_ms(&self) -> u64 {
        lock(&self.shared).host_full_ms
    }

    fn disconnected() -> TransportError {
        TransportError::Disconnected(
            "simulated base unit: USB link dropped (usb-drop fault)".into(),
        )
    }
}

impl Drop for SimTransport {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.mcu.take() {
            // The loop only sleeps and ticks; it ends within a millisecond.
            let _ = t.join();
        }
    }
}

impl Transport for SimTransport {
    fn describe(&self) -> String {
        format!("simulated base unit {}", lock(&self.shared).unit.serial())
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), TransportError> {
        let mut side = lock(&self.shared);
        if !side.link_up {
            return Err(Self::disconnected());
        }
        side.unit.receive(bytes);
        Ok(())
    }

    fn read(&mut self, buf: &mut Vec<u8>, timeout: Duration) -> Result<usize, TransportError> {
        let mut side = lock(&self.shared);
        match &self.pacing {
            Pacing::AsFastAsPossible => {
                let budget_ticks = (timeout.as_millis() as u64).max(1);
                for _ in 0..budget_ticks {
                    let n = side.take(buf);
                    if n > 0 {
                        return Ok(n);
                    }
                    if !side.link_up {
                        return Err(Self::disconnected());
                    }
                    side.tick();
                }
                Ok(side.take(buf))
            }
            Pacing::Stepped(clock) => {
                let deadline = Instant::now() + timeout;
                loop {
                    let due = clock
                        .allowed_ms()
                        .min(side.ticks_run + STEPPED_TICKS_PER_READ);
                    side.run_to(due);
                    let n = side.take(buf);
                    if n > 0 {
                        return Ok(n);
                    }
                    if !side.link_up {
                        return Err(Self::disconnected());
                    }
                    if Instant::now() >= deadline {
                        return Ok(0);
                    }
                    drop(side);
                    std::thread::sleep(Duration::from_millis(1));
                    side = lock(&self.shared);
                }
            }
            Pacing::RealTime => {
                let deadline = Instant::now() + timeout;
                loop {
                    // Completed transfers are taken even after the link dropped, as from a real
                    // host controller; then the read fails.
                    let n = side.take(buf);
                    if n > 0 {
                        return Ok(n);
                    }
                    if !side.link_up {
                        return Err(Self::disconnected());
                    }
                    let now = Instant::now();
                    if now >= deadline {
                        return Ok(0);
                    }
                    side = self
                        .shared
                        .data
                        .wait_timeout(side, deadline - now)
                        .map(|(g, _)| g)
                        .unwrap_or_else(|e| e.into_inner().0);
                }
            }
        }
    }

    fn reconnect(&mut self) -> Result<(), TransportError> {
        let mut side = lock(&self.shared);
        if side.link_up {
            return Ok(());
        }
        match &self.pacing {
            Pacing::AsFastAsPossible => {
                for _ in 0..RECONNECT_TICKS {
                    side.tick();
                }
            }
            Pacing::Stepped(clock) => side.run_to(clock.allowed_ms()),
            // The unit's own thread keeps its time.
            Pacing::RealTime => {}
        }
        if side.power_off_until.is_some() {
            return Err(TransportError::NotFound(
                "simulated base unit is not enumerated (power-cut fault: it has no power)".into(),
            ));
        }
        if side
            .stream_time_s()
            .is_some_and(|t| side.faults.link_down_at(t))
        {
            return Err(TransportError::NotFound(
                "simulated base unit is not enumerated (usb-drop fault)".into(),
            ));
        }
        side.link_up = true;
        side.unit.set_link(true);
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
        Some(lock(&self.shared).unit.device_time_us() as f64 * 1e-6)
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
