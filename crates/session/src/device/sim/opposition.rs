//! Opposition postures: the thumb posture that brings the thumb's tip onto a fingertip, solved on
//! the model's hand or on the simulated subject's own (so the subject's thumb meets its own
//! fingertip). Pinch and the protocols' opposition tasks are made of it.

use glam::{DQuat, DVec3};

use super::subject::Subject;
use super::trajectory::HandPose;
use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint, Side};

/// The right hand an opposition posture is solved on: the model's (the `ideal` level) or the
/// simulated subject's own, so the subject's thumb meets its own fingertip.
#[derive(Clone, Debug)]
pub enum OppositionHand {
    Model(Box<HandModel>),
    Subject(Box<Subject>),
}

impl OppositionHand {
    /// The right hand of `model`.
    pub fn model(model: &HandModel) -> OppositionHand {
        OppositionHand::Model(Box::new(model.clone().for_side(Side::Right)))
    }

    /// Fingertips (thumb first) of a pose whose scripted angles are `pose`'s.
    fn fingertips(&self, pose: &HandPose) -> [DVec3; 5] {
        match self {
            OppositionHand::Model(model) => model
                .positions(&pose.world_from_segments(model), pose.wrist_m)
                .digit_points_m
                .map(|d| d[3]),
            OppositionHand::Subject(subject) => {
                let mut shaped = pose.clone();
                subject.shape(&mut shaped.joint_angles_rad, false);
                subject.pose(&shaped).digit_points_m.map(|d| d[3])
            }
        }
    }
}

/// Thumb CMC (flexion, adduction, rotation), MCP and IP flexion that bring the thumb tip onto the tip
/// of `finger` flexed by `finger_deg` (MCP, PIP, DIP), by Levenberg-Marquardt on the forward
/// kinematics of `hand` (as close as the thumb's limits allow).
pub(super) fn solve_opposition_thumb(
    hand: &OppositionHand,
    finger: Finger,
    finger_deg: [f64; 3],
) -> [[f64; 3]; 3] {
    const N: usize = 5;
    let tips = |x: &[f64; N]| -> DVec3 {
        let mut pose = HandPose {
            wrist_m: DVec3::ZERO,
            world_from_forearm: DQuat::IDENTITY,
            joint_angles_rad: PerJoint::splat([0.0; 3]),
        };
        for (k, a) in finger_deg.iter().enumerate() {
            pose.joint_angles_rad[finger.joints()[k]][0] = a.to_radians();
        }
        pose.joint_angles_rad[Joint::ThumbCmc] = [x[0], x[1], x[2]];
        pose.joint_angles_rad[Joint::ThumbMcp][0] = x[3];
        pose.joint_angles_rad[Joint::ThumbIp][0] = x[4];
        let tips = hand.fingertips(&pose);
        tips[Finger::Thumb.index()] - tips[finger.index()]
    };
    // Anatomical limits (rad) keep the solution a posture a hand can take.
    let lo = [-0.3, -0.9, -0.6, 0.0, 0.0];
    let hi = [1.0, 0.5, 0.6, 1.2, 1.4];
    let mut x = [0.4, -0.4, -0.4, 0.5, 0.2];
    let mut r = tips(&x);
    let mut lambda = 1e-3;
    for _ in 0..200 {
        if r.length() < 1e-5 {
            break;
        }
        let mut cols = [DVec3::ZERO; N];
        for (k, col) in cols.iter_mut().enumerate() {
            let (mut a, mut b) = (x, x);
            a[k] += 1e-6;
            b[k] -= 1e-6;
            *col = (tips(&a) - tips(&b)) / 2e-6;
        }
        // (JᵀJ + λ diag) δ = Jᵀ r, solved by Gaussian elimination.
        let mut m = [[0.0f64; N + 1]; N];
        for i in 0..N {
            for j in 0..N {
                m[i][j] = cols[i].dot(cols[j]);
            }
            m[i][i] += lambda * (1.0 + m[i][i]);
            m[i][N] = cols[i].dot(r);
        }
        let Some(dx) = solve_linear(m) else {
            break;
        };
        let mut trial = x;
        for k in 0..N {
            trial[k] = (x[k] - dx[k]).clamp(lo[k], hi[k]);
        }
        let rt = tips(&trial);
        if rt.length() < r.length() {
            x = trial;
            r = rt;
            lambda = (lambda * 0.3).max(1e-9);
        } else {
            lambda *= 10.0;
        }
    }
    [[x[0], x[1], x[2]], [x[3], 0.0, 0.0], [x[4], 0.0, 0.0]]
}

/// Solves an N×N system given as an augmented matrix; `None` if singular.
fn solve_linear<const N: usize, const M: usize>(mut m: [[f64; M]; N]) -> Option<[f64; N]> {
    for c in 0..N {
        let p = (c..N).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))?;
        if m[p][c].abs() < 1e-15 {
            return None;
        }
        m.swap(c, p);
        let pivot = m[c];
        for (r, row) in m.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / pivot[c];
                for (v, p) in row.iter_mut().zip(pivot.iter()).skip(c) {
                    *v -= f * p;
                }
            }
        }
    }
    Some(std::array::from_fn(|i| m[i][N] / m[i][i]))
}
