//! Tests of the device thread through the running service: streaming, recording, markers, the
//! attachment check, a full disk and the UDP output.

use std::collections::HashMap;

use super::*;
use crate::acquisition::test_rig::{Rig, sim, streaming_sim, wait_for};
use crate::acquisition::*;
use crate::device::sim::SimClock;
use handmocap_core::anatomy::Finger;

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
    // The recording is complete: no sample lost, every IMU's count the stream time's (on its own
    // clock, within 1 % of nominal).
    let summary = crate::recording::summary::summarize(&dir).unwrap();
    assert!(summary.gaps.is_empty(), "{:?}", summary.gaps);
    assert_eq!(summary.imus.len(), ImuId::COUNT);
    for imu in &summary.imus {
        let expected = summary.duration_s * 1000.0;
        assert!(
            (imu.acc_samples as f64 - expected).abs() <= 60.0 + 0.01 * expected,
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
        checked_utc: None,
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
    let stored = meta.attachment_check.clone().unwrap();
    assert!(
        stored.checked_utc.is_some(),
        "the check says when it was done"
    );
    assert_eq!(
        stored,
        AttachmentCheckResult {
            checked_utc: stored.checked_utc.clone(),
            ..check.clone()
        }
    );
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
    check_belongs_to_the_recordings_after_it_until_a_reconnect(&backend, root.path(), &stored);
}

/// The next recording on the same connection keeps the check's verdict (without the old stream's
/// times); after a reconnect, the next one has no check.
fn check_belongs_to_the_recordings_after_it_until_a_reconnect(
    backend: &Rig,
    root: &std::path::Path,
    stored: &AttachmentCheckResult,
) {
    let record_one = || {
        backend.send(Command::StartRecording {
            root: root.to_owned(),
            meta: Box::new(SessionMeta::default()),
        });
        wait_for(backend, "recording", |s| {
            s.recording.as_ref().is_some_and(|r| r.elapsed_s > 0.5)
        });
        backend.send(Command::StopRecording);
        let s = wait_for(backend, "saved", |s| {
            s.recording.is_none() && s.saved.as_ref().is_some_and(|r| r.is_ok())
        });
        SessionMeta::read(&s.saved.unwrap().unwrap()).unwrap()
    };
    std::thread::sleep(std::time::Duration::from_millis(1100));
    let next = record_one();
    let kept = next.attachment_check.expect("the check carries over");
    assert_eq!(kept.verdict, stored.verdict);
    assert_eq!(kept.checked_utc, stored.checked_utc);
    assert_eq!(kept.flat_pose_s, None, "another stream's times");
    backend.send(Command::Connect(Source::Sim(SimConfig::default())));
    wait_for(backend, "streaming again", |s| {
        s.connection == Connection::Streaming && s.connections >= 2
    });
    std::thread::sleep(std::time::Duration::from_millis(1100));
    assert_eq!(record_one().attachment_check, None, "a reconnect clears it");
}

#[test]
fn what_the_app_shows_while_recording_is_what_the_session_replays() {
    let root = tempfile::tempdir().unwrap();
    let backend = streaming_sim();
    while backend.status().stream_time_s < 0.5 {
        backend.clock.advance_ms(10);
        std::thread::sleep(Duration::from_millis(2));
    }
    backend.send(Command::StartRecording {
        root: root.path().to_owned(),
        meta: Box::new(SessionMeta::default()),
    });
    // Every frame the UI gets, in order: the recording joins the stream, with a fresh chain.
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
    // The stream did not restart: its time went on, and session time 0 is the recording's
    // origin in it.
    assert!(shown.windows(2).all(|w| w[1].t_s >= w[0].t_s));
    let meta = SessionMeta::read(&dir).unwrap();
    let origin = meta
        .stream_origin
        .clone()
        .expect("the recording joined the stream");
    assert!(origin.stream_s >= 0.5, "{origin:?}");
    // On the session's time line the file is as long as the recording was, from 0.
    let summary = crate::recording::summarize(&dir).unwrap();
    let recorded = meta.duration_s.unwrap();
    assert!(
        (summary.duration_s - recorded).abs() < 0.1,
        "{} s in the file, {recorded} s recorded",
        summary.duration_s
    );
    let shown: HashMap<i64, &LiveFrame> = shown
        .iter()
        .filter(|f| f.t_s >= origin.stream_s)
        .map(|f| (((f.t_s - origin.stream_s) * 1e6).round() as i64, f))
        .collect();
    let replay = crate::derive::replay::replay_live_angles(
        &dir,
        crate::derive::replay::LiveChainOptions::nominal(LIVE_ANGLE_RATE_HZ),
    )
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
            "acquisition::device_thread::tests::child_records_until_writes_fail",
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
