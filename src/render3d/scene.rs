//! What is drawn: the posed hand as a skinned mesh (each bone's motion and colour), an optional
//! translucent ghost hand, the sensors as instanced boxes where the software believes they sit, and
//! the points the camera frames and the ground shadow uses. Built on the CPU from a
//! [`HandReconstruction`]; knows nothing of wgpu.

use std::sync::Arc;

use glam::{DQuat, DVec3, Mat4, Quat, Vec3};

use handmocap_core::anatomy::{
    Finger, HandModel, Joint, PerSegment, Segment, SensorLayout, Side, joint_rotation,
};
use handmocap_core::kinematics::{HandReconstruction, JointAngles, MountingEstimate};

use super::skin::{self, BONES, DualQuat, SkinMesh, bone_index};

/// sRGB colour of the skin of segments whose pose comes from measured angles (a neutral skin tone).
pub const MEASURED_SRGB: [u8; 3] = [222, 170, 138];
/// sRGB colour of segments drawn in their neutral pose because nothing measures them.
pub const UNMEASURED_SRGB: [u8; 3] = [150, 152, 158];
/// sRGB colour of the IMU boxes when no state is shown.
pub const SENSOR_SRGB: [u8; 3] = [44, 48, 56];
/// sRGB colour of the opaque background.
pub const BACKGROUND_SRGB: [u8; 3] = [28, 32, 40];
/// sRGB colour of the ground plane under the hand (it fades into the background).
pub const GROUND_SRGB: [u8; 3] = [52, 58, 70];
/// sRGB colour of the faint ground grid lines.
pub const GRID_SRGB: [u8; 3] = [66, 74, 88];
/// sRGB colour and opacity of the ghost hand (an expected pose over the live one).
pub const GHOST_SRGB: [u8; 3] = [150, 205, 255];
pub const GHOST_ALPHA: f32 = 0.32;

/// Which unit mesh a primitive instances (see the module docs of `mesh`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Shape {
    /// Radius 1, axis +y from 0 to 1, open ends.
    Cylinder,
    /// Radius 1 around the origin.
    Sphere,
    /// Side 1 around the origin.
    Cube,
}

/// One instance: a unit shape placed in the world (metres, ENU) by an affine matrix, in one colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    pub shape: Shape,
    pub world_from_unit: Mat4,
    /// sRGB-encoded colour; lighting is done in linear space by the shader.
    pub srgb: [u8; 3],
}

/// What a sensor box says by its colour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SensorState {
    /// Streaming, nothing to report (dark).
    #[default]
    Plain,
    /// Streaming well, or passed the attachment check (green).
    Ok,
    /// Not checked yet in the running check (light blue).
    Waiting,
    /// The check found a problem with it (red).
    NeedsFixing,
    /// Its magnetometer sees a disturbed field (amber).
    Disturbed,
    /// Its accelerometer or gyroscope hit full scale (orange).
    Saturated,
    /// Its data is not arriving (red).
    Lost,
}

impl SensorState {
    pub fn srgb(self) -> [u8; 3] {
        match self {
            SensorState::Plain => SENSOR_SRGB,
            SensorState::Ok => [62, 178, 98],
            SensorState::Waiting => [150, 170, 200],
            SensorState::NeedsFixing | SensorState::Lost => [222, 52, 58],
            SensorState::Disturbed => [236, 178, 40],
            SensorState::Saturated => [240, 118, 30],
        }
    }

    /// The colour's meaning, for legends.
    pub fn words(self) -> &'static str {
        match self {
            SensorState::Plain => "sensor",
            SensorState::Ok => "ok",
            SensorState::Waiting => "not checked yet",
            SensorState::NeedsFixing => "needs fixing",
            SensorState::Disturbed => "magnetic field disturbed",
            SensorState::Saturated => "at full scale",
            SensorState::Lost => "no data",
        }
    }
}

/// A sensor to draw on a segment: its state and where the software believes it sits, as the rotation
/// from the nominal mounting to the estimated one in the segment's frame
/// (`segment_from_sensor_estimated · segment_from_sensor_nominal⁻¹`; identity = nominal).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorMark {
    pub state: SensorState,
    pub correction: DQuat,
    /// Drawn larger, for the sensor a message is about.
    pub highlight: bool,
}

