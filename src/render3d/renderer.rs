//! GPU side: the pipelines and unit meshes, created once per device and shared by every view
//! ([`HandPipelines`]), and per view ([`HandRenderer`]) the uniform and instance buffers, the skin's
//! vertex buffers (uploaded once per skin mesh) and the own colour + depth target. Buffers are filled from `#[repr(C)]` structs through bytemuck, so their
//! layout is stated once, beside the vertex attributes that read it.
//!
//! Lighting is a key, a fill and a rim light; the ground gets a soft contact shadow; the ghost is
//! blended last.

use std::ops::Range;
use std::sync::Arc;

use egui_wgpu::wgpu;
use glam::{Mat3, Vec3};
use wgpu::util::DeviceExt as _;

use super::gpu_data::{
    BONES_BYTES, COLOR_FORMAT, CompositeTarget, DEPTH_FORMAT, GLOBALS_BYTES, GpuBones, GpuGlobals,
    GpuInstance, GpuSkinVertex, MSAA_SAMPLES,
};
use super::pipelines;
use super::scene::{BACKGROUND_SRGB, GRID_SRGB, GROUND_SRGB, MAX_OCCLUDERS, SkinPose};
use super::skin::{BONES, SkinMesh};
use super::{Camera, HandScene, Shape};

const SHAPES: [Shape; 3] = [Shape::Cylinder, Shape::Sphere, Shape::Cube];

/// Ground grid line spacing (m).
const GRID_SPACING_M: f32 = 0.05;

struct Target {
    size_px: [u32; 2],
    msaa_view: wgpu::TextureView,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    composite_bind_group: wgpu::BindGroup,
}

/// What every view draws with: the pipelines (for one composite pass) and the unit meshes. Created
/// once per device and composite pass and shared, so a new view costs buffers and a target, never a
/// shader compilation.
pub struct HandPipelines {
    skin_pipeline: wgpu::RenderPipeline,
    ghost_pipeline: wgpu::RenderPipeline,
    bones_layout: wgpu::BindGroupLayout,
    mesh_pipeline: wgpu::RenderPipeline,
    grid_pipeline: wgpu::RenderPipeline,
    composite_pipeline: wgpu::RenderPipeline,
    globals_layout: wgpu::BindGroupLayout,
    composite_layout: wgpu::BindGroupLayout,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    ranges: [Range<u32>; 3],
}

impl std::fmt::Debug for HandPipelines {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HandPipelines").finish_non_exhaustive()
    }
}

/// Draws a [`HandScene`] into its own colour + depth target and composites that target into another
/// render pass. One per view: the target, uniforms and instance buffer belong to the view; the
/// pipelines are shared.
pub struct HandRenderer {
    pipelines: Arc<HandPipelines>,
    globals: wgpu::Buffer,
    globals_bind_group: wgpu::BindGroup,
    /// The hand's and the ghost's bone uniforms.
    bones: [(wgpu::Buffer, wgpu::BindGroup); 2],
    /// The skin mesh on the GPU: vertices, indices, index count; replaced when the scene's mesh changes.
    skin: Option<(Arc<SkinMesh>, wgpu::Buffer, wgpu::Buffer, u32)>,
    instances: wgpu::Buffer,
    instance_capacity: usize,
    target: Option<Target>,
}

impl std::fmt::Debug for HandRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HandRenderer")
            .field("instance_capacity", &self.instance_capacity)
            .field("target_size_px", &self.target.as_ref().map(|t| t.size_px))
            .finish_non_exhaustive()
    }
}

/// sRGB-encoded 8-bit channel to linear.
pub(crate) fn srgb_to_linear(c: u8) -> f32 {
    let x = f32::from(c) / 255.0;
    if x <= 0.04045 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
}

fn linear3(c: [u8; 3]) -> [f32; 3] {
    c.map(srgb_to_linear)
}

