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

use glam::{DQuat, DVec3};

use super::{FilterParams, FusionError, ImuSample, OrientationFilter, SamplePeriods};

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
    // Stage 2: the forward pass fills the output; the backward pass then blends each sample into it
    // in place, so the record's memory is the samples and one orientation per sample.
    let n = samples.len();
    let mut out = vec![DQuat::IDENTITY; n];
    run_pass(
        samples,
        periods,
        params,
        Direction::Forward,
        Some(start_bias),
        &mut |k, q| out[k] = q,
    )?;
    let ts = periods.gyr_s;
    let convergence = |t_s: f64, tau_s: f64| 1.0 - (-t_s / tau_s).exp();
    run_pass(
        samples,
        periods,
        params,
        Direction::Backward,
        Some(end_bias),
        &mut |k, q_bwd| {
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
            out[k] = blend(out[k], q_bwd, w_heading, weight(params.tau_acc_s));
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
/// estimate; returns the final bias and σ.
fn run_pass(
    samples: &[ImuSample],
    periods: SamplePeriods,
    params: &FilterParams,
    direction: Direction,
    initial_bias: Option<(DVec3, f64)>,
    on: &mut dyn FnMut(usize, DQuat),
) -> Result<(DVec3, f64), FusionError> {
    let n = samples.len();
    let mut filter = OrientationFilter::new(*params, periods)?;
    if let Some((bias, sigma)) = initial_bias {
        filter.set_gyr_bias(bias, Some(sigma));
    }
    for step in 0..n {
        let (k, gyr_rad_s): (usize, DVec3) = match direction {
            Direction::Forward => (step, samples[step].gyr_rad_s),
            // The last sample has no successor and reuses its own rate.
            Direction::Backward => {
                let k = n - 1 - step;
                (k, -samples[(k + 1).min(n - 1)].gyr_rad_s)
            }
        };
        let s = &samples[k];
        filter.update(gyr_rad_s, s.acc_m_s2, s.mag_ut);
        on(k, filter.world_from_sensor());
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
}