impl SensorMark {
    pub fn nominal(state: SensorState) -> SensorMark {
        SensorMark {
            state,
            correction: DQuat::IDENTITY,
            highlight: false,
        }
    }
}

/// What to draw besides the posed hand.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneOptions {
    /// A sensor per segment, `None` for none. [`SceneOptions::measured`] puts a plain one on every
    /// measured segment.
    pub sensors: PerSegment<Option<SensorMark>>,
    /// An expected pose drawn as a translucent hand over the posed one.
    pub ghost: Option<HandReconstruction>,
}

impl SceneOptions {
    /// Draws every sensor where `mounting` (a calibration of the sensors on their segments) puts it
    /// rather than at the nominal layout.
    pub fn set_mounting(&mut self, mounting: &MountingEstimate) {
        let Ok(layout) = SensorLayout::nominal() else {
            return;
        };
        for s in Segment::all() {
            if let Some(mark) = self.sensors[s].as_mut() {
                let estimated = mounting.sensor_from_segment[s].inverse();
                mark.correction = (estimated * layout.segment_from_sensor(s).inverse()).normalize();
            }
        }
    }

    /// A plain sensor on every measured segment, no ghost.
    pub fn measured(r: &HandReconstruction) -> SceneOptions {
        SceneOptions {
            sensors: PerSegment::from_fn(|s| {
                r.measured[s].then_some(SensorMark::nominal(SensorState::Plain))
            }),
            ghost: None,
        }
    }
}

/// How a 3D view holds the hand.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Hold {
    /// As it is in the world (north, up): the whole arm moves.
    #[default]
    World,
    /// The back of the hand held still, palm down: only the digits move.
    Hand,
    /// The forearm held still: the wrist and the digits move.
    Forearm,
}

impl Hold {
    pub const ALL: [Hold; 3] = [Hold::World, Hold::Hand, Hold::Forearm];

    pub fn words(self) -> &'static str {
        match self {
            Hold::World => "World",
            Hold::Hand => "Hand still",
            Hold::Forearm => "Forearm still",
        }
    }
}

/// Palm down, fingers to the north: the held hand's orientation.
pub fn palm_down() -> DQuat {
    DQuat::from_mat3(&glam::DMat3::from_cols(
        DVec3::NEG_Z,
        DVec3::NEG_Y,
        DVec3::NEG_X,
    ))
}

/// The back of the hand's orientation to draw with, under `hold`.
pub fn held_hand(hold: Hold, side: Side, world_from_hand: DQuat, angles: &JointAngles) -> DQuat {
    match hold {
        Hold::World => world_from_hand,
        Hold::Hand => palm_down(),
        Hold::Forearm => {
            let wrist = angles.get(Joint::Wrist).unwrap_or([0.0; 3]);
            (palm_down() * joint_rotation(side, wrist)).normalize()
        }
    }
}

/// A skin posed for drawing: the mesh, each bone's motion from the bind pose, each bone's colour and
/// the opacity.
#[derive(Clone, Debug)]
pub struct SkinPose {
    pub mesh: Arc<SkinMesh>,
    pub bones: [DualQuat; BONES],
    pub srgb: [[u8; 3]; BONES],
    pub alpha: f32,
}

impl PartialEq for SkinPose {
    fn eq(&self, other: &SkinPose) -> bool {
        Arc::ptr_eq(&self.mesh, &other.mesh)
            && self.bones == other.bones
            && self.srgb == other.srgb
            && self.alpha == other.alpha
    }
}

/// A sphere that casts the soft contact shadow on the ground (m, world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Occluder {
    pub centre_m: Vec3,
    pub radius_m: f32,
}

/// How many skin vertices framing looks at.
const FRAME_SAMPLES: usize = 1500;

/// Most occluders the shader takes.
pub const MAX_OCCLUDERS: usize = 24;

