//! The acquisition service's public face: the [`Backend`] the UI starts, the [`Command`]s it sends,
//! the [`Source`]s it connects to, the [`Status`] snapshot and [`LiveFrame`]s it reads, and the USB
//! scan that lists base units. The device thread behind it (`device_thread`) owns the connection,
//! the live chain, the recorder and the outputs; `headless` records without the app, `replay` runs
//! the live path offline. Nothing here blocks the UI thread: a slow disk or a dead device stalls
//! the device thread only.
//!
//! The app runs the service with `Backend`: the device thread on a thread of its own and a third
//! thread that lists USB base units every second (hot-plug). Callers send `Command`s and read a
//! `Status` copied only when its revision changed (about 10 Hz), plus a bounded channel of
//! `LiveFrame`s: when it is full, frames are dropped and counted, never queued without bound. The
//! simulator's pacing is injected (`Backend::start_with`), so the service's tests run on a stepped
//! clock. A panic in the device or the processing thread becomes `Connection::Failed` with its
//! message instead of vanishing with the thread.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::device::sim::{Pacing, SimConfig};
use crate::device::{DeviceEntry, DeviceKind, list_devices};
use crate::recording::SessionMeta;
use crate::recording::calibration_store::CalibrationStore;
use crate::recording::session::AttachmentCheckResult;
use crate::stream::lsl::LslOptions;
use device_thread::DeviceThread;
use handmocap_protocol::{ImuId, UnitSlot};
use processing::Hook;

mod device_thread;
mod headless;
mod mag_calibration;
mod processing;
mod remote;
mod replay;
mod status;
mod tally;
#[cfg(test)]
mod test_rig;
mod transport;

pub use headless::{
    HeadlessEnd, HeadlessError, HeadlessOutcome, HeadlessRecording, record_headless,
    record_simulated,
};
pub use processing::QUEUE_SECONDS;
pub use remote::{
    DEFAULT_REMOTE_PORT, PREFIX as REMOTE_PREFIX, REPLY_ADDRESS, RemoteControl, RemoteError,
    STATUS_ADDRESS, UiRequest,
};
pub use replay::{replay_offline, replay_offline_calibrating_magnetometers};
pub use status::{
    CHECK_NOT_PASSED, Connection, DeviceSetup, ImuHealth, LIVE_ANGLE_RATE_HZ, LiveFrame,
    LiveMounting, LiveSkips, LslStatus, MagCalibrationStatus, RecordingStatus, SourceKind, Status,
    UdpStatus,
};
use status::{Shared, lock, panic_message, report_panic, update};
pub use tally::CaptureTally;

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
    /// The patient's hand size (m; `None`: the average hand), kept at once for the 3D hand and
    /// every recording from now on, without restarting the stream.
    SetHandSize {
        length_m: Option<f64>,
        breadth_m: Option<f64>,
    },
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
    /// What the therapist asks of the patient: a simulated patient who follows instructions plays
    /// it (`SimConfig::live`); a real one hears the therapist, so USB ignores it.
    Instruct(crate::device::sim::Instruction),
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

#[cfg(test)]
mod tests {
    use super::test_rig::{Rig, wait_for};
    use super::*;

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
}
