//! Every fault the simulator can inject: no panic, every lost sample reported by the host with its exact
//! count and cause (checked against the simulator's own log), and streaming resumes afterwards.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use std::collections::BTreeMap;

use handmocap_core::anatomy::{Finger, StripPosition};
use handmocap_protocol::{GapCause, ImuConfig, ImuId, Sensor};
use handmocap_session::device::sim::{
    FIFO_RECORDS, FaultPlan, HOST_QUEUE_BYTES, SimConfig, TX_DATA_LIMIT, received_bytes,
};
use handmocap_session::recording::epochs::EpochClock;

fn run(faults: &str, seconds: f64) -> common::HostView {
    let config = SimConfig {
        faults: FaultPlan::parse(faults).unwrap(),
        seed: 42,
        ..SimConfig::default()
    };
    common::run_sim(&config, ImuConfig::default(), seconds)
}

/// Host-reported losses per (imu, cause) for ACC (GYR is identical) and MAG.
fn reported(view: &common::HostView, sensor: Sensor) -> BTreeMap<(ImuId, GapCause), u64> {
    let mut m = BTreeMap::new();
    for g in view.gaps.iter().filter(|g| g.sensor == sensor) {
        *m.entry((g.imu, g.cause)).or_default() += u64::from(g.lost);
    }
    m
}

fn simulated(view: &common::HostView, mag: bool) -> BTreeMap<(ImuId, GapCause), u64> {
    let unit = view.link.transport().unit();
    let log = unit.log();
    let mut m = BTreeMap::new();
    for imu in ImuId::all() {
        let l = log.imu(imu);
        let lost = if mag { &l.lost_mag } else { &l.lost_acc_gyr };
        for (cause, n) in lost {
            m.insert((imu, *cause), *n);
        }
    }
    m
}

fn assert_acc_and_gyr_gaps_match(view: &common::HostView) {
    assert_eq!(reported(view, Sensor::Acc), reported(view, Sensor::Gyr));
}

/// Every sample the simulator produced was either decoded or reported lost.
fn assert_accounted(view: &common::HostView) {
    let unit = view.link.transport().unit();
    let log = unit.log();
    for imu in ImuId::all() {
        let l = log.imu(imu);
        let (lost_acc, lost_mag) = view.reported_lost(imu);
        assert_eq!(
            view.decoded_acc_gyr(imu),
            l.delivered_acc_gyr,
            "{imu} decoded vs delivered"
        );
        assert_eq!(
            view.decoded_mag(imu),
            l.delivered_mag,
            "{imu} decoded mag vs delivered"
        );
        assert_eq!(lost_acc, l.total_lost_acc_gyr(), "{imu} acc/gyr lost");
        assert_eq!(lost_mag, l.total_lost_mag(), "{imu} mag lost");
    }
}

/// Every sample accounted for, and every ACC/GYR and MAG loss reported with the cause the simulator
/// logged; returns the ACC losses by (IMU, cause).
fn assert_reported_as_simulated(view: &common::HostView) -> BTreeMap<(ImuId, GapCause), u64> {
    assert_acc_and_gyr_gaps_match(view);
    assert_accounted(view);
    let rep = reported(view, Sensor::Acc);
    assert_eq!(rep, simulated(view, false));
    assert_eq!(reported(view, Sensor::Mag), simulated(view, true));
    rep
}

/// The chip's sample clock: its samples per millisecond of true time.
fn clock_ratio(view: &common::HostView, imu: ImuId) -> f64 {
    let unit = view.link.transport().unit();
    unit.true_errors(imu).map_or(1.0, |e| e.clock_ratio)
}

/// When the IMU's last decoded sample was taken, true time: its index counts the chip's own clock.
fn last_sample_time_s(view: &common::HostView, imu: ImuId) -> f64 {
    let ratio = clock_ratio(view, imu);
    view.frames
        .iter()
        .filter(|f| f.imu == imu)
        .map(|f| (f64::from(f.first_index) + f.records.len() as f64) * 1e-3 / ratio)
        .fold(0.0, f64::max)
}

/// How long the host may stall before a sample is lost: the chips' FIFOs, the unit's data queue and the
/// host's queued IN transfers, emptied at the stream's byte rate.
fn absorbed_stall_ms() -> f64 {
    let bytes_per_ms = received_bytes(&SimConfig::default(), ImuConfig::default(), 2.0)
        .unwrap()
        .len() as f64
        / 2000.0;
    FIFO_RECORDS as f64 + (HOST_QUEUE_BYTES + TX_DATA_LIMIT) as f64 / bytes_per_ms
}

