//! The device thread behind the app. It owns the connection (USB base unit or simulator), the live
//! chain (orientations and joint angles), the recorder and the UDP output; the UI talks to it only by
//! [`Command`]s and reads a [`Status`] snapshot plus a bounded channel of [`LiveFrame`]s. Nothing here
//! blocks the UI thread: a slow disk or a dead device stalls this thread only.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::derive::replay::live_chain_for;
use crate::device::link::{DeviceSnapshot, Link, LinkItem};
use crate::device::sim::{Pacing, SimConfig, SimTransport};
use crate::device::usb::UsbTransport;
use crate::device::{
    DeviceEntry, DeviceKind, READ_TIMEOUT, Transport, TransportError, list_devices,
};
use crate::recording::calibration_store::CalibrationStore;
use crate::recording::session::{AttachmentCheckResult, StoredCalibrationUse};
use crate::recording::{Recorder, SessionMeta, SessionSource, store};
use crate::stream::lsl::{LslOptions, LslPublisher};
use crate::stream::{AngleStreamer, StreamTarget};
use handmocap_core::anatomy::Finger;
use handmocap_protocol::{Decoded, DeviceEvent, DeviceMessage, Gap, ImuConfig, ImuId, UnitSlot};
use processing::{Hook, Overflow, Processing, Queue, View, Work};

mod mag_calibration;
mod processing;
mod remote;
mod status;

pub use processing::QUEUE_SECONDS;
pub use remote::{
    DEFAULT_REMOTE_PORT, PREFIX as REMOTE_PREFIX, REPLY_ADDRESS, RemoteControl, RemoteError,
    STATUS_ADDRESS, UiRequest,
};
pub use status::{
    CHECK_NOT_PASSED, Connection, DeviceSetup, ImuHealth, LIVE_ANGLE_RATE_HZ, LiveFrame,
    LiveMounting, LiveSkips, LslStatus, MagCalibrationStatus, RecordingStatus, SourceKind, Status,
    UdpStatus,
};
use status::{Shared, lock, panic_message, report_panic, update};

/// Live frames waiting for the UI at most; more are dropped (and counted) rather than queued.
const FRAME_QUEUE: usize = 4096;

/// Where the data comes from.
#[derive(Clone, Debug, PartialEq)]
// One per connection, never held in bulk: boxing the simulator's configuration would buy nothing.
#[allow(clippy::large_enum_variant)]
pub enum Source {
    Sim(SimConfig),
    Usb { serial: String },
}

/// What the UI asks the device thread to do.
#[derive(Clone, Debug)]
pub enum Command {
    Connect(Source),
    Disconnect,
    /// Reconfigure the device and the live chain.
    Apply(DeviceSetup),
    StartRecording {
        root: PathBuf,
        meta: Box<SessionMeta>,
    },
    Marker(String),
    /// An assessment task's start or end (a typed marker in the recording and on LSL).
    TaskMarker {
        id: String,
        name: String,
        edge: crate::recording::session::TaskEdge,
    },
    /// The attachment check's result, stored with the running recording (or the next one).
    AttachmentCheck(Box<AttachmentCheckResult>),
    /// Calibrate the live angles' mounting with the flat hand at stream times `flat_s` and the joint
    /// axes of the slow fist at `fist_s` (a passed attachment check); a failed check (`passed:
    /// false`) returns them to the nominal layout.
    CalibrateLive {
        flat_s: [f64; 2],
        fist_s: Option<[f64; 2]>,
        passed: bool,
    },
    /// Live angles from the nominal strip layout again.
    UseNominalMounting,
    StopRecording,
    SetUdp(Option<String>),
    /// Publish on the Lab Streaming Layer (`None`: stop).
    SetLsl(Option<LslOptions>),
    /// The local calibration store: its calibrations replace the units' flash contents from the
    /// next connection on, and a magnetometer calibration is saved into it (`None`: no store).
    SetCalibrationStore(Option<CalibrationStore>),
    /// The Setup screen's magnetometer calibration.
    MagCalibration(MagCalibrationCommand),
}

/// The steps of a magnetometer calibration (docs/CALIBRATION.md).
#[derive(Clone, Debug, PartialEq)]
pub enum MagCalibrationCommand {
    /// Collect afresh for these IMUs while the hand or strip is turned.
    Start(Vec<ImuId>),
    /// Stop collecting; the results stay until saved or discarded.
    Stop,
    /// Forget the calibration being taken.
    Discard,
    /// Keep the sensors whose result is good: into the calibration store, and into the live chain
    /// (which restarts its stream with them).
    Save,
    /// Write the calibration the unit in this slot uses into its own flash.
    WriteToFlash(UnitSlot),
}

