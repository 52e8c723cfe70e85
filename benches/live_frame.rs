//! CPU time per frame of the Live screen, headless (egui_kittest): the real device thread streams 17
//! IMUs at 1 kHz from the simulator (fusion and kinematics on the processing thread), the plots show a
//! 30 s window of six joints. Each frame is timed from input to tessellated meshes (what eframe does on
//! the CPU before handing the meshes to the GPU), on the wall clock and as the UI thread's own CPU
//! time (which leaves out waiting for a core the other threads hold). Reports p50/p99/max; target
//! p99 ≤ 8 ms.
//!
//! Then the memory check: an hour of live frames (100 Hz) through the plot history, whose heap size is
//! printed at 1, 10 and 60 minutes, with the process's resident memory.
//!
//! `cargo bench --bench live_frame -- --soak` is the soak instead: the app's device thread and Live
//! screen, headless with the wgpu renderer (lavapipe), on the real-time simulator (17 IMUs at 1 kHz,
//! the unit on its own clock) for an hour (`HANDMOCAP_SOAK_MINUTES`). Every minute it prints the frame
//! CPU time (p50/p99), the resident memory and the samples lost so far (every 5 s under `cargo test
//! --bench live_frame -- --soak`); it fails if a sample is lost or the median resident memory of the
//! run's last fifth is 10 MB above that of its steady state (20-40 % of the run, when the 120 s plot
//! history is full). Under `cargo test` a 6 s soak runs after the rest.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use egui_kittest::Harness;
use handmocap::ui::history::{Frame, History};
use handmocap::ui::{AppOptions, HandmocapApp, Screen};
use handmocap_core::anatomy::{Finger, Joint, PerJoint};
use handmocap_session::acquisition::{Connection, Source};
use handmocap_session::device::sim::SimConfig;

fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The app connected to the simulator at 1280 × 800, with the wgpu renderer if `render`.
fn app_on_simulator(sessions: &std::path::Path, render: bool) -> Harness<'static, HandmocapApp> {
    let options = AppOptions {
        connect: Some(Source::Sim(SimConfig::default())),
        sessions_root: sessions.to_owned(),
        persist: false,
        remote: None,
        calibration_store: Some(sessions.join("calibration")),
        sim_pacing: handmocap_session::device::sim::Pacing::RealTime,
        sim_truth: false,
        sim_seed: None,
        sim_realism: None,
    };
    let builder = Harness::builder().with_size(egui::vec2(1280.0, 800.0));
    let builder = if render { builder.wgpu() } else { builder };
    builder.build_eframe(move |cc| HandmocapApp::new(cc, options))
}

/// CPU time this thread has run so far, ns (`/proc/thread-self/schedstat`; `None` where the kernel
/// does not keep it). Unlike the wall clock, it does not count the time the thread waited for a core
/// (on 2 cores the UI shares them with the device and processing threads).
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[(((sorted.len() - 1) as f64) * p).round() as usize]
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    if std::env::args().any(|a| a == "--soak") {
        return soak(full);
    }
    // Under `cargo test` (no --bench) a short run shows the benchmark works.
    let (window_s, warm_s, frames) = if full {
        (30.0, 31.0, 900)
    } else {
        (5.0, 2.0, 60)
    };
    let root = tempfile::tempdir().unwrap();
    let mut h = app_on_simulator(root.path(), false);
    show_six_joints(&mut h, window_s);
    // Fill the window with live data.
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs_f64(warm_s) {
        h.step();
        std::thread::sleep(Duration::from_millis(16));
    }
    let imus = h.state().status().health.len();
    let rate: f64 = h
        .state()
        .status()
        .health
        .iter()
        .map(|x| x.rate_hz)
        .sum::<f64>()
        / imus.max(1) as f64;
    let (ms, cpu_ms) = frame_times(&mut h, frames);
    println!(
        "live screen frame time ({imus} IMUs streaming at {rate:.0} Hz each, {window_s} s window, \
         {} history frames, 6 joints): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms over {} frames \
         (wall clock, input to tessellated meshes)",
        h.state().history().len(),
        percentile(&ms, 0.5),
        percentile(&ms, 0.99),
        ms.last().unwrap(),
        ms.len()
    );
    if cpu_ms.len() == ms.len() {
        println!(
            "  of which the UI thread ran on a core: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms (the \
             rest it waited for one)",
            percentile(&cpu_ms, 0.5),
            percentile(&cpu_ms, 0.99),
            cpu_ms.last().unwrap(),
        );
    }
    drop(h);
    history_memory(full);
    if !full {
        soak(false);
    }
}

