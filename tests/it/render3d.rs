//! The 3D hand renderer: offscreen renders of three known poses against golden PNGs, behavioural
//! checks that do not depend on the goldens, and the egui paint callback through egui_kittest.
//!
//! Needs a wgpu adapter (Mesa's lavapipe on CI). Without one the tests print why and pass, unless
//! `HANDMOCAP_REQUIRE_RENDER=1` is set, which turns a missing adapter into a failure.
//! `HANDMOCAP_BLESS=1` rewrites the goldens.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use glam::{DMat3, DQuat, DVec3, Vec3};
use handmocap::render3d::{self, BACKGROUND_SRGB, Camera, HandScene, RenderError};
use handmocap_core::anatomy::{Finger, HandModel, Joint, PerJoint};
use handmocap_core::kinematics::{JointAngles, reconstruct};
use handmocap_session::device::sim::{Scenario, ScenarioKind};
use image::RgbaImage;

const W: u32 = 320;
const H: u32 = 240;

fn model() -> HandModel {
    HandModel::average().expect("the bundled average hand parses")
}

/// Palm down, fingers to the north (the simulator's starting posture without its random heading).
fn palm_down_facing_north() -> DQuat {
    DQuat::from_mat3(&DMat3::from_cols(DVec3::NEG_Z, DVec3::NEG_Y, DVec3::NEG_X))
}

fn wrist_m() -> DVec3 {
    DVec3::new(0.0, 0.0, 0.9)
}

type Rad = PerJoint<[f64; 3]>;

fn flat_rad() -> Rad {
    PerJoint::splat([0.0; 3])
}

/// The simulator's closed fist.
fn fist_rad() -> Rad {
    let d = f64::to_radians;
    let mut a = flat_rad();
    a[Joint::ThumbCmc] = [d(25.0), d(-5.0), 0.0];
    a[Joint::ThumbMcp][0] = d(45.0);
    a[Joint::ThumbIp][0] = d(55.0);
    for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
        a[Joint::Mcp(f)][0] = d(80.0);
        a[Joint::Pip(f)][0] = d(95.0);
        a[Joint::Dip(f)][0] = d(60.0);
    }
    a[Joint::Wrist][0] = d(10.0);
    a
}

/// The simulator's pinch at mid-hold (its thumb posture is solved so the tips meet).
fn pinch_rad() -> Rad {
    let s = Scenario::new(ScenarioKind::Pinch, 1, &model());
    s.pose(5.0).joint_angles_rad
}

fn scene_of(angles: &JointAngles) -> HandScene {
    scene_of_model(&model(), angles)
}

fn scene_of_model(m: &HandModel, angles: &JointAngles) -> HandScene {
    let r = reconstruct(m, palm_down_facing_north(), angles, wrist_m());
    HandScene::from_reconstruction(m, &r)
}

fn measured(rad: Rad) -> JointAngles {
    JointAngles { rad: rad.map(Some) }
}

/// The fixed camera of every test: above the thumb side, looking at the hand.
fn camera() -> Camera {
    Camera {
        yaw_rad: 2.6,
        pitch_rad: 0.55,
        distance_m: 0.6,
        target_m: Vec3::new(0.0, -0.03, 0.9),
    }
}

fn require_render() -> bool {
    std::env::var("HANDMOCAP_REQUIRE_RENDER").is_ok_and(|v| v == "1")
}

