//! Intrinsic z-x'-y'' Euler angles of a relative quaternion (seed paper eqs. 3-5), continuous and finite
//! everywhere, including gimbal lock (β = ±90°).
//!
//! This is deliberately an independent implementation of what `anatomy::quat_from_zxy` composes: the
//! simulator builds orientations with that function and the estimator takes them apart with this one,
//! so an error in either shows up in the tests instead of cancelling out.

use glam::DQuat;

/// (α about z, β about x', γ about y''), radians, for `q = R_z(α) · R_x(β) · R_y(γ)`.
///
/// α = atan2(2(q_z q_w − q_y q_x), q_w² + q_y² − q_x² − q_z²), β = asin(2(q_x q_w + q_y q_z)),
/// γ = atan2(2(q_y q_w − q_x q_z), q_w² − q_y² − q_x² + q_z²). At gimbal lock (|β| = 90°) α and γ are not
/// separately defined; there only their sum (β = +90°) or difference (β = −90°) is, and this function
/// puts all of it into α and returns γ = 0, which keeps α continuous through the singularity.
pub fn zxy_from_quat(q: DQuat) -> [f64; 3] {
    let q = q.normalize();
    let (w, x, y, z) = (q.w, q.x, q.y, q.z);
    let sin_beta = (2.0 * (x * w + y * z)).clamp(-1.0, 1.0);
    let beta = sin_beta.asin();
    let a_num = 2.0 * (z * w - y * x);
    let a_den = w * w + y * y - x * x - z * z;
    let g_num = 2.0 * (y * w - x * z);
    let g_den = w * w - y * y - x * x + z * z;
    // Both atan2 arguments of α (and of γ) vanish together at gimbal lock; use the combined angle there.
    if a_num.hypot(a_den) < 1e-9 || g_num.hypot(g_den) < 1e-9 {
        // R_x(±90°) R_y(γ) = R_z(±γ) R_x(±90°), so R = R_z(α ± γ) R_x(±90°) and for both signs
        // α ± γ = atan2(2(xy + zw), 1 − 2(y² + z²)).
        let combined = (2.0 * (x * y + z * w)).atan2(1.0 - 2.0 * (y * y + z * z));
        return [combined, beta, 0.0];
    }
    [a_num.atan2(a_den), beta, g_num.atan2(g_den)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::quat_from_zxy;

    #[test]
    fn decomposition_inverts_the_composition_across_the_range_of_motion() {
        let mut worst = 0.0f64;
        for a in (-170..=170).step_by(17) {
            for b in (-85..=85).step_by(17) {
                for g in (-170..=170).step_by(34) {
                    let (a, b, g) = (
                        f64::from(a).to_radians(),
                        f64::from(b).to_radians(),
                        f64::from(g).to_radians(),
                    );
                    let got = zxy_from_quat(quat_from_zxy(a, b, g));
                    for (x, y) in got.iter().zip([a, b, g]) {
                        worst = worst.max((x - y).abs());
                    }
                }
            }
        }
        assert!(worst < 1e-9, "worst {worst}");
    }

    #[test]
    fn gimbal_lock_stays_finite_and_reproduces_the_rotation() {
        for b in [90.0f64, -90.0, 89.9999999, -89.9999999] {
            let q = quat_from_zxy(0.4, b.to_radians(), -0.3);
            let [a2, b2, g2] = zxy_from_quat(q);
            assert!(a2.is_finite() && b2.is_finite() && g2.is_finite());
            let back = quat_from_zxy(a2, b2, g2);
            assert!(
                back.angle_between(q) < 1e-6 || (back.dot(q).abs() - 1.0).abs() < 1e-12,
                "β {b}"
            );
        }
    }
}
