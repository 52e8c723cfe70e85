//! Locates the BROAD data directory (env var or crate-relative default); never reads the files.

use std::path::PathBuf;

/// Environment variable that overrides the BROAD data directory.
pub const BROAD_DIR_ENV: &str = "HANDMOCAP_BROAD_DIR";

/// Directory holding the BROAD trial CSVs: `$HANDMOCAP_BROAD_DIR` if set (and non-empty),
/// else `<repository>/../shared/data/broad`. The directory may not exist; callers check.
pub fn default_data_dir() -> PathBuf {
    match std::env::var_os(BROAD_DIR_ENV) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        // The repository root is two levels above this crate's manifest.
        _ => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/broad"),
    }
}
