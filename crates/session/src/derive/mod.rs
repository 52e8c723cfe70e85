//! Derivation: a session on disk → per-IMU orientations (`reprocess`) → joint angles at a fixed rate
//! (`angles`) → poses, all through one loaded-session type, [`DerivedSession`], that exports, the
//! report, reprocessing and the app's Review screen share; `replay` re-runs the live chain on a raw
//! log (what the app showed and streamed), and `calibrate` makes sensor calibrations from a session.
//! Reads sessions; never writes one except `reprocess`'s derived orientations beside it.
//!
//! The angle series (about 0.45 GB per hour of 17 IMUs at 100 Hz) is held once: the segment
//! orientations overwrite the sensor orientations they come from. The JSON export serialises it
//! column by column; a report's comparison session keeps only its range of motion.

pub mod angles;
pub mod calibrate;
pub mod check;
pub mod replay;
pub mod reprocess;
pub mod spill;

/// Where derived data goes inside a session directory; everything in it can be deleted and rebuilt.
pub const DERIVED_DIR: &str = "derived";

use std::path::{Path, PathBuf};

use handmocap_core::kinematics::KinematicsOptions;

use crate::recording::SessionMeta;
use angles::{AngleSeries, session_angles};
use reprocess::{ReprocessError, ReprocessMode};

/// A session read from disk with its joint angles derived: what every consumer of a recorded session
/// works from (exports, the PDF report, Review). 3D positions come from
/// `kinematics::reconstruct` on `series`, never from a second forward kinematics.
#[derive(Clone, Debug)]
pub struct DerivedSession {
    pub dir: PathBuf,
    pub meta: SessionMeta,
    pub series: AngleSeries,
}

impl DerivedSession {
    /// Reads the session at `dir` and derives its angle series at `rate_hz` (the expensive part,
    /// shared by all formats); `progress` goes from 0 to 1.
    pub fn load(
        dir: &Path,
        mode: ReprocessMode,
        rate_hz: f64,
        options: &KinematicsOptions,
        progress: &(dyn Fn(f64) + Sync),
    ) -> Result<DerivedSession, ReprocessError> {
        let meta = SessionMeta::read(dir)?;
        let series = session_angles(dir, mode, rate_hz, options, progress)?;
        Ok(DerivedSession {
            dir: dir.to_owned(),
            meta,
            series,
        })
    }
}
