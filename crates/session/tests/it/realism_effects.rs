//! The realism levels' effects, seen in the recordings as the host receives them
//! (docs/SIMULATOR.md): a typical fast fist reaches the gyroscope's range and saturates the
//! ±250 °/s range but not the ±2000 °/s one; a set-down on the table reads several g; a sensor
//! turns on its bone as the fingers close; two chips' clocks drift apart and the host puts their
//! samples back on one time line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_core::anatomy::{Finger, Segment, StripPosition};
use handmocap_core::imu::{AccGyrSample, ImuCalibrationSet, ImuProcessor};
use handmocap_protocol::{GyrRange, ImuConfig, ImuId};
use handmocap_session::device::sim::{MoveKind, Realism, ScenarioKind, SimConfig};

use crate::common::{self, HostView};

/// Seconds of `mixed` at `typical` that hold a fast fist and a set-down for seed [`SEED`].
const SECONDS: f64 = 60.0;
const SEED: u64 = 5;

fn config() -> SimConfig {
    SimConfig {
        scenario: ScenarioKind::Mixed,
        seed: SEED,
        realism_level: Realism::Typical,
        record_truth: true,
        ..SimConfig::default()
    }
}

/// When each fast move of the recording began, s.
fn moves(view: &HostView, kind: MoveKind) -> Vec<f64> {
    let unit = view.link.transport().unit();
    unit.motion()
        .scenario()
        .fast_moves()
        .iter()
        .filter(|m| m.kind == kind)
        .map(|m| m.start_s)
        .collect()
}

/// Raw samples of `imu` inside `window` (s): (gyroscope counts, accelerometer counts).
fn raw_in(view: &HostView, imu: ImuId, window: (f64, f64)) -> Vec<([i16; 3], [i16; 3])> {
    let period = ImuConfig::default().period_s();
    view.frames
        .iter()
        .filter(|f| f.imu == imu)
        .flat_map(|f| {
            f.records
                .iter()
                .enumerate()
                .map(move |(k, r)| ((f64::from(f.first_index) + k as f64) * period, r))
        })
        .filter(|(t, _)| (window.0..window.1).contains(t))
        .map(|(_, r)| (r.gyr, r.acc))
        .collect()
}

fn saturated(c: i16) -> bool {
    c == i16::MAX || c == i16::MIN
}

#[test]
fn a_fast_fist_saturates_a_250_dps_gyroscope_and_not_a_2000_dps_one() {
    let tip = ImuId::strip(1, StripPosition::Distal).unwrap();
    let run = |range: GyrRange| {
        let imu = ImuConfig {
            gyr_range: range,
            ..ImuConfig::default()
        };
        common::run_sim(&config(), imu, SECONDS)
    };
    let wide = run(GyrRange::Dps2000);
    let fists = moves(&wide, MoveKind::Fist);
    assert!(
        !fists.is_empty(),
        "seed {SEED} has a fast fist in {SECONDS} s"
    );
    let during = |t0: f64| (t0 + 0.4, t0 + 1.6);
    let peak_dps = fists
        .iter()
        .flat_map(|&t| raw_in(&wide, tip, during(t)))
        .flat_map(|(g, _)| g)
        .map(|c| f64::from(c).abs() / GyrRange::Dps2000.lsb_per_dps())
        .fold(0.0f64, f64::max);
    let wide_saturated = raw_in(&wide, tip, (0.0, SECONDS))
        .iter()
        .filter(|(g, _)| g.iter().any(|&c| saturated(c)))
        .count();
    let narrow = run(GyrRange::Dps250);
    let narrow_saturated = fists
        .iter()
        .flat_map(|&t| raw_in(&narrow, tip, during(t)))
        .filter(|(g, _)| g.iter().any(|&c| saturated(c)))
        .count();
    println!(
        "fast fist(s) at {fists:?} s: index tip peak {peak_dps:.0} °/s at ±2000 °/s ({wide_saturated} \
         samples saturated); at ±250 °/s {narrow_saturated} samples saturated"
    );
    assert!(peak_dps > 1000.0 && peak_dps < 2000.0, "{peak_dps} °/s");
    assert_eq!(wide_saturated, 0);
    assert!(narrow_saturated > 50, "{narrow_saturated}");
}

