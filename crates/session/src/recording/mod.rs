//! Sessions on disk: the append-only raw log, `session.json`, the recorder that writes both while data
//! arrives, and the reader that replays a raw log through the live decoder. Never talks to a device.

pub mod calibration_store;
pub mod epochs;
pub mod raw_log;
pub mod recorder;
pub mod repair;
pub mod session;
pub mod store;
pub mod summary;

pub use recorder::{RecordError, Recorder};
pub use session::{
    AttachmentCheckResult, AttachmentFinding, Marker, SessionError, SessionMeta, SessionSource,
};
pub use summary::{SessionSummary, replay_raw_log, replay_raw_log_timed, summarize};
