//! Issue #30: an assessment that did not run to its end is scored but never graded nor counted in
//! progress; and the live simulated patient plays each task when the therapist asks for it, with a
//! person's variability, and never jumps.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use handmocap_core::anatomy::{Finger, HandModel, Joint};
use handmocap_core::assessment::protocol::shipped;
use handmocap_session::assessment::{
    SKIPPED_LABEL, STOPPED_LABEL, completion, counts_for_progress,
};
use handmocap_session::device::sim::{Instruction, OppositionHand, Player, Scenario, ScenarioKind};
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::session::{Marker, TaskEdge, TaskMark};

/// A session of `arom` (without the forearm sensor) whose tasks ran as `ends` says: each task's
/// end label suffix, `None` for a task that never started.
fn session(ends: &[Option<&str>], duration_s: f64) -> SessionMeta {
    let protocol = shipped("arom").unwrap();
    let mut meta = SessionMeta {
        protocol: Some("arom".into()),
        duration_s: Some(duration_s),
        ..SessionMeta::default()
    };
    for (k, (task, end)) in protocol.tasks_for(false).zip(ends).enumerate() {
        let Some(suffix) = end else { continue };
        let t = 5.0 * k as f64;
        for (edge, at, label) in [
            (TaskEdge::Start, t, task.name.clone()),
            (TaskEdge::End, t + 4.0, format!("{}{suffix}", task.name)),
        ] {
            meta.markers.push(Marker {
                t_s: at,
                label,
                task: Some(TaskMark {
                    id: task.id.clone(),
                    edge,
                }),
            });
        }
    }
    meta
}

#[test]
fn only_a_protocol_run_to_its_end_is_complete() {
    let protocol = shipped("arom").unwrap();
    let n = protocol.tasks_for(false).count();
    let all = vec![Some(""); n];
    let c = completion(&session(&all, 120.0), &protocol);
    assert!(c.complete, "{c:?}");
    assert_eq!(c.tasks_done.len(), n);
    assert!(counts_for_progress(&session(&all, 120.0)));
    // A skipped task: incomplete, and named.
    let mut skipped = all.clone();
    skipped[3] = Some(SKIPPED_LABEL);
    let c = completion(&session(&skipped, 120.0), &protocol);
    assert!(!c.complete);
    assert_eq!(c.tasks_cut, ["isolated-index"]);
    assert!(
        c.words().contains("skipped or cut short: isolated-index"),
        "{}",
        c.words()
    );
    // Stopped in the fifth task: the rest never ran.
    let mut stopped = all.clone();
    stopped[4] = Some(STOPPED_LABEL);
    for end in stopped.iter_mut().skip(5) {
        *end = None;
    }
    let meta = session(&stopped, 60.0);
    let c = completion(&meta, &protocol);
    assert!(!c.complete);
    assert_eq!(c.tasks_done.len(), 4);
    assert_eq!(c.tasks_missing.len(), n - 5);
    assert!(
        c.words()
            .starts_with(&format!("incomplete: 4 of {n} tasks")),
        "{}",
        c.words()
    );
    assert!(!counts_for_progress(&meta));
    // Complete, but a 4 s test recording: not counted either.
    assert!(!counts_for_progress(&session(&all, 4.0)));
    // No protocol: counted once 5 s long.
    let free = SessionMeta {
        duration_s: Some(5.0),
        ..SessionMeta::default()
    };
    assert!(counts_for_progress(&free));
}

/// The index finger's PIP flexion (°) of the scenario's hand at `t_s`.
fn index_pip_deg(s: &Scenario, t_s: f64) -> f64 {
    s.pose(t_s).joint_angles_rad[Joint::Pip(Finger::Index)][0].to_degrees()
}

