//! Helpers shared by the integration tests: run the simulated base unit through the real link and
//! decoder and collect what the host saw; locate BROAD data (skipping when absent); synthetic IMU
//! signals. Never asserts anything about the code under test itself.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use handmocap_protocol::{Decoded, DeviceMessage, Gap, ImuConfig, ImuData, ImuId};
use handmocap_session::device::READ_TIMEOUT;
use handmocap_session::device::Transport;
use handmocap_session::device::link::{Link, LinkItem};
use handmocap_session::device::sim::{Pacing, SimConfig, SimTransport};

use glam::{DQuat, DVec3};
use handmocap_session::broad::default_data_dir;
use std::path::PathBuf;

/// Everything the host decoded from one simulated run.
pub struct HostView {
    pub frames: Vec<ImuData>,
    /// The unit's clock at stream time 0 (its `StreamStarted`).
    pub stream_start_us: Option<u64>,
    pub gaps: Vec<Gap>,
    pub rejected_bytes: u64,
    pub link_losses: u32,
    pub link: Link<SimTransport>,
}

impl HostView {
    pub fn decoded_acc_gyr(&self, imu: ImuId) -> u64 {
        self.frames
            .iter()
            .filter(|f| f.imu == imu)
            .map(|f| f.records.len() as u64)
            .sum()
    }

    pub fn decoded_mag(&self, imu: ImuId) -> u64 {
        self.frames
            .iter()
            .filter(|f| f.imu == imu)
            .map(|f| f.mags.len() as u64)
            .sum()
    }

    /// Asserts that every decoded ACC/GYR and MAG sample of `imu` equals, bit for bit, what the
    /// simulated chip produced at its index, by the simulator's `log` (it must keep raw samples; the
    /// caller holds the unit, whose lock is not re-entrant); returns how many of each were compared.
    pub fn assert_equal_to_the_chips(
        &self,
        log: &handmocap_session::device::sim::SimLog,
        imu: ImuId,
    ) -> (u64, u64) {
        let log = log.imu(imu);
        let mut compared = (0, 0);
        for f in self.frames.iter().filter(|f| f.imu == imu) {
            for (k, rec) in f.records.iter().enumerate() {
                let index = f.first_index + k as u32;
                assert_eq!(log.acc_gyr_at(index), Some(rec), "{imu} sample {index}");
                compared.0 += 1;
            }
            for (k, m) in f.mags.iter().enumerate() {
                let index = f.mag_first_index + k as u32;
                assert_eq!(log.mag_at(index), Some(m), "{imu} mag sample {index}");
                compared.1 += 1;
            }
        }
        compared
    }

    /// Lost samples the host reported for `imu`: (acc/gyr, mag).
    pub fn reported_lost(&self, imu: ImuId) -> (u64, u64) {
        let sum = |s: handmocap_protocol::Sensor| {
            self.gaps
                .iter()
                .filter(|g| g.imu == imu && g.sensor == s)
                .map(|g| u64::from(g.lost))
                .sum::<u64>()
        };
        (
            sum(handmocap_protocol::Sensor::Acc),
            sum(handmocap_protocol::Sensor::Mag),
        )
    }
}

