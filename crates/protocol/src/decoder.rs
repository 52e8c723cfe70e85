//! The host's streaming decoder: bytes in, typed messages out, plus a typed [`Gap`] for every sample lost.
//!
//! Loss is measured, not guessed: each data frame carries the index of its first sample (counted by the
//! firmware from the IMU's data-ready interrupts), so the decoder knows the exact number of samples that
//! never arrived. The cause is attributed from what happened since the IMU's previous frame, in this
//! order: FIFO overflow events (with their exact counts), an unplugged unit, a link reset, a device
//! transmit overflow, a corrupted frame; whatever remains is `Unknown`. Pure: no IO, no clock.

use alloc::vec;
use alloc::vec::Vec;

use alloc::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::frame::{FrameParser, ParsedFrame, SkipReason};
use super::imu_id::{ImuId, UnitSlot};
use super::message::{DeviceEvent, DeviceMessage, MessageError};

/// A sensor of an IMU. ACC and GYR share FIFO records, so they always lose the same samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Sensor {
    Acc,
    Gyr,
    Mag,
}

impl Sensor {
    pub const ALL: [Sensor; 3] = [Sensor::Acc, Sensor::Gyr, Sensor::Mag];

    pub fn name(self) -> &'static str {
        match self {
            Sensor::Acc => "acc",
            Sensor::Gyr => "gyr",
            Sensor::Mag => "mag",
        }
    }
}

/// Why samples are missing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum GapCause {
    /// The IMU's 512-byte FIFO filled before the firmware read it (the host or MCU fell behind).
    FifoOverflow,
    /// The unit was unplugged (or the forearm link lost) for this long.
    Unplugged,
    /// The USB link went down and came back.
    LinkLost,
    /// The device dropped whole frames because its transmit queue was full.
    DeviceTxOverflow,
    /// A frame failed its integrity check and was discarded.
    Corrupted,
    /// The recording's raw log was damaged here: the samples were received but their record on disk
    /// cannot be read.
    Damaged,
    Unknown,
}

impl GapCause {
    pub fn name(self) -> &'static str {
        match self {
            GapCause::FifoOverflow => "fifo_overflow",
            GapCause::Unplugged => "unplugged",
            GapCause::LinkLost => "link_lost",
            GapCause::DeviceTxOverflow => "device_tx_overflow",
            GapCause::Corrupted => "corrupted",
            GapCause::Damaged => "damaged",
            GapCause::Unknown => "unknown",
        }
    }
}

/// `lost` consecutive samples of one sensor, starting at sample index `first_lost_index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Gap {
    pub imu: ImuId,
    pub sensor: Sensor,
    pub cause: GapCause,
    pub first_lost_index: u32,
    pub lost: u32,
}

/// Why bytes were passed over.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RejectReason {
    Frame(SkipReason),
    /// The frame was intact but its content does not parse.
    Malformed(MessageError),
}

/// A run of received bytes that produced no message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rejected {
    /// Stream offset of the first byte.
    pub offset: u64,
    pub len: u64,
    pub reason: RejectReason,
}

/// One item out of the decoder.
#[derive(Clone, Debug, PartialEq)]
pub enum Decoded {
    Message(DeviceMessage),
    Gap(Gap),
    Rejected(Rejected),
    /// A sample index went backwards without a stream restart; counting restarts from the new index.
    IndexReset {
        imu: ImuId,
        sensor: Sensor,
        expected: u32,
        got: u32,
    },
}

#[derive(Clone, Debug, Default)]
struct Track {
    next_acc_gyr: Option<u32>,
    next_mag: Option<u32>,
    /// FIFO overflow reports not yet matched with an index jump: (first lost index, count).
    overflows: Vec<(u32, u32)>,
    mag_overflows: Vec<(u32, u32)>,
    /// Unplugged without indices (older firmware): the whole next gap is the unplug's.
    unplugged: bool,
    /// Where samples stopped at the last unplug, (ACC/GYR, MAG), until the unit is back.
    unplugged_from: Option<(u32, u32)>,
    /// Index ranges `[from, to)` lost while the unit was away, not yet matched with a gap.
    away: Vec<(u32, u32)>,
    mag_away: Vec<(u32, u32)>,
    link_epoch: u64,
    tx_epoch: u64,
    corrupt_epoch: u64,
    damage_epoch: u64,
}

