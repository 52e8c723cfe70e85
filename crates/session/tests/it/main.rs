//! The session crate's integration tests, one binary (each test binary links the whole dependency
//! tree): the simulated base unit through the real link and decoder, sessions on disk, fusion on
//! BROAD and the simulator, kinematics against the simulator's truth, fuzzed inputs.

mod assessment_completion;
mod assessment_scores;
mod broad_figures;
mod broad_metric;
mod broad_reader;
mod calibration_store;
mod common;
mod damaged_session;
mod firmware_bytes;
mod fusion_bad_input;
mod fusion_on_simulator;
mod fusion_reference_agreement;
mod fuzz_inputs;
mod heading_constraints;
mod imu_calibration_on_simulator;
mod kinematics_accuracy;
mod kinematics_paper_fig4;
mod link_bit_exact;
mod link_faults;
mod lsl_markers;
mod mag_calibration_live;
mod magnetometer_free;
mod patient_progress;
mod realism_accuracy;
mod realism_effects;
mod remote_control;
mod replay_equals_live;
mod reprocess_session;
mod validate_reference;
