//! `handmocap export-bids SESSION... --out DATASET`: recorded sessions as a BIDS dataset of the motion
//! datatype (`export::bids`, docs/EXPORTS.md), one subject per pseudonym.

use std::path::PathBuf;

use anyhow::Context;
use rayon::prelude::*;

use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;
use handmocap_session::export::bids::{BidsOptions, write_dataset};

use super::derivation::{Corrections, kinematics_options};

#[derive(Debug, clap::Args)]
pub struct ExportBidsArgs {
    /// The session directories (any number, of any patients).
    #[arg(required = true)]
    pub sessions: Vec<PathBuf>,
    /// The new dataset's folder (must not exist or be empty).
    #[arg(long)]
    pub out: PathBuf,
    /// The dataset's name in dataset_description.json.
    #[arg(long, default_value = "handmocap hand motion")]
    pub name: String,
    /// Also write every segment's orientation quaternion.
    #[arg(long)]
    pub quaternions: bool,
    /// Also write every sensor's calibrated ACCEL, GYRO and MAGN samples (tracking system
    /// `imuraw`), so others can re-analyse the dataset and `handmocap import` can read it back.
    #[arg(long)]
    pub raw: bool,
    /// The dataset's authors, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub authors: Vec<String>,
    /// The dataset's licence, e.g. CC-BY-4.0.
    #[arg(long)]
    pub license: Option<String>,
    /// Sampling rate of the motion files in Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
}

pub fn run(args: &ExportBidsArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate > 0.0 && args.rate <= 1000.0,
        "--rate must be between 0 and 1000 Hz, got {}",
        args.rate
    );
    let options = kinematics_options(Corrections::All, None, args.rate)?;
    let loaded: Vec<anyhow::Result<DerivedSession>> = args
        .sessions
        .par_iter()
        .map(|dir| {
            DerivedSession::load(dir, ReprocessMode::Offline, args.rate, &options, &|_| {})
                .with_context(|| format!("reading session {}", dir.display()))
        })
        .collect();
    // A session that cannot be read is left out with a warning naming it; the others are exported.
    let mut derived = Vec::new();
    for (dir, d) in args.sessions.iter().zip(loaded) {
        match d {
            Ok(d) => derived.push(d),
            Err(e) => eprintln!(
                "warning: skipping {}: {e:#} (`handmocap info` says more)",
                dir.display()
            ),
        }
    }
    anyhow::ensure!(
        !derived.is_empty(),
        "none of the {} sessions could be read; nothing written",
        args.sessions.len()
    );
    let skipped = args.sessions.len() - derived.len();
    for d in &derived {
        if let Some(damage) = &d.series.damage {
            eprintln!(
                "warning: {}: {damage}; exporting the data before it",
                d.dir.display()
            );
        }
    }
    let summary = write_dataset(
        &derived,
        &args.out,
        &BidsOptions {
            name: args.name.clone(),
            quaternions: args.quaternions,
            raw: args.raw,
            authors: args
                .authors
                .iter()
                .map(|a| a.trim().to_owned())
                .filter(|a| !a.is_empty())
                .collect(),
            license: args.license.clone(),
        },
    )?;
    for (sub, sessions) in &summary.subjects {
        for (ses, dir) in sessions {
            eprintln!("sub-{sub}/ses-{ses} <- {}", dir.display());
        }
    }
    eprintln!(
        "{} subjects, {} sessions, {} files -> {}{}",
        summary.subjects.len(),
        summary.subjects.values().map(Vec::len).sum::<usize>(),
        summary.files,
        args.out.display(),
        if skipped > 0 {
            format!(" ({skipped} unreadable sessions skipped, named above)")
        } else {
            String::new()
        }
    );
    Ok(())
}
