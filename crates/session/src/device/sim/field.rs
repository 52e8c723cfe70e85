//! The magnetic field the simulated sensors sit in: the Earth's (magnitude and dip) and a
//! ferromagnetic object brought near the hand and taken away. It knows positions and times, never
//! a hand or a scenario.

use glam::DVec3;

/// Earth field magnitude used by the simulator, µT.
pub const EARTH_FIELD_UT: f64 = 49.8;
/// Inclination (dip) of the Earth field below the horizon.
pub const EARTH_DIP_DEG: f64 = 68.0;

/// The Earth field in ENU: horizontal part along +y (magnetic north), pointing down by the dip angle.
pub fn earth_field_enu_ut() -> DVec3 {
    let dip = EARTH_DIP_DEG.to_radians();
    DVec3::new(0.0, EARTH_FIELD_UT * dip.cos(), -EARTH_FIELD_UT * dip.sin())
}

/// A ferromagnetic object brought near the hand and taken away again, modelled as a magnetic dipole.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MagneticDisturbance {
    pub start_s: f64,
    pub end_s: f64,
    /// Closest distance from the wrist, m.
    pub closest_m: f64,
    /// Dipole moment, A·m², in ENU.
    pub moment_a_m2: DVec3,
}

impl MagneticDisturbance {
    /// How close the object comes to the wrist by default, m.
    pub const DEFAULT_CLOSEST_M: f64 = 0.08;

    /// The disturbance of a trial: present during the middle third, closest `closest_m` from the
    /// wrist (default 8 cm; at least 2 cm).
    pub fn for_duration(duration_s: f64, closest_m: Option<f64>) -> MagneticDisturbance {
        MagneticDisturbance {
            start_s: duration_s * 0.4,
            end_s: duration_s * 0.7,
            closest_m: closest_m
                .filter(|d| d.is_finite())
                .unwrap_or(Self::DEFAULT_CLOSEST_M)
                .max(0.02),
            moment_a_m2: DVec3::new(0.06, 0.0, 0.06),
        }
    }

    fn position(&self, t_s: f64, wrist_m: DVec3) -> Option<DVec3> {
        if t_s < self.start_s - 2.0 || t_s > self.end_s + 2.0 {
            return None;
        }
        // Approach over 2 s, stay, leave over 2 s; min-jerk in distance, far away means 0.6 m.
        let far = 0.6;
        let approach = ((t_s - (self.start_s - 2.0)) / 2.0).clamp(0.0, 1.0);
        let leave = ((t_s - self.end_s) / 2.0).clamp(0.0, 1.0);
        let s = |u: f64| u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        let d = far + (self.closest_m - far) * (s(approach) - s(leave));
        Some(wrist_m + DVec3::new(d, 0.0, -0.03))
    }

    /// Field of the dipole at `at_m`, µT.
    pub(super) fn field_ut(&self, t_s: f64, wrist_m: DVec3, at_m: DVec3) -> DVec3 {
        let Some(p) = self.position(t_s, wrist_m) else {
            return DVec3::ZERO;
        };
        let r = at_m - p;
        let d = r.length().max(0.01);
        let rhat = r / d;
        let m = self.moment_a_m2;
        // μ0/4π = 1e-7 T·m/A; result in µT.
        1e-7 * (3.0 * m.dot(rhat) * rhat - m) / (d * d * d) * 1e6
    }
}
