//! `handmocap render SESSION --at SECONDS [--view V] [--hold H] --out hand.png [--size WxH]`: an
//! offscreen render of the session's hand at one instant (software Vulkan works), the same scene and
//! preset views as the app's 3D view, sensors drawn where the session's mounting estimate puts them.

use std::path::PathBuf;

use anyhow::Context as _;
use glam::DVec3;
use handmocap_core::anatomy::Segment;
use handmocap_core::kinematics::{KinematicsOptions, reconstruct};
use handmocap_session::derive::DerivedSession;
use handmocap_session::derive::reprocess::ReprocessMode;

use crate::render3d::{self, Camera, HandScene, Hold, SceneOptions, ViewPreset, held_hand};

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
    /// Use the angles as shown live (the causal chain) instead of the offline estimate.
    #[arg(long)]
    pub online: bool,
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
    let mode = if args.online {
        ReprocessMode::Online
    } else {
        ReprocessMode::Offline
    };
    let derived = DerivedSession::load(
        &args.session,
        mode,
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

/// The session's hand at `at_s` seen from `view`, as PNG bytes of `w` × `h` pixels.
pub fn render_pose(
    derived: &DerivedSession,
    at_s: f64,
    view: ViewPreset,
    hold: Hold,
    w: u32,
    h: u32,
) -> anyhow::Result<Vec<u8>> {
    let series = &derived.series;
    let n = series.t_s.len();
    anyhow::ensure!(n > 0, "the session has no joint angles to draw");
    let duration = series.t_s[n - 1];
    anyhow::ensure!(
        at_s <= duration + 0.5 / series.rate_hz,
        "--at {at_s:.2} s is after the end of the session ({duration:.2} s)"
    );
    let k = ((at_s * series.rate_hz).round() as usize).min(n - 1);
    let hand = series.world_from_segment[k][Segment::Hand].with_context(|| {
        format!(
            "no back-of-hand orientation at {:.2} s: the hand cannot be placed",
            series.t_s[k]
        )
    })?;
    let model = &series.model;
    let angles = &series.angles[k];
    let q = held_hand(hold, model.side, hand, angles);
    let r = reconstruct(model, q, angles, DVec3::ZERO);
    let mut options = SceneOptions::measured(&r);
    if let Some(m) = &series.mounting {
        options.set_mounting(m);
    }
    let scene = HandScene::new(model, &r, &options);
    let camera = Camera::framed(&scene, view, w as f32 / h as f32);
    let rgba = render3d::render_offscreen(&scene, &camera, w, h)?;
    encode_png(&rgba, w, h)
}

/// RGBA8 rows, top first, as a PNG file's bytes.
pub fn encode_png(rgba: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, w, h);
    enc.set_color(png::ColorType::Rgba);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header()?;
    writer.write_image_data(rgba)?;
    writer.finish()?;
    Ok(out)
}
