//! The guided attachment check's steps, followed over a stream of instants (the live view's frames
//! or a recorded session replayed): the hand flat and still, then one slow fist and open again. Then
//! the analysis (`attachment::check_attachment`) runs on what was collected. One implementation for
//! the app and for `handmocap check`, so a recorded check gives the verdict a live one would.

use glam::DQuat;

use super::JointAngles;
use super::attachment::{CheckInput, SegmentCheck, check_attachment};
use crate::anatomy::{Finger, HandModel, Joint, PerSegment};

/// Stillness needed for the flat step, s.
pub const FLAT_HOLD_S: f64 = 1.5;
/// Fastest segment rotation (°/s) that still counts as still.
pub const STILL_DEG_S: f64 = 12.0;
/// Mean finger flexion (°) the fist must reach to count.
pub const FIST_MIN_DEG: f64 = 35.0;
/// Mean finger flexion (°) above which a still hand is not taken for flat (a held fist reads about
/// 90°; one tilted strip moves its MCP and PIP readings in opposite directions).
pub const FLAT_MAX_DEG: f64 = 45.0;
/// Stream time before which the flat step does not start (orientation filters settle), s.
pub const SETTLE_S: f64 = 3.0;
/// The check gives up waiting for a fist after this long, s.
pub const FIST_TIMEOUT_S: f64 = 20.0;
/// After this long in one step the check says what it is still waiting for, s.
pub const HINT_AFTER_S: f64 = 8.0;
/// The steps end after this many instants at most.
const MAX_SAMPLES: usize = 6000;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Step {
    #[default]
    Idle,
    Flat,
    Fist,
    Done,
}

/// The steps' state and what they collected.
#[derive(Clone, Debug, Default)]
pub struct CheckSteps {
    pub step: Step,
    samples: Vec<(f64, PerSegment<Option<DQuat>>)>,
    flexion: Vec<f64>,
    /// The flat step's stream times, once found.
    pub flat_s: Option<[f64; 2]>,
    /// The fist step's stream times, once done.
    pub fist_s: Option<[f64; 2]>,
    still_since: Option<f64>,
    step_start: Option<f64>,
    last_t: f64,
    /// Fastest segment rotation at the last instant (°/s).
    pub speed_deg_s: f64,
    /// Largest finger flexion reached in the fist step, relative to the flat hand (°).
    pub peak_deg: f64,
    /// The fingers' mean flexion (°) while the hand is still but not flat, for the hint.
    pub bent_deg: Option<f64>,
    /// Why the steps stopped early, in words.
    pub note: Option<String>,
}

/// Mean flexion (°) of the measured long-finger MCP and PIP joints.
pub fn finger_flexion(a: &JointAngles) -> Option<f64> {
    let v: Vec<f64> = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little]
        .into_iter()
        .flat_map(|f| [Joint::Mcp(f), Joint::Pip(f)])
        .filter_map(|j| a.get(j).map(|x| x[0].to_degrees()))
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

impl CheckSteps {
    /// Starts (or restarts) at the flat step.
    pub fn start(&mut self) {
        *self = CheckSteps {
            step: Step::Flat,
            ..CheckSteps::default()
        };
    }

    /// The instants collected so far: `(t_s, world_from_segment)`.
    pub fn samples(&self) -> &[(f64, PerSegment<Option<DQuat>>)] {
        &self.samples
    }

    /// How long the current step has run (s of stream time).
    pub fn step_elapsed_s(&self) -> f64 {
        self.step_start.map_or(0.0, |s| (self.last_t - s).max(0.0))
    }

    /// How far the current step is, 0..1: stillness held in the flat step, flexion reached in the
    /// fist step.
    pub fn progress(&self) -> f64 {
        match self.step {
            Step::Flat => self
                .still_since
                .map_or(0.0, |s| ((self.last_t - s) / FLAT_HOLD_S).clamp(0.0, 1.0)),
            Step::Fist => (self.peak_deg / FIST_MIN_DEG).clamp(0.0, 1.0),
            Step::Idle => 0.0,
            Step::Done => 1.0,
        }
    }

