//! Clinical assessment (docs/ASSESSMENT.md): protocols as data (`protocol`), the clinical scores of a
//! joint-angle series (`scores`: range of motion in words, TAM/TPM and their grade against normal
//! values, individuation, thumb opposition) and movement quality (`smoothness`: SPARC, peak speed,
//! movement time, tremor power). Pure computation on angle series; the session crate applies it to
//! recorded sessions.

pub mod protocol;
pub mod scores;
pub mod smoothness;

pub use protocol::{Mode, Protocol, ProtocolError, Task, TaskKind};
pub use scores::{
    FingerScores, Grade, JointRom, NORMAL_SOURCE, grade, individuation, joint_rom,
    normal_flexion_deg, normal_tam_deg, tam,
};
pub use smoothness::{MovementQuality, movement_quality, sparc, tremor_ratio};
