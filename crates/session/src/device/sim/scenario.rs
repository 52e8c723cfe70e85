//! Scripted hand motions: joint-angle and forearm trajectories as smooth (C2) functions of time.
//!
//! A scenario only says where the hand is; `motion` turns that into segment orientations and
//! sensor readings. Angles are ISB z-x'-y'' Euler angles in radians (flexion, adduction, pronation).

use glam::{DQuat, DVec3};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::assessment::{AssessmentPlay, Player, TaskSpan};
use super::fast_moves::{FastMove, FastMoves};
use super::field::earth_field_enu_ut;
use super::opposition::{OppositionHand, solve_opposition_thumb};
use super::realism::RealismParams;
use super::trajectory::{HandPose, fist_angles, min_jerk, ramp};
use handmocap_core::assessment::protocol::{Protocol, shipped};

use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint, Side, mirror_rotation};

/// The named motions the simulator can play.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScenarioKind {
    /// Hand flat and still, palm down.
    Rest,
    /// Seed paper Fig. 4: DIP to 90°, then PIP, then MCP, then back in reverse order.
    PaperFig4,
    /// Repeated fist closing and opening.
    Fist,
    /// Repeated thumb–index pinch grip (seed paper Fig. 5).
    Pinch,
    /// Wrist flexion/extension, then radial/ulnar deviation, then circumduction.
    Wrist,
    /// Long smooth random motion of all joints within normal range of motion, with forearm movement.
    Mixed,
    /// The whole hand turned slowly through all directions (for magnetometer calibration).
    RotateAll,
    /// The guided attachment check: hand flat and still for 6 s, then slow fists (2.5 s closing,
    /// 1.5 s held, 2.5 s opening, 2.5 s flat).
    AttachmentCheck,
    /// The active range-of-motion protocol (`assets/protocols/arom.json`), played by the configured
    /// patient.
    AssessmentArom,
    /// The passive range-of-motion protocol (`assets/protocols/prom.json`): the therapist moves.
    AssessmentProm,
}

impl ScenarioKind {
    pub const ALL: [ScenarioKind; 10] = [
        ScenarioKind::Rest,
        ScenarioKind::PaperFig4,
        ScenarioKind::Fist,
        ScenarioKind::Pinch,
        ScenarioKind::Wrist,
        ScenarioKind::Mixed,
        ScenarioKind::RotateAll,
        ScenarioKind::AttachmentCheck,
        ScenarioKind::AssessmentArom,
        ScenarioKind::AssessmentProm,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ScenarioKind::Rest => "rest",
            ScenarioKind::PaperFig4 => "paper-fig4",
            ScenarioKind::Fist => "fist",
            ScenarioKind::Pinch => "pinch",
            ScenarioKind::Wrist => "wrist",
            ScenarioKind::Mixed => "mixed",
            ScenarioKind::RotateAll => "rotate-all",
            ScenarioKind::AttachmentCheck => "attachment-check",
            ScenarioKind::AssessmentArom => "assessment-arom",
            ScenarioKind::AssessmentProm => "assessment-prom",
        }
    }

    pub fn from_name(name: &str) -> Option<ScenarioKind> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The protocol an assessment scenario plays.
    pub fn protocol(self) -> Option<Protocol> {
        match self {
            ScenarioKind::AssessmentArom => shipped("arom"),
            ScenarioKind::AssessmentProm => shipped("prom"),
            _ => None,
        }
    }

    /// The length the scenario naturally runs for (an assessment: played by a healthy patient with
    /// the forearm sensor; `SimConfig::natural_duration_s` knows the configured patient).
    pub fn natural_duration_s(self) -> f64 {
        match self {
            ScenarioKind::AssessmentArom | ScenarioKind::AssessmentProm => self
                .protocol()
                .and_then(|p| {
                    let model = HandModel::average().ok()?;
                    let hand = OppositionHand::model(&model);
                    Some(AssessmentPlay::new(&p, &Player::HEALTHY, &hand).duration_s())
                })
                .unwrap_or(60.0),
            ScenarioKind::Rest | ScenarioKind::Mixed => 60.0,
            ScenarioKind::PaperFig4 => FIG4_START_S + 6.0 * (FIG4_MOVE_S + FIG4_HOLD_S) + 3.0,
            ScenarioKind::Fist | ScenarioKind::Pinch => 30.0,
            ScenarioKind::Wrist => 35.0,
            ScenarioKind::RotateAll => 60.0,
            ScenarioKind::AttachmentCheck => CHECK_FLAT_S + 3.0 * CHECK_PERIOD_S,
        }
    }

    pub fn description(self) -> &'static str {
        match self {
            ScenarioKind::Rest => "hand flat and still",
            ScenarioKind::PaperFig4 => {
                "DIP, PIP, MCP flexed to 90° one by one and back (paper Fig. 4)"
            }
            ScenarioKind::Fist => "fist closing and opening",
            ScenarioKind::Pinch => "thumb-index pinch grip",
            ScenarioKind::Wrist => "wrist flexion/extension and deviation",
            ScenarioKind::Mixed => "smooth random motion of all joints and the forearm",
            ScenarioKind::RotateAll => "the hand turned slowly through all directions",
            ScenarioKind::AttachmentCheck => {
                "hand flat and still, then slow fists (attachment check)"
            }
            ScenarioKind::AssessmentArom => "the active range-of-motion assessment, task by task",
            ScenarioKind::AssessmentProm => "the passive range-of-motion assessment, task by task",
        }
    }
}

