//! The simulated subject: one person's hand, drawn per seed around the population average the
//! estimator's model also starts from, and moved by its own forward kinematics. It shares no
//! composition with the estimator (`anatomy::compose_segments` and `HandModel::positions` are not
//! called here): its segment lengths, joint centres, joint axes, the thumb CMC's non-orthogonal and
//! offset axes, the couplings between joints and the flat hand on the table are its own.
//!
//! A joint rotates its distal segment by `T · R_z(f) · R_x(a) · R_y(r) · T⁻¹`, where `T` is the
//! joint's axis tilt from the model's: the angles a goniometer would read about the joint's own axes
//! are the truth (`truth.csv`); seen in the model's frames they mix into the other degrees of freedom
//! by about the tilt. The thumb CMC turns about a flexion axis and an abduction axis that are not
//! orthogonal and pass a few millimetres apart (Hollister et al., J Hand Surg Am 17:846, 1992), so the
//! metacarpal's base moves as it abducts.

use glam::{DQuat, DVec3};
use rand::Rng;
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

use super::realism::RealismParams;
use super::trajectory::HandPose;
use handmocap_core::anatomy::{
    Finger, HandModel, Joint, PerJoint, PerSegment, Segment, Side, StripPosition, mirror_rotation,
};

/// One digit of the subject, in the (right or left) hand's own ISB frames.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Digit {
    base_in_hand_m: DVec3,
    hand_from_neutral: DQuat,
    lengths_m: [f64; 3],
    sensor_dorsal_offset_m: f64,
    /// Axis tilt of each of the digit's three joints.
    tilt: [DQuat; 3],
    /// Where each joint's centre sits off the model's, in the proximal segment's frame (the first:
    /// in the hand's).
    centre_offset_m: [DVec3; 3],
}

/// The thumb CMC's two axes: the abduction axis is the model's x turned about y by
/// `non_orthogonal_rad` and passes `offset_m` distal of the flexion axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CmcAxes {
    non_orthogonal_rad: f64,
    offset_m: f64,
}

/// One simulated person's hand.
#[derive(Clone, Debug, PartialEq)]
pub struct Subject {
    side: Side,
    forearm_sensor_in_forearm_m: DVec3,
    hand_sensor_in_hand_m: DVec3,
    wrist_tilt: DQuat,
    digits: [Digit; 5],
    cmc: CmcAxes,
    /// DIP = ratio · PIP in free motion, per finger (thumb unused); `None`: independent joints.
    dip_pip_ratio: Option<[f64; 5]>,
    mcp_abduction_zero_at_rad: Option<f64>,
    /// Flexion of each joint with the hand flat on the table, rad.
    flat_rad: PerJoint<f64>,
}

/// Where the subject's bones and sensors are at one instant, world coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct SubjectPose {
    pub world_from_segment: PerSegment<DQuat>,
    pub sensors_m: PerSegment<DVec3>,
    /// For each digit: proximal joint centre, two interphalangeal joint centres and the tip.
    pub digit_points_m: [[DVec3; 4]; 5],
}

fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    rng.sample(StandardNormal)
}

fn normal_vec(rng: &mut Xoshiro256PlusPlus, sigma: f64) -> DVec3 {
    DVec3::new(normal(rng), normal(rng), normal(rng)) * sigma
}

/// A rotation by an angle drawn N(0, sigma) about a random axis.
fn small_rotation(rng: &mut Xoshiro256PlusPlus, sigma_rad: f64) -> DQuat {
    let axis = normal_vec(rng, 1.0).normalize_or(DVec3::Z);
    DQuat::from_axis_angle(axis, normal(rng) * sigma_rad)
}

/// The thumb's and fingers' (MCP, PIP, DIP)-like position of a joint in its digit.
fn joint_rank(joint: Joint) -> Option<usize> {
    match joint {
        Joint::ThumbCmc | Joint::Mcp(_) => Some(0),
        Joint::ThumbMcp | Joint::Pip(_) => Some(1),
        Joint::ThumbIp | Joint::Dip(_) => Some(2),
        Joint::Wrist => None,
    }
}

impl Subject {
    /// The estimator's model itself (the `ideal` level).
    pub fn of_model(model: &HandModel) -> Subject {
        Subject::draw(
            model,
            &RealismParams::IDEAL,
            &mut rand::SeedableRng::seed_from_u64(0),
        )
    }