/// The largest change of any joint angle from one millisecond to the next over `[a, b)`, °.
fn largest_step_deg(s: &Scenario, a: f64, b: f64) -> f64 {
    let mut worst: f64 = 0.0;
    let mut prev = s.pose(a).joint_angles_rad;
    let mut t = a;
    while t < b {
        t += 1e-3;
        let now = s.pose(t).joint_angles_rad;
        for j in Joint::all() {
            for d in 0..3 {
                worst = worst.max((now[j][d] - prev[j][d]).abs().to_degrees());
            }
        }
        prev = now;
    }
    worst
}

#[test]
fn the_live_patient_rests_until_asked_and_then_plays_the_task_without_a_jump() {
    let model = HandModel::average().unwrap();
    let mut s = Scenario::live(
        ScenarioKind::AssessmentArom,
        4,
        &model,
        &Player::HEALTHY,
        &OppositionHand::model(&model),
    );
    // Nothing asked: the hand rests flat.
    for t in [1.0, 10.0, 30.0] {
        assert!(index_pip_deg(&s, t).abs() < 1e-9, "at {t} s");
    }
    assert!(s.instruct(&Instruction::Task("fist".into()), 30.0));
    // A person's reaction: still flat for the first 0.4 s.
    assert!(index_pip_deg(&s, 30.35).abs() < 1.0);
    // The fist task's three repetitions (or one more, now and then), each past 80°.
    let mut reps = 0;
    let mut high = false;
    for k in 0..40_000 {
        let v = index_pip_deg(&s, 30.0 + k as f64 * 1e-3);
        if !high && v > 80.0 {
            reps += 1;
            high = true;
        } else if high && v < 40.0 {
            high = false;
        }
    }
    assert!((3..=4).contains(&reps), "{reps} repetitions");
    // Asked for the next task in the middle of a fist: the hand goes there smoothly.
    let mut s2 = s.clone();
    assert!(s2.instruct(&Instruction::Task("isolated-index".into()), 33.0));
    let jump = largest_step_deg(&s2, 32.5, 36.0);
    assert!(jump < 0.5, "a {jump:.2}° step in 1 ms");
    // A task the protocol does not have, or a scripted scenario, is not followed.
    assert!(!s.instruct(&Instruction::Task("juggling".into()), 40.0));
    let mut scripted = Scenario::new(ScenarioKind::AssessmentArom, 4, &model);
    assert!(!scripted.instruct(&Instruction::Task("fist".into()), 5.0));
}

#[test]
fn the_live_check_begins_when_asked_and_a_restart_waits_for_the_fist_to_open() {
    let model = HandModel::average().unwrap();
    let mut s = Scenario::live(
        ScenarioKind::AttachmentCheck,
        1,
        &model,
        &Player::HEALTHY,
        &OppositionHand::model(&model),
    );
    assert!(index_pip_deg(&s, 20.0).abs() < 1e-9, "flat until asked");
    assert!(s.instruct(&Instruction::AttachmentCheck, 20.0));
    // Flat for 6 s, then the slow fist.
    assert!(index_pip_deg(&s, 25.5).abs() < 1e-9);
    assert!(index_pip_deg(&s, 29.0) > 80.0);
    // Asked again while closing: no jump, and flat again once the fist opened.
    assert!(s.instruct(&Instruction::AttachmentCheck, 27.0));
    let jump = largest_step_deg(&s, 26.0, 40.0);
    assert!(jump < 0.5, "a {jump:.2}° step in 1 ms");
    assert!(
        index_pip_deg(&s, 33.0).abs() < 1e-9,
        "flat after the fist opened"
    );
    // The assessment's patient does the check's steps too.
    let mut a = Scenario::live(
        ScenarioKind::AssessmentArom,
        1,
        &model,
        &Player::HEALTHY,
        &OppositionHand::model(&model),
    );
    assert!(a.instruct(&Instruction::AttachmentCheck, 10.0));
    assert!(index_pip_deg(&a, 14.0).abs() < 1e-6);
    assert!(index_pip_deg(&a, 19.0) > 60.0);
}
