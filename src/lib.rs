//! handmocap: capture and assessment of hand and finger motion with a modular inertial sensor system.
//!
//! Data flows one way: `device` (transports, simulator) → `protocol` (bytes to typed samples) → `imu`
//! (units, calibration, axes) → `fusion` → `kinematics` → {`ui`, `render`, `recording`, exports}.
//! `anatomy` holds the shared definitions of the hand and may be used by every layer. See
//! ARCHITECTURE.md for what each module owns and may depend on.

pub mod anatomy;
pub mod broad;
pub mod cli;
pub mod device;
pub mod export;
pub mod fusion;
pub mod imu;
pub mod kinematics;
pub mod pipeline;
pub mod protocol;
pub mod recording;
pub mod render3d;
pub mod report;
pub mod stream;
pub mod ui;
