//! `handmocap broad-eval PATH... [--offline] [--json]`: our orientation filter on BROAD trials, scored
//! with the benchmark's own error metric.

use std::path::PathBuf;

use handmocap_session::broad::{EvalMode, evaluate, format_table};

#[derive(Debug, clap::Args)]
pub struct BroadEvalArgs {
    /// Trial CSV files or directories holding them.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Use the offline (forward-backward) estimator instead of the online filter.
    #[arg(long)]
    pub offline: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &BroadEvalArgs) -> anyhow::Result<()> {
    let mode = if args.offline {
        EvalMode::Offline
    } else {
        EvalMode::Online
    };
    let result = evaluate(&args.paths, mode)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print!("{}", format_table(&result));
    }
    Ok(())
}
