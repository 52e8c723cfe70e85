//! The simulated patient of an assessment (docs/ASSESSMENT.md, "The impairment model"): the
//! simulator plays a shipped protocol task by task, and a patient profile turns each commanded pose
//! into what that patient's hand does: less flexion, joints that do not straighten (extension
//! deficits), fingers that flex along with the instructed one (flexor coupling, low individuation),
//! slower movements and an optional tremor. The truth the simulator records is the impaired motion,
//! so the scores computed from it are what the measured scores are checked against.
//!
//! The task spans it plays become the recording's typed task markers.

use super::trajectory::{min_jerk, solve_opposition_thumb};
use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint, Side};
use handmocap_core::assessment::protocol::{Mode, Protocol, Task, TaskKind, parse_angle_name};

/// The simulated patients.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PatientKind {
    #[default]
    Healthy,
    StrokeMild,
    StrokeModerate,
}

impl PatientKind {
    pub const ALL: [PatientKind; 3] = [
        PatientKind::Healthy,
        PatientKind::StrokeMild,
        PatientKind::StrokeModerate,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PatientKind::Healthy => "healthy",
            PatientKind::StrokeMild => "stroke-mild",
            PatientKind::StrokeModerate => "stroke-moderate",
        }
    }

    pub fn from_name(name: &str) -> Option<PatientKind> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    pub fn profile(self) -> PatientProfile {
        match self {
            PatientKind::Healthy => PatientProfile {
                flexion_capacity: 1.0,
                passive_capacity: 1.0,
                hyperextension_capacity: 1.0,
                extension_deficit_deg: [0.0; 5],
                coupling: 0.08,
                pace: 1.0,
                submovements: 1,
            },
            PatientKind::StrokeMild => PatientProfile {
                flexion_capacity: 0.85,
                passive_capacity: 0.97,
                hyperextension_capacity: 0.5,
                extension_deficit_deg: [0.0, 10.0, 5.0, 0.0, 5.0],
                coupling: 0.3,
                pace: 0.7,
                submovements: 2,
            },
            PatientKind::StrokeModerate => PatientProfile {
                flexion_capacity: 0.6,
                passive_capacity: 0.9,
                hyperextension_capacity: 0.0,
                extension_deficit_deg: [10.0, 25.0, 15.0, 5.0, 15.0],
                coupling: 0.55,
                pace: 0.45,
                submovements: 3,
            },
        }
    }
}

/// What a patient's hand does with a commanded pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PatientProfile {
    /// Share of a commanded flexion the patient reaches actively.
    pub flexion_capacity: f64,
    /// Share the therapist reaches when moving the joint (passive tasks).
    pub passive_capacity: f64,
    /// Share of a commanded hyperextension reached.
    pub hyperextension_capacity: f64,
    /// The flexion (°) below which MCP, PIP, DIP, thumb MCP and thumb IP do not straighten, actively.
    /// The deficit is spastic (velocity-dependent): 40 % of it remains when the therapist moves the
    /// joint at a normal pace (passive tasks), none under a slow, sustained stretch (the therapist
    /// holding the hand flat for the reference pose).
    pub extension_deficit_deg: [f64; 5],
    /// How far, as a share of the instructed finger's, the other fingers flex along (isolated tasks).
    pub coupling: f64,
    /// Speed of active movements relative to the protocol's healthy pace.
    pub pace: f64,
    /// Strokes an active movement is made of (1: one smooth minimum-jerk stroke).
    pub submovements: u32,
}

/// Share of the active extension deficit that remains when the therapist moves the joint.
const PASSIVE_DEFICIT_SHARE: f64 = 0.4;
/// A relaxed finger's flexion when it is carried along by another (the coupling's full posture):
/// MCP, PIP, DIP (thumb: CMC, MCP, IP), degrees.
const COUPLED_POSTURE_DEG: [f64; 3] = [85.0, 95.0, 70.0];
const COUPLED_THUMB_DEG: [f64; 3] = [20.0, 50.0, 70.0];
/// Tremor amplitude on every finger joint's flexion, degrees.
pub const TREMOR_DEG: f64 = 2.0;
/// Seconds the hand takes to return to its impaired posture when the therapist lets go of it.
const RELEASE_S: f64 = 1.0;
/// Rest before the protocol's first task, so orientation filters settle.
pub const LEAD_IN_S: f64 = 3.0;

fn deficit_index(j: Joint) -> Option<usize> {
    match j {
        Joint::Mcp(_) => Some(0),
        Joint::Pip(_) => Some(1),
        Joint::Dip(_) => Some(2),
        Joint::ThumbMcp => Some(3),
        Joint::ThumbIp => Some(4),
        Joint::Wrist | Joint::ThumbCmc => None,
    }
}

/// Commanded angles of one instant, degrees.
type Targets = PerJoint<[f64; 3]>;

/// One piece of the timeline: from one pose to another over `[t0, t1]` (equal poses: a hold).
#[derive(Clone, Debug)]
struct Piece {
    t0: f64,
    t1: f64,
    from: Targets,
    to: Targets,
}

