//! The local calibration store: calibrations made in the app, one JSON file per unit ID, so they are kept
//! across sessions (and used instead of the unit's flash contents) until written back to the unit.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use handmocap_protocol::{ImuCalibration, UnitInfo};

pub const STORE_FORMAT: &str = "handmocap-calibration";
pub const STORE_VERSION: u32 = 1;

/// One stored calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredCalibration {
    pub format: String,
    pub version: u32,
    pub unit_id: u32,
    pub created_utc: String,
    /// What was calibrated and how, in words (shown to the user).
    pub note: String,
    pub imus: Vec<ImuCalibration>,
}

/// A store operation failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("calibration store {path}: {}", crate::words::io_words(source))]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("calibration file {path} is not valid: {message}")]
    Invalid { path: String, message: String },
}

/// A directory of `unit-XXXXXXXX.json` files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CalibrationStore {
    dir: PathBuf,
}

impl CalibrationStore {
    pub fn new(dir: impl Into<PathBuf>) -> CalibrationStore {
        CalibrationStore { dir: dir.into() }
    }

    /// `$XDG_CONFIG_HOME/handmocap/calibration`, else `~/.config/handmocap/calibration`.
    pub fn default_dir() -> Option<PathBuf> {
        let base = std::env::var_os("XDG_CONFIG_HOME")
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))?;
        Some(base.join("handmocap").join("calibration"))
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path(&self, unit_id: u32) -> PathBuf {
        self.dir.join(format!("unit-{unit_id:08X}.json"))
    }

    /// Saves (replacing any earlier one) atomically.
    pub fn save(
        &self,
        unit_id: u32,
        imus: &[ImuCalibration],
        note: &str,
    ) -> Result<PathBuf, StoreError> {
        let path = self.path(unit_id);
        let io = |source| StoreError::Io {
            path: path.display().to_string(),
            source,
        };
        std::fs::create_dir_all(&self.dir).map_err(io)?;
        let record = StoredCalibration {
            format: STORE_FORMAT.into(),
            version: STORE_VERSION,
            unit_id,
            created_utc: humantime::format_rfc3339_seconds(std::time::SystemTime::now())
                .to_string(),
            note: note.into(),
            imus: imus.to_vec(),
        };
        let text =
            serde_json::to_string_pretty(&record).map_err(|e| io(std::io::Error::other(e)))?;
        crate::atomic_file::write_whole(&path, text.as_bytes()).map_err(io)?;
        Ok(path)
    }

    /// The stored calibration of a unit, `None` if there is none.
    pub fn load(&self, unit_id: u32) -> Result<Option<StoredCalibration>, StoreError> {
        let path = self.path(unit_id);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(StoreError::Io {
                    path: path.display().to_string(),
                    source,
                });
            }
        };
        let invalid = |message: String| StoreError::Invalid {
            path: path.display().to_string(),
            message,
        };
        let record: StoredCalibration =
            serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        if record.format != STORE_FORMAT
            || record.version > STORE_VERSION
            || record.unit_id != unit_id
        {
            return Err(invalid(format!(
                "format '{}' version {} for unit {:08X}",
                record.format, record.version, record.unit_id
            )));
        }
        Ok(Some(record))
    }

    /// Replaces the calibration of every unit that has a stored one (same IMU count); returns which
    /// units were overridden.
    pub fn apply(&self, units: &mut [UnitInfo]) -> Result<Vec<u32>, StoreError> {
        let mut applied = Vec::new();
        for u in units.iter_mut().filter(|u| u.present) {
            if let Some(stored) = self.load(u.unit_id)?
                && stored.imus.len() == u.imus.len()
            {
                u.imus = stored.imus;
                applied.push(u.unit_id);
            }
        }
        Ok(applied)
    }
}