const FIG4_START_S: f64 = 5.0;
/// Attachment-check scenario: flat time before the first fist, and the fist period.
const CHECK_FLAT_S: f64 = 6.0;
const CHECK_PERIOD_S: f64 = 9.0;
const FIG4_MOVE_S: f64 = 2.5;
const FIG4_HOLD_S: f64 = 6.0;
/// Rest at the start of moving scenarios, so orientation filters can settle.
const LEAD_IN_S: f64 = 3.0;

/// Palm down, forearm horizontal, fingers pointing north: ISB x (volar) down, y (proximal) south.
fn palm_down_facing_north() -> DQuat {
    DQuat::from_mat3(&glam::DMat3::from_cols(
        DVec3::NEG_Z,
        DVec3::NEG_Y,
        DVec3::NEG_X,
    ))
}

#[derive(Clone, Debug)]
struct Sinusoids {
    /// (amplitude, frequency Hz, phase rad) per component.
    parts: Vec<(f64, f64, f64)>,
}

impl Sinusoids {
    fn random(rng: &mut Xoshiro256PlusPlus, n: usize, f_min_hz: f64, f_max_hz: f64) -> Sinusoids {
        let mut parts: Vec<(f64, f64, f64)> = (0..n)
            .map(|_| {
                (
                    rng.random_range(0.3..1.0),
                    rng.random_range(f_min_hz..f_max_hz),
                    rng.random_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        let total: f64 = parts.iter().map(|p| p.0).sum();
        for p in &mut parts {
            p.0 /= total;
        }
        Sinusoids { parts }
    }

    /// A value in [−1, 1].
    fn at(&self, t: f64) -> f64 {
        self.parts
            .iter()
            .map(|(a, f, ph)| a * (std::f64::consts::TAU * f * t + ph).sin())
            .sum()
    }
}

/// Range of motion (degrees) used by the `mixed` scenario, per joint: (min, max) for each Euler angle.
fn mixed_rom_deg(joint: Joint) -> [(f64, f64); 3] {
    match joint {
        Joint::Wrist => [(-55.0, 60.0), (-15.0, 25.0), (-3.0, 3.0)],
        Joint::ThumbCmc => [(-5.0, 40.0), (-30.0, 10.0), (-8.0, 8.0)],
        Joint::ThumbMcp => [(0.0, 50.0), (-5.0, 5.0), (-4.0, 4.0)],
        Joint::ThumbIp => [(-5.0, 65.0), (-1.5, 1.5), (-1.5, 1.5)],
        Joint::Mcp(_) => [(-10.0, 80.0), (-12.0, 12.0), (-3.0, 3.0)],
        Joint::Pip(_) => [(0.0, 95.0), (-1.5, 1.5), (-1.5, 1.5)],
        Joint::Dip(_) => [(0.0, 65.0), (-1.5, 1.5), (-1.5, 1.5)],
    }
}

/// A playable motion: a kind plus the parameters it draws from its seed.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub kind: ScenarioKind,
    /// A left hand plays the mirror image of the right hand's motion (same clinical angles).
    side: Side,
    heading_rad: f64,
    mixed: Option<MixedMotion>,
    pinch_thumb_rad: [[f64; 3]; 3],
    assessment: Option<AssessmentPlay>,
    /// When the attachment check's steps began, scenario time (the scripted check: 0), and when
    /// the check before began (its fist plays until the new check begins).
    check_start_s: f64,
    check_earlier_s: f64,
    /// Fast moves and a varying pace over the mixed motion (`typical` and `harsh`).
    moves: Option<FastMoves>,
}

/// What the therapist asks of a live simulated patient ([`Scenario::live`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Instruction {
    /// Play this task of the assessment's protocol (again, on Redo).
    Task(String),
    /// Begin the attachment check's steps: flat and still, then slow fists.
    AttachmentCheck,
}

#[derive(Clone, Debug)]
struct MixedMotion {
    joints: Vec<[Sinusoids; 3]>,
    forearm_rot: [Sinusoids; 3],
    forearm_pos: [Sinusoids; 3],
}

/// Index finger posture of the pinch grip (MCP, PIP, DIP flexion), degrees.
const PINCH_INDEX_DEG: [f64; 3] = [45.0, 55.0, 25.0];

impl Scenario {
    pub fn new(kind: ScenarioKind, seed: u64, model: &HandModel) -> Scenario {
        Scenario::with_patient(kind, seed, model, &Player::HEALTHY)
    }