/// The posed hand ready to draw: the skinned hand (and a ghost), the sensors as boxes, and what the
/// camera frames and the ground shadow needs.
#[derive(Clone, Debug, PartialEq)]
pub struct HandScene {
    skin: Option<SkinPose>,
    ghost: Option<SkinPose>,
    primitives: Vec<Primitive>,
    occluders: Vec<Occluder>,
    /// Points of the hand (joints, tips, sensors) with a radius around each: what framing must show.
    frame_points: Vec<(Vec3, f32)>,
    world_from_hand: Quat,
    side: Side,
    min_m: Vec3,
    max_m: Vec3,
}

/// Sensor box sizes (m) along the segment's x (thickness), y (length), z (width).
const DIGIT_SENSOR_SIZE_M: Vec3 = Vec3::new(0.0034, 0.011, 0.0095);
const HAND_SENSOR_SIZE_M: Vec3 = Vec3::new(0.009, 0.034, 0.028);
const FOREARM_SENSOR_SIZE_M: Vec3 = Vec3::new(0.008, 0.032, 0.027);
/// Skin half-thickness (m) under the back-of-hand and forearm sensors.
const HAND_SKIN_M: f32 = 0.0125;
const FOREARM_SKIN_M: f32 = 0.0165;

fn v(p: DVec3) -> Vec3 {
    p.as_vec3()
}

fn skin_pose(
    model: &HandModel,
    r: &HandReconstruction,
    colour: impl Fn(Segment) -> [u8; 3],
    alpha: f32,
) -> SkinPose {
    let mesh = SkinMesh::for_model(model);
    let bones = mesh.bone_motions(r);
    let mut srgb = [UNMEASURED_SRGB; BONES];
    for s in Segment::all() {
        srgb[bone_index(s)] = colour(s);
    }
    SkinPose {
        mesh,
        bones,
        srgb,
        alpha,
    }
}

/// What framing and the shadow see of the hand: the wrist, every digit point and the palm's middle
/// as framing points and occluders (the digits' bases frame but do not shade), and the forearm
/// stump's end, which also shades.
fn hand_outline(
    model: &HandModel,
    r: &HandReconstruction,
) -> (Vec<(Vec3, f32)>, Vec<Occluder>, Vec3) {
    let p = &r.positions;
    let wrist = v(p.wrist_m);
    let hand_radius = 0.028 * (model.hand_breadth_m / 0.085) as f32;
    let mut frame_points = vec![(wrist, hand_radius)];
    let mut occluders = vec![Occluder {
        centre_m: wrist,
        radius_m: hand_radius,
    }];
    let knuckles: Vec3 = p.digit_points_m[1..].iter().map(|d| v(d[0])).sum::<Vec3>() / 4.0;
    let palm = 0.5 * (wrist + knuckles);
    occluders.push(Occluder {
        centre_m: palm,
        radius_m: hand_radius,
    });
    frame_points.push((palm, hand_radius));
    for finger in Finger::ALL {
        for (k, &pt) in p.digit_points_m[finger.index()].iter().enumerate() {
            let r = skin::digit_radius_m(model, finger, k.min(2));
            frame_points.push((v(pt), r));
            if k > 0 {
                occluders.push(Occluder {
                    centre_m: v(pt),
                    radius_m: r,
                });
            }
        }
    }
    let forearm = r.world_from_segment[Segment::Forearm].as_quat().normalize();
    let stump_end = wrist + forearm * Vec3::Y * 0.075;
    // The wrist and the forearm stump are framed too, and the base unit's box on the back of the
    // hand, so no view cuts them.
    frame_points.push((stump_end, FOREARM_SKIN_M * 1.4));
    frame_points.push((
        v(p.sensors_m[Segment::Hand]),
        HAND_SKIN_M + HAND_SENSOR_SIZE_M.x + 0.5 * HAND_SENSOR_SIZE_M.length(),
    ));
    occluders.push(Occluder {
        centre_m: stump_end,
        radius_m: FOREARM_SKIN_M * 1.4,
    });
    occluders.truncate(MAX_OCCLUDERS);
    (frame_points, occluders, stump_end)
}

