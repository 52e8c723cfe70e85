//! How far the simulated subject departs from the estimator's model: one level per recording
//! (`--realism ideal|typical|harsh`) and the magnitudes each level draws from. docs/SIMULATOR.md
//! lists every magnitude with its source; the numbers live here only.
//!
//! `ideal` is the simulator as it was before the levels: a subject who is the scaled average hand,
//! sensors rigid on the bone, gentle motion, one clock, a uniform field. The sensor chips' own
//! errors (noise, biases, gains, factory-calibration residuals) are [`super::SensorRealism`], a
//! separate switch.

/// How real the simulated subject, its skin, its movements, the clocks and the room are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Realism {
    /// The subject is the estimator's model, sensors sit rigidly on the bone, a uniform field.
    Ideal,
    /// Published mid-range magnitudes: a subject drawn around the average hand, skin that moves,
    /// fast movements now and then, a steel table in the room.
    #[default]
    Typical,
    /// A bad day in a clinic: the upper ends of the published magnitudes, a fast patient, a metal
    /// bed frame.
    Harsh,
}

impl Realism {
    pub const ALL: [Realism; 3] = [Realism::Ideal, Realism::Typical, Realism::Harsh];

    pub fn name(self) -> &'static str {
        match self {
            Realism::Ideal => "ideal",
            Realism::Typical => "typical",
            Realism::Harsh => "harsh",
        }
    }

    pub fn from_name(name: &str) -> Option<Realism> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }

    /// What a session recorded before the levels existed was simulated with.
    pub fn recorded_before_levels() -> Realism {
        Realism::Ideal
    }

    pub fn description(self) -> &'static str {
        match self {
            Realism::Ideal => "the subject is the model; sensors rigid on the bone",
            Realism::Typical => "an individual hand, moving skin, fast moves now and then",
            Realism::Harsh => "upper-end magnitudes, a fast patient, a metal bed frame",
        }
    }

    pub fn params(self) -> RealismParams {
        match self {
            Realism::Ideal => RealismParams::IDEAL,
            Realism::Typical => RealismParams::TYPICAL,
            Realism::Harsh => RealismParams::HARSH,
        }
    }
}

/// Every magnitude a level draws from. Standard deviations unless said otherwise; angles in
/// degrees, lengths in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RealismParams {
    // The subject (`subject.rs`).
    /// Relative spread of each segment's length beyond what hand length and breadth predict.
    pub segment_length_rel: f64,
    /// Spread of each joint centre from the model's, per axis, m.
    pub joint_centre_m: f64,
    /// Tilt of each joint's axes from the model's (wrist, MCP, PIP, DIP, thumb MCP and IP), °.
    pub axis_tilt_deg: f64,
    /// Thumb CMC: how far its flexion and abduction axes are from orthogonal, ° (mean), and how far
    /// apart they pass, m (mean); each drawn ±30 %.
    pub cmc_non_orthogonal_deg: f64,
    pub cmc_axis_offset_m: f64,
    /// Spread of each digit's neutral direction in the hand (splay, rotation), °.
    pub digit_neutral_deg: f64,
    /// DIP follows PIP in free motion: DIP = ratio · PIP, ratio drawn per finger (mean, spread);
    /// `None`: joints move independently as scripted.
    pub dip_pip_ratio: Option<(f64, f64)>,
    /// MCP ab/adduction range shrinks linearly to 0 at this MCP flexion, ° (`None`: no narrowing).
    pub mcp_abduction_zero_at_deg: Option<f64>,
    /// The flat hand on the table: mean and spread of MCP, PIP and DIP flexion (negative:
    /// hyperextension), ° (thumb MCP and IP take the PIP and DIP values).
    pub flat_mean_deg: [f64; 3],
    pub flat_spread_deg: [f64; 3],
    /// An impaired hand keeps this share of each extension deficit when the therapist holds it
    /// flat (a fixed contracture; the rest is spastic and yields to the stretch).
    pub contracture_share: f64,

    // Skin, strip and cable (`skin.rs`).
    /// A finger sensor's rotation on its bone per unit of the neighbouring joints' flexion: the
    /// share of the distal joint's flexion it follows and of the proximal joint's it lags, so a
    /// joint reads `1 − a − b` of its angle (mean per joint MCP, PIP, DIP, drawn ±40 %).
    pub skin_under_read: [f64; 3],
    /// Sliding of a sensor along its segment per radian of neighbouring flexion, m/rad.
    pub skin_slide_m_per_rad: f64,
    /// Twist of a strip about the finger's long axis per radian of its proximal joint, °/rad (spread).
    pub strip_twist_deg_per_rad: f64,
    /// The soft tissue under a sensor: natural frequency, Hz; damping ratio; rotation per angular
    /// acceleration of the bone, rad per rad/s²; translation per linear acceleration, m per m/s².
    pub wobble_hz: f64,
    pub wobble_damping: f64,
    pub wobble_rad_per_rad_s2: f64,
    pub wobble_m_per_m_s2: f64,
    /// The strip's cable to the next sensor is slack until the next joint flexes past
    /// `cable_slack_deg`, then tilts the sensor by `cable_deg_per_rad` per radian beyond.
    pub cable_slack_deg: f64,
    pub cable_deg_per_rad: f64,

    // Movements (`scenario.rs`).
    /// Pace that varies: the scripted time runs `1 ± pace_spread` as fast, slowly varying.
    pub pace_spread: f64,
    /// Fast moves in the mixed motion: one every this many seconds (`None`: none).
    pub fast_every_s: Option<f64>,
    /// A fast fist closes in this many seconds.
    pub fast_fist_close_s: f64,
    /// Tapping: frequency, Hz, and MCP amplitude, °.
    pub tap_hz: f64,
    pub tap_deg: f64,
    /// The hand set down on the table: speed at contact, m/s; stopped within this many seconds.
    pub set_down_m_s: f64,
    pub set_down_stop_s: f64,

    // Time and field (`imu_chip.rs`, `field.rs`).
    /// Steel in the room (table, bed frame): spread of the field it adds across the space the hand
    /// moves in, µT.
    pub room_field_ut: f64,
    /// Gyroscope bias warm-up: its change over the chips' 3 °C warm-up after power-on (time
    /// constant 10 min), °/s (spread per axis).
    pub gyr_warmup_dps: f64,
    /// Cross-axis sensitivity of gyroscope and accelerometer (spread of each off-diagonal term).
    pub cross_axis: f64,
    /// Each chip's sample clock off nominal (spread, a fraction; within the datasheet's ±1 %).
    pub chip_clock: f64,
    /// The base unit's own clock (its crystal) off true time, parts per million (spread).
    pub unit_clock_ppm: f64,
}

