//! `handmocap reprocess SESSION... [--offline]`: re-derives every IMU's orientation from the raw log on
//! all cores, showing progress. (Angles and exports build on this in later versions.)

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use crate::fusion::FilterParams;
use crate::recording::reprocess::{ReprocessMode, reprocess_orientations};

#[derive(Debug, clap::Args)]
pub struct ReprocessArgs {
    /// Session directories.
    #[arg(required = true)]
    pub sessions: Vec<PathBuf>,
    /// Use the offline (forward-backward, whole-record) estimator.
    #[arg(long)]
    pub offline: bool,
}

pub fn run(args: &ReprocessArgs) -> anyhow::Result<()> {
    let mode = if args.offline {
        ReprocessMode::Offline
    } else {
        ReprocessMode::Online
    };
    for dir in &args.sessions {
        let started = Instant::now();
        let progress = |f: f64| {
            eprint!("\r{}: {:5.1} %", dir.display(), 100.0 * f);
            let _ = std::io::stderr().flush();
        };
        let out = reprocess_orientations(dir, mode, &FilterParams::default(), &progress)?;
        let samples: usize = out.iter().map(|o| o.samples.len()).sum();
        let secs = started.elapsed().as_secs_f64();
        eprintln!();
        println!(
            "{}: {} IMUs, {} samples, {:.2} s ({:.0} ns per sample over {} threads)",
            dir.display(),
            out.len(),
            samples,
            secs,
            secs * 1e9 / samples.max(1) as f64,
            rayon::current_num_threads()
        );
    }
    Ok(())
}
