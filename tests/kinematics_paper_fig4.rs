//! The seed paper's Fig. 4 experiment on the simulator: DIP, then PIP, then MCP flexed to 90° one by one
//! and back. Joint angles estimated from the fused sensor orientations (eqs. 1-5) are compared with the
//! simulator's ground truth, which comes from the scenario's joint angles by the independent
//! composition in `anatomy`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use glam::DQuat;

use handmocap::anatomy::{Finger, HandModel, Joint, JointDof, Segment, SensorLayout, Side};
use handmocap::device::sim::{ScenarioKind, SensorRealism, SimConfig};
use handmocap::fusion::FilterParams;
use handmocap::kinematics::{joint_angles, segment_from_sensors};
use handmocap::pipeline::Pipeline;
use handmocap::protocol::{Decoded, DeviceMessage, ImuConfig, ImuId};

/// Max and RMS flexion error (°) of the index finger's three joints after `from_s`, and the estimated
/// DIP flexion while PIP and MCP are flexed.
fn run(realism: SensorRealism) -> ([f64; 3], [f64; 3], Vec<f64>) {
    let config = SimConfig {
        scenario: ScenarioKind::PaperFig4,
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
            handmocap::protocol::ImuLocation::Base => Segment::Hand,
            handmocap::protocol::ImuLocation::Forearm => Segment::Forearm,
            handmocap::protocol::ImuLocation::Strip { port, position } => {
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
                let tru = row.joint_angles_rad[j.index()][0].to_degrees();
                max[k] = max[k].max((est - tru).abs());
                sq[k] += (est - tru).powi(2);
            }
            n += 1;
            // PIP and MCP holds: DIP must stay at 90°.
            let pip_true = row.joint_angles_rad[Joint::Pip(Finger::Index).index()][0].to_degrees();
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

    // With realistic mounting errors (σ 3° per sensor) the same experiment shows the constant offsets
    // that sensor-to-segment calibration has to remove; reported, not yet asserted.
    let (max, rms, _) = run(SensorRealism::Realistic);
    println!("realistic sensors: MCP/PIP/DIP flexion max error {max:.2?}°, RMS {rms:.2?}°");
}
