//! The simulated patient of an assessment (docs/ASSESSMENT.md, "The impairment model"): the
//! simulator plays a shipped protocol task by task, and a patient profile turns each commanded pose
//! into what that patient's hand does: less flexion, joints that do not straighten (extension
//! deficits), fingers that flex along with the instructed one (flexor coupling, low individuation),
//! slower movements and an optional tremor. The truth the simulator records is the impaired motion,
//! so the scores computed from it are what the measured scores are checked against.
//!
//! The task spans it plays become the recording's typed task markers.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::opposition::{OppositionHand, solve_opposition_thumb};
use super::trajectory::min_jerk;
use handmocap_core::anatomy::{Finger, Joint, PerJoint};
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
    /// holding the hand flat for the reference pose) but its fixed contracture
    /// (`Player::contracture_share`, from the realism level).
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
    /// The share of each active extension deficit that is a fixed contracture: it stays when the
    /// therapist holds the hand flat (the realism level's `contracture_share`).
    pub contracture_share: f64,
}

impl Player {
    /// A healthy patient without tremor, wearing the forearm sensor.
    pub const HEALTHY: Player = Player {
        patient: PatientKind::Healthy,
        tremor_hz: None,
        forearm: true,
        contracture_share: 0.0,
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
    right: &OppositionHand,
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
    contracture_share: f64,
    duration_s: f64,
    /// The spans in which the therapist holds the hand flat (the reference tasks), s.
    reference: Vec<Hold>,
    /// A patient who follows instructions ([`AssessmentPlay::live`]); `None`: the scripted timeline.
    live: Option<Box<LivePatient>>,
}

/// The therapist holding the hand flat over `[start_s, end_s)`, pressing it flat over `press_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Hold {
    start_s: f64,
    end_s: f64,
    press_s: f64,
}

/// What a patient who follows the therapist's instructions needs to play a task when told to.
#[derive(Clone, Debug)]
struct LivePatient {
    protocol: Protocol,
    /// The right hand the opposition postures are solved on.
    right: OppositionHand,
    pace: f64,
    rng: Xoshiro256PlusPlus,
}

/// A live patient's reaction to an instruction: between these many seconds.
pub const REACTION_S: (f64, f64) = (0.4, 1.4);
/// The share of a live patient's tasks in which they make one repetition more than asked.
pub const EXTRA_REPETITION_SHARE: f64 = 0.15;
/// Seconds the therapist takes to press the hand flat for a reference task.
const PRESS_FLAT_S: f64 = 0.6;

impl AssessmentPlay {
    /// `protocol` played on `hand` (the right hand its opposition postures are solved on) by
    /// `player` (its patient, tremor and forearm sensor; wrist tasks only with the forearm sensor).
    pub fn new(protocol: &Protocol, player: &Player, hand: &OppositionHand) -> AssessmentPlay {
        let profile = player.patient.profile();
        let pace = match protocol.mode {
            Mode::Active => profile.pace,
            Mode::Passive => 1.0,
        };
        // The opposition postures are solved on the right hand; a left hand plays their mirror image.
        let right = hand;
        let mut timeline = Timeline {
            pieces: Vec::new(),
            t: LEAD_IN_S,
        };
        let mut spans = Vec::new();
        let mut reference = Vec::new();
        for task in protocol.tasks_for(player.forearm) {
            let start = timeline.t;
            let poses = task_poses(task, protocol.mode, &profile, right);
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
                reference.push(Hold {
                    start_s: start,
                    end_s: timeline.t,
                    press_s: 0.0,
                });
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
            contracture_share: player.contracture_share,
            duration_s: timeline.t + 2.0,
            reference,
            live: None,
        }
    }

