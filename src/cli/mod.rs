//! The command line (clap): `devices`, `record`, `import`, `info`, `export`, `export-bids`, `metrics`, `progress`, `report`, `reprocess`, `repair`, `calibrate`, `validate`,
//! `broad-eval`, `install-desktop`, and no subcommand for the app. Each subcommand lives in its own file; this file only
//! parses and dispatches, and turns errors into exit codes.
//!
//! Options with a fixed set of values are clap `ValueEnum`s (or the simulator's own names through a
//! typed parser), never strings compared later. An error is printed as one line, its causes through
//! `words::chain_words`, and written to the support log.

mod broad_eval;
mod calibrate;
mod check;
mod derivation;
mod devices;
mod export;
mod export_bids;
mod import;
mod info;
mod install_desktop;
mod metrics;
mod progress;
mod record;
mod render;
mod repair;
mod report;
mod reprocess;
mod validate;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Capture and assess hand and finger motion with the modular inertial sensor system.
#[derive(Debug, Parser)]
#[command(name = "handmocap", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Start the app with remote control over OSC/UDP listening on this address (docs/STREAM.md),
    /// e.g. 127.0.0.1:9100.
    #[arg(long, value_name = "ADDRESS", num_args = 0..=1, default_missing_value = "127.0.0.1:9100")]
    pub remote: Option<String>,
    /// Start the app with the simulator at this realism level (ideal, typical or harsh;
    /// docs/SIMULATOR.md) instead of the Connect screen's last choice.
    #[arg(long, value_name = "LEVEL", value_parser = record::realism_parser())]
    pub realism: Option<handmocap_session::device::sim::Realism>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// List base units on USB and the simulated base unit.
    Devices(devices::DevicesArgs),
    /// Record a session headless from the simulated base unit or a USB base unit.
    Record(Box<record::RecordArgs>),
    /// Import recordings made by other systems (BIDS-motion, plain CSV) as sessions.
    Import(import::ImportArgs),
    /// Summarise a recorded session: duration, samples per sensor, gaps and their causes.
    Info(info::InfoArgs),
    /// Export a session's joint angles (CSV, same columns as the simulator's truth.csv).
    Export(export::ExportArgs),
    /// Export sessions as a BIDS dataset (motion datatype), one subject per pseudonym.
    ExportBids(export_bids::ExportBidsArgs),
    /// The clinical scores of a session: ROM in words, TAM per finger and grade, individuation,
    /// thumb opposition, smoothness per task (docs/ASSESSMENT.md).
    Metrics(metrics::MetricsArgs),
    /// A patient's sessions in date order with TAM per finger and its change.
    Progress(progress::ProgressArgs),
    /// Write the clinical PDF report of a session (range of motion, plots, optional comparison).
    Report(report::ReportArgs),
    /// Render the session's 3D hand at one instant to a PNG (offscreen; software Vulkan works).
    Render(render::RenderArgs),
    /// Re-derive orientations of recorded sessions from their raw data, on all cores.
    Reprocess(reprocess::ReprocessArgs),
    /// Rebuild a session's unreadable session.json from its raw log (the broken file is kept).
    Repair(repair::RepairArgs),
    /// Calibrate the gyroscopes (hand at rest) or magnetometers (hand turned through all directions)
    /// from a recorded session, into the local calibration store.
    Calibrate(calibrate::CalibrateArgs),
    /// Run the attachment check on a recorded session: verdict per sensor, the mounting correction,
    /// the result stored in session.json as a check run in the app stores it.
    Check(check::CheckArgs),
    /// Agreement of a session's joint angles with a reference (RMSE, bias, Bland–Altman limits,
    /// correlation per joint), as a table, JSON or a PDF.
    Validate(validate::ValidateArgs),
    /// Score the orientation filter on BROAD benchmark trials (total, heading, inclination RMSE).
    BroadEval(broad_eval::BroadEvalArgs),
    /// Add handmocap to this user's application menu (desktop entry and icon).
    InstallDesktop(install_desktop::InstallDesktopArgs),
}

/// Parses `std::env::args` and runs.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    crate::support_log::init();
    log::info!(
        "handmocap {} started: {}",
        env!("CARGO_PKG_VERSION"),
        std::env::args().skip(1).collect::<Vec<_>>().join(" ")
    );
    let result = match cli.command {
        None => crate::ui::run_app(cli.remote, cli.realism),
        Some(Command::Devices(a)) => devices::run(&a),
        Some(Command::Record(a)) => record::run(&a),
        Some(Command::Import(a)) => import::run(&a),
        Some(Command::Info(a)) => info::run(&a),
        Some(Command::Render(a)) => render::run(&a),
        Some(Command::Check(a)) => check::run(&a),
        Some(Command::BroadEval(a)) => broad_eval::run(&a),
        Some(Command::Calibrate(a)) => calibrate::run(&a),
        Some(Command::Reprocess(a)) => reprocess::run(&a),
        Some(Command::Repair(a)) => repair::run(&a),
        Some(Command::Export(a)) => export::run(&a),
        Some(Command::ExportBids(a)) => export_bids::run(&a),
        Some(Command::Metrics(a)) => metrics::run(&a),
        Some(Command::Progress(a)) => progress::run(&a),
        Some(Command::Report(a)) => report::run(&a),
        Some(Command::Validate(a)) => validate::run(&a),
        Some(Command::InstallDesktop(a)) => install_desktop::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Each cause once, OS errors in words (never a bare error code).
            let words = handmocap_session::words::chain_words(e.chain());
            log::error!("{words}");
            eprintln!("handmocap: error: {words}");
            ExitCode::FAILURE
        }
    }
}
