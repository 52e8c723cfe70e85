//! Whole-dataset BROAD evaluation (online or offline) with timing of the filter calls; never
//! prints (callers format the result with `format_table` or serde_json).

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DQuat;
use serde::Serialize;

use super::trial::looks_like_trial;
use super::{BroadError, ErrorRmse, Trial, read_trial, rmse_deg};
use handmocap_core::fusion::{FilterParams, OrientationFilter, SamplePeriods, estimate_offline};

/// Which estimator to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EvalMode {
    /// Causal filter, sample by sample ([`OrientationFilter`]).
    Online,
    /// Acausal whole-recording estimator ([`estimate_offline`]).
    Offline,
}

/// Errors of one trial (°).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialResult {
    /// Trial name (file stem).
    pub name: String,
    /// Total error RMSE (°).
    pub total_deg: f64,
    /// Heading error RMSE (°).
    pub heading_deg: f64,
    /// Inclination error RMSE (°).
    pub inclination_deg: f64,
}

/// Result of an evaluation; serialises as
/// `{"trials":[{"name","total_deg","heading_deg","inclination_deg"}],"mean":{..},"filter_ns_per_sample":N}`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalResult {
    /// Per-trial results, in the order evaluated (paths in order given, directories sorted).
    pub trials: Vec<TrialResult>,
    /// Plain mean of the per-trial RMSEs (BROAD convention; samples are not pooled).
    pub mean: ErrorRmse,
    /// Median filter time per sample (ns). Online: median over blocks of
    /// 1024 consecutive update calls, timed around the calls only. Offline: median over trials
    /// of the `estimate_offline` call time divided by the trial's sample count (both passes,
    /// wall clock, so parallel passes count once).
    pub filter_ns_per_sample: f64,
}

/// Number of consecutive online updates timed together.
const TIMING_BLOCK: usize = 1024;

/// Expands `paths` (files or directories) into trial files. Directory entries are included if
/// their first line is the BROAD trial header (so `vqf_reference_*.csv` are skipped), sorted by
/// name. A directory without trials is an error.
pub fn trial_paths(paths: &[PathBuf]) -> Result<Vec<PathBuf>, BroadError> {
    let mut out = Vec::new();
    for path in paths {
        if path.is_dir() {
            let entries = std::fs::read_dir(path).map_err(|source| BroadError::Io {
                path: path.clone(),
                source,
            })?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "csv") && looks_like_trial(p))
                .collect();
            if found.is_empty() {
                return Err(BroadError::NoTrials { path: path.clone() });
            }
            found.sort();
            out.extend(found);
        } else {
            out.push(path.clone());
        }
    }
    Ok(out)
}

/// Runs the default-parameter online filter over a trial. Returns the estimates and the
/// per-block time per sample (ns) measured around the filter calls.
pub fn run_online(
    trial: &Trial,
    params: &FilterParams,
) -> Result<(Vec<DQuat>, Vec<f64>), BroadError> {
    let mut filter =
        OrientationFilter::new(*params, SamplePeriods::uniform(trial.sample_period_s))?;
    let n = trial.len();
    let mut estimates = Vec::with_capacity(n);
    let mut block_ns = Vec::with_capacity(n / TIMING_BLOCK + 1);
    let mut start = 0;
    while start < n {
        let end = (start + TIMING_BLOCK).min(n);
        let t0 = Instant::now();
        for k in start..end {
            filter.update(trial.gyr_rad_s[k], trial.acc_m_s2[k], Some(trial.mag_ut[k]));
            estimates.push(filter.world_from_sensor());
        }
        block_ns.push(t0.elapsed().as_nanos() as f64 / (end - start) as f64);
        start = end;
    }
    Ok((estimates, block_ns))
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    if values.len() % 2 == 1 {
        values[mid]
    } else {
        0.5 * (values[mid - 1] + values[mid])
    }
}

fn evaluate_trial(
    path: &Path,
    mode: EvalMode,
    params: &FilterParams,
    timings: &mut Vec<f64>,
) -> Result<TrialResult, BroadError> {
    let trial = read_trial(path)?;
    let estimates = match mode {
        EvalMode::Online => {
            let (estimates, block_ns) = run_online(&trial, params)?;
            timings.extend(block_ns);
            estimates
        }
        EvalMode::Offline => {
            let samples = trial.imu_samples();
            let t0 = Instant::now();
            let estimates = estimate_offline(
                &samples,
                SamplePeriods::uniform(trial.sample_period_s),
                params,
            )?;
            timings.push(t0.elapsed().as_nanos() as f64 / samples.len().max(1) as f64);
            estimates
        }
    };
    let rmse = rmse_deg(&estimates, &trial.truth_world_from_sensor, &trial.movement)?;
    Ok(TrialResult {
        name: trial.name,
        total_deg: rmse.total_deg,
        heading_deg: rmse.heading_deg,
        inclination_deg: rmse.inclination_deg,
    })
}

/// Evaluates default-parameter estimation on every trial found in `paths` (files or
/// directories, see [`trial_paths`]). Fails on the first unreadable trial.
pub fn evaluate(paths: &[PathBuf], mode: EvalMode) -> Result<EvalResult, BroadError> {
    evaluate_with(paths, mode, &FilterParams::default())
}

/// Like [`evaluate`] with explicit filter parameters.
pub fn evaluate_with(
    paths: &[PathBuf],
    mode: EvalMode,
    params: &FilterParams,
) -> Result<EvalResult, BroadError> {
    let files = trial_paths(paths)?;
    let mut timings = Vec::new();
    let mut trials = Vec::with_capacity(files.len());
    for file in &files {
        trials.push(evaluate_trial(file, mode, params, &mut timings)?);
    }
    if trials.is_empty() {
        return Err(BroadError::NoTrials {
            path: paths.first().cloned().unwrap_or_default(),
        });
    }
    let n = trials.len() as f64;
    let mean = ErrorRmse {
        total_deg: trials.iter().map(|t| t.total_deg).sum::<f64>() / n,
        heading_deg: trials.iter().map(|t| t.heading_deg).sum::<f64>() / n,
        inclination_deg: trials.iter().map(|t| t.inclination_deg).sum::<f64>() / n,
    };
    Ok(EvalResult {
        trials,
        mean,
        filter_ns_per_sample: median(&mut timings),
    })
}

/// Human-readable table of an evaluation (one row per trial, then the mean and timing).
pub fn format_table(result: &EvalResult) -> String {
    let width = result
        .trials
        .iter()
        .map(|t| t.name.len())
        .max()
        .unwrap_or(0)
        .max(5);
    let mut out = format!(
        "{:<width$}  {:>9}  {:>11}  {:>15}\n",
        "trial", "total [°]", "heading [°]", "inclination [°]"
    );
    let mut row = |name: &str, total: f64, heading: f64, inclination: f64| {
        out.push_str(&format!(
            "{name:<width$}  {total:>9.4}  {heading:>11.4}  {inclination:>15.4}\n"
        ));
    };
    for t in &result.trials {
        row(&t.name, t.total_deg, t.heading_deg, t.inclination_deg);
    }
    let m = &result.mean;
    row(
        &format!("mean ({})", result.trials.len()),
        m.total_deg,
        m.heading_deg,
        m.inclination_deg,
    );
    out.push_str(&format!(
        "filter time: {:.0} ns/sample (median)\n",
        result.filter_ns_per_sample
    ));
    out
}