/// Renders, or `None` (after saying why) when this machine has no adapter.
fn render(scene: &HandScene, camera: &Camera, w: u32, h: u32) -> Option<RgbaImage> {
    match render3d::render_offscreen(scene, camera, w, h) {
        Ok(px) => Some(RgbaImage::from_raw(w, h, px).expect("w*h*4 bytes")),
        Err(RenderError::NoAdapter(why)) if !require_render() => {
            eprintln!("SKIPPED: no wgpu adapter for offscreen rendering: {why}");
            None
        }
        Err(e) => panic!("offscreen render failed: {e}"),
    }
}

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// Compares with `tests/golden/{name}.png`; writes it when missing or blessing.
fn check_golden(name: &str, img: &RgbaImage) {
    let path = golden_dir().join(format!("{name}.png"));
    let bless = std::env::var("HANDMOCAP_BLESS").is_ok_and(|v| v == "1");
    let existed = path.exists();
    if !existed || bless {
        std::fs::create_dir_all(golden_dir()).expect("create tests/golden");
        img.save(&path).expect("write golden");
        assert!(
            existed,
            "golden {} was missing and has been written: look at it and commit it",
            path.display()
        );
        return;
    }
    let golden = image::open(&path).expect("read golden").to_rgba8();
    assert_eq!(golden.dimensions(), img.dimensions(), "{name}: image size");
    let mut sum = 0u64;
    let mut bad = 0usize;
    for (a, b) in golden.pixels().zip(img.pixels()) {
        let d: Vec<u32> = (0..4).map(|k| u32::from(a[k].abs_diff(b[k]))).collect();
        sum += u64::from(d.iter().sum::<u32>());
        if d.iter().any(|&x| x > 32) {
            bad += 1;
        }
    }
    let n = (img.width() * img.height()) as usize;
    let mean = sum as f64 / (4 * n) as f64;
    let frac = bad as f64 / n as f64;
    if mean > 1.5 || frac > 0.01 {
        let actual = golden_dir().join(format!("{name}.actual.png"));
        img.save(&actual).expect("write actual image");
        panic!(
            "{name} differs from its golden: mean |Δ| {mean:.3} per channel (limit 1.5), {:.2}% of \
             pixels off by more than 32 (limit 1%); actual image written to {}",
            100.0 * frac,
            actual.display()
        );
    }
}

/// The lit measured colour: skin tone, red above green above blue.
fn is_measured(p: &image::Rgba<u8>) -> bool {
    let [r, g, b] = [p[0], p[1], p[2]].map(i32::from);
    r > g + 18 && g > b + 6 && r > 60
}

/// The lit unmeasured colour: a neutral grey clearly brighter than the background.
fn is_grey(p: &image::Rgba<u8>) -> bool {
    let [r, g, b] = [p[0], p[1], p[2]].map(i32::from);
    r.max(g).max(b) - r.min(g).min(b) < 16 && r > 70
}

fn is_background_like(p: &image::Rgba<u8>) -> bool {
    (0..3).all(|k| p[k].abs_diff(BACKGROUND_SRGB[k]) <= 40)
}

/// Pixel of a world point in a `w` × `h` image seen by `camera`.
fn project(camera: &Camera, p: DVec3, w: u32, h: u32) -> (i64, i64) {
    let ndc = camera
        .view_proj(w as f32 / h as f32)
        .project_point3(p.as_vec3());
    (
        ((ndc.x + 1.0) * 0.5 * w as f32) as i64,
        ((1.0 - ndc.y) * 0.5 * h as f32) as i64,
    )
}

/// Counts pixels satisfying `pred` in the (2r+1)² window around `(x, y)`.
fn count_near(
    img: &RgbaImage,
    (x, y): (i64, i64),
    r: i64,
    pred: fn(&image::Rgba<u8>) -> bool,
) -> usize {
    let mut n = 0;
    for yy in (y - r)..=(y + r) {
        for xx in (x - r)..=(x + r) {
            if xx >= 0 && yy >= 0 && (xx as u32) < img.width() && (yy as u32) < img.height() {
                n += usize::from(pred(img.get_pixel(xx as u32, yy as u32)));
            }
        }
    }
    n
}

/// Bounding box (x0, y0, x1, y1) of the pixels that are not background (nor the faint grid).
fn foreground_bbox(img: &RgbaImage) -> Option<(u32, u32, u32, u32)> {
    let mut bb: Option<(u32, u32, u32, u32)> = None;
    for (x, y, p) in img.enumerate_pixels() {
        if !is_background_like(p) {
            bb = Some(bb.map_or((x, y, x, y), |(a, b, c, d)| {
                (a.min(x), b.min(y), c.max(x), d.max(y))
            }));
        }
    }
    bb
}

fn digit_points(rad: Rad) -> [[DVec3; 4]; 5] {
    reconstruct(
        &model(),
        palm_down_facing_north(),
        &measured(rad),
        wrist_m(),
    )
    .positions
    .digit_points_m
}

#[test]
fn four_poses_match_their_goldens() {
    let cam = camera();
    let left = model().for_side(handmocap_core::anatomy::Side::Left);
    for (name, m, rad) in [
        ("hand_flat", model(), flat_rad()),
        ("hand_fist", model(), fist_rad()),
        ("hand_pinch", model(), pinch_rad()),
        ("hand_left_fist", left, fist_rad()),
    ] {
        let Some(img) = render(&scene_of_model(&m, &measured(rad)), &cam, W, H) else {
            return;
        };
        check_golden(name, &img);
    }
}

