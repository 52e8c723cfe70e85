//! What a connection received, counted: records, gaps, link losses and the recorded stream time. It
//! counts only; it never stores or forwards what it counts.

use crate::device::link::LinkItem;
use crate::recording::epochs::covered_s;
use handmocap_protocol::{Decoded, DeviceEvent, DeviceMessage, Gap, ImuConfig, ImuId};

/// What was received since the connection: ACC/GYR records and MAG samples per IMU, every gap, and
/// the link's troubles. A headless recording reports it; tests compare it with the session's file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CaptureTally {
    pub acc_gyr: Vec<u64>,
    pub mag: Vec<u64>,
    pub gaps: Vec<Gap>,
    pub rejected_bytes: u64,
    pub link_losses: u32,
    /// Time recorded: the latest stream time any frame covers, on the unit's clock ([`covered_s`]),
    /// the streams of a restarted stream added up (so `record --seconds` is the recording's length,
    /// however often the unit restarted).
    pub stream_time_s: f64,
    pub events: Vec<DeviceEvent>,
    /// Where the current stream starts in `stream_time_s`, and how many streams began.
    stream_offset_s: f64,
    streams: u32,
    /// The current stream's start on the unit's clock (µs) and each magnetometer's timing, as its
    /// events gave them: what a recording that joins the stream needs of them.
    stream_start_us: Option<u64>,
    mag_offsets_us: Vec<(ImuId, u32)>,
}

impl CaptureTally {
    /// Where a recording that joins the current stream at its stream time `now_s` begins: the next
    /// instant on every enabled sensor's sample grid. `None` before a stream has started.
    pub(super) fn origin_after(
        &self,
        now_s: f64,
        configs: &[(ImuId, ImuConfig)],
    ) -> Option<crate::recording::session::StreamOrigin> {
        let periods = configs
            .iter()
            .filter(|(_, c)| c.enabled)
            .map(|(_, c)| c.period_ticks());
        Some(crate::recording::session::StreamOrigin {
            stream_s: crate::recording::session::StreamOrigin::next_after(now_s, periods),
            t_dev_start_us: self.stream_start_us?,
            mag_offsets_us: self.mag_offsets_us.clone(),
        })
    }

    pub(super) fn new() -> CaptureTally {
        CaptureTally {
            acc_gyr: vec![0; ImuId::COUNT],
            mag: vec![0; ImuId::COUNT],
            ..CaptureTally::default()
        }
    }

    pub(super) fn on_item(&mut self, item: &LinkItem<'_>, configs: &[(ImuId, ImuConfig)]) {
        match item {
            LinkItem::Decoded(Decoded::Message(DeviceMessage::ImuData(d))) => {
                let i = d.imu.index();
                self.acc_gyr[i] += d.records.len() as u64;
                self.mag[i] += d.mags.len() as u64;
                let config = configs
                    .iter()
                    .find(|(imu, _)| *imu == d.imu)
                    .map_or(ImuConfig::default(), |(_, c)| *c);
                let end = covered_s(d, self.stream_start_us, &config);
                self.stream_time_s = self.stream_time_s.max(self.stream_offset_s + end);
            }
            LinkItem::Decoded(Decoded::Message(DeviceMessage::Event(e))) => {
                match e {
                    DeviceEvent::StreamStarted { t_dev_us } => {
                        if self.streams > 0 {
                            self.stream_offset_s = self.stream_time_s;
                        }
                        self.streams += 1;
                        self.stream_start_us = Some(*t_dev_us);
                        self.mag_offsets_us.clear();
                    }
                    DeviceEvent::MagTiming { imu, offset_us, .. } => {
                        self.mag_offsets_us.retain(|(i, _)| i != imu);
                        self.mag_offsets_us.push((*imu, *offset_us));
                    }
                    _ => {}
                }
                self.events.push(*e);
            }
            LinkItem::Decoded(Decoded::Gap(g)) => self.gaps.push(*g),
            LinkItem::Decoded(Decoded::Rejected(r)) => self.rejected_bytes += r.len,
            LinkItem::LinkLost(_) => self.link_losses += 1,
            _ => {}
        }
    }
}
