//! `handmocap repair SESSION`: rebuilds an unreadable `session.json` from the session's raw log
//! (`recording::repair`), keeping the broken file beside it, and says what could not be recovered.

use std::path::PathBuf;

use handmocap_session::recording::repair::repair_session;

#[derive(Debug, clap::Args)]
pub struct RepairArgs {
    /// The session directory whose session.json cannot be read.
    pub session: PathBuf,
}

pub fn run(args: &RepairArgs) -> anyhow::Result<()> {
    let r = repair_session(&args.session)?;
    if let Some(kept) = &r.broken_kept {
        eprintln!("kept the broken file as {}", kept.display());
    }
    eprintln!(
        "rebuilt {} from the raw log: {:.1} s, {} markers{}",
        args.session.join("session.json").display(),
        r.duration_s,
        r.markers,
        if r.damaged_ranges > 0 {
            format!(
                ", {} damaged ranges of the raw log skipped",
                r.damaged_ranges
            )
        } else {
            String::new()
        }
    );
    eprintln!("not recoverable from the raw log: {}", r.lost.join(", "));
    Ok(())
}
