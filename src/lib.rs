//! handmocap, the app: the egui assessment screens (`ui`), the wgpu 3D hand (`render3d`) and the
//! command line (`cli`), with the support log (`support_log`) and the sessions' hand pictures
//! (`pictures`). Everything below lives in the workspace's layer crates: `handmocap_protocol`
//! (wire format, `no_std`), `handmocap_core` (pure computation) and `handmocap_session` (devices,
//! acquisition, sessions, exports, report, streaming). See ARCHITECTURE.md.

pub mod cli;
pub mod pictures;
pub mod render3d;
pub mod support_log;
pub mod ui;
