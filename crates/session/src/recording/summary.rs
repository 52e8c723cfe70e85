//! Reads a session back through the same decoder as live data and summarises it (`handmocap info`):
//! duration, per-IMU sample counts per sensor, every gap with its cause and size, damage found.

use std::path::Path;

use serde::Serialize;

use super::epochs::{Epoch, Epochs, covered_s};
use super::raw_log::{DamagedRange, RawLogReader, RecordKind};
use super::session::{SessionError, SessionMeta};
use crate::device::link::DeviceSnapshot;
use handmocap_core::imu::SampleClock;
use handmocap_protocol::config::MAG_RATE_HZ;
use handmocap_protocol::{
    Decoded, DeviceEvent, DeviceMessage, GapCause, ImuConfig, ImuData, ImuId, ImuLocation, Sensor,
    StreamDecoder,
};

/// What replaying a raw log found besides decoded items.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReplayOutcome {
    pub handshake: Option<DeviceSnapshot>,
    pub end_seen: bool,
    /// The damage in one line (every damaged range with its offset), `None` if the log is whole.
    pub damage: Option<String>,
    /// Each damaged stretch of the log, in file order; reading resumed after each.
    pub damaged: Vec<DamageReport>,
    pub link_losses: u32,
    pub markers: Vec<(u64, String)>,
}

/// A damaged range of the raw log and the samples whose records it held.
#[derive(Clone, Debug, PartialEq)]
pub struct DamageReport {
    pub range: DamagedRange,
    /// ACC/GYR samples (per IMU, summed over IMUs) missing because of this range.
    pub lost_acc_gyr: u64,
    pub lost_mag: u64,
}

/// Feeds every received byte of `raw_log` through a fresh decoder, in order, exactly as it arrived
/// (link resets included), and hands each decoded item to `on`. A damaged range of the log is skipped:
/// the decoder is told (its losses there get the cause `damaged`) and reading resumes at the next
/// intact record.
pub fn replay_raw_log(raw_log: &Path, on: &mut dyn FnMut(Decoded)) -> ReplayOutcome {
    replay_raw_log_timed(raw_log, &mut |item, _| on(item))
}

/// [`replay_raw_log`], with each item's host time: when the raw-log record that completed it was
/// written, µs since the session start.
pub fn replay_raw_log_timed(raw_log: &Path, on: &mut dyn FnMut(Decoded, u64)) -> ReplayOutcome {
    let mut out = ReplayOutcome::default();
    let mut reader = match RawLogReader::open(raw_log) {
        Ok(r) => r,
        Err(d) => {
            out.damage = Some(format!("{}: {d}", raw_log.display()));
            return out;
        }
    };
    let mut decoder = StreamDecoder::new();
    let mut host_t_us = 0u64;
    let mut emit = |decoder: &mut StreamDecoder, out: &mut ReplayOutcome, host_t_us: u64| {
        while let Some(item) = decoder.next_item() {
            if let Decoded::Gap(g) = &item
                && g.cause == GapCause::Damaged
                && let Some(d) = out.damaged.last_mut()
            {
                // ACC and GYR share records: their gap is reported once for each.
                match g.sensor {
                    Sensor::Acc => d.lost_acc_gyr += u64::from(g.lost),
                    Sensor::Gyr => {}
                    Sensor::Mag => d.lost_mag += u64::from(g.lost),
                }
            }
            on(item, host_t_us);
        }
    };
    while let Some(rec) = reader.next_record() {
        let rec = match rec {
            Ok(r) => r,
            Err(range) => {
                decoder.log_damaged();
                out.damaged.push(DamageReport {
                    range,
                    lost_acc_gyr: 0,
                    lost_mag: 0,
                });
                emit(&mut decoder, &mut out, host_t_us);
                continue;
            }
        };
        host_t_us = rec.host_t_us;
        match rec.kind {
            RecordKind::Rx => decoder.push(&rec.payload),
            RecordKind::LinkLost => {
                decoder.link_reset();
                out.link_losses += 1;
            }
            RecordKind::Handshake => out.handshake = serde_json::from_slice(&rec.payload).ok(),
            RecordKind::Marker => {
                let label = serde_json::from_slice::<serde_json::Value>(&rec.payload)
                    .ok()
                    .and_then(|v| v.get("label").and_then(|l| l.as_str()).map(str::to_owned))
                    .unwrap_or_default();
                out.markers.push((rec.host_t_us, label));
            }
            RecordKind::End => out.end_seen = true,
            RecordKind::Meta | RecordKind::LinkRestored => {}
        }
        emit(&mut decoder, &mut out, host_t_us);
    }
    decoder.finish();
    emit(&mut decoder, &mut out, host_t_us);
    if !out.damaged.is_empty() {
        let ranges: Vec<String> = out.damaged.iter().map(|d| d.range.to_string()).collect();
        out.damage = Some(format!(
            "{}: damaged, everything intact was read: {}",
            raw_log.display(),
            ranges.join("; ")
        ));
    }
    out
}

