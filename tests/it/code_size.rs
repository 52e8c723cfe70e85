//! Sizes that keep the code readable, enforced: no source file over 900 lines (tests and benches
//! aside) and no function over 100 lines anywhere, tests included (CONTRIBUTING.md). A failure lists
//! every offender with its place, so the fix starts from the list.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use crate::architecture::{files_under, root};

/// Most lines a source file outside tests and benches may have, its inline tests included.
const MAX_FILE_LINES: usize = 900;
/// Most lines a function may span, from the line of its `fn` to the line of its closing brace.
const MAX_FN_LINES: usize = 100;

/// Every `.rs` file of the workspace and the board firmware, tests and benches included.
fn all_rust_files() -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = ["src", "crates", "tests", "benches", "firmware"]
        .into_iter()
        .flat_map(files_under)
        .collect();
    out.sort();
    out
}

/// Whether `file` is a test or a benchmark (an integration-test or bench directory of a crate).
fn is_test_or_bench(file: &Path) -> bool {
    let rel = file.strip_prefix(root()).unwrap_or(file);
    rel.components()
        .any(|c| c.as_os_str() == "tests" || c.as_os_str() == "benches")
}

/// `text` with comments, string literals and character literals blanked out (newlines kept), so
/// braces in them do not count and line numbers stay those of the file.
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    // Keeps only the newlines of `b[from..to]`.
    let blank = |out: &mut String, from: usize, to: usize| {
        out.extend(b[from..to].iter().filter(|&&c| c == b'\n').map(|_| '\n'));
    };
    let ident_before = |i: usize| i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
    while i < b.len() {
        let rest = &b[i..];
        if rest.starts_with(b"//") {
            i = text[i..].find('\n').map_or(b.len(), |k| i + k);
        } else if rest.starts_with(b"/*") {
            let (mut depth, mut j) = (1, i + 2);
            while j < b.len() && depth > 0 {
                if b[j..].starts_with(b"/*") {
                    depth += 1;
                    j += 2;
                } else if b[j..].starts_with(b"*/") {
                    depth -= 1;
                    j += 2;
                } else {
                    j += 1;
                }
            }
            blank(&mut out, i, j);
            i = j;
        } else if let Some(end) = raw_string_end(b, i).filter(|_| !ident_before(i)) {
            blank(&mut out, i, end);
            i = end;
        } else if b[i] == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            let end = (j + 1).min(b.len());
            blank(&mut out, i, end);
            i = end;
        } else if let Some(len) = char_literal_len(&b[i..]) {
            i += len;
        } else {
            // Whole UTF-8 characters: `i` only ever stops on ASCII bytes above.
            let ch = text[i..].chars().next().unwrap();
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

/// If a raw (byte) string literal `r"…"`, `r#"…"#`, `br"…"` starts at `i`, the index after it.
fn raw_string_end(b: &[u8], i: usize) -> Option<usize> {
    let mut j = i;
    if b.get(j) == Some(&b'b') {
        j += 1;
    }
    if b.get(j) != Some(&b'r') {
        return None;
    }
    j += 1;
    let hashes = b[j..].iter().take_while(|&&c| c == b'#').count();
    j += hashes;
    if b.get(j) != Some(&b'"') {
        return None;
    }
    let mut close = vec![b'"'];
    close.extend(std::iter::repeat_n(b'#', hashes));
    let body = j + 1;
    let found = b[body..]
        .windows(close.len())
        .position(|w| w == close.as_slice());
    Some(found.map_or(b.len(), |k| body + k + close.len()))
}

/// The length of a character literal (`'{'`, `'\n'`, `'\u{7b}'`) at the start of `b`; `None` for a
/// lifetime or anything else.
fn char_literal_len(b: &[u8]) -> Option<usize> {
    if b.first() != Some(&b'\'') {
        return None;
    }
    if b.get(1) == Some(&b'\\') {
        let close = b[2..].iter().take(10).position(|&c| c == b'\'')?;
        return Some(close + 3);
    }
    // One UTF-8 character between the quotes.
    let width = match b.get(1)? {
        c if *c < 0x80 => 1,
        c if *c >= 0xF0 => 4,
        c if *c >= 0xE0 => 3,
        _ => 2,
    };
    (b.get(1 + width) == Some(&b'\'')).then_some(width + 2)
}

/// Every function with a body in `text`: (name, first line, lines spanned).
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(text);
    let b = code.as_bytes();
    let line_at = |offset: usize| b[..offset].iter().filter(|&&c| c == b'\n').count() + 1;
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(k) = code[from..].find("fn ") {
        let at = from + k;
        from = at + 3;
        if at > 0 && (b[at - 1].is_ascii_alphanumeric() || b[at - 1] == b'_') {
            continue;
        }
        let name: String = code[at + 3..]
            .trim_start()
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            continue; // `fn(u8) -> u8`, a function pointer type
        }
        let Some(open) = body_start(b, at + 3) else {
            continue; // a declaration without a body
        };
        let Some(close) = matching_brace(b, open) else {
            continue;
        };
        let first = line_at(at);
        out.push((name, first, line_at(close) - first + 1));
    }
    out
}

