//! The hand's skin: one closed surface over forearm stump, palm, thumb and fingers, generated in code
//! from the (scaled, sided) average-hand segment model, with up to four bone weights per vertex for
//! dual-quaternion skinning on the GPU.
//!
//! How it is made: the bind pose (all joint angles zero, the fingers a little spread so that neighbours
//! do not touch) is described as a signed distance field of tapered capsules, rounded boxes and
//! ellipsoids, each belonging to one segment (bone). The palm's parts are blended into one another,
//! each digit's phalanges into one another and each digit into the palm, but digits are never blended
//! with each other, so fingers stay apart. The zero set is meshed by surface nets on a regular grid,
//! every vertex is then moved onto the surface by Newton steps and given the field's gradient as its
//! normal (smooth shading without seams). A vertex's weights come from its distance to each bone's
//! parts, restricted to its nearest bone, that bone's parent and children, so skin near a joint
//! follows both sides of it and no finger drags its neighbour.
//!
//! Invariants: the mesh is closed (every edge is shared by an even number of triangles) and connected;
//! weights are non-negative and sum to 1; the same model gives the same mesh, built once per model and
//! kept in a small cache ([`SkinMesh::for_model`]).

use std::sync::{Arc, Mutex};

use glam::{DQuat, DVec3, Quat, Vec3};
use rayon::prelude::*;

use handmocap_core::anatomy::{
    Finger, HandModel, Joint, PerJoint, PerSegment, Segment, Side, StripPosition,
};
use handmocap_core::kinematics::{HandReconstruction, JointAngles, reconstruct};

/// Grid spacing of the surface nets (m): fine enough for the gaps between fingers, coarse enough to
/// build in tens of milliseconds.
const CELL_M: f64 = 0.0016;
/// Length of the forearm stump drawn proximal to the wrist (m).
const STUMP_M: f64 = 0.075;
/// Spread of each finger away from the middle finger in the bind pose (rad), so neighbours are apart.
const BIND_SPREAD_RAD: f64 = 0.12;
/// Blend radii (m) of the smooth unions: within the palm, along a digit, between a digit and the palm.
const K_PALM_M: f64 = 0.009;
const K_CHAIN_M: f64 = 0.003;
const K_DIGIT_PALM_M: f64 = 0.007;
/// Distance scale (m) of the bone weights: how far across a joint the skin follows both sides.
const WEIGHT_SCALE_M: f64 = 0.0024;

/// Number of bones: one per segment, in [`Segment::ALL`] order.
pub const BONES: usize = Segment::COUNT;

/// Index of a segment's bone (its position in [`Segment::ALL`]).
pub fn bone_index(segment: Segment) -> usize {
    Segment::ALL.iter().position(|&s| s == segment).unwrap_or(0)
}

/// One skin vertex in the bind pose (m, the hand's frame with the wrist at the origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinVertex {
    pub position: Vec3,
    pub normal: Vec3,
    /// Bone indices ([`bone_index`]); unused slots have weight 0.
    pub bones: [u32; 4],
    pub weights: [f32; 4],
}

/// A unit dual quaternion: a rigid motion, `real` the rotation, `dual` = ½ · (0, t) · real.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DualQuat {
    pub real: Quat,
    pub dual: Quat,
}

impl DualQuat {
    pub const IDENTITY: DualQuat = DualQuat {
        real: Quat::IDENTITY,
        dual: Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
    };

    /// The motion `x ↦ rotation · x + translation`.
    pub fn from_rotation_translation(rotation: DQuat, translation: DVec3) -> DualQuat {
        let r = rotation.normalize();
        let t = DQuat::from_xyzw(translation.x, translation.y, translation.z, 0.0);
        let d = t * r;
        DualQuat {
            real: r.as_quat(),
            dual: Quat::from_xyzw(
                0.5 * d.x as f32,
                0.5 * d.y as f32,
                0.5 * d.z as f32,
                0.5 * d.w as f32,
            ),
        }
    }

    /// Applies the (normalised) motion to a point.
    pub fn transform_point(self, p: Vec3) -> Vec3 {
        let n = self.real.length();
        if n < 1e-8 || !n.is_finite() {
            return p;
        }
        let (r, d) = (self.real / n, self.dual / n);
        let t = (d * r.conjugate()) * 2.0;
        r * p + Vec3::new(t.x, t.y, t.z)
    }
}