/// The Live screen with a `window_s` plot window of six joints.
fn show_six_joints(h: &mut Harness<'static, HandmocapApp>, window_s: f64) {
    let app = h.state_mut();
    app.settings.screen = Screen::Live;
    app.settings.window_s = window_s;
    app.settings.joints = [
        Joint::Mcp(Finger::Index),
        Joint::Pip(Finger::Index),
        Joint::Dip(Finger::Index),
        Joint::Mcp(Finger::Middle),
        Joint::ThumbMcp,
        Joint::Wrist,
    ]
    .iter()
    .map(|j| j.name())
    .collect();
}

/// `frames` frames timed from input to tessellated meshes: wall clock and the UI thread's CPU time
/// (empty where the kernel does not keep it), ms, each sorted.
fn frame_times(h: &mut Harness<'static, HandmocapApp>, frames: usize) -> (Vec<f64>, Vec<f64>) {
    let mut ms = Vec::with_capacity(frames);
    let mut cpu_ms = Vec::with_capacity(frames);
    for _ in 0..frames {
        // The CPU counter is read outside the wall-clock interval.
        let cpu = thread_cpu_ns();
        let t = Instant::now();
        h.step();
        let shapes = h.output().shapes.clone();
        let ppp = h.output().pixels_per_point;
        let meshes = h.ctx.tessellate(shapes, ppp);
        std::hint::black_box(meshes);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        if let (Some(a), Some(b)) = (cpu, thread_cpu_ns()) {
            cpu_ms.push(b.saturating_sub(a) as f64 * 1e-6);
        }
        // About 60 frames per second, as the app repaints while streaming.
        std::thread::sleep(Duration::from_millis(16));
    }
    ms.sort_by(f64::total_cmp);
    cpu_ms.sort_by(f64::total_cmp);
    (ms, cpu_ms)
}

/// Memory over an hour of live frames (100 Hz) through the plot history (3 minutes under `cargo
/// test`).
fn history_memory(full: bool) {
    let minutes = if full { 60 } else { 3 };
    let mut history = History::new();
    let template = Frame {
        t_s: 0.0,
        deg: PerJoint::splat([10.0; 3]),
    };
    let before = rss_kib();
    for k in 0..(minutes * 60 * 100) {
        history.push(Frame {
            t_s: k as f64 * 0.01,
            ..template
        });
        let done_min = (k + 1) as f64 / 6000.0;
        if [1.0, 10.0, 60.0].contains(&done_min) || (!full && done_min == 3.0) {
            println!(
                "plot history after {done_min:.0} min of live frames: {} frames, {:.2} MB heap, process RSS {} KiB (start {} KiB)",
                history.len(),
                history.heap_bytes() as f64 / 1e6,
                rss_kib().unwrap_or(0),
                before.unwrap_or(0)
            );
        }
    }
}

fn rss_kib_now() -> u64 {
    rss_kib().unwrap_or(0)
}

/// p50 and p99 of a period's frame times, ms.
fn summary(ms: &mut [f64]) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    (percentile(ms, 0.5), percentile(ms, 0.99))
}

