//! Files replaced whole or not at all: written as a hidden `.partial-NAME` beside the target, flushed
//! to disk, then renamed over it. A crash, a full disk or a writer that fails half way leaves the
//! earlier file as it was and no truncated one. Used by every writer of a whole file (session.json,
//! exports, the PDF report, the local calibration store); the append-only raw log is not one.

use std::io;
use std::path::{Path, PathBuf};

/// The temporary file `path` is written through: hidden, in the same directory (a rename across file
/// systems is not atomic) and with the same extension (the C3D writer insists on it).
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = std::ffi::OsString::from(".partial-");
    name.push(path.file_name().unwrap_or_default());
    path.with_file_name(name)
}

/// Runs `write` on [`partial_path`]`(path)`, makes the result durable and renames it over `path`.
/// On any error the temporary file is removed, `path` is untouched, and the error is `write`'s own
/// or an IO error of the final steps made by `io_error(path, …)`.
pub fn replace_whole<T, E>(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<T, E>,
    io_error: impl FnOnce(&Path, io::Error) -> E,
) -> Result<T, E> {
    let tmp = partial_path(path);
    let written = match write(&tmp) {
        Ok(v) => v,
        Err(e) => {
            // Nothing to keep: the temporary file is incomplete (it may not exist at all).
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    match commit(&tmp, path) {
        Ok(()) => Ok(written),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(io_error(path, e))
        }
    }
}

/// [`replace_whole`] for bytes already in memory.
pub fn write_whole(path: &Path, bytes: &[u8]) -> io::Result<()> {
    replace_whole(path, |tmp| std::fs::write(tmp, bytes), |_, e| e)
}

/// On disk before it replaces the old file, so a power cut leaves one or the other, whole.
fn commit(tmp: &Path, path: &Path) -> io::Result<()> {
    std::fs::File::open(tmp)?.sync_all()?;
    std::fs::rename(tmp, path)?;
    // The rename itself is durable once the directory is; not every platform can open one.
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(d) = std::fs::File::open(dir)
    {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_keeps_the_old_file_and_leaves_no_partial_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("report.pdf");
        write_whole(&path, b"first").unwrap();
        let failed: Result<(), String> = replace_whole(
            &path,
            |tmp| {
                std::fs::write(tmp, b"half").unwrap();
                Err("disk full".to_owned())
            },
            |_, e| e.to_string(),
        );
        assert_eq!(failed, Err("disk full".to_owned()));
        assert_eq!(std::fs::read(&path).unwrap(), b"first");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["report.pdf"]);
        write_whole(&path, b"second").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second");
    }

    #[test]
    fn a_missing_directory_is_an_error_naming_nothing_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no/such/dir/session.json");
        assert!(write_whole(&path, b"{}").is_err());
        assert!(!path.exists());
    }
}