/// Blends bone motions by weight (dual-quaternion skinning, as the shader does).
pub fn blend(bones: &[DualQuat; BONES], idx: [u32; 4], w: [f32; 4]) -> DualQuat {
    let first = bones[idx[0] as usize % BONES];
    let mut acc = DualQuat {
        real: Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
        dual: Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
    };
    for k in 0..4 {
        if w[k] > 0.0 {
            let b = bones[idx[k] as usize % BONES];
            let sign = if first.real.dot(b.real) < 0.0 {
                -1.0
            } else {
                1.0
            };
            acc.real += b.real * (sign * w[k]);
            acc.dual += b.dual * (sign * w[k]);
        }
    }
    acc
}

/// A bone's frame in the bind pose: its orientation and the point it turns about.
#[derive(Clone, Copy, Debug, PartialEq)]
struct BoneFrame {
    rotation: DQuat,
    origin: DVec3,
}

fn bone_frames(r: &HandReconstruction) -> PerSegment<BoneFrame> {
    PerSegment::from_fn(|s| BoneFrame {
        rotation: r.world_from_segment[s],
        origin: match s {
            Segment::Forearm | Segment::Hand => r.positions.wrist_m,
            Segment::Digit(f, p) => r.positions.digit_points_m[f.index()][p.index()],
        },
    })
}

/// The closed, weighted skin of one hand model in its bind pose.
#[derive(Debug)]
pub struct SkinMesh {
    pub vertices: Vec<SkinVertex>,
    pub indices: Vec<u32>,
    bind: PerSegment<BoneFrame>,
    key: ModelKey,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct ModelKey {
    side: Side,
    length_bits: u64,
    breadth_bits: u64,
}

impl ModelKey {
    fn of(model: &HandModel) -> ModelKey {
        ModelKey {
            side: model.side,
            length_bits: model.hand_length_m.to_bits(),
            breadth_bits: model.hand_breadth_m.to_bits(),
        }
    }
}

/// Skins built so far (both hands of a couple of sizes is the most a session needs).
static CACHE: Mutex<Vec<Arc<SkinMesh>>> = Mutex::new(Vec::new());
const CACHE_SIZE: usize = 4;

impl SkinMesh {
    /// The skin of `model`, built on first use and then shared.
    pub fn for_model(model: &HandModel) -> Arc<SkinMesh> {
        let key = ModelKey::of(model);
        if let Ok(cache) = CACHE.lock()
            && let Some(m) = cache.iter().find(|m| m.key == key)
        {
            return Arc::clone(m);
        }
        let mesh = Arc::new(SkinMesh::build(model));
        if let Ok(mut cache) = CACHE.lock() {
            if cache.len() >= CACHE_SIZE {
                cache.remove(0);
            }
            cache.push(Arc::clone(&mesh));
        }
        mesh
    }

    /// The bind pose: every joint at zero except the fingers' spread.
    fn bind_pose(model: &HandModel) -> HandReconstruction {
        let zero = |rad: PerJoint<[f64; 3]>| JointAngles { rad: rad.map(Some) };
        let mut rad = PerJoint::splat([0.0; 3]);
        let flat = reconstruct(model, DQuat::IDENTITY, &zero(rad), DVec3::ZERO);
        let middle_tip = flat.positions.digit_points_m[Finger::Middle.index()][3];
        for (finger, steps) in [
            (Finger::Index, 1.0),
            (Finger::Ring, 1.0),
            (Finger::Little, 2.0),
        ] {
            // Whichever sign of ab/adduction moves the tip away from the middle finger's.
            let tip_away = |sign: f64| {
                let mut r = rad;
                r[Joint::Mcp(finger)][1] = sign * BIND_SPREAD_RAD;
                let p = reconstruct(model, DQuat::IDENTITY, &zero(r), DVec3::ZERO);
                (p.positions.digit_points_m[finger.index()][3] - middle_tip).length()
            };
            let sign = if tip_away(1.0) >= tip_away(-1.0) {
                1.0
            } else {
                -1.0
            };
            rad[Joint::Mcp(finger)][1] = sign * steps * BIND_SPREAD_RAD;
        }
        reconstruct(model, DQuat::IDENTITY, &zero(rad), DVec3::ZERO)
    }