/// A task's place on the timeline.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskSpan {
    pub id: String,
    pub name: String,
    pub start_s: f64,
    pub end_s: f64,
}

/// Who plays an assessment: the simulated patient, their tremor (if any) and whether the forearm
/// sensor is worn (the wrist tasks need it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Player {
    pub patient: PatientKind,
    pub tremor_hz: Option<f64>,
    pub forearm: bool,
}

impl Player {
    /// A healthy patient without tremor, wearing the forearm sensor.
    pub const HEALTHY: Player = Player {
        patient: PatientKind::Healthy,
        tremor_hz: None,
        forearm: true,
    };
}

/// All joint angles zero: the hand flat.
fn neutral() -> Targets {
    PerJoint::splat([0.0; 3])
}

/// The timeline as it is laid down: its pieces so far and the time their last one ends.
struct Timeline {
    pieces: Vec<Piece>,
    t: f64,
}

impl Timeline {
    /// From `from` to `to` over `duration_s` (equal poses: a hold).
    fn piece(&mut self, from: Targets, to: Targets, duration_s: f64) {
        self.pieces.push(Piece {
            t0: self.t,
            t1: self.t + duration_s,
            from,
            to,
        });
        self.t += duration_s;
    }

    fn hold(&mut self, pose: Targets, duration_s: f64) {
        self.piece(pose, pose, duration_s);
    }

    /// One repetition of a task: from neutral through each pose (moving `move_s`, holding
    /// `hold_s`) and back to neutral.
    fn repetition(&mut self, poses: &[Targets], move_s: f64, hold_s: f64) {
        let mut at = neutral();
        for p in poses {
            self.piece(at, *p, move_s);
            self.hold(*p, hold_s);
            at = *p;
        }
        self.piece(at, neutral(), move_s);
    }
}

/// A task's poses as the patient's hand takes them (degrees): the instructed angles, the other
/// fingers coupled to an isolated one (active protocols), the thumb solved onto the fingertip of an
/// opposition.
fn task_poses(
    task: &Task,
    mode: Mode,
    profile: &PatientProfile,
    right: &HandModel,
) -> Vec<Targets> {
    task.poses
        .iter()
        .map(|p| {
            let mut targets = neutral();
            for (name, deg) in p {
                if let Some((j, d)) = parse_angle_name(name) {
                    targets[j][d as usize] = *deg;
                }
            }
            match task.kind {
                TaskKind::Isolated { finger } if mode == Mode::Active => {
                    couple(&mut targets, finger, profile.coupling);
                }
                TaskKind::Opposition { finger } => {
                    let f = finger.joints().map(|j| targets[j][0]);
                    let thumb = solve_opposition_thumb(right, finger, f);
                    for (k, j) in Finger::Thumb.joints().into_iter().enumerate() {
                        targets[j] = thumb[k].map(f64::to_degrees);
                    }
                }
                _ => {}
            }
            targets
        })
        .collect()
}

/// A protocol played by a simulated patient.
#[derive(Clone, Debug)]
pub struct AssessmentPlay {
    pieces: Vec<Piece>,
    spans: Vec<TaskSpan>,
    mode: Mode,
    profile: PatientProfile,
    tremor_hz: Option<f64>,
    duration_s: f64,
    /// The reference tasks' spans, s.
    reference: Vec<(f64, f64)>,
}

impl AssessmentPlay {
    /// `protocol` played on `model`'s hand by `player` (its patient, tremor and forearm sensor; wrist
    /// tasks only with the forearm sensor).
    pub fn new(protocol: &Protocol, player: &Player, model: &HandModel) -> AssessmentPlay {
        let profile = player.patient.profile();
        let pace = match protocol.mode {
            Mode::Active => profile.pace,
            Mode::Passive => 1.0,
        };
        // The opposition postures are solved on the right hand; a left hand plays their mirror image.
        let right = model.clone().for_side(Side::Right);
        let mut timeline = Timeline {
            pieces: Vec::new(),
            t: LEAD_IN_S,
        };
        let mut spans = Vec::new();
        let mut reference = Vec::new();
        for task in protocol.tasks_for(player.forearm) {
            let start = timeline.t;
            let poses = task_poses(task, protocol.mode, &profile, &right);
            match task.kind {
                TaskKind::Reference => timeline.hold(neutral(), task.hold_s),
                _ => {
                    let move_s = task.move_s / pace;
                    for _ in 0..task.repetitions {
                        timeline.repetition(&poses, move_s, task.hold_s);
                    }
                    timeline.t += handmocap_core::assessment::protocol::REST_S;
                }
            }
            if task.kind == TaskKind::Reference {
                reference.push((start, timeline.t));
            }
            spans.push(TaskSpan {
                id: task.id.clone(),
                name: task.name.clone(),
                start_s: start,
                end_s: timeline.t,
            });
        }
        AssessmentPlay {
            pieces: timeline.pieces,
            spans,
            mode: protocol.mode,
            profile,
            tremor_hz: player.tremor_hz,
            duration_s: timeline.t + 2.0,
            reference,
        }
    }

