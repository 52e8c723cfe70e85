//! Re-deriving orientations from a recorded session: the raw log is replayed once through the live
//! decoder and per-IMU conversion into per-IMU spill files (`spill`), then every IMU's filter runs
//! over its record read back a block at a time (online, or the offline forward-backward estimator),
//! IMUs in parallel on all cores, with progress reported as it goes. Only the orientations asked for
//! (those at the angle rate's instants) are kept.

use std::path::Path;

use glam::DQuat;
use rayon::prelude::*;

use super::spill::{Spill, SpilledImu};
use crate::recording::epochs::Epoch;
use crate::recording::session::{SessionError, SessionMeta};
use handmocap_core::fusion::{
    FilterParams, FusionError, OfflineError, OrientationFilter, SamplePeriods,
    estimate_offline_headings_at,
};
use handmocap_core::imu::{AccGyrSample, MagSample};
use handmocap_core::kinematics::SensorMag;
use handmocap_protocol::ImuId;
use handmocap_protocol::config::MAG_RATE_HZ;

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
    /// What the magnetometer contributed to each of `samples` (same length and order).
    pub mag: Vec<SensorMag>,
    /// Sample indices from which the orientations come from a filter started afresh (each run after
    /// a gap, a re-initialisation): their 6D heading is unrelated to the one before.
    pub restarts: Vec<u32>,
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
    /// The per-IMU spill files (`derive::spill`) could not be written or read back.
    #[error("temporary sample files: {0}")]
    Spill(String),
}

/// Kept orientations with their sample index, what the magnetometer contributed to each, and the
/// sample indices from which a filter started afresh.
struct Estimates {
    samples: Vec<(u32, DQuat)>,
    mag: Vec<SensorMag>,
    restarts: Vec<u32>,
}

/// One IMU's orientations from its spilled record, run by run (a gap starts a new filter), keeping
/// the samples whose index `keep` accepts. Reads the record a block at a time.
fn estimate(
    imu: &SpilledImu,
    params: &FilterParams,
    mode: ReprocessMode,
    keep: &(dyn Fn(u32) -> bool + Sync),
) -> Result<Estimates, ReprocessError> {
    let periods = SamplePeriods {
        gyr_s: imu.period_s,
        acc_s: imu.period_s,
        mag_s: 1.0 / MAG_RATE_HZ,
    };
    let spill_error = |e: std::io::Error| ReprocessError::Spill(e.to_string());
    let mut out = Vec::new();
    let mut mag = Vec::new();
    let mut restarts = Vec::new();
    for &run in &imu.runs {
        let index = |k: usize| run.first_index.wrapping_add(k as u32);
        restarts.push(run.first_index);
        match mode {
            ReprocessMode::Offline => {
                let kept = estimate_offline_headings_at(&imu.run(run), periods, params, &|k| {
                    keep(index(k))
                })
                .map_err(|e| match e {
                    OfflineError::Fusion(e) => ReprocessError::Fusion(e),
                    OfflineError::Source(e) => spill_error(e),
                })?;
                for (k, q, m) in kept {
                    out.push((index(k), q));
                    mag.push(SensorMag::of(q, &m));
                }
            }
            ReprocessMode::Online => {
                let mut f = OrientationFilter::new(*params, periods)?;
                let rows = run.first_row..run.first_row + run.rows;
                imu.for_each_row_in(rows, &mut |r| {
                    let s = &r.sample;
                    let before = f.reinitialisations();
                    f.update(s.gyr_rad_s, s.acc_m_s2, r.mag_ut);
                    if f.reinitialisations() != before {
                        restarts.push(s.index);
                    }
                    if keep(s.index) {
                        let q = f.world_from_sensor();
                        out.push((s.index, q));
                        mag.push(SensorMag::of(q, &f.mag_heading()));
                    }
                })
                .map_err(spill_error)?;
            }
        }
    }
    Ok(Estimates {
        samples: out,
        mag,
        restarts,
    })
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
    let spill = Spill::create(dir, &meta).map_err(|e| ReprocessError::Spill(e.to_string()))?;
    // Reading is about a tenth of the work; the filters are the rest, one step per IMU.
    progress(0.1);
    let imus: Vec<&SpilledImu> = spill.imus.iter().filter(|s| s.counts().0 > 0).collect();
    let count = imus.len();
    // Counted and reported in one step, so the fractions arrive in order from parallel workers.
    let done = std::sync::Mutex::new(0usize);
    // IMUs in parallel: each worker reads its IMU's spill a block at a time, so memory does not grow
    // with the number of workers beyond their blocks and the kept orientations.
    let results: Result<Vec<ImuOrientations>, ReprocessError> = imus
        .into_par_iter()
        .map(|imu| {
            let period_s = imu.period_s;
            // The sample index an instant k / rate_hz reads (as `angles::session_angles` places them).
            let keep = |i: u32| {
                rate_hz.is_none_or(|r| {
                    let k = (f64::from(i) * period_s * r).round();
                    (k / r / period_s).round() as u32 == i
                })
            };
            let Estimates {
                samples,
                mag,
                restarts,
            } = estimate(imu, params, mode, &keep)?;
            let mut n = done.lock().unwrap_or_else(|e| e.into_inner());
            *n += 1;
            progress(0.1 + 0.9 * *n as f64 / count as f64);
            drop(n);
            Ok(ImuOrientations {
                imu: Some(imu.imu),
                period_s,
                samples,
                mag,
                restarts,
            })
        })
        .collect();
    Ok(Reprocessed {
        orientations: results?,
        damage: spill.damage.clone(),
        epochs: spill.epochs.clone(),
    })
}

/// One IMU's calibrated samples in SI units and its sensor axes (what the filters are fed).
#[derive(Clone, Debug)]
pub struct CalibratedSamples {
    pub imu: ImuId,
    pub acc_gyr: Vec<AccGyrSample>,
    pub mag: Vec<MagSample>,
}

/// Every IMU's calibrated samples of the session (IMUs without samples left out), and where the raw
/// log is damaged if it is. Holds them all in memory: for short sessions and tests; what may be long
/// reads a [`Spill`] one IMU at a time.
pub fn calibrated_samples(
    dir: &Path,
) -> Result<(Vec<CalibratedSamples>, Option<String>), ReprocessError> {
    let meta = SessionMeta::read(dir)?;
    let spill = Spill::create(dir, &meta).map_err(|e| ReprocessError::Spill(e.to_string()))?;
    let mut out = Vec::new();
    for s in &spill.imus {
        let (acc_gyr, mag) = s.load().map_err(|e| ReprocessError::Spill(e.to_string()))?;
        out.push(CalibratedSamples {
            imu: s.imu,
            acc_gyr,
            mag,
        });
    }
    Ok((out, spill.damage.clone()))
}