/// The `{` that opens the body of the function whose signature starts at `from`, or `None` when a
/// `;` ends the signature first (a trait method or extern declaration).
fn body_start(b: &[u8], from: usize) -> Option<usize> {
    // Parentheses and brackets nest; `;` and `{` inside them (array lengths, const generics) do not
    // end the signature.
    let mut depth = 0i32;
    for (j, &c) in b.iter().enumerate().skip(from) {
        match c {
            b'(' | b'[' => depth += 1,
            b')' | b']' => depth -= 1,
            b';' if depth == 0 => return None,
            b'{' if depth == 0 => return Some(j),
            _ => {}
        }
    }
    None
}

fn matching_brace(b: &[u8], open: usize) -> Option<usize> {
    let mut depth = 0usize;
    for (j, &c) in b.iter().enumerate().skip(open) {
        match c {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(j);
                }
            }
            _ => {}
        }
    }
    None
}

fn relative(file: &Path) -> String {
    file.strip_prefix(root())
        .unwrap_or(file)
        .display()
        .to_string()
}

#[test]
fn the_function_scanner_skips_braces_in_strings_comments_and_chars() {
    let text = r##"
fn short() { let s = "}}}"; let c = '}'; }
// fn in_a_comment() {
trait T { fn declared(&self) -> u8; fn given(&self) -> u8 { 1 } }
fn long<'a>(x: &'a [u8; 3]) -> Option<&'a u8> {
    let raw = r#"{ "{" }"#;
    /* { nested /* } */ */
    let f: fn(u8) -> u8 = |v| v;
    x.first()
}
"##;
    let found = functions(text);
    let names: Vec<(&str, usize, usize)> =
        found.iter().map(|(n, l, s)| (n.as_str(), *l, *s)).collect();
    assert_eq!(
        names,
        [("short", 2, 1), ("given", 4, 1), ("long", 5, 6)],
        "{found:?}"
    );
}

#[test]
fn no_source_file_outside_tests_is_over_900_lines() {
    let files = all_rust_files();
    assert!(files.len() > 100, "{} files", files.len());
    let long: Vec<String> = files
        .iter()
        .filter(|f| !is_test_or_bench(f))
        .map(|f| (f, std::fs::read_to_string(f).unwrap().lines().count()))
        .filter(|(_, n)| *n > MAX_FILE_LINES)
        .map(|(f, n)| format!("{}: {n} lines", relative(f)))
        .collect();
    assert!(
        long.is_empty(),
        "files over {MAX_FILE_LINES} lines (split them by job):\n{}",
        long.join("\n")
    );
}

#[test]
fn no_function_is_over_100_lines() {
    let mut long = Vec::new();
    let mut counted = 0;
    for f in all_rust_files() {
        let text = std::fs::read_to_string(&f).unwrap();
        for (name, line, lines) in functions(&text) {
            counted += 1;
            if lines > MAX_FN_LINES {
                long.push((
                    lines,
                    format!("{}:{line}: {name}, {lines} lines", relative(&f)),
                ));
            }
        }
    }
    assert!(counted > 1000, "only {counted} functions found");
    long.sort_by_key(|(lines, _)| std::cmp::Reverse(*lines));
    let list: Vec<String> = long.into_iter().map(|(_, s)| s).collect();
    assert!(
        list.is_empty(),
        "functions over {MAX_FN_LINES} lines (make each a short driver over named steps):\n{}",
        list.join("\n")
    );
}
