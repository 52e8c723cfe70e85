//! A headless capture: handshake, configure, stream for a given stream duration, stop — with every link
//! item going to an optional [`Recorder`] and a tally kept of what was decoded. Used by
//! `handmocap record` and by the end-to-end tests, so both run the same code.

use std::time::{Duration, Instant};

use crate::device::link::{DeviceSnapshot, Link, LinkError, LinkItem};
use crate::device::{READ_TIMEOUT, Transport};
use handmocap_protocol::{Decoded, DeviceMessage, Gap, ImuConfig, ImuId};

use super::Recorder;

/// Stop if no sample arrives for this long (wall clock, or device clock where the transport has one).
const NO_DATA_LIMIT: Duration = Duration::from_secs(30);

/// What was received during a capture.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CaptureTally {
    /// ACC/GYR records and MAG samples per IMU.
    pub acc_gyr: Vec<u64>,
    pub mag: Vec<u64>,
    pub gaps: Vec<Gap>,
    pub rejected_bytes: u64,
    pub link_losses: u32,
    /// Stream time reached: the latest sample time of any IMU.
    pub stream_time_s: f64,
    pub events: Vec<handmocap_protocol::DeviceEvent>,
}

impl CaptureTally {
    fn new() -> CaptureTally {
        CaptureTally {
            acc_gyr: vec![0; ImuId::COUNT],
            mag: vec![0; ImuId::COUNT],
            ..CaptureTally::default()
        }
    }

    fn on_item(&mut self, item: &LinkItem<'_>, periods_s: &[f64]) {
        match item {
            LinkItem::Decoded(Decoded::Message(DeviceMessage::ImuData(d))) => {
                let i = d.imu.index();
                self.acc_gyr[i] += d.records.len() as u64;
                self.mag[i] += d.mags.len() as u64;
                let end = (f64::from(d.first_index) + d.records.len() as f64) * periods_s[i];
                self.stream_time_s = self.stream_time_s.max(end);
            }
            LinkItem::Decoded(Decoded::Message(DeviceMessage::Event(e))) => self.events.push(*e),
            LinkItem::Decoded(Decoded::Gap(g)) => self.gaps.push(*g),
            LinkItem::Decoded(Decoded::Rejected(r)) => self.rejected_bytes += r.len,
            LinkItem::LinkLost(_) => self.link_losses += 1,
            _ => {}
        }
    }
}

/// Why a capture ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CaptureEnd {
    Duration,
    NoData,
    Cancelled,
}

/// The outcome of [`capture`].
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureReport {
    pub snapshot: DeviceSnapshot,
    pub tally: CaptureTally,
    pub end: CaptureEnd,
}

/// Runs one capture of `seconds` of stream time. `progress` is called about once per stream second and
/// may return `false` to cancel.
pub fn capture<T: Transport>(
    link: &mut Link<T>,
    recorder: Option<&mut Recorder>,
    configs: &[(ImuId, ImuConfig)],
    seconds: f64,
    progress: &mut dyn FnMut(&CaptureTally) -> bool,
) -> Result<CaptureReport, LinkError> {
    capture_observed(link, recorder, configs, seconds, progress, &mut |_| {})
}

