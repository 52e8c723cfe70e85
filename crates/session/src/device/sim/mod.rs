//! The simulated base unit: the firmware core (`handmocap-firmware`) on a simulated board with
//! register-level MPU9250/AK8963 models, and a simulated person's hand driven by scripted scenarios,
//! as far from the estimator's model as its realism level says (docs/SIMULATOR.md). It speaks the
//! real wire protocol through [`SimTransport`], so everything above the transport cannot tell it
//! from hardware.

mod assessment;
mod base_unit;
mod fast_moves;
mod faults;
mod field;
mod imu_chip;
mod motion;
mod opposition;
mod realism;
mod scenario;
mod sim_log;
mod skin;
mod subject;
mod trajectory;
mod transport;
mod truth;

pub use assessment::{
    LEAD_IN_S as ASSESSMENT_LEAD_IN_S, PatientKind, PatientProfile, Player, TREMOR_DEG, TaskSpan,
};
pub use base_unit::{POLL_TICKS, SimBaseUnit, TX_DATA_LIMIT};
pub use fast_moves::{FastMove, MoveKind};
pub use faults::{FaultPlan, FaultSpecError, Window};
pub use field::{
    EARTH_DIP_DEG, EARTH_FIELD_UT, MagneticDisturbance, RoomField, earth_field_enu_ut,
};
pub use imu_chip::{FIFO_RECORDS, SensorErrors, SensorRealism};
pub use motion::{Body, GRAVITY_M_S2};
pub use opposition::OppositionHand;
pub use realism::{Realism, RealismParams};
pub use scenario::{Instruction, Scenario, ScenarioKind};
pub use sim_log::{ImuLog, SimLog};
pub use subject::{Subject, SubjectPose};
pub use trajectory::HandPose;
pub use transport::{HOST_QUEUE_BYTES, Pacing, SimClock, SimTransport, UnitRef, received_bytes};
pub use truth::{TruthLog, TruthRow, truth_columns};

use handmocap_core::anatomy::{Finger, HandModel, HandModelError, SensorLayoutError, Side};

/// Everything that defines a simulated session. Same config and seed give the same bytes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimConfig {
    pub scenario: ScenarioKind,
    pub seed: u64,
    /// For each strip port, the finger its strip is taped to (`None`: no strip in that port).
    pub strip_fingers: [Option<Finger>; 5],
    pub forearm: bool,
    /// Which hand wears the sensors; a left hand plays the mirror image of each scenario.
    #[serde(default)]
    pub side: Side,
    pub hand_length_m: f64,
    pub hand_breadth_m: f64,
    pub realism: SensorRealism,
    /// How far the simulated subject, its skin, its movements and the room depart from the
    /// estimator's model (docs/SIMULATOR.md). Sessions recorded before the levels: `ideal`.
    #[serde(default = "Realism::recorded_before_levels")]
    pub realism_level: Realism,
    /// Magnitudes instead of the level's (tests that switch one effect off or on).
    #[serde(skip)]
    pub realism_params: Option<Box<RealismParams>>,
    /// A ferromagnetic object comes near the hand for the middle third of the scenario.
    pub magnetic_disturbance: bool,
    /// How close that object comes to the wrist, m (`None`: 8 cm).
    #[serde(default)]
    pub disturbance_closest_m: Option<f64>,
    pub faults: FaultPlan,
    /// Sensors taped on turned about their segment's long axis: (IMU, degrees). The strip's flash
    /// calibration does not know, as with a real strip that slipped.
    #[serde(default)]
    pub rotated_sensors: Vec<(handmocap_protocol::ImuId, f64)>,
    /// Sensors magnetised since their strip's factory calibration: (IMU, extra hard iron in µT,
    /// sensor axes). The flash calibration does not know; a magnetometer calibration finds it.
    #[serde(default)]
    pub magnetised_sensors: Vec<(handmocap_protocol::ImuId, [f64; 3])>,
    /// Keep every produced raw sample in the log (tests).
    #[serde(skip)]
    pub keep_raw: bool,
    /// Record ground truth at 100 Hz while streaming.
    #[serde(skip)]
    pub record_truth: bool,
    /// Who plays an assessment scenario (docs/ASSESSMENT.md, the impairment model).
    #[serde(default)]
    pub patient: PatientKind,
    /// A tremor of the patient's fingers at this frequency, Hz.
    #[serde(default)]
    pub tremor_hz: Option<f64>,
    /// The simulated patient lives on the unit's own clock and follows the therapist (the app):
    /// the hand goes on moving when the stream restarts, an assessment plays each task when told
    /// ([`Instruction`]), the attachment check's steps begin when told. `false` (recordings made
    /// by `record`, tests): the scenario's script from stream start.
    #[serde(default)]
    pub live: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            scenario: ScenarioKind::Mixed,
            seed: 1,
            strip_fingers: Finger::ALL.map(Some),
            forearm: true,
            side: Side::Right,
            hand_length_m: 0.185,
            hand_breadth_m: 0.085,
            realism: SensorRealism::Realistic,
            realism_level: Realism::Typical,
            realism_params: None,
            magnetic_disturbance: false,
            disturbance_closest_m: None,
            faults: FaultPlan::default(),
            rotated_sensors: Vec::new(),
            magnetised_sensors: Vec::new(),
            keep_raw: false,
            record_truth: false,
            patient: PatientKind::Healthy,
            tremor_hz: None,
            live: false,
        }
    }
}

