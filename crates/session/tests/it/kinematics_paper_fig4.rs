//! The seed paper's Fig. 4 experiment on the simulator: DIP, then PIP, then MCP flexed to 90° one by one
//! and back. Joint angles estimated from the fused sensor orientations (eqs. 1-5) are compared with the
//! simulator's ground truth, which comes from the scenario's joint angles by the independent
//! composition in `anatomy`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;
use glam::DQuat;

use handmocap_core::anatomy::{Finger, HandModel, Joint, JointDof, Segment, SensorLayout, Side};
use handmocap_core::fusion::FilterParams;
use handmocap_core::kinematics::{joint_angles, segment_from_sensors};
use handmocap_core::pipeline::Pipeline;
use handmocap_protocol::{Decoded, DeviceMessage, ImuConfig, ImuId};
use handmocap_session::device::sim::{Realism, ScenarioKind, SensorRealism, SimConfig};

/// Max and RMS flexion error (°) of the index finger's three joints after `from_s`, and the estimated
/// DIP flexion while PIP and MCP are flexed.
fn run(realism: SensorRealism) -> ([f64; 3], [f64; 3], Vec<f64>) {
    let config = SimConfig {
        scenario: ScenarioKind::PaperFig4,
        // The seed paper's experiment on the model's own hand (DIP held at exactly 90°); a subject
        // who is not the model: realism_accuracy.rs.
        realism_level: Realism::Ideal,
        seed: 4,
        realism,
        record_truth: true,
        ..SimConfig::default()
    };
    let duration = ScenarioKind::PaperFig4.natural_duration_s();
    let view = common::run_sim(&config, ImuConfig::default(), duration);
    let truth = view.link.transport().unit().truth().unwrap().clone();
    let configs: Vec<(ImuId, ImuConfig)> =
        ImuId::all().map(|i| (i, ImuConfig::default())).collect();
    let mut pipeline =
        Pipeline::new(&configs, &view.link.units(), &FilterParams::default()).unwrap();
    // Which segment each IMU is on follows from the strip assignment alone (port p carries finger p).
    let segment_of = |imu: ImuId| -> Segment {
        match imu.location() {
            handmocap_protocol::ImuLocation::Base => Segment::Hand,
            handmocap_protocol::ImuLocation::Forearm => Segment::Forearm,
            handmocap_protocol::ImuLocation::Strip { port, position } => {
                Segment::Digit(config.strip_fingers[usize::from(port)].unwrap(), position)
            }
        }
    };
    let layout = SensorLayout::nominal().unwrap();
    let model = HandModel::average().unwrap();
    let mut latest: Vec<Option<(u32, DQuat)>> = vec![None; ImuId::COUNT];
    let joints = Finger::Index.joints();
    let (mut max, mut sq, mut n) = ([0.0f64; 3], [0.0f64; 3], 0usize);
    let mut dip_held = Vec::new();
    let mut next_row = 200usize; // from 2 s on
    for frame in &view.frames {
        pipeline.push(
            &Decoded::Message(DeviceMessage::ImuData(frame.clone())),
            &mut |u| {
                latest[u.imu.index()] = Some((u.index, u.world_from_sensor));
            },
        );
        // Evaluate each truth instant once every IMU has passed it.
        while let Some(row) = truth.rows.get(next_row) {
            let idx = (next_row * 10) as u32;
            if latest.iter().any(|l| l.is_none_or(|(i, _)| i < idx)) {
                break;
            }
            let sensors: Vec<(Segment, DQuat)> = ImuId::all()
                .filter_map(|i| latest[i.index()].map(|(_, q)| (segment_of(i), q)))
                .collect();
            let angles = joint_angles(
                &segment_from_sensors(&sensors, &layout),
                &model,
                Side::Right,
            );
            for (k, j) in joints.iter().enumerate() {
                let est = angles.deg(*j, JointDof::Flexion).unwrap();
                let tru = row.joint_angles_rad[*j][0].to_degrees();
                max[k] = max[k].max((est - tru).abs());
                sq[k] += (est - tru).powi(2);
            }
            n += 1;
            // PIP and MCP holds: DIP must stay at 90°.
            let pip_true = row.joint_angles_rad[Joint::Pip(Finger::Index)][0].to_degrees();
            if pip_true > 89.999 {
                dip_held.push(
                    angles
                        .deg(Joint::Dip(Finger::Index), JointDof::Flexion)
                        .unwrap(),
                );
            }
            next_row += 1;
        }
    }
    assert!(n > 3000);
    (max, sq.map(|s| (s / n as f64).sqrt()), dip_held)
}