    /// A scenario whose assessment (if it is one) is played by `player`: its patient, its tremor,
    /// its wrist tasks only with the forearm sensor.
    pub fn with_patient(
        kind: ScenarioKind,
        seed: u64,
        model: &HandModel,
        player: &Player,
    ) -> Scenario {
        Scenario::played_on(kind, seed, model, player, &OppositionHand::model(model))
    }

    /// As [`Scenario::with_patient`], with the opposition postures (pinch, opposition tasks)
    /// solved on `hand`: the simulated subject's own, so its thumb meets its own fingertips.
    pub fn played_on(
        kind: ScenarioKind,
        seed: u64,
        model: &HandModel,
        player: &Player,
        hand: &OppositionHand,
    ) -> Scenario {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5CE7_A210);
        let heading_rad = rng.random_range(-0.5..0.5);
        let mixed = (kind == ScenarioKind::Mixed).then(|| MixedMotion {
            joints: Joint::all()
                .map(|_| {
                    [
                        Sinusoids::random(&mut rng, 3, 0.05, 0.45),
                        Sinusoids::random(&mut rng, 3, 0.05, 0.3),
                        Sinusoids::random(&mut rng, 2, 0.05, 0.2),
                    ]
                })
                .collect(),
            forearm_rot: std::array::from_fn(|_| Sinusoids::random(&mut rng, 3, 0.03, 0.25)),
            forearm_pos: std::array::from_fn(|_| Sinusoids::random(&mut rng, 3, 0.05, 0.4)),
        });
        Scenario {
            kind,
            side: model.side,
            heading_rad,
            mixed,
            // The posture is solved on the right hand; the left one mirrors it with the same angles.
            pinch_thumb_rad: solve_opposition_thumb(hand, Finger::Index, PINCH_INDEX_DEG),
            assessment: kind
                .protocol()
                .map(|p| AssessmentPlay::new(&p, player, hand)),
            check_start_s: 0.0,
            check_earlier_s: f64::INFINITY,
            moves: None,
        }
    }

