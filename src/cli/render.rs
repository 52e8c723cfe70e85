//! `handmocap render SESSION --at SECONDS [--view V] [--hold H] --out hand.png [--size WxH]`: an
//! offscreen render of the session's hand at one instant (software Vulkan works), the same scene and
//! preset views as the app's 3D view, sensors drawn where the session's mounting estimate puts them.

use std::path::PathBuf;

use anyhow::Context as _;
use handmocap_core::kinematics::KinematicsOptions;
use handmocap_session::derive::DerivedSession;

use super::derivation::ModeArg;
use crate::pictures::render_pose;
use crate::render3d::{Hold, ViewPreset};

/// The preset views by their command-line names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ViewArg {
    Dorsal,
    Palmar,
    Radial,
    Ulnar,
    ThreeQuarter,
}

impl From<ViewArg> for ViewPreset {
    fn from(v: ViewArg) -> ViewPreset {
        match v {
            ViewArg::Dorsal => ViewPreset::Dorsal,
            ViewArg::Palmar => ViewPreset::Palmar,
            ViewArg::Radial => ViewPreset::Radial,
            ViewArg::Ulnar => ViewPreset::Ulnar,
            ViewArg::ThreeQuarter => ViewPreset::ThreeQuarter,
        }
    }
}

/// How the hand is held, by command-line name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum HoldArg {
    /// As in the world.
    World,
    /// The back of the hand palm down.
    Hand,
    /// The forearm still.
    Forearm,
}

impl From<HoldArg> for Hold {
    fn from(h: HoldArg) -> Hold {
        match h {
            HoldArg::World => Hold::World,
            HoldArg::Hand => Hold::Hand,
            HoldArg::Forearm => Hold::Forearm,
        }
    }
}

#[derive(Debug, clap::Args)]
#[command(mut_arg("online", |a| a.help(
    "Use the angles as shown live (the causal chain) instead of the offline estimate"
)))]
pub struct RenderArgs {
    /// The session directory.
    pub session: PathBuf,
    /// Session time of the pose (s).
    #[arg(long)]
    pub at: f64,
    /// Where the camera looks from.
    #[arg(long, value_enum, default_value_t = ViewArg::ThreeQuarter)]
    pub view: ViewArg,
    /// How the hand is held: as in the world, or with the hand or the forearm still.
    #[arg(long, value_enum, default_value_t = HoldArg::World)]
    pub hold: HoldArg,
    /// The PNG file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "800x600", value_parser = parse_size)]
    pub size: (u32, u32),
    #[command(flatten)]
    pub mode: ModeArg,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not WIDTHxHEIGHT (e.g. 800x600)"))?;
    let px = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| (16..=8192).contains(&n))
            .ok_or_else(|| format!("`{v}` in `{s}` is not a size of 16 to 8192 pixels"))
    };
    Ok((px(w)?, px(h)?))
}

/// Rate of the angle series the pose is taken from (Hz).
const RATE_HZ: f64 = 100.0;

pub fn run(args: &RenderArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.at.is_finite() && args.at >= 0.0,
        "--at must be a time in seconds from the start of the session"
    );
    let derived = DerivedSession::load(
        &args.session,
        args.mode.mode(),
        RATE_HZ,
        &KinematicsOptions::default(),
        &|_| {},
    )?;
    let (w, h) = args.size;
    let png = render_pose(&derived, args.at, args.view.into(), args.hold.into(), w, h)?;
    handmocap_session::atomic_file::write_whole(&args.out, &png)
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!(
        "the hand at {:.2} s, {} view -> {}",
        args.at,
        ViewPreset::from(args.view).name(),
        args.out.display()
    );
    Ok(())
}
