//! Orientation estimation (sensor fusion) for one IMU: owns the online filter, its parameters,
//! diagnostics and the offline (acausal) estimator; never reads files or talks to hardware.
//!
//! Frames: every output quaternion is `world_from_sensor`, mapping sensor-frame vectors into an
//! East-North-Up world frame (scalar-first when written out; glam stores it as xyzw). The 9D
//! heading follows the horizontal magnetic field ("magnetic north" along +y). Radians and SI
//! units throughout.
//!
//! The core algorithm is VQF (D. Laidig, T. Seel, "VQF: Highly accurate IMU orientation
//! estimation with bias estimation and magnetic disturbance rejection", Information Fusion 91,
//! 2023), provided by the `vqf-rs` crate and verified against the authors' reference output.
//! This module adds input validation, gap handling, diagnostics and the offline smoother.

mod coefficients;
mod diagnostics;
mod error;
mod filter;
mod heading;
mod offline;
mod params;
mod sample;
mod state;

pub use coefficients::{FilterCoefficients, SamplePeriods};
pub use diagnostics::FilterDiagnostics;
pub use error::FusionError;
pub use filter::OrientationFilter;
pub use heading::{FieldReading, MagHeading, heading_between};
pub use offline::{
    OfflineError, SampleSource, estimate_offline, estimate_offline_at, estimate_offline_headings_at,
};
pub use params::FilterParams;
pub use sample::ImuSample;
