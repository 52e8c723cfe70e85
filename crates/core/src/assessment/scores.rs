//! The clinical scores of a joint-angle series: range of motion per joint with its extension deficit
//! or hyperextension in words, TAM/TPM per finger (ASSH) with its percentage of normal and its grade,
//! the individuation index of an isolated-finger task (Lang & Schieber 2004) and the thumb-tip to
//! fingertip distance. Sources and choices: docs/ASSESSMENT.md.

use serde::Serialize;

use crate::anatomy::{Finger, HandPositions, Joint};

/// Where the normal values come from (shown in the report and the JSON).
pub const NORMAL_SOURCE: &str = "AAOS normal active range of motion (American Academy of Orthopaedic Surgeons, Joint Motion: \
     Method of Measuring and Recording, 1965)";

/// Normal active flexion of a joint in degrees (AAOS), where the table gives one.
pub fn normal_flexion_deg(joint: Joint) -> Option<f64> {
    match joint {
        Joint::Mcp(_) => Some(90.0),
        Joint::Pip(_) => Some(100.0),
        Joint::Dip(_) => Some(90.0),
        Joint::ThumbMcp => Some(50.0),
        Joint::ThumbIp => Some(80.0),
        Joint::Wrist => Some(80.0),
        Joint::ThumbCmc => None,
    }
}

/// The joints whose flexion makes up a finger's TAM: MCP, PIP, DIP; for the thumb MCP and IP.
pub fn tam_joints(finger: Finger) -> Vec<Joint> {
    match finger {
        Finger::Thumb => vec![Joint::ThumbMcp, Joint::ThumbIp],
        f => f.joints().to_vec(),
    }
}

/// Normal TAM of a finger: the sum of its joints' normal flexion (fingers 280°, thumb 130°).
pub fn normal_tam_deg(finger: Finger) -> f64 {
    tam_joints(finger)
        .into_iter()
        .filter_map(normal_flexion_deg)
        .sum()
}

/// Fraction of samples cut at each end of a joint's range (0.5 %), so a single noisy sample does not
/// make the range; a held pose lasts far longer.
pub const ROM_TRIM: f64 = 0.005;

/// The range of motion of one joint's flexion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct JointRom {
    pub flexion_min_deg: f64,
    pub flexion_max_deg: f64,
    pub range_deg: f64,
    /// How far short of 0° (straight) the joint stays: `max(0, min)`.
    pub extension_deficit_deg: f64,
    /// How far past 0° it extends: `max(0, −min)`.
    pub hyperextension_deg: f64,
}

impl JointRom {
    /// The extension of `joint` in words, as clinicians write it ("lacks 20° of extension", "10°
    /// hyperextension"; for the wrist, whose normal range goes past straight, "65° extension").
    pub fn extension_words(&self, joint: Joint) -> String {
        if self.extension_deficit_deg >= 0.5 {
            format!("lacks {:.0}° of extension", self.extension_deficit_deg)
        } else if self.hyperextension_deg >= 0.5 && extends_past_straight(joint) {
            format!("{:.0}° extension", self.hyperextension_deg)
        } else if self.hyperextension_deg >= 0.5 {
            format!("{:.0}° hyperextension", self.hyperextension_deg)
        } else {
            "extends fully".to_owned()
        }
    }
}

/// Whether moving past straight is the joint's own normal motion, called extension: the wrist (AAOS
/// extension 70°). The finger and thumb joints' AAOS ranges start at 0°, so past straight they
/// hyperextend (the MCP's up to about 45° included, as the AAOS names it).
pub fn extends_past_straight(joint: Joint) -> bool {
    matches!(joint, Joint::Wrist)
}

/// The range of motion of a joint from its flexion values in degrees (trimmed by [`ROM_TRIM`]);
/// `None` without values.
pub fn joint_rom(values_deg: impl IntoIterator<Item = f64>) -> Option<JointRom> {
    let mut v: Vec<f64> = values_deg.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let cut = ((v.len() as f64) * ROM_TRIM).floor() as usize;
    let min = v[cut.min(v.len() - 1)];
    let max = v[v.len() - 1 - cut.min(v.len() - 1)];
    Some(JointRom {
        flexion_min_deg: min,
        flexion_max_deg: max,
        range_deg: max - min,
        extension_deficit_deg: min.max(0.0),
        hyperextension_deg: (-min).max(0.0),
    })
}

/// Total active (or passive) motion of a finger (ASSH): the sum of its joints' flexion minus the sum
/// of their extension deficits. Hyperextension is not added (the arc is counted from straight).
/// `None` when a joint of the finger has no range.
pub fn tam(finger: Finger, rom: impl Fn(Joint) -> Option<JointRom>) -> Option<f64> {
    let mut sum = 0.0;
    for j in tam_joints(finger) {
        let r = rom(j)?;
        sum += r.flexion_max_deg.max(0.0) - r.extension_deficit_deg;
    }
    Some(sum)
}

/// The ASSH grade of a TAM as a percentage of normal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Grade {
    Excellent,
    Good,
    Fair,
    Poor,
}

impl Grade {
    pub fn name(self) -> &'static str {
        match self {
            Grade::Excellent => "excellent",
            Grade::Good => "good",
            Grade::Fair => "fair",
            Grade::Poor => "poor",
        }
    }
}