    /// A subject around `model` (the average hand at the entered size and side) with the spreads of
    /// `p`. Draws nothing from `rng` that depends on the side, so both hands of a seed are mirror
    /// images.
    pub fn draw(model: &HandModel, p: &RealismParams, rng: &mut Xoshiro256PlusPlus) -> Subject {
        let right = model.clone().for_side(Side::Right);
        let deg = f64::to_radians;
        let mut digits = right.digits.map(|g| Digit {
            base_in_hand_m: g.base_in_hand_m,
            hand_from_neutral: g.hand_from_neutral,
            lengths_m: g.lengths_m,
            sensor_dorsal_offset_m: g.sensor_dorsal_offset_m,
            tilt: [DQuat::IDENTITY; 3],
            centre_offset_m: [DVec3::ZERO; 3],
        });
        for d in &mut digits {
            for l in &mut d.lengths_m {
                *l *= (1.0 + normal(rng) * p.segment_length_rel).clamp(0.8, 1.2);
            }
            for t in &mut d.tilt {
                *t = small_rotation(rng, deg(p.axis_tilt_deg));
            }
            for c in &mut d.centre_offset_m {
                *c = normal_vec(rng, p.joint_centre_m);
            }
            d.hand_from_neutral =
                (d.hand_from_neutral * small_rotation(rng, deg(p.digit_neutral_deg))).normalize();
        }
        let wrist_tilt = small_rotation(rng, deg(p.axis_tilt_deg));
        let spread = |rng: &mut Xoshiro256PlusPlus| (1.0 + 0.3 * normal(rng)).clamp(0.4, 1.6);
        let cmc = CmcAxes {
            non_orthogonal_rad: deg(p.cmc_non_orthogonal_deg) * spread(rng),
            offset_m: p.cmc_axis_offset_m * spread(rng),
        };
        let dip_pip_ratio = p
            .dip_pip_ratio
            .map(|(mean, sd)| [0; 5].map(|_| (mean + sd * normal(rng)).clamp(0.3, 1.0)));
        let flat_rad = PerJoint::from_fn(|j| match joint_rank(j) {
            Some(k) if j != Joint::ThumbCmc => {
                deg(p.flat_mean_deg[k] + p.flat_spread_deg[k] * normal(rng))
            }
            _ => 0.0,
        });
        let subject = Subject {
            side: Side::Right,
            forearm_sensor_in_forearm_m: right.forearm_sensor_in_forearm_m,
            hand_sensor_in_hand_m: right.hand_sensor_in_hand_m,
            wrist_tilt,
            digits,
            cmc,
            dip_pip_ratio,
            mcp_abduction_zero_at_rad: p.mcp_abduction_zero_at_deg.map(deg),
            flat_rad,
        };
        subject.for_side(model.side)
    }

    /// The mirror image for a left hand (geometry reflected through the hand's x-y plane).
    fn for_side(mut self, side: Side) -> Subject {
        if side == self.side {
            return self;
        }
        self.side = side;
        let flip = |v: DVec3| DVec3::new(v.x, v.y, -v.z);
        self.forearm_sensor_in_forearm_m = flip(self.forearm_sensor_in_forearm_m);
        self.hand_sensor_in_hand_m = flip(self.hand_sensor_in_hand_m);
        self.wrist_tilt = mirror_rotation(self.wrist_tilt);
        for d in &mut self.digits {
            d.base_in_hand_m = flip(d.base_in_hand_m);
            d.hand_from_neutral = mirror_rotation(d.hand_from_neutral);
            d.tilt = d.tilt.map(mirror_rotation);
            d.centre_offset_m = d.centre_offset_m.map(flip);
        }
        self
    }

    /// The same person's right hand (the mirror image of a left one).
    pub fn right(&self) -> Subject {
        self.clone().for_side(Side::Right)
    }

    /// How long the subject's segment is, m (tests, docs).
    pub fn segment_length_m(&self, finger: Finger, position: StripPosition) -> f64 {
        self.digits[finger.index()].lengths_m[position.index()]
    }

    /// The joint's flexion with the hand flat on the table, rad.
    pub fn flat_rad(&self, joint: Joint) -> f64 {
        self.flat_rad[joint]
    }