    /// Takes one instant (stream time, segment orientations, joint angles).
    pub fn push(
        &mut self,
        t_s: f64,
        world_from_segment: &PerSegment<Option<DQuat>>,
        angles: &JointAngles,
    ) {
        if !matches!(self.step, Step::Flat | Step::Fist) {
            return;
        }
        if let Some((t, _)) = self.samples.last()
            && t_s < *t
        {
            // A new stream (configuration applied, recording started): times restart.
            if self.step == Step::Flat {
                self.samples.clear();
                self.flexion.clear();
                self.still_since = None;
                self.step_start = None;
            } else {
                self.step = Step::Idle;
                self.note = Some(
                    "The stream restarted (new configuration or recording) during the fist: \
                     start the check again."
                        .into(),
                );
                return;
            }
        }
        self.last_t = t_s;
        self.step_start.get_or_insert(t_s);
        let speed = self.samples.last().map(|(t, prev)| {
            let dt = (t_s - t).max(1e-3);
            prev.values()
                .zip(world_from_segment.values())
                .filter_map(|(a, b)| Some(a.as_ref()?.angle_between(*b.as_ref()?)))
                .fold(0.0, f64::max)
                .to_degrees()
                / dt
        });
        self.speed_deg_s = speed.unwrap_or(0.0);
        self.samples.push((t_s, *world_from_segment));
        let flex = finger_flexion(angles);
        self.flexion.push(flex.unwrap_or(0.0));
        match self.step {
            Step::Flat => {
                let still = t_s >= SETTLE_S && speed.is_some_and(|s| s < STILL_DEG_S);
                let bent = flex.filter(|x| x.abs() > FLAT_MAX_DEG);
                self.bent_deg = bent.filter(|_| still);
                if !still || bent.is_some() {
                    self.still_since = None;
                } else {
                    let since = *self.still_since.get_or_insert(t_s);
                    if t_s - since >= FLAT_HOLD_S {
                        self.flat_s = Some([since, t_s]);
                        self.step = Step::Fist;
                        self.step_start = Some(t_s);
                    }
                }
            }
            Step::Fist => {
                let flat = self.flat_flexion();
                let rel = flex.unwrap_or(flat) - flat;
                self.peak_deg = self.peak_deg.max(rel);
                let opened = self.peak_deg >= FIST_MIN_DEG && rel < 0.3 * self.peak_deg;
                if opened || self.step_elapsed_s() > FIST_TIMEOUT_S {
                    self.step = Step::Done;
                }
            }
            Step::Idle | Step::Done => {}
        }
        if self.samples.len() > MAX_SAMPLES {
            self.step = Step::Done;
        }
    }

    fn flat_flexion(&self) -> f64 {
        let Some([a, b]) = self.flat_s else {
            return 0.0;
        };
        let v: Vec<f64> = self
            .samples
            .iter()
            .zip(&self.flexion)
            .filter(|((t, _), _)| *t >= a && *t <= b)
            .map(|(_, f)| *f)
            .collect();
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    }

    /// Runs the analysis once the steps are done (`None` before the flat step was found); sets
    /// [`Self::fist_s`].
    pub fn analyse(
        &mut self,
        model: &HandModel,
        expected: PerSegment<bool>,
    ) -> Option<Vec<SegmentCheck>> {
        let flat_s = self.flat_s?;
        let end = self.samples.last().map_or(flat_s[1], |(t, _)| *t);
        self.fist_s = Some([flat_s[1], end]);
        Some(check_attachment(&CheckInput {
            samples: &self.samples,
            flat_s,
            fist_s: [flat_s[1], end],
            model,
            expected,
        }))
    }

    /// What the current step is still waiting for, in words, once it has taken longer than
    /// [`HINT_AFTER_S`]; `None` before.
    pub fn waiting_for(&self) -> Option<String> {
        if self.step_elapsed_s() < HINT_AFTER_S {
            return None;
        }
        match self.step {
            Step::Flat => Some(match self.bent_deg {
                Some(deg) => format!(
                    "Waiting for a flat hand: the fingers read {deg:.0}° flexed; straighten them \
                     flat on the table."
                ),
                None => format!(
                    "Waiting for the hand to be still for {FLAT_HOLD_S:.1} s: the sensors still \
                     turn by up to {:.0}°/s (below {STILL_DEG_S:.0}°/s counts as still).",
                    self.speed_deg_s
                ),
            }),
            Step::Fist => Some(format!(
                "Waiting for a fist: the fingers bent {:.0}° so far, {FIST_MIN_DEG:.0}° are \
                 needed; then open the hand again.",
                self.peak_deg.max(0.0)
            )),
            Step::Idle | Step::Done => None,
        }
    }
}
