//! Replay runs a session through the same chain as live data: the joint angles computed while recording
//! (decoder → filters → live angles, on the items as they arrived) and those of a later replay of the
//! raw log are identical, sample by sample and bit for bit — also with faults on the link.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_core::pipeline::LiveAngleSample;
use handmocap_protocol::{ImuConfig, ImuId};
use handmocap_session::derive::replay::{LiveChainOptions, live_chain_for, replay_live_angles};
use handmocap_session::device::READ_TIMEOUT;
use handmocap_session::device::link::{Link, LinkItem};
use handmocap_session::device::sim::{FaultPlan, Pacing, ScenarioKind, SimConfig, SimTransport};
use handmocap_session::recording::{Recorder, SessionMeta, SessionSource};

/// Live angle samples with the device time (µs) of their frame.
type Samples = Vec<(LiveAngleSample, u64)>;

fn live_and_replayed(config: &SimConfig, seconds: f64) -> (Samples, Samples) {
    let dir = tempfile::tempdir().unwrap();
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let meta = SessionMeta {
        imu_configs: handmocap_session::recording::session::imu_config_entries(&configs),
        source: Some(SessionSource::Sim {
            config: config.clone(),
        }),
        strip_fingers: config.strip_fingers,
        ..SessionMeta::default()
    };
    let mut chain = live_chain_for(&meta, LiveChainOptions::nominal(100.0)).unwrap();
    let mut live = Vec::new();
    let mut recorder = Recorder::create(dir.path(), meta).unwrap();
    let mut link = Link::new(SimTransport::new(config, Pacing::AsFastAsPossible).unwrap());
    // Every item into the recording and, as it arrives, into the live chain.
    let end_s = std::cell::Cell::new(0.0f64);
    let mut on = |item: LinkItem<'_>| {
        recorder.record(&item);
        if let LinkItem::Decoded(d) = &item {
            chain.push(d, &mut |s, t| {
                end_s.set(s.t_s);
                live.push((s.clone(), t));
            });
        }
    };
    link.handshake(&mut on).unwrap();
    link.configure(&configs, &mut on).unwrap();
    link.start(&mut on).unwrap();
    while end_s.get() < seconds {
        link.poll(READ_TIMEOUT, &mut on);
    }
    link.stop(&mut on).unwrap();
    recorder.finish(Some(seconds)).unwrap();
    let replay = replay_live_angles(dir.path(), LiveChainOptions::nominal(100.0)).unwrap();
    assert!(replay.damage.is_none());
    (live, replay.samples)
}

fn assert_identical(live: &[(LiveAngleSample, u64)], replay: &[(LiveAngleSample, u64)]) {
    assert_eq!(live.len(), replay.len());
    for (k, (a, b)) in live.iter().zip(replay).enumerate() {
        assert_eq!(a.1, b.1, "device time of sample {k}");
        assert_eq!(a.0, b.0, "sample {k}");
    }
}

#[test]
fn replayed_angles_equal_the_live_ones_sample_by_sample() {
    let config = SimConfig {
        scenario: ScenarioKind::Mixed,
        seed: 3,
        ..SimConfig::default()
    };
    let (live, replay) = live_and_replayed(&config, 12.0);
    println!(
        "clean link: {} live samples, all identical in the replay",
        live.len()
    );
    assert!(live.len() >= 1190);
    assert_identical(&live, &replay);
    // Not trivially equal: the angles move.
    let pip = |s: &LiveAngleSample| {
        let j = handmocap_core::anatomy::Joint::Pip(handmocap_core::anatomy::Finger::Middle);
        s.angles.get(j).map(|a| a[0])
    };
    let (lo, hi) = live
        .iter()
        .filter_map(|s| pip(&s.0))
        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(v), h.max(v)));
    assert!(hi - lo > 0.5, "{lo} {hi}");
}

#[test]
fn replay_equals_live_across_unplugs_drops_and_corruption() {
    let config = SimConfig {
        scenario: ScenarioKind::Fist,
        seed: 8,
        faults: FaultPlan::parse("unplug:index@2-3,usb-drop@4-4.4,corrupt:2e-5").unwrap(),
        ..SimConfig::default()
    };
    let (live, replay) = live_and_replayed(&config, 8.0);
    println!(
        "faulty link: {} live samples, all identical in the replay",
        live.len()
    );
    assert!(live.len() > 500);
    assert_identical(&live, &replay);
}
