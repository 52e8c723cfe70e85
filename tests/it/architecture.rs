//! What Cargo cannot check about the architecture, enforced: the module order inside the core and
//! session crates and inside the session's simulator (Cargo sees only crate edges), only the app's `ui` and `render3d` name the GUI
//! crates, only the USB transport names nusb, the core and protocol crates do no IO, and every source
//! file opens with a `//!` line. The crate edges themselves are the crates' `Cargo.toml`s.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

/// Inside one crate: (module, modules of the same crate it may use). ARCHITECTURE.md states the same.
const CORE_ORDER: &[(&str, &[&str])] = &[
    ("anatomy", &[]),
    ("imu", &["anatomy"]),
    ("fusion", &["imu", "anatomy"]),
    ("kinematics", &["fusion", "imu", "anatomy"]),
    ("pipeline", &["kinematics", "fusion", "imu", "anatomy"]),
    // Scores of angle series: above the anatomy, beside the kinematics that make the series.
    ("assessment", &["anatomy"]),
];
const SESSION_ORDER: &[(&str, &[&str])] = &[
    ("words", &[]),
    ("atomic_file", &[]),
    ("tsv", &[]),
    ("device", &["words"]),
    ("broad", &["words"]),
    ("stream", &["words"]),
    ("recording", &["device", "atomic_file", "words"]),
    ("derive", &["recording", "device", "words"]),
    // Recordings from outside, written as sessions: beside `derive`, which reads them back.
    ("import", &["recording", "device", "words", "tsv"]),
    ("assessment", &["derive", "recording", "atomic_file"]),
    // Siblings: both read sessions through `derive`, neither through the other.
    ("export", &["derive", "recording", "atomic_file", "words"]),
    (
        "report",
        &["derive", "recording", "atomic_file", "words", "assessment"],
    ),
    (
        "validate",
        &["derive", "report", "atomic_file", "words", "tsv"],
    ),
    (
        "acquisition",
        &["derive", "recording", "device", "stream", "words"],
    ),
];
/// Inside the simulator (`crates/session/src/device/sim/`): (module, modules of the sim it may use).
/// The building blocks first, then the hand they move, then the board that reads it.
const SIM_ORDER: &[(&str, &[&str])] = &[
    ("trajectory", &[]),
    ("field", &[]),
    ("faults", &[]),
    ("sim_log", &[]),
    ("truth", &[]),
    ("realism", &[]),
    ("subject", &["realism", "trajectory"]),
    ("skin", &["realism"]),
    ("opposition", &["trajectory", "subject"]),
    ("fast_moves", &["realism", "trajectory"]),
    ("assessment", &["trajectory", "opposition"]),
    (
        "scenario",
        &[
            "assessment",
            "trajectory",
            "field",
            "fast_moves",
            "realism",
            "opposition",
        ],
    ),
    (
        "motion",
        &[
            "scenario",
            "trajectory",
            "field",
            "subject",
            "skin",
            "realism",
        ],
    ),
    ("imu_chip", &["motion", "realism"]),
    (
        "base_unit",
        &["motion", "imu_chip", "field", "faults", "sim_log", "truth"],
    ),
    ("transport", &["base_unit", "faults"]),
];

pub(crate) fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            // Build output (the board firmware's, if it was built in its own folder) is not source.
            if path.file_name().is_some_and(|n| n == "target") {
                continue;
            }
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Every `.rs` file below `rel` (relative to the repository root).
pub(crate) fn files_under(rel: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    rust_files(&root().join(rel), &mut out);
    out
}

/// The first path component below `src` of a file in `crate_src`.
fn module_of(crate_src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(crate_src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    Some(first.trim_end_matches(".rs").to_owned())
}

/// Code lines only: comments may mention anything.
fn code_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .map(|(i, l)| (i + 1, l))
}

/// `text` without its comment lines.
fn code_of(text: &str) -> String {
    code_lines(text)
        .map(|(_, l)| l)
        .collect::<Vec<_>>()
        .join("\n")
}

/// The line of `offset` in `code`, counted from 1.
fn line_of(code: &str, offset: usize) -> usize {
    code[..offset].matches('\n').count() + 1
}

/// The first segments a path names after its prefix: one for `a::b`, each item's for `{a, b::c}`.
fn path_heads(rest: &str) -> Vec<String> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let Some(group) = rest.strip_prefix('{') else {
        return Some(ident(rest))
            .filter(|n| !n.is_empty())
            .into_iter()
            .collect();
    };
    // The group's items at depth 0, up to its matching brace.
    let mut out = Vec::new();
    let mut depth = 0usize;
    let mut start = 0;
    for (k, c) in group.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth > 0 => depth -= 1,
            ',' | '}' if depth == 0 => {
                let name = ident(group[start..k].trim());
                if !name.is_empty() {
                    out.push(name);
                }
                start = k + 1;
                if c == '}' {
                    break;
                }
            }
            _ => {}
        }
    }
    out
}