#[test]
fn the_hand_is_framed_and_drawn_in_the_measured_colour() {
    let cam = camera();
    let Some(img) = render(&scene_of(&measured(flat_rad())), &cam, W, H) else {
        return;
    };
    assert_eq!(img.dimensions(), (W, H));
    assert!(
        img.pixels().all(|p| p[3] == 255),
        "the background is opaque"
    );
    let corner = img.get_pixel(0, 0);
    assert!(
        (0..3).all(|k| corner[k].abs_diff(BACKGROUND_SRGB[k]) <= 2),
        "{corner:?}"
    );
    let teal = img.pixels().filter(|p| is_measured(p)).count();
    assert!(
        teal > (W * H / 20) as usize,
        "skin colour covers {teal} pixels"
    );
    let (x0, y0, x1, y1) = foreground_bbox(&img).expect("something is drawn");
    assert!(
        x0 > 0 && y0 > 0 && x1 < W - 1 && y1 < H - 1,
        "hand touches the border: {x0},{y0}..{x1},{y1}"
    );
    assert!(
        x1 - x0 > W / 3 && y1 - y0 > H / 3,
        "hand too small: {x0},{y0}..{x1},{y1}"
    );
    // Every fingertip is where the camera says it is, in the measured colour.
    for (f, pts) in digit_points(flat_rad()).iter().enumerate() {
        let at = project(&cam, pts[3], W, H);
        assert!(
            count_near(&img, at, 3, is_measured) > 10,
            "digit {f} tip at {at:?} not teal"
        );
    }
}

#[test]
fn unmeasured_fingers_are_grey_and_never_skin_coloured() {
    let cam = camera();
    // Only the wrist is measured: the hand and forearm are teal, every digit neutral and grey.
    let mut angles = JointAngles {
        rad: PerJoint::splat(None),
    };
    angles.rad[Joint::Wrist] = Some([0.0; 3]);
    let Some(grey) = render(&scene_of(&angles), &cam, W, H) else {
        return;
    };
    let Some(teal) = render(&scene_of(&measured(flat_rad())), &cam, W, H) else {
        return;
    };
    let greys = grey.pixels().filter(|p| is_grey(p)).count();
    assert!(greys > (W * H / 40) as usize, "grey covers {greys} pixels");
    assert!(grey.pixels().any(is_measured), "the palm stays measured");
    // Same neutral geometry as the flat pose: compare at each digit's distal joint and tip.
    for (f, pts) in digit_points(flat_rad()).iter().enumerate() {
        for p in [pts[2], pts[3]] {
            let at = project(&cam, p, W, H);
            assert_eq!(
                count_near(&grey, at, 3, is_measured),
                0,
                "digit {f} at {at:?} is teal"
            );
            assert!(
                count_near(&grey, at, 3, is_grey) > 10,
                "digit {f} at {at:?} is not grey"
            );
            assert!(
                count_near(&teal, at, 3, is_measured) > 10,
                "measured digit {f} at {at:?} not teal"
            );
        }
    }
}

#[test]
fn a_fist_looks_different_from_a_flat_hand_and_the_pinch_closes() {
    let cam = camera();
    let Some(flat) = render(&scene_of(&measured(flat_rad())), &cam, W, H) else {
        return;
    };
    let Some(fist) = render(&scene_of(&measured(fist_rad())), &cam, W, H) else {
        return;
    };
    // Region: the projected finger segments of the flat hand (MCP to tip of index..little).
    let pts = digit_points(flat_rad());
    let px: Vec<(i64, i64)> = pts[1..]
        .iter()
        .flat_map(|d| d.iter().map(|&p| project(&cam, p, W, H)))
        .collect();
    let x0 = px.iter().map(|p| p.0).min().unwrap_or(0).max(0) as u32;
    let x1 = (px.iter().map(|p| p.0).max().unwrap_or(0) as u32).min(W - 1);
    let y0 = px.iter().map(|p| p.1).min().unwrap_or(0).max(0) as u32;
    let y1 = (px.iter().map(|p| p.1).max().unwrap_or(0) as u32).min(H - 1);
    let mut differing = 0;
    let mut total = 0;
    for y in y0..=y1 {
        for x in x0..=x1 {
            let (a, b) = (flat.get_pixel(x, y), fist.get_pixel(x, y));
            total += 1;
            differing += usize::from((0..3).any(|k| a[k].abs_diff(b[k]) > 40));
        }
    }
    let frac = differing as f64 / total as f64;
    assert!(
        frac > 0.2,
        "only {:.1}% of the finger region changed",
        100.0 * frac
    );
    // Fist: the flat fingertips' places are empty now.
    for (f, d) in pts.iter().enumerate().skip(1) {
        let at = project(&cam, d[3], W, H);
        assert_eq!(
            count_near(&fist, at, 2, is_measured),
            0,
            "digit {f} still extended"
        );
    }
    // Pinch: the thumb tip meets the index tip in 3D, and the image shows them there.
    let p = digit_points(pinch_rad());
    assert!((p[0][3] - p[1][3]).length() < 0.003);
    let Some(pinch) = render(&scene_of(&measured(pinch_rad())), &cam, W, H) else {
        return;
    };
    let at = project(&cam, p[1][3], W, H);
    assert!(
        count_near(&pinch, at, 3, is_measured) > 10,
        "pinch tips at {at:?} not drawn"
    );
}

