//! Offline (acausal) orientation estimation over a whole recording: a forward and a backward
//! pass of the online filter blended per sample; never used for live data.
//!
//! Method (principled choices, no per-dataset tuning):
//! 1. The online filter runs forward over the record and backward over the time-reversed record. Going from sample k+1 back to k applies the inverse of the rotation
//!    the forward pass applies with ω_{k+1}, so both passes integrate the same strapdown
//!    trajectory `q_k = q_{k-1} ⊗ exp(ω_k·Ts)` and differ only in their corrections: the
//!    forward pass is corrected by past measurements, the backward pass by future ones.
//! 2. Per sample, the backward estimate relative to the forward one (in the world frame) is
//!    split into a heading part (about ENU z) and an inclination part. Each part is blended
//!    with weight `c_b / (c_f + c_b)` for the backward estimate, where `c = 1 − exp(−t/τ)` is a
//!    pass's convergence after running for time t (τ = `tau_mag_s` for heading, `tau_acc_s` for
//!    inclination). Away from the record ends both passes are converged and the blend is an
//!    equal-weight average: the forward-backward (zero-phase) smoothing of the corrections,
//!    which cancels their lag. Near an end, the pass that has just started is ignored.
//! 3. In 6D mode the two passes have unrelated heading frames, so only inclination is
//!    blended and the heading frame is the forward pass's.
//! 4. Bias from the full record: the passes run twice. The first forward and backward passes
//!    each end with a gyroscope-bias estimate learned over the whole record; the second passes
//!    start from the bias (and its uncertainty) the opposite direction ended with. A pass that
//!    starts in motion (a record without rest at that end) then does not begin with an unknown
//!    bias. This costs a second pair of passes.

use std::convert::Infallible;
use std::ops::Range;

use glam::{DQuat, DVec3};

use super::{FilterParams, FusionError, ImuSample, MagHeading, OrientationFilter, SamplePeriods};

/// A record the offline estimator reads in blocks, in either direction, so that it need not be in
/// memory whole (the session crate reads it from a spill file; a slice is one too).
pub trait SampleSource: Sync {
    /// Why a block could not be read.
    type Error: Send;
    /// Number of samples in the record.
    fn len(&self) -> usize;
    /// Whether the record holds no sample.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Replaces the contents of `out` with the samples `range` (in order).
    fn read(&self, range: Range<usize>, out: &mut Vec<ImuSample>) -> Result<(), Self::Error>;
}

impl SampleSource for [ImuSample] {
    type Error = Infallible;
    fn len(&self) -> usize {
        <[ImuSample]>::len(self)
    }
    fn read(&self, range: Range<usize>, out: &mut Vec<ImuSample>) -> Result<(), Infallible> {
        out.clear();
        out.extend_from_slice(&self[range]);
        Ok(())
    }
}

/// Why [`estimate_offline_at`] failed: the configuration, or the record's source.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError<E> {
    #[error(transparent)]
    Fusion(#[from] FusionError),
    #[error("reading the record: {0}")]
    Source(E),
}

/// One kept sample of [`estimate_offline_headings_at`]: its index, the estimate, and what the
/// magnetometer contributed to it.
pub type KeptEstimate = (usize, DQuat, MagHeading);

/// Samples a pass holds at a time (about 0.3 MB).
const BLOCK: usize = 4096;

/// Estimates `world_from_sensor` (sensor→ENU) for every sample of a complete recording.
///
/// `samples` are consecutive rows at period `periods.gyr_s` (= `periods.acc_s`); rows without
/// a magnetometer sample have `mag_ut: None`. Uses the same parameters as the online filter;
/// with `use_magnetometer == false` the result is a 6D estimate. Bad samples are handled as in
/// [`OrientationFilter`]; the output is always finite. Runs the two bias passes in parallel (rayon);
/// besides `samples` it holds one orientation per sample. Fails only on invalid configuration.
pub fn estimate_offline(
    samples: &[ImuSample],
    periods: SamplePeriods,
    params: &FilterParams,
) -> Result<Vec<DQuat>, FusionError> {
    match estimate_offline_at(samples, periods, params, &|_| true) {
        Ok(out) => Ok(out.into_iter().map(|(_, q)| q).collect()),
        Err(OfflineError::Fusion(e)) => Err(e),
        Err(OfflineError::Source(never)) => match never {},
    }
}

/// [`estimate_offline`] over a record read in blocks, keeping the estimates of the samples `k` for
/// which `keep(k)` holds (in order, with their `k`). Besides those it holds two blocks per pass, so
/// its memory does not depend on the record's length.
pub fn estimate_offline_at<S: SampleSource + ?Sized>(
    samples: &S,
    periods: SamplePeriods,
    params: &FilterParams,
    keep: &(dyn Fn(usize) -> bool + Sync),
) -> Result<Vec<(usize, DQuat)>, OfflineError<S::Error>> {
    Ok(
        estimate_offline_headings_at(samples, periods, params, keep)?
            .into_iter()
            .map(|(k, q, _)| (k, q))
            .collect(),
    )
}

