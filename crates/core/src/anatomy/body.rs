//! Body-part types (fingers, segments, joints, degrees of freedom) and their names in files and CLIs.

use serde::{Deserialize, Serialize};

/// Which hand is instrumented.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    #[default]
    Right,
    Left,
}

impl Side {
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }
}

/// A digit of the hand, radial to ulnar.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Finger {
    Thumb,
    Index,
    Middle,
    Ring,
    Little,
}

impl Finger {
    pub const ALL: [Finger; 5] = [
        Finger::Thumb,
        Finger::Index,
        Finger::Middle,
        Finger::Ring,
        Finger::Little,
    ];

    /// The name used in column headers, CLI flags and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Finger::Thumb => "thumb",
            Finger::Index => "index",
            Finger::Middle => "middle",
            Finger::Ring => "ring",
            Finger::Little => "little",
        }
    }

    pub fn from_name(name: &str) -> Option<Finger> {
        Finger::ALL.into_iter().find(|f| f.name() == name)
    }

    /// Position in [`Finger::ALL`] (0 = thumb).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The three joints of this digit, proximal first.
    pub fn joints(self) -> [Joint; 3] {
        if self == Finger::Thumb {
            [Joint::ThumbCmc, Joint::ThumbMcp, Joint::ThumbIp]
        } else {
            [Joint::Mcp(self), Joint::Pip(self), Joint::Dip(self)]
        }
    }
}

/// Where on a sensor strip an IMU sits: a hardware fact, so the protocol crate owns it.
pub use handmocap_protocol::StripPosition;

/// A rigid body segment of the forearm-hand chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Segment {
    Forearm,
    /// The hand (metacarpus), carrying the base unit.
    Hand,
    /// A segment of a digit, by the strip position that instruments it.
    Digit(Finger, StripPosition),
}

impl Segment {
    /// Number of segments in the chain (forearm, hand, 5 × 3 digit segments).
    pub const COUNT: usize = 17;

    /// All 17 segments, proximal first: forearm, hand, then each digit's three segments.
    pub const ALL: [Segment; Segment::COUNT] = {
        let mut all = [Segment::Forearm; Segment::COUNT];
        all[1] = Segment::Hand;
        let mut k = 0;
        while k < 15 {
            all[2 + k] = Segment::Digit(Finger::ALL[k / 3], StripPosition::ALL[k % 3]);
            k += 1;
        }
        all
    };

    /// [`Segment::ALL`] as an iterator.
    pub fn all() -> impl Iterator<Item = Segment> {
        Segment::ALL.into_iter()
    }

    /// Position in [`Segment::ALL`]: the storage order of [`PerSegment`](super::PerSegment), which is
    /// the only way other crates index by segment.
    pub(crate) fn index(self) -> usize {
        match self {
            Segment::Forearm => 0,
            Segment::Hand => 1,
            Segment::Digit(f, p) => 2 + f.index() * 3 + p.index(),
        }
    }

    /// Anatomical name used in files, e.g. `index_middle`, `thumb_metacarpal`.
    pub fn name(self) -> String {
        match self {
            Segment::Forearm => "forearm".to_owned(),
            Segment::Hand => "hand".to_owned(),
            Segment::Digit(f, p) => format!("{}_{}", f.name(), digit_segment_name(f, p)),
        }
    }

    /// The segment proximal to this one, `None` for the forearm.
    pub fn parent(self) -> Option<Segment> {
        match self {
            Segment::Forearm => None,
            Segment::Hand => Some(Segment::Forearm),
            Segment::Digit(_, StripPosition::Proximal) => Some(Segment::Hand),
            Segment::Digit(f, StripPosition::Middle) => {
                Some(Segment::Digit(f, StripPosition::Proximal))
            }
            Segment::Digit(f, StripPosition::Distal) => {
                Some(Segment::Digit(f, StripPosition::Middle))
            }
        }
    }

    /// The joint between this segment and its parent.
    pub fn proximal_joint(self) -> Option<Joint> {
        match self {
            Segment::Forearm => None,
            Segment::Hand => Some(Joint::Wrist),
            Segment::Digit(f, p) => Some(f.joints()[p.index()]),
        }
    }
}

fn digit_segment_name(finger: Finger, position: StripPosition) -> &'static str {
    match (finger, position) {
        (Finger::Thumb, StripPosition::Proximal) => "metacarpal",
        (Finger::Thumb, StripPosition::Middle) => "proximal",
        (_, StripPosition::Proximal) => "proximal",
        (_, StripPosition::Middle) => "middle",
        (_, StripPosition::Distal) => "distal",
    }
}

/// A joint between two adjacent segments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Joint {
    Wrist,
    ThumbCmc,
    ThumbMcp,
    ThumbIp,
    Mcp(Finger),
    Pip(Finger),
    Dip(Finger),
}

impl Joint {
    /// Number of joints (wrist + 5 digits × 3).
    pub const COUNT: usize = 16;