    /// The movements of a realism level: the mixed motion gets its fast moves and varying pace,
    /// drawn from `seed` (other scenarios play as scripted).
    pub fn with_realism(mut self, p: &RealismParams, seed: u64) -> Scenario {
        if self.kind == ScenarioKind::Mixed {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xFA57_0000);
            self.moves = Some(FastMoves::draw(p, LEAD_IN_S, self.duration_s(), &mut rng));
        }
        self
    }

    /// The fast moves laid over this scenario (tests).
    pub fn fast_moves(&self) -> &[FastMove] {
        self.moves.as_ref().map_or(&[], |m| m.moves())
    }

    /// As [`Scenario::with_patient`], for a patient who follows instructions: an assessment plays
    /// each task when [`Scenario::instruct`] asks for it (the hand rests before), and the
    /// attachment check's steps begin when asked (the hand flat and still before).
    pub fn live(
        kind: ScenarioKind,
        seed: u64,
        model: &HandModel,
        player: &Player,
        hand: &OppositionHand,
    ) -> Scenario {
        let mut s = Scenario::played_on(kind, seed, model, player, hand);
        s.assessment = kind
            .protocol()
            .map(|p| AssessmentPlay::live(&p, player, hand, seed));
        s.check_start_s = f64::INFINITY;
        s
    }

    /// The therapist's instruction at scenario time `now_s`; `false` if this scenario does not
    /// follow it (a scripted one, another movement, a task its protocol does not have).
    pub fn instruct(&mut self, instruction: &Instruction, now_s: f64) -> bool {
        match (instruction, self.kind) {
            (Instruction::Task(id), _) => self
                .assessment
                .as_mut()
                .is_some_and(|a| a.instruct(id, now_s)),
            (Instruction::AttachmentCheck, ScenarioKind::AttachmentCheck) => {
                self.check_earlier_s = self.check_start_s;
                self.check_start_s = check_restart_s(self.check_start_s, now_s);
                true
            }
            (
                Instruction::AttachmentCheck,
                ScenarioKind::AssessmentArom | ScenarioKind::AssessmentProm,
            ) => {
                // The patient of an assessment does the check's steps too.
                let mut fist = PerJoint::splat([0.0; 3]);
                fist_angles(1.0, &mut fist);
                let fist_deg = fist.map(|a| a.map(f64::to_degrees));
                let phases = [
                    2.5,
                    CHECK_FIST_OPEN_S - 5.0,
                    2.5,
                    CHECK_PERIOD_S - CHECK_FIST_OPEN_S,
                ];
                self.assessment
                    .as_mut()
                    .is_some_and(|a| a.instruct_check(now_s, CHECK_FLAT_S, &fist_deg, 3, phases))
            }
            (Instruction::AttachmentCheck, _) => false,
        }
    }

    pub fn duration_s(&self) -> f64 {
        match &self.assessment {
            Some(a) => a.duration_s(),
            None => self.kind.natural_duration_s(),
        }
    }

    /// An assessment's tasks on the session's time line (empty for other scenarios).
    pub fn task_spans(&self) -> &[TaskSpan] {
        self.assessment.as_ref().map_or(&[], |a| a.spans())
    }

    /// The hand's pose at time `t_s` (seconds since the scenario started).
    pub fn pose(&self, t_s: f64) -> HandPose {
        let mut angles = PerJoint::splat([0.0f64; 3]);
        let mut world_from_forearm =
            DQuat::from_rotation_z(self.heading_rad) * palm_down_facing_north();
        let mut wrist_m = DVec3::new(0.0, 0.0, 0.9);
        match self.kind {
            ScenarioKind::Rest => {}
            ScenarioKind::AssessmentArom | ScenarioKind::AssessmentProm => {
                if let Some(a) = &self.assessment {
                    angles = a.angles_rad(t_s);
                }
            }
            ScenarioKind::PaperFig4 => fig4_angles(t_s, &mut angles),
            ScenarioKind::Fist => fist_angles(cycle(t_s, 4.0, 1.2), &mut angles),
            ScenarioKind::AttachmentCheck => {
                let start = if t_s < self.check_start_s {
                    self.check_earlier_s
                } else {
                    self.check_start_s
                };
                fist_angles(slow_fist(t_s - start), &mut angles);
            }
            ScenarioKind::Pinch => self.pinch_angles(t_s, &mut angles),
            ScenarioKind::Wrist => wrist_angles(t_s, &mut angles),
            ScenarioKind::RotateAll => {
                world_from_forearm = self.rotate_all_forearm(t_s, world_from_forearm);
            }
            ScenarioKind::Mixed => {
                let rest = world_from_forearm;
                let scripted_s = self.moves.as_ref().map_or(t_s, |m| m.warp(t_s, LEAD_IN_S));
                if let Some(m) = &self.mixed {
                    m.apply(
                        scripted_s,
                        &mut angles,
                        &mut world_from_forearm,
                        &mut wrist_m,
                    );
                }
                if let Some(m) = &self.moves {
                    m.apply(
                        t_s,
                        &mut angles,
                        &mut world_from_forearm,
                        &mut wrist_m,
                        rest,
                    );
                }
            }
        }
        if self.side == Side::Left {
            // Mirror the world across the east-west plane (x → −x), which leaves gravity and the
            // simulated Earth field unchanged: M · R · P with M = R_y(180°) · P in the world.
            world_from_forearm =
                DQuat::from_rotation_y(std::f64::consts::PI) * mirror_rotation(world_from_forearm);
            wrist_m.x = -wrist_m.x;
        }
        HandPose {
            wrist_m,
            world_from_forearm,
            joint_angles_rad: angles,
        }
    }

    /// The pinch grip closed by `cycle`: the index finger and the solved thumb, the other fingers
    /// following loosely.
    fn pinch_angles(&self, t_s: f64, angles: &mut PerJoint<[f64; 3]>) {
        let deg = f64::to_radians;
        let closed = cycle(t_s, 6.0, 1.5);
        for (k, a) in PINCH_INDEX_DEG.iter().enumerate() {
            angles[Finger::Index.joints()[k]][0] = deg(*a) * closed;
        }
        for (k, j) in Finger::Thumb.joints().into_iter().enumerate() {
            angles[j] = self.pinch_thumb_rad[k].map(|a| a * closed);
        }
        // Middle, ring and little follow loosely, as a relaxed hand does.
        for f in [Finger::Middle, Finger::Ring, Finger::Little] {
            angles[Joint::Mcp(f)][0] = deg(25.0) * closed;
            angles[Joint::Pip(f)][0] = deg(30.0) * closed;
            angles[Joint::Dip(f)][0] = deg(10.0) * closed;
        }
    }

    /// The forearm turned so that the field direction, seen from it, follows a spiral from near one
    /// pole to near the other (10 turns): every direction is visited once, as a careful calibration
    /// movement does.
    fn rotate_all_forearm(&self, t_s: f64, world_from_forearm: DQuat) -> DQuat {
        let deg = f64::to_radians;
        let span_s = self.duration_s() - 2.0 * LEAD_IN_S;
        let u = min_jerk((t_s - LEAD_IN_S) / span_s);
        let theta = deg(5.0) + deg(170.0) * u;
        let phi = std::f64::consts::TAU * 10.0 * u;
        let d = DVec3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        );
        let field = earth_field_enu_ut().normalize();
        // Start from the palm-down pose's own field direction so the motion starts smoothly.
        let start = world_from_forearm.inverse() * field;
        let d0 = DVec3::new(deg(5.0).sin(), 0.0, deg(5.0).cos());
        let align = DQuat::from_rotation_arc(d0, start);
        world_from_forearm * align * DQuat::from_rotation_arc(d, d0)
    }
}

