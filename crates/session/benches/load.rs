//! Real-time recording on the simulator while two busy-looping processes hold both cores.
//!
//! The simulated unit runs on its own thread and clock, as an MCU does, and meets the host only through
//! the USB buffers (its 16 KiB transmit queue, the host's 32 queued 4 KiB IN transfers), so a host
//! that reads late loses nothing until those are full. The recording is the app's own device thread
//! driven headless (`record_headless`), writing a real session, with its processing thread running
//! the live chain for a UDP output as the app's does for the Live screen.
//!
//! `cargo bench -p handmocap-session --bench load` records 60 s (`HANDMOCAP_LOAD_SECONDS` to change);
//! under `cargo test` it records 1 s, and 5 s in the slow tier (`HANDMOCAP_FULL_TESTS=1`). Either way
//! it fails if a sample is lost.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Child, Command};

use handmocap_protocol::Sensor;
use handmocap_session::acquisition::{
    DeviceSetup, HeadlessEnd, HeadlessRecording, Source, UdpStatus, record_headless,
};
use handmocap_session::device::sim::{Pacing, SimConfig};
use handmocap_session::recording::{SessionMeta, summarize};

/// Busy loops that end with this process.
struct Spinners(Vec<Child>);

impl Drop for Spinners {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--spin") {
        let mut x = 0u64;
        loop {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
    }
    let bench = args.iter().any(|a| a == "--bench");
    let full_tests = std::env::var("HANDMOCAP_FULL_TESTS").is_ok_and(|v| v == "1");
    let seconds: f64 = std::env::var("HANDMOCAP_LOAD_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(match (bench, full_tests) {
            (true, _) => 60.0,
            // As a test: 5 s in the slow tier (CI), a 1 s smoke run in the fast tier.
            (false, true) => 5.0,
            (false, false) => 1.0,
        });
    let exe = std::env::current_exe().unwrap();
    let spinners = Spinners(
        (0..2)
            .map(|_| Command::new(&exe).arg("--spin").spawn().unwrap())
            .collect(),
    );
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig::default();
    // The live chain runs as in the app (it feeds the UDP output): 17 filters and the joint angles on
    // the processing thread, behind the queue, while the device thread reads and records.
    let sink = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let udp = format!("udp://{}", sink.local_addr().unwrap());
    let started = std::time::Instant::now();
    let outcome = record_headless(
        HeadlessRecording {
            source: Source::Sim(config.clone()),
            setup: DeviceSetup {
                strip_fingers: config.strip_fingers,
                ..DeviceSetup::default()
            },
            dir: dir.path().join("loaded"),
            meta: SessionMeta::default(),
            seconds,
            udp: Some(udp),
            lsl: None,
            lsl_wait: std::time::Duration::ZERO,
            sim_pacing: Pacing::RealTime,
            calibration_store: None,
        },
        &mut |_| true,
    )
    .unwrap();
    let wall_s = started.elapsed().as_secs_f64();
    drop(spinners);
    assert_eq!(outcome.end, HeadlessEnd::Duration);
    let samples: u64 = outcome.tally.acc_gyr.iter().sum();
    let lost: u64 = outcome
        .tally
        .gaps
        .iter()
        .filter(|g| g.sensor != Sensor::Gyr)
        .map(|g| u64::from(g.lost))
        .sum();
    let full_ms = outcome.sim.as_ref().map_or(0, |s| s.host_full_ms());
    let s = summarize(&outcome.dir).unwrap();
    let on_disk: u64 = s.imus.iter().map(|i| i.acc_samples).sum();
    let skips = outcome.live_skips;
    let sent = match &outcome.udp {
        Some(UdpStatus::Sending { counts, .. }) => counts.sent,
        _ => 0,
    };
    println!(
        "load: {seconds} s real time ({wall_s:.1} s wall) with 2 busy-looping processes on {} cores: \
         {samples} ACC/GYR samples received, {on_disk} in the session, {lost} lost; host buffers full \
         for {full_ms} ms; live processing: {sent} angle samples sent over UDP, skipped {} time(s), \
         {:.2} s of stream",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        skips.times,
        skips.stream_s
    );
    assert_eq!(lost, 0, "{:?}", outcome.tally.gaps);
    assert_eq!(on_disk, samples);
    assert!(samples as f64 >= 17.0 * 1000.0 * (seconds - 0.1));
}