#[test]
fn the_usb_buffers_absorb_a_short_host_stall_and_a_longer_one_is_reported_as_fifo_overflow() {
    let absorbed_ms = absorbed_stall_ms();
    println!("a host stall of up to {absorbed_ms:.0} ms costs no sample");
    assert!(absorbed_ms > 400.0, "{absorbed_ms} ms");
    // 80 % of that: nothing lost.
    let view = run(&format!("stall@4-{:.3}", 4.0 + 0.8e-3 * absorbed_ms), 8.0);
    assert!(view.gaps.is_empty(), "{:?}", view.gaps);
    assert_accounted(&view);

    let view = run("stall@4-5.5", 8.0);
    assert_acc_and_gyr_gaps_match(&view);
    assert_accounted(&view);
    let rep = reported(&view, Sensor::Acc);
    assert_eq!(rep, simulated(&view, false));
    let want = 1500.0 - absorbed_ms;
    for imu in ImuId::all() {
        let lost = rep
            .get(&(imu, GapCause::FifoOverflow))
            .copied()
            .unwrap_or(0);
        // 1.5 s stalled minus what the buffers held, within one polling period and 10 % of the buffers.
        assert!(
            (lost as f64 - want).abs() <= 10.0 + 0.1 * absorbed_ms,
            "{imu}: {lost} lost, {want:.0} expected"
        );
        assert!(
            last_sample_time_s(&view, imu) >= 7.99,
            "{imu} did not resume: {} s at clock {}",
            last_sample_time_s(&view, imu),
            clock_ratio(&view, imu)
        );
    }
    assert!(rep.keys().all(|(_, c)| *c == GapCause::FifoOverflow));
    // Magnetometer samples travel in the FIFO records: those an overflowing FIFO did not take are
    // reported as overflow too.
    let mag = reported(&view, Sensor::Mag);
    assert!(mag.keys().all(|(_, c)| *c == GapCause::FifoOverflow));
}

#[test]
fn an_unplugged_strip_is_reported_as_unplugged_and_streams_again_after_replug() {
    let view = run("unplug:index@3-5", 8.0);
    let rep = assert_reported_as_simulated(&view);
    for pos in StripPosition::ALL {
        let imu = ImuId::strip(Finger::Index.index() as u8, pos).unwrap();
        let lost = rep[&(imu, GapCause::Unplugged)];
        // 2 s unplugged plus 50 ms power-up, give or take the FIFO that was not yet read; the
        // firmware resumes on its own clock's slots, so a chip that ran fast (slow) for the first
        // 3 s loses as many fewer (more).
        let drift = (3000.0 * (1.0 - clock_ratio(&view, imu))).round() as i64;
        let lost = lost as i64 - drift;
        assert!(
            (2049..=2061).contains(&lost),
            "{imu}: {lost} after {drift} of drift"
        );
        // Its indices go on from the unit's slots at the replug, on its own clock since.
        assert!(last_sample_time_s(&view, imu) >= 7.95);
    }
    // Only the index strip lost anything.
    assert_eq!(rep.len(), 3);
}

#[test]
fn a_usb_drop_is_reported_as_link_lost_and_the_link_reconnects() {
    let view = run("usb-drop@3-4", 8.0);
    assert!(view.link_losses >= 1);
    let rep = assert_reported_as_simulated(&view);
    for imu in ImuId::all() {
        let lost = rep[&(imu, GapCause::LinkLost)];
        // One second down plus the reconnect attempt interval (100 ms) and queued frames.
        assert!((1000..=1150).contains(&lost), "{imu}: {lost}");
        assert!(
            last_sample_time_s(&view, imu) >= 7.99,
            "{imu} did not resume: {} s at clock {}",
            last_sample_time_s(&view, imu),
            clock_ratio(&view, imu)
        );
    }
}