#[test]
fn sensors_appear_as_dark_boxes_on_measured_segments_only() {
    let r = reconstruct(
        &model(),
        palm_down_facing_north(),
        &measured(flat_rad()),
        wrist_m(),
    );
    let all = HandScene::from_reconstruction(&model(), &r);
    let boxes = |s: &HandScene| {
        s.primitives()
            .iter()
            .filter(|p| p.srgb == render3d::SENSOR_SRGB)
            .count()
    };
    assert_eq!(boxes(&all), 17, "one IMU per segment");
    let mut angles = measured(flat_rad());
    angles.rad[Joint::Dip(Finger::Ring)] = None;
    angles.rad[Joint::Wrist] = None;
    assert_eq!(
        boxes(&scene_of(&angles)),
        15,
        "no box on unmeasured ring distal and forearm"
    );
    // The scene's centre sits between the elbow and the fingertips.
    let c = all.centre_m();
    assert!((c.z - 0.9).abs() < 0.05 && c.y < 0.1 && c.y > -0.2, "{c}");
}

#[test]
fn the_egui_paint_callback_draws_the_hand_inside_its_rect_only() {
    // Probe for an adapter first: kittest's render state panics without one.
    let cam = camera();
    let scene = scene_of(&measured(flat_rad()));
    let view = egui::vec2(300.0, 220.0);
    let Some(offscreen) = render(&scene, &cam, view.x as u32, view.y as u32) else {
        return;
    };
    let rs = egui_kittest::wgpu::create_render_state(
        egui_kittest::wgpu::default_wgpu_setup(),
        egui_wgpu::RendererOptions::PREDICTABLE,
    );
    render3d::install(&rs);
    let rect_seen: Arc<Mutex<Option<egui::Rect>>> = Arc::default();
    let rect_out = Arc::clone(&rect_seen);
    let mut camera = cam;
    let mut harness = egui_kittest::Harness::builder()
        .renderer(egui_kittest::wgpu::WgpuTestRenderer::from_render_state(rs))
        .with_size(egui::vec2(480.0, 360.0))
        .build_ui(move |ui| {
            ui.label("Hand");
            let response = render3d::hand_view(ui, view, scene.clone(), &mut camera);
            *rect_out.lock().expect("not poisoned") = Some(response.rect);
        });
    harness.run();
    let img = harness.render().expect("kittest renders");
    let rect = rect_seen
        .lock()
        .expect("not poisoned")
        .expect("the view was laid out");
    assert_eq!(rect.size(), view);
    let (mut inside, mut outside) = (0usize, 0usize);
    for (x, y, p) in img.enumerate_pixels() {
        if is_measured(p) {
            if rect.contains(egui::pos2(x as f32 + 0.5, y as f32 + 0.5)) {
                inside += 1;
            } else {
                outside += 1;
            }
        }
    }
    assert!(
        inside > (view.x * view.y / 20.0) as usize,
        "measured colour inside the view: {inside}"
    );
    assert_eq!(outside, 0, "measured colour outside the view");
    // The composite is a copy: the view's pixels are the offscreen render of the same size.
    let (ox, oy) = (rect.min.x as u32, rect.min.y as u32);
    let mut sum = 0u64;
    for (x, y, p) in offscreen.enumerate_pixels() {
        let q = img.get_pixel(ox + x, oy + y);
        sum += (0..3).map(|k| u64::from(p[k].abs_diff(q[k]))).sum::<u64>();
    }
    let mean = sum as f64 / (3 * offscreen.width() * offscreen.height()) as f64;
    assert!(
        mean < 1.0,
        "view differs from the offscreen render by {mean:.3} per channel"
    );
}