/// [`capture`], also handing every link item to `observe` after the recorder has it (live processing,
/// streaming).
pub fn capture_observed<T: Transport>(
    link: &mut Link<T>,
    mut recorder: Option<&mut Recorder>,
    configs: &[(ImuId, ImuConfig)],
    seconds: f64,
    progress: &mut dyn FnMut(&CaptureTally) -> bool,
    observe: &mut dyn FnMut(&LinkItem<'_>),
) -> Result<CaptureReport, LinkError> {
    let mut periods_s = vec![ImuConfig::default().period_s(); ImuId::COUNT];
    for (imu, c) in configs {
        periods_s[imu.index()] = c.period_s();
    }
    let mut tally = CaptureTally::new();
    // `None` is a tick without data: the recorder still keeps its once-a-second flush.
    let mut sink = |item: Option<LinkItem<'_>>, tally: &mut CaptureTally| {
        if let Some(r) = recorder.as_deref_mut() {
            match &item {
                Some(i) => r.record(i),
                None => r.flush_if_due(),
            }
        }
        if let Some(i) = &item {
            tally.on_item(i, &periods_s);
            observe(i);
        }
    };
    let snapshot = link.handshake(&mut |i| sink(Some(i), &mut tally))?;
    link.configure(configs, &mut |i| sink(Some(i), &mut tally))?;
    link.start(&mut |i| sink(Some(i), &mut tally))?;
    let mut last_progress = 0.0;
    let mut last_samples = 0u64;
    let mut last_data_wall = Instant::now();
    let mut last_data_dev = link.transport().device_time_s();
    let end = loop {
        link.poll(READ_TIMEOUT, &mut |i| sink(Some(i), &mut tally));
        sink(None, &mut tally);
        let samples: u64 = tally.acc_gyr.iter().sum();
        if samples != last_samples {
            last_samples = samples;
            last_data_wall = Instant::now();
            last_data_dev = link.transport().device_time_s();
        }
        if tally.stream_time_s >= seconds {
            break CaptureEnd::Duration;
        }
        let dev_stalled = match (link.transport().device_time_s(), last_data_dev) {
            (Some(now), Some(then)) => now - then > NO_DATA_LIMIT.as_secs_f64(),
            _ => last_data_wall.elapsed() > NO_DATA_LIMIT,
        };
        if dev_stalled {
            break CaptureEnd::NoData;
        }
        if tally.stream_time_s - last_progress >= 1.0 {
            last_progress = tally.stream_time_s;
            if !progress(&tally) {
                break CaptureEnd::Cancelled;
            }
        }
    };
    if link.is_connected() {
        // Best effort: a unit that no longer answers must not lose the recording.
        let _ = link.stop(&mut |i| sink(Some(i), &mut tally));
    }
    if let Some(r) = recorder {
        r.handshake(&snapshot);
    }
    Ok(CaptureReport {
        snapshot,
        tally,
        end,
    })
}

/// Why [`record_simulated`] failed.
#[derive(Debug, thiserror::Error)]
pub enum SimRecordError {
    #[error(transparent)]
    Sim(#[from] crate::device::sim::SimError),
    #[error(transparent)]
    Record(#[from] super::RecordError),
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// Records `seconds` of the simulated base unit (every IMU at the default configuration, as fast as
/// the machine allows) into a new session at `dir` through the real recorder and closes it cleanly.
/// Returns the capture report and the link, whose simulator holds the ground truth and its own log.
pub fn record_simulated(
    dir: &std::path::Path,
    config: &crate::device::sim::SimConfig,
    seconds: f64,
) -> Result<(CaptureReport, Link<crate::device::sim::SimTransport>), SimRecordError> {
    use super::session::{SessionMeta, SessionSource, imu_config_entries};
    use crate::device::sim::{Pacing, SimTransport};
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let meta = SessionMeta {
        imu_configs: imu_config_entries(&configs),
        source: Some(SessionSource::Sim {
            config: config.clone(),
        }),
        strip_fingers: config.strip_fingers,
        side: config.side,
        hand_length_m: Some(config.hand_length_m),
        hand_breadth_m: Some(config.hand_breadth_m),
        ..SessionMeta::default()
    };
    let mut recorder = Recorder::create(dir, meta)?;
    let mut link = Link::new(SimTransport::new(config, Pacing::AsFastAsPossible)?);
    let report = capture(
        &mut link,
        Some(&mut recorder),
        &configs,
        seconds,
        &mut |_| true,
    )?;
    recorder.finish(Some(report.tally.stream_time_s))?;
    Ok((report, link))
}