#[test]
fn corrupted_bytes_are_rejected_never_misread_and_every_lost_sample_is_counted() {
    let config = SimConfig {
        faults: FaultPlan::parse("corrupt:2e-5").unwrap(),
        seed: 7,
        keep_raw: true,
        ..SimConfig::default()
    };
    let view = common::run_sim(&config, ImuConfig::default(), 10.0);
    assert!(view.rejected_bytes > 0);
    assert_acc_and_gyr_gaps_match(&view);
    assert_accounted(&view);
    // Whatever was decoded is exactly what the chips produced: a damaged frame is never misread.
    let unit = view.link.transport().unit();
    let log = unit.log();
    for f in &view.frames {
        for (k, rec) in f.records.iter().enumerate() {
            assert_eq!(
                log.imu(f.imu).acc_gyr_at(f.first_index + k as u32),
                Some(rec)
            );
        }
    }
    let rep = reported(&view, Sensor::Acc);
    let total: u64 = rep.values().sum();
    let corrupted: u64 = rep
        .iter()
        .filter(|((_, c), _)| *c == GapCause::Corrupted)
        .map(|(_, n)| n)
        .sum();
    assert!(total > 100, "only {total} lost");
    assert!(
        corrupted * 10 >= total * 9,
        "{corrupted} of {total} attributed to corruption"
    );
}

#[test]
fn all_faults_together_are_accounted_for_to_the_sample() {
    let view = run(
        "unplug:thumb@2-3,usb-drop@4-4.5,stall@6-6.3,corrupt:1e-5",
        9.0,
    );
    assert_acc_and_gyr_gaps_match(&view);
    assert_accounted(&view);
    for imu in ImuId::all() {
        assert!(
            last_sample_time_s(&view, imu) >= 8.99,
            "{imu} did not resume: {} s at clock {}",
            last_sample_time_s(&view, imu),
            clock_ratio(&view, imu)
        );
    }
}

#[test]
fn a_unit_that_loses_power_starts_a_new_stream_and_every_sample_is_accounted_for() {
    let tmp = tempfile::tempdir().unwrap();
    let config = SimConfig {
        faults: FaultPlan::parse("power-cut@2-2.5").unwrap(),
        seed: 42,
        ..SimConfig::default()
    };
    let outcome = common::record_session(&tmp.path().join("s"), &config, 4.0);
    let summary = handmocap_session::recording::summarize(&outcome.dir).unwrap();
    // The host reconnected, found the unit not streaming, configured it and started a new stream.
    let e = &summary.stream_epochs;
    println!("streams {e:?}, link lost {} time(s)", summary.link_losses);
    assert_eq!(e.len(), 2, "{e:?}");
    assert!((e[0].end_s - 2.0).abs() < 0.05, "{e:?}");
    // The unit's clock started again at power-on, so the host's clock placed the second stream.
    assert_eq!(e[1].clock, EpochClock::Host, "{e:?}");
    // `--seconds` is the recording's length: the second stream ran for the rest of the 4 s.
    assert!(
        e[1].start_s >= e[0].end_s && e[1].end_s - e[1].start_s > 1.9,
        "{e:?}"
    );
    // Within what is in flight when the stop is sent (the simulator runs ahead of the host, about
    // 40 ms) and where the host's clock put the second stream (a few ms by the machine's load).
    assert!(
        (summary.duration_s - 4.0).abs() < 0.1,
        "{}",
        summary.duration_s
    );
    assert!(summary.link_losses >= 1);
    let sim = outcome.sim.as_ref().unwrap();
    let unit = sim.unit();
    let log = unit.log();
    for imu in ImuId::all() {
        let l = log.imu(imu);
        let got = summary.imus.iter().find(|i| i.id == imu.raw()).unwrap();
        // What the host has is what the unit delivered, and the unit's own log accounts for the rest:
        // what its FIFOs and queue held when the power went.
        assert_eq!(got.acc_samples, l.delivered_acc_gyr, "{imu}");
        assert_eq!(got.mag_samples, l.delivered_mag, "{imu}");
        assert_eq!(
            l.produced_acc_gyr,
            l.delivered_acc_gyr + l.total_lost_acc_gyr(),
            "{imu}"
        );
        assert_eq!(
            l.produced_mag,
            l.delivered_mag + l.total_lost_mag(),
            "{imu}"
        );
        let with_power = l
            .lost_acc_gyr
            .get(&GapCause::LinkLost)
            .copied()
            .unwrap_or(0);
        assert!(with_power < 100, "{imu}: {with_power} lost with the power");
    }
}