/// Offsets in `code` where `prefix` starts a path (not inside a longer name like `handmocap_crate::`).
fn path_starts<'a>(code: &'a str, prefix: &'a str) -> impl Iterator<Item = usize> + 'a {
    code.match_indices(prefix)
        .map(|(i, _)| i)
        .filter(|&i| !code[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_' || c == ':'))
}

/// The modules of the own crate that `text` names: `crate::m` anywhere, and every first segment of
/// a `use crate::{a, b::c}` group (which a search for `crate::a` alone would miss).
fn crate_modules_named(text: &str) -> Vec<(usize, String)> {
    let code = code_of(text);
    let mut out = Vec::new();
    for i in path_starts(&code, "crate::") {
        for name in path_heads(&code[i + "crate::".len()..]) {
            out.push((line_of(&code, i), name));
        }
    }
    out
}

/// The simulator's modules that a file under `device/sim/` names: `super::m`,
/// `super::super::sim::m` and `crate::device::sim::m`, groups included.
fn sim_modules_named(text: &str) -> Vec<(usize, String)> {
    let code = code_of(text);
    let mut found: Vec<(usize, &str)> = Vec::new();
    for prefix in ["crate::device::sim::", "super::super::sim::", "super::"] {
        found.extend(path_starts(&code, prefix).map(|i| (i, &code[i + prefix.len()..])));
    }
    // `super::super::sim::m` also starts with `super::`: the longer form alone counts.
    found.retain(|(_, rest)| !rest.starts_with("super::"));
    found.sort_by_key(|(i, _)| *i);
    found
        .into_iter()
        .flat_map(|(i, rest)| path_heads(rest).into_iter().map(move |n| (i, n)))
        .map(|(i, n)| (line_of(&code, i), n))
        .collect()
}

fn check_order(crate_dir: &str, order: &[(&str, &[&str])]) -> Vec<String> {
    check_order_under(&format!("{crate_dir}/src"), order, crate_modules_named)
}

/// The files under `dir` whose module (first path component) uses a module of `order` that it may
/// not, as `named` finds the modules a file names.
fn check_order_under(
    dir: &str,
    order: &[(&str, &[&str])],
    named: fn(&str) -> Vec<(usize, String)>,
) -> Vec<String> {
    let src = root().join(dir);
    let mut violations = Vec::new();
    for f in files_under(dir) {
        let Some(module) = module_of(&src, &f) else {
            continue;
        };
        let Some((_, allowed)) = order.iter().find(|(m, _)| *m == module) else {
            continue;
        };
        let text = std::fs::read_to_string(&f).unwrap();
        for (line, other) in named(&text) {
            let is_module = order.iter().any(|(m, _)| *m == other);
            if is_module && other != module && !allowed.contains(&other.as_str()) {
                violations.push(format!("{}:{line}: {module} uses {other}", f.display()));
            }
        }
    }
    violations
}

#[test]
fn the_crate_path_scanner_sees_grouped_imports() {
    let text = "use crate::{anatomy::Side, fusion::{A, B}, kinematics};\nlet x = crate::imu::f();\n// crate::pipeline in a comment\nuse handmocap_crate::x;";
    let named: Vec<String> = crate_modules_named(text)
        .into_iter()
        .map(|(_, m)| m)
        .collect();
    assert_eq!(named, ["anatomy", "fusion", "kinematics", "imu"]);
}

#[test]
fn the_sim_path_scanner_sees_super_and_crate_paths() {
    let text = "use super::{field::X, trajectory};\nuse super::super::sim::motion::Y;\nlet a = crate::device::sim::scenario::f();\nuse super::*;\n// super::truth in a comment\nlet b = crate::device::usb::Z;";
    let named: Vec<String> = sim_modules_named(text)
        .into_iter()
        .map(|(_, m)| m)
        .collect();
    assert_eq!(named, ["field", "trajectory", "motion", "scenario"]);
}

#[test]
fn modules_inside_the_core_and_session_crates_depend_only_on_earlier_ones() {
    let mut violations = check_order("crates/core", CORE_ORDER);
    violations.extend(check_order("crates/session", SESSION_ORDER));
    violations.extend(check_order_under(
        "crates/session/src/device/sim",
        SIM_ORDER,
        sim_modules_named,
    ));
    assert!(
        violations.is_empty(),
        "upward or sideways imports:\n{}",
        violations.join("\n")
    );
}

#[test]
fn only_the_ui_and_renderer_name_gui_crates_only_usb_names_nusb_and_the_core_does_no_io() {
    let mut violations = Vec::new();
    let app_src = root().join("src");
    let mut all = files_under("src");
    all.extend(files_under("crates"));
    for f in &all {
        let text = std::fs::read_to_string(f).unwrap();
        let app_module = module_of(&app_src, f);
        let in_gui = matches!(app_module.as_deref(), Some("ui" | "render3d"));
        let pure = f.starts_with(root().join("crates/core/src"))
            || f.starts_with(root().join("crates/protocol/src"))
            || f.starts_with(root().join("crates/firmware/src"));
        for (n, line) in code_lines(&text) {
            for gui in ["egui::", "eframe::", "wgpu::", "egui_plot::", "winit::"] {
                if line.contains(gui) && !in_gui {
                    violations.push(format!("{}:{n}: {gui}", f.display()));
                }
            }
            if line.contains("nusb::") && !f.ends_with("device/usb.rs") {
                violations.push(format!("{}:{n}: nusb", f.display()));
            }
            if pure {
                for io in [
                    "std::fs",
                    "std::net",
                    "std::thread",
                    "std::process",
                    "File::",
                    "TcpStream",
                    "Instant::now",
                    "SystemTime",
                ] {
                    if line.contains(io) {
                        violations.push(format!("{}:{n}: IO ({io}) in a pure crate", f.display()));
                    }
                }
            }
        }
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn every_source_file_opens_with_a_doc_line_saying_what_it_owns() {
    let mut files = files_under("src");
    for dir in ["crates", "tests", "benches", "firmware"] {
        files.extend(files_under(dir));
    }
    assert!(files.len() > 100, "{} files", files.len());
    let missing: Vec<String> = files
        .iter()
        .filter(|f| !std::fs::read_to_string(f).unwrap().starts_with("//!"))
        .map(|f| f.display().to_string())
        .collect();
    assert!(
        missing.is_empty(),
        "files without an opening //! line: {missing:?}"
    );
}