/// Per-IMU counts in a summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ImuSummary {
    pub id: u8,
    pub location: String,
    pub acc_samples: u64,
    pub gyr_samples: u64,
    pub mag_samples: u64,
    pub rate_hz: f64,
}

/// One gap in a summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GapSummary {
    pub imu: u8,
    pub sensor: Sensor,
    pub cause: GapCause,
    /// Time of the first lost sample on the session time line: on the unit's clock where the
    /// stream's start is known (the chip's clock fitted as the host fits it), else index × period.
    pub t_s: f64,
    pub lost_samples: u64,
}

/// One damaged range of the raw log in a summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DamageSummary {
    /// File offset and length of the unreadable bytes.
    pub offset: u64,
    pub len: u64,
    pub reason: String,
    /// Host time of the last intact record before and the first after, s since the session start
    /// (`null`: the damage is at the start or runs to the end).
    pub after_s: Option<f64>,
    pub resumed_s: Option<f64>,
    /// Samples whose records the range held (summed over IMUs).
    pub lost_acc_gyr_samples: u64,
    pub lost_mag_samples: u64,
}

/// What `handmocap info` shows.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SessionSummary {
    pub duration_s: f64,
    pub closed_cleanly: bool,
    pub imus: Vec<ImuSummary>,
    pub gaps: Vec<GapSummary>,
    pub rejected_bytes: u64,
    pub link_losses: u32,
    pub markers: Vec<String>,
    pub damage: Option<String>,
    /// Each damaged range; reading resumed after it, so only these bytes are lost.
    pub damaged_ranges: Vec<DamageSummary>,
    /// The recording's streams on the session time line: one, unless the stream was restarted (the
    /// setup applied again, or the unit restarted); between two of them there is no data.
    pub stream_epochs: Vec<Epoch>,
    /// Where a sensor read its full scale (the range set for it was too small for the movement).
    pub full_scale: Vec<FullScaleSummary>,
    pub meta: SessionMeta,
}

/// A stretch in which an IMU's gyroscope or accelerometer read its full scale: what went beyond it
/// is not in the data. The angles there are not measured; after a gyroscope's stretch the
/// inclination is set afresh from the accelerometer once the sensor is still (docs/KINEMATICS.md).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FullScaleSummary {
    pub imu: u8,
    pub gyroscope: bool,
    pub accelerometer: bool,
    /// Time of the stretch's first and last saturated sample, as the gaps' `t_s`.
    pub from_s: f64,
    pub to_s: f64,
    /// Saturated samples in it.
    pub samples: u64,
}

/// Each IMU's sample clock on the unit's, as the host fits it (`imu::SampleClock`), so that times
/// given by a chip's indices (gaps, stretches at full scale) are on the unit's clock.
struct Clocks(Vec<SampleClock>);

impl Clocks {
    fn new(meta: &SessionMeta) -> Clocks {
        let mut clocks: Vec<SampleClock> = ImuId::all()
            .map(|imu| SampleClock::new(meta.config_of(imu).period_s()))
            .collect();
        if let Some(o) = &meta.stream_origin {
            clocks.iter_mut().for_each(|c| c.start(o.t_dev_start_us));
        }
        Clocks(clocks)
    }

    fn start(&mut self, t_dev_us: u64) {
        self.0.iter_mut().for_each(|c| c.start(t_dev_us));
    }

    fn observe(&mut self, d: &ImuData) {
        self.0[d.imu.index()].observe(d);
    }

    fn of(&self, imu: ImuId) -> &SampleClock {
        &self.0[imu.index()]
    }
}

