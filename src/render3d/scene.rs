//! What is drawn: the posed hand as instanced unit primitives (capsule bodies, spheres, boxes), each
//! with its colour. Built on the CPU from a [`HandReconstruction`]; knows nothing of wgpu.

use glam::{DVec3, Mat4, Quat, Vec3};

use handmocap_core::anatomy::{Finger, Segment, StripPosition};
use handmocap_core::kinematics::HandReconstruction;

/// sRGB colour of segments whose pose comes from measured angles (teal).
pub const MEASURED_SRGB: [u8; 3] = [64, 188, 176];
/// sRGB colour of segments drawn in their neutral pose because nothing measures them.
pub const UNMEASURED_SRGB: [u8; 3] = [156, 156, 160];
/// sRGB colour of the IMU boxes.
pub const SENSOR_SRGB: [u8; 3] = [38, 40, 46];
/// sRGB colour of the opaque background.
pub const BACKGROUND_SRGB: [u8; 3] = [28, 32, 40];
/// sRGB colour of the faint ground grid lines.
pub const GRID_SRGB: [u8; 3] = [44, 50, 62];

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

/// The posed hand ready to draw: forearm, palm, phalanges and joints as capsules, the sensors as boxes.
#[derive(Clone, Debug, PartialEq)]
pub struct HandScene {
    primitives: Vec<Primitive>,
    min_m: Vec3,
    max_m: Vec3,
}

/// Radii (m) of the digit segments, proximal first; the thumb's first segment is its metacarpal.
const FINGER_RADII_M: [f32; 3] = [0.0085, 0.0076, 0.0068];
const THUMB_RADII_M: [f32; 3] = [0.0115, 0.0098, 0.0088];
/// Forearm cross-section half-axes (m): dorsal-volar and radial-ulnar.
const FOREARM_HALF_THICKNESS_M: f32 = 0.017;
const FOREARM_HALF_WIDTH_M: f32 = 0.026;
/// Palm half-thickness (m), dorsal-volar.
const PALM_HALF_THICKNESS_M: f32 = 0.012;
/// Sensor box sizes (m) along the segment's x (thickness), y (length), z (width).
const DIGIT_SENSOR_SIZE_M: Vec3 = Vec3::new(0.0032, 0.011, 0.0095);
const HAND_SENSOR_SIZE_M: Vec3 = Vec3::new(0.009, 0.038, 0.030);
const FOREARM_SENSOR_SIZE_M: Vec3 = Vec3::new(0.008, 0.034, 0.028);

fn v(p: DVec3) -> Vec3 {
    p.as_vec3()
}

fn digit_radii(finger: Finger) -> [f32; 3] {
    match finger {
        Finger::Thumb => THUMB_RADII_M,
        Finger::Little => FINGER_RADII_M.map(|r| 0.88 * r),
        _ => FINGER_RADII_M,
    }
}