impl SimConfig {
    /// Strips on exactly these fingers, each in the port of the same number (thumb = port 1).
    pub fn with_strips(mut self, fingers: &[Finger]) -> SimConfig {
        self.strip_fingers = Finger::ALL.map(|f| fingers.contains(&f).then_some(f));
        self
    }

    /// The hand model of this configuration (its size and side).
    pub fn model(&self) -> Result<handmocap_core::anatomy::HandModel, HandModelError> {
        Ok(
            handmocap_core::anatomy::HandModel::scaled(self.hand_length_m, self.hand_breadth_m)?
                .for_side(self.side),
        )
    }

    /// The scenario this configuration plays (an assessment by its patient).
    pub fn scenario(&self) -> Result<Scenario, HandModelError> {
        let player = Player {
            patient: self.patient,
            tremor_hz: self.tremor_hz,
            forearm: self.forearm,
            contracture_share: self.level_params().contracture_share,
        };
        let model = self.model()?;
        // The subject's thumb meets the subject's own fingertips.
        let hand = if self.level_params() == RealismParams::IDEAL {
            OppositionHand::model(&model)
        } else {
            OppositionHand::Subject(Box::new(self.drawn_subject(&model).0.right()))
        };
        let scenario = if self.live {
            Scenario::live(self.scenario, self.seed, &model, &player, &hand)
        } else {
            Scenario::played_on(self.scenario, self.seed, &model, &player, &hand)
        };
        Ok(scenario.with_realism(&self.level_params(), self.seed))
    }

    /// The simulated person of this configuration: a subject, skin and room drawn from the seed
    /// at the realism level (at `ideal`: the model itself, rigid sensors, a uniform field).
    pub fn body(&self) -> Result<Body, HandModelError> {
        let model = self.model()?;
        let p = self.level_params();
        if p == RealismParams::IDEAL {
            return Ok(Body::ideal(&model));
        }
        let (subject, mut rng) = self.drawn_subject(&model);
        Ok(Body {
            subject,
            skin: skin::Skin::draw(&p, model.side, &mut rng),
            room: match model.side {
                Side::Right => RoomField::steel_frame(p.room_field_ut, &mut rng),
                Side::Left => RoomField::steel_frame(p.room_field_ut, &mut rng).mirrored(),
            },
        })
    }

    /// The subject drawn from the seed for `model`, and the generator the rest of the body is
    /// drawn from after it.
    fn drawn_subject(&self, model: &HandModel) -> (Subject, rand_xoshiro::Xoshiro256PlusPlus) {
        let mut rng = <rand_xoshiro::Xoshiro256PlusPlus as rand::SeedableRng>::seed_from_u64(
            self.seed ^ 0x5B1E_C700,
        );
        (Subject::draw(model, &self.level_params(), &mut rng), rng)
    }

    /// The magnitudes this configuration simulates: its level's, unless overridden.
    pub fn level_params(&self) -> RealismParams {
        self.realism_params
            .as_deref()
            .copied()
            .unwrap_or_else(|| self.realism_level.params())
    }

    /// How long this configuration's scenario naturally runs, s.
    pub fn natural_duration_s(&self) -> f64 {
        self.scenario()
            .map_or(self.scenario.natural_duration_s(), |s| s.duration_s())
    }
}

/// The simulator could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    HandModel(#[from] HandModelError),
    #[error(transparent)]
    Layout(#[from] SensorLayoutError),
    #[error("cannot start the simulated unit's thread: {0}")]
    Thread(String),
}