/// [`estimate_offline_at`], also giving for each kept sample what the magnetometer contributed
/// ([`MagHeading`], from the forward pass: its 6D orientation holds the heading the gyroscope
/// integrated, and the heading between it and the blended estimate is what the magnetometer turned).
pub fn estimate_offline_headings_at<S: SampleSource + ?Sized>(
    samples: &S,
    periods: SamplePeriods,
    params: &FilterParams,
    keep: &(dyn Fn(usize) -> bool + Sync),
) -> Result<Vec<KeptEstimate>, OfflineError<S::Error>> {
    // Validates the configuration also for an empty record.
    OrientationFilter::new(*params, periods)?;
    // Stage 1 learns the gyroscope bias at each end of the record; stage 2 starts each pass with the
    // bias the other direction ended on, so neither pass begins with an unknown bias (a record that
    // ends in motion gives the backward pass no rest to learn it from). Stage 1 keeps only the biases.
    let (first_fwd, first_bwd) = rayon::join(
        || {
            run_pass(
                samples,
                periods,
                params,
                Direction::Forward,
                None,
                &mut |_, _| {},
            )
        },
        || {
            run_pass(
                samples,
                periods,
                params,
                Direction::Backward,
                None,
                &mut |_, _| {},
            )
        },
    );
    let (first_fwd, first_bwd) = (first_fwd?, first_bwd?);
    // The backward pass integrates −ω, so it estimates −bias.
    let start_bias = (-first_bwd.0, first_bwd.1);
    let end_bias = (-first_fwd.0, first_fwd.1);
    // Stage 2: the forward pass fills the output; the backward pass then blends each kept sample
    // into it in place.
    let n = samples.len();
    let mut out: Vec<KeptEstimate> = Vec::new();
    run_pass(
        samples,
        periods,
        params,
        Direction::Forward,
        Some(start_bias),
        &mut |k, f| {
            if keep(k) {
                out.push((k, f.world_from_sensor(), f.mag_heading()));
            }
        },
    )?;
    let ts = periods.gyr_s;
    let convergence = |t_s: f64, tau_s: f64| 1.0 - (-t_s / tau_s).exp();
    // The kept samples in reverse, as the backward pass meets them.
    let mut next = out.len();
    run_pass(
        samples,
        periods,
        params,
        Direction::Backward,
        Some(end_bias),
        &mut |k, f| {
            let q_bwd = f.world_from_sensor();
            let Some(slot) = next.checked_sub(1) else {
                return;
            };
            if out[slot].0 != k {
                return;
            }
            next = slot;
            // Time each pass has run when it outputs sample k.
            let t_fwd_s = (k + 1) as f64 * ts;
            let t_bwd_s = (n - k) as f64 * ts;
            let weight = |tau_s: f64| {
                let (c_f, c_b) = (convergence(t_fwd_s, tau_s), convergence(t_bwd_s, tau_s));
                c_b / (c_f + c_b)
            };
            let w_heading = if params.use_magnetometer {
                weight(params.tau_mag_s)
            } else {
                0.0
            };
            out[slot].1 = blend(out[slot].1, q_bwd, w_heading, weight(params.tau_acc_s));
        },
    )?;
    Ok(out)
}

/// Direction of a pass over the record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Direction {
    Forward,
    Backward,
}

/// Runs the online filter over the record in one direction, optionally from a known initial bias
/// (in this pass's sign convention) and its σ, handing `on(k, world_from_sensor)` each sample's
/// estimate; returns the final bias and σ. Reads the record a block at a time.
fn run_pass<S: SampleSource + ?Sized>(
    samples: &S,
    periods: SamplePeriods,
    params: &FilterParams,
    direction: Direction,
    initial_bias: Option<(DVec3, f64)>,
    on: &mut dyn FnMut(usize, &OrientationFilter),
) -> Result<(DVec3, f64), OfflineError<S::Error>> {
    let n = samples.len();
    let mut filter = OrientationFilter::new(*params, periods)?;
    if let Some((bias, sigma)) = initial_bias {
        filter.set_gyr_bias(bias, Some(sigma));
    }
    let mut block = Vec::with_capacity(BLOCK.min(n));
    let blocks = n.div_ceil(BLOCK);
    // The rate of the sample after the current one (backward), carried across blocks.
    let mut successor_gyr: Option<DVec3> = None;
    for b in 0..blocks {
        let b = match direction {
            Direction::Forward => b,
            Direction::Backward => blocks - 1 - b,
        };
        let start = b * BLOCK;
        let range = start..(start + BLOCK).min(n);
        samples
            .read(range.clone(), &mut block)
            .map_err(OfflineError::Source)?;
        match direction {
            Direction::Forward => {
                for (k, s) in range.zip(&block) {
                    filter.update(s.gyr_rad_s, s.acc_m_s2, s.mag_ut);
                    on(k, &filter);
                }
            }
            Direction::Backward => {
                for (k, s) in range.zip(&block).rev() {
                    // The last sample has no successor and reuses its own rate.
                    let gyr_rad_s = -successor_gyr.unwrap_or(s.gyr_rad_s);
                    filter.update(gyr_rad_s, s.acc_m_s2, s.mag_ut);
                    on(k, &filter);
                    successor_gyr = Some(s.gyr_rad_s);
                }
            }
        }
    }
    Ok((filter.gyr_bias_rad_s(), filter.gyr_bias_sigma_rad_s()))
}