impl RealismParams {
    pub const IDEAL: RealismParams = RealismParams {
        segment_length_rel: 0.0,
        joint_centre_m: 0.0,
        axis_tilt_deg: 0.0,
        cmc_non_orthogonal_deg: 0.0,
        cmc_axis_offset_m: 0.0,
        digit_neutral_deg: 0.0,
        dip_pip_ratio: None,
        mcp_abduction_zero_at_deg: None,
        flat_mean_deg: [0.0; 3],
        flat_spread_deg: [0.0; 3],
        contracture_share: 0.0,
        skin_under_read: [0.0; 3],
        skin_slide_m_per_rad: 0.0,
        strip_twist_deg_per_rad: 0.0,
        wobble_hz: 12.0,
        wobble_damping: 0.3,
        wobble_rad_per_rad_s2: 0.0,
        wobble_m_per_m_s2: 0.0,
        cable_slack_deg: 45.0,
        cable_deg_per_rad: 0.0,
        pace_spread: 0.0,
        fast_every_s: None,
        fast_fist_close_s: 0.25,
        tap_hz: 4.0,
        tap_deg: 25.0,
        set_down_m_s: 0.0,
        set_down_stop_s: 0.01,
        room_field_ut: 0.0,
        gyr_warmup_dps: 0.0,
        cross_axis: 0.005,
        chip_clock: 0.0,
        unit_clock_ppm: 0.0,
    };

    pub const TYPICAL: RealismParams = RealismParams {
        segment_length_rel: 0.025,
        joint_centre_m: 0.0014,
        axis_tilt_deg: 3.0,
        cmc_non_orthogonal_deg: 10.0,
        cmc_axis_offset_m: 0.0014,
        digit_neutral_deg: 2.0,
        dip_pip_ratio: Some((0.67, 0.08)),
        mcp_abduction_zero_at_deg: Some(90.0),
        flat_mean_deg: [-2.0, 0.0, 0.0],
        flat_spread_deg: [1.5, 1.0, 1.0],
        contracture_share: 0.3,
        skin_under_read: [0.03, 0.02, 0.11],
        skin_slide_m_per_rad: 0.001,
        strip_twist_deg_per_rad: 1.0,
        wobble_hz: 12.0,
        wobble_damping: 0.3,
        wobble_rad_per_rad_s2: 2.0e-5,
        wobble_m_per_m_s2: 1.0e-5,
        cable_slack_deg: 45.0,
        cable_deg_per_rad: 1.0,
        pace_spread: 0.15,
        fast_every_s: Some(12.0),
        fast_fist_close_s: 0.25,
        tap_hz: 4.0,
        tap_deg: 25.0,
        set_down_m_s: 0.3,
        set_down_stop_s: 0.012,
        room_field_ut: 1.5,
        gyr_warmup_dps: 0.3,
        cross_axis: 0.007,
        chip_clock: 0.003,
        unit_clock_ppm: 20.0,
    };

    pub const HARSH: RealismParams = RealismParams {
        segment_length_rel: 0.05,
        joint_centre_m: 0.003,
        axis_tilt_deg: 6.0,
        cmc_non_orthogonal_deg: 14.5,
        cmc_axis_offset_m: 0.003,
        digit_neutral_deg: 4.0,
        dip_pip_ratio: Some((0.67, 0.15)),
        mcp_abduction_zero_at_deg: Some(70.0),
        flat_mean_deg: [-6.0, -2.0, 0.0],
        flat_spread_deg: [4.0, 2.0, 2.0],
        contracture_share: 0.6,
        skin_under_read: [0.06, 0.05, 0.18],
        skin_slide_m_per_rad: 0.003,
        strip_twist_deg_per_rad: 2.5,
        wobble_hz: 10.0,
        wobble_damping: 0.2,
        wobble_rad_per_rad_s2: 5.0e-5,
        wobble_m_per_m_s2: 2.5e-5,
        cable_slack_deg: 30.0,
        cable_deg_per_rad: 2.5,
        pace_spread: 0.3,
        fast_every_s: Some(6.0),
        fast_fist_close_s: 0.15,
        tap_hz: 5.0,
        tap_deg: 30.0,
        set_down_m_s: 0.6,
        set_down_stop_s: 0.008,
        room_field_ut: 4.0,
        gyr_warmup_dps: 1.0,
        cross_axis: 0.02,
        chip_clock: 0.006,
        unit_clock_ppm: 50.0,
    };
}
