//! `handmocap calibrate SESSION --gyro-bias | --magnetometer`: a calibration from a recorded session
//! (the hand at rest, or turned through all directions), per IMU in plain words, saved into the local
//! calibration store so that later sessions use it instead of the unit's flash contents.

use std::path::PathBuf;

use anyhow::Context;

use handmocap_session::derive::calibrate::{Routine, calibrate_session, save_to_store};
use handmocap_session::recording::SessionMeta;
use handmocap_session::recording::calibration_store::CalibrationStore;

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("routine").required(true).args(["gyro_bias", "magnetometer"])))]
pub struct CalibrateArgs {
    /// The session directory: a recording with the hand resting (gyroscope bias) or turned slowly
    /// through all directions (magnetometer; `record --sim --scenario rotate-all` simulates one).
    pub session: PathBuf,
    /// Gyroscope bias from the longest rest of at least 1.5 s.
    #[arg(long)]
    pub gyro_bias: bool,
    /// Magnetometer hard and soft iron from a rotation recording.
    #[arg(long)]
    pub magnetometer: bool,
    /// Calibration store directory (default: `$XDG_CONFIG_HOME/handmocap/calibration`).
    #[arg(long)]
    pub store: Option<PathBuf>,
    /// Only show the result; save nothing.
    #[arg(long)]
    pub dry_run: bool,
}

pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let routine = if args.magnetometer {
        Routine::Magnetometer
    } else {
        Routine::GyroBias
    };
    let result = calibrate_session(&args.session, routine)?;
    if let Some(damage) = &result.damage {
        eprintln!("warning: {damage}; calibrated from the data before it");
    }
    for c in &result.calibrated {
        println!("{:<16} {}", c.imu.label(), c.summary);
    }
    for n in &result.not_calibrated {
        println!("{:<16} not calibrated: {}", n.imu.label(), n.reason);
    }
    anyhow::ensure!(
        !result.calibrated.is_empty(),
        "no sensor of {} could be calibrated",
        args.session.display()
    );
    if args.dry_run {
        return Ok(());
    }
    let dir = match &args.store {
        Some(d) => d.clone(),
        None => CalibrationStore::default_dir()
            .context("no calibration store: set XDG_CONFIG_HOME or HOME, or pass --store DIR")?,
    };
    let meta = SessionMeta::read(&args.session)?;
    let written = save_to_store(&CalibrationStore::new(dir), &meta, &result)?;
    for path in written {
        println!("saved {}", path.display());
    }
    Ok(())
}