impl Track {
    /// The FIFO overflow reports not yet matched, of `sensor`'s records.
    fn overflows_of(&self, sensor: Sensor) -> &[(u32, u32)] {
        match sensor {
            Sensor::Mag => &self.mag_overflows,
            _ => &self.overflows,
        }
    }

    /// The index ranges lost while the unit was away, of `sensor`'s records.
    fn away_of(&self, sensor: Sensor) -> &[(u32, u32)] {
        match sensor {
            Sensor::Mag => &self.mag_away,
            _ => &self.away,
        }
    }
}

/// Streaming decoder for the device-to-host byte stream.
#[derive(Debug)]
pub struct StreamDecoder {
    parser: FrameParser,
    out: VecDeque<Decoded>,
    tracks: Vec<Track>,
    present: [bool; 7],
    link_epoch: u64,
    tx_epoch: u64,
    corrupt_epoch: u64,
    damage_epoch: u64,
}

impl Default for StreamDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl StreamDecoder {
    pub fn new() -> StreamDecoder {
        StreamDecoder {
            parser: FrameParser::new(),
            out: VecDeque::new(),
            tracks: vec![Track::default(); ImuId::COUNT],
            present: [false; 7],
            link_epoch: 0,
            tx_epoch: 0,
            corrupt_epoch: 0,
            damage_epoch: 0,
        }
    }

    /// Feeds received bytes; call [`StreamDecoder::next_item`] until it returns `None`.
    pub fn push(&mut self, bytes: &[u8]) {
        self.parser.push(bytes);
    }

    /// Stream offset of the next byte the decoder has not consumed.
    pub fn offset(&self) -> u64 {
        self.parser.offset()
    }

    /// The link went down: bytes of a partial frame are dropped and losses until the next frame of each
    /// IMU are attributed to the link.
    pub fn link_reset(&mut self) {
        if let Some(skipped) = self.parser.discard_buffered() {
            self.push_rejected(skipped);
        }
        self.link_epoch += 1;
    }

    /// Part of a recorded byte stream is missing (a damaged stretch of the raw log): bytes of a partial
    /// frame are dropped and losses until the next frame of each IMU are attributed to the damage.
    pub fn log_damaged(&mut self) {
        if let Some(skipped) = self.parser.discard_buffered() {
            self.push_rejected(skipped);
        }
        self.damage_epoch += 1;
    }

    /// Reports a trailing partial frame at the end of a recording.
    pub fn finish(&mut self) {
        if let Some(skipped) = self.parser.discard_buffered() {
            self.push_rejected(skipped);
        }
    }

    pub fn next_item(&mut self) -> Option<Decoded> {
        loop {
            if let Some(item) = self.out.pop_front() {
                return Some(item);
            }
            let parsed = match self.parser.next_frame()? {
                ParsedFrame::Frame {
                    kind,
                    payload,
                    offset,
                } => DeviceMessage::parse(kind, payload).map_err(|e| Rejected {
                    offset,
                    len: (payload.len() + 10) as u64,
                    reason: RejectReason::Malformed(e),
                }),
                ParsedFrame::Skipped {
                    offset,
                    len,
                    reason,
                } => Err(Rejected {
                    offset,
                    len,
                    reason: RejectReason::Frame(reason),
                }),
            };
            match parsed {
                Ok(msg) => self.on_message(msg),
                Err(rej) => {
                    self.corrupt_epoch += 1;
                    self.out.push_back(Decoded::Rejected(rej));
                }
            }
        }
    }

    fn push_rejected(&mut self, p: ParsedFrame<'_>) {
        if let ParsedFrame::Skipped {
            offset,
            len,
            reason,
        } = p
        {
            self.corrupt_epoch += 1;
            self.out.push_back(Decoded::Rejected(Rejected {
                offset,
                len,
                reason: RejectReason::Frame(reason),
            }));
        }
    }