/// A sensor's box on the skin of `seg`, where the software believes it sits: its transform from the
/// unit cube, its centre and its size (m).
fn sensor_box(
    model: &HandModel,
    r: &HandReconstruction,
    seg: Segment,
    mark: &SensorMark,
) -> (Mat4, Vec3, Vec3) {
    let p = &r.positions;
    let wrist = v(p.wrist_m);
    let (origin, skin, size) = match seg {
        Segment::Forearm => (wrist, FOREARM_SKIN_M, FOREARM_SENSOR_SIZE_M),
        Segment::Hand => (wrist, HAND_SKIN_M, HAND_SENSOR_SIZE_M),
        Segment::Digit(f, pos) => (
            v(p.digit_points_m[f.index()][pos.index()]),
            skin::digit_radius_m(model, f, pos.index()),
            DIGIT_SENSOR_SIZE_M,
        ),
    };
    let qs = r.world_from_segment[seg].as_quat().normalize();
    let corr = mark.correction.as_quat().normalize();
    // In the segment's frame: the point on the bone's axis under the sensor, and the way out to the
    // skin (dorsal, −x, at nominal), turned by the correction.
    let local = qs.inverse() * (v(p.sensors_m[seg]) - origin);
    let axis_point = Vec3::new(0.0, local.y, local.z);
    let out = (-local.x).max(skin + 0.5 * size.x);
    let scale = if mark.highlight { 1.35 } else { 1.0 };
    let centre_local = axis_point + corr * Vec3::new(-out - 0.5 * (scale - 1.0) * size.x, 0.0, 0.0);
    let centre = origin + qs * centre_local;
    let m = Mat4::from_scale_rotation_translation(size * scale, qs * corr, centre);
    (m, centre, size)
}

impl HandScene {
    /// The posed hand of `model` with a plain sensor on every measured segment.
    pub fn from_reconstruction(model: &HandModel, r: &HandReconstruction) -> HandScene {
        HandScene::new(model, r, &SceneOptions::measured(r))
    }

    /// The posed hand of `model` (the model `r` was reconstructed with): measured segments in skin
    /// tone, the others grey; the sensors and ghost of `options`.
    pub fn new(model: &HandModel, r: &HandReconstruction, options: &SceneOptions) -> HandScene {
        let skin = skin_pose(
            model,
            r,
            |s| {
                if r.measured[s] {
                    MEASURED_SRGB
                } else {
                    UNMEASURED_SRGB
                }
            },
            1.0,
        );
        let ghost = options
            .ghost
            .as_ref()
            .map(|g| skin_pose(model, g, |_| GHOST_SRGB, GHOST_ALPHA));
        let mut b = Builder::default();
        let q = |s: Segment| r.world_from_segment[s].as_quat().normalize();
        let (mut frame_points, occluders, stump_end) = hand_outline(model, r);
        for &(c, r) in &frame_points {
            b.include(c, r);
        }
        // Framing keeps the skin itself in view (a sample of it), not the joints' centres.
        let sample = skin.mesh.posed_hand_sample(&skin.bones, FRAME_SAMPLES);
        if !sample.is_empty() {
            frame_points = sample.into_iter().map(|p| (p, 0.0)).collect();
        }
        b.include(stump_end, FOREARM_SKIN_M * 1.6);
        // Sensors: a box on the skin where the software believes each sits.
        for seg in Segment::all() {
            let Some(mark) = options.sensors[seg] else {
                continue;
            };
            let (m, centre, size) = sensor_box(model, r, seg, &mark);
            if seg != Segment::Forearm {
                frame_points.push((centre, 0.5 * size.max_element()));
            }
            b.push(
                Shape::Cube,
                m,
                mark.state.srgb(),
                &[centre],
                0.5 * size.max_element(),
            );
        }
        let mut scene = b.finish();
        scene.skin = Some(skin);
        scene.ghost = ghost;
        scene.occluders = occluders;
        scene.frame_points = frame_points;
        scene.world_from_hand = q(Segment::Hand);
        scene.side = model.side;
        scene
    }