    fn build(model: &HandModel) -> SkinMesh {
        let bind_pose = Self::bind_pose(model);
        let field = Field::of(model, &bind_pose);
        let (positions, indices) = surface_nets(&field);
        let vertices = positions
            .par_iter()
            .map(|&p| {
                let p = field.project(p);
                let (bones, weights) = field.weights(p);
                SkinVertex {
                    position: p.as_vec3(),
                    normal: field.normal(p).as_vec3(),
                    bones,
                    weights,
                }
            })
            .collect();
        SkinMesh {
            vertices,
            indices,
            bind: bone_frames(&bind_pose),
            key: ModelKey::of(model),
        }
    }

    /// Each bone's motion from the bind pose to the posed hand `r` (of the same model).
    pub fn bone_motions(&self, r: &HandReconstruction) -> [DualQuat; BONES] {
        let posed = bone_frames(r);
        let mut out = [DualQuat::IDENTITY; BONES];
        for (k, s) in Segment::all().enumerate() {
            let (b, p) = (self.bind[s], posed[s]);
            let rot = (p.rotation * b.rotation.inverse()).normalize();
            let dq = DualQuat::from_rotation_translation(rot, p.origin - rot * b.origin);
            if dq.real.is_finite() && dq.dual.is_finite() {
                out[k] = dq;
            }
        }
        out
    }

    /// The skin's vertices posed by `bones` on the CPU, exactly as the shader poses them (bounds,
    /// framing and tests).
    pub fn posed_positions(&self, bones: &[DualQuat; BONES]) -> Vec<Vec3> {
        self.vertices
            .iter()
            .map(|v| blend(bones, v.bones, v.weights).transform_point(v.position))
            .collect()
    }

    /// About `n` vertices spread over the hand (every k-th vertex not carried mostly by the forearm),
    /// posed by `bones`: what framing keeps in view, at a fraction of the cost of the whole skin.
    pub fn posed_hand_sample(&self, bones: &[DualQuat; BONES], n: usize) -> Vec<Vec3> {
        let forearm = bone_index(Segment::Forearm) as u32;
        let step = (self.vertices.len() / n.max(1)).max(1);
        self.vertices
            .iter()
            .step_by(step)
            .filter(|v| !(v.bones[0] == forearm && v.weights[0] > 0.5))
            .map(|v| blend(bones, v.bones, v.weights).transform_point(v.position))
            .collect()
    }