/// The soak (`-- --soak`): see the module docs.
fn soak(full: bool) {
    let minutes: f64 = std::env::var("HANDMOCAP_SOAK_MINUTES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if full { 60.0 } else { 0.1 });
    let period = Duration::from_secs_f64(if full { 60.0 } else { 5.0 });
    let root = tempfile::tempdir().unwrap();
    let mut h = app_on_simulator(root.path(), true);
    h.state_mut().settings.screen = Screen::Live;
    warm_up(&mut h, full);
    let rss_start = rss_kib_now();
    let run = soak_periods(&mut h, minutes, period, rss_start);
    let status = h.state().status();
    let rss_end = rss_kib_now();
    // Resident memory swings by about 10 MB from one period to the next (frames in flight, the
    // allocator's arenas), so single readings are not compared: the median of the steady state
    // (20-40 % of the run: the plot history and the arenas have filled) against the median of the
    // last fifth. A short run has no steady state: its end is held to the start, with room for the
    // history to fill.
    let rss = &run.rss_kib;
    let median = |from: f64, to: f64| -> Option<u64> {
        let n = rss.len() as f64;
        let mut w: Vec<u64> = rss[(n * from) as usize..(n * to) as usize].to_vec();
        w.sort_unstable();
        w.get(w.len() / 2).copied()
    };
    let (baseline, end, room_kib) = match (rss.len() >= 10, median(0.2, 0.4), median(0.8, 1.0)) {
        (true, Some(steady), Some(late)) => (steady, late, 10 * 1024),
        _ => (rss_start, rss_end, 20 * 1024),
    };
    let first = run.first.unwrap_or(run.last);
    println!(
        "soak: {minutes} min on the real-time simulator ({} IMUs, stream {:.0} s): lost {}; RSS {rss_start} \
         KiB after warming up, median {baseline} KiB in the steady state (20-40 % of the run), median \
         {end} KiB in the last fifth, {} KiB at most, {rss_end} KiB at the end; frame p99 first period \
         {:.2} ms, last {:.2} ms ({} periods); live view skipped {} time(s)",
        status.health.len(),
        status.stream_time_s,
        lost(&h),
        rss.iter().max().copied().unwrap_or(rss_end),
        first.1,
        run.last.1,
        run.periods,
        status.live_skips.times
    );
    assert_eq!(status.connection, Connection::Streaming);
    assert_eq!(lost(&h), 0);
    assert!(
        end < baseline + room_kib,
        "resident memory grew from {baseline} to {end} KiB"
    );
}

/// Samples lost so far, all IMUs.
fn lost(h: &Harness<'_, HandmocapApp>) -> u64 {
    h.state().status().health.iter().map(|x| x.lost_total).sum()
}

/// Streaming, and the plot window full (30 s); the renderer's resources made.
fn warm_up(h: &mut Harness<'static, HandmocapApp>, full: bool) {
    let warm = Instant::now();
    let mut k = 0u64;
    while warm.elapsed() < Duration::from_secs(if full { 35 } else { 3 }) {
        h.step();
        // The renderer's resources (lavapipe's textures and pipelines) exist before the baseline.
        if k.is_multiple_of(60) {
            std::hint::black_box(h.render().ok());
        }
        k += 1;
        std::thread::sleep(Duration::from_millis(16));
    }
    assert_eq!(h.state().status().connection, Connection::Streaming);
}

/// What the soak's periods measured: resident memory at the end of each (KiB), the first and the
/// last period's frame times (p50, p99 ms) and how many periods ran.
struct SoakRun {
    rss_kib: Vec<u64>,
    first: Option<(f64, f64)>,
    last: (f64, f64),
    periods: usize,
}

/// Frames for `minutes`, a line per `period` with its frame times, resident memory and losses.
fn soak_periods(
    h: &mut Harness<'static, HandmocapApp>,
    minutes: f64,
    period: Duration,
    rss_start: u64,
) -> SoakRun {
    let mut run = SoakRun {
        rss_kib: Vec::new(),
        first: None,
        last: (0.0, 0.0),
        periods: 0,
    };
    let started = Instant::now();
    let end = Duration::from_secs_f64(minutes * 60.0);
    let mut minute: Vec<f64> = Vec::new();
    let mut period_start = Instant::now();
    while started.elapsed() < end {
        let t = Instant::now();
        h.step();
        let shapes = h.output().shapes.clone();
        let ppp = h.output().pixels_per_point;
        std::hint::black_box(h.ctx.tessellate(shapes, ppp));
        minute.push(t.elapsed().as_secs_f64() * 1e3);
        // The 3D hand rendered once a second too (lavapipe), so its GPU side is soaked as well.
        if minute.len().is_multiple_of(60) {
            std::hint::black_box(h.render().ok());
        }
        std::thread::sleep(Duration::from_millis(16));
        if period_start.elapsed() >= period {
            run.periods += 1;
            run.rss_kib.push(rss_kib_now());
            let s = summary(&mut minute);
            run.first.get_or_insert(s);
            run.last = s;
            println!(
                "soak {:>5.1} min: frame p50 {:.2} ms, p99 {:.2} ms ({} frames); RSS {} KiB (start {rss_start}); lost {}",
                started.elapsed().as_secs_f64() / 60.0,
                s.0,
                s.1,
                minute.len(),
                run.rss_kib.last().copied().unwrap_or(0),
                lost(h)
            );
            minute.clear();
            period_start = Instant::now();
        }
    }
    run
}
