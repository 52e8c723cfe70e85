//! The app's integration tests, one binary because each links the GUI stack: the command line run
//! as a user would (record, info, export, report), the egui screens through kittest, the wgpu 3D hand
//! on lavapipe, and the architecture conventions.

mod architecture;
mod assessment_cli;
mod check_cli;
mod code_size;
mod common;
mod damaged_sessions;
mod example_session;
mod export_angles;
mod export_formats;
mod gui;
mod import_cli;
mod lab_tools;
mod messages;
mod monkey;
mod render3d;
mod report_pdf;
mod session_recording;
mod stream_udp;
mod therapist;
mod validate_cli;
