//! `handmocap import PATH... [--out DIR | --sessions DIR]`: recordings made by other systems
//! (BIDS-motion, the plain CSV layout) as sessions of the store (`handmocap_session::import`,
//! docs/IMPORT.md).

use std::path::PathBuf;

use handmocap_core::anatomy::Side;
use handmocap_session::import::{Destination, ImportOptions, import};

#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// BIDS datasets, subjects, sessions or `_motion.tsv` files, or plain-layout `.csv` files.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// The new session's folder (one recording only).
    #[arg(long, conflicts_with = "sessions")]
    pub out: Option<PathBuf>,
    /// The session store to import into (default: `HANDMOCAP_SESSIONS`, else the per-user data
    /// directory).
    #[arg(long)]
    pub sessions: Option<PathBuf>,
    /// Tracked points to segments: a TSV with `tracked_point`, `segment` and optional `sensor_x`,
    /// `sensor_z` (where the sensor's axes point: distal, proximal, dorsal, volar, radial, ulnar).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Which hand wore the sensors (default: the source's, else right).
    #[arg(long, value_enum)]
    pub side: Option<SideArg>,
    /// The patient's hand length (wrist crease to middle fingertip), mm; overrides the source's.
    #[arg(long)]
    pub hand_length_mm: Option<f64>,
    /// The patient's hand breadth across the metacarpal heads, mm; overrides the source's.
    #[arg(long)]
    pub hand_breadth_mm: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SideArg {
    Right,
    Left,
}

pub fn run(args: &ImportArgs) -> anyhow::Result<()> {
    for (name, v) in [
        ("--hand-length-mm", args.hand_length_mm),
        ("--hand-breadth-mm", args.hand_breadth_mm),
    ] {
        if let Some(v) = v {
            anyhow::ensure!(
                v.is_finite() && v > 0.0,
                "{name} must be a positive number of mm"
            );
        }
    }
    let dest = match (&args.out, &args.sessions) {
        (Some(out), _) => Destination::Dir(out.clone()),
        (None, Some(store)) => Destination::Store(store.clone()),
        (None, None) => Destination::Store(handmocap_session::recording::store::default_root()),
    };
    let options = ImportOptions {
        map: args.map.clone(),
        side: args.side.map(|s| match s {
            SideArg::Right => Side::Right,
            SideArg::Left => Side::Left,
        }),
        hand_length_mm: args.hand_length_mm,
        hand_breadth_mm: args.hand_breadth_mm,
    };
    let imported = import(&args.paths, &options, &dest)?;
    for i in &imported {
        eprintln!("{} ({} sensors) -> {}", i.name, i.sensors, i.dir.display());
        for n in &i.notes {
            eprintln!("  note: {n}");
        }
    }
    Ok(())
}