    /// The subject's own hand on the scripted angles: the flat hand's angles added to every
    /// flexion, the MCP's ab/adduction narrowed as it flexes, and (in free motion) DIP following
    /// PIP. The result is the truth.
    pub fn shape(&self, angles: &mut PerJoint<[f64; 3]>, free_motion: bool) {
        for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
            if let (Some(ratio), true) = (self.dip_pip_ratio, free_motion) {
                // DIP follows PIP; a fifth of the scripted DIP motion stays its own.
                let (pip, dip) = (angles[Joint::Pip(f)][0], angles[Joint::Dip(f)][0]);
                angles[Joint::Dip(f)][0] = 0.8 * ratio[f.index()] * pip + 0.2 * dip;
            }
            if let Some(zero_at) = self.mcp_abduction_zero_at_rad {
                let mcp = &mut angles[Joint::Mcp(f)];
                mcp[1] *= (1.0 - mcp[0].max(0.0) / zero_at).clamp(0.0, 1.0);
            }
        }
        for j in Joint::all() {
            angles[j][0] += self.flat_rad[j];
        }
    }

    /// A joint's rotation about its own (tilted) axes; the left hand turns ab/adduction and
    /// rotation the other way about its right-handed axes, as the model does.
    fn joint_rotation(&self, tilt: DQuat, [f, a, r]: [f64; 3]) -> DQuat {
        let (a, r) = match self.side {
            Side::Right => (a, r),
            Side::Left => (-a, -r),
        };
        let local =
            DQuat::from_rotation_z(f) * DQuat::from_rotation_x(a) * DQuat::from_rotation_y(r);
        (tilt * local * tilt.inverse()).normalize()
    }

    /// The thumb CMC: flexion about the tilted z, then abduction about a non-orthogonal axis that
    /// passes `offset_m` distally, then axial rotation. Returns the rotation and where the
    /// metacarpal's origin moves, in the CMC's (tilted) proximal frame.
    fn cmc_rotation(&self, tilt: DQuat, [f, a, r]: [f64; 3]) -> (DQuat, DVec3) {
        let (a, r, turn) = match self.side {
            Side::Right => (a, r, self.cmc.non_orthogonal_rad),
            Side::Left => (-a, -r, -self.cmc.non_orthogonal_rad),
        };
        let abduction_axis = DQuat::from_rotation_y(turn) * DVec3::X;
        let r_f = DQuat::from_rotation_z(f);
        let r_a = DQuat::from_axis_angle(abduction_axis, a);
        let through = DVec3::new(0.0, -self.cmc.offset_m, 0.0);
        let origin = tilt * r_f * (through - r_a * through);
        let rot = tilt * r_f * r_a * DQuat::from_rotation_y(r) * tilt.inverse();
        (rot.normalize(), origin)
    }

    /// Bones and sensors of the subject in `pose` (whose angles are the subject's own, see
    /// [`Subject::shape`]).
    pub fn pose(&self, pose: &HandPose) -> SubjectPose {
        let angles = &pose.joint_angles_rad;
        let world_from_forearm = pose.world_from_forearm;
        let world_from_hand = (world_from_forearm
            * self.joint_rotation(self.wrist_tilt, angles[Joint::Wrist]))
        .normalize();
        let mut world_from_segment = PerSegment::splat(DQuat::IDENTITY);
        let mut sensors_m = PerSegment::splat(DVec3::ZERO);
        world_from_segment[Segment::Forearm] = world_from_forearm;
        world_from_segment[Segment::Hand] = world_from_hand;
        sensors_m[Segment::Forearm] =
            pose.wrist_m + world_from_forearm * self.forearm_sensor_in_forearm_m;
        sensors_m[Segment::Hand] = pose.wrist_m + world_from_hand * self.hand_sensor_in_hand_m;
        let mut digit_points_m = [[DVec3::ZERO; 4]; 5];
        for finger in Finger::ALL {
            let d = &self.digits[finger.index()];
            let mut frame = world_from_hand * d.hand_from_neutral;
            let mut joint_m =
                pose.wrist_m + world_from_hand * (d.base_in_hand_m + d.centre_offset_m[0]);
            digit_points_m[finger.index()][0] = joint_m;
            for (k, joint) in finger.joints().into_iter().enumerate() {
                if joint == Joint::ThumbCmc {
                    let (rot, origin) = self.cmc_rotation(d.tilt[k], angles[joint]);
                    joint_m += frame * origin;
                    frame = (frame * rot).normalize();
                } else {
                    frame = (frame * self.joint_rotation(d.tilt[k], angles[joint])).normalize();
                }
                let segment = joint.distal();
                world_from_segment[segment] = frame;
                let length_m = d.lengths_m[k];
                sensors_m[segment] =
                    joint_m + frame * DVec3::new(-d.sensor_dorsal_offset_m, -0.5 * length_m, 0.0);
                joint_m += frame * DVec3::new(0.0, -length_m, 0.0);
                if let Some(next) = d.centre_offset_m.get(k + 1) {
                    joint_m += frame * *next;
                }
                digit_points_m[finger.index()][k + 1] = joint_m;
            }
        }
        SubjectPose {
            world_from_segment,
            sensors_m,
            digit_points_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::sim::realism::Realism;
    use handmocap_core::anatomy::compose_segments;
    use rand::SeedableRng;

    fn pose_with(angles: PerJoint<[f64; 3]>) -> HandPose {
        HandPose {
            wrist_m: DVec3::new(0.1, -0.2, 0.9),
            world_from_forearm: DQuat::from_rotation_x(0.4) * DQuat::from_rotation_z(1.2),
            joint_angles_rad: angles,
        }
    }

    fn some_angles() -> PerJoint<[f64; 3]> {
        let mut a = PerJoint::splat([0.0; 3]);
        for (k, j) in Joint::all().enumerate() {
            let k = k as f64;
            a[j] = [0.1 + 0.07 * k, 0.02 * k - 0.15, 0.04 - 0.01 * k];
        }
        a
    }

    #[test]
    fn the_ideal_subject_is_the_model() {
        for side in [Side::Right, Side::Left] {
            let model = HandModel::scaled(0.19, 0.086).unwrap().for_side(side);
            let subject = Subject::of_model(&model);
            let pose = pose_with(some_angles());
            let ours = subject.pose(&pose);
            let theirs = compose_segments(&model, pose.world_from_forearm, &pose.joint_angles_rad);
            let positions = model.positions(&theirs, pose.wrist_m);
            for s in Segment::all() {
                assert!(
                    1.0 - ours.world_from_segment[s].dot(theirs[s]).abs() < 1e-12,
                    "{s:?}"
                );
                assert!((ours.sensors_m[s] - positions.sensors_m[s]).length() < 1e-12);
            }
            for (a, b) in ours.digit_points_m.iter().zip(&positions.digit_points_m) {
                for (x, y) in a.iter().zip(b) {
                    assert!((*x - *y).length() < 1e-12);
                }
            }
        }
    }

    /// The typical subject is not the model: segment lengths spread by the documented 2.5 %, joints
    /// tilted, and the thumb's base moves as it abducts.
    #[test]
    fn a_typical_subject_departs_from_the_model_by_the_documented_amounts() {
        let model = HandModel::average().unwrap();
        let p = Realism::Typical.params();
        let mut rel = Vec::new();
        let mut tilt_deg = Vec::new();
        for seed in 0..40 {
            let s = Subject::draw(&model, &p, &mut Xoshiro256PlusPlus::seed_from_u64(seed));
            for f in Finger::ALL {
                for pos in StripPosition::ALL {
                    let l = s.segment_length_m(f, pos);
                    rel.push(l / model.digit(f).lengths_m[pos.index()] - 1.0);
                }
                for t in s.digits[f.index()].tilt {
                    tilt_deg.push(t.angle_between(DQuat::IDENTITY).to_degrees());
                }
            }
        }
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        let r = rms(&rel);
        assert!((0.02..0.03).contains(&r), "length spread {r}");
        // A rotation by N(0, σ) about a random axis: RMS angle σ.
        let t = rms(&tilt_deg);
        assert!((2.5..3.5).contains(&t), "tilt {t}°");
        // The thumb's metacarpal base moves by millimetres as the CMC abducts (offset axes).
        let s = Subject::draw(&model, &p, &mut Xoshiro256PlusPlus::seed_from_u64(3));
        let base = |abd: f64| {
            let mut a = PerJoint::splat([0.0; 3]);
            a[Joint::ThumbCmc] = [0.0, abd, 0.0];
            s.pose(&pose_with(a)).digit_points_m[0][1]
        };
        let tip_move = (base(0.8) - base(0.0)).length();
        let ideal = Subject::of_model(&model);
        let mut a = PerJoint::splat([0.0; 3]);
        a[Joint::ThumbCmc] = [0.0, 0.8, 0.0];
        let ideal_move = (ideal.pose(&pose_with(a)).digit_points_m[0][1]
            - ideal
                .pose(&pose_with(PerJoint::splat([0.0; 3])))
                .digit_points_m[0][1])
            .length();
        assert!(
            (tip_move - ideal_move).abs() > 2e-4,
            "{tip_move} vs {ideal_move}"
        );
    }

    #[test]
    fn dip_follows_pip_and_mcp_abduction_narrows_with_flexion() {
        let model = HandModel::average().unwrap();
        let p = Realism::Typical.params();
        let s = Subject::draw(&model, &p, &mut Xoshiro256PlusPlus::seed_from_u64(9));
        let mut a = PerJoint::splat([0.0; 3]);
        a[Joint::Pip(Finger::Ring)][0] = 1.5;
        a[Joint::Mcp(Finger::Ring)] = [std::f64::consts::FRAC_PI_4, 0.2, 0.0];
        s.shape(&mut a, true);
        let ratio = s.dip_pip_ratio.unwrap()[Finger::Ring.index()];
        let want = s.flat_rad(Joint::Dip(Finger::Ring)) + 0.8 * ratio * 1.5;
        assert!((a[Joint::Dip(Finger::Ring)][0] - want).abs() < 1e-12);
        // 45° of a 90° zero: half the abduction left.
        let left = a[Joint::Mcp(Finger::Ring)][1] / 0.2;
        assert!((left - 0.5).abs() < 1e-12, "{left}");
    }
}