    /// An identifier of this mesh for GPU caches (stable while the mesh lives).
    pub fn id(self: &Arc<Self>) -> usize {
        Arc::as_ptr(self) as usize
    }
}

// ---- The signed distance field of the bind pose ----

#[derive(Clone, Copy, Debug)]
enum Part {
    /// A capsule from `a` to `b` whose radius goes from `ra` to `rb`, its cross-section flattened in
    /// the hand's x (dorsal-volar) by `squash` (1 = round).
    Capsule {
        a: DVec3,
        b: DVec3,
        ra: f64,
        rb: f64,
        squash: f64,
    },
    /// An ellipsoid with the hand's axes.
    Ellipsoid { centre: DVec3, radii: DVec3 },
    /// A box with the hand's axes, its edges rounded by `r`.
    RoundBox { centre: DVec3, half: DVec3, r: f64 },
}

impl Part {
    fn distance(&self, p: DVec3) -> f64 {
        match *self {
            Part::Capsule {
                a,
                b,
                ra,
                rb,
                squash,
            } => {
                let mut q = p - a;
                q.x *= squash;
                let mut ba = b - a;
                ba.x *= squash;
                let t = (q.dot(ba) / ba.length_squared().max(1e-12)).clamp(0.0, 1.0);
                (q - ba * t).length() - (ra + (rb - ra) * t)
            }
            Part::Ellipsoid { centre, radii } => {
                let q = p - centre;
                let k0 = (q / radii).length();
                let k1 = (q / (radii * radii)).length();
                if k1 < 1e-12 {
                    -radii.min_element()
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            Part::RoundBox { centre, half, r } => {
                let q = (p - centre).abs() - (half - DVec3::splat(r));
                q.max(DVec3::ZERO).length() + q.max_element().min(0.0) - r
            }
        }
    }

    fn bounds(&self) -> (DVec3, DVec3) {
        match *self {
            Part::Capsule { a, b, ra, rb, .. } => {
                let r = DVec3::splat(ra.max(rb));
                (a.min(b) - r, a.max(b) + r)
            }
            Part::Ellipsoid { centre, radii } => (centre - radii, centre + radii),
            Part::RoundBox { centre, half, .. } => (centre - half, centre + half),
        }
    }
}

/// Polynomial smooth minimum with blend radius `k`.
fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = (k - (a - b).abs()).max(0.0) / k;
    a.min(b) - 0.25 * h * h * k
}

struct Field {
    /// Parts of the palm group (forearm stump, carpus, palm, knuckles, thenar).
    palm: Vec<(Part, Segment)>,
    /// Parts of each digit distal to the palm, one chain per digit.
    chains: Vec<Vec<(Part, Segment)>>,
    lo: DVec3,
    hi: DVec3,
}

/// Radii (m) of a digit's segments at their proximal ends and of its tip, for a 0.085 m-broad hand.
/// The skin's radius (m) at point `k` of a digit (0: its base joint … 3: the tip) of `model`'s hand:
/// what the sensor boxes sit on and framing keeps in view.
pub(super) fn digit_radius_m(model: &HandModel, finger: Finger, k: usize) -> f32 {
    let s = model.hand_breadth_m / 0.085;
    (digit_radii(finger)[k.min(3)] * s) as f32
}

fn digit_radii(finger: Finger) -> [f64; 4] {
    match finger {
        Finger::Thumb => [0.0125, 0.0098, 0.0088, 0.0079],
        Finger::Index => [0.0088, 0.0079, 0.0070, 0.0063],
        Finger::Middle => [0.0090, 0.0081, 0.0072, 0.0065],
        Finger::Ring => [0.0085, 0.0076, 0.0068, 0.0062],
        Finger::Little => [0.0076, 0.0068, 0.0061, 0.0056],
    }
}

impl Field {
    fn of(model: &HandModel, r: &HandReconstruction) -> Field {
        let s = model.hand_breadth_m / 0.085;
        let p = &r.positions;
        let pts = |f: Finger| p.digit_points_m[f.index()];
        let radii = |f: Finger| digit_radii(f).map(|x| x * s);
        let y_of = |f: Finger| pts(f)[0].y;
        let fingers = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little];
        let y_mcp = fingers.iter().map(|&f| y_of(f)).sum::<f64>() / 4.0;
        let z_index = pts(Finger::Index)[0].z;
        let z_little = pts(Finger::Little)[0].z;
        let (z_lo, z_hi) = (z_index.min(z_little), z_index.max(z_little));
        let z_mid = 0.5 * (z_lo + z_hi);
        let half_thick = 0.0125 * s;
        let hand = Segment::Hand;
        let mut palm: Vec<(Part, Segment)> = Vec::new();