    /// The tasks' start and end, session time.
    pub fn spans(&self) -> &[TaskSpan] {
        &self.spans
    }

    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The patient's joint angles at `t_s` (radians), after the impairment model.
    pub fn angles_rad(&self, t_s: f64) -> PerJoint<[f64; 3]> {
        let commanded = match self
            .pieces
            .iter()
            .find(|p| t_s >= p.t0 && t_s < p.t1)
            .or_else(|| self.pieces.last().filter(|p| t_s >= p.t1))
        {
            Some(p) => {
                let u = self.progress((t_s - p.t0) / (p.t1 - p.t0).max(1e-9));
                let mut out = p.from;
                for j in Joint::all() {
                    for d in 0..3 {
                        out[j][d] = p.from[j][d] + (p.to[j][d] - p.from[j][d]) * u;
                    }
                }
                out
            }
            None => PerJoint::splat([0.0; 3]),
        };
        let mut rad = PerJoint::splat([0.0; 3]);
        // Before the first task and during the reference, the therapist holds the hand flat on the
        // table: a slow, sustained stretch that the velocity-dependent deficits yield to. Released,
        // the hand returns to its impaired posture over a second.
        let released = self.released(t_s);
        if released <= 0.0 {
            return rad;
        }
        let tremor = match self.tremor_hz {
            Some(f) if t_s > LEAD_IN_S => {
                TREMOR_DEG * (std::f64::consts::TAU * f * (t_s - LEAD_IN_S)).sin()
            }
            _ => 0.0,
        };
        for j in Joint::all() {
            for d in 0..3 {
                let mut v = commanded[j][d];
                if d == 0 {
                    v = self.impair_flexion(j, v);
                    if deficit_index(j).is_some() {
                        v += tremor;
                    }
                } else {
                    v *= self.capacity();
                }
                rad[j][d] = (released * v).to_radians();
            }
        }
        rad
    }

    /// How far a movement has got at `tau` ∈ [0, 1] of its time: one minimum-jerk stroke for a
    /// healthy hand; an impaired one moves in `submovements` equal strokes, each over 1.2/k of the
    /// time and overlapping the next a little, so its speed dips between them (Rohrer et al., J
    /// Neurosci 22:8297, 2002: stroke movements are made of more, overlapping submovements).
    fn progress(&self, tau: f64) -> f64 {
        let k = self.profile.submovements.max(1);
        if k == 1 || self.mode == Mode::Passive {
            return min_jerk(tau);
        }
        let kf = f64::from(k);
        let width = 1.2 / kf;
        let step = (1.0 - width) / (kf - 1.0);
        (0..k)
            .map(|i| min_jerk((tau - f64::from(i) * step) / width))
            .sum::<f64>()
            / kf
    }

    /// 0 while the hand is held flat (the lead-in and the reference tasks), 1 a second after it is
    /// released, smoothly in between.
    fn released(&self, t_s: f64) -> f64 {
        let holds = std::iter::once((0.0, LEAD_IN_S)).chain(self.reference.iter().copied());
        let mut w: f64 = 1.0;
        for (a, b) in holds {
            if t_s >= a && t_s < b {
                return 0.0;
            }
            if t_s >= b && t_s < b + RELEASE_S {
                w = w.min(min_jerk((t_s - b) / RELEASE_S));
            }
        }
        w
    }

    fn capacity(&self) -> f64 {
        match self.mode {
            Mode::Active => self.profile.flexion_capacity,
            Mode::Passive => self.profile.passive_capacity,
        }
    }

    /// A commanded flexion (°) as the patient's joint does it.
    fn impair_flexion(&self, j: Joint, deg: f64) -> f64 {
        let p = &self.profile;
        let v = if deg >= 0.0 {
            deg * self.capacity()
        } else {
            deg * p.hyperextension_capacity
        };
        match deficit_index(j) {
            Some(k) => {
                let deficit = match self.mode {
                    Mode::Active => p.extension_deficit_deg[k],
                    Mode::Passive => PASSIVE_DEFICIT_SHARE * p.extension_deficit_deg[k],
                };
                // The joint does not straighten past its deficit.
                v.max(deficit)
            }
            None => v,
        }
    }
}

/// The other fingers (and the thumb) of an isolated task flex along with the instructed one by
/// `coupling` of their own full posture, in proportion to the instructed finger's progress.
fn couple(targets: &mut Targets, instructed: Finger, coupling: f64) {
    let progress = {
        let j = instructed.joints();
        let full = if instructed == Finger::Thumb {
            COUPLED_THUMB_DEG
        } else {
            COUPLED_POSTURE_DEG
        };
        let sum: f64 = full.iter().sum();
        (j.iter().map(|j| targets[*j][0]).sum::<f64>() / sum).clamp(0.0, 1.5)
    };
    for f in Finger::ALL {
        if f == instructed {
            continue;
        }
        let full = if f == Finger::Thumb {
            COUPLED_THUMB_DEG
        } else {
            COUPLED_POSTURE_DEG
        };
        for (j, deg) in f.joints().into_iter().zip(full) {
            targets[j][0] = coupling * progress * deg;
        }
    }
}
