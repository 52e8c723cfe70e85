//! Conventions the architecture relies on, enforced: modules import only what ARCHITECTURE.md allows,
//! only the UI and renderer name egui/eframe/wgpu, only the USB transport names nusb, the pure core does
//! no file, network or thread IO, and every source file opens with a `//!` line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

/// (module, crate modules it may use).
const ALLOWED: &[(&str, &[&str])] = &[
    ("anatomy", &[]),
    ("protocol", &["anatomy"]),
    ("device", &["protocol", "anatomy"]),
    ("imu", &["protocol", "anatomy"]),
    ("fusion", &["imu", "anatomy"]),
    ("kinematics", &["fusion", "imu", "anatomy"]),
    (
        "pipeline",
        &["protocol", "imu", "fusion", "kinematics", "anatomy"],
    ),
    ("broad", &["fusion", "anatomy"]),
    (
        "recording",
        &[
            "device",
            "protocol",
            "anatomy",
            "imu",
            "fusion",
            "pipeline",
            "kinematics",
        ],
    ),
    (
        "export",
        &[
            "recording",
            "kinematics",
            "fusion",
            "imu",
            "protocol",
            "anatomy",
        ],
    ),
    ("report", &["export", "recording", "kinematics", "anatomy"]),
    ("stream", &["pipeline", "kinematics", "protocol", "anatomy"]),
    ("render3d", &["kinematics", "anatomy"]),
    ("ui", &["*"]),
    ("cli", &["*"]),
];

const PURE: &[&str] = &[
    "anatomy",
    "protocol",
    "imu",
    "fusion",
    "kinematics",
    "pipeline",
];
const CRATE_MODULES: &[&str] = &[
    "anatomy",
    "protocol",
    "device",
    "imu",
    "fusion",
    "kinematics",
    "recording",
    "export",
    "report",
    "stream",
    "render3d",
    "ui",
    "cli",
    "broad",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn module_of(path: &Path) -> Option<String> {
    let rel = path.strip_prefix(src()).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    Some(first.trim_end_matches(".rs").to_owned())
}

/// Code lines only: comments are allowed to mention anything.
fn code_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .map(|(i, l)| (i + 1, l))
}

#[test]
fn modules_depend_only_on_the_layers_architecture_md_allows() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut violations = Vec::new();
    for f in &files {
        let Some(module) = module_of(f) else { continue };
        let Some((_, allowed)) = ALLOWED.iter().find(|(m, _)| *m == module) else {
            continue;
        };
        if allowed.contains(&"*") {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in code_lines(&text) {
            for other in CRATE_MODULES {
                if *other == module {
                    continue;
                }
                let needle = format!("crate::{other}");
                let uses = line.match_indices(&needle).any(|(i, _)| {
                    !line[i + needle.len()..].starts_with(|c: char| c.is_alphanumeric() || c == '_')
                });
                if uses && !allowed.contains(other) {
                    violations.push(format!("{}:{n}: {module} uses {other}", f.display()));
                }
            }
        }
    }
    assert!(
        violations.is_empty(),
        "upward or sideways imports:\n{}",
        violations.join("\n")
    );
}

#[test]
fn only_the_ui_and_renderer_name_gui_crates_and_only_usb_names_nusb() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut violations = Vec::new();
    for f in &files {
        let module = module_of(f).unwrap_or_default();
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in code_lines(&text) {
            for gui in ["egui::", "eframe::", "wgpu::", "egui_plot::"] {
                if line.contains(gui) && module != "ui" && module != "render3d" {
                    violations.push(format!("{}:{n}: {gui}", f.display()));
                }
            }
            if line.contains("nusb::") && !f.ends_with("device/usb.rs") {
                violations.push(format!("{}:{n}: nusb", f.display()));
            }
            if PURE.contains(&module.as_str()) {
                for io in ["std::fs", "std::net", "std::thread", "File::", "TcpStream"] {
                    if line.contains(io) {
                        violations.push(format!(
                            "{}:{n}: IO ({io}) in pure module {module}",
                            f.display()
                        ));
                    }
                }
            }
        }
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn every_source_file_opens_with_a_doc_line_saying_what_it_owns() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    assert!(files.len() > 20);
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
