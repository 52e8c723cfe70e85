//! The app's acquisition service on the Lab Streaming Layer: with LSL switched on, an inlet (here
//! labstream's own; CI also reads `record --lsl` with pylsl, the reference implementation) sees the
//! unit's angle stream and, in order, the markers of a recording: its start, its task, a marker set
//! during it, the attachment check's result, the task's end and the recording's stop.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use handmocap_session::acquisition::{Backend, Command, Connection, LslStatus, Source, Status};
use handmocap_session::device::sim::{ScenarioKind, SimConfig};
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::session::AttachmentCheckResult;
use handmocap_session::stream::lsl::{ANGLES_NAME, LslOptions, MARKERS_NAME};
use labstream::{Inlet, Query};

fn wait_for(backend: &Backend, what: &str, ok: impl Fn(&Status) -> bool) -> Status {
    let end = Instant::now() + Duration::from_secs(20);
    loop {
        let s = backend.status();
        if ok(&s) {
            return s;
        }
        assert!(Instant::now() < end, "no {what}: {s:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_markers_of_a_recording_reach_an_lsl_inlet_in_order() {
    let store = tempfile::tempdir().unwrap();
    let backend = Backend::start(Some(Source::Sim(SimConfig {
        scenario: ScenarioKind::Fist,
        ..SimConfig::default()
    })));
    backend.send(Command::SetLsl(Some(LslOptions::default())));
    let s = wait_for(&backend, "LSL outlets", |s| {
        matches!(s.lsl, Some(LslStatus::Publishing { .. })) && s.connection == Connection::Streaming
    });
    let Some(LslStatus::Publishing { source_id, .. }) = s.lsl else {
        unreachable!()
    };
    let open = |name: &str| {
        let q = Query::name(name).and(Query::source_id(&source_id));
        let info = labstream::resolve_first(&q, Duration::from_secs(10))
            .unwrap()
            .unwrap_or_else(|| panic!("no stream '{name}'"));
        Inlet::builder(&info).open(Duration::from_secs(10)).unwrap()
    };
    let mut markers = open(MARKERS_NAME);
    let mut angles = open(ANGLES_NAME);
    assert_eq!(angles.info().rate(), 100.0);
    assert_eq!(angles.info().channel_count(), 48);
    // Connected inlets are counted in the status.
    wait_for(&backend, "an inlet counted", |s| {
        matches!(s.lsl, Some(LslStatus::Publishing { consumers: 1.., .. }))
    });

    let meta = SessionMeta {
        task: Some("fist".into()),
        ..SessionMeta::default()
    };
    backend.send(Command::StartRecording {
        root: store.path().to_owned(),
        meta: Box::new(meta),
    });
    wait_for(&backend, "a recording", |s| {
        s.recording.as_ref().is_some_and(|r| r.elapsed_s > 1.0)
    });
    backend.send(Command::Marker("grasp".into()));
    backend.send(Command::AttachmentCheck(Box::new(AttachmentCheckResult {
        flat_pose_s: None,
        fist_pose_s: None,
        passed: false,
        verdict: "The index proximal sensor sits turned by 40°.".into(),
        findings: Vec::new(),
        checked_utc: None,
    })));
    wait_for(&backend, "more recording", |s| {
        s.recording.as_ref().is_some_and(|r| r.elapsed_s > 2.0)
    });
    backend.send(Command::StopRecording);
    let s = wait_for(&backend, "the saved session", |s| s.saved.is_some());
    let dir = s.saved.unwrap().unwrap();
    let name = dir.file_name().unwrap().to_string_lossy().into_owned();

    let mut got: Vec<(f64, String)> = Vec::new();
    let end = Instant::now() + Duration::from_secs(10);
    while !got.iter().any(|(_, t)| t == "recording-stop") && Instant::now() < end {
        if let Some((t, v)) = markers.pull_text(Duration::from_millis(100)).unwrap() {
            got.push((t, v.concat()));
        }
    }
    let texts: Vec<&str> = got.iter().map(|(_, t)| t.as_str()).collect();
    assert_eq!(
        texts,
        [
            format!("recording-start {name}").as_str(),
            "task-start fist",
            "marker grasp",
            "attachment-check failed: The index proximal sensor sits turned by 40°.",
            "task-end fist",
            "recording-stop",
        ]
    );
    let t: Vec<f64> = got.iter().map(|(t, _)| *t).collect();
    assert!(t.windows(2).all(|w| w[1] >= w[0]), "{t:?}");
    // The marker sits about 1 s after the start, on the samples' clock, and the stop after 2 s.
    assert!(t[2] - t[0] > 0.9 && t[2] - t[0] < 1.6, "{t:?}");
    assert!(t[5] - t[0] > 2.0, "{t:?}");
    let mut samples = 0;
    while let Some((_, v)) = angles.pull::<f32>(Duration::from_millis(10)).unwrap() {
        assert_eq!(v.len(), 48);
        samples += 1;
    }
    assert!(samples > 150, "{samples} angle samples");
}