/// Rotation by `fraction` of the rotation `q` (same axis, scaled angle).
fn partial(q: DQuat, fraction: f64) -> DQuat {
    let q = if q.w < 0.0 { -q } else { q };
    DQuat::from_scaled_axis(q.to_scaled_axis() * fraction)
}

/// Blends forward and backward estimates of one sample with weights for the backward
/// estimate (0 = forward only, 1 = backward only) on heading and inclination separately.
fn blend(forward: DQuat, backward: DQuat, w_heading: f64, w_inclination: f64) -> DQuat {
    let mut e = (backward * forward.conjugate()).normalize();
    if e.w < 0.0 {
        e = -e;
    }
    // e = h ⊗ g with h about ENU z and g about a horizontal axis (BROAD's factorisation).
    let half_heading = e.z.atan2(e.w);
    let h = DQuat::from_xyzw(0.0, 0.0, half_heading.sin(), half_heading.cos());
    let g = h.conjugate() * e;
    let out = (DQuat::from_rotation_z(2.0 * half_heading * w_heading)
        * partial(g, w_inclination)
        * forward)
        .normalize();
    if out.is_finite() { out } else { forward }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blend_splits_heading_and_inclination_weights() {
        let forward = DQuat::from_rotation_x(0.3);
        let heading = DQuat::from_rotation_z(0.2);
        let tilt = DQuat::from_rotation_y(0.1);
        let backward = heading * tilt * forward;
        let halfway = blend(forward, backward, 0.5, 0.5);
        let expected = DQuat::from_rotation_z(0.1) * DQuat::from_rotation_y(0.05) * forward;
        assert!(halfway.angle_between(expected) < 1e-12);
        let heading_only = blend(forward, backward, 1.0, 0.0);
        assert!(heading_only.angle_between(heading * forward) < 1e-12);
        assert!(blend(forward, backward, 1.0, 1.0).angle_between(backward) < 1e-12);
    }

    fn record(n: usize) -> Vec<ImuSample> {
        (0..n)
            .map(|k| {
                let t = k as f64 * 0.001;
                ImuSample {
                    gyr_rad_s: DVec3::new((t * 3.0).sin(), (t * 1.7).cos() * 0.5, 0.2),
                    acc_m_s2: DVec3::new(0.3 * (t * 2.0).sin(), 0.1, 9.81),
                    mag_ut: (k % 10 == 0).then(|| DVec3::new(20.0, 5.0 * t.sin(), -40.0)),
                }
            })
            .collect()
    }

    #[test]
    fn kept_estimates_equal_the_whole_records_across_block_boundaries() {
        // Two and a half blocks, so both directions cross block boundaries and end mid-block.
        let samples = record(2 * BLOCK + BLOCK / 2);
        let (periods, params) = (SamplePeriods::uniform(0.001), FilterParams::default());
        let all = estimate_offline(&samples, periods, &params).unwrap();
        assert_eq!(all.len(), samples.len());
        let kept =
            estimate_offline_at(samples.as_slice(), periods, &params, &|k| k % 7 == 3).unwrap();
        assert_eq!(kept.len(), samples.len().div_ceil(7));
        for (k, q) in &kept {
            assert_eq!(k % 7, 3);
            assert_eq!(*q, all[*k], "sample {k}");
        }
    }

    /// A record whose third block cannot be read.
    struct Failing(Vec<ImuSample>);

    impl SampleSource for Failing {
        type Error = String;
        fn len(&self) -> usize {
            self.0.len()
        }
        fn read(&self, range: Range<usize>, out: &mut Vec<ImuSample>) -> Result<(), String> {
            if range.start >= 2 * BLOCK {
                return Err(format!("samples {range:?} unreadable"));
            }
            self.0
                .as_slice()
                .read(range, out)
                .map_err(|never| match never {})
        }
    }

    #[test]
    fn a_block_that_cannot_be_read_is_an_error_not_a_short_result() {
        let source = Failing(record(3 * BLOCK));
        let e = estimate_offline_at(
            &source,
            SamplePeriods::uniform(0.001),
            &FilterParams::default(),
            &|_| true,
        )
        .unwrap_err();
        assert!(
            matches!(&e, OfflineError::Source(m) if m.contains("8192")),
            "{e}"
        );
    }
}