    fn on_message(&mut self, msg: DeviceMessage) {
        match &msg {
            DeviceMessage::ImuData(d) => {
                let n = d.records.len() as u32;
                let n_mag = d.mags.len() as u32;
                self.check_index(d.imu, Sensor::Acc, d.first_index, n);
                self.check_index(d.imu, Sensor::Mag, d.mag_first_index, n_mag);
                let (link, tx, corrupt, damage) = (
                    self.link_epoch,
                    self.tx_epoch,
                    self.corrupt_epoch,
                    self.damage_epoch,
                );
                let t = &mut self.tracks[d.imu.index()];
                t.overflows.clear();
                t.mag_overflows.clear();
                t.unplugged = false;
                t.away.clear();
                t.mag_away.clear();
                t.link_epoch = link;
                t.tx_epoch = tx;
                t.corrupt_epoch = corrupt;
                t.damage_epoch = damage;
            }
            DeviceMessage::UnitInfo { info, .. } => {
                self.present[usize::from(info.slot.code())] = info.present;
            }
            DeviceMessage::Event(e) => self.on_event(*e),
            DeviceMessage::Ack { .. } | DeviceMessage::DeviceInfo { .. } => {}
        }
        self.out.push_back(Decoded::Message(msg));
    }

    fn on_event(&mut self, e: DeviceEvent) {
        match e {
            DeviceEvent::StreamStarted { .. } => {
                let (link, tx, corrupt, damage) = (
                    self.link_epoch,
                    self.tx_epoch,
                    self.corrupt_epoch,
                    self.damage_epoch,
                );
                for imu in ImuId::all() {
                    let present = self.present[usize::from(imu.slot().code())];
                    let start = present.then_some(0);
                    self.tracks[imu.index()] = Track {
                        next_acc_gyr: start,
                        next_mag: start,
                        link_epoch: link,
                        tx_epoch: tx,
                        corrupt_epoch: corrupt,
                        damage_epoch: damage,
                        ..Track::default()
                    };
                }
            }
            DeviceEvent::StreamStopped { next_index, .. } => {
                // Samples after each IMU's last frame that never arrived are lost too.
                for imu in ImuId::all() {
                    if !self.present[usize::from(imu.slot().code())] {
                        continue;
                    }
                    let (acc, mag) = next_index[imu.index()];
                    self.check_index(imu, Sensor::Acc, acc, 0);
                    self.check_index(imu, Sensor::Mag, mag, 0);
                }
            }
            DeviceEvent::UnitPlugged {
                slot, first_index, ..
            } => {
                self.set_present(slot, true);
                for (k, imu) in slot.imus().into_iter().enumerate() {
                    let t = &mut self.tracks[imu.index()];
                    if let (Some(first), Some((a, m))) = (first_index, t.unplugged_from.take()) {
                        let (fa, fm) = first[k];
                        t.away.push((a, fa.max(a)));
                        t.mag_away.push((m, fm.max(m)));
                    }
                }
            }
            DeviceEvent::UnitUnplugged {
                slot, next_index, ..
            } => {
                self.set_present(slot, false);
                for (k, imu) in slot.imus().into_iter().enumerate() {
                    let t = &mut self.tracks[imu.index()];
                    match next_index {
                        Some(next) => t.unplugged_from = Some(next[k]),
                        None => t.unplugged = true,
                    }
                }
            }
            DeviceEvent::FifoOverflow {
                imu,
                mag,
                first_lost_index,
                lost,
                ..
            } => {
                let t = &mut self.tracks[imu.index()];
                let list = if mag {
                    &mut t.mag_overflows
                } else {
                    &mut t.overflows
                };
                list.push((first_lost_index, lost));
            }
            DeviceEvent::TxOverflow { .. } => self.tx_epoch += 1,
            DeviceEvent::MagTiming { .. } => {}
        }
    }

    fn set_present(&mut self, slot: UnitSlot, present: bool) {
        self.present[usize::from(slot.code())] = present;
    }

