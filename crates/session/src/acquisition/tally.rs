//! What a connection received, counted: records, gaps, link losses and the recorded stream time. It
//! counts only; it never stores or forwards what it counts.

use crate::device::link::LinkItem;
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
    /// Time recorded: the latest sample time of any IMU, the streams of a restarted stream added up
    /// (so `record --seconds` is the recording's length, however often the unit restarted).
    pub stream_time_s: f64,
    pub events: Vec<DeviceEvent>,
    /// Where the current stream starts in `stream_time_s`, and how many streams began.
    stream_offset_s: f64,
    streams: u32,
}

impl CaptureTally {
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
                let period_s = configs
                    .iter()
                    .find(|(imu, _)| *imu == d.imu)
                    .map_or(ImuConfig::default().period_s(), |(_, c)| c.period_s());
                let end = (f64::from(d.first_index) + d.records.len() as f64) * period_s;
                self.stream_time_s = self.stream_time_s.max(self.stream_offset_s + end);
            }
            LinkItem::Decoded(Decoded::Message(DeviceMessage::Event(e))) => {
                if let DeviceEvent::StreamStarted { .. } = e {
                    if self.streams > 0 {
                        self.stream_offset_s = self.stream_time_s;
                    }
                    self.streams += 1;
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
