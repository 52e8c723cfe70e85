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
        match self.position(t_s, wrist_m) {
            Some(p) => dipole_field_ut(p, self.moment_a_m2, at_m),
            None => DVec3::ZERO,
        }
    }
}

/// Steel in the room (a table frame, a bed frame) magnetised by the Earth's field: a few magnetic
/// dipoles below and beside the hand's workspace, so the field changes by microtesla and degrees
/// as the hand moves, with no magnet brought near. Drawn per seed; none at the `ideal` level.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct RoomField {
    /// (position in ENU, m; moment, A·m²).
    dipoles: Vec<(DVec3, DVec3)>,
}

impl RoomField {
    /// Where the hand works: the simulated wrist's rest position.
    const WORKSPACE_M: DVec3 = DVec3::new(0.0, 0.0, 0.9);

    /// A frame of `spread_ut` (the field's deviation at the workspace centre, µT): three dipoles
    /// 25–40 cm below the workspace and up to 40 cm to the side, magnetised mostly along the
    /// Earth's field.
    pub fn steel_frame(spread_ut: f64, rng: &mut impl rand::Rng) -> RoomField {
        if spread_ut <= 0.0 {
            return RoomField::default();
        }
        let earth = earth_field_enu_ut().normalize();
        let mut dipoles: Vec<(DVec3, DVec3)> = (0..3)
            .map(|_| {
                let at = Self::WORKSPACE_M
                    + DVec3::new(
                        rng.random_range(-0.4..0.4),
                        rng.random_range(-0.4..0.4),
                        -rng.random_range(0.25..0.4),
                    );
                let remanent = DVec3::new(
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                    rng.random_range(-0.5..0.5),
                );
                (at, (earth + remanent).normalize_or(earth))
            })
            .collect();
        // Scale the moments so each adds spread/√3 at the workspace centre.
        for (at, m) in &mut dipoles {
            let unit = dipole_field_ut(*at, *m, Self::WORKSPACE_M).length();
            if unit > 0.0 {
                *m *= spread_ut / 3f64.sqrt() / unit;
            }
        }
        RoomField { dipoles }
    }

    /// The same room seen in the mirror across the east-west plane (x → −x), where a left hand
    /// plays a right hand's motion: positions and moments mirrored as the field's vectors are.
    pub fn mirrored(mut self) -> RoomField {
        for (p, m) in &mut self.dipoles {
            p.x = -p.x;
            m.x = -m.x;
        }
        self
    }

    /// The steel's field at `at_m`, µT.
    pub fn field_ut(&self, at_m: DVec3) -> DVec3 {
        self.dipoles
            .iter()
            .map(|(p, m)| dipole_field_ut(*p, *m, at_m))
            .sum()
    }
}

/// Field of a dipole of moment `m` (A·m²) at `p`, seen at `at` (m), µT.
fn dipole_field_ut(p: DVec3, m: DVec3, at: DVec3) -> DVec3 {
    let r = at - p;
    let d = r.length().max(0.01);
    let rhat = r / d;
    // μ0/4π = 1e-7 T·m/A; result in µT.
    1e-7 * (3.0 * m.dot(rhat) * rhat - m) / (d * d * d) * 1e6
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A typical steel frame changes the field by microtesla and degrees over the 20 cm the wrist
    /// moves in the mixed motion, as the documented 1.5 µT says.
    #[test]
    fn a_steel_frame_makes_the_field_vary_across_the_workspace() {
        let mut spreads = Vec::new();
        let mut angles = Vec::new();
        for seed in 0..20 {
            let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
            let room = RoomField::steel_frame(1.5, &mut rng);
            let earth = earth_field_enu_ut();
            let centre = earth + room.field_ut(RoomField::WORKSPACE_M);
            assert!(((centre - earth).length() - 1.5).abs() < 1.5);
            let mut worst: f64 = 0.0;
            let mut worst_deg: f64 = 0.0;
            for dx in [-0.1, 0.1] {
                for dz in [-0.06, 0.06] {
                    let at = RoomField::WORKSPACE_M + DVec3::new(dx, 0.05, dz);
                    let b = earth + room.field_ut(at);
                    worst = worst.max((b - centre).length());
                    worst_deg = worst_deg.max(b.angle_between(centre).to_degrees());
                }
            }
            spreads.push(worst);
            angles.push(worst_deg);
        }
        spreads.sort_by(f64::total_cmp);
        angles.sort_by(f64::total_cmp);
        let (s, a) = (spreads[10], angles[10]);
        assert!((0.5..5.0).contains(&s), "median change {s} µT");
        assert!((0.5..6.0).contains(&a), "median turn {a}°");
        assert!(
            RoomField::steel_frame(0.0, &mut rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(0))
                .field_ut(DVec3::ZERO)
                == DVec3::ZERO
        );
    }
}
