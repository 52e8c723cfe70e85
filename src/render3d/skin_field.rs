//! The hand's bind pose as a signed distance field: tapered capsules, rounded boxes and ellipsoids,
//! each belonging to one segment (bone), the palm's parts blended into one another, each digit's
//! phalanges into one another and each digit into the palm (never two digits), with the field's
//! normal, the projection of a point onto its surface and a surface point's bone weights. It never
//! meshes (`surface_nets` does) and never touches the GPU.

use glam::DVec3;

use handmocap_core::anatomy::{Finger, HandModel, Segment, StripPosition};
use handmocap_core::kinematics::HandReconstruction;

/// Grid spacing of the surface nets (m): fine enough for the gaps between fingers, coarse enough to
/// build in tens of milliseconds.
pub(super) const CELL_M: f64 = 0.0016;

/// Number of bones: one per segment, in [`Segment::ALL`] order.
pub const BONES: usize = Segment::COUNT;

/// Index of a segment's bone (its position in [`Segment::ALL`]).
pub fn bone_index(segment: Segment) -> usize {
    Segment::ALL.iter().position(|&s| s == segment).unwrap_or(0)
}

/// Length of the forearm stump drawn proximal to the wrist (m).
const STUMP_M: f64 = 0.075;
/// Blend radii (m) of the smooth unions: within the palm, along a digit, between a digit and the palm.
const K_PALM_M: f64 = 0.009;
const K_CHAIN_M: f64 = 0.003;
const K_DIGIT_PALM_M: f64 = 0.007;
/// Distance scale (m) of the bone weights: how far across a joint the skin follows both sides.
const WEIGHT_SCALE_M: f64 = 0.0024;

#[derive(Clone, Copy, Debug)]
pub(super) enum Part {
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

pub(super) struct Field {
    /// Parts of the palm group (forearm stump, carpus, palm, knuckles, thenar).
    palm: Vec<(Part, Segment)>,
    /// Parts of each digit distal to the palm, one chain per digit.
    chains: Vec<Vec<(Part, Segment)>>,
    pub(super) lo: DVec3,
    pub(super) hi: DVec3,
}

/// Radii (m) of a digit's segments at their proximal ends and of its tip, for a 0.085 m-broad hand.
/// The skin's radius (m) at point `k` of a digit (0: its base joint … 3: the tip) of `model`'s hand:
/// what the sensor boxes sit on and framing keeps in view.
pub(super) fn digit_radius_m(model: &HandModel, finger: Finger, k: usize) -> f32 {
    let s = model.hand_breadth_m / 0.085;
    (digit_radii(finger)[k.min(3)] * s) as f32
}

pub(super) fn digit_radii(finger: Finger) -> [f64; 4] {
    match finger {
        Finger::Thumb => [0.0125, 0.0098, 0.0088, 0.0079],
        Finger::Index => [0.0088, 0.0079, 0.0070, 0.0063],
        Finger::Middle => [0.0090, 0.0081, 0.0072, 0.0065],
        Finger::Ring => [0.0085, 0.0076, 0.0068, 0.0062],
        Finger::Little => [0.0076, 0.0068, 0.0061, 0.0056],
    }
}

/// The measures the palm's parts are placed by: the hand's scale against the average breadth, the
/// digits' points, the knuckles' mean height and the palm's span across the fingers.
struct PalmFrame<'a> {
    s: f64,
    digit_points_m: &'a [[DVec3; 4]; 5],
    y_mcp: f64,
    z_index: f64,
    z_lo: f64,
    z_hi: f64,
    z_mid: f64,
}

/// The four fingers (the palm's width runs across their bases).
const FINGERS: [Finger; 4] = [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little];

