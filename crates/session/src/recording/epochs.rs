//! One session time line for a recording that holds several streams.
//!
//! Sample indices count from 0 at each `StreamStarted`, so a stream restarted within a recording (the
//! setup applied again, or a unit that lost power and came back) would put its samples on top of the
//! earlier ones. Each stream is an *epoch*: its index 0 is placed on the session time line after the
//! previous epoch, by the unit's clock (`StreamStarted` carries the device time) when that clock ran on,
//! or by the host's clock (the raw log's record times) when it went back (the unit restarted). The
//! derivation shifts each epoch's sample indices and times by its start, so every consumer (angles,
//! exports, the report, Review) sees one increasing time line with the gap between the streams empty.

use handmocap_protocol::config::MAG_RATE_HZ;
use handmocap_protocol::{Decoded, DeviceEvent, DeviceMessage, ImuId};
use serde::Serialize;

/// Stream time a frame covers, s: on the unit's clock from the stream's start (`start_us`), the
/// frame's read plus one sample period; without a start, by its indices (which count the chip's
/// own clock, up to 1 % off the unit's).
pub fn covered_s(
    d: &handmocap_protocol::ImuData,
    start_us: Option<u64>,
    config: &handmocap_protocol::ImuConfig,
) -> f64 {
    match start_us.and_then(|s| d.t_dev_us.checked_sub(s)) {
        Some(us) => (us + config.period_ticks() * 1000) as f64 / 1e6,
        None => (f64::from(d.first_index) + d.records.len() as f64) * config.period_s(),
    }
}

/// Which clock placed an epoch on the session time line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EpochClock {
    /// The first stream: session time is its stream time (less the recording's origin when the
    /// recording began in it).
    First,
    /// The unit's clock ran on since the previous stream (same power-on): exact to the tick.
    Device,
    /// The unit's clock went back (it restarted): the host's record times, to a few ms.
    Host,
}

/// One stream of a session.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Epoch {
    /// Session time of the stream's sample index 0, s.
    pub start_s: f64,
    /// Session time just after the stream's last sample, s.
    pub end_s: f64,
    pub clock: EpochClock,
    #[serde(skip)]
    t_dev_start_us: u64,
}

/// Places every stream of a recording on the session time line as the raw log is replayed.
#[derive(Clone, Debug)]
pub struct Epochs {
    periods_s: Vec<f64>,
    epochs: Vec<Epoch>,
    last_t_dev_us: Option<u64>,
    /// Host time of the last record that carried data, µs.
    last_data_host_us: u64,
}

impl Epochs {
    /// `period_s(imu)`: each IMU's ACC/GYR sample period.
    pub fn new(period_s: impl Fn(ImuId) -> f64) -> Epochs {
        Epochs {
            periods_s: ImuId::all().map(period_s).collect(),
            epochs: Vec::new(),
            last_t_dev_us: None,
            last_data_host_us: 0,
        }
    }

    /// For a recording that began in a running stream: that stream is the first epoch, its index 0
    /// at session time `-origin.stream_s`.
    pub fn with_origin(
        mut self,
        origin: Option<&crate::recording::session::StreamOrigin>,
    ) -> Epochs {
        if let Some(o) = origin {
            let start_s = -(o.stream_s * 1000.0).round() / 1000.0;
            self.epochs.push(Epoch {
                start_s,
                end_s: 0.0,
                clock: EpochClock::First,
                t_dev_start_us: o.t_dev_start_us,
            });
            self.last_t_dev_us = Some(o.t_dev_start_us);
        }
        self
    }

