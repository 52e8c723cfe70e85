//! Range of motion: per joint, the minimum, maximum and range of flexion and ab/adduction (adduction
//! positive) over a session's angle series (only the instants where the joint was measured), and the change of each range between
//! two sessions. Shared by the PDF report and the app's review screen.

use std::ops::Range;

use crate::derive::angles::AngleSeries;
use handmocap_core::anatomy::{Joint, JointDof, PerJoint};

/// Extremes of one angle over the instants it was measured, degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DofRange {
    pub min_deg: f64,
    pub max_deg: f64,
    /// Session times of the extremes, s.
    pub t_min_s: f64,
    pub t_max_s: f64,
}

impl DofRange {
    /// Range of motion: `max - min`, degrees.
    pub fn range_deg(&self) -> f64 {
        self.max_deg - self.min_deg
    }
}

/// The range of motion of one joint. `None` means not measured, never zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointRom {
    pub joint: Joint,
    pub flexion: Option<DofRange>,
    pub adduction: Option<DofRange>,
    /// Instants with a measurement of this joint, and instants in the window.
    pub measured_instants: usize,
    pub window_instants: usize,
}

impl JointRom {
    pub fn is_measured(&self) -> bool {
        self.flexion.is_some() || self.adduction.is_some()
    }

    /// Share of the window in which the joint was measured, 0..=1.
    pub fn coverage(&self) -> f64 {
        if self.window_instants == 0 {
            0.0
        } else {
            self.measured_instants as f64 / self.window_instants as f64
        }
    }

    pub fn dof(&self, dof: JointDof) -> Option<DofRange> {
        match dof {
            JointDof::Flexion => self.flexion,
            JointDof::Adduction => self.adduction,
            JointDof::Rotation => None,
        }
    }
}

/// Range of motion of every joint over the whole series.
pub fn range_of_motion(series: &AngleSeries) -> PerJoint<JointRom> {
    range_of_motion_in(series, 0..series.angles.len())
}

/// Range of motion of every joint over the instants `window` (indices into the series, clamped to it),
/// e.g. the stretch between two markers.
pub fn range_of_motion_in(series: &AngleSeries, window: Range<usize>) -> PerJoint<JointRom> {
    let n = series.angles.len().min(series.t_s.len());
    let window = window.start.min(n)..window.end.min(n);
    PerJoint::from_fn(|joint| {
        let mut flexion: Option<DofRange> = None;
        let mut adduction: Option<DofRange> = None;
        let mut measured = 0;
        for k in window.clone() {
            let angles = &series.angles[k];
            let t = series.t_s[k];
            let mut any = false;
            for (dof, slot) in [
                (JointDof::Flexion, &mut flexion),
                (JointDof::Adduction, &mut adduction),
            ] {
                if let Some(v) = angles.deg(joint, dof).filter(|v| v.is_finite()) {
                    any = true;
                    extend(slot, v, t);
                }
            }
            measured += usize::from(any);
        }
        JointRom {
            joint,
            flexion,
            adduction,
            measured_instants: measured,
            window_instants: window.len(),
        }
    })
}

fn extend(slot: &mut Option<DofRange>, v: f64, t: f64) {
    match slot {
        None => {
            *slot = Some(DofRange {
                min_deg: v,
                max_deg: v,
                t_min_s: t,
                t_max_s: t,
            })
        }
        Some(r) => {
            if v < r.min_deg {
                r.min_deg = v;
                r.t_min_s = t;
            }
            if v > r.max_deg {
                r.max_deg = v;
                r.t_max_s = t;
            }
        }
    }
}

/// One angle's extremes in an earlier and in this session; `None` where not measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RangeChange {
    pub earlier: Option<DofRange>,
    pub this: Option<DofRange>,
}

impl RangeChange {
    pub fn earlier_deg(&self) -> Option<f64> {
        self.earlier.map(|d| d.range_deg())
    }

    pub fn this_deg(&self) -> Option<f64> {
        self.this.map(|d| d.range_deg())
    }

    /// This session's range minus the earlier one, degrees (positive: the range grew); `None` unless
    /// both were measured.
    pub fn change_deg(&self) -> Option<f64> {
        Some(self.this_deg()? - self.earlier_deg()?)
    }
}

/// Change of a joint's ranges of motion between an earlier session and this one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RomChange {
    pub joint: Joint,
    pub flexion: RangeChange,
    pub adduction: RangeChange,
}

