//! `handmocap report SESSION [--compare EARLIER] --out report.pdf`: the clinical PDF report of a session,
//! optionally with the change in range of motion against an earlier session; warnings go to stderr too.

use std::path::PathBuf;

use handmocap_core::anatomy::Joint;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::report::{self, ReportOptions};

#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// The session directory.
    pub session: PathBuf,
    /// An earlier session of the same patient: the report adds the change in range of motion.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// The PDF file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Rate (Hz) at which joint angles are derived.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Use the causal live filter instead of the offline whole-record estimator.
    #[arg(long)]
    pub online: bool,
    /// Joint-angle corrections: all, mounting, none (as for `export`).
    #[arg(long, value_enum, default_value_t = super::export::Corrections::All)]
    pub corrections: super::export::Corrections,
    /// Add a page of the patient's progress: all their sessions in the store, TAM per finger and
    /// the index finger's ranges over time.
    #[arg(long)]
    pub progress: bool,
}

pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate > 0.0,
        "--rate must be a positive number of Hz"
    );
    let options = ReportOptions {
        mode: if args.online {
            ReprocessMode::Online
        } else {
            ReprocessMode::Offline
        },
        rate_hz: args.rate,
        kinematics: super::export::kinematics_options(args.corrections, None, args.rate)?,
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
