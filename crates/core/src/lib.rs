//! handmocap's pure computation: the hand (`anatomy`), IMU samples in SI units with their calibration
//! (`imu`), per-IMU orientation (`fusion`), joint angles and the posed hand (`kinematics`), and the live
//! chain that runs them on decoded data as it arrives (`pipeline`). No IO, no clock, no GUI: the same
//! code serves live data, replayed sessions and tests.
//!
//! Data flows one way inside: anatomy ← imu ← fusion ← kinematics ← pipeline (each may use the ones
//! before it). Below it is only `handmocap_protocol`, for the decoded frames and IMU ids.

pub mod anatomy;
pub mod assessment;
pub mod fusion;
pub mod imu;
pub mod kinematics;
pub mod pipeline;