#[test]
fn the_hand_set_down_on_the_table_reads_several_g_and_a_sensor_turns_on_its_bone_in_a_fist() {
    let view = common::run_sim(&config(), ImuConfig::default(), SECONDS);
    let downs = moves(&view, MoveKind::SetDown);
    assert!(
        !downs.is_empty(),
        "seed {SEED} sets the hand down in {SECONDS} s"
    );
    let lsb_per_g = ImuConfig::default().acc_range.lsb_per_g();
    let peak_g = downs
        .iter()
        .flat_map(|&t| raw_in(&view, ImuId::BASE, (t, t + 3.0)))
        .map(|(_, a)| {
            let v = a.map(|c| f64::from(c) / lsb_per_g);
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
        })
        .fold(0.0f64, f64::max);
    // 39 m/s² of deceleration on top of gravity (DLPF 184 Hz smooths the 12 ms stop a little).
    println!("set-down at {downs:?} s: back-of-hand sensor peaks at {peak_g:.2} g");
    assert!((3.0..8.0).contains(&peak_g), "{peak_g} g");

    // In the fist, the index finger's middle sensor sits turned on its bone by the skin's
    // documented amount (1.5–4.5° in 200 draws' median; one subject: 0.5–6°).
    let fist_at = moves(&view, MoveKind::Fist)[0] + 0.5 + 0.3;
    let unit = view.link.transport().unit();
    let truth = unit.truth().unwrap();
    let seg = Segment::Digit(Finger::Index, StripPosition::Middle);
    let row = |t: f64| {
        truth
            .rows
            .iter()
            .min_by(|a, b| (a.t_s - t).abs().total_cmp(&(b.t_s - t).abs()))
            .unwrap()
    };
    let turn = |t: f64| {
        let r = row(t);
        r.world_from_segment[seg]
            .angle_between(r.world_from_carrier[seg])
            .to_degrees()
    };
    let (flat, fist) = (turn(1.0), turn(fist_at));
    println!("index middle sensor on its bone: {flat:.2}° flat, {fist:.2}° in the fast fist");
    assert!(flat < 0.5, "{flat}");
    assert!((0.5..6.0).contains(&fist), "{fist}");
}

/// The host's samples of `imu`: each chip's clock fitted from the read times and its samples put
/// on the stream's slots, as the app and the offline passes do.
fn on_the_stream_time_line(view: &HostView, imu: ImuId) -> (Vec<AccGyrSample>, f64) {
    let mut p = ImuProcessor::new(imu, ImuConfig::default(), ImuCalibrationSet::identity());
    p.start_stream(view.stream_start_us.unwrap());
    let (mut acc_gyr, mut mags) = (Vec::new(), Vec::new());
    for f in view.frames.iter().filter(|f| f.imu == imu) {
        p.process(f, &mut acc_gyr, &mut mags);
    }
    (acc_gyr, p.clock().drift())
}

/// When the acceleration's magnitude (any unit) peaks within `window` (s) of the samples' times, s.
fn acc_peak_s(samples: &[(f64, f64)], window: (f64, f64)) -> f64 {
    samples
        .iter()
        .filter(|(t, _)| (window.0..window.1).contains(t))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(f64::NAN, |(t, _)| *t)
}