impl HandPipelines {
    /// Compiles the shaders and uploads the unit meshes, for compositing into `composite`.
    pub fn new(device: &wgpu::Device, composite: CompositeTarget) -> HandPipelines {
        let hand_shader =
            pipelines::shader(device, "render3d hand shader", include_str!("hand.wgsl"));
        let composite_shader = pipelines::shader(
            device,
            "render3d composite shader",
            include_str!("composite.wgsl"),
        );
        let layouts = pipelines::Layouts::new(device);
        let (skin_pipeline, ghost_pipeline) =
            pipelines::skin_pipelines(device, &hand_shader, &layouts.skin);
        let (mesh_pipeline, grid_pipeline) =
            pipelines::instanced_pipelines(device, &hand_shader, &layouts.scene);
        let composite_pipeline =
            pipelines::composite_pipeline(device, &composite_shader, &layouts.copy, composite);
        let (vertices, indices, ranges) = pipelines::unit_meshes(device);
        HandPipelines {
            skin_pipeline,
            ghost_pipeline,
            bones_layout: layouts.bones,
            mesh_pipeline,
            grid_pipeline,
            composite_pipeline,
            globals_layout: layouts.globals,
            composite_layout: layouts.composite,
            vertices,
            indices,
            ranges,
        }
    }
}

impl HandRenderer {
    /// A view with pipelines of its own, for compositing into a single-sampled pass of
    /// `composite_format` without depth (offscreen rendering, where there is only one view).
    pub fn new(device: &wgpu::Device, composite_format: wgpu::TextureFormat) -> HandRenderer {
        let pipelines = HandPipelines::new(device, CompositeTarget::plain(composite_format));
        Self::with_pipelines(device, Arc::new(pipelines))
    }

