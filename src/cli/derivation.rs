//! The command-line options that choose how a session's joint angles are derived from its raw data
//! (`--rate`, `--online`, `--corrections`), one struct flattened into `export`, `report` and (only
//! `--online`) `render`, and the kinematics options they stand for. It never loads a session.

use handmocap_core::kinematics::{KinematicsOptions, ReferencePose};
use handmocap_session::derive::reprocess::ReprocessMode;

/// `--corrections`: how far the joint angles go beyond the seed paper's pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Corrections {
    /// Mounting calibration (hinge axes, reference pose) and the joint heading filter (every joint's
    /// relative heading from its constraint, the magnetometer only where its field is undisturbed).
    All,
    /// The mounting calibration only.
    Mounting,
    /// The paper's plain pipeline with the nominal strip layout.
    None,
}

// No `///` on the flattened structs: clap would take it as the subcommand's about text.

#[derive(Debug, clap::Args)]
pub struct DerivationArgs {
    /// Output rate in Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    #[command(flatten)]
    pub mode: ModeArg,
    /// Joint-angle corrections beyond the seed paper: `all` (mounting calibration from hinge axes and
    /// the reference pose, plus the joint heading filter), `mounting` (calibration only), `none`
    /// (the paper's plain pipeline with the nominal strip layout).
    #[arg(long, value_enum, default_value_t = Corrections::All)]
    pub corrections: Corrections,
    /// Leave the magnetometers out: 6D orientations, every joint's relative heading from its
    /// constraints alone, the hand's own heading free (it drifts). For recordings near a
    /// stimulator or a bed frame, and to compare with the default.
    #[arg(long)]
    pub no_magnetometer: bool,
}

impl DerivationArgs {
    /// The kinematics options these flags and `--reference-pose` (if the command has it) stand for.
    pub fn kinematics(&self, reference_pose: Option<&str>) -> anyhow::Result<KinematicsOptions> {
        let mut options = kinematics_options(self.corrections, reference_pose, self.rate_hz()?)?;
        options.use_magnetometer = !self.no_magnetometer;
        Ok(options)
    }

    /// `--rate`, once it is a positive number of Hz.
    pub fn rate_hz(&self) -> anyhow::Result<f64> {
        anyhow::ensure!(
            self.rate.is_finite() && self.rate > 0.0,
            "--rate must be a positive number of Hz"
        );
        Ok(self.rate)
    }
}

#[derive(Debug, clap::Args)]
pub struct ModeArg {
    /// Use the causal live filter (what the app showed while recording) instead of the offline
    /// whole-record estimator, whose backward pass also makes the mounting calibration more accurate.
    #[arg(long)]
    pub online: bool,
}

impl ModeArg {
    /// The live (causal) chain with `--online`, else the offline whole-record estimator.
    pub fn mode(&self) -> ReprocessMode {
        if self.online {
            ReprocessMode::Online
        } else {
            ReprocessMode::Offline
        }
    }
}

/// The kinematics options chosen by `--corrections` and `--reference-pose`.
pub fn kinematics_options(
    corrections: Corrections,
    reference_pose: Option<&str>,
    rate_hz: f64,
) -> anyhow::Result<KinematicsOptions> {
    let mut options = match corrections {
        Corrections::None => KinematicsOptions::plain(),
        Corrections::Mounting => KinematicsOptions {
            heading_constraints: false,
            ..KinematicsOptions::default()
        },
        Corrections::All => KinematicsOptions::default(),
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
