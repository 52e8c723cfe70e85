//! Movements as people make them, laid over the smooth `mixed` motion: a pace that speeds up and
//! slows down, and now and then a fast move: a fist closed in a fraction of a second (peak rates
//! near the gyroscope's ±2000 °/s range: a minimum-jerk stroke peaks at 1.875 times its mean rate),
//! a burst of index-finger tapping, or the hand set down on the table, stopped within milliseconds
//! (several g). Each move blends in from the motion under way and back out, so the pose stays
//! smooth (C2) except at the table's contact, which is C1 like a real impact.

use glam::{DQuat, DVec3};
use rand::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::realism::RealismParams;
use super::trajectory::{fist_angles, min_jerk, ramp};
use handmocap_core::anatomy::{Finger, Joint, PerJoint};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MoveKind {
    Fist,
    Tap,
    SetDown,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FastMove {
    pub kind: MoveKind,
    /// Scenario time the move begins blending in, s.
    pub start_s: f64,
}

/// How long blending in and out takes, s.
const BLEND_S: f64 = 0.5;
/// Tapping lasts this long, s.
const TAP_S: f64 = 2.0;
/// The descent of a set-down reaches its speed within this time, s.
const SET_DOWN_ACCEL_S: f64 = 0.15;

/// The fast moves and the pace of one recording.
#[derive(Clone, Debug, PartialEq)]
pub struct FastMoves {
    moves: Vec<FastMove>,
    pace_spread: f64,
    pace_hz: f64,
    pace_phase: f64,
    fist_close_s: f64,
    tap_hz: f64,
    tap_rad: f64,
    set_down_m_s: f64,
    set_down_stop_s: f64,
}

impl FastMoves {
    /// Moves for a recording of `duration_s` whose motion starts after `lead_in_s`.
    pub fn draw(
        p: &RealismParams,
        lead_in_s: f64,
        duration_s: f64,
        rng: &mut Xoshiro256PlusPlus,
    ) -> FastMoves {
        let mut out = FastMoves {
            moves: Vec::new(),
            pace_spread: p.pace_spread,
            pace_hz: rng.random_range(0.03..0.06),
            pace_phase: rng.random_range(0.0..std::f64::consts::TAU),
            fist_close_s: p.fast_fist_close_s,
            tap_hz: p.tap_hz,
            tap_rad: p.tap_deg.to_radians(),
            set_down_m_s: p.set_down_m_s,
            set_down_stop_s: p.set_down_stop_s,
        };
        if let Some(every) = p.fast_every_s {
            let kinds = [MoveKind::Fist, MoveKind::Tap, MoveKind::SetDown];
            let mut k = rng.random_range(0..kinds.len());
            let mut t = lead_in_s + 5.0 + rng.random_range(0.0..every);
            loop {
                let kind = kinds[k % kinds.len()];
                if t + out.duration_s(kind) > duration_s - 2.0 {
                    break;
                }
                out.moves.push(FastMove { kind, start_s: t });
                t += out.duration_s(kind) + every * rng.random_range(0.7..1.3);
                k += 1;
            }
        }
        out
    }

    pub fn moves(&self) -> &[FastMove] {
        &self.moves
    }

    fn duration_s(&self, kind: MoveKind) -> f64 {
        match kind {
            MoveKind::Fist => 2.0 * BLEND_S + 2.5 * self.fist_close_s + 0.7,
            MoveKind::Tap => 2.0 * BLEND_S + TAP_S,
            MoveKind::SetDown => 2.0 * BLEND_S + 0.2 + self.descent_s() + 0.5,
        }
    }

    /// Scripted time at real time `t_s`: the pace runs `1 ± pace_spread` as fast, slowly varying,
    /// from `from_s` on.
    pub fn warp(&self, t_s: f64, from_s: f64) -> f64 {
        if self.pace_spread == 0.0 || t_s <= from_s {
            return t_s;
        }
        let w = std::f64::consts::TAU * self.pace_hz;
        let u = t_s - from_s;
        t_s + self.pace_spread / w * ((w * u + self.pace_phase).sin() - self.pace_phase.sin())
    }

    /// The lift before a set-down, m: high enough to reach the contact speed.
    fn lift_m(&self) -> f64 {
        let v = self.set_down_m_s;
        (0.04f64).max(v * (SET_DOWN_ACCEL_S + self.set_down_stop_s) + 0.01)
    }

    fn descent_s(&self) -> f64 {
        let v = self.set_down_m_s;
        if v <= 0.0 {
            return 0.0;
        }
        let constant_m =
            self.lift_m() - v * SET_DOWN_ACCEL_S / 2.0 - v * self.set_down_stop_s / 2.0;
        SET_DOWN_ACCEL_S + constant_m / v + self.set_down_stop_s
    }

    /// Height above the table during a set-down, `u` s after the lift ended.
    fn set_down_height_m(&self, u: f64) -> f64 {
        let (v, h, ta, stop) = (
            self.set_down_m_s,
            self.lift_m(),
            SET_DOWN_ACCEL_S,
            self.set_down_stop_s,
        );
        if v <= 0.0 {
            return 0.0;
        }
        let constant_s = self.descent_s() - ta - stop;
        if u < ta {
            let x = u / ta;
            // ∫ min-jerk: the speed ramps up smoothly.
            return h - v * ta * (2.5 * x.powi(4) - 3.0 * x.powi(5) + x.powi(6));
        }
        if u < ta + constant_s {
            return h - v * ta / 2.0 - v * (u - ta);
        }
        let s = (u - ta - constant_s).min(stop);
        let left = v * stop / 2.0;
        // Speed falls from v to 0 as (1 + cos)/2 over `stop`: the contact's deceleration.
        (left
            - v / 2.0 * (s + stop / std::f64::consts::PI * (std::f64::consts::PI * s / stop).sin()))
        .max(0.0)
    }

    /// Lays the move under way at `t_s` (if any) over the pose: finger angles, the forearm's
    /// orientation (`rest`: palm down on the table) and the wrist's position.
    pub fn apply(
        &self,
        t_s: f64,
        angles: &mut PerJoint<[f64; 3]>,
        world_from_forearm: &mut DQuat,
        wrist_m: &mut DVec3,
        rest: DQuat,
    ) {
        let Some(m) = self
            .moves
            .iter()
            .find(|m| (m.start_s..m.start_s + self.duration_s(m.kind)).contains(&t_s))
        else {
            return;
        };
        let tau = t_s - m.start_s;
        let end = self.duration_s(m.kind);
        let w = ramp(tau, 0.0, BLEND_S, 0.0, 1.0) - ramp(tau, end - BLEND_S, BLEND_S, 0.0, 1.0);
        let mut target = PerJoint::splat([0.0; 3]);
        match m.kind {
            MoveKind::Fist => {
                let c = self.fist_close_s;
                let u = tau - BLEND_S;
                let closed = ramp(u, 0.0, c, 0.0, 1.0) - ramp(u, c + 0.4, 1.5 * c, 0.0, 1.0);
                fist_angles(closed, &mut target);
                target[Joint::Wrist] = angles[Joint::Wrist];
            }
            MoveKind::Tap => {
                let u = (tau - BLEND_S).clamp(0.0, TAP_S);
                let on = ramp(u, 0.0, 0.2, 0.0, 1.0) - ramp(u, TAP_S - 0.2, 0.2, 0.0, 1.0);
                let phase = std::f64::consts::TAU * self.tap_hz * u;
                for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
                    target[Joint::Mcp(f)][0] = 15f64.to_radians();
                    target[Joint::Pip(f)][0] = 20f64.to_radians();
                    target[Joint::Dip(f)][0] = 10f64.to_radians();
                }
                target[Joint::Mcp(Finger::Index)][0] +=
                    on * self.tap_rad * 0.5 * (1.0 - phase.cos());
                target[Joint::Wrist] = angles[Joint::Wrist];
            }
            MoveKind::SetDown => {
                *world_from_forearm = world_from_forearm.slerp(rest, w);
                let u = tau - BLEND_S - 0.2;
                let z = if u < 0.0 {
                    self.lift_m() * min_jerk(tau / BLEND_S)
                } else {
                    self.set_down_height_m(u)
                };
                // The mixed motion's own position fades out: the table is where the wrist rests.
                let rest_m = DVec3::new(0.0, 0.0, 0.9);
                *wrist_m = rest_m + (*wrist_m - rest_m) * (1.0 - w) + DVec3::new(0.0, 0.0, z * w);
            }
        }
        for j in Joint::all() {
            for d in 0..3 {
                angles[j][d] = (1.0 - w) * angles[j][d] + w * target[j][d];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::sim::realism::Realism;
    use rand::SeedableRng;

    #[test]
    fn typical_moves_come_every_few_seconds_and_the_pace_varies() {
        let p = Realism::Typical.params();
        let m = FastMoves::draw(&p, 3.0, 60.0, &mut Xoshiro256PlusPlus::seed_from_u64(5));
        assert!(m.moves().len() >= 3, "{:?}", m.moves());
        let kinds: Vec<_> = m.moves().iter().map(|m| m.kind).collect();
        for k in [MoveKind::Fist, MoveKind::Tap, MoveKind::SetDown] {
            assert!(kinds.contains(&k));
        }
        // Local pace: between 0.85 and 1.15 of the script's, and both ends are reached.
        let rates: Vec<f64> = (30..600)
            .map(|k| {
                let t = k as f64 * 0.1;
                (m.warp(t + 1e-3, 3.0) - m.warp(t, 3.0)) / 1e-3
            })
            .collect();
        let (lo, hi) = rates
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), r| (a.min(*r), b.max(*r)));
        assert!(lo >= 0.849 && hi <= 1.151 && hi - lo > 0.2, "{lo} {hi}");
        let none = FastMoves::draw(
            &Realism::Ideal.params(),
            3.0,
            60.0,
            &mut Xoshiro256PlusPlus::seed_from_u64(5),
        );
        assert!(none.moves().is_empty() && none.warp(30.0, 3.0) == 30.0);
    }

    /// The set-down reaches the table at its contact speed and stops within its stopping time: a
    /// peak deceleration of `v·π/(2·stop)`, 39 m/s² (4 g) at `typical`.
    #[test]
    fn the_hand_set_down_hits_the_table_at_several_g() {
        let p = Realism::Typical.params();
        let m = FastMoves::draw(&p, 3.0, 60.0, &mut Xoshiro256PlusPlus::seed_from_u64(1));
        let h = 1e-4;
        let mut peak: f64 = 0.0;
        let mut speed: f64 = 0.0;
        let mut u = 0.0;
        while u < m.descent_s() + 0.1 {
            let z = |u: f64| m.set_down_height_m(u);
            let acc = (z(u + h) - 2.0 * z(u) + z((u - h).max(0.0))) / (h * h);
            peak = peak.max(acc);
            speed = speed.max((z(u) - z(u + h)) / h);
            u += h;
        }
        assert!((speed - 0.3).abs() < 0.01, "speed {speed}");
        let want = 0.3 * std::f64::consts::PI / (2.0 * 0.012);
        assert!(
            (peak - want).abs() < 0.05 * want,
            "peak {peak} m/s², want {want}"
        );
        assert!(m.set_down_height_m(m.descent_s() + 0.1).abs() < 1e-12);
        assert!((m.set_down_height_m(0.0) - m.lift_m()).abs() < 1e-12);
    }
}