    /// A view drawing with shared `pipelines`.
    pub fn with_pipelines(device: &wgpu::Device, pipelines: Arc<HandPipelines>) -> HandRenderer {
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render3d globals"),
            size: GLOBALS_BYTES,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let globals_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render3d globals"),
            layout: &pipelines.globals_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let bones = [0, 1].map(|_| {
            let buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("render3d bones"),
                size: BONES_BYTES,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("render3d bones"),
                layout: &pipelines.bones_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: buffer.as_entire_binding(),
                }],
            });
            (buffer, group)
        });
        let instance_capacity = 128;
        HandRenderer {
            instances: Self::instance_buffer(device, instance_capacity),
            pipelines,
            globals,
            globals_bind_group,
            bones,
            skin: None,
            instance_capacity,
            target: None,
        }
    }

    fn instance_buffer(device: &wgpu::Device, capacity: usize) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render3d instances"),
            size: (capacity * std::mem::size_of::<GpuInstance>()) as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// The resolved, single-sampled colour target (sRGB-encoded RGBA8) of the last render, if any.
    pub fn color_texture(&self) -> Option<&wgpu::Texture> {
        self.target.as_ref().map(|t| &t.color)
    }

    /// Size of the own target (pixels), `None` before the first render.
    pub fn target_size_px(&self) -> Option<[u32; 2]> {
        self.target.as_ref().map(|t| t.size_px)
    }

    fn ensure_target(&mut self, device: &wgpu::Device, size_px: [u32; 2]) {
        if self.target.as_ref().is_some_and(|t| t.size_px == size_px) {
            return;
        }
        let extent = wgpu::Extent3d {
            width: size_px[0],
            height: size_px[1],
            depth_or_array_layers: 1,
        };
        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let msaa = texture(
            "render3d msaa colour",
            COLOR_FORMAT,
            MSAA_SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let color = texture(
            "render3d colour",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = texture(
            "render3d depth",
            DEPTH_FORMAT,
            MSAA_SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let color_view = color.create_view(&wgpu::TextureViewDescriptor::default());
        let composite_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render3d composite source"),
            layout: &self.pipelines.composite_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&color_view),
            }],
        });
        self.target = Some(Target {
            size_px,
            msaa_view: msaa.create_view(&wgpu::TextureViewDescriptor::default()),
            depth_view: depth.create_view(&wgpu::TextureViewDescriptor::default()),
            color,
            color_view,
            composite_bind_group,
        });
    }

    /// Uploads the skin mesh if it is not the one on the GPU already.
    fn ensure_skin(&mut self, device: &wgpu::Device, mesh: &Arc<SkinMesh>) {
        if self
            .skin
            .as_ref()
            .is_some_and(|(m, ..)| Arc::ptr_eq(m, mesh))
        {
            return;
        }
        let vertices: Vec<GpuSkinVertex> = mesh
            .vertices
            .iter()
            .map(|v| GpuSkinVertex {
                position: v.position.to_array(),
                normal: v.normal.to_array(),
                bone: v.bones,
                weight: v.weights,
            })
            .collect();
        let vb = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("render3d skin vertices"),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("render3d skin indices"),
            contents: bytemuck::cast_slice(&mesh.indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        self.skin = Some((Arc::clone(mesh), vb, ib, mesh.indices.len() as u32));
    }

    fn bones(pose: &SkinPose) -> GpuBones {
        let mut out = GpuBones {
            real: [[0.0; 4]; BONES],
            dual: [[0.0; 4]; BONES],
            colour: [[0.0; 4]; BONES],
        };
        for k in 0..BONES {
            out.real[k] = pose.bones[k].real.to_array();
            out.dual[k] = pose.bones[k].dual.to_array();
            let [r, g, b] = linear3(pose.srgb[k]);
            out.colour[k] = [r, g, b, pose.alpha];
        }
        out
    }

    fn globals(scene: &HandScene, camera: &Camera, aspect: f32) -> GpuGlobals {
        let (key, fill) = camera.lights();
        let e = camera.eye_m();
        let c = if scene.is_empty() {
            camera.target_m
        } else {
            scene.centre_m()
        };
        let half = (2.2 * scene.radius_m()).max(0.15);
        // Just below the lowest point, so nothing touching the ground flickers against it.
        let z = if scene.is_empty() {
            c.z
        } else {
            scene.lowest_z_m() - 0.004
        };
        let [r, g, b] = linear3(BACKGROUND_SRGB);
        let [gr, gg, gb] = linear3(GRID_SRGB);
        let [pr, pg, pb] = linear3(GROUND_SRGB);
        let mut occluders = [[0.0; 4]; MAX_OCCLUDERS];
        let mut count = 0;
        for o in scene.occluders().iter().take(MAX_OCCLUDERS) {
            if o.centre_m.is_finite() && o.radius_m.is_finite() {
                occluders[count] = [o.centre_m.x, o.centre_m.y, o.centre_m.z, o.radius_m];
                count += 1;
            }
        }
        GpuGlobals {
            clip_from_world: camera.view_proj(aspect).to_cols_array_2d(),
            eye_m: [e.x, e.y, e.z, 1.0],
            key_dir: [key.x, key.y, key.z, 0.0],
            fill_dir: [fill.x, fill.y, fill.z, 0.0],
            ground: [c.x, c.y, z, half],
            background_linear: [r, g, b, 1.0],
            grid: [gr, gg, gb, GRID_SPACING_M],
            plane: [pr, pg, pb, count as f32],
            occluders,
        }
    }

    /// Renders the scene into the renderer's own colour + depth target of `size_px` (recreated when the
    /// size changes). A zero size records nothing.
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        scene: &HandScene,
        camera: &Camera,
        size_px: [u32; 2],
    ) {
        let max = device.limits().max_texture_dimension_2d;
        let size_px = size_px.map(|s| s.min(max));
        if size_px[0] == 0 || size_px[1] == 0 {
            return;
        }
        self.ensure_target(device, size_px);
        let aspect = size_px[0] as f32 / size_px[1] as f32;
        queue.write_buffer(
            &self.globals,
            0,
            bytemuck::bytes_of(&Self::globals(scene, camera, aspect)),
        );

        let counts = self.upload_instances(device, queue, scene);
        let ghost = self.upload_bones(device, queue, scene);
        let Some(target) = self.target.as_ref() else {
            return;
        };
        let mut pass = scene_pass(encoder, target);
        // Seen from below (the palmar view of a hand held palm down), the ground would hide it.
        let ground = scene.is_empty() || camera.eye_m().z > scene.lowest_z_m();
        self.draw(&mut pass, scene, counts, Draws { ghost, ground });
    }

    /// Uploads the scene's primitives as instances, grouped by shape in [`SHAPES`]' order (the
    /// buffer grows to the next power of two when they do not fit); how many of each shape.
    fn upload_instances(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &HandScene,
    ) -> [u32; 3] {
        let prims = scene.primitives();
        if prims.len() > self.instance_capacity {
            self.instance_capacity = prims.len().next_power_of_two();
            self.instances = Self::instance_buffer(device, self.instance_capacity);
        }
        let mut instances = Vec::with_capacity(prims.len());
        let mut counts = [0u32; 3];
        for (k, shape) in SHAPES.iter().enumerate() {
            for p in prims.iter().filter(|p| p.shape == *shape) {
                let n = Mat3::from_mat4(p.world_from_unit).inverse().transpose();
                let col = |c: Vec3| {
                    let c = if c.is_finite() { c } else { Vec3::ZERO };
                    [c.x, c.y, c.z, 0.0]
                };
                let [r, g, b] = linear3(p.srgb);
                instances.push(GpuInstance {
                    world_from_unit: p.world_from_unit.to_cols_array_2d(),
                    normal_from_unit: [col(n.x_axis), col(n.y_axis), col(n.z_axis)],
                    linear_rgba: [r, g, b, 1.0],
                });
                counts[k] += 1;
            }
        }
        if !instances.is_empty() {
            queue.write_buffer(&self.instances, 0, bytemuck::cast_slice(&instances));
        }
        counts
    }

    /// Uploads the skin mesh (when new) and the hand's and the ghost's bones; whether there is a
    /// ghost to draw (one on the hand's own mesh).
    fn upload_bones(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &HandScene,
    ) -> bool {
        if let Some(skin) = scene.skin() {
            self.ensure_skin(device, &skin.mesh);
            queue.write_buffer(&self.bones[0].0, 0, bytemuck::bytes_of(&Self::bones(skin)));
        }
        let ghost = scene
            .ghost()
            .filter(|g| scene.skin().is_some_and(|s| Arc::ptr_eq(&s.mesh, &g.mesh)));
        if let Some(g) = ghost {
            queue.write_buffer(&self.bones[1].0, 0, bytemuck::bytes_of(&Self::bones(g)));
        }
        ghost.is_some()
    }

    /// The scene pass's draws: the skin, the instanced meshes, the ground, the ghost last.
    fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        scene: &HandScene,
        counts: [u32; 3],
        Draws { ghost, ground }: Draws,
    ) {
        let shared = &self.pipelines;
        pass.set_bind_group(0, &self.globals_bind_group, &[]);
        let skin = self.skin.as_ref().filter(|_| scene.skin().is_some());
        if let Some((_, vb, ib, count)) = skin {
            pass.set_pipeline(&shared.skin_pipeline);
            pass.set_bind_group(1, &self.bones[0].1, &[]);
            pass.set_vertex_buffer(0, vb.slice(..));
            pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..*count, 0, 0..1);
        }
        pass.set_pipeline(&shared.mesh_pipeline);
        pass.set_vertex_buffer(0, shared.vertices.slice(..));
        pass.set_vertex_buffer(1, self.instances.slice(..));
        pass.set_index_buffer(shared.indices.slice(..), wgpu::IndexFormat::Uint32);
        let mut first = 0u32;
        for (k, range) in shared.ranges.iter().enumerate() {
            if counts[k] > 0 {
                pass.draw_indexed(range.clone(), 0, first..first + counts[k]);
            }
            first += counts[k];
        }
        // The ground after the hand: the hand already fills the depth buffer, so hidden ground
        // fragments are skipped.
        if ground {
            pass.set_pipeline(&shared.grid_pipeline);
            pass.draw(0..6, 0..1);
        }
        // The ghost last, blended over everything opaque.
        if let (true, Some((_, vb, ib, count))) = (ghost, skin) {
            pass.set_pipeline(&shared.ghost_pipeline);
            pass.set_bind_group(1, &self.bones[1].1, &[]);
            pass.set_vertex_buffer(0, vb.slice(..));
            pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..*count, 0, 0..1);
        }
    }

    /// Draws the own colour target into `pass` (e.g. egui's) over its current viewport: one
    /// full-viewport triangle, no depth, a plain copy of the encoded colours. Nothing before the first
    /// [`Self::render`].
    pub fn composite(&self, pass: &mut wgpu::RenderPass<'static>) {
        let Some(target) = self.target.as_ref() else {
            return;
        };
        pass.set_pipeline(&self.pipelines.composite_pipeline);
        pass.set_bind_group(0, &target.composite_bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// Which optional parts of the scene a pass draws.
#[derive(Clone, Copy, Debug)]
struct Draws {
    /// The ghost (a pose to match) on the hand's own mesh.
    ghost: bool,
    /// The ground under the hand (not when the eye is below it).
    ground: bool,
}

/// The scene pass into `target`: multisampled, resolved into its colour, cleared to the background.
fn scene_pass<'e>(encoder: &'e mut wgpu::CommandEncoder, target: &Target) -> wgpu::RenderPass<'e> {
    let bg = BACKGROUND_SRGB.map(|c| f64::from(c) / 255.0);
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("render3d scene pass"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: &target.msaa_view,
            depth_slice: None,
            resolve_target: Some(&target.color_view),
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color {
                    r: bg[0],
                    g: bg[1],
                    b: bg[2],
                    a: 1.0,
                }),
                store: wgpu::StoreOp::Discard,
            },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: &target.depth_view,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Discard,
            }),
            stencil_ops: None,
        }),
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}