        // Forearm stump, flattened dorsal-volar, widening a little away from the wrist.
        let proximal = r.world_from_segment[Segment::Forearm] * DVec3::Y;
        palm.push((
            Part::Capsule {
                a: p.wrist_m + proximal * 0.012,
                b: p.wrist_m + proximal * STUMP_M,
                ra: 0.025 * s,
                rb: 0.029 * s,
                squash: 1.55,
            },
            Segment::Forearm,
        ));
        // Carpus: the wrist's width, blending forearm into palm.
        palm.push((
            Part::Ellipsoid {
                centre: DVec3::new(0.001 * s, 0.12 * y_mcp, 0.15 * z_mid),
                radii: DVec3::new(0.0145 * s, 0.022 * s, 0.029 * s),
            },
            hand,
        ));
        // Palm: a rounded slab between the carpus and the knuckles, as wide as the finger bases.
        let pad = 0.007 * s;
        palm.push((
            Part::RoundBox {
                centre: DVec3::new(0.0, 0.56 * y_mcp, z_mid),
                half: DVec3::new(half_thick, 0.36 * y_mcp.abs(), 0.5 * (z_hi - z_lo) + pad),
                r: 0.009 * s,
            },
            hand,
        ));
        // Metacarpals fanning out from the carpus, and the knuckles at their heads.
        for &f in &fingers {
            let base = pts(f)[0];
            let from = DVec3::new(0.0, 0.2 * y_mcp, 0.55 * base.z);
            palm.push((
                Part::Capsule {
                    a: from,
                    b: base,
                    ra: 0.0105 * s,
                    rb: 0.0095 * s,
                    squash: 1.25,
                },
                hand,
            ));
            palm.push((
                Part::Ellipsoid {
                    centre: base,
                    radii: DVec3::new(0.0105, 0.0100, 0.0098) * s,
                },
                hand,
            ));
        }
        // Hypothenar: the ulnar edge of the palm, slightly volar.
        let little = pts(Finger::Little)[0];
        palm.push((
            Part::Capsule {
                a: DVec3::new(0.004 * s, 0.15 * y_mcp, 0.75 * little.z),
                b: DVec3::new(0.003 * s, 0.85 * little.y, 0.95 * little.z),
                ra: 0.011 * s,
                rb: 0.0095 * s,
                squash: 1.1,
            },
            hand,
        ));
        // Thenar: the thumb's metacarpal and the muscle over it, moving with the thumb.
        let thumb = pts(Finger::Thumb);
        let tr = radii(Finger::Thumb);
        let thumb_mc = Segment::Digit(Finger::Thumb, StripPosition::Proximal);
        palm.push((
            Part::Capsule {
                a: thumb[0],
                b: thumb[1],
                ra: tr[0],
                rb: tr[1],
                squash: 1.0,
            },
            thumb_mc,
        ));
        palm.push((
            Part::Capsule {
                a: DVec3::new(0.006 * s, 0.1 * y_mcp, 0.45 * thumb[0].z),
                b: thumb[0].lerp(thumb[1], 0.55) + DVec3::new(0.004 * s, 0.0, 0.0),
                ra: 0.012 * s,
                rb: 0.0105 * s,
                squash: 1.0,
            },
            thumb_mc,
        ));
        // First web space: a thin sheet from the thumb's metacarpal to the index knuckle.
        palm.push((
            Part::Capsule {
                a: thumb[0].lerp(thumb[1], 0.75),
                b: pts(Finger::Index)[0].lerp(DVec3::new(0.0, 0.6 * y_mcp, z_index), 0.35),
                ra: 0.0062 * s,
                rb: 0.0068 * s,
                squash: 1.0,
            },
            hand,
        ));

        let mut chains = Vec::new();
        for f in Finger::ALL {
            let pt = pts(f);
            let rr = radii(f);
            let first = if f == Finger::Thumb { 1 } else { 0 };
            let mut chain = Vec::new();
            for k in first..3 {
                chain.push((
                    Part::Capsule {
                        a: pt[k],
                        b: pt[k + 1],
                        ra: rr[k],
                        rb: rr[k + 1],
                        squash: 1.08,
                    },
                    Segment::Digit(f, StripPosition::ALL[k]),
                ));
            }
            chains.push(chain);
        }

        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for (part, _) in palm.iter().chain(chains.iter().flatten()) {
            let (a, b) = part.bounds();
            lo = lo.min(a);
            hi = hi.max(b);
        }
        Field {
            palm,
            chains,
            lo,
            hi,
        }
    }

    fn palm_distance(&self, p: DVec3) -> f64 {
        self.palm
            .iter()
            .map(|(part, _)| part.distance(p))
            .reduce(|a, b| smin(a, b, K_PALM_M))
            .unwrap_or(f64::INFINITY)
    }

    fn distance(&self, p: DVec3) -> f64 {
        let palm = self.palm_distance(p);
        let mut d = palm;
        for chain in &self.chains {
            let c = chain
                .iter()
                .map(|(part, _)| part.distance(p))
                .reduce(|a, b| smin(a, b, K_CHAIN_M))
                .unwrap_or(f64::INFINITY);
            d = d.min(smin(palm, c, K_DIGIT_PALM_M));
        }
        d
    }

    fn gradient(&self, p: DVec3) -> DVec3 {
        let e = 0.15 * CELL_M;
        let g = |axis: DVec3| self.distance(p + axis * e) - self.distance(p - axis * e);
        DVec3::new(g(DVec3::X), g(DVec3::Y), g(DVec3::Z)) / (2.0 * e)
    }

