//! Without magnetometers (`export --no-magnetometer`, or sensors that have none): 6D orientations and
//! every joint's relative heading from its constraints alone. No magnetometer sample reaches the
//! angles (a magnet near the hand changes none of them), and on the typical subject the accuracy is
//! measured against the truth on every seed run, offline and live, beside the figures with them.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use rayon::prelude::*;

use handmocap_core::anatomy::{Finger, Joint, PerJoint};
use handmocap_core::kinematics::KinematicsOptions;
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::angles::MagnetometerUse;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::device::sim::{Realism, ScenarioKind, SimConfig};

use crate::kinematics_accuracy::{RATE_HZ, record, rmse_in};
use crate::realism_accuracy::{SeedFigures, print_report, summary};

fn derived(dir: &Path, mode: ReprocessMode, use_magnetometer: bool) -> DerivedSession {
    let options = KinematicsOptions {
        use_magnetometer,
        ..KinematicsOptions::default()
    };
    DerivedSession::load(dir, mode, RATE_HZ, &options, &|_| {}).unwrap()
}

fn mixed(seed: u64, magnet: bool) -> SimConfig {
    SimConfig {
        scenario: ScenarioKind::Mixed,
        seed,
        realism_level: Realism::Typical,
        magnetic_disturbance: magnet,
        disturbance_closest_m: magnet.then_some(0.04),
        ..SimConfig::default()
    }
}

#[test]
fn without_the_magnetometers_a_magnet_near_the_hand_changes_no_angle() {
    let dir = tempfile::tempdir().unwrap();
    let (clean, near) = (dir.path().join("clean"), dir.path().join("magnet"));
    // 30 s of `mixed`: the magnet comes within 4 cm of the wrist from 20 s on.
    record(&clean, &mixed(5, false), 30.0);
    let truth = record(&near, &mixed(5, true), 30.0);
    let free_clean = derived(&clean, ReprocessMode::Offline, false);
    let free_near = derived(&near, ReprocessMode::Offline, false);
    assert_eq!(free_near.series.magnetometer, MagnetometerUse::SwitchedOff);
    assert_eq!(free_clean.series.angles, free_near.series.angles);
    let live_clean = derived(&clean, ReprocessMode::Online, false);
    let live_near = derived(&near, ReprocessMode::Online, false);
    assert_eq!(live_clean.series.angles, live_near.series.angles);
    // With them, the magnet is seen (and the heading filter holds most of it off).
    let with = derived(&near, ReprocessMode::Offline, true);
    assert_eq!(with.series.magnetometer, MagnetometerUse::Used);
    assert_ne!(with.series.angles, free_near.series.angles);
    // While the magnet is near, without magnetometers the fingers' angles stay as good as away from it.
    let (near_e, _) = rmse_in(&free_near.series, &truth, (20.0, 30.0));
    let (away_e, _) = rmse_in(&free_near.series, &truth, (5.0, 20.0));
    for j in Finger::ALL.into_iter().skip(1).flat_map(|f| f.joints()) {
        for d in 0..2 {
            assert!(
                near_e[j][d] <= away_e[j][d] + 3.0 && near_e[j][d] < 8.0,
                "{} dof {d}: {:.2}° near the magnet, {:.2}° before",
                j.name(),
                near_e[j][d],
                away_e[j][d]
            );
        }
    }
}

/// Without and with the magnetometers, offline and live, on seeds 1–3 of `mixed` at `level`, 60 s,
/// no magnet near; RMSE from 5 s.
fn figures(level: Realism) -> (Vec<SeedFigures>, Vec<SeedFigures>) {
    let seeds = [1u64, 2, 3];
    let runs: Vec<(SeedFigures, SeedFigures)> = seeds
        .par_iter()
        .map(|&seed| {
            let dir = tempfile::tempdir().unwrap();
            let config = SimConfig {
                realism_level: level,
                ..mixed(seed, false)
            };
            let truth = record(dir.path(), &config, 60.0);
            let e = |mode, mag| {
                rmse_in(
                    &derived(dir.path(), mode, mag).series,
                    &truth,
                    (5.0, f64::INFINITY),
                )
                .0
            };
            let figures = |mag| SeedFigures {
                seed,
                offline: e(ReprocessMode::Offline, mag),
                live: e(ReprocessMode::Online, mag),
                tam_error_deg: None,
            };
            (figures(false), figures(true))
        })
        .collect();
    let (free, with): (Vec<SeedFigures>, Vec<SeedFigures>) = runs.into_iter().unzip();
    println!("\n--- without magnetometers");
    print_report(level, ScenarioKind::Mixed, &free);
    println!("\n--- with magnetometers (the default)");
    print_report(level, ScenarioKind::Mixed, &with);
    (free, with)
}