impl HandScene {
    /// Bones of the posed hand: the forearm (elbow to wrist), the palm (a flattened box plus capsules
    /// from the wrist to every digit's proximal joint and along the knuckles), every phalanx as a
    /// capsule, and a dark box for the IMU of every measured segment. Measured segments are
    /// [`MEASURED_SRGB`], the others [`UNMEASURED_SRGB`].
    pub fn from_reconstruction(r: &HandReconstruction) -> HandScene {
        let mut b = Builder::default();
        let p = &r.positions;
        let colour = |s: Segment| {
            if r.measured[s] {
                MEASURED_SRGB
            } else {
                UNMEASURED_SRGB
            }
        };
        let q = |s: Segment| r.world_from_segment[s].as_quat().normalize();
        let wrist = v(p.wrist_m);
        let elbow = v(p.elbow_m);

        // Forearm: an elliptic capsule in the forearm's frame (x dorsal-volar, y along, z across).
        let q_forearm = q(Segment::Forearm);
        let forearm = colour(Segment::Forearm);
        let half_axes = Vec3::new(FOREARM_HALF_THICKNESS_M, 1.0, FOREARM_HALF_WIDTH_M);
        let len = (elbow - wrist).length();
        b.push(
            Shape::Cylinder,
            Mat4::from_scale_rotation_translation(
                half_axes * Vec3::new(1.0, len, 1.0),
                q_forearm,
                wrist,
            ),
            forearm,
            &[wrist, elbow],
            FOREARM_HALF_WIDTH_M,
        );
        let ends = half_axes * Vec3::new(1.0, FOREARM_HALF_THICKNESS_M, 1.0);
        for c in [wrist, elbow] {
            b.push(
                Shape::Sphere,
                Mat4::from_scale_rotation_translation(ends, q_forearm, c),
                forearm,
                &[c],
                FOREARM_HALF_WIDTH_M,
            );
        }

        // Palm: a box from just distal of the wrist to the line of the finger MCPs, across the four
        // finger bases, with capsules filling the metacarpals and the knuckle row.
        let q_hand = q(Segment::Hand);
        let hand = colour(Segment::Hand);
        let to_hand = |x: Vec3| q_hand.inverse() * (x - wrist);
        let bases: Vec<Vec3> = Finger::ALL[1..]
            .iter()
            .map(|f| v(p.digit_points_m[f.index()][0]))
            .collect();
        let local: Vec<Vec3> = bases.iter().map(|&x| to_hand(x)).collect();
        let z_min = local.iter().map(|l| l.z).fold(f32::INFINITY, f32::min);
        let z_max = local.iter().map(|l| l.z).fold(f32::NEG_INFINITY, f32::max);
        let y_far = local.iter().map(|l| l.y).sum::<f32>() / local.len() as f32;
        let y_near = 0.15 * y_far;
        let x_mid = local.iter().map(|l| l.x).sum::<f32>() / local.len() as f32;
        let pad = FINGER_RADII_M[0];
        let palm_centre = Vec3::new(x_mid, 0.5 * (y_near + y_far), 0.5 * (z_min + z_max));
        let palm_size = Vec3::new(
            2.0 * PALM_HALF_THICKNESS_M,
            (y_near - y_far).abs(),
            z_max - z_min + 2.0 * pad,
        );
        b.push(
            Shape::Cube,
            Mat4::from_scale_rotation_translation(palm_size, q_hand, wrist + q_hand * palm_centre),
            hand,
            &[wrist + q_hand * palm_centre],
            0.5 * palm_size.max_element(),
        );
        let palm_r = 0.95 * PALM_HALF_THICKNESS_M;
        for &base in &bases {
            let from = wrist + q_hand * Vec3::new(x_mid, y_near, to_hand(base).z * 0.8);
            b.sphere(from, palm_r, hand);
            b.capsule(from, base, palm_r, hand);
        }
        for pair in bases.windows(2) {
            b.capsule(pair[0], pair[1], FINGER_RADII_M[0] * 1.1, hand);
        }
        // Thenar eminence: from the carpus to the thumb CMC.
        let cmc = v(p.digit_points_m[Finger::Thumb.index()][0]);
        let thenar_from = wrist + q_hand * Vec3::new(x_mid, y_near, 0.35 * to_hand(cmc).z);
        b.sphere(thenar_from, THUMB_RADII_M[0] * 1.1, hand);
        b.capsule(thenar_from, cmc, THUMB_RADII_M[0] * 1.1, hand);

        // Digits: a capsule per segment; joint spheres take the colour of the segment distal to them.
        for finger in Finger::ALL {
            let pts = p.digit_points_m[finger.index()].map(v);
            let radii = digit_radii(finger);
            for position in StripPosition::ALL {
                let k = position.index();
                let seg = Segment::Digit(finger, position);
                let c = colour(seg);
                let r0 = if k == 0 {
                    radii[0] * 1.08
                } else {
                    radii[k - 1]
                };
                b.sphere(pts[k], r0.max(radii[k]), c);
                b.capsule(pts[k], pts[k + 1], radii[k], c);
            }
            let tip = Segment::Digit(finger, StripPosition::Distal);
            b.sphere(pts[3], radii[2], colour(tip));
        }
        // Thumb web: from the thumb MCP to the index MCP.
        let thumb_mcp = v(p.digit_points_m[Finger::Thumb.index()][1]);
        b.capsule(
            thumb_mcp,
            bases[0],
            0.55 * THUMB_RADII_M[1],
            colour(Segment::Digit(Finger::Thumb, StripPosition::Proximal)),
        );

        // Sensors: dark boxes on measured segments, lifted clear of the drawn surface if needed.
        for seg in Segment::all() {
            if !r.measured[seg] {
                continue;
            }
            let (origin, surface, size) = match seg {
                Segment::Forearm => (wrist, FOREARM_HALF_THICKNESS_M, FOREARM_SENSOR_SIZE_M),
                Segment::Hand => (wrist, PALM_HALF_THICKNESS_M, HAND_SENSOR_SIZE_M),
                Segment::Digit(f, pos) => (
                    v(p.digit_points_m[f.index()][pos.index()]),
                    digit_radii(f)[pos.index()],
                    DIGIT_SENSOR_SIZE_M,
                ),
            };
            let qs = q(seg);
            let dorsal = qs * Vec3::NEG_X;
            let at = v(p.sensors_m[seg]);
            let height = (at - origin).dot(dorsal);
            let need = surface + 0.4 * size.x;
            let centre = at + dorsal * (need - height).max(0.0);
            b.push(
                Shape::Cube,
                Mat4::from_scale_rotation_translation(size, qs, centre),
                SENSOR_SRGB,
                &[centre],
                0.5 * size.max_element(),
            );
        }
        b.finish()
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
        b.finish()
    }

