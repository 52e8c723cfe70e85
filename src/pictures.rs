//! Pictures of a recorded session's 3D hand, rendered offscreen (software Vulkan works): one instant
//! as PNG (`handmocap render`), and the report's pictures at the largest flexion and extension (the
//! `report` command and the Review screen). The app-level glue between the session crate, which
//! has no GPU, and `render3d`, which knows no sessions.

use anyhow::Context as _;
use glam::DVec3;
use handmocap_core::anatomy::Segment;
use handmocap_core::kinematics::reconstruct;
use handmocap_session::derive::DerivedSession;

use crate::render3d::{self, Camera, HandScene, Hold, SceneOptions, ViewPreset, held_hand};

/// The session's hand at `at_s` seen from `view`, as PNG bytes of `w` × `h` pixels.
pub fn render_pose(
    derived: &DerivedSession,
    at_s: f64,
    view: ViewPreset,
    hold: Hold,
    w: u32,
    h: u32,
) -> anyhow::Result<Vec<u8>> {
    let rgba = render_rgba(derived, at_s, view, hold, w, h)?;
    encode_png(&rgba, w, h)
}

/// As [`render_pose`], the pixels as RGBA rows, top first.
pub fn render_rgba(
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
    Ok(render3d::render_offscreen(&scene, &camera, w, h)?)
}

/// Pictures of the session's hand for the report: at its largest flexion and extension, from above
/// the back of the hand and the thumb side (three-quarter view) with the back of the hand held level. Without a GPU adapter the report has none (and
/// says why on stderr).
pub fn report_pictures(derived: &DerivedSession) -> Vec<handmocap_session::report::HandPicture> {
    let (w, h) = (640, 480);
    let mut out = Vec::new();
    for (t, caption) in handmocap_session::report::picture_instants(derived) {
        match render_rgba(derived, t, ViewPreset::ThreeQuarter, Hold::Hand, w, h) {
            Ok(rgba) => out.push(handmocap_session::report::HandPicture {
                caption,
                image: handmocap_session::report::RgbImage {
                    width: w,
                    height: h,
                    rgb: rgba
                        .chunks_exact(4)
                        .flat_map(|p| [p[0], p[1], p[2]])
                        .collect(),
                },
            }),
            Err(e) => {
                eprintln!("handmocap: warning: the report has no pictures of the hand: {e}");
                break;
            }
        }
    }
    out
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
