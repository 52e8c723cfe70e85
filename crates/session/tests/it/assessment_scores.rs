//! Clinical scores of simulated assessments against the truth: each patient profile plays the
//! active range-of-motion protocol; the scores `metrics` computes from the recorded session (the
//! sensors, the offline estimator, the mounting calibration) are compared with the same scores of
//! the angles the simulator commanded. Targets (issue #12): TAM per finger within 5°, extension
//! deficit within 3°, individuation within 0.05, thumb-to-fingertip distance within 3 mm.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_core::anatomy::{Finger, Joint};
use handmocap_core::kinematics::KinematicsOptions;
use handmocap_session::assessment::{SessionMetrics, metrics_of, reference_pose, session_metrics};
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::device::sim::{PatientKind, Realism, ScenarioKind, SimConfig};
use handmocap_session::recording::SessionMeta;

use crate::common;

/// Records the protocol played by `patient`; returns the measured and the true scores.
fn assess(patient: PatientKind, tremor_hz: Option<f64>) -> (SessionMetrics, SessionMetrics) {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        // Today's figures on the model's own hand (ideal keeps them); a subject who is not the model: realism_accuracy.rs.
        realism_level: Realism::Ideal,
        scenario: ScenarioKind::AssessmentArom,
        patient,
        tremor_hz,
        record_truth: true,
        seed: 3,
        ..SimConfig::default()
    };
    let session = dir.path().join("s");
    let rec = common::record_session(&session, &config, config.natural_duration_s());
    let truth = rec.sim.as_ref().unwrap().unit().truth().unwrap().clone();
    let derived = DerivedSession::load(
        &session,
        ReprocessMode::Offline,
        100.0,
        &KinematicsOptions::default()
            .with_reference(reference_pose(&SessionMeta::read(&session).unwrap(), 100.0).unwrap()),
        &|_| {},
    )
    .unwrap();
    let measured = session_metrics(&derived);
    let (t, angles) = truth.angle_series();
    let protocol = ScenarioKind::AssessmentArom.protocol().unwrap();
    let truth_metrics = metrics_of(
        &t,
        &angles,
        &derived.meta.task_intervals(),
        Some(&protocol),
        &derived.series.model,
    );
    (measured, truth_metrics)
}

/// Checks the targets against the truth and prints the figures.
fn check(patient: PatientKind, measured: &SessionMetrics, truth: &SessionMetrics) {
    assert_eq!(measured.protocol.as_deref(), Some("arom"));
    assert_eq!(measured.tasks.len(), truth.tasks.len());
    let mut worst = [0.0f64; 4];
    for f in Finger::ALL {
        let (m, t) = (&measured.fingers[f.name()], &truth.fingers[f.name()]);
        let e = (m.tam_deg.unwrap() - t.tam_deg.unwrap()).abs();
        assert!(
            e <= 5.0,
            "{patient:?} {f:?} TAM {:?} vs truth {:?}",
            m.tam_deg,
            t.tam_deg
        );
        worst[0] = worst[0].max(e);
        let (mi, ti) = (m.individuation.unwrap(), t.individuation.unwrap());
        assert!(
            (mi - ti).abs() <= 0.05,
            "{patient:?} {f:?} individuation {mi:.3} vs {ti:.3}"
        );
        worst[2] = worst[2].max((mi - ti).abs());
        if f != Finger::Thumb {
            let (mo, to) = (m.opposition_mm.unwrap(), t.opposition_mm.unwrap());
            assert!(
                (mo - to).abs() <= 3.0,
                "{patient:?} {f:?} opposition {mo:.1} vs {to:.1} mm"
            );
            worst[3] = worst[3].max((mo - to).abs());
        }
    }
    for j in Joint::all().filter(|j| !matches!(j, Joint::Wrist | Joint::ThumbCmc)) {
        let (m, t) = (&measured.joints[&j.name()], &truth.joints[&j.name()]);
        let e = (m.extension_deficit_deg - t.extension_deficit_deg).abs();
        assert!(
            e <= 3.0,
            "{patient:?} {} extension deficit {:.1} vs truth {:.1}",
            j.name(),
            m.extension_deficit_deg,
            t.extension_deficit_deg
        );
        worst[1] = worst[1].max(e);
    }
    let tam = |m: &SessionMetrics| -> Vec<String> {
        Finger::ALL
            .iter()
            .map(|f| format!("{:.0}", m.fingers[f.name()].tam_deg.unwrap_or(f64::NAN)))
            .collect()
    };
    let ind = |m: &SessionMetrics| -> Vec<String> {
        Finger::ALL
            .iter()
            .map(|f| {
                format!(
                    "{:.2}",
                    m.fingers[f.name()].individuation.unwrap_or(f64::NAN)
                )
            })
            .collect()
    };
    println!(
        "{}: TAM {:?} (truth {:?}), individuation {:?} (truth {:?}); worst errors: TAM {:.2}°, \
         extension deficit {:.2}°, individuation {:.3}, opposition {:.2} mm",
        patient.name(),
        tam(measured),
        tam(truth),
        ind(measured),
        ind(truth),
        worst[0],
        worst[1],
        worst[2],
        worst[3]
    );
}

fn fist_sparc(m: &SessionMetrics) -> f64 {
    m.tasks
        .iter()
        .find(|t| t.id == "fist")
        .unwrap()
        .sparc
        .unwrap()
}

#[test]
fn a_healthy_patient_scores_as_the_truth_does() {
    if crate::common::skip_slow("a_healthy_patient_scores_as_the_truth_does") {
        return;
    }
    let (m, t) = assess(PatientKind::Healthy, None);
    check(PatientKind::Healthy, &m, &t);
    // A healthy hand: excellent TAM on every finger, high individuation.
    for f in Finger::ALL {
        assert_eq!(
            m.fingers[f.name()].grade.as_deref(),
            Some("excellent"),
            "{f:?}"
        );
    }
}

#[test]
fn a_mildly_impaired_patient_scores_as_the_truth_does() {
    if crate::common::skip_slow("a_mildly_impaired_patient_scores_as_the_truth_does") {
        return;
    }
    let (m, t) = assess(PatientKind::StrokeMild, None);
    check(PatientKind::StrokeMild, &m, &t);
}

#[test]
fn a_moderately_impaired_patient_scores_lower_and_as_the_truth_does() {
    if crate::common::skip_slow("a_moderately_impaired_patient_scores_lower_and_as_the_truth_does")
    {
        return;
    }
    let (m, t) = assess(PatientKind::StrokeModerate, Some(6.0));
    check(PatientKind::StrokeModerate, &m, &t);
    let pip = &m.joints["index_pip"];
    assert!(pip.extension.starts_with("lacks"), "{}", pip.extension);
    assert!(m.fingers["index"].tam_percent.unwrap() < 75.0);
    // Slower, in submovements and trembling: less smooth than a healthy hand, with the tremor in its
    // band.
    let (h, _) = assess(PatientKind::Healthy, None);
    let (sm, sh) = (fist_sparc(&m), fist_sparc(&h));
    println!("fist SPARC: healthy {sh:.2}, stroke-moderate with 6 Hz tremor {sm:.2}");
    assert!(sm < sh - 0.5, "moderate {sm} vs healthy {sh}");
    let tremor = |x: &SessionMetrics| {
        x.tasks
            .iter()
            .find(|t| t.id == "fist")
            .unwrap()
            .tremor_ratio
            .unwrap()
    };
    assert!(
        tremor(&m) > 5.0 * tremor(&h),
        "{} vs {}",
        tremor(&m),
        tremor(&h)
    );
}