#[test]
fn a_strip_unplugged_while_the_link_is_down_keeps_its_cause_to_the_sample() {
    // The link is down 4.0-4.5 s; the index strip is away 4.2-5.0 s. Its events wait in the unit for
    // the link, and carry the indices where the strip stopped and started again, so the host splits
    // the strip's gap as the unit's own log does: lost with the link before and after, unplugged in
    // between.
    let view = run("usb-drop@4-4.5,unplug:index@4.2-5", 8.0);
    let rep = assert_reported_as_simulated(&view);
    let index_base = ImuId::strip(1, StripPosition::Proximal).unwrap();
    let unplugged = rep[&(index_base, GapCause::Unplugged)];
    let with_link = rep[&(index_base, GapCause::LinkLost)];
    println!("index strip: {unplugged} samples unplugged, {with_link} lost with the link");
    // 0.8 s away plus its 50 ms power-up; the link took the samples before the unplug.
    assert!((800..=900).contains(&unplugged), "{unplugged}");
    assert!((150..=260).contains(&with_link), "{with_link}");
}

#[test]
fn a_stall_that_overflows_the_fifos_and_then_an_unplug_count_each_sample_once() {
    // The index strip's FIFOs are full and unread when it is pulled: the host learns of those
    // samples from the unplug, so they are counted as unplugged, once, and not also as overflow.
    let view = run("stall@1-2,unplug:index@1.5-2.5", 4.0);
    let rep = assert_reported_as_simulated(&view);
    let strip = ImuId::strip(1, StripPosition::Proximal).unwrap();
    let other = ImuId::strip(2, StripPosition::Proximal).unwrap();
    assert!(
        rep.contains_key(&(other, GapCause::FifoOverflow)),
        "{rep:?}"
    );
    assert!(
        !rep.contains_key(&(strip, GapCause::FifoOverflow)),
        "{rep:?}"
    );
    let unplugged = rep[&(strip, GapCause::Unplugged)];
    println!("index strip: {unplugged} samples unplugged (stall 1-2 s, unplug 1.5-2.5 s)");
    assert!(unplugged > 1000, "{unplugged}");
}

#[test]
fn a_strip_unplugged_when_the_stream_starts_joins_later_counted_and_with_its_magnetometer_timed() {
    use handmocap_protocol::frame::{FrameParser, ParsedFrame};
    use handmocap_protocol::{DeviceEvent, DeviceMessage};
    let faults = "unplug:index@0-1.0";
    let view = run(faults, 3.0);
    let rep = assert_reported_as_simulated(&view);
    let strip = ImuId::strip(1, StripPosition::Proximal).unwrap();
    // Away from 0 to 1 s, powered up 50 ms after it is back.
    let unplugged = rep[&(strip, GapCause::Unplugged)];
    assert!((1040..=1060).contains(&unplugged), "{unplugged}");

    // Its magnetometer's timing comes when it first measures, so its samples get their true time.
    let config = SimConfig {
        faults: FaultPlan::parse(faults).unwrap(),
        seed: 42,
        keep_raw: true,
        ..SimConfig::default()
    };
    let bytes = received_bytes(&config, ImuConfig::default(), 1.5).unwrap();
    let mut parser = FrameParser::new();
    parser.push(&bytes);
    let (mut offset_ms, mut first_mag) = (None, None);
    while let Some(item) = parser.next_frame() {
        let ParsedFrame::Frame { kind, payload, .. } = item else {
            continue;
        };
        match DeviceMessage::parse(kind, payload) {
            Ok(DeviceMessage::Event(DeviceEvent::MagTiming { imu, offset_us, .. }))
                if imu == strip =>
            {
                offset_ms = Some(u64::from(offset_us / 1000));
            }
            Ok(DeviceMessage::ImuData(d)) if d.imu == strip && !d.mags.is_empty() => {
                first_mag.get_or_insert((d.mag_first_index, d.mags[0]));
            }
            _ => {}
        }
    }
    let offset_ms = offset_ms.expect("a MagTiming for the strip that joined late");
    let (index, mag) = first_mag.expect("magnetometer samples from the strip");
    let sim = common::run_sim(&config, ImuConfig::default(), 1.5);
    let unit = sim.link.transport().unit();
    let log = unit.log().imu(strip);
    let measured_ms = log
        .mag_ticks
        .iter()
        .find(|(i, _)| log.mag_at(*i) == Some(&mag))
        .map(|(_, t)| *t)
        .expect("the sample in the simulator's log");
    println!(
        "joined at {measured_ms} ms: MagTiming {offset_ms} ms + 10 ms × index {index} = {} ms",
        offset_ms + 10 * u64::from(index)
    );
    assert_eq!(offset_ms + 10 * u64::from(index), measured_ms);
}