/// Per seed, offline and live, the worst joint without magnetometers against the worst with them
/// (flexion, ab/adduction), printed; asserted within `slack` (°) of it, or live for ab/adduction
/// within the import issue's 4.0° (live, the settled headings zero the MCPs in the pose with
/// magnetometers, which made some seeds' live ab/adduction with them much better: seed 1 at
/// `typical` 1.39°, 3.41° without).
fn against_the_magnetometers(free: &[SeedFigures], with: &[SeedFigures], slack: [f64; 2]) {
    let worst =
        |e: &PerJoint<[f64; 2]>, d: usize| Joint::all().map(|j| e[j][d]).fold(0.0, f64::max);
    let mut beyond = Vec::new();
    for (f, w) in free.iter().zip(with) {
        for (live, fe, we) in [(false, &f.offline, &w.offline), (true, &f.live, &w.live)] {
            let (ff, wf) = (worst(fe, 0), worst(we, 0));
            let (fa, wa) = (worst(fe, 1), worst(we, 1));
            println!(
                "seed {} {}: worst flexion {ff:.2}° without, {wf:.2}° with; ab/adduction \
                 {fa:.2}° without, {wa:.2}° with",
                f.seed,
                if live { "live" } else { "offline" }
            );
            let ab_ad_ceiling = if live {
                (wa + slack[1]).max(4.0)
            } else {
                wa + slack[1]
            };
            if !(ff <= wf + slack[0] && fa <= ab_ad_ceiling) {
                beyond.push(format!(
                    "seed {} {}",
                    f.seed,
                    if live { "live" } else { "offline" }
                ));
            }
        }
    }
    assert!(beyond.is_empty(), "beyond the slack: {beyond:?}");
}

/// The import issue's figures: `mixed` at `typical`, seeds 1–3. Without magnetometers every joint,
/// the thumb's included, is about as good as with them (the reference pose gives each joint's
/// relative heading, the constraints and the gyroscopes keep it): within 0.5° of flexion and 1.0°
/// of ab/adduction of the worst joint with them, offline and live (see
/// [`against_the_magnetometers`]). The target (worst joint ≤ 3.0° flexion, ≤ 4.0°
/// ab/adduction offline) is met for ab/adduction (2.79 / 3.43°), not for flexion (4.22 / 5.39°),
/// with magnetometers or without: what the typical subject costs (the flat hand's own angles, the
/// skin's under-read of the DIPs) is in both. The ceilings hold today's figures
/// (docs/KINEMATICS.md).
#[test]
fn magnetometer_free_figures_mixed_typical() {
    if crate::common::skip_slow("magnetometer_free_figures_mixed_typical") {
        return;
    }
    let (free, with) = figures(Realism::Typical);
    let ceilings = [(4.5, 6.0), (3.0, 4.0), (4.5, 6.5), (3.5, 4.0)];
    for ((median, worst), (m_max, w_max)) in summary(&free).into_iter().zip(ceilings) {
        assert!(
            median <= m_max && worst <= w_max,
            "{median:.2} / {worst:.2}"
        );
    }
    against_the_magnetometers(&free, &with, [0.5, 1.0]);
}

/// The same on the model's own hand (`ideal`): there the target holds without
/// magnetometers, offline: worst joint ≤ 3.0° flexion and ≤ 4.0° ab/adduction on every seed.
#[test]
fn magnetometer_free_figures_mixed_ideal() {
    if crate::common::skip_slow("magnetometer_free_figures_mixed_ideal") {
        return;
    }
    let (free, with) = figures(Realism::Ideal);
    let [(_, flexion), (_, adduction), ..] = summary(&free);
    assert!(
        flexion <= 3.0 && adduction <= 4.0,
        "{flexion:.2}° / {adduction:.2}°"
    );
    against_the_magnetometers(&free, &with, [0.5, 1.0]);
}
