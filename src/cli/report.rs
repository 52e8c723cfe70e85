//! `handmocap report SESSION [--compare EARLIER] --out report.pdf`: the clinical PDF report of a session,
//! optionally with the change in range of motion against an earlier session; warnings go to stderr too.

use std::path::PathBuf;

use handmocap_core::anatomy::Joint;
use handmocap_session::report::{self, ReportOptions};

use super::derivation::DerivationArgs;

#[derive(Debug, clap::Args)]
#[command(
    mut_arg("rate", |a| a.help("Rate (Hz) at which joint angles are derived")),
    mut_arg("online", |a| a.help(
        "Use the causal live filter instead of the offline whole-record estimator"
    )),
    mut_arg("corrections", |a| a.help(
        "Joint-angle corrections: all, mounting, none (as for `export`)"
    )),
)]
pub struct ReportArgs {
    /// The session directory.
    pub session: PathBuf,
    /// An earlier session of the same patient: the report adds the change in range of motion.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// The PDF file to write.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub derivation: DerivationArgs,
    /// Add a page of the patient's progress: all their sessions in the store, TAM per finger and
    /// the index finger's ranges over time.
    #[arg(long)]
    pub progress: bool,
}

pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let rate_hz = args.derivation.rate_hz()?;
    let options = ReportOptions {
        mode: args.derivation.mode.mode(),
        rate_hz,
        kinematics: args.derivation.kinematics(None)?,
        progress: args.progress,
    };
    let outcome = report::generate_with_hands(
        &args.session,
        args.compare.as_deref(),
        &args.out,
        &options,
        &crate::pictures::report_pictures,
    )?;
    for w in &outcome.warnings {
        eprintln!("handmocap: warning: {w}");
    }
    let measured = outcome.rom.values().filter(|r| r.is_measured()).count();
    eprintln!(
        "report: {} page{}, {measured} of {} joints measured -> {}",
        outcome.pages,
        if outcome.pages == 1 { "" } else { "s" },
        Joint::COUNT,
        args.out.display()
    );
    Ok(())
}
