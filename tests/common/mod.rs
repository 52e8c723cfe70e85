//! Helpers shared by the integration tests: run the simulated base unit through the real link and
//! decoder and collect what the host saw.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use handmocap::device::READ_TIMEOUT;
use handmocap::device::link::{Link, LinkItem};
use handmocap::device::sim::{Pacing, SimConfig, SimTransport};
use handmocap::protocol::{Decoded, DeviceMessage, Gap, ImuConfig, ImuData, ImuId};

/// Everything the host decoded from one simulated run.
pub struct HostView {
    pub frames: Vec<ImuData>,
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

    /// Lost samples the host reported for `imu`: (acc/gyr, mag).
    pub fn reported_lost(&self, imu: ImuId) -> (u64, u64) {
        let sum = |s: handmocap::protocol::Sensor| {
            self.gaps
                .iter()
                .filter(|g| g.imu == imu && g.sensor == s)
                .map(|g| u64::from(g.lost))
                .sum::<u64>()
        };
        (
            sum(handmocap::protocol::Sensor::Acc),
            sum(handmocap::protocol::Sensor::Mag),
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
            LinkItem::Decoded(Decoded::Rejected(r)) => rejected_bytes += r.len,
            LinkItem::LinkLost(_) => link_losses += 1,
            _ => {}
        };
        link.handshake(&mut on).expect("handshake");
        let configs: Vec<(ImuId, ImuConfig)> = ImuId::all().map(|i| (i, imu_config)).collect();
        link.configure(&configs, &mut on).expect("configure");
        link.start(&mut on).expect("start");
        let mut polls = 0u64;
        while stream_time.get() < seconds {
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
        gaps,
        rejected_bytes,
        link_losses,
        link,
    }
}