impl MixedMotion {
    /// Every joint swinging across its range of motion and the forearm turning and moving, after a
    /// neutral lead-in.
    fn apply(
        &self,
        t_s: f64,
        angles: &mut PerJoint<[f64; 3]>,
        world_from_forearm: &mut DQuat,
        wrist_m: &mut DVec3,
    ) {
        let deg = f64::to_radians;
        let on = ramp(t_s, LEAD_IN_S, 3.0, 0.0, 1.0);
        for (j, sines) in Joint::all().zip(&self.joints) {
            let rom = mixed_rom_deg(j);
            for k in 0..3 {
                let (lo, hi) = rom[k];
                let mid = 0.5 * (lo + hi);
                let half = 0.5 * (hi - lo);
                // Neutral (0) during the lead-in, then swinging across the range of motion.
                let value = mid + half * sines[k].at(t_s);
                angles[j][k] = deg(value) * on;
            }
        }
        let r = &self.forearm_rot;
        *world_from_forearm = DQuat::from_rotation_z(on * deg(35.0) * r[0].at(t_s))
            * DQuat::from_rotation_x(on * deg(20.0) * r[1].at(t_s))
            * *world_from_forearm
            * DQuat::from_rotation_y(on * deg(60.0) * r[2].at(t_s));
        let p = &self.forearm_pos;
        *wrist_m += on
            * DVec3::new(
                0.10 * p[0].at(t_s),
                0.08 * p[1].at(t_s),
                0.06 * p[2].at(t_s),
            );
    }
}