    /// `sensor` is `Acc` for the shared ACC/GYR records (gaps are then reported for both) or `Mag`.
    fn check_index(&mut self, imu: ImuId, sensor: Sensor, first: u32, count: u32) {
        let track = &self.tracks[imu.index()];
        let expected = match sensor {
            Sensor::Mag => track.next_mag,
            _ => track.next_acc_gyr,
        };
        match expected {
            Some(expected) if first > expected => self.report_gap(imu, sensor, expected, first),
            Some(expected) if first < expected => {
                for &s in sensors_sharing(sensor) {
                    self.out.push_back(Decoded::IndexReset {
                        imu,
                        sensor: s,
                        expected,
                        got: first,
                    });
                }
            }
            _ => {}
        }
        let next = Some(first.wrapping_add(count));
        let track = &mut self.tracks[imu.index()];
        match sensor {
            Sensor::Mag => track.next_mag = next,
            _ => track.next_acc_gyr = next,
        }
    }

    /// The samples `[expected, first)` never arrived: the FIFO overflows reported for them first,
    /// with their exact counts; the rest is the unplug's where the unit was away, else has the cause
    /// of what happened since the IMU's previous frame.
    fn report_gap(&mut self, imu: ImuId, sensor: Sensor, expected: u32, first: u32) {
        let track = &self.tracks[imu.index()];
        let mut missing = first - expected;
        let mut at = expected;
        for &(ovf_first, ovf_lost) in track.overflows_of(sensor) {
            let n = ovf_lost.min(missing);
            if n == 0 {
                continue;
            }
            let first_lost_index = ovf_first.max(at);
            push_gaps(
                &mut self.out,
                imu,
                sensor,
                GapCause::FifoOverflow,
                first_lost_index,
                n,
            );
            missing -= n;
            at += n;
        }
        if missing == 0 {
            return;
        }
        let cause = self.cause_since(track);
        for (cause, first_lost_index, lost) in
            split_by_away(track.away_of(sensor), cause, at, first)
        {
            push_gaps(&mut self.out, imu, sensor, cause, first_lost_index, lost);
        }
    }

    /// What explains a loss of the track's IMU that no FIFO overflow does, from what happened since
    /// its previous frame (in this order); `Unknown` if nothing did.
    fn cause_since(&self, track: &Track) -> GapCause {
        if track.unplugged {
            GapCause::Unplugged
        } else if track.damage_epoch != self.damage_epoch {
            GapCause::Damaged
        } else if track.link_epoch != self.link_epoch {
            GapCause::LinkLost
        } else if track.tx_epoch != self.tx_epoch {
            GapCause::DeviceTxOverflow
        } else if track.corrupt_epoch != self.corrupt_epoch {
            GapCause::Corrupted
        } else {
            GapCause::Unknown
        }
    }
}

/// The sensors that lose the same samples as `sensor`'s records: ACC and GYR share theirs.
fn sensors_sharing(sensor: Sensor) -> &'static [Sensor] {
    match sensor {
        Sensor::Mag => &[Sensor::Mag],
        _ => &[Sensor::Acc, Sensor::Gyr],
    }
}

/// Reports `lost` samples from `first_lost_index` for every sensor that shares `sensor`'s records.
fn push_gaps(
    out: &mut VecDeque<Decoded>,
    imu: ImuId,
    sensor: Sensor,
    cause: GapCause,
    first_lost_index: u32,
    lost: u32,
) {
    for &s in sensors_sharing(sensor) {
        out.push_back(Decoded::Gap(Gap {
            imu,
            sensor: s,
            cause,
            first_lost_index,
            lost,
        }));
    }
}

/// The lost samples `[at, first)` as `(cause, first lost index, count)` in index order: the
/// stretches the unit was `away` are the unplug's, the rest has `cause`.
fn split_by_away(
    away: &[(u32, u32)],
    cause: GapCause,
    at: u32,
    first: u32,
) -> Vec<(GapCause, u32, u32)> {
    let mut parts: Vec<(GapCause, u32, u32)> = Vec::new();
    let mut cur = at;
    for &(from, to) in away {
        let (from, to) = (from.max(cur), to.min(first));
        if from >= to {
            continue;
        }
        if from > cur {
            parts.push((cause, cur, from - cur));
        }
        parts.push((GapCause::Unplugged, from, to - from));
        cur = to;
    }
    if cur < first {
        parts.push((cause, cur, first - cur));
    }
    parts
}
