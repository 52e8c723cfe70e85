//! `handmocap export SESSION --format csv --out PATH`: joint angles of a session as CSV with the same
//! `t_s` and `<joint>_<dof>_deg` columns as the simulator's `truth.csv`.

use std::path::PathBuf;

use anyhow::Context;

use crate::recording::angles::{session_angles, write_angles_csv};
use crate::recording::reprocess::ReprocessMode;

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The session directory.
    pub session: PathBuf,
    /// Output format (csv: joint angles).
    #[arg(long, default_value = "csv", value_parser = ["csv"])]
    pub format: String,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    /// Output rate in Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Use the offline (whole-record) orientation estimator.
    #[arg(long)]
    pub offline: bool,
}

pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate > 0.0,
        "--rate must be a positive number of Hz"
    );
    let mode = if args.offline {
        ReprocessMode::Offline
    } else {
        ReprocessMode::Online
    };
    let series = session_angles(&args.session, mode, args.rate, &|_| {})?;
    let file = std::fs::File::create(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    write_angles_csv(&series, std::io::BufWriter::new(file))
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("{} rows -> {}", series.t_s.len(), args.out.display());
    Ok(())
}
