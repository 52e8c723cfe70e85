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

use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint, PerSegment, Segment, Side};
use handmocap_core::kinematics::{HandReconstruction, JointAngles, reconstruct};

pub(super) use super::skin_field::digit_radius_m;
pub use super::skin_field::{BONES, bone_index};
use super::skin_field::{CELL_M, Field};
use super::surface_nets;

/// Spread of each finger away from the middle finger in the bind pose (rad), so neighbours are apart.
const BIND_SPREAD_RAD: f64 = 0.12;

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
        let (positions, indices) =
            surface_nets::mesh(|p| field.distance(p), field.lo, field.hi, CELL_M);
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

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::super::skin_field::digit_radii;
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
