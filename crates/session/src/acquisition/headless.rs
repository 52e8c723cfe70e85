//! A recording without the app: `handmocap record` and the tests drive the device thread's code on
//! the caller's thread, from the first byte of the stream to the closed session. It shows nothing.
//!
//! `record_headless` runs the same `DeviceThread` on the caller's thread for a given stream time,
//! recording from the handshake on; its processing thread runs the live chain only for a UDP
//! output. Its calibration store comes from `HeadlessRecording::calibration_store`;
//! `record_simulated` passes `None`, so tests never depend on a developer's store.

use std::path::PathBuf;
use std::sync::mpsc::SyncSender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::device_thread::DeviceThread;
use super::processing::Work;
use super::status::{Shared, lock};
use super::tally::CaptureTally;
use super::transport::AnyTransport;
use super::{Connection, DeviceSetup, LiveFrame, LiveSkips, LslStatus, Source, UdpStatus};
use crate::device::Transport;
use crate::device::link::DeviceSnapshot;
use crate::device::sim::{Pacing, SimConfig, SimTransport};
use crate::recording::calibration_store::CalibrationStore;
use crate::recording::session::StoredCalibrationUse;
use crate::recording::{Recorder, SessionMeta, SessionSource};
use crate::stream::lsl::LslOptions;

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
    let seconds = plan.seconds;
    let dir = plan.dir.clone();
    let sim_config = match &plan.source {
        Source::Sim(c) => Some(c.clone()),
        Source::Usb { .. } => None,
    };
    // Nobody watches live frames here: they are dropped (and counted) as a full queue's are, so the
    // receiver stays open until the end.
    let (frames, _unwatched) = std::sync::mpsc::sync_channel(1);
    let (mut t, shared) = connected_recorder(plan, frames)?;
    let end = stream_until_end(&mut t, seconds, progress);
    close_recording(&mut t, sim_config.as_ref());
    outcome(t, &shared, end, dir)
}

/// A device thread on this thread with the plan's outputs, its recorder open and its source
/// connected, the handshake recorded and the start marked; why not, if one of them failed.
fn connected_recorder(
    plan: HeadlessRecording,
    frames: SyncSender<LiveFrame>,
) -> Result<(DeviceThread, Arc<Mutex<Shared>>), HeadlessError> {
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
    // An assessment scenario's protocol is known from the start (and so in the raw log's setup).
    if let Source::Sim(c) = &plan.source
        && let Some(p) = c.scenario.protocol()
    {
        meta.protocol = Some(p.id);
    }
    t.recorder = Some(Recorder::create(&plan.dir, meta)?);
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
    Ok((t, shared))
}

/// The transport's device time, where it has a clock.
fn device_time_s(t: &DeviceThread) -> Option<f64> {
    t.conn
        .as_ref()
        .and_then(|c| c.link.transport().device_time_s())
}

/// Polls until `seconds` of stream time are recorded, no sample came for [`NO_DATA_LIMIT`], or
/// `progress` asks to stop.
fn stream_until_end(
    t: &mut DeviceThread,
    seconds: f64,
    progress: &mut dyn FnMut(&CaptureTally) -> bool,
) -> HeadlessEnd {
    let mut last_progress = 0.0;
    let mut last_samples = 0u64;
    let mut last_data = (Instant::now(), device_time_s(t));
    loop {
        t.poll();
        if t.tally.stream_time_s >= seconds {
            return HeadlessEnd::Duration;
        }
        let samples: u64 = t.tally.acc_gyr.iter().sum();
        if samples != last_samples {
            last_samples = samples;
            last_data = (Instant::now(), device_time_s(t));
        }
        let stalled = match (device_time_s(t), last_data.1) {
            (Some(now), Some(then)) => now - then > NO_DATA_LIMIT.as_secs_f64(),
            _ => last_data.0.elapsed() > NO_DATA_LIMIT,
        };
        if stalled {
            return HeadlessEnd::NoData;
        }
        if t.tally.stream_time_s - last_progress >= 1.0 {
            last_progress = t.tally.stream_time_s;
            if !progress(&t.tally) {
                return HeadlessEnd::Cancelled;
            }
        }
    }
}

/// Stops the stream, lets processing catch up, marks a simulated assessment's tasks and closes the
/// session, then the LSL outlets after their linger.
fn close_recording(t: &mut DeviceThread, sim_config: Option<&SimConfig>) {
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
    if let (Some(config), Some(r)) = (sim_config, &mut t.recorder) {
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
}

/// What the closed recording reports: where it was saved, the snapshot and tally, the outputs'
/// states and the simulator handed back.
fn outcome(
    mut t: DeviceThread,
    shared: &Mutex<Shared>,
    end: HeadlessEnd,
    planned_dir: PathBuf,
) -> Result<HeadlessOutcome, HeadlessError> {
    let saved = lock(shared).status.saved.clone();
    let lsl = lock(shared).status.lsl.clone();
    let udp = lock(shared).status.udp.clone();
    let live_skips = lock(shared).status.live_skips;
    let calibration_store_error = lock(shared).status.calibration_store_error.clone();
    let dir = match saved {
        Some(Ok(dir)) => dir,
        Some(Err(e)) => return Err(HeadlessError::Finish(e)),
        None => planned_dir,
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
        // A task the recording ended in was cut short: the session is incomplete.
        let end_label = if span.end_s > recorded_s {
            format!("{}{}", span.name, crate::recording::session::STOPPED_LABEL)
        } else {
            span.name.clone()
        };
        r.typed_marker(span.end_s.min(recorded_s), &end_label, mark(TaskEdge::End));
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

#[cfg(test)]
mod tests {
    use super::super::test_rig::sim;
    use super::*;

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
}
