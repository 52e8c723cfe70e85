//! The device thread: the connection, the recorder, the UDP and LSL outputs, the counters and the
//! published status. Everything after decoding runs behind its queue in `processing`; it never draws
//! and never blocks the UI.
//!
//! The device thread only reads, records, counts and hands each decoded item on. Decoding stays
//! here: the link's handshake, acknowledgements and re-sync need it, and it costs well under 1 % of
//! a core at the full stream (17 IMUs at 1 kHz are about 0.3 MB/s). Each link item is recorded
//! inside the link's poll callback, so received bytes are never copied; each decoded item (a few
//! hundred bytes) is copied into the processing queue, and only items the live chain uses. It
//! publishes the status itself, so the recording's progress and the connection stay current while
//! processing is stalled. A recording joins the running stream (`StreamOrigin`: session time 0 is
//! the next instant on every sensor's sample grid) with a fresh live chain, so the live view goes
//! on and a replay of the file reproduces what was shown. Each new live chain takes the strips'
//! calibration from the handshake. A passed attachment check (`Command::CalibrateLive`) is kept across re-applies and recordings while every strip
//! stays on its finger and side, and dropped otherwise, with the reason in `Status::mounting`.
//! After each handshake it opens the LSL outlets with the unit's serial and hands them to
//! processing.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::mag_calibration;
use super::processing::{Hook, Overflow, Processing, Queue, View, Work};
use super::status::{Shared, lock, update};
use super::tally::CaptureTally;
use super::transport::AnyTransport;
use super::{
    Command, Connection, DeviceSetup, ImuHealth, LIVE_ANGLE_RATE_HZ, LiveFrame, LiveMounting,
    LslStatus, RecordingStatus, Source, SourceKind, Status, UdpStatus,
};
use crate::derive::replay::{LiveChainOptions, live_chain_for};
use crate::device::link::{DeviceSnapshot, Link, LinkItem};
use crate::device::sim::{Pacing, SimTransport};
use crate::device::usb::UsbTransport;
use crate::device::{READ_TIMEOUT, Transport};
use crate::recording::calibration_store::CalibrationStore;
use crate::recording::session::{AttachmentCheckResult, StoredCalibrationUse};
use crate::recording::{Recorder, SessionMeta, SessionSource, store};
use crate::stream::lsl::{LslOptions, LslPublisher};
use crate::stream::{AngleStreamer, StreamTarget};
use handmocap_protocol::{Decoded, DeviceEvent, DeviceMessage, ImuConfig, ImuId};

/// Counters of one IMU.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Counts {
    pub(super) samples: u64,
    pub(super) lost: u64,
    pub(super) saturated: u64,
}

pub(super) struct Connected {
    pub(super) link: Link<AnyTransport>,
    pub(super) source: Source,
    pub(super) snapshot: DeviceSnapshot,
}

/// Where live processing runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum ProcessingRuns {
    /// On its own thread behind a queue (the app, a headless recording).
    OwnThread,
    /// On the device thread as each item arrives (offline replays).
    Inline,
}

/// Reads, records and counts; everything after decoding runs behind `queue` (`processing`).
pub(super) struct DeviceThread {
    pub(super) status: Arc<Mutex<Shared>>,
    pub(super) conn: Option<Connected>,
    pub(super) setup: DeviceSetup,
    /// Live processing: its thread (or inline, for offline replays) and the queue to it.
    pub(super) queue: Queue,
    /// Whether a live chain runs (items are queued for it).
    pub(super) chain_active: bool,
    /// What processing shows the status.
    pub(super) view: Arc<Mutex<View>>,
    pub(super) recorder: Option<Recorder>,
    pub(super) recording_started_s: f64,
    pub(super) pending_check: Option<AttachmentCheckResult>,
    pub(super) udp_target: Option<StreamTarget>,
    pub(super) udp_refused: Option<UdpStatus>,
    /// LSL publishing as asked for, and why the outlets could not be opened.
    pub(super) lsl: Option<LslOptions>,
    pub(super) lsl_refused: Option<String>,
    /// Whether the outlets of the connected unit are open.
    pub(super) lsl_open: bool,
    /// How long a connection waits for LSL inlets before streaming (a headless recording's
    /// `--lsl-wait`; the app does not wait).
    pub(super) lsl_wait: Duration,
    pub(super) stream_time_s: f64,
    /// The current stream's start on the unit's clock, µs (its `StreamStarted`).
    pub(super) stream_start_us: Option<u64>,
    pub(super) last_rx: Instant,
    pub(super) counts: [Counts; ImuId::COUNT],
    pub(super) window_start: (Instant, [Counts; ImuId::COUNT]),
    pub(super) recent: [Counts; ImuId::COUNT],
    pub(super) last_publish: Instant,
    /// How the simulator's device time advances (real time in the app).
    pub(super) sim_pacing: Pacing,
    /// Everything decoded since the connection (a headless recording reports it).
    pub(super) tally: CaptureTally,
    /// Whether the live chain runs (the app: always; a headless recording: for its UDP output).
    pub(super) live: bool,
    /// The local calibration store, and the calibrations of it the connected units use.
    pub(super) store: Option<CalibrationStore>,
    pub(super) store_uses: Vec<StoredCalibrationUse>,
    /// A magnetometer calibration is on screen, and the outcomes of its Save and flash write.
    pub(super) mag: mag_calibration::MagOutcome,
}