#[test]
fn dip_stays_at_90_while_pip_and_mcp_flex_and_each_joint_follows_its_command() {
    let (max, rms, dip) = run(SensorRealism::Ideal);
    println!("ideal sensors: MCP/PIP/DIP flexion max error {max:.2?}°, RMS {rms:.2?}°");
    let (dip_lo, dip_hi) = dip
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &d| (a.min(d), b.max(d)));
    println!(
        "DIP while PIP/MCP flexed: {dip_lo:.2}..{dip_hi:.2}° over {} instants",
        dip.len()
    );
    assert!(dip.len() > 1000);
    assert!(dip_lo > 88.0 && dip_hi < 92.0);
    assert!(max.iter().all(|m| *m < 2.0), "{max:?}");

    // With realistic mounting errors (σ 3° per sensor) and the paper's plain pipeline (nominal strip
    // layout) the same experiment shows the constant offsets the mounting calibration removes.
    let (max, rms, _) = run(SensorRealism::Realistic);
    println!(
        "realistic sensors, plain pipeline: MCP/PIP/DIP flexion max error {max:.2?}°, RMS {rms:.2?}°"
    );
}

/// The experiment as a user runs it: recorded with realistic sensors, angles from `handmocap export`'s
/// default path (offline estimator, mounting calibration from the reference pose at the start and
/// whatever hinge axes the one-joint-at-a-time motion determines), for all four fingers.
#[test]
fn the_fig4_holds_are_within_2_degrees_on_realistic_sensors_after_calibration() {
    use handmocap_core::kinematics::KinematicsOptions;
    use handmocap_session::derive::angles::session_angles;
    use handmocap_session::derive::reprocess::ReprocessMode;
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        scenario: ScenarioKind::PaperFig4,
        // The seed paper's experiment on the model's own hand (DIP held at exactly 90°); a subject
        // who is not the model: realism_accuracy.rs.
        realism_level: Realism::Ideal,
        seed: 4,
        record_truth: true,
        ..SimConfig::default()
    };
    let rec = common::record_session(
        dir.path(),
        &config,
        ScenarioKind::PaperFig4.natural_duration_s(),
    );
    let truth = rec.sim.as_ref().unwrap().unit().truth().unwrap().clone();
    let series = session_angles(
        dir.path(),
        ReprocessMode::Offline,
        100.0,
        &KinematicsOptions::default(),
        &|_| {},
    )
    .unwrap();
    let m = series.mounting.as_ref().unwrap();
    assert!(m.reference.is_some());
    // The hand is still, but flexing one joint while the next is held does determine some axes.
    let used: Vec<String> = m
        .hinge_fits
        .iter()
        .filter(|f| f.used)
        .map(|f| f.joint.name())
        .collect();
    println!("hinge axes observable in Fig. 4: {used:?}");
    let fingers = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little];
    let (mut straight, mut held, mut dip90) = (0.0f64, 0.0f64, (f64::MAX, f64::MIN));
    let mut holds = 0;
    for row in truth.rows.iter().filter(|r| r.t_s >= 3.5) {
        let Some(est) = series.angles.get((row.t_s * 100.0).round() as usize) else {
            continue;
        };
        for f in fingers {
            for j in f.joints() {
                let commanded = row.joint_angles_rad[j][0].to_degrees();
                let got = est.deg(j, JointDof::Flexion).unwrap();
                let all_still = f.joints().iter().all(|k| {
                    let a = row.joint_angles_rad[*k][0].to_degrees();
                    a.abs() < 1e-6 || (a - 90.0).abs() < 1e-6
                });
                if !all_still {
                    continue;
                }
                holds += 1;
                // Straight again after the whole sequence (the start is the reference pose itself).
                if commanded.abs() < 1e-6 && row.t_s > 20.0 {
                    straight = straight.max(got.abs());
                }
                held = held.max((got - commanded).abs());
                let pip = row.joint_angles_rad[Joint::Pip(f)][0].to_degrees();
                if matches!(j, Joint::Dip(_)) && (pip - 90.0).abs() < 1e-6 {
                    dip90 = (dip90.0.min(got), dip90.1.max(got));
                }
            }
        }
    }
    println!(
        "realistic sensors, calibrated, 4 fingers: straight again at the end within ±{straight:.2}° of 0, \
         every hold within {held:.2}° of its command ({holds} joint-instants), DIP {:.2}..{:.2}° \
         while PIP/MCP flexed",
        dip90.0, dip90.1
    );
    assert!(holds > 10_000);
    assert!(
        straight <= 2.0 && held <= 2.0,
        "straight {straight}, held {held}"
    );
    assert!(dip90.0 >= 88.0 && dip90.1 <= 92.0, "{dip90:?}");
}