    /// A scene from explicit primitives (for tests and other uses); bounds are taken from their
    /// transformed unit bounding boxes.
    pub fn from_primitives(primitives: Vec<Primitive>) -> HandScene {
        let mut b = Builder::default();
        for p in primitives {
            let corners: Vec<Vec3> = [-1.0f32, 1.0]
                .into_iter()
                .flat_map(|x| {
                    [-1.0f32, 1.0]
                        .into_iter()
                        .flat_map(move |y| [(x, y, -1.0f32), (x, y, 1.0)])
                })
                .map(|(x, y, z)| p.world_from_unit.transform_point3(Vec3::new(x, y, z)))
                .collect();
            b.push(p.shape, p.world_from_unit, p.srgb, &corners, 0.0);
        }
        let mut scene = b.finish();
        scene.frame_points = vec![(scene.centre_m(), scene.radius_m())];
        scene
    }

    /// Centre of the scene's bounding box (m, world), for camera framing.
    pub fn centre_m(&self) -> Vec3 {
        0.5 * (self.min_m + self.max_m)
    }

    /// Radius of a sphere around [`Self::centre_m`] that holds the whole scene (m).
    pub fn radius_m(&self) -> f32 {
        0.5 * (self.max_m - self.min_m).length()
    }

    /// Lowest world z of anything drawn (m): where the ground goes.
    pub fn lowest_z_m(&self) -> f32 {
        self.min_m.z
    }

    /// The sensor boxes (and any other primitives).
    pub fn primitives(&self) -> &[Primitive] {
        &self.primitives
    }

    /// The skinned hand, if the scene has one.
    pub fn skin(&self) -> Option<&SkinPose> {
        self.skin.as_ref()
    }

    /// The ghost hand, if any.
    pub fn ghost(&self) -> Option<&SkinPose> {
        self.ghost.as_ref()
    }

    /// The spheres that cast the ground shadow.
    pub fn occluders(&self) -> &[Occluder] {
        &self.occluders
    }

    /// Points (with radii) that the camera must keep in view.
    pub fn frame_points(&self) -> &[(Vec3, f32)] {
        &self.frame_points
    }

    /// The hand segment's orientation (for preset views) and which hand it is.
    pub fn world_from_hand(&self) -> Quat {
        self.world_from_hand
    }

    pub fn side(&self) -> Side {
        self.side
    }

    /// The skin's vertices as drawn (CPU skinning, as the shader does), for tests and framing checks.
    pub fn posed_skin_m(&self) -> Vec<Vec3> {
        self.skin
            .as_ref()
            .map(|s| s.mesh.posed_positions(&s.bones))
            .unwrap_or_default()
    }

    /// Whether there is nothing to draw.
    pub fn is_empty(&self) -> bool {
        self.primitives.is_empty() && self.skin.is_none()
    }
}

#[derive(Default)]
struct Builder {
    primitives: Vec<Primitive>,
    min_m: Option<Vec3>,
    max_m: Option<Vec3>,
}

impl Builder {
    fn push(&mut self, shape: Shape, world_from_unit: Mat4, srgb: [u8; 3], pts: &[Vec3], r: f32) {
        if !world_from_unit.is_finite() {
            return;
        }
        for &p in pts {
            self.include(p, r);
        }
        self.primitives.push(Primitive {
            shape,
            world_from_unit,
            srgb,
        });
    }

    fn include(&mut self, p: Vec3, r: f32) {
        if !p.is_finite() {
            return;
        }
        let lo = p - Vec3::splat(r);
        let hi = p + Vec3::splat(r);
        self.min_m = Some(self.min_m.map_or(lo, |m| m.min(lo)));
        self.max_m = Some(self.max_m.map_or(hi, |m| m.max(hi)));
    }

    fn finish(self) -> HandScene {
        HandScene {
            skin: None,
            ghost: None,
            primitives: self.primitives,
            occluders: Vec::new(),
            frame_points: Vec::new(),
            world_from_hand: Quat::IDENTITY,
            side: Side::Right,
            min_m: self.min_m.unwrap_or(Vec3::ZERO),
            max_m: self.max_m.unwrap_or(Vec3::ZERO),
        }
    }
}
