//! `handmocap reprocess SESSION... [--offline]`: re-derives every session's orientations and joint
//! angles from its raw log, sessions and IMUs in parallel, with one progress line, and writes the angles
//! to `SESSION/derived/angles.csv`. The raw log and `session.json` are only read.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;

use handmocap_core::kinematics::KinematicsOptions;
use handmocap_session::derive::angles::{session_angles, write_angles_csv};
use handmocap_session::derive::reprocess::ReprocessMode;

pub use handmocap_session::derive::DERIVED_DIR;

#[derive(Debug, clap::Args)]
pub struct ReprocessArgs {
    /// Session directories.
    #[arg(required = true)]
    pub sessions: Vec<PathBuf>,
    /// Use the offline (forward-backward, whole-record) estimator.
    #[arg(long)]
    pub offline: bool,
}

struct Done {
    instants: usize,
    damage: Option<String>,
    secs: f64,
}

fn one(dir: &Path, mode: ReprocessMode, progress: &(dyn Fn(f64) + Sync)) -> anyhow::Result<Done> {
    let started = Instant::now();
    let series = session_angles(dir, mode, 100.0, &KinematicsOptions::default(), progress)?;
    let out_dir = dir.join(DERIVED_DIR);
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let path = out_dir.join("angles.csv");
    let file =
        std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    write_angles_csv(&series, std::io::BufWriter::new(file))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(Done {
        instants: series.t_s.len(),
        damage: series.damage,
        secs: started.elapsed().as_secs_f64(),
    })
}

pub fn run(args: &ReprocessArgs) -> anyhow::Result<()> {
    let mode = if args.offline {
        ReprocessMode::Offline
    } else {
        ReprocessMode::Online
    };
    let started = Instant::now();
    let fractions = Mutex::new(vec![0.0f64; args.sessions.len()]);
    let show = |k: usize, f: f64| {
        if let Ok(mut all) = fractions.lock() {
            all[k] = f;
            let total = all.iter().sum::<f64>() / all.len().max(1) as f64;
            eprint!(
                "\rreprocessing {} session(s): {:5.1} %",
                all.len(),
                100.0 * total
            );
            let _ = std::io::stderr().flush();
        }
    };
    let results: Vec<anyhow::Result<Done>> = args
        .sessions
        .par_iter()
        .enumerate()
        .map(|(k, dir)| one(dir, mode, &|f| show(k, f)))
        .collect();
    eprintln!();
    let mut failed = 0;
    for (dir, r) in args.sessions.iter().zip(results) {
        match r {
            Ok(d) => {
                println!(
                    "{}: {} instants of joint angles in {:.2} s -> {}",
                    dir.display(),
                    d.instants,
                    d.secs,
                    dir.join(DERIVED_DIR).join("angles.csv").display()
                );
                if let Some(damage) = d.damage {
                    println!("  warning: {damage}; derived up to there");
                }
            }
            Err(e) => {
                failed += 1;
                eprintln!("{}: error: {e:#}", dir.display());
            }
        }
    }
    println!(
        "{} of {} sessions in {:.2} s over {} threads",
        args.sessions.len() - failed,
        args.sessions.len(),
        started.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    anyhow::ensure!(failed == 0, "{failed} session(s) could not be reprocessed");
    Ok(())
}