/// Streams `seconds` of stream time from a simulator built from `config`, all 17 IMUs at `imu_config`.
pub fn run_sim(config: &SimConfig, imu_config: ImuConfig, seconds: f64) -> HostView {
    let transport = SimTransport::new(config, Pacing::AsFastAsPossible).expect("simulator");
    let mut link = Link::new(transport);
    let mut frames = Vec::new();
    let mut gaps = Vec::new();
    let mut rejected_bytes = 0;
    let mut link_losses = 0;
    let stream_time = std::cell::Cell::new(0.0f64);
    let mut stream_start_us = None;
    let period = imu_config.period_s();
    {
        let mut on = |item: LinkItem<'_>| match item {
            LinkItem::Decoded(Decoded::Message(DeviceMessage::ImuData(d))) => {
                stream_time.set(
                    stream_time
                        .get()
                        .max((f64::from(d.first_index) + d.records.len() as f64) * period),
                );
                frames.push(d);
            }
            LinkItem::Decoded(Decoded::Gap(g)) => gaps.push(g),
            LinkItem::Decoded(Decoded::Message(DeviceMessage::Event(
                handmocap_protocol::DeviceEvent::StreamStarted { t_dev_us },
            ))) => stream_start_us = stream_start_us.or(Some(t_dev_us)),
            LinkItem::Decoded(Decoded::Rejected(r)) => rejected_bytes += r.len,
            LinkItem::LinkLost(_) => link_losses += 1,
            _ => {}
        };
        link.handshake(&mut on).expect("handshake");
        let configs: Vec<(ImuId, ImuConfig)> = ImuId::all().map(|i| (i, imu_config)).collect();
        link.configure(&configs, &mut on).expect("configure");
        link.start(&mut on).expect("start");
        let mut polls = 0u64;
        // Until the data of `seconds` of the unit's time has arrived: the samples' own indices count
        // each chip's clock, which may run up to 1 % off.
        let start_s = link.transport().device_time_s().unwrap_or(0.0);
        let elapsed =
            |link: &Link<SimTransport>| link.transport().device_time_s().unwrap_or(0.0) - start_s;
        while stream_time.get() < seconds || elapsed(&link) < seconds {
            link.poll(READ_TIMEOUT, &mut on);
            polls += 1;
            assert!(
                polls < 10_000_000,
                "stream stopped at {} s",
                stream_time.get()
            );
        }
        // Stop: the device flushes its FIFOs and reports where each IMU ended, then the queue drains.
        link.stop(&mut on).expect("stop");
        for _ in 0..20 {
            link.poll(READ_TIMEOUT, &mut on);
        }
    }
    HostView {
        frames,
        stream_start_us,
        gaps,
        rejected_bytes,
        link_losses,
        link,
    }
}

/// The BROAD directory, or `None` after printing a skip line if it does not exist. Under
/// `HANDMOCAP_REQUIRE_BROAD=1` (CI) a missing directory fails the test instead.
pub fn broad_dir_or_skip() -> Option<PathBuf> {
    let dir = default_data_dir();
    if dir.is_dir() {
        Some(dir)
    } else if std::env::var("HANDMOCAP_REQUIRE_BROAD").is_ok_and(|v| v == "1") {
        panic!(
            "HANDMOCAP_REQUIRE_BROAD=1 but the BROAD data is not at {} (set HANDMOCAP_BROAD_DIR)",
            dir.display()
        );
    } else {
        println!("skipped: BROAD data not found at {}", dir.display());
        None
    }
}

/// Whether the slow tier runs: the accuracy runs over one-minute recordings, soak-length runs and
/// million-input fuzzing, behind `HANDMOCAP_FULL_TESTS=1` (CI sets it; CONTRIBUTING.md).
pub fn full_tier() -> bool {
    std::env::var("HANDMOCAP_FULL_TESTS").is_ok_and(|v| v == "1")
}

/// `true` (after saying so) when the slow tier is off: a slow test then returns at once.
pub fn skip_slow(test: &str) -> bool {
    let skip = !full_tier();
    if skip {
        println!("skipped: {test} is in the slow tier (set HANDMOCAP_FULL_TESTS=1)");
    }
    skip
}