    /// All 16 joints: wrist, then each digit proximal to distal.
    pub const ALL: [Joint; Joint::COUNT] = {
        let mut all = [Joint::Wrist; Joint::COUNT];
        all[1] = Joint::ThumbCmc;
        all[2] = Joint::ThumbMcp;
        all[3] = Joint::ThumbIp;
        let mut f = 1;
        while f < 5 {
            all[1 + 3 * f] = Joint::Mcp(Finger::ALL[f]);
            all[2 + 3 * f] = Joint::Pip(Finger::ALL[f]);
            all[3 + 3 * f] = Joint::Dip(Finger::ALL[f]);
            f += 1;
        }
        all
    };

    /// [`Joint::ALL`] as an iterator.
    pub fn all() -> impl Iterator<Item = Joint> {
        Joint::ALL.into_iter()
    }

    /// Position in [`Joint::ALL`]: the storage order of [`PerJoint`](super::PerJoint), which is the
    /// only way other crates index by joint.
    pub(crate) fn index(self) -> usize {
        match self {
            Joint::Wrist => 0,
            Joint::ThumbCmc => 1,
            Joint::ThumbMcp => 2,
            Joint::ThumbIp => 3,
            Joint::Mcp(f) => 1 + f.index() * 3,
            Joint::Pip(f) => 2 + f.index() * 3,
            Joint::Dip(f) => 3 + f.index() * 3,
        }
    }

    /// Name used in column headers, e.g. `index_pip`, `thumb_cmc`, `wrist`.
    pub fn name(self) -> String {
        match self {
            Joint::Wrist => "wrist".to_owned(),
            Joint::ThumbCmc => "thumb_cmc".to_owned(),
            Joint::ThumbMcp => "thumb_mcp".to_owned(),
            Joint::ThumbIp => "thumb_ip".to_owned(),
            Joint::Mcp(f) => format!("{}_mcp", f.name()),
            Joint::Pip(f) => format!("{}_pip", f.name()),
            Joint::Dip(f) => format!("{}_dip", f.name()),
        }
    }

    /// The segment distal to the joint.
    pub fn distal(self) -> Segment {
        match self {
            Joint::Wrist => Segment::Hand,
            Joint::ThumbCmc => Segment::Digit(Finger::Thumb, StripPosition::Proximal),
            Joint::ThumbMcp => Segment::Digit(Finger::Thumb, StripPosition::Middle),
            Joint::ThumbIp => Segment::Digit(Finger::Thumb, StripPosition::Distal),
            Joint::Mcp(f) => Segment::Digit(f, StripPosition::Proximal),
            Joint::Pip(f) => Segment::Digit(f, StripPosition::Middle),
            Joint::Dip(f) => Segment::Digit(f, StripPosition::Distal),
        }
    }

    /// The segment proximal to the joint.
    pub fn proximal(self) -> Segment {
        match self.distal().parent() {
            Some(p) => p,
            // Only the forearm has no parent, and no joint has the forearm distal to it.
            None => Segment::Forearm,
        }
    }

    /// Approximate hinge joints (1 DoF): PIP, DIP and the thumb IP.
    pub fn is_hinge(self) -> bool {
        matches!(self, Joint::Pip(_) | Joint::Dip(_) | Joint::ThumbIp)
    }
}

/// One of the three intrinsic z-x'-y'' Euler angles of a joint (seed paper eqs. 3-5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JointDof {
    /// α about z: flexion positive, extension negative.
    Flexion,
    /// β about x': adduction positive, abduction negative.
    Adduction,
    /// γ about y'': pronation positive, supination negative.
    Rotation,
}

impl JointDof {
    pub const ALL: [JointDof; 3] = [JointDof::Flexion, JointDof::Adduction, JointDof::Rotation];

    pub fn name(self) -> &'static str {
        match self {
            JointDof::Flexion => "flexion",
            JointDof::Adduction => "adduction",
            JointDof::Rotation => "rotation",
        }
    }

    /// Column name of this angle of `joint` in degrees, e.g. `index_pip_flexion_deg`.
    pub fn column(self, joint: Joint) -> String {
        format!("{}_{}_deg", joint.name(), self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_joint_links_a_segment_to_its_parent() {
        let joints: Vec<Joint> = Joint::all().collect();
        assert_eq!(joints.len(), Joint::COUNT);
        let by_finger: Vec<Joint> = std::iter::once(Joint::Wrist)
            .chain(Finger::ALL.into_iter().flat_map(Finger::joints))
            .collect();
        assert_eq!(joints, by_finger);
        for (i, j) in joints.into_iter().enumerate() {
            assert_eq!(j.index(), i);
            assert_eq!(j.distal().proximal_joint(), Some(j));
            assert_eq!(j.distal().parent(), Some(j.proximal()));
        }
    }

    #[test]
    fn segment_and_joint_names_are_unique() {
        let mut seg: Vec<String> = Segment::all().map(Segment::name).collect();
        assert_eq!(seg.len(), Segment::COUNT);
        for (i, s) in Segment::all().enumerate() {
            assert_eq!(s.index(), i);
        }
        seg.sort();
        seg.dedup();
        assert_eq!(seg.len(), 17);
        assert_eq!(
            Segment::Digit(Finger::Thumb, StripPosition::Proximal).name(),
            "thumb_metacarpal"
        );
        assert_eq!(
            JointDof::Flexion.column(Joint::Dip(Finger::Index)),
            "index_dip_flexion_deg"
        );
    }
}