/// The device thread, its command queue and its outputs.
#[derive(Debug)]
pub struct Backend {
    commands: Sender<Command>,
    status: Arc<Mutex<Shared>>,
    frames: Receiver<LiveFrame>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl Backend {
    /// Starts the device thread and the USB scanner; connects to `initial` if given. The simulator
    /// runs in real time.
    pub fn start(initial: Option<Source>) -> Backend {
        Backend::start_with(initial, Pacing::RealTime)
    }

    /// As [`Backend::start`], with the simulator's clock chosen by the caller (a [`Pacing::Stepped`]
    /// clock makes tests of the threaded service deterministic: device time runs only as far as the
    /// test lets it).
    pub fn start_with(initial: Option<Source>, sim_pacing: Pacing) -> Backend {
        Backend::start_inner(initial, sim_pacing, None)
    }

    /// As [`Backend::start_with`], with `hook` run before each item processing takes (tests make
    /// processing slow with it).
    fn start_inner(initial: Option<Source>, sim_pacing: Pacing, hook: Option<Hook>) -> Backend {
        let (commands, rx) = std::sync::mpsc::channel();
        let (frames_tx, frames) = std::sync::mpsc::sync_channel(FRAME_QUEUE);
        let status = Arc::new(Mutex::new(Shared::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        let (s, st) = (status.clone(), stop.clone());
        if let Ok(t) = std::thread::Builder::new()
            .name("usb-scan".into())
            .spawn(move || scan_usb(&s, &st))
        {
            threads.push(t);
        }
        let (s, st) = (status.clone(), stop.clone());
        if let Ok(t) = std::thread::Builder::new()
            .name("device".into())
            .spawn(move || {
                // The recorder's file is flushed by its own drop during unwinding.
                report_panic(&s, "the device thread", || {
                    DeviceThread::new(s.clone(), frames_tx, sim_pacing, hook).run(&rx, &st)
                })
            })
        {
            threads.push(t);
        }
        let backend = Backend {
            commands,
            status,
            frames,
            stop,
            threads,
        };
        if let Some(source) = initial {
            backend.send(Command::Connect(source));
        }
        backend
    }

    pub fn send(&self, command: Command) {
        // The device thread only ends when the backend is dropped.
        let _ = self.commands.send(command);
    }

    pub fn status(&self) -> Status {
        lock(&self.status).status.clone()
    }

    /// Copies the status into `into` if it changed since revision `seen` (updated), so a UI
    /// frame copies it only when the device thread published something new (about 10 Hz).
    pub fn refresh_status(&self, into: &mut Status, seen: &mut u64) {
        let shared = lock(&self.status);
        if shared.revision != *seen {
            into.clone_from(&shared.status);
            *seen = shared.revision;
        }
    }

    /// Starts remote control over OSC/UDP on `bind` (docs/STREAM.md); recordings it starts go to the
    /// store at `sessions_root`. It stops when the returned server is dropped.
    pub fn remote_control(
        &self,
        bind: std::net::SocketAddr,
        sessions_root: PathBuf,
    ) -> Result<RemoteControl, RemoteError> {
        RemoteControl::start(
            bind,
            self.commands.clone(),
            self.status.clone(),
            sessions_root,
        )
    }

    /// Live frames that arrived since the last call.
    pub fn drain_frames(&self, mut on: impl FnMut(LiveFrame)) {
        while let Ok(f) = self.frames.try_recv() {
            on(f);
        }
    }
}

impl Drop for Backend {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let name = t.thread().name().unwrap_or("acquisition").to_owned();
            if let Err(payload) = t.join() {
                // The device thread catches its own panics; this is the USB scanner's.
                eprintln!(
                    "handmocap: the {name} thread panicked: {}",
                    panic_message(payload.as_ref())
                );
            }
        }
    }
}

/// Lists USB base units once a second, so plugging one in or out shows up live.
fn scan_usb(status: &Mutex<Shared>, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        let listing = list_devices();
        let usb: Vec<DeviceEntry> = listing
            .devices
            .into_iter()
            .filter(|d| d.kind == DeviceKind::Usb)
            .collect();
        let changed = {
            let s = &lock(status).status;
            s.usb_devices != usb || s.usb_note != listing.usb_unavailable
        };
        if changed {
            update(status, |s| {
                s.usb_devices = usb;
                s.usb_note = listing.usb_unavailable;
            });
        }
        for _ in 0..10 {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// Either transport, so one loop serves the simulator and USB (and the simulator can be handed back
/// with its truth after a headless recording).
#[derive(Debug)]
enum AnyTransport {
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

/// What was received since the connection: ACC/GYR records and MAG samples per IMU, every gap, and
/// the link's troubles. A headless recording reports it; tests compare it with the session's file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CaptureTally {
    pub acc_gyr: Vec<u64>,
    pub mag: Vec<u64>,
    pub gaps: Vec<Gap>,
    pub rejected_bytes: u64,
    pub link_losses: u32,
    /// Time recorded: the latest sample time of any IMU, the streams of a restarted stream added up
    /// (so `record --seconds` is the recording's length, however often the unit restarted).
    pub stream_time_s: f64,
    pub events: Vec<DeviceEvent>,
    /// Where the current stream starts in `stream_time_s`, and how many streams began.
    stream_offset_s: f64,
    streams: u32,
}

impl CaptureTally {
    fn new() -> CaptureTally {
        CaptureTally {
            acc_gyr: vec![0; ImuId::COUNT],
            mag: vec![0; ImuId::COUNT],
            ..CaptureTally::default()
        }
    }

    fn on_item(&mut self, item: &LinkItem<'_>, configs: &[(ImuId, ImuConfig)]) {
        match item {
            LinkItem::Decoded(Decoded::Message(DeviceMessage::ImuData(d))) => {
                let i = d.imu.index();
                self.acc_gyr[i] += d.records.len() as u64;
                self.mag[i] += d.mags.len() as u64;
                let period_s = configs
                    .iter()
                    .find(|(imu, _)| *imu == d.imu)
                    .map_or(ImuConfig::default().period_s(), |(_, c)| c.period_s());
                let end = (f64::from(d.first_index) + d.records.len() as f64) * period_s;
                self.stream_time_s = self.stream_time_s.max(self.stream_offset_s + end);
            }
            LinkItem::Decoded(Decoded::Message(DeviceMessage::Event(e))) => {
                if let DeviceEvent::StreamStarted { .. } = e {
                    if self.streams > 0 {
                        self.stream_offset_s = self.stream_time_s;
                    }
                    self.streams += 1;
                }
                self.events.push(*e);
            }
            LinkItem::Decoded(Decoded::Gap(g)) => self.gaps.push(*g),
            LinkItem::Decoded(Decoded::Rejected(r)) => self.rejected_bytes += r.len,
            LinkItem::LinkLost(_) => self.link_losses += 1,
            _ => {}
        }
    }
}

/// Counters of one IMU.
#[derive(Clone, Copy, Debug, Default)]
struct Counts {
    samples: u64,
    lost: u64,
    saturated: u64,
}

struct Connected {
    link: Link<AnyTransport>,
    source: Source,
    snapshot: DeviceSnapshot,
}

/// Reads, records and counts; everything after decoding runs behind `queue` (`processing`).
struct DeviceThread {
    status: Arc<Mutex<Shared>>,
    conn: Option<Connected>,
    setup: DeviceSetup,
    /// Live processing: its thread (or inline, for offline replays) and the queue to it.
    queue: Queue,
    /// Whether a live chain runs (items are queued for it).
    chain_active: bool,
    /// What processing shows the status.
    view: Arc<Mutex<View>>,
    recorder: Option<Recorder>,
    recording_started_s: f64,
    pending_check: Option<AttachmentCheckResult>,
    udp_target: Option<StreamTarget>,
    udp_refused: Option<UdpStatus>,
    /// LSL publishing as asked for, and why the outlets could not be opened.
    lsl: Option<LslOptions>,
    lsl_refused: Option<String>,
    /// Whether the outlets of the connected unit are open.
    lsl_open: bool,
    /// How long a connection waits for LSL inlets before streaming (a headless recording's
    /// `--lsl-wait`; the app does not wait).
    lsl_wait: Duration,
    stream_time_s: f64,
    last_rx: Instant,
    counts: [Counts; ImuId::COUNT],
    window_start: (Instant, [Counts; ImuId::COUNT]),
    recent: [Counts; ImuId::COUNT],
    last_publish: Instant,
    /// How the simulator's device time advances (real time in the app).
    sim_pacing: Pacing,
    /// Everything decoded since the connection (a headless recording reports it).
    tally: CaptureTally,
    /// Whether the live chain runs (the app: always; a headless recording: for its UDP output).
    live: bool,
    /// The local calibration store, and the calibrations of it the connected units use.
    store: Option<CalibrationStore>,
    store_uses: Vec<StoredCalibrationUse>,
    /// A magnetometer calibration is on screen, and the outcomes of its Save and flash write.
    mag: mag_calibration::MagOutcome,
}

impl DeviceThread {
    fn new(
        status: Arc<Mutex<Shared>>,
        frames: SyncSender<LiveFrame>,
        sim_pacing: Pacing,
        hook: Option<Hook>,
    ) -> DeviceThread {
        DeviceThread::with_processing(status, frames, sim_pacing, hook, false)
    }

    /// `inline`: processing runs on this thread as each item arrives (offline replays).
    fn with_processing(
        status: Arc<Mutex<Shared>>,
        frames: SyncSender<LiveFrame>,
        sim_pacing: Pacing,
        hook: Option<Hook>,
        inline: bool,
    ) -> DeviceThread {
        let now = Instant::now();
        let view = Arc::new(Mutex::new(View::default()));
        let processing = Processing::new(status.clone(), frames, view.clone(), hook);
        let queue = if inline {
            Queue::inline(processing)
        } else {
            Queue::spawn(processing)
        };
        DeviceThread {
            status,
            conn: None,
            setup: DeviceSetup::default(),
            queue,
            chain_active: false,
            view,
            recorder: None,
            recording_started_s: 0.0,
            pending_check: None,
            udp_target: None,
            udp_refused: None,
            lsl: None,
            lsl_refused: None,
            lsl_open: false,
            lsl_wait: Duration::ZERO,
            stream_time_s: 0.0,
            last_rx: now,
            counts: [Counts::default(); ImuId::COUNT],
            window_start: (now, [Counts::default(); ImuId::COUNT]),
            recent: [Counts::default(); ImuId::COUNT],
            last_publish: now,
            sim_pacing,
            tally: CaptureTally::new(),
            live: true,
            store: None,
            store_uses: Vec::new(),
            mag: mag_calibration::MagOutcome::default(),
        }
    }

    fn run(mut self, commands: &Receiver<Command>, stop: &AtomicBool) {
        while !stop.load(Ordering::Relaxed) {
            loop {
                match commands.try_recv() {
                    Ok(c) => self.handle(c),
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return self.disconnect(),
                }
            }
            if self.conn.is_some() {
                self.poll();
            } else {
                match commands.recv_timeout(Duration::from_millis(100)) {
                    Ok(c) => self.handle(c),
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
                }
            }
            if self.last_publish.elapsed() >= Duration::from_millis(100) {
                self.publish();
            }
        }
        self.disconnect();
    }

    fn set(&self, f: impl FnOnce(&mut Status)) {
        update(&self.status, f);
    }

    /// The link's state, unless live processing failed: that stays on screen (it already says
    /// that data recorded so far is kept).
    fn set_link_state(&self, state: Connection) {
        if !self.queue.failed() {
            self.set(|s| s.connection = state);
        }
    }

    fn handle(&mut self, command: Command) {
        match command {
            Command::Connect(source) => {
                self.disconnect();
                self.connect(source);
            }
            Command::Disconnect => self.disconnect(),
            Command::Apply(setup) => {
                let outcome = self.apply(setup);
                self.set(|s| s.applied = Some(outcome));
            }
            Command::StartRecording { root, meta } => {
                let outcome = self.start_recording(&root, *meta);
                if let Err(e) = outcome {
                    self.set(|s| s.saved = Some(Err(e)));
                }
            }
            Command::Marker(label) => {
                let t = self.stream_time_s - self.recording_started_s;
                self.lsl_marker(format!("marker {label}"));
                if let Some(r) = &mut self.recorder {
                    r.marker(t, &label);
                }
            }
            Command::TaskMarker { id, name, edge } => {
                use crate::recording::session::{TaskEdge, TaskMark};
                let t = self.stream_time_s - self.recording_started_s;
                self.lsl_marker(match edge {
                    TaskEdge::Start => format!("task-start {id}"),
                    TaskEdge::End => format!("task-end {id}"),
                });
                if let Some(r) = &mut self.recorder {
                    r.typed_marker(t, &name, Some(TaskMark { id, edge }));
                }
            }
            Command::AttachmentCheck(result) => {
                self.lsl_marker(if result.passed {
                    "attachment-check passed".to_owned()
                } else {
                    format!("attachment-check failed: {}", result.verdict)
                });
                match &mut self.recorder {
                    Some(r) => r.set_attachment_check(*result),
                    None => self.pending_check = Some(*result),
                }
            }
            Command::CalibrateLive {
                flat_s,
                fist_s,
                passed,
            } => self.queue.control(Work::Calibrate {
                flat_s,
                fist_s,
                passed,
                fingers: self.setup.strip_fingers,
                side: self.setup.side,
            }),
            Command::UseNominalMounting => {
                self.queue.control(Work::UseNominal(LiveMounting::Nominal))
            }
            Command::StopRecording => self.stop_recording(),
            Command::SetUdp(target) => self.set_udp(target),
            Command::SetLsl(options) => {
                self.lsl = options;
                self.open_lsl();
            }
            Command::SetCalibrationStore(store) => self.store = store,
            Command::MagCalibration(c) => self.mag_calibration(c),
        }
        self.publish();
    }

    fn connect(&mut self, source: Source) {
        self.set(|s| {
            s.connection = Connection::Connecting;
            s.applied = None;
        });
        let transport: Result<AnyTransport, String> = match &source {
            Source::Sim(config) => SimTransport::new(config, self.sim_pacing.clone())
                .map(|t| AnyTransport::Sim(Box::new(t)))
                .map_err(|e| format!("the simulator cannot start: {e}")),
            Source::Usb { serial } => {
                UsbTransport::open((!serial.is_empty()).then_some(serial.as_str()))
                    .map(AnyTransport::Usb)
                    .map_err(|e| e.to_string())
            }
        };
        let mut link = match transport {
            Ok(t) => Link::new(t),
            Err(e) => return self.set(|s| s.connection = Connection::Failed(e)),
        };
        // A headless recording starts before the connection: it keeps the handshake's bytes too.
        let recorder = &mut self.recorder;
        let snapshot = match link.handshake(&mut |i| {
            if let Some(r) = recorder.as_mut() {
                r.record(&i);
            }
        }) {
            Ok(s) => s,
            Err(e) => {
                return self.set(|s| {
                    s.connection = Connection::Failed(format!("the base unit did not answer: {e}"))
                });
            }
        };
        let mut snapshot = snapshot;
        self.use_store(&mut snapshot.units);
        let device = link.transport().describe();
        if let Source::Sim(c) = &source {
            // The simulator's strips are where its configuration puts them; start from that.
            self.setup.strip_fingers = c.strip_fingers;
            self.setup.side = c.side;
        }
        let units = snapshot.units.clone();
        let kind = match source {
            Source::Sim(_) => SourceKind::Sim,
            Source::Usb { .. } => SourceKind::Usb,
        };
        // A simulator run as fast as possible waits for the host anyway, so processing may make it
        // wait too; anything in real time skips processing ahead instead.
        self.queue.overflow = match (&source, &self.sim_pacing) {
            (Source::Sim(_), Pacing::AsFastAsPossible) => Overflow::Wait,
            _ => Overflow::Skip,
        };
        self.conn = Some(Connected {
            link,
            source,
            snapshot,
        });
        self.counts = [Counts::default(); ImuId::COUNT];
        self.tally = CaptureTally::new();
        // Another device (or a restarted simulator): its sensors sit differently.
        self.queue.control(Work::UseNominal(LiveMounting::Nominal));
        self.set(|s| {
            s.device = device;
            s.units = units;
            s.source = Some(kind);
        });
        self.open_lsl();
        self.wait_for_lsl_inlets();
        let setup = self.setup.clone();
        let outcome = self.apply(setup);
        let failed = outcome.as_ref().err().cloned();
        self.set(|s| s.applied = Some(outcome));
        match failed {
            None => self.set_link_state(Connection::Streaming),
            Some(e) => self.set(|s| s.connection = Connection::Failed(e)),
        }
    }

    /// Stops streaming, configures every IMU, rebuilds the live chain and streams again.
    fn apply(&mut self, setup: DeviceSetup) -> Result<String, String> {
        let mut meta = setup.meta();
        // The strips' calibration came with the handshake, before this chain existed (or from the
        // local store, which also holds for a unit plugged in again).
        if let Some(conn) = &self.conn {
            meta.units.clone_from(&conn.snapshot.units);
        }
        meta.calibration_store.clone_from(&self.store_uses);
        // Nominal mounting: processing applies a live calibration it holds if every sensor is still
        // on the segment it was made for (it decides, in order with the calibrations it makes).
        let chain = live_chain_for(&meta, None, true, LIVE_ANGLE_RATE_HZ)
            .map_err(|e| format!("the setup cannot be used: {e}"))?;
        self.setup = setup;
        let periods: Vec<Option<f64>> = ImuId::all()
            .map(|imu| {
                self.setup
                    .configs
                    .iter()
                    .find(|(i, c)| *i == imu && c.enabled)
                    .map(|(_, c)| c.period_s())
            })
            .collect();
        self.queue.size_for(&periods);
        // In stream order: items after this belong to the new chain.
        self.chain_active = self.live;
        self.queue.control(Work::Chain {
            chain: self.live.then(|| Box::new(chain)),
            fingers: self.setup.strip_fingers,
            side: self.setup.side,
        });
        self.set(|s| s.setup = self.setup.clone());
        // The link is taken out so that what arrives while reconfiguring goes where a poll sends it:
        // into the recording and through the new live chain, in order, exactly as a replay of the
        // session will read it (the chain starts afresh at the new stream's StreamStarted).
        let Some(mut conn) = self.conn.take() else {
            return Ok("saved; applied when a base unit is connected".into());
        };
        if conn.link.is_connected() && conn.link.is_streaming() {
            let _ = conn.link.stop(&mut |i| self.on_item(&i));
        }
        let configs = self.setup.configs.clone();
        let configured = conn.link.configure(&configs, &mut |i| self.on_item(&i));
        self.stream_time_s = 0.0;
        // A new stream: health counts start afresh (a disabled IMU disappears from the table).
        self.counts = [Counts::default(); ImuId::COUNT];
        self.recent = [Counts::default(); ImuId::COUNT];
        self.window_start = (Instant::now(), self.counts);
        let result = configured.and_then(|()| conn.link.start(&mut |i| self.on_item(&i)));
        self.conn = Some(conn);
        match result {
            Ok(()) => Ok(format!(
                "applied to {} IMUs at stream time 0 s",
                configs.iter().filter(|(_, c)| c.enabled).count()
            )),
            Err(e) => Err(format!("the base unit refused the configuration: {e}")),
        }
    }

    fn disconnect(&mut self) {
        self.stop_recording();
        if self.lsl_open {
            self.queue.control(Work::Lsl(None));
            self.lsl_open = false;
        }
        if let Some(mut conn) = self.conn.take()
            && conn.link.is_connected()
        {
            let _ = conn.link.stop(&mut |_| {});
        }
        self.chain_active = false;
        self.queue.control(Work::Chain {
            chain: None,
            fingers: self.setup.strip_fingers,
            side: self.setup.side,
        });
        self.set(|s| {
            s.connection = Connection::Disconnected;
            s.source = None;
            s.units.clear();
            s.health.clear();
        });
    }

    fn start_recording(
        &mut self,
        root: &std::path::Path,
        mut meta: SessionMeta,
    ) -> Result<(), String> {
        let Some(conn) = &mut self.conn else {
            return Err("connect a base unit before recording".into());
        };
        if self.recorder.is_some() {
            return Ok(());
        }
        let dir = store::create_session_dir(
            root,
            std::time::SystemTime::now(),
            meta.patient_pseudonym.as_deref(),
            meta.task.as_deref(),
        )
        .map_err(|e| format!("cannot create a session in {}: {e}", root.display()))?;
        self.setup.describe_in(&mut meta);
        meta.calibration_store.clone_from(&self.store_uses);
        // A check made before the recording refers to another stream's times: keep its verdict only.
        meta.attachment_check = self.pending_check.take().map(|mut c| {
            c.flat_pose_s = None;
            c
        });
        meta.source = Some(match &conn.source {
            Source::Sim(c) => SessionSource::Sim { config: c.clone() },
            Source::Usb { serial } => SessionSource::Usb {
                serial: (!serial.is_empty()).then(|| serial.clone()),
            },
        });
        let mut recorder = Recorder::create(&dir, meta)
            .map_err(|e| format!("cannot start recording in {}: {e}", dir.display()))?;
        recorder.handshake(&conn.snapshot);
        self.recorder = Some(recorder);
        // A recording starts its own stream, so session time starts at 0 with the file.
        let setup = self.setup.clone();
        let applied = self.apply(setup);
        self.recording_started_s = 0.0;
        self.set(|s| s.applied = Some(applied));
        self.recording_started_markers();
        Ok(())
    }

    /// The LSL markers of a recording's start, at its first sample (stream time 0).
    fn recording_started_markers(&mut self) {
        let Some(r) = &self.recorder else {
            return;
        };
        let name = r
            .dir()
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let task = r.meta().task.clone();
        self.lsl_marker_at(format!("recording-start {name}"), 0.0);
        if let Some(task) = task {
            self.lsl_marker_at(format!("task-start {task}"), 0.0);
        }
    }

    /// Publishes `text` on the LSL marker stream at the newest sample's stream time.
    fn lsl_marker(&mut self, text: String) {
        self.lsl_marker_at(text, self.stream_time_s);
    }

    fn lsl_marker_at(&mut self, text: String, t_s: f64) {
        if self.lsl_open {
            self.queue.control(Work::LslMarker(text, t_s));
        }
    }

    /// Opens the LSL outlets of the connected unit as asked for (or closes them).
    fn open_lsl(&mut self) {
        self.lsl_refused = None;
        if self.lsl_open {
            self.queue.control(Work::Lsl(None));
            self.lsl_open = false;
        }
        let (Some(options), Some(conn)) = (self.lsl, &self.conn) else {
            return;
        };
        match LslPublisher::new(&conn.snapshot.device.serial, LIVE_ANGLE_RATE_HZ, options) {
            Ok(p) => {
                self.queue.control(Work::Lsl(Some(Box::new(p))));
                self.lsl_open = true;
            }
            Err(e) => self.lsl_refused = Some(e.to_string()),
        }
    }

    /// Waits up to `lsl_wait` for an inlet on every LSL stream (so a recording's first sample and
    /// start marker reach a reader that was started for it).
    fn wait_for_lsl_inlets(&mut self) {
        if !self.lsl_open || self.lsl_wait.is_zero() {
            return;
        }
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        self.queue.control(Work::WaitLsl(self.lsl_wait, tx));
        let _ = rx.recv_timeout(self.lsl_wait + Duration::from_secs(5));
    }

    fn stop_recording(&mut self) {
        let Some(task) = self.recorder.as_ref().map(|r| r.meta().task.clone()) else {
            return;
        };
        if let Some(task) = task {
            self.lsl_marker(format!("task-end {task}"));
        }
        self.lsl_marker("recording-stop".to_owned());
        let bias: Vec<crate::recording::session::GyroBiasEntry> = self
            .health()
            .into_iter()
            .filter_map(|h| {
                Some(crate::recording::session::GyroBiasEntry {
                    imu: ImuId::new(h.imu)?,
                    bias_deg_s: h.gyr_bias_deg_s,
                    sigma_deg_s: h.gyr_bias_sigma_deg_s,
                })
            })
            .collect();
        let Some(mut recorder) = self.recorder.take() else {
            return;
        };
        recorder.set_gyro_bias(bias);
        let dir = recorder.dir().to_owned();
        let duration = self.stream_time_s - self.recording_started_s;
        let outcome = recorder
            .finish(Some(duration))
            .map(|_| dir.clone())
            .map_err(|e| format!("{e}; what was recorded before is kept in {}", dir.display()));
        self.set(|s| {
            s.saved = Some(outcome);
            s.recording = None;
        });
    }

    fn set_udp(&mut self, target: Option<String>) {
        self.udp_target = None;
        self.udp_refused = None;
        self.queue.control(Work::Udp(None));
        if let Some(t) = target {
            match StreamTarget::parse(&t).and_then(AngleStreamer::new) {
                Ok(s) => {
                    self.udp_target = Some(s.target().clone());
                    self.queue.control(Work::Udp(Some(s)));
                }
                Err(e) => {
                    self.udp_refused = Some(UdpStatus::Refused {
                        target: t,
                        reason: e.to_string(),
                    })
                }
            }
        }
    }

    fn poll(&mut self) {
        // The link is taken out for the poll so each item is recorded and processed inside the
        // callback, without copying the received bytes.
        let Some(mut conn) = self.conn.take() else {
            return;
        };
        let mut lost: Option<String> = None;
        let mut restored = false;
        conn.link.poll(READ_TIMEOUT, &mut |i| {
            match &i {
                LinkItem::LinkLost(e) | LinkItem::Retrying(e) => {
                    lost.get_or_insert_with(|| e.to_string());
                }
                LinkItem::LinkRestored => restored = true,
                _ => {}
            }
            self.on_item(&i);
        });
        let connected = conn.link.is_connected();
        self.conn = Some(conn);
        if let Some(r) = &mut self.recorder {
            r.flush_if_due();
        }
        if let Some(e) = lost {
            self.set_link_state(Connection::Reconnecting(e));
        } else if connected && restored {
            self.set_link_state(Connection::Streaming);
        }
    }

    /// One link item: into the recording, then into the health counts and the live chain.
    /// Must not touch `self.conn` (it is out for the poll).
    fn on_item(&mut self, item: &LinkItem<'_>) {
        if let Some(r) = &mut self.recorder {
            r.record(item);
        }
        self.tally.on_item(item, &self.setup.configs);
        match item {
            LinkItem::Received(_) => self.last_rx = Instant::now(),
            LinkItem::Decoded(d) => self.on_decoded(d),
            _ => {}
        }
    }

    fn on_decoded(&mut self, d: &Decoded) {
        match d {
            Decoded::Message(DeviceMessage::ImuData(data)) => {
                let c = &mut self.counts[data.imu.index()];
                c.samples += data.records.len() as u64;
                let period = self
                    .setup
                    .configs
                    .iter()
                    .find(|(i, _)| *i == data.imu)
                    .map_or(1e-3, |(_, c)| c.period_s());
                self.stream_time_s = self
                    .stream_time_s
                    .max((f64::from(data.first_index) + data.records.len() as f64) * period);
            }
            Decoded::Gap(g) => self.counts[g.imu.index()].lost += u64::from(g.lost),
            _ => {}
        }
        if self.chain_active {
            self.queue.item(d, self.last_rx);
        }
    }

    fn publish(&mut self) {
        self.last_publish = Instant::now();
        let (t0, before) = self.window_start;
        let dt = t0.elapsed().as_secs_f64();
        if dt >= 1.0 {
            for (k, c) in self.counts.iter().enumerate() {
                // Saturation totals come from processing, which may still report the previous
                // stream's chain for a moment after a restart reset the counts.
                self.recent[k] = Counts {
                    samples: c.samples.saturating_sub(before[k].samples),
                    lost: c.lost.saturating_sub(before[k].lost),
                    saturated: c.saturated.saturating_sub(before[k].saturated),
                };
            }
            self.recent.iter_mut().for_each(|c| {
                c.samples = (c.samples as f64 / dt).round() as u64;
            });
            self.window_start = (Instant::now(), self.counts);
        }
        let health = self.health();
        let recording = self.recorder.as_ref().map(|r| RecordingStatus {
            dir: r.dir().to_owned(),
            started_stream_s: self.recording_started_s,
            elapsed_s: self.stream_time_s - self.recording_started_s,
            bytes: r.rx_bytes(),
            markers: r.meta().markers.len(),
            error: r.error().map(|e| {
                format!(
                    "writing stopped: {}. Everything recorded before is kept in {}",
                    crate::words::io_words(e),
                    r.dir().display()
                )
            }),
        });
        let view = lock(&self.view).clone();
        let udp = match (&self.udp_refused, &self.udp_target) {
            (Some(refused), _) => Some(refused.clone()),
            (None, Some(target)) => Some(UdpStatus::Sending {
                target: target.clone(),
                counts: view.udp.unwrap_or_default(),
            }),
            (None, None) => None,
        };
        let lsl = match (&self.lsl_refused, self.lsl) {
            (Some(why), _) => Some(LslStatus::Refused(why.clone())),
            (None, Some(options)) => Some(match &view.lsl {
                Some((source_id, counts, consumers)) if self.lsl_open => LslStatus::Publishing {
                    source_id: source_id.clone(),
                    quaternions: options.quaternions,
                    counts: *counts,
                    consumers: *consumers,
                },
                _ => LslStatus::Waiting,
            }),
            (None, None) => None,
        };
        let (t, skips) = (self.stream_time_s, self.queue.skips);
        let mag = self.mag.status(view.mag.as_ref());
        let store_uses = self.store_uses.clone();
        self.set(|s| {
            s.mag_calibration = mag;
            s.calibration_store = store_uses;
            s.lsl = lsl;
            s.stream_time_s = t;
            s.health = health;
            s.recording = recording;
            s.udp = udp;
            s.frames_dropped = view.frames_dropped;
            s.live_skips = skips;
        });
    }

    fn health(&mut self) -> Vec<ImuHealth> {
        let Some(channels) = lock(&self.view).channels.clone() else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for (imu, config) in &self.setup.configs {
            let k = imu.index();
            if self.counts[k].samples == 0 {
                continue;
            }
            let Some(status) = channels.get(k) else {
                continue;
            };
            let saturated = status.counts.acc_saturated + status.counts.gyr_saturated;
            self.counts[k].saturated = saturated;
            out.push(ImuHealth {
                imu: imu.raw(),
                location: imu.label(),
                segment: handmocap_core::pipeline::segment_for(*imu, &self.setup.strip_fingers),
                rate_hz: self.recent[k].samples as f64,
                expected_hz: config.rate_hz(),
                lost_recent: self.recent[k].lost,
                lost_total: self.counts[k].lost,
                saturated_recent: self.recent[k].saturated,
                mag_disturbed: status.filter.mag_disturbance_detected,
                mag_stale: status.filter.mag_stale,
                at_rest: status.filter.rest_detected,
                gyr_bias_deg_s: status.filter.gyr_bias_rad_s.to_array().map(f64::to_degrees),
                gyr_bias_sigma_deg_s: status.filter.gyr_bias_sigma_rad_s.to_degrees(),
            });
        }
        out
    }
}

/// What `handmocap record` asks of the service: a session at `dir` from `source` with `setup`, for
/// `seconds` of stream time, optionally streaming the live angles over UDP.
#[derive(Clone, Debug)]
pub struct HeadlessRecording {
    pub source: Source,
    pub setup: DeviceSetup,
    /// The session directory; created if missing.
    pub dir: PathBuf,
    /// The session's metadata (pseudonym, task, source, …); the setup fills its configuration.
    pub meta: SessionMeta,
    pub seconds: f64,
    /// `udp://HOST:PORT[?…]` for the live angles (docs/STREAM.md).
    pub udp: Option<String>,
    /// Publish on the Lab Streaming Layer (docs/STREAM.md).
    pub lsl: Option<LslOptions>,
    /// Wait this long at most for an inlet on every LSL stream before the stream starts.
    pub lsl_wait: Duration,
    /// How the simulator's device time runs (as fast as the machine allows, or in real time).
    pub sim_pacing: Pacing,
    /// The local calibration store: a calibration it holds for a unit replaces the unit's flash
    /// contents for the whole recording, as in the app (`None`: the flash contents).
    pub calibration_store: Option<CalibrationStore>,
}

/// Why a headless recording ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeadlessEnd {
    /// It reached the stream time asked for.
    Duration,
    /// No sample arrived for 30 s (device time where the transport has a clock).
    NoData,
    /// The progress callback asked to stop.
    Cancelled,
}

/// What a headless recording did.
#[derive(Debug)]
pub struct HeadlessOutcome {
    pub end: HeadlessEnd,
    pub dir: PathBuf,
    pub snapshot: DeviceSnapshot,
    /// Everything decoded while recording, for the summary line and for tests.
    pub tally: CaptureTally,
    /// The UDP output at the end, if one was asked for.
    pub udp: Option<UdpStatus>,
    /// The LSL outlets at the end, if asked for.
    pub lsl: Option<LslStatus>,
    /// What live processing (the UDP output's) skipped to keep up in real time; the session has all.
    pub live_skips: LiveSkips,
    /// The simulated base unit, with its ground truth and its own log, if it was the source.
    pub sim: Option<Box<SimTransport>>,
    /// The calibrations of the local store the recording used in place of the units' flash
    /// contents (also in the session's metadata).
    pub stored_calibrations: Vec<StoredCalibrationUse>,
    /// Why the store could not be used for a unit (a damaged file, another number of sensors):
    /// that unit's flash calibration was used.
    pub calibration_store_error: Option<String>,
}

/// Why a headless recording could not be made; what was recorded before the failure is kept.
#[derive(Debug, thiserror::Error)]
pub enum HeadlessError {
    #[error(transparent)]
    Record(#[from] crate::recording::RecordError),
    #[error("{0}")]
    Connect(String),
    #[error("{0}")]
    Udp(String),
    #[error("{0}")]
    Lsl(String),
    #[error("{0}")]
    Finish(String),
}

/// How long a headless recording's LSL outlets stay open after its end, for inlets to read the end.
const LSL_LINGER: Duration = Duration::from_millis(1500);

/// Stop a headless recording when no sample arrived for this long.
const NO_DATA_LIMIT: Duration = Duration::from_secs(30);

/// Records a session on the caller's thread with the same connection, live chain, recorder and UDP
/// output as the app's device thread (the same code: [`DeviceThread`]), so `handmocap record` and
/// the app cannot drift apart. The stream is recorded from its first byte, handshake included.
/// `progress` sees the tally about once per stream second and may return `false` to stop.
pub fn record_headless(
    plan: HeadlessRecording,
    progress: &mut dyn FnMut(&CaptureTally) -> bool,
) -> Result<HeadlessOutcome, HeadlessError> {
    // Nobody watches live frames here: they are dropped (and counted) as a full queue's are.
    let (frames, _unwatched) = std::sync::mpsc::sync_channel(1);
    let shared = Arc::new(Mutex::new(Shared::default()));
    let mut t = DeviceThread::new(shared.clone(), frames, plan.sim_pacing.clone(), None);
    t.setup = plan.setup.clone();
    // The live chain costs a filter per IMU; without a UDP output nobody sees its angles.
    t.live = plan.udp.is_some() || plan.lsl.is_some();
    t.lsl = plan.lsl;
    t.lsl_wait = plan.lsl_wait;
    if plan.udp.is_some() {
        t.set_udp(plan.udp.clone());
        if let Some(refused) = t.udp_refused.take() {
            return Err(HeadlessError::Udp(refused.to_string()));
        }
    }
    let mut meta = plan.meta;
    plan.setup.describe_in(&mut meta);
    t.recorder = Some(Recorder::create(&plan.dir, meta)?);
    let sim_config = match &plan.source {
        Source::Sim(c) => Some(c.clone()),
        Source::Usb { .. } => None,
    };
    t.store = plan.calibration_store;
    t.connect(plan.source);
    let failed = match &lock(&shared).status.connection {
        Connection::Failed(e) => Some(e.clone()),
        _ => None,
    };
    if let Some(e) = failed {
        t.stop_recording();
        return Err(HeadlessError::Connect(e));
    }
    if let (Some(r), Some(conn)) = (&mut t.recorder, &t.conn) {
        r.handshake(&conn.snapshot);
        r.set_calibration_store(t.store_uses.clone());
    }
    if let Some(why) = t.lsl_refused.take() {
        t.stop_recording();
        return Err(HeadlessError::Lsl(why));
    }
    t.recording_started_markers();
    let device_time = |t: &DeviceThread| {
        t.conn
            .as_ref()
            .and_then(|c| c.link.transport().device_time_s())
    };
    let mut last_progress = 0.0;
    let mut last_samples = 0u64;
    let mut last_data = (Instant::now(), device_time(&t));
    let end = loop {
        t.poll();
        if t.tally.stream_time_s >= plan.seconds {
            break HeadlessEnd::Duration;
        }
        let samples: u64 = t.tally.acc_gyr.iter().sum();
        if samples != last_samples {
            last_samples = samples;
            last_data = (Instant::now(), device_time(&t));
        }
        let stalled = match (device_time(&t), last_data.1) {
            (Some(now), Some(then)) => now - then > NO_DATA_LIMIT.as_secs_f64(),
            _ => last_data.0.elapsed() > NO_DATA_LIMIT,
        };
        if stalled {
            break HeadlessEnd::NoData;
        }
        if t.tally.stream_time_s - last_progress >= 1.0 {
            last_progress = t.tally.stream_time_s;
            if !progress(&t.tally) {
                break HeadlessEnd::Cancelled;
            }
        }
    };
    // The end of the stream is the recording's too, and goes where a poll sends it (the recording,
    // the live chain and UDP), so what was streamed equals a replay of the session. A unit that no
    // longer answers must not cost the recording, so a failed stop is only the end of the bytes.
    if let Some(mut conn) = t.conn.take() {
        if conn.link.is_connected() {
            let _ = conn.link.stop(&mut |i| t.on_item(&i));
        }
        t.conn = Some(conn);
    }
    // Everything streamed is sent before the counts are read.
    t.queue.flush(Duration::from_secs(30));
    // Session time is stream time: the recording started with the stream.
    t.stream_time_s = t.tally.stream_time_s;
    t.recording_started_s = 0.0;
    if let (Some(config), Some(r)) = (&sim_config, &mut t.recorder) {
        mark_simulated_tasks(config, r, t.stream_time_s);
    }
    t.publish();
    t.stop_recording();
    if t.lsl_open {
        // The stop marker goes out, and the inlets get a moment to take the last samples before the
        // outlets close.
        t.queue.flush(Duration::from_secs(5));
        t.publish();
        std::thread::sleep(LSL_LINGER);
        t.queue.control(Work::Lsl(None));
        t.lsl_open = false;
    }
    let saved = lock(&shared).status.saved.clone();
    let lsl = lock(&shared).status.lsl.clone();
    let udp = lock(&shared).status.udp.clone();
    let live_skips = lock(&shared).status.live_skips;
    let calibration_store_error = lock(&shared).status.calibration_store_error.clone();
    let dir = match saved {
        Some(Ok(dir)) => dir,
        Some(Err(e)) => return Err(HeadlessError::Finish(e)),
        None => plan.dir,
    };
    let conn = t.conn.take();
    let snapshot = conn.as_ref().map(|c| c.snapshot.clone());
    let sim = conn.and_then(|c| match c.link.into_transport() {
        AnyTransport::Sim(sim) => Some(sim),
        AnyTransport::Usb(_) => None,
    });
    Ok(HeadlessOutcome {
        end,
        dir,
        snapshot: snapshot
            .ok_or_else(|| HeadlessError::Connect("the base unit went away".into()))?,
        tally: std::mem::take(&mut t.tally),
        udp,
        lsl,
        live_skips,
        sim,
        stored_calibrations: std::mem::take(&mut t.store_uses),
        calibration_store_error,
    })
}

/// An assessment scenario's tasks as typed markers (start and end of each task the recording
/// reached), and its protocol, as the Assessment screen marks them live.
fn mark_simulated_tasks(config: &SimConfig, r: &mut Recorder, recorded_s: f64) {
    use crate::recording::session::{TaskEdge, TaskMark};
    let (Some(protocol), Ok(scenario)) = (config.scenario.protocol(), config.scenario()) else {
        return;
    };
    r.set_protocol(&protocol.id);
    for span in scenario.task_spans() {
        if span.start_s >= recorded_s {
            break;
        }
        let mark = |edge| {
            Some(TaskMark {
                id: span.id.clone(),
                edge,
            })
        };
        r.typed_marker(span.start_s, &span.name, mark(TaskEdge::Start));
        r.typed_marker(span.end_s.min(recorded_s), &span.name, mark(TaskEdge::End));
    }
}

/// Records `seconds` of the simulated base unit (every IMU at the default configuration, as fast as
/// the machine allows) into a new session at `dir` through [`record_headless`]: the recordings of
/// tests and tools are made as `handmocap record` makes them.
pub fn record_simulated(
    dir: &std::path::Path,
    config: &SimConfig,
    seconds: f64,
) -> Result<HeadlessOutcome, HeadlessError> {
    record_headless(
        HeadlessRecording {
            source: Source::Sim(config.clone()),
            setup: DeviceSetup {
                strip_fingers: config.strip_fingers,
                side: config.side,
                hand_length_m: Some(config.hand_length_m),
                hand_breadth_m: Some(config.hand_breadth_m),
                ..DeviceSetup::default()
            },
            dir: dir.to_owned(),
            meta: SessionMeta {
                source: Some(SessionSource::Sim {
                    config: config.clone(),
                }),
                ..SessionMeta::default()
            },
            seconds,
            udp: None,
            lsl: None,
            lsl_wait: Duration::ZERO,
            sim_pacing: Pacing::AsFastAsPossible,
            calibration_store: None,
        },
        &mut |_| true,
    )
}

/// The live path run offline: the simulator's bytes for `seconds` through the same decoder and live
/// chain as the device thread, with the strips assigned to `assigned` fingers (what the user set up,
/// which may differ from where the simulator put them), giving the frames the UI would have received
/// and the status it would show at the end. A known, repeatable state for snapshot tests.
pub fn replay_offline(
    config: &SimConfig,
    assigned: [Option<Finger>; 5],
    seconds: f64,
) -> Result<(Status, Vec<LiveFrame>), String> {
    replay_offline_inner(config, assigned, seconds, false)
}

/// As [`replay_offline`], with a magnetometer calibration of every sensor taken over the whole
/// replay and stopped at its end (the Setup screen's state just before Save).
pub fn replay_offline_calibrating_magnetometers(
    config: &SimConfig,
    seconds: f64,
) -> Result<(Status, Vec<LiveFrame>), String> {
    replay_offline_inner(config, config.strip_fingers, seconds, true)
}

fn replay_offline_inner(
    config: &SimConfig,
    assigned: [Option<Finger>; 5],
    seconds: f64,
    calibrate_magnetometers: bool,
) -> Result<(Status, Vec<LiveFrame>), String> {
    let mut probe =
        Link::new(SimTransport::new(config, Pacing::AsFastAsPossible).map_err(|e| e.to_string())?);
    let snapshot = probe.handshake(&mut |_| {}).map_err(|e| e.to_string())?;
    let bytes = crate::device::sim::received_bytes(config, ImuConfig::default(), seconds)
        .map_err(|e| e.to_string())?;
    let (tx, rx) = std::sync::mpsc::sync_channel(FRAME_QUEUE);
    let mut t = DeviceThread::with_processing(
        Arc::new(Mutex::new(Shared::default())),
        tx,
        Pacing::AsFastAsPossible,
        None,
        true,
    );
    t.setup.strip_fingers = assigned;
    t.setup.side = config.side;
    let meta = SessionMeta {
        units: snapshot.units.clone(),
        ..t.setup.meta()
    };
    let chain = live_chain_for(&meta, None, true, LIVE_ANGLE_RATE_HZ).map_err(|e| e.to_string())?;
    t.chain_active = true;
    t.queue.control(Work::Chain {
        chain: Some(Box::new(chain)),
        fingers: assigned,
        side: config.side,
    });
    if calibrate_magnetometers {
        let imus = ImuId::all()
            .filter(|i| {
                snapshot
                    .units
                    .iter()
                    .any(|u| u.present && u.slot == i.slot())
            })
            .collect();
        t.mag_calibration(MagCalibrationCommand::Start(imus));
    }
    let mut decoder = handmocap_protocol::StreamDecoder::new();
    let mut frames = Vec::new();
    for chunk in bytes.chunks(4096) {
        t.last_rx = Instant::now();
        decoder.push(chunk);
        while let Some(d) = decoder.next_item() {
            t.on_decoded(&d);
        }
        frames.extend(rx.try_iter());
    }
    if calibrate_magnetometers {
        t.mag_calibration(MagCalibrationCommand::Stop);
    }
    t.queue.flush(Duration::ZERO);
    let _ = t.health();
    // The rate over the stream time the samples cover (the last transfers run a little past `seconds`).
    let covered_s = if t.stream_time_s > 0.0 {
        t.stream_time_s
    } else {
        seconds
    };
    for (k, c) in t.counts.iter().enumerate() {
        t.recent[k] = Counts {
            samples: (c.samples as f64 / covered_s).round() as u64,
            lost: 0,
            saturated: c.saturated,
        };
    }
    let status = Status {
        connection: Connection::Streaming,
        device: probe.transport().describe(),
        source: Some(SourceKind::Sim),
        units: snapshot.units,
        setup: t.setup.clone(),
        applied: Some(Ok("applied to 17 IMUs at stream time 0 s".into())),
        stream_time_s: t.stream_time_s,
        health: t.health(),
        mag_calibration: t.mag.status(lock(&t.view).mag.as_ref()),
        ..Status::default()
    };
    Ok((status, frames))
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;
    use crate::device::sim::{ScenarioKind, SimClock};

    /// The service on a simulator whose device time runs only when the test lets it: tests wait for
    /// states of the stream, not for wall-clock time, so a loaded machine cannot make them flaky.
    struct Rig {
        backend: Backend,
        clock: SimClock,
    }

    impl std::ops::Deref for Rig {
        type Target = Backend;
        fn deref(&self) -> &Backend {
            &self.backend
        }
    }

    impl Rig {
        fn start() -> Rig {
            let clock = SimClock::new();
            let backend = Backend::start_with(Some(sim()), Pacing::Stepped(clock.clone()));
            Rig { backend, clock }
        }

        /// Lets device time run `ms` further, at about the pace of the wall clock (for what the
        /// service does on wall-clock periods, such as publishing the status every 100 ms).
        fn run_ms(&self, ms: u64) {
            for _ in 0..ms / 10 {
                self.clock.advance_ms(10);
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }

    /// Advances device time (10 ms per 1 ms) until the status satisfies `ok`.
    fn wait_for(rig: &Rig, what: &str, ok: impl Fn(&Status) -> bool) -> Status {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let s = rig.status();
            if ok(&s) {
                return s;
            }
            assert!(
                Instant::now() < deadline,
                "timed out waiting for {what}: {s:?}"
            );
            rig.clock.advance_ms(10);
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// A service streaming from the simulator.
    fn streaming_sim() -> Rig {
        let rig = Rig::start();
        wait_for(&rig, "streaming", |s| s.connection == Connection::Streaming);
        rig
    }

    fn sim() -> Source {
        Source::Sim(SimConfig {
            scenario: ScenarioKind::Fist,
            ..SimConfig::default()
        })
    }

    /// A gate a test holds shut to stall live processing, and opens to let it run.
    #[derive(Clone, Default)]
    struct Gate(Arc<(Mutex<bool>, std::sync::Condvar)>);

    impl Gate {
        fn hook(&self) -> Hook {
            let gate = self.clone();
            Arc::new(move || {
                let (open, changed) = &*gate.0;
                let mut o = lock(open);
                while !*o {
                    o = changed.wait(o).unwrap_or_else(|e| e.into_inner());
                }
            })
        }

        fn open(&self) {
            *lock(&self.0.0) = true;
            self.0.1.notify_all();
        }
    }

    /// Opens the gate when the test ends, also by a failed assertion, so the backend can stop.
    struct OpenOnDrop(Gate);

    impl Drop for OpenOnDrop {
        fn drop(&mut self) {
            self.0.open();
        }
    }

    #[test]
    fn stalled_processing_skips_the_live_view_ahead_and_the_recording_keeps_every_sample() {
        let root = tempfile::tempdir().unwrap();
        let gate = Gate::default();
        let _open_at_the_end = OpenOnDrop(gate.clone());
        let clock = SimClock::new();
        let backend = Rig {
            backend: Backend::start_inner(
                Some(sim()),
                Pacing::Stepped(clock.clone()),
                Some(gate.hook()),
            ),
            clock,
        };
        wait_for(&backend, "streaming", |s| {
            s.connection == Connection::Streaming && s.stream_time_s > 0.0
        });
        backend.send(Command::StartRecording {
            root: root.path().to_owned(),
            meta: Box::new(SessionMeta::default()),
        });
        // Processing takes nothing for 8 s of stream while the unit streams 17 IMUs at 1 kHz: the
        // queue holds 5 s of that, then the device thread skips ahead for processing.
        wait_for(&backend, "8 s recorded", |s| {
            s.recording.as_ref().is_some_and(|r| r.elapsed_s >= 8.0)
        });
        // Device time stands still from here until processing has drained its queue (however slow
        // this machine is); then the next data the unit sends ends the skip.
        std::thread::sleep(Duration::from_millis(300));
        let before = backend.status();
        assert_eq!(before.live_skips.times, 0, "nothing skipped yet");
        let stalled_s = before.recording.as_ref().map_or(0.0, |r| r.elapsed_s);
        gate.open();
        let mut quiet = 0;
        while quiet < 6 {
            std::thread::sleep(Duration::from_millis(50));
            let mut any = false;
            backend.drain_frames(|_| any = true);
            quiet = if any { 0 } else { quiet + 1 };
        }
        let s = wait_for(&backend, "processing caught up", |s| s.live_skips.times > 0);
        let skips = s.live_skips;
        // What did not fit into the queue was skipped: the stream while processing stood still
        // less the queue's 5 s (and less the little stream before the recording the queue held).
        let expected_s = stalled_s - QUEUE_SECONDS;
        assert!(
            skips.stream_s > expected_s - 0.5 && skips.stream_s < expected_s + 0.5,
            "skipped {skips:?}, expected about {expected_s:.2} s"
        );
        // The live view is current again: frames arrive for the latest stream time.
        let latest = std::cell::Cell::new(0.0f64);
        let s = wait_for(&backend, "fresh frames", |s| {
            backend.drain_frames(|f| latest.set(latest.get().max(f.t_s)));
            latest.get() > s.stream_time_s - 1.0 && s.stream_time_s > 9.0
        });
        let latest = latest.get();
        backend.send(Command::StopRecording);
        let dir = wait_for(&backend, "saved", |s| s.saved.is_some())
            .saved
            .unwrap()
            .unwrap();
        // The recording is complete: no sample lost, every IMU's count the stream time's.
        let summary = crate::recording::summary::summarize(&dir).unwrap();
        assert!(summary.gaps.is_empty(), "{:?}", summary.gaps);
        assert_eq!(summary.imus.len(), ImuId::COUNT);
        for imu in &summary.imus {
            let expected = summary.duration_s * 1000.0;
            assert!(
                (imu.acc_samples as f64 - expected).abs() <= 60.0,
                "IMU {}: {} samples over {:.2} s",
                imu.id,
                imu.acc_samples,
                summary.duration_s
            );
        }
        println!(
            "skipped {} time(s), {} samples = {:.2} s of stream; recording {:.2} s complete; \
             live view at {latest:.2} s of {:.2} s",
            skips.times, skips.samples, skips.stream_s, summary.duration_s, s.stream_time_s
        );
    }

    #[test]
    fn a_headless_recording_says_why_it_could_not_start_and_stops_at_its_duration() {
        let root = tempfile::tempdir().unwrap();
        let plan = |dir: &str, udp: Option<&str>| HeadlessRecording {
            source: sim(),
            setup: DeviceSetup::default(),
            dir: root.path().join(dir),
            meta: SessionMeta::default(),
            seconds: 1.5,
            udp: udp.map(str::to_owned),
            lsl: None,
            lsl_wait: Duration::ZERO,
            sim_pacing: Pacing::AsFastAsPossible,
            calibration_store: None,
        };
        let refused = record_headless(plan("a", Some("udp://nowhere")), &mut |_| true);
        assert!(
            matches!(&refused, Err(HeadlessError::Udp(e)) if e.contains("udp://nowhere")),
            "{refused:?}"
        );
        let mut progress = Vec::new();
        let done = record_headless(plan("b", None), &mut |t| {
            progress.push(t.stream_time_s);
            true
        })
        .unwrap();
        assert_eq!(done.end, HeadlessEnd::Duration);
        // Polls deliver whole transfers: the last one may run a little past the duration.
        assert!(
            (1.5..1.6).contains(&done.tally.stream_time_s),
            "{}",
            done.tally.stream_time_s
        );
        assert_eq!(progress.len(), 1, "{progress:?}");
        let meta = SessionMeta::read(&done.dir).unwrap();
        assert!(meta.closed_cleanly && meta.device.is_some() && !meta.units.is_empty());
        assert!(done.sim.is_some_and(|s| s.unit().truth().is_none()));
        // A cancelled one keeps what it recorded.
        let cancelled = record_headless(plan("c", None), &mut |_| false).unwrap();
        assert_eq!(cancelled.end, HeadlessEnd::Cancelled);
        assert!(SessionMeta::read(&cancelled.dir).unwrap().closed_cleanly);
    }

    #[test]
    fn the_status_is_copied_only_when_the_device_thread_changed_it() {
        let backend = Rig::start();
        wait_for(&backend, "streaming", |s| {
            s.connection == Connection::Streaming && s.stream_time_s > 0.3
        });
        let (mut status, mut seen) = (Status::default(), 0);
        backend.refresh_status(&mut status, &mut seen);
        assert!(seen > 0 && status.stream_time_s > 0.3, "{seen} {status:?}");
        assert_eq!(status, backend.status());
        // No change since: the copy is left alone (marked, so a copy would show).
        let revision = lock(&backend.status).revision;
        let mut unchanged = status.clone();
        unchanged.device = "marked".into();
        let mut same = revision;
        backend.refresh_status(&mut unchanged, &mut same);
        if lock(&backend.status).revision == revision {
            assert_eq!(unchanged.device, "marked");
        }
        // The device thread publishes every 100 ms while streaming: a new revision, a new copy.
        let t0 = status.stream_time_s;
        backend.run_ms(350);
        backend.refresh_status(&mut unchanged, &mut same);
        assert!(same > revision, "{same} {revision}");
        assert_ne!(unchanged.device, "marked");
        assert!(
            unchanged.stream_time_s > t0,
            "{} {t0}",
            unchanged.stream_time_s
        );
    }

    #[test]
    fn a_passed_check_calibrates_the_live_angles_until_the_strips_change() {
        let backend = Rig::start();
        wait_for(&backend, "2 s of stream", |s| {
            s.connection == Connection::Streaming && s.stream_time_s > 2.0
        });
        // Outside the window (this stream has no data at 50 s): refused, nominal kept.
        backend.send(Command::CalibrateLive {
            flat_s: [50.0, 52.0],
            fist_s: None,
            passed: true,
        });
        let s = wait_for(&backend, "a refusal", |s| {
            matches!(s.mounting, LiveMounting::NotCalibrated(_))
        });
        let LiveMounting::NotCalibrated(why) = &s.mounting else {
            unreachable!()
        };
        assert!(why.contains("50.0-52.0 s"), "{why}");
        backend.send(Command::CalibrateLive {
            flat_s: [0.5, 1.5],
            fist_s: None,
            passed: true,
        });
        let s = wait_for(&backend, "a calibration", |s| {
            matches!(s.mounting, LiveMounting::FromCheck { .. })
        });
        let LiveMounting::FromCheck {
            flat_s,
            largest_correction_deg,
            ..
        } = s.mounting
        else {
            unreachable!()
        };
        assert_eq!(flat_s, [0.5, 1.5]);
        assert!(largest_correction_deg.is_finite() && largest_correction_deg < 45.0);
        // Re-applying the same setup (as a recording does) keeps it ...
        backend.send(Command::Apply(s.setup.clone()));
        backend.run_ms(300);
        assert!(matches!(
            backend.status().mounting,
            LiveMounting::FromCheck { .. }
        ));
        // ... moving a strip to another finger does not.
        let mut moved = s.setup.clone();
        moved.strip_fingers.swap(1, 2);
        backend.send(Command::Apply(moved));
        let s = wait_for(&backend, "the calibration dropped", |s| {
            matches!(s.mounting, LiveMounting::NotCalibrated(_))
        });
        assert!(format!("{:?}", s.mounting).contains("strips"));
        // A failed check never calibrates; the button returns to the nominal layout.
        backend.send(Command::CalibrateLive {
            flat_s: [0.1, 0.2],
            fist_s: None,
            passed: false,
        });
        let s = wait_for(&backend, "a failed check's note", |s| {
            format!("{:?}", s.mounting).contains("did not pass")
        });
        assert!(matches!(s.mounting, LiveMounting::NotCalibrated(_)));
        backend.send(Command::UseNominalMounting);
        wait_for(&backend, "nominal", |s| s.mounting == LiveMounting::Nominal);
    }

    #[test]
    fn the_simulator_streams_frames_and_every_imu_reports_its_health() {
        let backend = Rig::start();
        let s = wait_for(&backend, "17 healthy IMUs", |s| {
            s.connection == Connection::Streaming
                && s.health.len() == ImuId::COUNT
                && s.health.iter().all(|h| h.rate_hz > 900.0)
        });
        assert!(
            s.health
                .iter()
                .all(|h| h.expected_hz == 1000.0 && h.lost_total == 0)
        );
        assert_eq!(s.units.iter().filter(|u| u.present).count(), 7);
        let mut n = 0;
        let mut last = None;
        backend.drain_frames(|f| {
            n += 1;
            last = Some(f);
        });
        assert!(n > 50, "{n} frames");
        let f = last.unwrap();
        assert!(
            f.angles
                .get(handmocap_core::anatomy::Joint::Mcp(Finger::Index))
                .is_some()
        );
        assert!(f.arrived.elapsed() < Duration::from_secs(1));
        backend.send(Command::Disconnect);
        wait_for(&backend, "disconnect", |s| {
            s.connection == Connection::Disconnected
        });
    }

    #[test]
    fn a_recording_keeps_markers_and_the_attachment_check_and_closes_cleanly() {
        let root = tempfile::tempdir().unwrap();
        let backend = streaming_sim();
        let check = AttachmentCheckResult {
            flat_pose_s: Some([0.5, 2.0]),
            fist_pose_s: None,
            passed: true,
            verdict: "All 17 sensors sit as expected.".into(),
            findings: Vec::new(),
        };
        backend.send(Command::StartRecording {
            root: root.path().to_owned(),
            meta: Box::new(SessionMeta {
                task: Some("fist".into()),
                ..SessionMeta::default()
            }),
        });
        wait_for(&backend, "1 s recorded", |s| {
            s.recording.as_ref().is_some_and(|r| r.elapsed_s > 1.0)
        });
        backend.send(Command::Marker("first".into()));
        backend.send(Command::AttachmentCheck(Box::new(check.clone())));
        wait_for(&backend, "2 s recorded", |s| {
            s.recording
                .as_ref()
                .is_some_and(|r| r.elapsed_s > 2.0 && r.markers == 1)
        });
        backend.send(Command::StopRecording);
        let s = wait_for(&backend, "saved", |s| s.saved.is_some());
        let dir = s.saved.unwrap().unwrap();
        let meta = SessionMeta::read(&dir).unwrap();
        assert!(meta.closed_cleanly);
        assert_eq!(meta.task.as_deref(), Some("fist"));
        assert_eq!(meta.attachment_check, Some(check));
        assert_eq!(meta.markers.len(), 1);
        // The gyroscope biases the live filters learned are stored, one per streaming IMU, within
        // the simulator's residual biases (below 1 °/s).
        assert_eq!(meta.gyro_bias.len(), ImuId::COUNT, "{:?}", meta.gyro_bias);
        for b in &meta.gyro_bias {
            let m = b.bias_deg_s.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(
                m.is_finite() && m < 1.5 && b.sigma_deg_s.is_finite(),
                "{b:?}"
            );
        }
        let m = &meta.markers[0];
        assert!(m.t_s > 1.0 && m.t_s < 2.5, "{}", m.t_s);
        assert!(meta.duration_s.unwrap() > 2.0);
        // The recording is a real session: it re-processes into joint angles.
        let series = crate::derive::angles::session_angles(
            &dir,
            crate::derive::reprocess::ReprocessMode::Offline,
            100.0,
            &handmocap_core::kinematics::KinematicsOptions::default(),
            &|_| {},
        )
        .unwrap();
        assert!(series.t_s.len() > 150, "{}", series.t_s.len());
        assert!(series.damage.is_none(), "{:?}", series.damage);
    }

    #[test]
    fn what_the_app_shows_while_recording_is_what_the_session_replays() {
        let root = tempfile::tempdir().unwrap();
        let backend = streaming_sim();
        backend.send(Command::StartRecording {
            root: root.path().to_owned(),
            meta: Box::new(SessionMeta::default()),
        });
        // Every frame the UI gets, in order; the recording's stream starts at 0 again.
        let mut shown: Vec<LiveFrame> = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            backend.drain_frames(|f| shown.push(f));
            let s = backend.status();
            if s.recording.as_ref().is_some_and(|r| r.elapsed_s > 2.0) {
                break;
            }
            assert!(Instant::now() < deadline, "{s:?}");
            backend.clock.advance_ms(10);
            std::thread::sleep(Duration::from_millis(2));
        }
        backend.send(Command::StopRecording);
        let dir = wait_for(&backend, "saved", |s| s.saved.is_some())
            .saved
            .unwrap()
            .unwrap();
        let restart = shown
            .windows(2)
            .rposition(|w| w[1].t_s < w[0].t_s)
            .map_or(0, |k| k + 1);
        let shown: HashMap<i64, &LiveFrame> = shown[restart..]
            .iter()
            .map(|f| ((f.t_s * 1e6).round() as i64, f))
            .collect();
        let replay =
            crate::derive::replay::replay_live_angles(&dir, None, true, LIVE_ANGLE_RATE_HZ)
                .unwrap();
        let replayed: Vec<_> = replay.samples.iter().map(|(s, _)| s).collect();
        let from = replayed
            .windows(2)
            .rposition(|w| w[1].t_s < w[0].t_s)
            .map_or(0, |k| k + 1);
        let (mut matched, mut worst) = (0, 0.0f64);
        for s in &replayed[from..] {
            let Some(f) = shown.get(&((s.t_s * 1e6).round() as i64)) else {
                continue;
            };
            matched += 1;
            for (a, b) in f.angles.rad.values().zip(s.angles.rad.values()) {
                assert_eq!(a.is_some(), b.is_some(), "t {}", s.t_s);
                if let (Some(a), Some(b)) = (a, b) {
                    for k in 0..3 {
                        worst = worst.max((a[k] - b[k]).abs());
                    }
                }
            }
        }
        // The strips' calibration (from the handshake) is in both; so is every byte in between.
        assert!(matched > 150, "{matched} of {}", replay.samples.len());
        assert!(worst < 1e-12, "largest difference {worst} rad");
    }

    #[test]
    fn a_stream_restarted_while_recording_is_placed_after_the_first_on_the_session_time_line() {
        use crate::recording::epochs::EpochClock;
        let root = tempfile::tempdir().unwrap();
        let backend = streaming_sim();
        backend.send(Command::StartRecording {
            root: root.path().to_owned(),
            meta: Box::new(SessionMeta::default()),
        });
        let s = wait_for(&backend, "1.5 s recorded", |s| {
            s.recording.as_ref().is_some_and(|r| r.elapsed_s > 1.5)
        });
        // The setup applied again mid-recording: the unit stops and starts its stream, indices at 0.
        backend.send(Command::Apply(s.setup.clone()));
        wait_for(&backend, "the restarted stream", |s| s.stream_time_s < 0.5);
        wait_for(&backend, "1 s of the second stream", |s| {
            s.stream_time_s > 1.0
        });
        backend.send(Command::StopRecording);
        let dir = wait_for(&backend, "saved", |s| s.saved.is_some())
            .saved
            .unwrap()
            .unwrap();

        let summary = crate::recording::summarize(&dir).unwrap();
        let e = &summary.stream_epochs;
        assert_eq!(e.len(), 2, "{e:?}");
        assert_eq!(e[1].clock, EpochClock::Device);
        assert!(e[0].end_s > 1.4, "{e:?}");
        assert!(
            e[1].start_s >= e[0].end_s && e[1].start_s - e[0].end_s < 0.5,
            "{e:?}"
        );
        assert!(e[1].end_s - e[1].start_s > 0.95, "{e:?}");
        assert!(
            (summary.duration_s - e[1].end_s).abs() < 0.02,
            "{}",
            summary.duration_s
        );
        assert!(summary.gaps.is_empty(), "{:?}", summary.gaps);

        // Every IMU's orientations run forward in time through both streams, none on top of another.
        let rep = crate::derive::reprocess::reprocess_session(
            &dir,
            crate::derive::reprocess::ReprocessMode::Online,
            &handmocap_core::fusion::FilterParams::default(),
            &|_| {},
        )
        .unwrap();
        assert_eq!(rep.orientations.len(), ImuId::COUNT);
        for o in &rep.orientations {
            assert!(o.samples.windows(2).all(|w| w[1].0 > w[0].0), "{:?}", o.imu);
            let t = |i: u32| f64::from(i) * o.period_s;
            let (first, last) = (o.samples[0].0, o.samples[o.samples.len() - 1].0);
            assert!(
                t(first) < 0.01 && (t(last) - e[1].end_s).abs() < 0.02,
                "{:?}",
                o.imu
            );
        }
        // The angles cover both streams; the instants between them have none.
        let series = crate::derive::angles::session_angles(
            &dir,
            crate::derive::reprocess::ReprocessMode::Online,
            100.0,
            &handmocap_core::kinematics::KinematicsOptions::default(),
            &|_| {},
        )
        .unwrap();
        let hand = |k: usize| series.world_from_segment[k][handmocap_core::anatomy::Segment::Hand];
        let at = |t: f64| (t * 100.0).round() as usize;
        assert!(hand(at(0.5)).is_some() && hand(at(e[0].end_s - 0.05)).is_some());
        assert!(hand(at(e[1].start_s + 0.05)).is_some() && hand(at(e[1].end_s - 0.05)).is_some());
        for k in at(e[0].end_s + 0.015)..at(e[1].start_s - 0.005) {
            assert!(
                hand(k).is_none(),
                "angles at {} s, between the streams",
                series.t_s[k]
            );
        }
    }

    /// The file size limit (in 512- or 1024-byte blocks, as the shell counts) of the child below.
    const CHILD_FSIZE_BLOCKS: u32 = 1500;

    /// Run by the next test in a child process whose file size limit makes the raw log's writes
    /// fail (EFBIG, as ENOSPC on a full disk). Records until the device thread reports the error,
    /// then stops; prints what the UI would show.
    #[test]
    #[ignore = "runs in a child process with a file size limit"]
    fn child_records_until_writes_fail() {
        let root = PathBuf::from(std::env::var("HANDMOCAP_TEST_ROOT").unwrap());
        let backend = streaming_sim();
        backend.send(Command::StartRecording {
            root,
            meta: Box::new(SessionMeta::default()),
        });
        let s = wait_for(&backend, "a write error", |s| {
            s.recording.as_ref().is_some_and(|r| r.error.is_some())
        });
        let r = s.recording.unwrap();
        println!("SHOWN WHILE RECORDING: {}", r.error.unwrap());
        // The stream goes on; the UI stays live.
        let t = s.stream_time_s;
        wait_for(&backend, "the stream going on", |s| {
            s.stream_time_s > t + 0.5
        });
        backend.send(Command::StopRecording);
        let saved = wait_for(&backend, "saved", |s| s.saved.is_some()).saved;
        println!("SHOWN AFTER STOP: {}", saved.unwrap().unwrap_err());
    }

    #[test]
    fn a_full_disk_stops_the_recording_with_a_message_and_keeps_what_was_written() {
        let root = tempfile::tempdir().unwrap();
        let out = std::process::Command::new("sh")
            .arg("-c")
            .arg(format!(
                "trap '' XFSZ; ulimit -f {CHILD_FSIZE_BLOCKS} && exec \"$0\" \"$@\""
            ))
            .arg(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "acquisition::tests::child_records_until_writes_fail",
            ])
            .args(["--ignored", "--nocapture", "--test-threads=1"])
            .env("HANDMOCAP_TEST_ROOT", root.path())
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let dirs: Vec<PathBuf> = std::fs::read_dir(root.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert_eq!(dirs.len(), 1, "{dirs:?}");
        let dir = &dirs[0];
        // What the clinician is told: that writing stopped, why, and where the data is.
        let shown: Vec<&str> = stdout
            .lines()
            .filter_map(|l| l.find("SHOWN").map(|i| &l[i..]))
            .collect();
        assert_eq!(shown.len(), 2, "{stdout}");
        for line in &shown {
            assert!(line.contains(&dir.display().to_string()), "{line}");
            assert!(
                line.contains("too large") || line.contains("full"),
                "{line}"
            );
            assert!(!line.contains("os error"), "{line}");
        }
        assert!(shown[0].contains("writing stopped"), "{}", shown[0]);
        // What was written before the error is a readable session: metadata, and a raw log whose
        // samples decode up to the limit.
        let meta = SessionMeta::read(dir).unwrap();
        assert!(!meta.closed_cleanly);
        let log = dir.join(&meta.raw_log);
        let size = std::fs::metadata(&log).unwrap().len();
        let mut samples = 0usize;
        let outcome = crate::recording::replay_raw_log(&log, &mut |d| {
            if let Decoded::Message(DeviceMessage::ImuData(data)) = d {
                samples += data.records.len();
            }
        });
        assert!(!outcome.end_seen);
        assert!(size > 400_000, "{size} bytes");
        // Every complete record before the limit reads back: the reader stops in the last one, cut
        // by the failed write.
        let damage = outcome.damage.unwrap_or_default();
        let read_to: u64 = damage
            .split("truncated at byte ")
            .nth(1)
            .and_then(|r| r.split(':').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{damage}"));
        assert!(read_to + 16_384 > size, "read to {read_to} of {size} bytes");
        // About 19 bytes a sample (ACC/GYR, magnetometer and framing): the samples are all there.
        assert!(
            samples as u64 * 20 > size,
            "{samples} samples in {size} bytes"
        );
    }

    #[test]
    fn live_angles_go_out_over_udp_when_asked_and_stop_when_told() {
        let receiver = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        receiver
            .set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        let port = receiver.local_addr().unwrap().port();
        let backend = streaming_sim();
        backend.send(Command::SetUdp(Some("udp://nowhere".into())));
        wait_for(
            &backend,
            "a refused target",
            |s| matches!(&s.udp, Some(UdpStatus::Refused { target, .. }) if target == "udp://nowhere"),
        );
        backend.send(Command::SetUdp(Some(format!("udp://127.0.0.1:{port}"))));
        let mut buf = [0u8; 2048];
        let mut got = 0;
        let deadline = Instant::now() + Duration::from_secs(10);
        while got < 50 {
            assert!(Instant::now() < deadline, "only {got} datagrams");
            backend.clock.advance_ms(10);
            if let Ok(n) = receiver.recv(&mut buf) {
                let (_, p) = rosc::decoder::decode_udp(&buf[..n]).unwrap();
                let rosc::OscPacket::Message(m) = p else {
                    panic!("not an OSC message")
                };
                assert_eq!(m.addr, crate::stream::OSC_ADDRESS);
                got += 1;
            }
        }
        backend.send(Command::SetUdp(None));
        wait_for(&backend, "udp off", |s| s.udp.is_none());
        backend.run_ms(200);
        while receiver.recv(&mut buf).is_ok() {}
        assert!(
            receiver.recv(&mut buf).is_err(),
            "still streaming after stop"
        );
    }
}
