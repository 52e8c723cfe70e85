//! The support log: one line per event worth knowing when a clinic calls for help (the app's start,
//! connections and their failures, recordings started and saved, errors shown, the command line's
//! errors and any panic), in `handmocap.log` of the per-user state directory (Linux:
//! `$XDG_STATE_HOME/handmocap`, by default `~/.local/state/handmocap`; `HANDMOCAP_LOG` names another
//! file). It holds no patient data beyond the pseudonyms already in session folder names.
//!
//! Records of handmocap's own code are kept from level info, other crates' (wgpu, winit, …) from
//! warn. The file is kept below [`MAX_BYTES`]: when it grows past that, it becomes `handmocap.log.1`
//! and a new one starts.

use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Mutex;

/// The log file's size at which it is rotated.
pub const MAX_BYTES: u64 = 4 << 20;

/// Where the log goes: `HANDMOCAP_LOG`, else `handmocap.log` in the per-user state directory (on
/// platforms without one, beside the sessions in the data directory).
pub fn log_path() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("HANDMOCAP_LOG").filter(|v| !v.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let dirs = directories::ProjectDirs::from("", "", "handmocap")?;
    let dir = dirs.state_dir().unwrap_or_else(|| dirs.data_local_dir());
    Some(dir.join("handmocap.log"))
}

struct FileLog {
    path: PathBuf,
    file: Mutex<Option<std::fs::File>>,
}

impl FileLog {
    fn open(path: &std::path::Path) -> Option<std::fs::File> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).ok()?;
        }
        if std::fs::metadata(path).is_ok_and(|m| m.len() > MAX_BYTES) {
            let mut old = path.as_os_str().to_owned();
            old.push(".1");
            let _ = std::fs::rename(path, old);
        }
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .ok()
    }
}

impl log::Log for FileLog {
    fn enabled(&self, m: &log::Metadata<'_>) -> bool {
        let ours = m.target().starts_with("handmocap");
        m.level()
            <= if ours {
                log::Level::Info
            } else {
                log::Level::Warn
            }
    }

    fn log(&self, record: &log::Record<'_>) {
        if !self.enabled(record.metadata()) {
            return;
        }
        let line = format!(
            "{} {:5} {}: {}\n",
            humantime::format_rfc3339_seconds(std::time::SystemTime::now()),
            record.level(),
            record.target(),
            record.args()
        );
        let mut file = match self.file.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        if file.is_none() {
            *file = FileLog::open(&self.path);
        }
        // A log that cannot be written must not stop the app: the line is lost.
        if let Some(f) = file.as_mut()
            && f.write_all(line.as_bytes()).is_err()
        {
            *file = None;
        }
    }

    fn flush(&self) {
        if let Ok(mut g) = self.file.lock()
            && let Some(f) = g.as_mut()
        {
            let _ = f.flush();
        }
    }
}

/// Starts the support log (once per process) and logs panics to it; returns its path.
pub fn init() -> Option<PathBuf> {
    let path = log_path()?;
    let logger = Box::new(FileLog {
        path: path.clone(),
        file: Mutex::new(None),
    });
    log::set_boxed_logger(logger).ok()?;
    log::set_max_level(log::LevelFilter::Info);
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        log::error!(target: "handmocap", "internal error: {info}");
        previous(info);
    }));
    Some(path)
}
