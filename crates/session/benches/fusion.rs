//! Benchmarks ns per 9D sample of the online filter and the offline estimator; never asserts
//! accuracy. Uses BROAD trial 02 when `HANDMOCAP_BROAD_DIR` (or the default data dir) has it,
//! otherwise a synthetic motion of the same length.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::{DQuat, DVec3};
use handmocap_core::fusion::{
    FilterParams, ImuSample, OrientationFilter, SamplePeriods, estimate_offline,
};
use handmocap_session::broad::{default_data_dir, read_trial, trial_paths};

const SAMPLES: usize = 20_000;
const TS: f64 = 0.0035;

fn broad_samples() -> Option<Vec<ImuSample>> {
    let files = trial_paths(&[default_data_dir()]).ok()?;
    let first = files.first()?;
    let trial = read_trial(first).ok()?;
    Some(trial.imu_samples().into_iter().take(SAMPLES).collect())
}

fn synthetic_samples() -> Vec<ImuSample> {
    let mut q = DQuat::IDENTITY;
    (0..SAMPLES)
        .map(|k| {
            let t = k as f64 * TS;
            let w = DVec3::new(
                0.6 * (0.7 * t).sin(),
                0.4 * (0.45 * t).cos(),
                0.5 * (0.3 * t).sin(),
            );
            q = (q * DQuat::from_scaled_axis(w * TS)).normalize();
            let inv = q.conjugate();
            ImuSample {
                gyr_rad_s: w,
                acc_m_s2: inv * DVec3::new(0.0, 0.0, 9.81),
                mag_ut: Some(inv * DVec3::new(0.0, 16.0, -41.0)),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let samples = broad_samples().unwrap_or_else(|| {
        eprintln!("BROAD data not found; benchmarking synthetic samples");
        synthetic_samples()
    });
    let params = FilterParams::default();
    let periods = SamplePeriods::uniform(TS);
    let mut group = c.benchmark_group("fusion_9d");
    group.throughput(Throughput::Elements(samples.len() as u64));
    group.bench_function("online_update", |b| {
        b.iter(|| {
            let Ok(mut filter) = OrientationFilter::new(params, periods) else {
                return;
            };
            for s in &samples {
                filter.update(s.gyr_rad_s, s.acc_m_s2, s.mag_ut);
                black_box(filter.world_from_sensor());
            }
        })
    });
    group.bench_function("offline_estimate", |b| {
        b.iter(|| black_box(estimate_offline(black_box(&samples), periods, &params)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