impl DeviceThread {
    pub(super) fn new(
        status: Arc<Mutex<Shared>>,
        frames: SyncSender<LiveFrame>,
        sim_pacing: Pacing,
        hook: Option<Hook>,
    ) -> DeviceThread {
        DeviceThread::with_processing(status, frames, sim_pacing, hook, ProcessingRuns::OwnThread)
    }

    /// As [`DeviceThread::new`], with live processing where `runs` says.
    pub(super) fn with_processing(
        status: Arc<Mutex<Shared>>,
        frames: SyncSender<LiveFrame>,
        sim_pacing: Pacing,
        hook: Option<Hook>,
        runs: ProcessingRuns,
    ) -> DeviceThread {
        let now = Instant::now();
        let view = Arc::new(Mutex::new(View::default()));
        let processing = Processing::new(status.clone(), frames, view.clone(), hook);
        let queue = match runs {
            ProcessingRuns::Inline => Queue::inline(processing),
            ProcessingRuns::OwnThread => Queue::spawn(processing),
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
            stream_start_us: None,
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

    pub(super) fn run(mut self, commands: &Receiver<Command>, stop: &AtomicBool) {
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

    pub(super) fn set(&self, f: impl FnOnce(&mut Status)) {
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
                // A new connection: the sensors may have been taken off and put on again.
                self.pending_check = None;
                self.connect(source);
            }
            Command::Disconnect => {
                self.disconnect();
                self.pending_check = None;
            }
            Command::Apply(setup) => {
                let outcome = self.apply(setup);
                self.set(|s| s.applied = Some(outcome));
            }
            Command::SetHandSize {
                length_m,
                breadth_m,
            } => self.set_hand_size(length_m, breadth_m),
            Command::StartRecording { root, meta } => {
                let outcome = self.start_recording(&root, *meta);
                if let Err(e) = outcome {
                    self.set(|s| s.saved = Some(Err(e)));
                }
            }
            Command::Marker(label) => {
                let t = (self.stream_time_s - self.recording_started_s).max(0.0);
                self.lsl_marker(format!("marker {label}"));
                if let Some(r) = &mut self.recorder {
                    r.marker(t, &label);
                }
            }
            Command::TaskMarker { id, name, edge } => {
                use crate::recording::session::{TaskEdge, TaskMark};
                let t = (self.stream_time_s - self.recording_started_s).max(0.0);
                self.lsl_marker(match edge {
                    TaskEdge::Start => format!("task-start {id}"),
                    TaskEdge::End => format!("task-end {id}"),
                });
                if let Some(r) = &mut self.recorder {
                    r.typed_marker(t, &name, Some(TaskMark { id, edge }));
                }
            }
            Command::AttachmentCheck(mut result) => {
                result.checked_utc.get_or_insert_with(|| {
                    humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string()
                });
                self.lsl_marker(if result.passed {
                    "attachment-check passed".to_owned()
                } else {
                    format!("attachment-check failed: {}", result.verdict)
                });
                // The check belongs to the running recording and to every one after it on this
                // connection, until the unit reconnects.
                if let Some(r) = &mut self.recorder {
                    r.set_attachment_check((*result).clone());
                }
                self.pending_check = Some(AttachmentCheckResult {
                    flat_pose_s: None,
                    fist_pose_s: None,
                    ..*result
                });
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
            Command::Instruct(instruction) => {
                if let Some(AnyTransport::Sim(t)) = self.conn.as_ref().map(|c| c.link.transport()) {
                    t.instruct(&instruction);
                }
            }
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

    pub(super) fn connect(&mut self, source: Source) {
        self.set(|s| {
            s.connection = Connection::Connecting;
            s.connections += 1;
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
            // Which ports hold a strip, each on its port's finger (port 1 the thumb), as for a
            // real unit: the setup never learns where the simulator taped a strip, so a strip on
            // the wrong finger is for the attachment check (and Setup's memory) to find.
            self.setup.strip_fingers = std::array::from_fn(|p| {
                c.strip_fingers[p].map(|_| handmocap_core::anatomy::Finger::ALL[p])
            });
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
    pub(super) fn apply(&mut self, setup: DeviceSetup) -> Result<String, String> {
        let chain = self.live_chain(&setup, None)?;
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
            from_s: 0.0,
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
        self.stream_start_us = None;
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

    /// A new live chain for `setup`, from a stream's start or, for a recording that joins the
    /// running stream, from `origin`.
    fn live_chain(
        &self,
        setup: &DeviceSetup,
        origin: Option<&crate::recording::session::StreamOrigin>,
    ) -> Result<handmocap_core::pipeline::LiveChain, String> {
        let mut meta = setup.meta();
        // The strips' calibration came with the handshake, before this chain existed (or from the
        // local store, which also holds for a unit plugged in again).
        if let Some(conn) = &self.conn {
            meta.units.clone_from(&conn.snapshot.units);
        }
        meta.calibration_store.clone_from(&self.store_uses);
        meta.stream_origin = origin.cloned();
        // Nominal mounting: processing applies a live calibration it holds if every sensor is still
        // on the segment it was made for (it decides, in order with the calibrations it makes).
        live_chain_for(&meta, LiveChainOptions::nominal(LIVE_ANGLE_RATE_HZ))
            .map_err(|e| format!("the setup cannot be used: {e}"))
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
            from_s: 0.0,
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
        if let Some(p) = meta.patient_pseudonym.as_deref() {
            store::check_pseudonym(p).map_err(|e| format!("cannot record: {e}"))?;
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
        // A check made before the recording refers to another stream's times: its verdict only.
        meta.attachment_check.clone_from(&self.pending_check);
        meta.source = Some(match &conn.source {
            Source::Sim(c) => SessionSource::Sim { config: c.clone() },
            Source::Usb { serial } => SessionSource::Usb {
                serial: (!serial.is_empty()).then(|| serial.clone()),
            },
        });
        // The recording joins the running stream (the hand, the filters' time and the stream go
        // on); a fresh live chain takes the items from the recording's first on, as a replay
        // of the session will.
        let streaming = conn.link.is_connected() && conn.link.is_streaming();
        let origin = streaming
            .then(|| {
                self.tally
                    .origin_after(self.stream_time_s, &self.setup.configs)
            })
            .flatten();
        let joined = origin
            .map(|o| self.live_chain(&self.setup, Some(&o)).map(|c| (o, c)))
            .transpose()?;
        meta.stream_origin = joined.as_ref().map(|(o, _)| o.clone());
        let mut recorder = Recorder::create(&dir, meta)
            .map_err(|e| format!("cannot start recording in {}: {e}", dir.display()))?;
        let Some(conn) = &self.conn else {
            return Err("the base unit went away".into());
        };
        recorder.handshake(&conn.snapshot);
        self.recorder = Some(recorder);
        match joined {
            Some((o, chain)) => {
                self.recording_started_s = o.stream_s;
                self.queue.control(Work::Chain {
                    chain: self.live.then(|| Box::new(chain)),
                    fingers: self.setup.strip_fingers,
                    side: self.setup.side,
                    from_s: o.stream_s,
                });
            }
            None => {
                // Not streaming yet: the recording starts the stream, at session time 0.
                let setup = self.setup.clone();
                let applied = self.apply(setup);
                self.recording_started_s = 0.0;
                self.set(|s| s.applied = Some(applied));
            }
        }
        self.recording_started_markers();
        Ok(())
    }

    /// The LSL markers of a recording's start, at its session time 0.
    pub(super) fn recording_started_markers(&mut self) {
        let Some(r) = &self.recorder else {
            return;
        };
        let name = r
            .dir()
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let task = r.meta().task.clone();
        let t0 = self.recording_started_s;
        self.lsl_marker_at(format!("recording-start {name}"), t0);
        if let Some(task) = task {
            self.lsl_marker_at(format!("task-start {task}"), t0);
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

    pub(super) fn stop_recording(&mut self) {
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
        self.write_sim_truth(&mut recorder);
        let dir = recorder.dir().to_owned();
        let duration = (self.stream_time_s - self.recording_started_s).max(0.0);
        let outcome = recorder
            .finish(Some(duration))
            .map(|_| dir.clone())
            .map_err(|e| format!("{e}; what was recorded before is kept in {}", dir.display()));
        self.set(|s| {
            s.saved = Some(outcome);
            s.recording = None;
        });
    }

    /// The hand size from now on: for the status (the 3D hand) and the next recordings.
    fn set_hand_size(&mut self, length_m: Option<f64>, breadth_m: Option<f64>) {
        self.setup.hand_length_m = length_m;
        self.setup.hand_breadth_m = breadth_m;
        self.set(|s| {
            s.setup.hand_length_m = length_m;
            s.setup.hand_breadth_m = breadth_m;
        });
    }

    /// A simulator that records its ground truth (`SimConfig::record_truth`: tests, validation)
    /// leaves the truth of the recording's stream beside it, as `record` does.
    fn write_sim_truth(&self, recorder: &mut Recorder) {
        let Some(AnyTransport::Sim(t)) = self.conn.as_ref().map(|c| c.link.transport()) else {
            return;
        };
        let unit = t.unit();
        let Some(truth) = unit.truth() else {
            return;
        };
        let log = truth.of_recording(recorder.meta().origin_s());
        let path = recorder.dir().join(crate::recording::session::TRUTH_FILE);
        let written = std::fs::File::create(&path)
            .map_err(csv::Error::from)
            .and_then(|f| log.write_csv(std::io::BufWriter::new(f)));
        match written {
            Ok(()) => recorder.set_truth(crate::recording::session::TRUTH_FILE),
            // Only tests and validation runs ask for the truth; the recording itself is whole.
            Err(e) => eprintln!("handmocap: cannot write {}: {e}", path.display()),
        }
    }

    pub(super) fn set_udp(&mut self, target: Option<String>) {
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

    pub(super) fn poll(&mut self) {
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
            // The unit may come back with other strips in its ports.
            self.pending_check = None;
            self.set(|s| s.connections += 1);
            self.set_link_state(Connection::Reconnecting(e));
        } else if connected && restored {
            self.set_link_state(Connection::Streaming);
        }
    }

    /// One link item: into the recording, then into the health counts and the live chain.
    /// Must not touch `self.conn` (it is out for the poll).
    pub(super) fn on_item(&mut self, item: &LinkItem<'_>) {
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

    pub(super) fn on_decoded(&mut self, d: &Decoded) {
        match d {
            Decoded::Message(DeviceMessage::ImuData(data)) => {
                let c = &mut self.counts[data.imu.index()];
                c.samples += data.records.len() as u64;
                let config = self
                    .setup
                    .configs
                    .iter()
                    .find(|(i, _)| *i == data.imu)
                    .map_or(ImuConfig::default(), |(_, c)| *c);
                let end = crate::recording::epochs::covered_s(data, self.stream_start_us, &config);
                self.stream_time_s = self.stream_time_s.max(end);
            }
            Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted { t_dev_us })) => {
                self.stream_start_us = Some(*t_dev_us);
            }
            Decoded::Gap(g) => self.counts[g.imu.index()].lost += u64::from(g.lost),
            _ => {}
        }
        if self.chain_active {
            self.queue.item(d, self.last_rx);
        }
    }

    pub(super) fn publish(&mut self) {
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
            elapsed_s: (self.stream_time_s - self.recording_started_s).max(0.0),
            bytes: r.rx_bytes(),
            markers: r.meta().markers.len(),
            notes: r.meta().notes(),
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

    pub(super) fn health(&mut self) -> Vec<ImuHealth> {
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
                mag_learning: status.filter.mag_learning,
                mag_stale: status.filter.mag_stale,
                at_rest: status.filter.rest_detected,
                gyr_bias_deg_s: status.filter.gyr_bias_rad_s.to_array().map(f64::to_degrees),
                gyr_bias_sigma_deg_s: status.filter.gyr_bias_sigma_rad_s.to_degrees(),
            });
        }
        out
    }
}

#[cfg(test)]
mod tests;
