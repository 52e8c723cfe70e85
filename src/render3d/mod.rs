//! The 3D hand view (wgpu): draws a posed hand ([`HandScene`], built from a
//! [`handmocap_core::kinematics::HandReconstruction`]) with an orbit [`Camera`] and its preset views,
//! inside the egui app through egui_wgpu's paint callbacks ([`install`], [`paint`], [`hand_view`]) or
//! offscreen for tests, reports and the CLI ([`render_offscreen`]).
//!
//! What it owns: the hand's skin, generated from the hand model (`skin`) and skinned on the GPU by
//! dual quaternions; the pipelines and unit meshes (sensor boxes, drawn instanced), created once at
//! [`install`] and shared by every view; and per view a colour (`Rgba8Unorm`, 4× MSAA resolved) and
//! `Depth32Float` target, recreated when the view's size changes. See ARCHITECTURE.md for where it
//! sits in the data flow.
//!
//! Invariants:
//! - The scene is always drawn into the renderer's own colour + depth target (egui's render pass has no
//!   depth attachment); egui's pass only receives a full-viewport copy of it.
//! - The own target holds sRGB-encoded colours (lighting is done in linear space and encoded in the
//!   shader), the encoding egui expects in its non-sRGB target, so compositing is a plain copy and an
//!   offscreen read-back is the PNG's pixels as they are.
//! - Rendering only reads a [`HandScene`]: no device, recording or estimator data is touched here, and a
//!   missing [`install`] makes [`paint`] a no-op rather than a panic.

mod camera;
mod gpu_data;
mod mesh;
mod offscreen;
mod pipelines;
mod renderer;
mod scene;
mod skin;
mod skin_field;
mod surface_nets;

use std::collections::HashMap;
use std::sync::Arc;

use egui_wgpu::wgpu;

pub use camera::{Camera, ViewPreset};
pub use gpu_data::{COLOR_FORMAT, CompositeTarget, DEPTH_FORMAT, MSAA_SAMPLES};
pub use offscreen::{RenderError, render_offscreen};
pub use renderer::{HandPipelines, HandRenderer};
pub use scene::{
    BACKGROUND_SRGB, GHOST_SRGB, GRID_SRGB, GROUND_SRGB, HandScene, Hold, MEASURED_SRGB, Primitive,
    SENSOR_SRGB, SceneOptions, SensorMark, SensorState, Shape, UNMEASURED_SRGB, held_hand,
    palm_down,
};
pub use skin::{DualQuat, SkinMesh};

/// How many views keep their renderer (and GPU target) alive; the least recently drawn goes first.
const MAX_VIEWS: usize = 8;

/// The renderers of all hand views, stored in egui_wgpu's callback resources by [`install`]: the
/// pipelines once, a target and buffers per view (Live, Review, …).
struct ViewRenderers {
    pipelines: Arc<HandPipelines>,
    views: HashMap<egui::Id, (HandRenderer, u64)>,
    frame: u64,
}

/// Installs the hand renderers into egui_wgpu's callback resources for this render state, for egui's
/// pass as eframe sets it up by default (single-sampled, no depth buffer). Call once, with
/// `cc.wgpu_render_state` at app creation or with a kittest render state in tests.
pub fn install(render_state: &egui_wgpu::RenderState) {
    install_for(
        render_state,
        CompositeTarget::plain(render_state.target_format),
    );
}

/// As [`install`] when egui's pass is multisampled or has a depth buffer: pass the same
/// [`egui_wgpu::RendererOptions`] the render state was created with.
pub fn install_with_options(
    render_state: &egui_wgpu::RenderState,
    options: &egui_wgpu::RendererOptions,
) {
    install_for(
        render_state,
        CompositeTarget {
            format: render_state.target_format,
            msaa_samples: options.msaa_samples.max(1),
            depth_format: options.depth_stencil_format,
        },
    );
}

fn install_for(render_state: &egui_wgpu::RenderState, composite: CompositeTarget) {
    render_state
        .renderer
        .write()
        .callback_resources
        .insert(ViewRenderers {
            pipelines: Arc::new(HandPipelines::new(&render_state.device, composite)),
            views: HashMap::new(),
            frame: 0,
        });
}

/// One view's paint callback: renders in `prepare` (before egui's pass), composites in `paint`.
struct HandCallback {
    key: egui::Id,
    rect: egui::Rect,
    scene: HandScene,
    camera: Camera,
}