/// A value several tests use, made once per test binary: the first test to ask for `key` makes it,
/// tests asking meanwhile wait for it, later ones share it. `make` must be deterministic (the
/// simulator is, per seed), so which test makes it does not change what any test sees.
pub fn once_per_binary<T: Send + Sync + 'static>(
    key: &str,
    make: impl FnOnce() -> T,
) -> &'static T {
    type Cell = std::sync::OnceLock<Box<dyn std::any::Any + Send + Sync>>;
    static CELLS: std::sync::OnceLock<
        std::sync::Mutex<std::collections::HashMap<String, &'static Cell>>,
    > = std::sync::OnceLock::new();
    let mut cells = CELLS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let cell: &'static Cell = cells
        .entry(key.to_owned())
        .or_insert_with(|| Box::leak(Box::new(Cell::new())));
    // The map is not held while the value is made: other keys are made meanwhile.
    drop(cells);
    cell.get_or_init(|| Box::new(make()))
        .downcast_ref::<T>()
        .unwrap_or_else(|| panic!("{key} was made with another type"))
}

/// An empty directory for a value shared through [`once_per_binary`], under Cargo's temporary
/// directory for integration tests (not removed at the end, so it is emptied here on first use
/// and no run leaves more than one copy behind).
pub fn shared_dir(key: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("shared")
        .join(key);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Path of the trial file whose name starts with `NN_` in `dir`.
pub fn trial_file(dir: &std::path::Path, number: &str) -> PathBuf {
    let prefix = format!("{number}_");
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(&prefix)
        })
        .collect();
    entries.sort();
    entries.into_iter().next().unwrap()
}

/// Earth field used by the synthetic signals: ENU, ~49 µT, 60° dip (µT).
pub const MAG_WORLD_UT: DVec3 = DVec3::new(0.0, 24.5, -42.4);
/// Gravity reaction seen by an accelerometer at rest, ENU (m/s²).
pub const ACC_WORLD_M_S2: DVec3 = DVec3::new(0.0, 0.0, 9.81);

/// Synthetic IMU: sensor rotating about a tilted axis with a slowly varying rate, no noise.
/// Returns (gyr, acc, mag, truth) per sample at period `ts`.
pub struct Synthetic {
    pub gyr_rad_s: Vec<DVec3>,
    pub acc_m_s2: Vec<DVec3>,
    pub mag_ut: Vec<DVec3>,
    pub truth: Vec<DQuat>,
}

pub fn synthetic(n: usize, ts: f64, rest_s: f64) -> Synthetic {
    let mut q = DQuat::from_rotation_z(0.3) * DQuat::from_rotation_x(0.2);
    let mut out = Synthetic {
        gyr_rad_s: Vec::with_capacity(n),
        acc_m_s2: Vec::with_capacity(n),
        mag_ut: Vec::with_capacity(n),
        truth: Vec::with_capacity(n),
    };
    for k in 0..n {
        let t = k as f64 * ts;
        let w = if t < rest_s {
            DVec3::ZERO
        } else {
            let s = t - rest_s;
            DVec3::new(
                0.6 * (0.7 * s).sin(),
                0.4 * (0.45 * s).cos(),
                0.5 * (0.3 * s).sin(),
            )
        };
        // exact integration of a constant rate over one step
        q = (q * DQuat::from_scaled_axis(w * ts)).normalize();
        let inv = q.conjugate();
        out.gyr_rad_s.push(w);
        out.acc_m_s2.push(inv * ACC_WORLD_M_S2);
        out.mag_ut.push(inv * MAG_WORLD_UT);
        out.truth.push(q);
    }
    out
}

/// Angle between two orientations (rad).
pub fn angle_rad(a: DQuat, b: DQuat) -> f64 {
    let d = (a * b.conjugate()).normalize();
    2.0 * d.w.abs().min(1.0).acos()
}

/// Records `seconds` of the simulator into a new session at `dir` as `handmocap record` does
/// (`acquisition::record_simulated`), asserting that the recording ran its full duration.
pub fn record_session(
    dir: &std::path::Path,
    config: &SimConfig,
    seconds: f64,
) -> handmocap_session::acquisition::HeadlessOutcome {
    let outcome = handmocap_session::acquisition::record_simulated(dir, config, seconds)
        .expect("simulated recording");
    assert_eq!(
        outcome.end,
        handmocap_session::acquisition::HeadlessEnd::Duration
    );
    outcome
}
