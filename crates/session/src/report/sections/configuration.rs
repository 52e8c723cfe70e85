//! The Configuration section: sensors, sampling, how the joint angles were made and calibrated, and
//! where the heading confidence was low. It words the derivation; it never derives.

use crate::derive::reprocess::ReprocessMode;
use crate::recording::SessionMeta;
use crate::report::Report;
use crate::report::flow::Flow;
use crate::report::pdf::Rgb;
use handmocap_core::anatomy::{Finger, Joint};

pub(super) fn configuration_section(flow: &mut Flow, report: &Report) {
    let s = &report.session;
    let meta = s.meta();
    flow.heading("Configuration", 40.0);
    flow.key_value("Sensors", &sensors(meta).join("; "), Rgb::TEXT);
    let sampling = sampling(meta);
    if !sampling.is_empty() {
        flow.key_value("Sampling", &sampling.join("; "), Rgb::TEXT);
    }
    let o = &report.options;
    let estimator = match o.mode {
        ReprocessMode::Offline => "offline estimator (whole recording, forward and backward)",
        ReprocessMode::Online => "live filter replayed (as shown while recording)",
    };
    let corrections = match (&o.kinematics.mounting, o.kinematics.heading_constraints) {
        (Some(_), true) => "mounting calibration and joint heading constraints",
        (Some(_), false) => "mounting calibration",
        (None, true) => "joint heading constraints, nominal mounting",
        (None, false) => "nominal mounting, no corrections",
    };
    flow.key_value(
        "Joint angles",
        &format!(
            "{estimator}; {corrections}; {:.0} Hz",
            s.input.series.rate_hz
        ),
        Rgb::TEXT,
    );
    let rate = s.input.series.rate_hz;
    let calibration = match &s.input.series.mounting {
        None => "not calibrated (nominal sensor mounting)".to_owned(),
        Some(m) => {
            let reference = match &m.reference {
                Some(r) => format!(
                    "reference pose (hand flat, all angles 0) {:.1}-{:.1} s",
                    r.start as f64 / rate,
                    r.end as f64 / rate
                ),
                None => "no reference pose found: flexion offsets are not calibrated".to_owned(),
            };
            let used = m.hinge_fits.iter().filter(|f| f.used).count();
            format!(
                "{reference}; hinge axes estimated for {used} of {} hinge joints",
                m.hinge_fits.len()
            )
        }
    };
    let colour = match &s.input.series.mounting {
        Some(m) if m.reference.is_none() => Rgb::WARN,
        _ => Rgb::TEXT,
    };
    flow.key_value("Calibration", &calibration, colour);
    if o.kinematics.heading_constraints {
        let (text, colour) = heading_note(&s.input.series);
        flow.key_value("Heading", &text, colour);
    }
}