/// Seed paper Fig. 4: DIP, then PIP, then MCP of the long fingers flexed to 90° and back in reverse
/// order.
fn fig4_angles(t_s: f64, angles: &mut PerJoint<[f64; 3]>) {
    let deg = f64::to_radians;
    let step = FIG4_MOVE_S + FIG4_HOLD_S;
    let up = |k: f64| ramp(t_s, FIG4_START_S + k * step, FIG4_MOVE_S, 0.0, 1.0);
    let dip = up(0.0) - up(5.0);
    let pip = up(1.0) - up(4.0);
    let mcp = up(2.0) - up(3.0);
    for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
        angles[Joint::Mcp(f)][0] = deg(90.0) * mcp;
        angles[Joint::Pip(f)][0] = deg(90.0) * pip;
        angles[Joint::Dip(f)][0] = deg(90.0) * dip;
    }
}

/// Wrist flexion/extension, then radial/ulnar deviation, then circumduction, 12 s each.
fn wrist_angles(t_s: f64, angles: &mut PerJoint<[f64; 3]>) {
    let deg = f64::to_radians;
    let on = ramp(t_s, LEAD_IN_S, 1.0, 0.0, 1.0);
    let w = std::f64::consts::TAU / 4.0;
    let tt = t_s - LEAD_IN_S;
    let phase1 = 1.0 - ramp(t_s, LEAD_IN_S + 12.0, 1.0, 0.0, 1.0);
    let phase2 =
        ramp(t_s, LEAD_IN_S + 12.0, 1.0, 0.0, 1.0) - ramp(t_s, LEAD_IN_S + 24.0, 1.0, 0.0, 1.0);
    let phase3 = ramp(t_s, LEAD_IN_S + 24.0, 1.0, 0.0, 1.0);
    let wr = Joint::Wrist;
    angles[wr][0] =
        on * (phase1 * deg(60.0) * (w * tt).sin() + phase3 * deg(35.0) * (w * tt).sin());
    angles[wr][1] = on
        * (phase2 * (deg(5.0) + deg(22.0) * (w * tt).sin()) + phase3 * deg(15.0) * (w * tt).cos());
}

