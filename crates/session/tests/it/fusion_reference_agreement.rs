//! Checks that the default online filter reproduces the authors' reference VQF output on every
//! sample of the four BROAD reference files; never tunes anything.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use handmocap_core::fusion::{FilterParams, OrientationFilter, SamplePeriods};
use handmocap_session::broad::{read_reference, read_trial};

/// Angle distance between quaternions that tolerates the sign ambiguity (rad).
fn quat_distance_rad(a: glam::DQuat, b: glam::DQuat) -> f64 {
    // 2·atan2(|a−b|, |a+b|) is accurate for tiny angles (acos of the dot product is not).
    let (a, b) = (a.normalize(), b.normalize());
    let d1 = (a - b).length();
    let d2 = (a + b).length();
    2.0 * d1.min(d2).atan2(d1.max(d2))
}

#[test]
fn default_filter_matches_reference_vqf_on_every_sample() {
    let Some(dir) = common::broad_dir_or_skip() else {
        return;
    };
    let mut worst_overall = 0.0f64;
    for number in ["02", "07", "27", "30"] {
        let trial = read_trial(&common::trial_file(&dir, number)).unwrap();
        let reference = read_reference(&dir.join(format!("vqf_reference_{number}.csv"))).unwrap();
        assert_eq!(reference.world_from_sensor.len(), trial.len());
        assert_eq!(trial.sample_period_s, 0.0035);
        let mut filter =
            OrientationFilter::new(FilterParams::default(), SamplePeriods::uniform(0.0035))
                .unwrap();
        let (mut worst, mut worst_delta) = (0.0f64, 0.0f64);
        let (mut rest_mismatch, mut mag_mismatch) = (0usize, 0usize);
        for k in 0..trial.len() {
            filter.update(trial.gyr_rad_s[k], trial.acc_m_s2[k], Some(trial.mag_ut[k]));
            let err = quat_distance_rad(filter.world_from_sensor(), reference.world_from_sensor[k]);
            worst = worst.max(err);
            worst_delta =
                worst_delta.max((filter.heading_offset_rad() - reference.delta_rad[k]).abs());
            let diag = filter.diagnostics();
            rest_mismatch += usize::from(diag.rest_detected != reference.rest_detected[k]);
            mag_mismatch +=
                usize::from(diag.mag_disturbance_detected != reference.mag_dist_detected[k]);
        }
        println!(
            "trial {number}: max quaternion deviation {worst:.3e} rad, max delta deviation \
             {worst_delta:.3e} rad, flag mismatches rest {rest_mismatch} mag {mag_mismatch}"
        );
        assert!(worst < 1e-6, "trial {number}: max deviation {worst:e} rad");
        assert!(
            worst_delta < 1e-6,
            "trial {number}: delta deviation {worst_delta:e} rad"
        );
        assert_eq!(rest_mismatch, 0, "trial {number}: rest flag mismatches");
        assert_eq!(
            mag_mismatch, 0,
            "trial {number}: mag disturbance flag mismatches"
        );
        worst_overall = worst_overall.max(worst);
    }
    println!("max deviation over all four reference trials: {worst_overall:.3e} rad");
}
