//! The building blocks of the simulated motions: the hand's pose at one instant, smooth (min-jerk)
//! steps between values, and the thumb posture that meets a fingertip. Scenarios and assessments are
//! made of them; this module plays no scenario and knows no patient.

use glam::{DQuat, DVec3};

use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint, PerSegment, compose_segments};

/// Where the hand is at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct HandPose {
    /// World (ENU) position of the wrist joint centre.
    pub wrist_m: DVec3,
    pub world_from_forearm: DQuat,
    /// (flexion, adduction, rotation) in radians, by [`Joint::index`].
    pub joint_angles_rad: PerJoint<[f64; 3]>,
}

impl HandPose {
    /// Segment orientations composed from the joint angles (`anatomy::compose_segments`, the one
    /// composition shared with every reconstruction).
    pub fn world_from_segments(&self, model: &HandModel) -> PerSegment<DQuat> {
        compose_segments(model, self.world_from_forearm, &self.joint_angles_rad)
    }
}

/// Min-jerk step from 0 to 1 over `u ∈ [0, 1]` (C2: zero velocity and acceleration at both ends).
pub(super) fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

/// A smoothly switched value: `from` before `t0`, `to` after `t0 + dur`.
pub(super) fn ramp(t: f64, t0: f64, dur: f64, from: f64, to: f64) -> f64 {
    from + (to - from) * min_jerk((t - t0) / dur)
}

/// Thumb CMC (flexion, adduction, rotation), MCP and IP flexion that bring the thumb tip onto the tip
/// of `finger` flexed by `finger_deg` (MCP, PIP, DIP), by Levenberg-Marquardt on the forward
/// kinematics of the hand model (as close as the thumb's limits allow).
pub(super) fn solve_opposition_thumb(
    model: &HandModel,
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
        let p = model.positions(&pose.world_from_segments(model), DVec3::ZERO);
        p.digit_points_m[Finger::Thumb.index()][3] - p.digit_points_m[finger.index()][3]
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