/// Excellent: normal (≥ 95 %, normal within the system's measurement error); good: above 75 %; fair:
/// above 50 %; poor: 50 % or less.
pub fn grade(percent_of_normal: f64) -> Grade {
    if percent_of_normal >= 95.0 {
        Grade::Excellent
    } else if percent_of_normal > 75.0 {
        Grade::Good
    } else if percent_of_normal > 50.0 {
        Grade::Fair
    } else {
        Grade::Poor
    }
}

/// A finger's scores.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct FingerScores {
    pub tam_deg: Option<f64>,
    pub tam_percent: Option<f64>,
    pub grade: Option<Grade>,
    pub individuation: Option<f64>,
}

/// A finger's excursion: the sum of its TAM joints' flexion (thumb: CMC, MCP and IP), degrees.
pub fn excursion_joints(finger: Finger) -> [Joint; 3] {
    finger.joints()
}

/// Individuation index of the instructed finger (Lang & Schieber 2004): each other finger's
/// excursion, normalised by its full range, is regressed on the instructed finger's normalised
/// excursion over the task; `1 − Σ|slope| / (n − 1)` over the n fingers. 1: the others stay still;
/// 0: they move as much as the instructed one. `others` are (finger, excursion series, full range);
/// `instructed` the instructed finger's series and range. `None` if the instructed finger hardly
/// moved or no other finger was measured.
pub fn individuation(instructed: (&[f64], f64), others: &[(&[f64], f64)]) -> Option<f64> {
    let (xj, rj) = instructed;
    if others.is_empty() || rj <= 1e-6 {
        return None;
    }
    let x: Vec<f64> = xj.iter().map(|v| v / rj).collect();
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    // The instructed finger must move through a fifth of its range for a slope to mean anything.
    let span = x.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - x.iter().copied().fold(f64::INFINITY, f64::min);
    if span < 0.2 || sxx <= 0.0 {
        return None;
    }
    let mut sum = 0.0;
    for (yi, ri) in others {
        if yi.len() != x.len() || *ri <= 1e-6 {
            return None;
        }
        let y: Vec<f64> = yi.iter().map(|v| v / ri).collect();
        let my = y.iter().sum::<f64>() / n;
        let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - mx) * (b - my)).sum();
        sum += (sxy / sxx).abs();
    }
    Some(1.0 - sum / others.len() as f64)
}

/// Distance from the thumb tip to a fingertip, mm.
pub fn tip_distance_mm(p: &HandPositions, finger: Finger) -> f64 {
    (p.digit_points_m[Finger::Thumb.index()][3] - p.digit_points_m[finger.index()][3]).length()
        * 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A normal wrist extension is extension, not hyperextension; past straight a finger joint
    /// hyperextends, the MCP included.
    #[test]
    fn the_wrist_extends_where_a_finger_joint_hyperextends() {
        let wrist = joint_rom([-65.0, 0.0, 75.0]).unwrap();
        assert_eq!(wrist.extension_words(Joint::Wrist), "65° extension");
        assert_eq!(
            wrist.extension_words(Joint::Mcp(Finger::Index)),
            "65° hyperextension"
        );
        let bent = joint_rom([15.0, 60.0]).unwrap();
        assert_eq!(bent.extension_words(Joint::Wrist), "lacks 15° of extension");
    }

    #[test]
    fn rom_words_tam_and_grade() {
        let r = joint_rom((0..=100).map(|k| 20.0 + 0.6 * f64::from(k))).unwrap();
        assert!((r.extension_deficit_deg - 20.0).abs() < 1.0);
        assert_eq!(
            r.extension_words(Joint::Pip(Finger::Index)),
            "lacks 20° of extension"
        );
        let h = joint_rom([-10.0, 45.0, 90.0]).unwrap();
        assert_eq!(
            h.extension_words(Joint::Pip(Finger::Index)),
            "10° hyperextension"
        );
        assert_eq!(normal_tam_deg(Finger::Index), 280.0);
        assert_eq!(normal_tam_deg(Finger::Thumb), 130.0);
        // 80° flexion with 20° deficit counts 60°; hyperextension is not added.
        let t = tam(Finger::Index, |j| match j {
            Joint::Mcp(_) => joint_rom([-10.0, 90.0]),
            Joint::Pip(_) => joint_rom([20.0, 80.0]),
            _ => joint_rom([0.0, 70.0]),
        })
        .unwrap();
        assert!((t - (90.0 + 60.0 + 70.0)).abs() < 1e-9, "{t}");
        assert_eq!(grade(100.0), Grade::Excellent);
        assert_eq!(grade(80.0), Grade::Good);
        assert_eq!(grade(60.0), Grade::Fair);
        assert_eq!(grade(50.0), Grade::Poor);
    }

    #[test]
    fn individuation_is_one_minus_the_mean_coupling() {
        let x: Vec<f64> = (0..200).map(|k| 200.0 * (f64::from(k) / 200.0)).collect();
        let half: Vec<f64> = x.iter().map(|v| 0.5 * v * 150.0 / 200.0).collect();
        let still = vec![3.0; 200];
        let i = individuation((&x, 200.0), &[(&half, 150.0), (&still, 150.0)]).unwrap();
        assert!((i - 0.75).abs() < 1e-9, "{i}");
        assert!(individuation((&still, 200.0), &[(&half, 150.0)]).is_none());
    }
}