/// Projected extent of the drawn hand (its skin without the forearm stump) as fractions of the
/// view's width and height, and whether any of it leaves the view.
fn hand_extent(scene: &HandScene, cam: &Camera, aspect: f32) -> (f32, f32, bool) {
    let vp = cam.view_proj(aspect);
    let (mut lo, mut hi) = (glam::Vec2::splat(f32::MAX), glam::Vec2::splat(f32::MIN));
    for (p, _) in scene.frame_points() {
        let n = vp.project_point3(*p).truncate();
        lo = lo.min(n);
        hi = hi.max(n);
    }
    let outside = lo.min_element() < -1.0 || hi.max_element() > 1.0;
    (0.5 * (hi.x - lo.x), 0.5 * (hi.y - lo.y), outside)
}

#[test]
fn every_preset_view_frames_the_hand_over_the_simulators_scenarios() {
    let aspect = 4.0 / 3.0;
    let mut worst = (f32::MAX, String::new());
    for kind in ScenarioKind::ALL {
        for side in [
            handmocap_core::anatomy::Side::Right,
            handmocap_core::anatomy::Side::Left,
        ] {
            let m = model().for_side(side);
            let scenario = Scenario::new(kind, 3, &m);
            for k in 0..8 {
                let t = 1.0 + 2.7 * k as f64;
                let pose = scenario.pose(t);
                let segs = pose.world_from_segments(&m);
                let angles = measured(pose.joint_angles_rad);
                let r = reconstruct(
                    &m,
                    segs[handmocap_core::anatomy::Segment::Hand],
                    &angles,
                    pose.wrist_m,
                );
                let scene = HandScene::from_reconstruction(&m, &r);
                assert!(scene.frame_points().len() > 500, "framing samples the skin");
                for preset in render3d::ViewPreset::ALL {
                    let cam = Camera::framed(&scene, preset, aspect);
                    let (w, h, outside) = hand_extent(&scene, &cam, aspect);
                    let what = format!("{kind:?} {side:?} t={t:.1} {preset:?}");
                    assert!(!outside, "{what}: the hand leaves the view");
                    // Of the shorter side (the height): the width fraction counts `aspect` times.
                    let fill = (w * aspect).max(h);
                    if fill < worst.0 {
                        worst = (fill, what.clone());
                    }
                    assert!(
                        fill >= 0.6,
                        "{what}: the hand fills {:.0}% of the shorter side",
                        100.0 * fill
                    );
                }
            }
        }
    }
    eprintln!(
        "smallest fill of the shorter side: {:.0}% ({})",
        100.0 * worst.0,
        worst.1
    );
}

#[test]
fn a_sensor_turned_forty_degrees_about_its_finger_is_drawn_turned_by_forty() {
    use handmocap_core::anatomy::{Segment, StripPosition};
    let r = reconstruct(
        &model(),
        palm_down_facing_north(),
        &measured(flat_rad()),
        wrist_m(),
    );
    let seg = Segment::Digit(Finger::Middle, StripPosition::Proximal);
    let box_of = |scene: &HandScene| {
        let boxes: Vec<_> = scene
            .primitives()
            .iter()
            .filter(|p| p.shape == render3d::Shape::Cube)
            .collect();
        assert_eq!(boxes.len(), 17);
        // Segment order: forearm, hand, then thumb, index, middle... the middle proximal is the 9th.
        let (_, rot, centre) = boxes[8].world_from_unit.to_scale_rotation_translation();
        (rot, centre)
    };
    let mut options = render3d::SceneOptions::measured(&r);
    let nominal = render3d::HandScene::new(&model(), &r, &options);
    let turn = 40f64.to_radians();
    options.sensors[seg] = Some(render3d::SensorMark {
        correction: DQuat::from_rotation_y(turn),
        ..render3d::SensorMark::nominal(render3d::SensorState::NeedsFixing)
    });
    let turned = render3d::HandScene::new(&model(), &r, &options);
    let (q0, c0) = box_of(&nominal);
    let (q1, c1) = box_of(&turned);
    // The box turns about the finger's long axis (the segment's y) by 40° ± 3°.
    let rel = q0.inverse() * q1;
    let (axis, angle) = rel.to_axis_angle();
    assert!(
        (angle.to_degrees() - 40.0).abs() <= 3.0,
        "turned by {:.1}°",
        angle.to_degrees()
    );
    assert!(axis.y.abs() > 0.99, "about {axis}");
    // And it moves round the finger with it: its centre keeps its distance from the bone's axis.
    let q_seg = r.world_from_segment[seg].as_quat();
    let origin = r.positions.digit_points_m[Finger::Middle.index()][0].as_vec3();
    let radial = |c: Vec3| {
        let l = q_seg.inverse() * (c - origin);
        Vec3::new(l.x, 0.0, l.z)
    };
    let (a, b) = (radial(c0), radial(c1));
    assert!((a.length() - b.length()).abs() < 1e-4);
    let between = a.angle_between(b).to_degrees();
    assert!(
        (between - 40.0).abs() <= 3.0,
        "moved round by {between:.1}°"
    );
    let colour = turned
        .primitives()
        .iter()
        .filter(|p| p.shape == render3d::Shape::Cube)
        .nth(8)
        .map(|p| p.srgb);
    assert_eq!(colour, Some(render3d::SensorState::NeedsFixing.srgb()));
}