    /// Takes one decoded item that arrived in a raw-log record written at `host_t_us`.
    pub fn on_item(&mut self, item: &Decoded, host_t_us: u64) {
        match item {
            Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted { t_dev_us })) => {
                let t_dev_us = *t_dev_us;
                let (start_s, clock) = match self.epochs.last() {
                    None => (0.0, EpochClock::First),
                    Some(prev) => {
                        let end_s = prev.end_s;
                        let same_power_on = t_dev_us > prev.t_dev_start_us
                            && self.last_t_dev_us.is_none_or(|t| t_dev_us >= t);
                        if same_power_on {
                            let s = prev.start_s + (t_dev_us - prev.t_dev_start_us) as f64 * 1e-6;
                            (s.max(end_s), EpochClock::Device)
                        } else {
                            let gap_s =
                                host_t_us.saturating_sub(self.last_data_host_us) as f64 * 1e-6;
                            (end_s + gap_s, EpochClock::Host)
                        }
                    }
                };
                // On whole milliseconds, so that every rate's indices shift by whole samples.
                let start_s = (start_s * 1000.0).round() / 1000.0;
                self.epochs.push(Epoch {
                    start_s,
                    end_s: start_s,
                    clock,
                    t_dev_start_us: t_dev_us,
                });
                self.last_t_dev_us = Some(t_dev_us);
            }
            Decoded::Message(DeviceMessage::ImuData(d)) => {
                self.last_t_dev_us = Some(d.t_dev_us);
                self.last_data_host_us = host_t_us;
                let period_s = self.periods_s[d.imu.index()];
                let start_s = self.offset_s();
                if let Some(e) = self.epochs.last_mut() {
                    let acc_end = (f64::from(d.first_index) + d.records.len() as f64) * period_s;
                    let mag_end =
                        (f64::from(d.mag_first_index) + d.mags.len() as f64) / MAG_RATE_HZ;
                    e.end_s = e.end_s.max(start_s + acc_end.max(mag_end));
                }
            }
            _ => {}
        }
    }

    /// Session time of the current stream's index 0 (0 before the first stream).
    pub fn offset_s(&self) -> f64 {
        self.epochs.last().map_or(0.0, |e| e.start_s)
    }

    /// Whole samples at `period_s` that the current stream's indices are shifted by (negative in a
    /// recording that began in a running stream: its first samples come before session time 0).
    pub fn index_shift(&self, period_s: f64) -> i64 {
        (self.offset_s() / period_s).round() as i64
    }

    /// The streams so far, in order.
    pub fn epochs(&self) -> &[Epoch] {
        &self.epochs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_protocol::ImuData;

    fn started(t_dev_us: u64) -> Decoded {
        Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted {
            t_dev_us,
        }))
    }

    fn data(t_dev_us: u64, first_index: u32, n: usize) -> Decoded {
        Decoded::Message(DeviceMessage::ImuData(ImuData {
            imu: ImuId::BASE,
            seq: 0,
            t_dev_us,
            first_index,
            records: vec![Default::default(); n],
            mag_first_index: first_index / 10,
            mags: Vec::new(),
        }))
    }

    #[test]
    fn a_restart_on_the_same_clock_is_placed_by_device_time_and_after_a_reboot_by_host_time() {
        let mut e = Epochs::new(|_| 1e-3);
        e.on_item(&started(5_000_000), 100);
        e.on_item(&data(7_000_000, 1990, 10), 2_000_000);
        assert_eq!(e.index_shift(1e-3), 0);
        // Restarted 1.5 s (device time) after the first start, while the first ran 2 s: after it.
        e.on_item(&started(8_000_000), 2_100_000);
        assert_eq!(e.epochs()[1].clock, EpochClock::Device);
        assert_eq!(e.epochs()[1].start_s, 3.0);
        assert_eq!(e.index_shift(1e-3), 3000);
        assert_eq!(e.index_shift(0.01), 300);
        e.on_item(&data(8_500_000, 490, 10), 2_600_000);
        assert!((e.epochs()[1].end_s - 3.5).abs() < 1e-9);
        // The unit restarted (its clock is back near power-on): 0.7 s of host time since the data.
        e.on_item(&started(2_400_000), 3_300_000);
        assert_eq!(e.epochs()[2].clock, EpochClock::Host);
        assert!((e.epochs()[2].start_s - 4.2).abs() < 1e-9);
    }
}