impl<'a> PalmFrame<'a> {
    fn new(model: &HandModel, r: &'a HandReconstruction) -> PalmFrame<'a> {
        let digit_points_m = &r.positions.digit_points_m;
        let y_mcp = FINGERS
            .iter()
            .map(|&f| digit_points_m[f.index()][0].y)
            .sum::<f64>()
            / 4.0;
        let z_index = digit_points_m[Finger::Index.index()][0].z;
        let z_little = digit_points_m[Finger::Little.index()][0].z;
        let (z_lo, z_hi) = (z_index.min(z_little), z_index.max(z_little));
        PalmFrame {
            s: model.hand_breadth_m / 0.085,
            digit_points_m,
            y_mcp,
            z_index,
            z_lo,
            z_hi,
            z_mid: 0.5 * (z_lo + z_hi),
        }
    }

    fn pts(&self, f: Finger) -> [DVec3; 4] {
        self.digit_points_m[f.index()]
    }

    fn radii(&self, f: Finger) -> [f64; 4] {
        digit_radii(f).map(|x| x * self.s)
    }
}

/// The forearm stump and the carpus.
fn forearm_and_carpus(f: &PalmFrame<'_>, r: &HandReconstruction, palm: &mut Vec<(Part, Segment)>) {
    let (s, p) = (f.s, &r.positions);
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
            centre: DVec3::new(0.001 * s, 0.12 * f.y_mcp, 0.15 * f.z_mid),
            radii: DVec3::new(0.0145 * s, 0.022 * s, 0.029 * s),
        },
        Segment::Hand,
    ));
}

/// The palm's slab, and the metacarpals fanning out to the knuckles.
fn palm_slab_and_metacarpals(f: &PalmFrame<'_>, palm: &mut Vec<(Part, Segment)>) {
    let (s, y_mcp) = (f.s, f.y_mcp);
    let hand = Segment::Hand;
    let half_thick = 0.0125 * s;
    // Palm: a rounded slab between the carpus and the knuckles, as wide as the finger bases.
    let pad = 0.007 * s;
    palm.push((
        Part::RoundBox {
            centre: DVec3::new(0.0, 0.56 * y_mcp, f.z_mid),
            half: DVec3::new(
                half_thick,
                0.36 * y_mcp.abs(),
                0.5 * (f.z_hi - f.z_lo) + pad,
            ),
            r: 0.009 * s,
        },
        hand,
    ));
    // Metacarpals fanning out from the carpus, and the knuckles at their heads.
    for &finger in &FINGERS {
        let base = f.pts(finger)[0];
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
}

/// The palm's ulnar edge, the thumb's metacarpal with the thenar muscle, and the first web space.
fn hypothenar_thenar_and_web(f: &PalmFrame<'_>, palm: &mut Vec<(Part, Segment)>) {
    let (s, y_mcp) = (f.s, f.y_mcp);
    let hand = Segment::Hand;
    // Hypothenar: the ulnar edge of the palm, slightly volar.
    let little = f.pts(Finger::Little)[0];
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
    let thumb = f.pts(Finger::Thumb);
    let tr = f.radii(Finger::Thumb);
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
            b: f.pts(Finger::Index)[0].lerp(DVec3::new(0.0, 0.6 * y_mcp, f.z_index), 0.35),
            ra: 0.0062 * s,
            rb: 0.0068 * s,
            squash: 1.0,
        },
        hand,
    ));
}

/// Each digit's chain of capsules, one per phalanx (the thumb's metacarpal is the palm's).
fn digit_chains(f: &PalmFrame<'_>) -> Vec<Vec<(Part, Segment)>> {
    let mut chains = Vec::new();
    for finger in Finger::ALL {
        let pt = f.pts(finger);
        let rr = f.radii(finger);
        let first = if finger == Finger::Thumb { 1 } else { 0 };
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
                Segment::Digit(finger, StripPosition::ALL[k]),
            ));
        }
        chains.push(chain);
    }
    chains
}

impl Field {
    pub(super) fn of(model: &HandModel, r: &HandReconstruction) -> Field {
        let frame = PalmFrame::new(model, r);
        let mut palm: Vec<(Part, Segment)> = Vec::new();
        forearm_and_carpus(&frame, r, &mut palm);
        palm_slab_and_metacarpals(&frame, &mut palm);
        hypothenar_thenar_and_web(&frame, &mut palm);
        let chains = digit_chains(&frame);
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

    pub(super) fn distance(&self, p: DVec3) -> f64 {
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

    pub(super) fn normal(&self, p: DVec3) -> DVec3 {
        self.gradient(p).try_normalize().unwrap_or(DVec3::Z)
    }

    /// Moves a point onto the zero set by Newton steps along the gradient (never more than a cell).
    pub(super) fn project(&self, mut p: DVec3) -> DVec3 {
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
    pub(super) fn weights(&self, p: DVec3) -> ([u32; 4], [f32; 4]) {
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
