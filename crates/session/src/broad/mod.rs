//! BROAD benchmark support: owns reading trial/reference CSV files, the BROAD error metric and
//! whole-dataset evaluation; never estimates orientation itself (that is `handmocap_core::fusion`).
//!
//! Data: D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD—A Benchmark for Robust Inertial
//! Orientation Estimation", Data 6(7):72, 2021 (CC BY 4.0). Files are read from disk only; none
//! are shipped with the crate.

mod data_dir;
mod error;
mod eval;
mod metric;
mod reference;
mod trial;

pub use data_dir::{BROAD_DIR_ENV, default_data_dir};
pub use error::BroadError;
pub use eval::{
    EvalMode, EvalResult, TrialResult, evaluate, evaluate_with, format_table, run_online,
    trial_paths,
};
pub use metric::{ErrorAngles, ErrorRmse, error_angles, rmse_deg};
pub use reference::{ReferenceOutput, read_reference};
pub use trial::{Trial, read_trial};