    /// A patient who waits for instructions: the hand rests (in the patient's own posture) until
    /// [`AssessmentPlay::instruct`] names a task, which they then play with a person's variability
    /// (reaction time, slower or faster repetitions, now and then one more), seeded by `seed`.
    pub fn live(
        protocol: &Protocol,
        player: &Player,
        hand: &OppositionHand,
        seed: u64,
    ) -> AssessmentPlay {
        let mut play = AssessmentPlay::new(protocol, player, hand);
        play.pieces.clear();
        play.reference.clear();
        play.live = Some(Box::new(LivePatient {
            protocol: protocol.clone(),
            right: hand.clone(),
            pace: match protocol.mode {
                Mode::Active => play.profile.pace,
                Mode::Passive => 1.0,
            },
            rng: Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x11FE_9A71),
        }));
        play
    }

    /// The therapist asks for the task `task_id` at `now_s`: a live patient stops what they do
    /// (back to the hand's rest over half a second), reacts, and plays it. `false` (nothing
    /// changes) for a scripted play or a task the protocol does not have.
    pub fn instruct(&mut self, task_id: &str, now_s: f64) -> bool {
        let Some(live) = self.live.as_mut() else {
            return false;
        };
        let Some(task) = live
            .protocol
            .tasks
            .iter()
            .find(|t| t.id == task_id)
            .cloned()
        else {
            return false;
        };
        let at = self.cut_at(now_s);
        let live = self.live.as_deref_mut();
        let Some(live) = live else { return false };
        let mut timeline = Timeline {
            pieces: Vec::new(),
            t: now_s,
        };
        if task.kind == TaskKind::Reference {
            // The therapist lays the hand flat and holds it until the next instruction.
            timeline.piece(at, neutral(), PRESS_FLAT_S);
            self.reference.push(Hold {
                start_s: now_s,
                end_s: f64::INFINITY,
                press_s: PRESS_FLAT_S,
            });
        } else {
            timeline.piece(at, neutral(), 0.5);
            timeline.hold(neutral(), live.rng.random_range(REACTION_S.0..REACTION_S.1));
            let poses = task_poses(&task, self.mode, &self.profile, &live.right);
            let extra = u32::from(live.rng.random_bool(EXTRA_REPETITION_SHARE));
            for _ in 0..task.repetitions + extra {
                let move_s = task.move_s / live.pace * live.rng.random_range(0.9..1.25);
                let hold_s = task.hold_s * live.rng.random_range(0.8..1.3);
                timeline.repetition(&poses, move_s, hold_s);
                timeline.hold(neutral(), live.rng.random_range(0.1..0.6));
            }
        }
        self.pieces.extend(timeline.pieces);
        true
    }

    /// The therapist starts the attachment check at `now_s`: the hand held flat for `flat_s` (the
    /// therapist presses it flat), then `fists` slow fists as the patient can make them, each
    /// `[closing, held, opening, flat]` seconds long. `false` for a scripted play.
    pub fn instruct_check(
        &mut self,
        now_s: f64,
        flat_s: f64,
        fist: &Targets,
        fists: usize,
        phases_s: [f64; 4],
    ) -> bool {
        if self.live.is_none() {
            return false;
        }
        let at = self.cut_at(now_s);
        let mut timeline = Timeline {
            pieces: Vec::new(),
            t: now_s,
        };
        timeline.piece(at, neutral(), PRESS_FLAT_S);
        timeline.hold(neutral(), flat_s);
        self.reference.push(Hold {
            start_s: now_s,
            end_s: timeline.t,
            press_s: PRESS_FLAT_S,
        });
        let [closing, held, opening, open] = phases_s;
        for _ in 0..fists {
            timeline.piece(neutral(), *fist, closing);
            timeline.hold(*fist, held);
            timeline.piece(*fist, neutral(), opening);
            timeline.hold(neutral(), open);
        }
        self.pieces.extend(timeline.pieces);
        true
    }

    /// Forgets what the patient was to do after `now_s` (the therapist asks for something else);
    /// the commanded pose at `now_s`, where what follows begins.
    fn cut_at(&mut self, now_s: f64) -> Targets {
        let at = self.commanded(now_s);
        self.pieces.retain(|p| p.t0 < now_s);
        self.reference.retain(|h| h.start_s < now_s);
        for h in &mut self.reference {
            h.end_s = h.end_s.min(now_s);
        }
        at
    }

    /// The commanded angles (degrees) at `t_s`: the newest piece that has begun, at its progress.
    fn commanded(&self, t_s: f64) -> Targets {
        match self.pieces.iter().rev().find(|p| p.t0 <= t_s) {
            Some(p) => {
                let tau = ((t_s - p.t0) / (p.t1 - p.t0).max(1e-9)).clamp(0.0, 1.0);
                let u = self.progress(tau);
                let mut out = p.from;
                for j in Joint::all() {
                    for d in 0..3 {
                        out[j][d] = p.from[j][d] + (p.to[j][d] - p.from[j][d]) * u;
                    }
                }
                out
            }
            None => neutral(),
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
        let commanded = self.commanded(t_s);
        let mut rad = PerJoint::splat([0.0; 3]);
        // Before the first task and during the reference, the therapist holds the hand flat on the
        // table: a slow, sustained stretch that the velocity-dependent deficits yield to, all but
        // their fixed contracture. Released, the hand returns to its impaired posture over a second.
        let released = self.released(t_s);
        let fixed = |j: Joint| deficit_index(j).map_or(0.0, |k| self.contracture_deg(k));
        if released <= 0.0 {
            for j in Joint::all() {
                rad[j][0] = fixed(j).to_radians();
            }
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
                let held = if d == 0 { fixed(j) } else { 0.0 };
                rad[j][d] = (held + released * (v - held)).to_radians();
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
        let lead_in = Hold {
            start_s: 0.0,
            end_s: LEAD_IN_S,
            press_s: 0.0,
        };
        let holds = std::iter::once(lead_in).chain(self.reference.iter().copied());
        let mut w: f64 = 1.0;
        for Hold {
            start_s: a,
            end_s: b,
            press_s,
        } in holds
        {
            if t_s >= a && t_s < b {
                if press_s > 0.0 && t_s < a + press_s {
                    w = w.min(1.0 - min_jerk((t_s - a) / press_s));
                    continue;
                }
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
    /// The fixed contracture (°) of joint kind `k` (`deficit_index`): what stays of its active
    /// extension deficit when the therapist holds the hand flat.
    fn contracture_deg(&self, k: usize) -> f64 {
        self.contracture_share * self.profile.extension_deficit_deg[k]
    }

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
                // The joint does not straighten past its deficit, nor anyone past its contracture.
                v.max(deficit).max(self.contracture_deg(k))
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

#[cfg(test)]
mod tests {
    use super::*;
    use handmocap_core::anatomy::HandModel;
    use handmocap_core::assessment::protocol::shipped;

    /// The moderately impaired hand held flat before the first task: flat but for the fixed share
    /// of each extension deficit.
    #[test]
    fn an_impaired_hand_held_flat_keeps_its_contracture() {
        let hand = OppositionHand::model(&HandModel::average().unwrap());
        let protocol = shipped("arom").unwrap();
        let flat_deg = |share: f64| {
            let player = Player {
                patient: PatientKind::StrokeModerate,
                tremor_hz: None,
                forearm: true,
                contracture_share: share,
            };
            let a = AssessmentPlay::new(&protocol, &player, &hand).angles_rad(1.0);
            [
                Joint::Mcp(Finger::Index),
                Joint::Pip(Finger::Index),
                Joint::Wrist,
            ]
            .map(|j| a[j][0].to_degrees())
        };
        // Deficits MCP 10°, PIP 25°; the wrist has none.
        let held = flat_deg(0.3);
        assert!(
            (held[0] - 3.0).abs() < 1e-9 && (held[1] - 7.5).abs() < 1e-9,
            "{held:?}"
        );
        assert_eq!(held[2], 0.0);
        assert_eq!(flat_deg(0.0), [0.0; 3]);
        // Nor does the therapist straighten it past the contracture in a passive task.
        let mut play = AssessmentPlay::new(
            &protocol,
            &Player {
                contracture_share: 0.6,
                patient: PatientKind::StrokeModerate,
                ..Player::HEALTHY
            },
            &hand,
        );
        play.mode = Mode::Passive;
        assert!((play.impair_flexion(Joint::Pip(Finger::Index), 0.0) - 15.0).abs() < 1e-9);
    }
}