/// Joint-by-joint change from `earlier` to `this` (both from [`range_of_motion`]).
pub fn rom_change(earlier: &PerJoint<JointRom>, this: &PerJoint<JointRom>) -> PerJoint<RomChange> {
    PerJoint::from_fn(|joint| {
        let change = |dof| RangeChange {
            earlier: earlier[joint].dof(dof),
            this: this[joint].dof(dof),
        };
        RomChange {
            joint,
            flexion: change(JointDof::Flexion),
            adduction: change(JointDof::Adduction),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_core::anatomy::{Finger, HandModel, PerSegment};
    use handmocap_core::kinematics::JointAngles;

    /// A series at 10 Hz where index PIP flexion follows `pip` (degrees, `None` = sensor missing) and
    /// index MCP adduction is -5° to 7°; every other joint is unmeasured.
    fn series(pip: &[Option<f64>]) -> AngleSeries {
        let angles = pip
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let mut a = JointAngles {
                    rad: PerJoint::splat(None),
                };
                if let Some(p) = p {
                    a.rad[Joint::Pip(Finger::Index)] = Some([p.to_radians(), 0.01, 0.0]);
                }
                let abd = -5.0 + 12.0 * (k as f64 / (pip.len() - 1) as f64);
                a.rad[Joint::Mcp(Finger::Index)] = Some([0.2, abd.to_radians(), 0.0]);
                a
            })
            .collect();
        AngleSeries {
            rate_hz: 10.0,
            t_s: (0..pip.len()).map(|k| k as f64 / 10.0).collect(),
            angles,
            world_from_segment: vec![PerSegment::splat(None); pip.len()],
            mounting: None,
            heading: Vec::new(),
            damage: None,
            magnetometer: crate::derive::angles::MagnetometerUse::Used,
            model: HandModel::average().unwrap(),
        }
    }

    #[test]
    fn extremes_are_taken_over_measured_instants_only() {
        let s = series(&[
            Some(3.0),
            Some(40.0),
            None,
            Some(92.5),
            None,
            Some(-4.0),
            Some(10.0),
        ]);
        let rom = range_of_motion(&s);
        assert_eq!(rom.values().len(), Joint::COUNT);
        let pip = rom[Joint::Pip(Finger::Index)];
        let f = pip.flexion.unwrap();
        assert!((f.min_deg + 4.0).abs() < 1e-9 && (f.max_deg - 92.5).abs() < 1e-9);
        assert!((f.range_deg() - 96.5).abs() < 1e-9);
        assert!((f.t_max_s - 0.3).abs() < 1e-9 && (f.t_min_s - 0.5).abs() < 1e-9);
        assert_eq!((pip.measured_instants, pip.window_instants), (5, 7));
        let mcp = rom[Joint::Mcp(Finger::Index)].adduction.unwrap();
        assert!((mcp.min_deg + 5.0).abs() < 1e-9 && (mcp.max_deg - 7.0).abs() < 1e-9);
    }

    #[test]
    fn unmeasured_joints_have_no_range_rather_than_zero() {
        let rom = range_of_motion(&series(&[Some(1.0), Some(2.0)]));
        let ring = rom[Joint::Dip(Finger::Ring)];
        assert!(!ring.is_measured());
        assert_eq!((ring.flexion, ring.adduction), (None, None));
        assert_eq!(ring.coverage(), 0.0);
        // A joint never measured inside the window is unmeasured there, even if measured elsewhere.
        let s = series(&[None, None, Some(50.0), Some(60.0)]);
        let early = range_of_motion_in(&s, 0..2);
        assert!(!early[Joint::Pip(Finger::Index)].is_measured());
        let late = range_of_motion_in(&s, 2..100);
        let f = late[Joint::Pip(Finger::Index)].flexion.unwrap();
        assert!((f.range_deg() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn change_is_this_range_minus_the_earlier_one_and_needs_both() {
        let earlier = range_of_motion(&series(&[Some(0.0), Some(55.0)]));
        let this = range_of_motion(&series(&[Some(0.0), Some(95.0), None]));
        let ch = rom_change(&earlier, &this);
        let pip = ch[Joint::Pip(Finger::Index)];
        assert!((pip.flexion.change_deg().unwrap() - 40.0).abs() < 1e-9);
        assert_eq!(pip.flexion.earlier_deg().map(f64::round), Some(55.0));
        let ring = ch[Joint::Mcp(Finger::Ring)];
        assert_eq!(ring.flexion.change_deg(), None);
        let only_now = RangeChange {
            earlier: None,
            this: this[Joint::Pip(Finger::Index)].flexion,
        };
        assert_eq!(only_now.this_deg().map(f64::round), Some(95.0));
        assert_eq!(only_now.change_deg(), None);
    }
}