/// Saturated samples closer than this (samples) belong to one stretch.
const FULL_SCALE_JOIN: u32 = 50;

/// The stretches at full scale, IMU by IMU, as the records come.
struct FullScale {
    /// Per IMU, the open stretch and the index of its last saturated sample.
    open: Vec<Option<(u32, FullScaleSummary)>>,
    done: Vec<FullScaleSummary>,
}

impl FullScale {
    fn new() -> FullScale {
        FullScale {
            open: vec![None; ImuId::COUNT],
            done: Vec::new(),
        }
    }

    /// Takes a frame's records; `time_s` places chip time (index × nominal period) on the stream's
    /// time line.
    fn record(&mut self, d: &ImuData, offset_s: f64, period_s: f64, time_s: &dyn Fn(f64) -> f64) {
        let at = |c: &[i16; 3]| c.iter().any(|v| *v == i16::MAX || *v == i16::MIN);
        for (k, r) in d.records.iter().enumerate() {
            let (gyr, acc) = (at(&r.gyr), at(&r.acc));
            if !(gyr || acc) {
                continue;
            }
            let index = d.first_index.wrapping_add(k as u32);
            let t_s = offset_s + time_s(f64::from(index) * period_s);
            let slot = &mut self.open[d.imu.index()];
            match slot {
                Some((last, s)) if index.wrapping_sub(*last) <= FULL_SCALE_JOIN => {
                    *last = index;
                    s.to_s = t_s;
                    s.samples += 1;
                    s.gyroscope |= gyr;
                    s.accelerometer |= acc;
                }
                _ => {
                    if let Some((_, s)) = slot.take() {
                        self.done.push(s);
                    }
                    let s = FullScaleSummary {
                        imu: d.imu.raw(),
                        gyroscope: gyr,
                        accelerometer: acc,
                        from_s: t_s,
                        to_s: t_s,
                        samples: 1,
                    };
                    *slot = Some((index, s));
                }
            }
        }
    }

    fn finish(mut self) -> Vec<FullScaleSummary> {
        self.done
            .extend(self.open.into_iter().flatten().map(|(_, s)| s));
        self.done.sort_by(|a, b| a.from_s.total_cmp(&b.from_s));
        self.done
    }
}

/// Location label of an IMU given which finger each port's strip is on.
pub fn imu_location(meta: &SessionMeta, imu: ImuId) -> String {
    match imu.location() {
        ImuLocation::Base => "hand (base unit)".to_owned(),
        ImuLocation::Forearm => "forearm".to_owned(),
        ImuLocation::Strip { port, position } => {
            match meta.strip_fingers.get(usize::from(port)).copied().flatten() {
                Some(f) => format!(
                    "{} (port {})",
                    handmocap_core::anatomy::Segment::Digit(f, position).name(),
                    port + 1
                ),
                None => imu.label(),
            }
        }
    }
}

/// Each IMU's counts, and the latest stream time its indices reach.
fn imu_summaries(
    meta: &SessionMeta,
    counts: &[[u64; 3]],
    end_index: &[[u64; 2]],
) -> (Vec<ImuSummary>, f64) {
    let mut duration_s: f64 = 0.0;
    let mut imus = Vec::new();
    for imu in ImuId::all() {
        let c = counts[imu.index()];
        if c == [0; 3] {
            continue;
        }
        let e = end_index[imu.index()];
        let config: ImuConfig = meta.config_of(imu);
        duration_s = duration_s
            .max(e[0] as f64 * config.period_s())
            .max(e[1] as f64 / MAG_RATE_HZ);
        imus.push(ImuSummary {
            id: imu.raw(),
            location: imu_location(meta, imu),
            acc_samples: c[0],
            gyr_samples: c[1],
            mag_samples: c[2],
            rate_hz: config.rate_hz(),
        });
    }
    (imus, duration_s)
}