/// The report's note on the joints' heading confidence: where it was low for a second or more.
fn heading_note(series: &crate::derive::angles::AngleSeries) -> (String, Rgb) {
    const SHOWN: usize = 6;
    let stretches = crate::derive::angles::low_heading_stretches(series, 1.0);
    if stretches.is_empty() {
        return (
            "anchored throughout (magnetometers where the field was the Earth's, joint constraints)"
                .to_owned(),
            Rgb::TEXT,
        );
    }
    // Overlapping stretches of different joints are one episode (one magnet, one table).
    let mut sorted = stretches.clone();
    sorted.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut episodes: Vec<(f64, f64, Vec<Joint>)> = Vec::new();
    for (j, a, b) in sorted {
        match episodes.last_mut() {
            Some(e) if a <= e.1 => {
                e.1 = e.1.max(b);
                if !e.2.contains(&j) {
                    e.2.push(j);
                }
            }
            _ => episodes.push((a, b, vec![j])),
        }
    }
    let measured = Joint::all()
        .filter(|j| series.angles.iter().any(|a| a.get(*j).is_some()))
        .count();
    let mut parts: Vec<String> = episodes
        .iter()
        .take(SHOWN)
        .map(|(a, b, joints)| {
            let which = if joints.len() >= measured {
                "all measured joints".to_owned()
            } else {
                let mut joints = joints.clone();
                joints.sort_by_key(|j| Joint::all().position(|k| k == *j));
                joints
                    .iter()
                    .map(|j| handmocap_core::kinematics::attachment::joint_words(*j))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            format!("{a:.1}-{b:.1} s ({which})")
        })
        .collect();
    if episodes.len() > SHOWN {
        parts.push(format!("and {} more", episodes.len() - SHOWN));
    }
    (
        format!(
            "low confidence (magnetic field disturbed, heading held by gyroscopes and constraints; \
             ab/adduction less certain): {}",
            parts.join("; ")
        ),
        Rgb::WARN,
    )
}

/// The units that were connected, by where they sit.
fn sensors(meta: &SessionMeta) -> Vec<String> {
    let mut out = Vec::new();
    let mut without_strip = Vec::new();
    // Slot codes: 0..=4 the strip ports, 5 the base unit, 6 the forearm sensor.
    for u in &meta.units {
        let code = u.slot.code();
        let finger = meta.strip_fingers.get(usize::from(code)).copied().flatten();
        match (code, u.present) {
            (0..=4, true) => out.push(format!(
                "{} strip on port {} (ID {:08X})",
                finger.map_or("unassigned", Finger::name),
                code + 1,
                u.unit_id
            )),
            (0..=4, false) => without_strip.push(format!("{}", code + 1)),
            (5, true) => out.push(format!(
                "base unit on the back of the hand (ID {:08X})",
                u.unit_id
            )),
            (6, true) => out.push(format!("forearm sensor (ID {:08X})", u.unit_id)),
            (6, false) => out.push("no forearm sensor (wrist not measured)".to_owned()),
            _ => {}
        }
    }
    if meta.units.is_empty() {
        for (port, finger) in meta.strip_fingers.iter().enumerate() {
            if let Some(f) = finger {
                out.push(format!("{} strip on port {}", f.name(), port + 1));
            }
        }
    }
    if !without_strip.is_empty() {
        out.push(format!("no strip on port {}", without_strip.join(", ")));
    }
    out
}

/// Sampling settings of the IMUs of connected units, identical settings counted together.
fn sampling(meta: &SessionMeta) -> Vec<String> {
    let mut groups: Vec<(String, usize)> = Vec::new();
    for u in meta.units.iter().filter(|u| u.present) {
        for imu in u.slot.imus() {
            let c = meta.config_of(imu);
            let text = if c.enabled {
                format!(
                    "{:.0} Hz, accelerometer ±{:.0} g, gyroscope ±{:.0} °/s, low-pass {:.0} Hz",
                    c.rate_hz(),
                    c.acc_range.full_scale_g(),
                    c.gyr_range.full_scale_dps(),
                    c.dlpf.gyr_bandwidth_hz()
                )
            } else {
                "disabled".to_owned()
            };
            match groups.iter_mut().find(|(t, _)| *t == text) {
                Some((_, n)) => *n += 1,
                None => groups.push((text, 1)),
            }
        }
    }
    groups
        .into_iter()
        .map(|(t, n)| format!("{n} IMU{}: {t}", if n == 1 { "" } else { "s" }))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_heading_note_merges_joints_low_at_the_same_time_into_one_episode() {
        use crate::derive::angles::AngleSeries;
        use handmocap_core::anatomy::{HandModel, PerJoint, PerSegment};
        use handmocap_core::kinematics::{HeadingConfidence, JointAngles};
        let n = 600;
        let t_s: Vec<f64> = (0..n).map(|k| k as f64 / 10.0).collect();
        let (index, ring) = (Joint::Mcp(Finger::Index), Joint::Mcp(Finger::Ring));
        let mut rad = PerJoint::splat(None);
        for j in [index, ring, Joint::Wrist] {
            rad[j] = Some([0.0; 3]);
        }
        let heading = t_s
            .iter()
            .map(|t| {
                let mut sd = PerJoint::splat(None);
                sd[Joint::Wrist] = Some(0.5);
                // Index MCP uncertain 20-35 s, ring MCP 25-40 s: one episode, 20-40 s.
                sd[index] = Some(if (20.0..35.0).contains(t) { 2.0 } else { 0.5 });
                sd[ring] = Some(if (25.0..40.0).contains(t) { 2.0 } else { 0.5 });
                HeadingConfidence {
                    sd_deg: sd,
                    disturbed: PerSegment::splat(false),
                }
            })
            .collect();
        let mut series = AngleSeries {
            rate_hz: 10.0,
            t_s,
            angles: vec![JointAngles { rad }; n],
            world_from_segment: vec![PerSegment::splat(None); n],
            mounting: None,
            heading,
            damage: None,
            magnetometer: crate::derive::angles::MagnetometerUse::Used,
            model: HandModel::average().unwrap(),
        };
        let (text, colour) = heading_note(&series);
        assert_eq!(colour, Rgb::WARN);
        assert!(
            text.ends_with("20.0-40.0 s (index MCP joint, ring MCP joint)"),
            "{text}"
        );
        for h in &mut series.heading {
            h.sd_deg[index] = Some(0.5);
            h.sd_deg[ring] = Some(0.5);
        }
        assert!(heading_note(&series).0.starts_with("anchored throughout"));
    }
}
