//! Messages in words: every error the command line shows for a user's mistake or a machine's refusal
//! says what happened and where, in one line, and never shows a bare operating-system error code or
//! a debug dump. The library's error types with an OS error inside are swept the same way.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

/// What a message must never look like.
fn assert_in_words(text: &str, context: &str) {
    for bad in ["os error", "Os {", "kind:", "Error {", "panicked", "unwrap"] {
        assert!(!text.contains(bad), "{context}: '{bad}' in: {text}");
    }
    assert!(!text.trim().is_empty(), "{context}: empty message");
}

fn example() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("sessions/example-pinch")
}

#[test]
fn command_line_errors_say_what_and_where_in_words() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let broken = tmp.path().join("broken");
    std::fs::create_dir(&broken).unwrap();
    std::fs::write(broken.join("session.json"), "{\"format\": 3").unwrap();
    let no_pseudonym = tmp.path().join("anonymous");
    crate::common::record_cli(&no_pseudonym, &["--seconds", "1"]);
    let ex = example();
    let ex = ex.to_str().unwrap();
    let t = |p: &Path| p.to_str().unwrap().to_owned();
    let (empty_s, broken_s, anon) = (t(&empty), t(&broken), t(&no_pseudonym));
    let not_empty = t(tmp.path());
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["info", "/nonexistent/s1"],
            vec!["no session folder /nonexistent/s1"],
        ),
        (
            vec!["info", &empty_s],
            vec![&empty_s, "not a session folder"],
        ),
        (
            vec!["info", &broken_s],
            vec!["session.json", "line 1", "format"],
        ),
        (
            vec!["report", "/nonexistent/s1", "--out", "/tmp/r.pdf"],
            vec!["/nonexistent/s1"],
        ),
        (
            vec!["export", ex, "--out", "/proc/none/angles.csv"],
            vec!["cannot write /proc/none"],
        ),
        (
            vec!["export-bids", &anon, "--out", "/tmp/never"],
            vec![&anon, "no patient pseudonym", "--pseudonym"],
        ),
        (
            vec!["export-bids", ex, "--out", &not_empty],
            vec![&not_empty, "not empty"],
        ),
        (
            vec!["record", "--sim", "--seconds", "1", "--out", "/proc/none/s"],
            vec!["/proc/none/s"],
        ),
        (
            vec![
                "record",
                "--sim",
                "--seconds",
                "1",
                "--sessions",
                "/proc/none",
            ],
            vec!["/proc/none"],
        ),
        (
            vec![
                "record",
                "--sim",
                "--stream",
                "udp://nowhere",
                "--seconds",
                "1",
                "--out",
                "/tmp/x",
            ],
            vec!["udp://nowhere", "udp://HOST:PORT"],
        ),
        (vec!["record", "--sim", "--rate", "7"], vec!["--rate"]),
        (
            vec![
                "record",
                "--sim",
                "--strips",
                "thumb,wrist",
                "--out",
                "/tmp/x",
            ],
            vec!["'wrist'", "thumb, index"],
        ),
    ];
    let log = tmp.path().join("support.log");
    for (args, words) in &cases {
        fails_with_an_error_line_in_words(args, words, &log);
    }
    // Each error is in the support log too, with the command that gave it.
    let log = std::fs::read_to_string(&log).unwrap();
    assert_eq!(log.matches(" ERROR ").count(), cases.len(), "{log}");
    assert!(log.contains("started: info /nonexistent/s1"), "{log}");
}

/// `handmocap ARGS` fails, and its error line is in words and holds every one of `words`.
fn fails_with_an_error_line_in_words(args: &[&str], words: &[&str], log: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_handmocap"))
        .args(args)
        .env("HANDMOCAP_LOG", log)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    let line = err
        .lines()
        .find(|l| l.starts_with("handmocap: error: "))
        .unwrap_or_else(|| panic!("{args:?}: no error line in {err}"));
    assert_in_words(line, &format!("{args:?}"));
    for w in words {
        assert!(line.contains(w), "{args:?}: '{w}' not in: {line}");
    }
}

#[test]
fn library_errors_with_an_os_error_inside_read_as_words() {
    use handmocap_session::export::ExportError;
    use handmocap_session::recording::RecordError;
    use handmocap_session::report::ReportError;
    use handmocap_session::stream::StreamError;
    let io = |code| std::io::Error::from_raw_os_error(code);
    for code in [2, 13, 28, 30, 98, 104] {
        let messages = [
            ExportError::io(Path::new("/data/a.csv"), io(code)).to_string(),
            RecordError::Io {
                path: "/data/s1".into(),
                source: io(code),
            }
            .to_string(),
            ReportError::Write {
                path: "/data/r.pdf".into(),
                cause: io(code),
            }
            .to_string(),
            StreamError::Socket {
                addr: "127.0.0.1:9000".parse().unwrap(),
                source: io(code),
            }
            .to_string(),
            handmocap_session::recording::session::SessionError::Io {
                path: "/data/s1/session.json".into(),
                source: io(code),
            }
            .to_string(),
        ];
        for m in &messages {
            assert_in_words(m, &format!("os error {code}"));
            assert!(m.contains("/data/") || m.contains("127.0.0.1"), "{m}");
        }
    }
}
