//! `handmocap export SESSION --format F --out PATH`: a session's joint angles and reconstructed hand
//! in one of the formats of `export` (CSV with the same columns as the simulator's `truth.csv`, JSON,
//! OpenSim `.sto`/`.mot`, C3D, BVH).

use std::path::PathBuf;

use crate::export::{self, Format};
use crate::kinematics::{KinematicsOptions, MountingEstimate, ReferencePose};
use crate::recording::reprocess::ReprocessMode;

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The session directory.
    pub session: PathBuf,
    /// Output format: csv (joint angles, truth.csv columns), json (metadata and all data arrays),
    /// sto (OpenSense segment orientations), mot (OpenSim joint angles), c3d (joint and fingertip
    /// marker trajectories), bvh (hand skeleton and joint rotations). docs/EXPORTS.md describes each.
    #[arg(long, default_value = "csv", value_parser = ["csv", "json", "sto", "mot", "c3d", "bvh"])]
    pub format: String,
    /// Output file.
    #[arg(long)]
    pub out: PathBuf,
    /// Output rate in Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Use the causal live filter (what the app showed while recording) instead of the offline
    /// whole-record estimator, whose backward pass also makes the mounting calibration more accurate.
    #[arg(long)]
    pub online: bool,
    /// Joint-angle corrections beyond the seed paper: `all` (mounting calibration from hinge axes and
    /// the reference pose, plus the hinge heading correction), `mounting` (calibration only), `none`
    /// (the paper's plain pipeline with the nominal strip layout).
    #[arg(long, default_value = "all", value_parser = ["all", "mounting", "none"])]
    pub corrections: String,
    /// Session time range (s) with the hand flat on the table, e.g. `1.5..3`; default: the one stored
    /// in session.json, else the first still second at the start.
    #[arg(long)]
    pub reference_pose: Option<String>,
    /// What a CSV holds: joint angles, segment quaternions (truth.csv's quaternion columns), or the
    /// calibrated sensor data (one row per sample and sensor).
    #[arg(long, default_value = "angles", value_parser = ["angles", "quaternions", "sensors"])]
    pub content: String,
}

/// The kinematics options chosen by `--corrections` and `--reference-pose`.
pub fn kinematics_options(
    corrections: &str,
    reference_pose: Option<&str>,
    rate_hz: f64,
) -> anyhow::Result<KinematicsOptions> {
    let mut options = match corrections {
        "none" => KinematicsOptions::plain(),
        "mounting" => KinematicsOptions {
            hinge_heading: false,
            ..KinematicsOptions::default()
        },
        _ => KinematicsOptions::default(),
    };
    if let Some(text) = reference_pose {
        let parsed = text.split_once("..").and_then(|(a, b)| {
            let (a, b) = (a.trim().parse::<f64>().ok()?, b.trim().parse::<f64>().ok()?);
            (a.is_finite() && b.is_finite() && 0.0 <= a && a < b).then_some((a, b))
        });
        let Some((a, b)) = parsed else {
            anyhow::bail!("--reference-pose '{text}' is not a time range like 1.5..3 (seconds)");
        };
        let k = |t: f64| (t * rate_hz).round() as usize;
        options = options.with_reference(ReferencePose::Samples(k(a)..k(b)));
    }
    Ok(options)
}

pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate.is_finite() && args.rate > 0.0,
        "--rate must be a positive number of Hz"
    );
    let mode = if args.online {
        ReprocessMode::Online
    } else {
        ReprocessMode::Offline
    };
    anyhow::ensure!(
        args.content == "angles" || args.format == "csv",
        "--content {} is for --format csv only",
        args.content
    );
    if args.content == "sensors" {
        let damage = export::write_whole(&args.out, |tmp| {
            export::csv::write_sensors_csv(&args.session, tmp)
        })?;
        if let Some(damage) = damage {
            eprintln!("warning: {damage}; exported the data before it");
        }
        eprintln!("calibrated sensor data -> {}", args.out.display());
        return Ok(());
    }
    let options = kinematics_options(&args.corrections, args.reference_pose.as_deref(), args.rate)?;
    let input = export::load(&args.session, mode, args.rate, &options, &|_| {})?;
    if let Some(m) = &input.series.mounting {
        report_mounting(m, args.rate);
    }
    if let Some(damage) = &input.series.damage {
        eprintln!("warning: {damage}; exporting the data before it");
    }
    let format = match args.format.as_str() {
        "json" => Format::Json,
        "sto" => Format::Sto,
        "mot" => Format::Mot,
        "c3d" => Format::C3d,
        "bvh" => Format::Bvh,
        _ if args.content == "quaternions" => Format::QuaternionsCsv,
        _ => Format::AnglesCsv,
    };
    export::write(format, &input, &args.out)?;
    eprintln!(
        "{} instants at {} Hz -> {}",
        input.series.t_s.len(),
        args.rate,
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