    fn normal(&self, p: DVec3) -> DVec3 {
        self.gradient(p).try_normalize().unwrap_or(DVec3::Z)
    }

    /// Moves a point onto the zero set by Newton steps along the gradient (never more than a cell).
    fn project(&self, mut p: DVec3) -> DVec3 {
        let start = p;
        for _ in 0..3 {
            let g = self.gradient(p);
            let g2 = g.length_squared();
            if g2 < 1e-12 {
                break;
            }
            p -= g * (self.distance(p) / g2);
        }
        if (p - start).length() > CELL_M || !p.is_finite() {
            start
        } else {
            p
        }
    }

    /// Up to four bones and weights of a surface point.
    fn weights(&self, p: DVec3) -> ([u32; 4], [f32; 4]) {
        let mut per_bone = [f64::INFINITY; BONES];
        for (part, seg) in self.palm.iter().chain(self.chains.iter().flatten()) {
            let k = bone_index(*seg);
            per_bone[k] = per_bone[k].min(part.distance(p));
        }
        let nearest = (0..BONES)
            .min_by(|&a, &b| per_bone[a].total_cmp(&per_bone[b]))
            .unwrap_or(0);
        let seg = Segment::ALL[nearest];
        let related = |s: Segment| s == seg || s.parent() == Some(seg) || seg.parent() == Some(s);
        let mut cands: Vec<(usize, f64)> = Segment::all()
            .enumerate()
            .filter(|&(k, s)| related(s) && per_bone[k].is_finite())
            .map(|(k, _)| {
                (
                    k,
                    (-(per_bone[k] - per_bone[nearest]) / WEIGHT_SCALE_M).exp(),
                )
            })
            .filter(|&(_, w)| w > 0.01)
            .collect();
        cands.sort_by(|a, b| b.1.total_cmp(&a.1));
        cands.truncate(4);
        let sum: f64 = cands.iter().map(|c| c.1).sum();
        let mut bones = [nearest as u32; 4];
        let mut weights = [0.0f32; 4];
        for (slot, (k, w)) in cands.into_iter().enumerate() {
            bones[slot] = k as u32;
            weights[slot] = (w / sum) as f32;
        }
        if weights[0] == 0.0 {
            weights[0] = 1.0;
        }
        (bones, weights)
    }
}

// ---- Surface nets ----

/// Meshes the zero set of `field`: one vertex per grid cell that the surface crosses (the mean of its
/// edges' crossings), one quad per grid edge with a sign change, joining the four cells around it and
/// wound counter-clockwise seen from outside.
fn surface_nets(field: &Field) -> (Vec<DVec3>, Vec<u32>) {
    let margin = DVec3::splat(2.0 * CELL_M);
    let origin = field.lo - margin;
    let size = field.hi + margin - origin;
    let n = [
        (size.x / CELL_M).ceil() as usize + 1,
        (size.y / CELL_M).ceil() as usize + 1,
        (size.z / CELL_M).ceil() as usize + 1,
    ];
    let at =
        |i: usize, j: usize, k: usize| origin + DVec3::new(i as f64, j as f64, k as f64) * CELL_M;
    let idx = |i: usize, j: usize, k: usize| (k * n[1] + j) * n[0] + i;
    let mut values = vec![0.0f64; n[0] * n[1] * n[2]];
    values
        .par_chunks_mut(n[0] * n[1])
        .enumerate()
        .for_each(|(k, slice)| {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    slice[j * n[0] + i] = field.distance(at(i, j, k));
                }
            }
        });

    const CORNERS: [[usize; 3]; 8] = [
        [0, 0, 0],
        [1, 0, 0],
        [0, 1, 0],
        [1, 1, 0],
        [0, 0, 1],
        [1, 0, 1],
        [0, 1, 1],
        [1, 1, 1],
    ];
    const EDGES: [[usize; 2]; 12] = [
        [0, 1],
        [2, 3],
        [4, 5],
        [6, 7],
        [0, 2],
        [1, 3],
        [4, 6],
        [5, 7],
        [0, 4],
        [1, 5],
        [2, 6],
        [3, 7],
    ];
    let cells = [n[0] - 1, n[1] - 1, n[2] - 1];
    let cell_idx = |i: usize, j: usize, k: usize| (k * cells[1] + j) * cells[0] + i;
    let mut cell_vertex = vec![u32::MAX; cells[0] * cells[1] * cells[2]];
    let mut positions = Vec::new();
    for k in 0..cells[2] {
        for j in 0..cells[1] {
            for i in 0..cells[0] {
                let v = CORNERS.map(|[a, b, c]| values[idx(i + a, j + b, k + c)]);
                let inside = v.iter().filter(|&&x| x < 0.0).count();
                if inside == 0 || inside == 8 {
                    continue;
                }
                let mut sum = DVec3::ZERO;
                let mut count = 0.0;
                for [e0, e1] in EDGES {
                    let (a, b) = (v[e0], v[e1]);
                    if (a < 0.0) != (b < 0.0) {
                        let t = a / (a - b);
                        let pa = DVec3::from(CORNERS[e0].map(|x| x as f64));
                        let pb = DVec3::from(CORNERS[e1].map(|x| x as f64));
                        sum += pa.lerp(pb, t);
                        count += 1.0;
                    }
                }
                cell_vertex[cell_idx(i, j, k)] = positions.len() as u32;
                positions.push(at(i, j, k) + sum / count * CELL_M);
            }
        }
    }

    let mut indices = Vec::new();
    // Edges along axis `a` from grid point (i, j, k); the four cells around it lie in the other two axes.
    for axis in 0..3 {
        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
        for k in 1..n[2] - 1 {
            for j in 1..n[1] - 1 {
                for i in 1..n[0] - 1 {
                    let p = [i, j, k];
                    let mut q = p;
                    q[axis] += 1;
                    if q[axis] >= n[axis] {
                        continue;
                    }
                    let a = values[idx(p[0], p[1], p[2])];
                    let b = values[idx(q[0], q[1], q[2])];
                    if (a < 0.0) == (b < 0.0) {
                        continue;
                    }
                    // Cells (p − e_u − e_w), (p − e_w), (p), (p − e_u): counter-clockwise around +axis.
                    let cell = |du: usize, dw: usize| {
                        let mut c = p;
                        c[u] -= du;
                        c[w] -= dw;
                        cell_vertex[cell_idx(c[0], c[1], c[2])]
                    };
                    let quad = [cell(1, 1), cell(0, 1), cell(0, 0), cell(1, 0)];
                    if quad.contains(&u32::MAX) {
                        continue;
                    }
                    // Inside at p: the surface faces +axis; otherwise −axis (reverse the winding).
                    let quad = if a < 0.0 {
                        quad
                    } else {
                        [quad[0], quad[3], quad[2], quad[1]]
                    };
                    let pos = |v: u32| positions[v as usize];
                    let d02 = (pos(quad[0]) - pos(quad[2])).length_squared();
                    let d13 = (pos(quad[1]) - pos(quad[3])).length_squared();
                    if d02 <= d13 {
                        indices.extend_from_slice(&[
                            quad[0], quad[1], quad[2], quad[0], quad[2], quad[3],
                        ]);
                    } else {
                        indices.extend_from_slice(&[
                            quad[0], quad[1], quad[3], quad[1], quad[2], quad[3],
                        ]);
                    }
                }
            }
        }
    }
    (positions, indices)
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    fn model(side: Side) -> HandModel {
        HandModel::average()
            .expect("the bundled average hand parses")
            .for_side(side)
    }

    #[test]
    fn the_skin_is_one_closed_surface_with_outward_normals_and_unit_weights() {
        for side in [Side::Right, Side::Left] {
            let m = SkinMesh::for_model(&model(side));
            assert!(m.vertices.len() > 5_000, "{} vertices", m.vertices.len());
            // Closed: every undirected edge is used by an even number of triangles.
            let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
            for t in m.indices.chunks_exact(3) {
                for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                    *edges.entry((a.min(b), a.max(b))).or_default() += 1;
                }
            }
            let open = edges.values().filter(|&&c| c % 2 == 1).count();
            assert_eq!(open, 0, "{side:?}: {open} open edges");
            // Connected: one piece of skin.
            let mut parent: Vec<u32> = (0..m.vertices.len() as u32).collect();
            fn root(p: &mut [u32], mut x: u32) -> u32 {
                while p[x as usize] != x {
                    p[x as usize] = p[p[x as usize] as usize];
                    x = p[x as usize];
                }
                x
            }
            for &(a, b) in edges.keys() {
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                parent[ra as usize] = rb;
            }
            let pieces: std::collections::HashSet<u32> = (0..m.vertices.len() as u32)
                .map(|v| root(&mut parent, v))
                .collect();
            assert_eq!(
                pieces.len(),
                1,
                "{side:?}: the skin is in {} pieces",
                pieces.len()
            );
            // Normals: unit length, and each triangle's winding agrees with them.
            let mut agree = 0usize;
            for t in m.indices.chunks_exact(3) {
                let [a, b, c] = [0, 1, 2].map(|k| m.vertices[t[k] as usize]);
                let face = (b.position - a.position).cross(c.position - a.position);
                agree += usize::from(face.dot(a.normal + b.normal + c.normal) > 0.0);
            }
            let tris = m.indices.len() / 3;
            assert!(
                agree as f64 > 0.995 * tris as f64,
                "{side:?}: {agree}/{tris}"
            );
            for v in &m.vertices {
                assert!((v.normal.length() - 1.0).abs() < 1e-3);
                let s: f32 = v.weights.iter().sum();
                assert!((s - 1.0).abs() < 1e-4 && v.weights.iter().all(|&w| w >= 0.0));
            }
        }
    }

    #[test]
    fn the_bind_pose_skin_is_unmoved_and_the_left_hand_mirrors_the_right() {
        let right = SkinMesh::for_model(&model(Side::Right));
        let bind = SkinMesh::bind_pose(&model(Side::Right));
        let bones = right.bone_motions(&bind);
        let posed = right.posed_positions(&bones);
        let worst = posed
            .iter()
            .zip(&right.vertices)
            .map(|(p, v)| (*p - v.position).length())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{worst}");
        // Mirror image: the left skin's extent across the hand is the right's, reflected in z.
        let left = SkinMesh::for_model(&model(Side::Left));
        let ext = |m: &SkinMesh| {
            let zs = m.vertices.iter().map(|v| v.position.z);
            (
                zs.clone().fold(f32::INFINITY, f32::min),
                zs.fold(f32::NEG_INFINITY, f32::max),
            )
        };
        let (rl, rh) = ext(&right);
        let (ll, lh) = ext(&left);
        assert!(
            (rl + lh).abs() < 0.002 && (rh + ll).abs() < 0.002,
            "{rl} {rh} / {ll} {lh}"
        );
    }

    #[test]
    fn a_finger_bent_to_ninety_degrees_keeps_its_thickness_at_the_joint() {
        let m = model(Side::Right);
        let skin = SkinMesh::for_model(&m);
        let mut rad = PerJoint::splat([0.0; 3]);
        let f = Finger::Middle;
        rad[Joint::Pip(f)][0] = std::f64::consts::FRAC_PI_2;
        rad[Joint::Mcp(f)][0] = std::f64::consts::FRAC_PI_2;
        let r = reconstruct(
            &m,
            DQuat::IDENTITY,
            &JointAngles { rad: rad.map(Some) },
            DVec3::ZERO,
        );
        let posed = skin.posed_positions(&skin.bone_motions(&r));
        let pip = r.positions.digit_points_m[f.index()][1].as_vec3();
        let radius = (digit_radii(f)[1]) as f32;
        // The skin around the PIP: vertices within 1.5 radii of its centre that belong to the finger.
        let near: Vec<f32> = posed
            .iter()
            .zip(&skin.vertices)
            .filter(|(_, v)| {
                let b = Segment::ALL[v.bones[0] as usize];
                matches!(b, Segment::Digit(g, _) if g == f)
            })
            .map(|(p, _)| (*p - pip).length())
            .filter(|&d| d < 1.5 * radius)
            .collect();
        assert!(near.len() > 50, "{} vertices near the PIP", near.len());
        let thinnest = near.iter().copied().fold(f32::INFINITY, f32::min);
        assert!(
            thinnest > 0.75 * radius,
            "the skin collapses to {:.1} mm of the joint centre (radius {:.1} mm)",
            1e3 * thinnest,
            1e3 * radius
        );
    }
}