/// When the acceleration peaks within `window` (s) on each of two chips (their IMU and clock
/// ratio): on the stream's time line, and by their indices alone (the window where each chip's
/// indices put it).
fn impact_peaks(
    view: &HostView,
    chips: [(ImuId, f64); 2],
    window: (f64, f64),
) -> (Vec<f64>, Vec<f64>) {
    let (mut resampled, mut nominal) = (Vec::new(), Vec::new());
    for (imu, ratio) in chips {
        let (samples, _) = on_the_stream_time_line(view, imu);
        let timed: Vec<(f64, f64)> = samples
            .iter()
            .map(|s: &AccGyrSample| (s.t_s, s.acc_m_s2.length()))
            .collect();
        resampled.push(acc_peak_s(&timed, window));
        let by_index: Vec<(f64, f64)> = view
            .frames
            .iter()
            .filter(|f| f.imu == imu)
            .flat_map(|f| {
                f.records.iter().enumerate().map(move |(k, r)| {
                    let a = r.acc.map(f64::from);
                    let t = (f64::from(f.first_index) + k as f64) * 1e-3;
                    (t, (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt())
                })
            })
            .collect();
        nominal.push(acc_peak_s(&by_index, (window.0 * ratio, window.1 * ratio)));
    }
    (resampled, nominal)
}

#[test]
fn two_chips_clocks_drift_apart_by_their_rates_and_the_host_puts_them_back_together() {
    let view = common::run_sim(&config(), ImuConfig::default(), SECONDS);
    let (ratios, unit_clock): (Vec<(ImuId, f64)>, f64) = {
        let unit = view.link.transport().unit();
        let ratios = ImuId::all()
            .filter_map(|i| unit.true_errors(i).map(|e| (i, e.clock_ratio)))
            .collect();
        (ratios, unit.clock_ratio())
    };
    // Every chip's clock is off by the level's spread (0.3 %), within the datasheet's ±1 %.
    let spread =
        (ratios.iter().map(|(_, r)| (r - 1.0).powi(2)).sum::<f64>() / ratios.len() as f64).sqrt();
    assert!(ratios.iter().all(|(_, r)| (r - 1.0).abs() <= 0.01));
    println!("chips' clocks: spread {:.3} % (RMS)", spread * 100.0);
    assert!((0.0015..0.006).contains(&spread), "{spread}");
    let fastest = ratios
        .iter()
        .copied()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    let slowest = ratios
        .iter()
        .copied()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    // In the bytes: the two chips' sample counts drift apart at the difference of their rates.
    let last = |imu: ImuId| {
        view.frames
            .iter()
            .filter(|f| f.imu == imu)
            .map(|f| f.first_index + f.records.len() as u32)
            .max()
            .unwrap()
    };
    let apart = f64::from(last(fastest.0)) - f64::from(last(slowest.0));
    let want = (fastest.1 - slowest.1) * SECONDS * 1000.0;
    println!(
        "{} runs {:+.3} %, {} {:+.3} %: {apart:.0} samples apart after {SECONDS} s ({want:.0} by \
         their rates)",
        fastest.0,
        (fastest.1 - 1.0) * 100.0,
        slowest.0,
        (slowest.1 - 1.0) * 100.0
    );
    assert!(
        (apart - want).abs() <= 0.02 * want + 12.0,
        "{apart} vs {want}"
    );

    // The host finds each chip's rate on the unit's clock (itself a few ppm off true time) from
    // the unit's read times, within 10 ppm.
    let mut worst_ppm: f64 = 0.0;
    for (imu, ratio) in &ratios {
        let (_, drift) = on_the_stream_time_line(&view, *imu);
        worst_ppm = worst_ppm.max((drift - (unit_clock / ratio - 1.0)).abs() * 1e6);
    }
    println!("host's fitted clock rates: worst {worst_ppm:.1} ppm off the chips'");
    assert!(worst_ppm < 10.0, "{worst_ppm} ppm");

    // The set-down's impact, seen by both chips: at the same instant on the stream's time line,
    // while their sample indices alone put it apart by their clocks.
    let down = moves(&view, MoveKind::SetDown)
        .into_iter()
        .next_back()
        .unwrap();
    let (resampled, nominal) = impact_peaks(&view, [fastest, slowest], (down, down + 3.0));
    let aligned_ms = (resampled[0] - resampled[1]).abs() * 1e3;
    let by_index_ms = (nominal[0] - nominal[1]).abs() * 1e3;
    println!(
        "set-down at {down:.1} s: the two chips' impact peaks {aligned_ms:.1} ms apart on the \
         stream's time line, {by_index_ms:.0} ms apart by index"
    );
    assert!(aligned_ms <= 3.0, "{aligned_ms} ms");
    assert!(by_index_ms >= 0.5 * (fastest.1 - slowest.1) * down * 1000.0);
}

/// A strip unplugged 40 s into a recording at `typical`: `info`'s gap times are where the unplug
/// happened on the unit's clock, for each of the strip's chips, while their indices alone would
/// place it by their own clocks.
#[test]
fn a_gap_is_placed_on_the_units_clock_whatever_the_chips_clock() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        faults: handmocap_session::device::sim::FaultPlan::parse("unplug:index@40-41").unwrap(),
        ..config()
    };
    let outcome = common::record_session(&dir.path().join("s"), &config, 44.0);
    let summary = handmocap_session::recording::summarize(&outcome.dir).unwrap();
    let unit = outcome.sim.as_ref().unwrap().unit();
    let mut shown = Vec::new();
    for pos in StripPosition::ALL {
        let imu = ImuId::strip(Finger::Index.index() as u8, pos).unwrap();
        let g = summary
            .gaps
            .iter()
            .find(|g| g.imu == imu.raw() && g.sensor == handmocap_protocol::Sensor::Acc)
            .unwrap();
        let ratio = unit.true_errors(imu).unwrap().clock_ratio;
        // The first lost sample was taken at most one poll (10 ms) before the unplug.
        assert!((39.985..40.005).contains(&g.t_s), "{imu}: {} s", g.t_s);
        shown.push(format!(
            "{imu} ({:+.2} %): {:.3} s",
            (ratio - 1.0) * 100.0,
            g.t_s
        ));
    }
    println!("unplugged at 40 s: gaps at {}", shown.join(", "));
}
