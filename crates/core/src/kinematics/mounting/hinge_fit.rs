//! The hinge-axis fit from ordinary motion (Seel, Schauer, Raisch 2012): a joint's flexion axis in
//! both sensors' coordinates from the two segments' angular rates alone, by Levenberg-Marquardt on
//! the tangent planes of the two unit spheres. Knows nothing of poses, headings or the layout beyond
//! the nominal axes it starts from.

use glam::DVec3;
use nalgebra::{Matrix4, Vector4};

use super::{HingeFit, MAX_DEVIATION_DEG};
use crate::anatomy::Joint;

/// Samples where either segment turns slower than this carry no information on the axis, rad/s.
const MIN_RATE_RAD_S: f64 = 0.1;
/// At most this many samples enter a fit (evenly thinned).
const MAX_FIT_SAMPLES: usize = 6000;
/// A fit is used only if the motion determined both axes at least this well, (rad/s)².
const MIN_OBSERVABILITY: f64 = 0.002;

/// Fits the axis of one hinge joint from the two segments' angular rates (Seel et al. 2012), starting
/// from the nominal axes `j1`, `j2` (sensor coordinates).
pub fn fit_hinge_axes(
    joint: Joint,
    rates: &[(DVec3, DVec3)],
    j1_nominal: DVec3,
    j2_nominal: DVec3,
) -> Option<HingeFit> {
    let data = informative_rates(rates)?;
    let n = data.len() as f64;
    let (mut j1, mut j2, cost, jtj) =
        refine_axes(&data, j1_nominal.normalize(), j2_nominal.normalize());
    if j1.dot(j1_nominal) < 0.0 {
        j1 = -j1;
    }
    if j2.dot(j2_nominal) < 0.0 {
        j2 = -j2;
    }
    let observability = jtj.symmetric_eigenvalues().min() / n;
    let dev = |a: DVec3, b: DVec3| a.angle_between(b.normalize()).to_degrees();
    let deviation_from_nominal_deg = [dev(j1, j1_nominal), dev(j2, j2_nominal)];
    let used = observability.is_finite()
        && observability > MIN_OBSERVABILITY
        && deviation_from_nominal_deg
            .iter()
            .all(|d| *d < MAX_DEVIATION_DEG);
    Some(HingeFit {
        joint,
        axis_in_proximal_sensor: j1,
        axis_in_distal_sensor: j2,
        rms_residual_rad_s: (cost / n).sqrt(),
        observability,
        samples: data.len(),
        deviation_from_nominal_deg,
        used,
    })
}

/// The rate pairs that carry information on the axes (finite, one segment turning, neither
/// implausibly fast), evenly thinned to at most [`MAX_FIT_SAMPLES`]; `None` below 200 of them.
fn informative_rates(rates: &[(DVec3, DVec3)]) -> Option<Vec<(DVec3, DVec3)>> {
    let moving: Vec<(DVec3, DVec3)> = rates
        .iter()
        .copied()
        .filter(|(a, b)| {
            a.is_finite()
                && b.is_finite()
                && a.length().max(b.length()) > MIN_RATE_RAD_S
                && a.length() < 50.0
                && b.length() < 50.0
        })
        .collect();
    if moving.len() < 200 {
        return None;
    }
    let stride = moving.len().div_ceil(MAX_FIT_SAMPLES);
    Some(moving.into_iter().step_by(stride).collect())
}

/// Sum of squared constraint residuals `‖ω₁ × j₁‖ − ‖ω₂ × j₂‖` over the data.
fn constraint_cost(data: &[(DVec3, DVec3)], j1: DVec3, j2: DVec3) -> f64 {
    data.iter()
        .map(|(w1, w2)| (w1.cross(j1).length() - w2.cross(j2).length()).powi(2))
        .sum()
}

/// Levenberg-Marquardt from `(j1, j2)`: the refined unit axes, their cost, and JᵀJ at the last
/// linearisation (for the observability).
fn refine_axes(
    data: &[(DVec3, DVec3)],
    mut j1: DVec3,
    mut j2: DVec3,
) -> (DVec3, DVec3, f64, Matrix4<f64>) {
    let mut cost = constraint_cost(data, j1, j2);
    let mut lambda = 1e-3;
    let mut jtj = Matrix4::<f64>::zeros();
    for _ in 0..50 {
        let bases = (tangent_basis(j1), tangent_basis(j2));
        let (at_axes, jte) = normal_equations(data, j1, j2, bases);
        jtj = at_axes;
        let Some((t1, t2, c, size)) =
            damped_step(data, (j1, j2), bases, (&jtj, &jte), cost, &mut lambda)
        else {
            break;
        };
        (j1, j2, cost) = (t1, t2, c);
        if size < 1e-10 {
            break;
        }
    }
    (j1, j2, cost, jtj)
}

/// JᵀJ and Jᵀe of the constraint residuals at `(j1, j2)`, the Jacobian taken in the tangent bases
/// `((u1, v1), (u2, v2))` of the two spheres.
fn normal_equations(
    data: &[(DVec3, DVec3)],
    j1: DVec3,
    j2: DVec3,
    ((u1, v1), (u2, v2)): ((DVec3, DVec3), (DVec3, DVec3)),
) -> (Matrix4<f64>, Vector4<f64>) {
    let mut jtj = Matrix4::zeros();
    let mut jte = Vector4::<f64>::zeros();
    for (w1, w2) in data {
        let c1 = w1.cross(j1);
        let c2 = w2.cross(j2);
        let (l1, l2) = (c1.length().max(1e-9), c2.length().max(1e-9));
        let g1 = c1.cross(*w1) / l1;
        let g2 = c2.cross(*w2) / l2;
        let row = Vector4::new(g1.dot(u1), g1.dot(v1), -g2.dot(u2), -g2.dot(v2));
        let e = l1 - l2;
        jtj += row * row.transpose();
        jte += row * e;
    }
    (jtj, jte)
}

/// The first step that lowers the cost below `cost`, raising the damping `lambda` tenfold after
/// each one that does not (at most 10 tries) and easing it after one that does: the new axes, their
/// cost and the step's size; `None` if no try lowered the cost.
fn damped_step(
    data: &[(DVec3, DVec3)],
    (j1, j2): (DVec3, DVec3),
    ((u1, v1), (u2, v2)): ((DVec3, DVec3), (DVec3, DVec3)),
    (jtj, jte): (&Matrix4<f64>, &Vector4<f64>),
    cost: f64,
    lambda: &mut f64,
) -> Option<(DVec3, DVec3, f64, f64)> {
    for _ in 0..10 {
        let mut a = *jtj;
        for d in 0..4 {
            a[(d, d)] += *lambda * (1.0 + jtj[(d, d)]);
        }
        let Some(chol) = a.cholesky() else {
            *lambda *= 10.0;
            continue;
        };
        let delta = chol.solve(&(-jte));
        let t1 = (j1 + u1 * delta[0] + v1 * delta[1]).normalize();
        let t2 = (j2 + u2 * delta[2] + v2 * delta[3]).normalize();
        let c = constraint_cost(data, t1, t2);
        if c < cost {
            *lambda = (*lambda * 0.3).max(1e-12);
            return Some((t1, t2, c, delta.norm()));
        }
        *lambda *= 10.0;
    }
    None
}

/// Two unit vectors orthogonal to `j` and to each other.
fn tangent_basis(j: DVec3) -> (DVec3, DVec3) {
    let u = j.any_orthonormal_vector();
    (u, j.cross(u))
}
