//! Errors in words: what an operating-system error means for the user and what to do about it,
//! instead of its bare code ("No such file or directory (os error 2)"). Every error type of this
//! crate that carries an `std::io::Error` shows it through [`io_words`]; the command line shows a
//! cause chain through [`chain_words`].

use std::io::ErrorKind;

/// ", column NAME" for a message that names where in a file, or nothing without a column.
pub fn column_words(column: &str) -> String {
    if column.is_empty() {
        String::new()
    } else {
        format!(", column {column}")
    }
}

/// An I/O error in words, without its OS code.
pub fn io_words(e: &std::io::Error) -> String {
    // An error made with a message of its own (a path, a cause) keeps it, without codes inside.
    if e.get_ref().is_some() {
        return without_code(&e.to_string());
    }
    let words = match e.kind() {
        ErrorKind::NotFound => "it does not exist",
        ErrorKind::PermissionDenied => {
            "permission denied: this user may not use it (choose a folder of your own)"
        }
        ErrorKind::AlreadyExists => "it already exists",
        ErrorKind::StorageFull => "the disk is full: free some space and try again",
        ErrorKind::FileTooLarge => {
            "the file is too large for this disk or this account's limit: free space or record \
             to another disk"
        }
        ErrorKind::ReadOnlyFilesystem => "the disk is read-only: choose a folder you can write to",
        ErrorKind::IsADirectory => "it is a folder, not a file",
        ErrorKind::NotADirectory => "a part of the path is a file, not a folder",
        ErrorKind::DirectoryNotEmpty => "the folder is not empty",
        ErrorKind::AddrInUse => "another program uses that port",
        ErrorKind::AddrNotAvailable => "this computer has no such network address",
        ErrorKind::ConnectionRefused => "nothing listens there",
        ErrorKind::TimedOut => "it did not answer in time",
        ErrorKind::UnexpectedEof => "the file ends too early (it may be truncated)",
        ErrorKind::InvalidData => "the data is not what was expected",
        ErrorKind::OutOfMemory => "the computer ran out of memory",
        _ => return without_code(&e.to_string()),
    };
    words.to_owned()
}

/// `text` without any " (os error N)" in it.
fn without_code(text: &str) -> String {
    let mut out = text.to_owned();
    while let Some(k) = out.find(" (os error ") {
        let Some(end) = out[k..].find(')') else {
            break;
        };
        out.replace_range(k..k + end + 1, "");
    }
    out
}

/// An error and its causes as one line: each I/O error in words, and a cause left out when the
/// message before it already says it.
pub fn chain_words<'a>(
    chain: impl Iterator<Item = &'a (dyn std::error::Error + 'static)>,
) -> String {
    let mut parts: Vec<String> = Vec::new();
    for cause in chain {
        let text = match cause.downcast_ref::<std::io::Error>() {
            Some(io) => io_words(io),
            None => without_code(&cause.to_string()),
        };
        if parts.iter().any(|p| p.contains(&text)) {
            continue;
        }
        parts.push(text);
    }
    parts.join(": ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn os_errors_read_as_words() {
        for (code, words) in [
            (2, "does not exist"),
            (13, "permission denied"),
            (28, "disk is full"),
        ] {
            let e = std::io::Error::from_raw_os_error(code);
            let text = io_words(&e);
            assert!(
                text.contains(words) && !text.contains("os error"),
                "{code}: {text}"
            );
        }
        assert_eq!(without_code("Broken pipe (os error 32)"), "Broken pipe");
        let nested = std::io::Error::new(
            ErrorKind::NotFound,
            format!("/data/x: {}", std::io::Error::from_raw_os_error(2)),
        );
        assert_eq!(io_words(&nested), "/data/x: No such file or directory");
    }
}
