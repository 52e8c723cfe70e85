//! The plain data the GPU reads, stated once: the targets' formats and multisampling, the
//! composite pass's description, and the `#[repr(C)]` vertex, instance and uniform layouts the
//! shaders (hand.wgsl, composite.wgsl) read, filled through bytemuck. Shared by the pipelines (which
//! describe the layouts to wgpu) and the renderer (which fills the buffers); it creates no GPU
//! resource itself.

use egui_wgpu::wgpu;

use super::mesh::Mesh;
use super::scene::MAX_OCCLUDERS;
use super::skin::BONES;

/// Format of the own colour target: holds sRGB-encoded values, so reading it back gives PNG pixels and
/// copying it into egui's (non-sRGB) target keeps what egui expects.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Format of the own depth target.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Multisampling of the scene pass (resolved into the single-sampled colour target).
pub const MSAA_SAMPLES: u32 = 4;

/// One unit-mesh vertex (vertex buffer slot 0: locations 0 and 1).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct GpuVertex {
    pub(super) position: [f32; 3],
    pub(super) normal: [f32; 3],
}

/// One drawn primitive (vertex buffer slot 1, per instance: locations 2..=9).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct GpuInstance {
    pub(super) world_from_unit: [[f32; 4]; 4],
    /// Columns of the normal matrix (inverse transpose of the model matrix's 3×3 part).
    pub(super) normal_from_unit: [[f32; 4]; 3],
    pub(super) linear_rgba: [f32; 4],
}

/// The uniform block of hand.wgsl (`Globals`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct GpuGlobals {
    pub(super) clip_from_world: [[f32; 4]; 4],
    pub(super) eye_m: [f32; 4],
    pub(super) key_dir: [f32; 4],
    pub(super) fill_dir: [f32; 4],
    /// Ground centre (x, y, z) and half size (w), m.
    pub(super) ground: [f32; 4],
    pub(super) background_linear: [f32; 4],
    /// Grid colour (rgb) and line spacing (w, m).
    pub(super) grid: [f32; 4],
    /// Ground plane colour (rgb) and the number of occluders (w).
    pub(super) plane: [f32; 4],
    /// Shadow-casting spheres: centre (xyz) and radius (w), m.
    pub(super) occluders: [[f32; 4]; MAX_OCCLUDERS],
}

pub(super) const GLOBALS_BYTES: u64 = std::mem::size_of::<GpuGlobals>() as u64;

/// The uniform block of hand.wgsl (`Bones`): one skin pose.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct GpuBones {
    pub(super) real: [[f32; 4]; BONES],
    pub(super) dual: [[f32; 4]; BONES],
    pub(super) colour: [[f32; 4]; BONES],
}

pub(super) const BONES_BYTES: u64 = std::mem::size_of::<GpuBones>() as u64;

/// One skin vertex (locations 0..=3 of the skin pipelines).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct GpuSkinVertex {
    pub(super) position: [f32; 3],
    pub(super) normal: [f32; 3],
    pub(super) bone: [u32; 4],
    pub(super) weight: [f32; 4],
}

/// The render pass the colour target is composited into (egui's pass): its format, multisampling and
/// depth attachment, which the composite pipeline must match.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CompositeTarget {
    pub format: wgpu::TextureFormat,
    pub msaa_samples: u32,
    pub depth_format: Option<wgpu::TextureFormat>,
}

impl CompositeTarget {
    /// A single-sampled pass without depth, as eframe sets up by default.
    pub fn plain(format: wgpu::TextureFormat) -> CompositeTarget {
        CompositeTarget {
            format,
            msaa_samples: 1,
            depth_format: None,
        }
    }
}

/// The unit meshes' vertices as the vertex buffer holds them.
pub(super) fn gpu_vertices(mesh: &Mesh) -> Vec<GpuVertex> {
    mesh.vertices
        .iter()
        .map(|v| GpuVertex {
            position: v.position.to_array(),
            normal: v.normal.to_array(),
        })
        .collect()
}