impl egui_wgpu::CallbackTrait for HandCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        screen_descriptor: &egui_wgpu::ScreenDescriptor,
        egui_encoder: &mut wgpu::CommandEncoder,
        callback_resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(views) = callback_resources.get_mut::<ViewRenderers>() else {
            return Vec::new();
        };
        // The same rounding and clamping egui_wgpu applies to the viewport, so the copy is 1:1.
        let vp = egui::epaint::ViewportInPixels::from_points(
            &self.rect,
            screen_descriptor.pixels_per_point,
            screen_descriptor.size_in_pixels,
        );
        let size_px = [vp.width_px.max(0) as u32, vp.height_px.max(0) as u32];
        if size_px[0] == 0 || size_px[1] == 0 {
            return Vec::new();
        }
        views.frame += 1;
        let frame = views.frame;
        let pipelines = &views.pipelines;
        let (renderer, last_used) = views.views.entry(self.key).or_insert_with(|| {
            (
                HandRenderer::with_pipelines(device, pipelines.clone()),
                frame,
            )
        });
        *last_used = frame;
        renderer.render(
            device,
            queue,
            egui_encoder,
            &self.scene,
            &self.camera,
            size_px,
        );
        while views.views.len() > MAX_VIEWS {
            let oldest = views
                .views
                .iter()
                .filter(|(k, _)| **k != self.key)
                .min_by_key(|(_, (_, used))| *used)
                .map(|(k, _)| *k);
            match oldest {
                Some(k) => views.views.remove(&k),
                None => break,
            };
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        callback_resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(views) = callback_resources.get::<ViewRenderers>()
            && let Some((renderer, _)) = views.views.get(&self.key)
        {
            renderer.composite(render_pass);
        }
    }
}

/// Paints the hand into `rect` via [`egui_wgpu::Callback::new_paint_callback`]: `prepare` renders into
/// the view's own target, `paint` composites it. Does nothing visible (and never panics) if [`install`]
/// was not called or egui is not running on wgpu. Views are told apart by the next auto id of `ui`; use
/// [`paint_with_id`] where that is not stable.
pub fn paint(ui: &mut egui::Ui, rect: egui::Rect, scene: HandScene, camera: Camera) {
    let key = ui.auto_id_with("handmocap_render3d");
    paint_with_id(ui, key, rect, scene, camera);
}

/// As [`paint`] with an explicit id for the view (one GPU target per id).
pub fn paint_with_id(
    ui: &mut egui::Ui,
    id: egui::Id,
    rect: egui::Rect,
    scene: HandScene,
    camera: Camera,
) {
    if !rect.is_positive() || !rect.is_finite() {
        return;
    }
    ui.painter().add(egui_wgpu::Callback::new_paint_callback(
        rect,
        HandCallback {
            key: id,
            rect,
            scene,
            camera,
        },
    ));
}

/// The hand view widget: allocates `size`, drag orbits, secondary or shift-drag pans, scroll (or pinch)
/// zooms, double-click resets to the framed three-quarter view; then paints. Returns the widget's
/// response.
pub fn hand_view(
    ui: &mut egui::Ui,
    size: egui::Vec2,
    scene: HandScene,
    camera: &mut Camera,
) -> egui::Response {
    let (rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
    response.widget_info(|| {
        egui::WidgetInfo::labeled(
            egui::Role::Canvas,
            ui.is_enabled(),
            "3D hand view: drag to turn, shift-drag to move, scroll to zoom, double-click to reset",
        )
    });
    if response.double_clicked() {
        *camera = Camera::framed(&scene, ViewPreset::ThreeQuarter, size.x / size.y.max(1.0));
    } else if response.dragged() {
        let d = response.drag_delta();
        let pan = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || ui.input(|i| i.modifiers.shift);
        if pan {
            camera.pan(d.x, d.y, rect.height());
        } else {
            camera.orbit(d.x, d.y);
        }
    }
    if response.hovered() {
        let (scroll, pinch) = ui.input_mut(|i| {
            let s = i.smooth_scroll_delta.y;
            // The view uses the scroll; an enclosing scroll area must not.
            i.smooth_scroll_delta.y = 0.0;
            (s, i.zoom_delta())
        });
        if scroll != 0.0 {
            camera.zoom(scroll);
        }
        if pinch != 1.0 && pinch > 0.0 {
            camera.zoom(pinch.ln() / 0.0025);
        }
    }
    paint_with_id(ui, response.id, rect, scene, *camera);
    response
}
