//! `handmocap export SESSION --format F --out PATH`: a session's joint angles and reconstructed hand
//! in one of the formats of `export` (CSV with the same columns as the simulator's `truth.csv`, JSON,
//! OpenSim `.sto`/`.mot`, C3D, BVH).

use std::path::PathBuf;

use handmocap_core::kinematics::MountingEstimate;
use handmocap_session::derive::DerivedSession;
use handmocap_session::export::{self, Format};

use super::derivation::DerivationArgs;

/// `--format`: the file formats of docs/EXPORTS.md.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FileFormat {
    Csv,
    Json,
    Sto,
    Mot,
    C3d,
    Bvh,
}

/// `--content`: what a CSV export holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CsvContent {
    /// Joint angles (truth.csv's columns).
    Angles,
    /// Segment orientations as quaternions (truth.csv's quaternion columns).
    Quaternions,
    /// The calibrated sensor data, one row per sample and sensor.
    Sensors,
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The session directory.
    pub session: PathBuf,
    /// Output format: csv (joint angles, truth.csv columns), json (metadata and all data arrays),
    /// sto (OpenSense segment orientations), mot (OpenSim joint angles), c3d (joint and fingertip
    /// marker trajectories), bvh (hand skeleton and joint rotations). docs/EXPORTS.md describes each.
    #[arg(long, value_enum, default_value_t = FileFormat::Csv)]
    pub format: FileFormat,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub derivation: DerivationArgs,
    /// Session time range (s) with the hand flat on the table, e.g. `1.5..3`; default: the one stored
    /// in session.json, else the first still second at the start.
    #[arg(long)]
    pub reference_pose: Option<String>,
    /// What a CSV holds: joint angles, segment quaternions (truth.csv's quaternion columns), or the
    /// calibrated sensor data (one row per sample and sensor).
    #[arg(long, value_enum, default_value_t = CsvContent::Angles)]
    pub content: CsvContent,
}

pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    let rate_hz = args.derivation.rate_hz()?;
    let mode = args.derivation.mode.mode();
    anyhow::ensure!(
        args.content == CsvContent::Angles || args.format == FileFormat::Csv,
        "--content {:?} is for --format csv only",
        args.content
    );
    if args.content == CsvContent::Sensors {
        let damage = export::write_whole(&args.out, |tmp| {
            export::csv::write_sensors_csv(&args.session, tmp)
        })?;
        if let Some(damage) = damage {
            eprintln!("warning: {damage}; exported the data before it");
        }
        eprintln!("calibrated sensor data -> {}", args.out.display());
        return Ok(());
    }
    let options = args.derivation.kinematics(args.reference_pose.as_deref())?;
    let input = DerivedSession::load(&args.session, mode, rate_hz, &options, &|_| {})?;
    if let Some(words) = input.series.magnetometer.words() {
        eprintln!("note: {words}");
    }
    if let Some(m) = &input.series.mounting {
        report_mounting(m, rate_hz);
    }
    if let Some(damage) = &input.series.damage {
        eprintln!("warning: {damage}; exporting the data before it");
    }
    let format = match (args.format, args.content) {
        (FileFormat::Json, _) => Format::Json,
        (FileFormat::Sto, _) => Format::Sto,
        (FileFormat::Mot, _) => Format::Mot,
        (FileFormat::C3d, _) => Format::C3d,
        (FileFormat::Bvh, _) => Format::Bvh,
        (FileFormat::Csv, CsvContent::Quaternions) => Format::QuaternionsCsv,
        (FileFormat::Csv, CsvContent::Angles | CsvContent::Sensors) => Format::AnglesCsv,
    };
    export::write(format, &input, &args.out)?;
    eprintln!(
        "{} instants at {} Hz -> {}",
        input.series.t_s.len(),
        rate_hz,
        args.out.display()
    );
    Ok(())
}

/// One line per calibrated segment on stderr, so a user sees what the calibration did.
fn report_mounting(m: &MountingEstimate, rate_hz: f64) {
    match &m.reference {
        Some(r) => eprintln!(
            "reference pose (hand flat): {:.2}-{:.2} s",
            r.start as f64 / rate_hz,
            r.end as f64 / rate_hz
        ),
        None => eprintln!("no reference pose found: flexion offsets are not calibrated"),
    }
    for fit in &m.hinge_fits {
        eprintln!(
            "{} axis: {} (deviation from nominal {:.1}° / {:.1}°, residual {:.3} rad/s)",
            fit.joint.name(),
            if fit.used {
                "estimated"
            } else {
                "not observable, nominal kept"
            },
            fit.deviation_from_nominal_deg[0],
            fit.deviation_from_nominal_deg[1],
            fit.rms_residual_rad_s
        );
    }
}
