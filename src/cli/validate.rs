//! `handmocap validate SESSION --reference FILE`: agreement of the session's joint angles with a
//! reference's (`handmocap_session::validate`, docs/IMPORT.md): printed as a table, or as JSON with
//! `--json`; `--out` also writes the PDF.

use std::path::PathBuf;

use anyhow::Context;

use handmocap_session::derive::DerivedSession;
use handmocap_session::validate::{AlignChoice, ValidateOptions, Validation};

use super::derivation::DerivationArgs;

/// `--align`: how the reference is put on the session's time line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AlignArg {
    /// The reference's time is the session's (e.g. the simulator's truth.csv).
    Clock,
    /// Same-named events of `--events` and the session's markers.
    Events,
    /// Cross-correlation of the flexion signals within ±--max-lag.
    Xcorr,
}

#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// The session directory.
    pub session: PathBuf,
    /// The reference: a CSV with `t_s` and joint-angle columns named as `export --format csv`
    /// names them (e.g. the simulator's truth.csv).
    #[arg(long)]
    pub reference: PathBuf,
    #[command(flatten)]
    pub derivation: DerivationArgs,
    /// How the reference is put on the session's time line.
    #[arg(long, value_enum, default_value_t = AlignArg::Xcorr)]
    pub align: AlignArg,
    /// With `--align events`: the reference's events (TSV with `onset` and `trial_type`, as a BIDS
    /// _events.tsv), matched to the session's markers by name.
    #[arg(long)]
    pub events: Option<PathBuf>,
    /// With `--align xcorr`: the largest offset searched, s.
    #[arg(long, default_value_t = 10.0)]
    pub max_lag: f64,
    /// Compare from this session time, s.
    #[arg(long, default_value_t = 0.0)]
    pub from: f64,
    /// Compare up to this session time, s (default: the end).
    #[arg(long)]
    pub to: Option<f64>,
    /// Print the result as JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write a PDF: a summary page, and per digit the curves and Bland–Altman plots.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: &ValidateArgs) -> anyhow::Result<()> {
    let rate_hz = args.derivation.rate_hz()?;
    let to = args.to.unwrap_or(f64::INFINITY);
    anyhow::ensure!(
        args.from.is_finite() && to > args.from,
        "--to must be later than --from"
    );
    anyhow::ensure!(
        args.max_lag.is_finite() && args.max_lag >= 0.0,
        "--max-lag must be a number of seconds ≥ 0"
    );
    let align = match (args.align, &args.events) {
        (AlignArg::Clock, None) => AlignChoice::Clock,
        (AlignArg::Xcorr, None) => AlignChoice::CrossCorrelation {
            max_lag_s: args.max_lag,
        },
        (AlignArg::Events, Some(path)) => AlignChoice::Events(path.clone()),
        (AlignArg::Events, None) => anyhow::bail!("--align events needs --events FILE"),
        (_, Some(_)) => anyhow::bail!("--events is for --align events only"),
    };
    // Read the reference before the (slow) derivation, so a bad file fails at once.
    let reference = handmocap_session::validate::reference::read(&args.reference)?;
    let options = args.derivation.kinematics(None)?;
    let mode = args.derivation.mode.mode();
    let session = DerivedSession::load(&args.session, mode, rate_hz, &options, &|_| {})
        .with_context(|| format!("reading session {}", args.session.display()))?;
    if let Some(damage) = &session.series.damage {
        eprintln!("warning: {damage}; comparing the data before it");
    }
    if let Some(words) = session.series.magnetometer.words() {
        eprintln!("note: {words}");
    }
    let words = if args.derivation.mode.online {
        "online"
    } else {
        "offline"
    };
    let validation = Validation::run(
        &session,
        &reference,
        &ValidateOptions {
            align,
            window_s: (args.from, to),
        },
        words,
    )?;
    if args.json {
        println!("{}", validation.json());
    } else {
        print!("{}", validation.text());
    }
    if let Some(out) = &args.out {
        validation.write_pdf(out)?;
        eprintln!("validation report -> {}", out.display());
    }
    Ok(())
}