    /// Centre of the scene's bounding box (m, world), for camera framing.
    pub fn centre_m(&self) -> Vec3 {
        0.5 * (self.min_m + self.max_m)
    }

    /// Radius of a sphere around [`Self::centre_m`] that holds the whole scene (m).
    pub fn radius_m(&self) -> f32 {
        0.5 * (self.max_m - self.min_m).length()
    }

    /// Lowest world z of anything drawn (m): where the ground grid goes.
    pub fn lowest_z_m(&self) -> f32 {
        self.min_m.z
    }

    pub fn primitives(&self) -> &[Primitive] {
        &self.primitives
    }

    /// Whether there is nothing to draw.
    pub fn is_empty(&self) -> bool {
        self.primitives.is_empty()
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
            let lo = p - Vec3::splat(r);
            let hi = p + Vec3::splat(r);
            self.min_m = Some(self.min_m.map_or(lo, |m| m.min(lo)));
            self.max_m = Some(self.max_m.map_or(hi, |m| m.max(hi)));
        }
        self.primitives.push(Primitive {
            shape,
            world_from_unit,
            srgb,
        });
    }

    fn sphere(&mut self, c: Vec3, r: f32, srgb: [u8; 3]) {
        let m = Mat4::from_scale_rotation_translation(Vec3::splat(r), Quat::IDENTITY, c);
        self.push(Shape::Sphere, m, srgb, &[c], r);
    }

    /// A cylinder from `a` to `b`; callers close it with spheres where needed.
    fn capsule(&mut self, a: Vec3, b: Vec3, r: f32, srgb: [u8; 3]) {
        let d = b - a;
        let len = d.length();
        if len < 1e-6 {
            return;
        }
        let rot = Quat::from_rotation_arc(Vec3::Y, d / len);
        let m = Mat4::from_scale_rotation_translation(Vec3::new(r, len, r), rot, a);
        self.push(Shape::Cylinder, m, srgb, &[a, b], r);
    }

    fn finish(self) -> HandScene {
        HandScene {
            primitives: self.primitives,
            min_m: self.min_m.unwrap_or(Vec3::ZERO),
            max_m: self.max_m.unwrap_or(Vec3::ZERO),
        }
    }
}
