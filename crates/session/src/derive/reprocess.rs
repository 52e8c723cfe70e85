//! Re-deriving orientations from a recorded session: the raw log is replayed through the live decoder
//! and per-IMU conversion, then every IMU's filter runs over its whole record (online, or the offline
//! forward-backward estimator), IMUs in parallel on all cores, with progress reported as it goes.

use std::path::Path;

use glam::DQuat;
use rayon::prelude::*;

use crate::recording::epochs::{Epoch, Epochs};
use crate::recording::session::{SessionError, SessionMeta};
use crate::recording::summary::replay_raw_log_timed;
use handmocap_core::fusion::{
    FilterParams, FusionError, ImuSample, OrientationFilter, SamplePeriods, estimate_offline,
};
use handmocap_core::imu::{AccGyrSample, ImuCalibrationSet, ImuProcessor, MagSample};
use handmocap_protocol::config::MAG_RATE_HZ;
use handmocap_protocol::{Decoded, DeviceEvent, DeviceMessage, ImuId};

/// Causal (as live) or acausal (whole-record) estimation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReprocessMode {
    Online,
    Offline,
}

/// Orientation estimates of one IMU: sample index and `world_from_sensor`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImuOrientations {
    pub imu: Option<ImuId>,
    pub period_s: f64,
    pub samples: Vec<(u32, DQuat)>,
}