#[test]
fn the_render_command_draws_a_sessions_hand_at_an_instant_and_refuses_a_time_after_its_end() {
    // Probe for an adapter first: without one the command fails, as it should.
    if render(&scene_of(&measured(flat_rad())), &camera(), 16, 16).is_none() {
        return;
    }
    let dir = tempfile::tempdir().expect("temp dir");
    let session = dir.path().join("fist");
    crate::common::record_cli(
        &session,
        &["--scenario", "fist", "--seconds", "6", "--seed", "2"],
    );
    let draw = |at: &str, view: &str, name: &str| {
        let out = dir.path().join(name);
        let ok = crate::common::run_cli(
            &["render", "--at", at, "--view", view, "--size", "320x240"],
            Some(&out),
            &session,
        );
        (ok, out)
    };
    let (ok, flat_png) = draw("0.5", "dorsal", "flat.png");
    assert!(ok, "render at 0.5 s");
    let (ok, fist_png) = draw("4.0", "dorsal", "fist.png");
    assert!(ok, "render at 4.0 s");
    let flat = image::open(&flat_png).expect("a PNG").to_rgba8();
    let fist = image::open(&fist_png).expect("a PNG").to_rgba8();
    assert_eq!(flat.dimensions(), (320, 240));
    for (name, img) in [("flat", &flat), ("fist", &fist)] {
        let skin = img.pixels().filter(|p| is_measured(p)).count();
        assert!(skin > 320 * 240 / 10, "{name}: skin covers {skin} pixels");
        let (_, y0, _, y1) = foreground_bbox(img).expect("something is drawn");
        assert!(
            f64::from(y1 - y0) >= 0.6 * 240.0,
            "{name}: the hand spans rows {y0}..{y1}"
        );
    }
    let changed = flat
        .pixels()
        .zip(fist.pixels())
        .filter(|(a, b)| (0..3).any(|k| a[k].abs_diff(b[k]) > 40))
        .count();
    assert!(
        changed > 320 * 240 / 10,
        "the fist differs from the flat hand in {changed} pixels"
    );
    // A time after the end: an error, and no file.
    let (ok, late) = draw("60", "palmar", "late.png");
    assert!(!ok, "render after the end succeeded");
    assert!(!late.exists());
}

/// Issue #30 item 12: from below (the palmar view of a hand held palm down) the ground is not
/// drawn, so the palm shows instead of the floor; every preset shows the hand in skin colour.
#[test]
fn the_palm_is_seen_from_below_and_every_preset_shows_the_hand() {
    let scene = scene_of(&measured(flat_rad()));
    for preset in render3d::ViewPreset::ALL {
        let cam = Camera::framed(&scene, preset, W as f32 / H as f32);
        let Some(img) = render(&scene, &cam, W, H) else {
            return;
        };
        let skin = img.pixels().filter(|p| is_measured(p)).count();
        assert!(
            skin > (W * H / 12) as usize,
            "{preset:?}: skin colour covers {skin} of {} pixels",
            W * H
        );
    }
}
