//! `handmocap install-desktop`: puts handmocap in the desktop's application menu for this user: the
//! `.desktop` entry (assets/handmocap.desktop, its `Exec` set to this program) and the icon
//! (assets/handmocap.svg) into the per-user data directory (`$XDG_DATA_HOME`, by default
//! `~/.local/share`), as the freedesktop.org desktop-entry and icon-theme specifications place them.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

const DESKTOP_ENTRY: &str = include_str!("../../assets/handmocap.desktop");
const ICON: &str = include_str!("../../assets/handmocap.svg");

#[derive(Debug, clap::Args)]
pub struct InstallDesktopArgs {
    /// The data directory to install into (default: `$XDG_DATA_HOME`, else `~/.local/share`).
    #[arg(long)]
    pub data_dir: Option<PathBuf>,
}

/// The desktop entry for the program at `exe`.
pub fn desktop_entry(exe: &Path) -> String {
    // The Exec key quotes a path with spaces; `%` would start a field code, so it is doubled.
    let path = exe.display().to_string().replace('%', "%%");
    let exec = if path.contains(' ') {
        format!("\"{path}\"")
    } else {
        path
    };
    DESKTOP_ENTRY.replace("@EXEC@", &exec)
}

pub fn run(args: &InstallDesktopArgs) -> anyhow::Result<()> {
    if !cfg!(target_os = "linux") {
        bail!(
            "install-desktop writes a freedesktop.org menu entry, which this system does not use; \
             start handmocap with `cargo run --release` or the installed `handmocap` instead"
        );
    }
    let data = match &args.data_dir {
        Some(d) => d.clone(),
        None => directories::BaseDirs::new()
            .map(|b| b.data_dir().to_path_buf())
            .context("no home directory to install into: pass --data-dir DIR")?,
    };
    let exe = std::env::current_exe()
        .context("cannot tell where this program is, so the menu entry could not start it")?;
    let entry = data.join("applications/handmocap.desktop");
    let icon = data.join("icons/hicolor/scalable/apps/handmocap.svg");
    for (path, text) in [(&entry, desktop_entry(&exe)), (&icon, ICON.to_owned())] {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
        }
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!("menu entry: {}", entry.display());
    println!("icon:       {}", icon.display());
    println!("starts:     {}", exe.display());
    Ok(())
}
