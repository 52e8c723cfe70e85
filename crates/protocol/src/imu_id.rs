//! Identity of the 17 IMU slots of a base unit and of the units (strips, base, forearm) that carry them.

#[cfg(feature = "alloc")]
use alloc::{borrow::ToOwned, format, string::String, vec::Vec};

use serde::{Deserialize, Serialize};

/// Where on a sensor strip an IMU sits. A strip carries one IMU per segment of its digit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StripPosition {
    /// Nearest the connector: the proximal phalanx (thumb: the metacarpal).
    Proximal,
    /// Middle phalanx (thumb: the proximal phalanx).
    Middle,
    /// Distal phalanx.
    Distal,
}

impl StripPosition {
    pub const ALL: [StripPosition; 3] = [
        StripPosition::Proximal,
        StripPosition::Middle,
        StripPosition::Distal,
    ];

    pub fn index(self) -> usize {
        self as usize
    }
}

/// One of the seven units that can carry IMUs: five strip ports, the base unit, the forearm sensor.
/// Deserialisation checks the port number, so a hand-edited file cannot name a sixth port.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "UnitSlotRepr")]
pub enum UnitSlot {
    /// Strip connector 0..=4 (labelled 1–5 on the housing).
    Port(u8),
    Base,
    Forearm,
}

/// The unchecked serialised form of [`UnitSlot`].
#[derive(Deserialize)]
enum UnitSlotRepr {
    Port(u8),
    Base,
    Forearm,
}

/// A port or IMU number out of range, as deserialisation reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoSuchSlot {
    Port(u8),
    Imu(u8),
}

impl core::fmt::Display for NoSuchSlot {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            NoSuchSlot::Port(p) => write!(f, "strip port {p} does not exist (ports are 0..=4)"),
            NoSuchSlot::Imu(i) => write!(f, "IMU {i} does not exist (IMUs are 0..=16)"),
        }
    }
}

impl TryFrom<UnitSlotRepr> for UnitSlot {
    type Error = NoSuchSlot;

    fn try_from(r: UnitSlotRepr) -> Result<Self, Self::Error> {
        match r {
            UnitSlotRepr::Port(p) if p < UnitSlot::STRIP_PORTS => Ok(UnitSlot::Port(p)),
            UnitSlotRepr::Port(p) => Err(NoSuchSlot::Port(p)),
            UnitSlotRepr::Base => Ok(UnitSlot::Base),
            UnitSlotRepr::Forearm => Ok(UnitSlot::Forearm),
        }
    }
}

impl UnitSlot {
    pub const STRIP_PORTS: u8 = 5;

    pub fn all() -> impl Iterator<Item = UnitSlot> {
        (0..Self::STRIP_PORTS)
            .map(UnitSlot::Port)
            .chain([UnitSlot::Base, UnitSlot::Forearm])
    }

    /// Wire code: ports 0..=4, base 5, forearm 6.
    pub fn code(self) -> u8 {
        match self {
            UnitSlot::Port(p) => p,
            UnitSlot::Base => 5,
            UnitSlot::Forearm => 6,
        }
    }

    pub fn from_code(code: u8) -> Option<UnitSlot> {
        match code {
            0..=4 => Some(UnitSlot::Port(code)),
            5 => Some(UnitSlot::Base),
            6 => Some(UnitSlot::Forearm),
            _ => None,
        }
    }

    /// The IMUs this unit carries, proximal first.
    /// How many IMUs the slot holds (3 on a strip, 1 otherwise).
    pub fn imu_count(self) -> usize {
        match self {
            UnitSlot::Port(_) => 3,
            UnitSlot::Base | UnitSlot::Forearm => 1,
        }
    }

    /// The IMUs this unit carries, proximal first, without allocating.
    pub fn imu_ids(self) -> impl Iterator<Item = ImuId> {
        let first = match self {
            UnitSlot::Port(p) => 1 + p * 3,
            UnitSlot::Base => ImuId::BASE.0,
            UnitSlot::Forearm => ImuId::FOREARM.0,
        };
        (first..first + self.imu_count() as u8).map(ImuId)
    }

    #[cfg(feature = "alloc")]
    pub fn imus(self) -> Vec<ImuId> {
        self.imu_ids().collect()
    }