/// Reprocessing failed.
#[derive(Debug, thiserror::Error)]
pub enum ReprocessError {
    #[error(transparent)]
    Session(#[from] SessionError),
    #[error(transparent)]
    Fusion(#[from] FusionError),
    #[error("built-in hand model: {0}")]
    HandModel(#[from] handmocap_core::anatomy::HandModelError),
    #[error("built-in sensor layout: {0}")]
    Layout(#[from] handmocap_core::anatomy::SensorLayoutError),
}

/// Everything a session's IMUs delivered, converted and calibrated.
#[derive(Clone, Debug, Default)]
struct ImuRecord {
    acc_gyr: Vec<AccGyrSample>,
    mag: Vec<MagSample>,
}

/// Runs of consecutive sample indices: a gap splits the record so no filter integrates across it.
fn runs(samples: &[AccGyrSample]) -> Vec<&[AccGyrSample]> {
    let mut out = Vec::new();
    let mut start = 0;
    for k in 1..samples.len() {
        if samples[k].index != samples[k - 1].index.wrapping_add(1) {
            out.push(&samples[start..k]);
            start = k;
        }
    }
    if start < samples.len() {
        out.push(&samples[start..]);
    }
    out
}

fn estimate(
    rec: &ImuRecord,
    period_s: f64,
    params: &FilterParams,
    mode: ReprocessMode,
    keep: &(dyn Fn(u32) -> bool + Sync),
) -> Result<Vec<(u32, DQuat)>, FusionError> {
    let periods = SamplePeriods {
        gyr_s: period_s,
        acc_s: period_s,
        mag_s: 1.0 / MAG_RATE_HZ,
    };
    let mut out = Vec::with_capacity(rec.acc_gyr.len());
    let mut mags = rec.mag.iter().peekable();
    for run in runs(&rec.acc_gyr) {
        // Each magnetometer sample goes with the first ACC/GYR row at or after its time.
        let rows: Vec<ImuSample> = run
            .iter()
            .map(|s| {
                let mut mag_ut = None;
                while let Some(m) = mags.peek() {
                    if m.t_s > s.t_s {
                        break;
                    }
                    mag_ut = Some(m.mag_ut);
                    mags.next();
                }
                ImuSample {
                    gyr_rad_s: s.gyr_rad_s,
                    acc_m_s2: s.acc_m_s2,
                    mag_ut,
                }
            })
            .collect();
        let quats = match mode {
            ReprocessMode::Offline => estimate_offline(&rows, periods, params)?,
            ReprocessMode::Online => {
                let mut f = OrientationFilter::new(*params, periods)?;
                rows.iter()
                    .map(|r| {
                        f.update(r.gyr_rad_s, r.acc_m_s2, r.mag_ut);
                        f.world_from_sensor()
                    })
                    .collect()
            }
        };
        out.extend(
            run.iter()
                .map(|s| s.index)
                .zip(quats)
                .filter(|(i, _)| keep(*i)),
        );
    }
    Ok(out)
}

/// Re-derives every IMU's orientation in the session at `dir`. `progress` receives the fraction done
/// (0 to 1), from whichever thread finished a step.
pub fn reprocess_orientations(
    dir: &Path,
    mode: ReprocessMode,
    params: &FilterParams,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<Vec<ImuOrientations>, ReprocessError> {
    Ok(reprocess_session(dir, mode, params, progress)?.orientations)
}

/// Orientations of a session, and where its raw log is damaged if it is (every intact record around
/// the damage was used).
#[derive(Clone, Debug)]
pub struct Reprocessed {
    pub orientations: Vec<ImuOrientations>,
    /// What and where, e.g. "…/raw.hmlog: damaged record at byte 81234: checksum mismatch".
    pub damage: Option<String>,
    /// The streams of the recording on the session time line (more than one if it was restarted).
    pub epochs: Vec<Epoch>,
}

/// [`reprocess_orientations`], also saying whether the log was read to its end.
pub fn reprocess_session(
    dir: &Path,
    mode: ReprocessMode,
    params: &FilterParams,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<Reprocessed, ReprocessError> {
    reprocess(dir, mode, params, progress, None)
}

/// [`reprocess_session`], keeping only the orientations at the instants `k / rate_hz` (what the
/// angle series samples), so the result is that much smaller than the full-rate one.
pub fn reprocess_session_at(
    dir: &Path,
    mode: ReprocessMode,
    params: &FilterParams,
    progress: &(dyn Fn(f64) + Sync),
    rate_hz: f64,
) -> Result<Reprocessed, ReprocessError> {
    reprocess(dir, mode, params, progress, Some(rate_hz))
}

fn reprocess(
    dir: &Path,
    mode: ReprocessMode,
    params: &FilterParams,
    progress: &(dyn Fn(f64) + Sync),
    rate_hz: Option<f64>,
) -> Result<Reprocessed, ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    progress(0.0);
    let (records, damage, epochs) = read_records(dir, &meta);
    // Reading is about a tenth of the work; the filters are the rest, one step per IMU.
    progress(0.1);
    // Each IMU's record is dropped as soon as its orientations are done.
    let todo: Vec<(ImuId, ImuRecord)> = ImuId::all()
        .zip(records)
        .filter(|(_, r)| !r.acc_gyr.is_empty())
        .collect();
    let count = todo.len();
    // Counted and reported in one step, so the fractions arrive in order from parallel workers.
    let done = std::sync::Mutex::new(0usize);
    let results: Result<Vec<ImuOrientations>, FusionError> = todo
        .into_par_iter()
        .map(|(imu, record)| {
            let period_s = meta.config_of(imu).period_s();
            // The sample index an instant k / rate_hz reads (as `angles::orientation_at` does).
            let keep = |i: u32| {
                rate_hz.is_none_or(|r| {
                    let k = (f64::from(i) * period_s * r).round();
                    (k / r / period_s).round() as u32 == i
                })
            };
            let samples = estimate(&record, period_s, params, mode, &keep)?;
            drop(record);
            let mut n = done.lock().unwrap_or_else(|e| e.into_inner());
            *n += 1;
            progress(0.1 + 0.9 * *n as f64 / count as f64);
            drop(n);
            Ok(ImuOrientations {
                imu: Some(imu),
                period_s,
                samples,
            })
        })
        .collect();
    Ok(Reprocessed {
        orientations: results?,
        damage,
        epochs,
    })
}

/// Replays the raw log into calibrated samples per IMU (by `ImuId::index`), each stream's samples
/// shifted onto the session time line (`recording::epochs`), and where the log is damaged.
fn read_records(dir: &Path, meta: &SessionMeta) -> (Vec<ImuRecord>, Option<String>, Vec<Epoch>) {
    let mut processors: Vec<ImuProcessor> = ImuId::all()
        .map(|imu| ImuProcessor::new(imu, meta.config_of(imu), ImuCalibrationSet::identity()))
        .collect();
    let apply_units = |processors: &mut Vec<ImuProcessor>,
                       units: &[handmocap_protocol::UnitInfo]| {
        for u in units.iter().filter(|u| u.present) {
            for (imu, cal) in u.slot.imus().into_iter().zip(&u.imus) {
                processors[imu.index()].calibration = ImuCalibrationSet::from_stored(cal);
            }
        }
    };
    apply_units(&mut processors, &meta.units);
    let mut records = vec![ImuRecord::default(); ImuId::COUNT];
    let mut epochs = Epochs::new(|imu| meta.config_of(imu).period_s());
    let outcome = replay_raw_log_timed(&dir.join(&meta.raw_log), &mut |item, host_t_us| {
        epochs.on_item(&item, host_t_us);
        match item {
            Decoded::Message(DeviceMessage::ImuData(d)) => {
                let r = &mut records[d.imu.index()];
                let (from_acc, from_mag) = (r.acc_gyr.len(), r.mag.len());
                processors[d.imu.index()].process(&d, &mut r.acc_gyr, &mut r.mag);
                if epochs.offset_s() > 0.0 {
                    let period_s = meta.config_of(d.imu).period_s();
                    let shift = epochs.index_shift(period_s);
                    for s in &mut r.acc_gyr[from_acc..] {
                        s.index = s.index.wrapping_add(shift);
                        s.t_s = f64::from(s.index) * period_s;
                    }
                    let shift = epochs.index_shift(1.0 / MAG_RATE_HZ);
                    for m in &mut r.mag[from_mag..] {
                        m.index = m.index.wrapping_add(shift);
                        m.t_s += f64::from(shift) / MAG_RATE_HZ;
                    }
                }
            }
            Decoded::Message(DeviceMessage::UnitInfo { info, .. }) => {
                apply_units(&mut processors, std::slice::from_ref(&info))
            }
            Decoded::Message(DeviceMessage::Event(DeviceEvent::MagTiming {
                imu,
                offset_us,
                ..
            })) => processors[imu.index()].mag_offset_s = f64::from(offset_us) * 1e-6,
            _ => {}
        }
    });
    (records, outcome.damage, epochs.epochs().to_vec())
}

/// One IMU's calibrated samples in SI units and its sensor axes (what the filters are fed).
#[derive(Clone, Debug)]
pub struct CalibratedSamples {
    pub imu: ImuId,
    pub acc_gyr: Vec<AccGyrSample>,
    pub mag: Vec<MagSample>,
}

/// Every IMU's calibrated samples of the session (IMUs without samples left out), and where the raw
/// log is damaged if it is.
pub fn calibrated_samples(
    dir: &Path,
) -> Result<(Vec<CalibratedSamples>, Option<String>), ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    let (records, damage, _) = read_records(dir, &meta);
    let out = ImuId::all()
        .zip(records)
        .filter(|(_, r)| !r.acc_gyr.is_empty() || !r.mag.is_empty())
        .map(|(imu, r)| CalibratedSamples {
            imu,
            acc_gyr: r.acc_gyr,
            mag: r.mag,
        })
        .collect();
    Ok((out, damage))
}