/// When a check asked for at `now_s` begins, if the last began at `started_s`: now, or once the
/// fist the hand is making has opened (the hand never jumps).
fn check_restart_s(started_s: f64, now_s: f64) -> f64 {
    let u = now_s - started_s - CHECK_FLAT_S;
    if !u.is_finite() || u < 0.0 {
        return now_s;
    }
    let in_cycle = u % CHECK_PERIOD_S;
    if in_cycle < CHECK_FIST_OPEN_S {
        now_s + (CHECK_FIST_OPEN_S - in_cycle)
    } else {
        now_s
    }
}

/// Seconds into a check cycle at which the fist is open again.
const CHECK_FIST_OPEN_S: f64 = 6.5;

/// A repeating close/hold/open/hold cycle after the lead-in, as a value in [0, 1].
/// 0 (flat) to 1 (fist) for the attachment-check scenario.
fn slow_fist(t_s: f64) -> f64 {
    if t_s < CHECK_FLAT_S {
        return 0.0;
    }
    let u = (t_s - CHECK_FLAT_S) % CHECK_PERIOD_S;
    ramp(u, 0.0, 2.5, 0.0, 1.0) - ramp(u, 4.0, 2.5, 0.0, 1.0)
}

fn cycle(t_s: f64, period_s: f64, move_s: f64) -> f64 {
    if t_s < LEAD_IN_S {
        return 0.0;
    }
    let u = (t_s - LEAD_IN_S) % period_s;
    let hold = 0.5 * period_s - move_s;
    if u < move_s {
        min_jerk(u / move_s)
    } else if u < move_s + hold {
        1.0
    } else if u < 2.0 * move_s + hold {
        1.0 - min_jerk((u - move_s - hold) / move_s)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinch_posture_brings_thumb_tip_onto_index_tip() {
        let model = HandModel::average().unwrap();
        let s = Scenario::new(ScenarioKind::Pinch, 1, &model);
        // Mid-hold of the first pinch.
        let pose = s.pose(LEAD_IN_S + 2.0);
        let p = model.positions(&pose.world_from_segments(&model), pose.wrist_m);
        let d = (p.digit_points_m[0][3] - p.digit_points_m[1][3]).length();
        assert!(d < 0.002, "thumb-index tip distance {d} m");
        let open = model.positions(&s.pose(0.0).world_from_segments(&model), DVec3::ZERO);
        assert!((open.digit_points_m[0][3] - open.digit_points_m[1][3]).length() > 0.04);
    }

    #[test]
    fn paper_fig4_holds_dip_at_90_while_pip_and_mcp_flex() {
        let model = HandModel::average().unwrap();
        let s = Scenario::new(ScenarioKind::PaperFig4, 1, &model);
        let step = FIG4_MOVE_S + FIG4_HOLD_S;
        let dip = Joint::Dip(Finger::Index);
        let pip = Joint::Pip(Finger::Index);
        let mcp = Joint::Mcp(Finger::Index);
        let at = |t: f64| s.pose(t).joint_angles_rad;
        assert_eq!(at(1.0)[dip][0], 0.0);
        let held = at(FIG4_START_S + 2.0 * step + FIG4_MOVE_S + 1.0);
        for j in [dip, pip, mcp] {
            assert!((held[j][0].to_degrees() - 90.0).abs() < 1e-9);
        }
        assert!(at(s.duration_s() - 0.5)[dip][0].abs() < 1e-12);
    }

    #[test]
    fn mixed_motion_stays_within_its_range_of_motion() {
        let model = HandModel::average().unwrap();
        let s = Scenario::new(ScenarioKind::Mixed, 7, &model);
        for k in 0..600 {
            let pose = s.pose(k as f64 * 0.1);
            for j in Joint::all() {
                for (d, (lo, hi)) in mixed_rom_deg(j).iter().enumerate() {
                    let v = pose.joint_angles_rad[j][d].to_degrees();
                    assert!(
                        v >= lo.min(0.0) - 1e-9 && v <= hi.max(0.0) + 1e-9,
                        "{j:?} {d} {v}"
                    );
                }
            }
        }
    }
}