/// Summarises the session in `dir`. Fails only when `session.json` itself cannot be used.
pub fn summarize(dir: &Path) -> Result<SessionSummary, SessionError> {
    let meta = SessionMeta::read(dir)?;
    let mut counts = vec![[0u64; 3]; ImuId::COUNT];
    let mut end_index = vec![[0u64; 2]; ImuId::COUNT];
    let mut gaps = Vec::new();
    let mut rejected_bytes = 0;
    let mut full_scale = FullScale::new();
    let mut clocks = Clocks::new(&meta);
    // The stream's start on the unit's clock, and the latest stream time a frame covers on it.
    let mut start_us = meta.stream_origin.as_ref().map(|o| o.t_dev_start_us);
    let mut unit_end_s: Option<f64> = None;
    let raw = dir.join(&meta.raw_log);
    let mut epochs =
        Epochs::new(|imu| meta.config_of(imu).period_s()).with_origin(meta.stream_origin.as_ref());
    let outcome = replay_raw_log_timed(&raw, &mut |item, host_t_us| {
        epochs.on_item(&item, host_t_us);
        match item {
            Decoded::Message(DeviceMessage::ImuData(d)) => {
                clocks.observe(&d);
                let clock = clocks.of(d.imu);
                let period_s = meta.config_of(d.imu).period_s();
                let time_s = |tau: f64| clock.stream_time_s(tau);
                full_scale.record(&d, epochs.offset_s(), period_s, &time_s);
                if start_us.is_some() {
                    let covered = covered_s(&d, start_us, &meta.config_of(d.imu));
                    let end = epochs.offset_s() + covered;
                    unit_end_s = Some(unit_end_s.map_or(end, |e| e.max(end)));
                }
                let c = &mut counts[d.imu.index()];
                c[0] += d.records.len() as u64;
                c[1] += d.records.len() as u64;
                c[2] += d.mags.len() as u64;
                let e = &mut end_index[d.imu.index()];
                e[0] = e[0].max(u64::from(d.first_index) + d.records.len() as u64);
                e[1] = e[1].max(u64::from(d.mag_first_index) + d.mags.len() as u64);
            }
            Decoded::Message(DeviceMessage::Event(DeviceEvent::StreamStarted { t_dev_us })) => {
                start_us = Some(t_dev_us);
                clocks.start(t_dev_us);
            }
            Decoded::Gap(g) => {
                let tau = match g.sensor {
                    Sensor::Mag => f64::from(g.first_lost_index) / MAG_RATE_HZ,
                    _ => f64::from(g.first_lost_index) * meta.config_of(g.imu).period_s(),
                };
                gaps.push((g, epochs.offset_s() + clocks.of(g.imu).stream_time_s(tau)));
            }
            Decoded::Rejected(r) => rejected_bytes += r.len,
            _ => {}
        }
    });
    let (imus, by_index_s) = imu_summaries(&meta, &counts, &end_index);
    // On the unit's clock where the stream's start is known (already on the session time line);
    // else by the indices, which count from the stream's start (a recording begun in the stream
    // starts later) on each chip's own clock.
    let mut duration_s = match unit_end_s {
        Some(end) => end.max(0.0),
        None => (by_index_s - meta.origin_s()).max(0.0),
    };
    let epochs = epochs.epochs().to_vec();
    if epochs.len() > 1 {
        duration_s = epochs.iter().map(|e| e.end_s).fold(duration_s, f64::max);
    }
    let gaps = gaps
        .into_iter()
        .map(|(g, t_s)| GapSummary {
            imu: g.imu.raw(),
            sensor: g.sensor,
            cause: g.cause,
            t_s,
            lost_samples: u64::from(g.lost),
        })
        .collect();
    Ok(SessionSummary {
        duration_s,
        closed_cleanly: meta.closed_cleanly && outcome.end_seen && outcome.damage.is_none(),
        stream_epochs: epochs,
        damaged_ranges: outcome
            .damaged
            .iter()
            .map(|d| DamageSummary {
                offset: d.range.offset,
                len: d.range.len,
                reason: d.range.reason.to_string(),
                after_s: d.range.after_t_us.map(|t| t as f64 / 1e6),
                resumed_s: d.range.resumed_t_us.map(|t| t as f64 / 1e6),
                lost_acc_gyr_samples: d.lost_acc_gyr,
                lost_mag_samples: d.lost_mag,
            })
            .collect(),
        imus,
        gaps,
        full_scale: full_scale.finish(),
        rejected_bytes,
        link_losses: outcome.link_losses,
        markers: outcome.markers.into_iter().map(|(_, l)| l).collect(),
        damage: outcome.damage,
        meta,
    })
}