    #[cfg(feature = "alloc")]
    pub fn label(self) -> String {
        match self {
            UnitSlot::Port(p) => format!("port {}", p + 1),
            UnitSlot::Base => "base unit".to_owned(),
            UnitSlot::Forearm => "forearm".to_owned(),
        }
    }
}

/// Wire number of an IMU: 0 = base unit, 1..=15 = strip port p position s as `1 + 3p + s`, 16 = forearm.
/// Deserialisation checks the range.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "u8")]
pub struct ImuId(u8);

impl TryFrom<u8> for ImuId {
    type Error = NoSuchSlot;

    fn try_from(raw: u8) -> Result<Self, Self::Error> {
        ImuId::new(raw).ok_or(NoSuchSlot::Imu(raw))
    }
}

/// Where an IMU sits physically.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ImuLocation {
    Base,
    Strip { port: u8, position: StripPosition },
    Forearm,
}

impl ImuId {
    pub const COUNT: usize = 17;
    pub const BASE: ImuId = ImuId(0);
    pub const FOREARM: ImuId = ImuId(16);

    pub fn new(raw: u8) -> Option<ImuId> {
        (usize::from(raw) < Self::COUNT).then_some(ImuId(raw))
    }

    pub fn all() -> impl Iterator<Item = ImuId> {
        (0..Self::COUNT as u8).map(ImuId)
    }

    pub fn strip(port: u8, position: StripPosition) -> Option<ImuId> {
        (port < UnitSlot::STRIP_PORTS).then(|| ImuId(1 + port * 3 + position.index() as u8))
    }

    pub fn raw(self) -> u8 {
        self.0
    }

    pub fn index(self) -> usize {
        usize::from(self.0)
    }

    pub fn location(self) -> ImuLocation {
        match self.0 {
            0 => ImuLocation::Base,
            16 => ImuLocation::Forearm,
            n => {
                let k = n - 1;
                ImuLocation::Strip {
                    port: k / 3,
                    position: StripPosition::ALL[usize::from(k % 3)],
                }
            }
        }
    }

    pub fn slot(self) -> UnitSlot {
        match self.location() {
            ImuLocation::Base => UnitSlot::Base,
            ImuLocation::Forearm => UnitSlot::Forearm,
            ImuLocation::Strip { port, .. } => UnitSlot::Port(port),
        }
    }

    /// Short label for logs and tables, e.g. `port 2/middle`, `base`, `forearm`.
    #[cfg(feature = "alloc")]
    pub fn label(self) -> String {
        match self.location() {
            ImuLocation::Base => "base".to_owned(),
            ImuLocation::Forearm => "forearm".to_owned(),
            ImuLocation::Strip { port, position } => {
                let pos = match position {
                    StripPosition::Proximal => "proximal",
                    StripPosition::Middle => "middle",
                    StripPosition::Distal => "distal",
                };
                format!("port {}/{pos}", port + 1)
            }
        }
    }
}

impl core::fmt::Display for ImuId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "IMU {} (", self.0)?;
        match self.location() {
            ImuLocation::Base => write!(f, "base)"),
            ImuLocation::Forearm => write!(f, "forearm)"),
            ImuLocation::Strip { port, position } => {
                let pos = match position {
                    StripPosition::Proximal => "proximal",
                    StripPosition::Middle => "middle",
                    StripPosition::Distal => "distal",
                };
                write!(f, "port {}/{pos})", port + 1)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imu_ids_map_one_to_one_onto_slots_and_positions() {
        let mut seen = 0;
        for slot in UnitSlot::all() {
            for imu in slot.imus() {
                assert_eq!(imu.slot(), slot);
                assert_eq!(UnitSlot::from_code(slot.code()), Some(slot));
                seen += 1;
            }
        }
        assert_eq!(seen, ImuId::COUNT);
        assert_eq!(ImuId::strip(4, StripPosition::Distal), ImuId::new(15));
        assert_eq!(ImuId::new(17), None);
        assert!(serde_json::from_str::<ImuId>("17").is_err());
        assert_eq!(serde_json::from_str::<ImuId>("16").unwrap(), ImuId::FOREARM);
        assert!(serde_json::from_str::<UnitSlot>(r#"{"Port":7}"#).is_err());
        assert_eq!(
            serde_json::from_str::<UnitSlot>(r#"{"Port":4}"#).unwrap(),
            UnitSlot::Port(4)
        );
    }
}
