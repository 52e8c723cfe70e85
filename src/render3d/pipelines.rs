//! The renderer's GPU programs: its shaders compiled, the bind group and pipeline layouts, the
//! pipelines of the scene pass (skin, ghost, instanced meshes, ground grid) and of the composite copy,
//! and the unit meshes' buffers. Built once per device and composite pass; it never draws.

use std::borrow::Cow;
use std::ops::Range;

use egui_wgpu::wgpu;
use wgpu::util::DeviceExt as _;

use super::gpu_data::{
    BONES_BYTES, COLOR_FORMAT, CompositeTarget, DEPTH_FORMAT, GLOBALS_BYTES, GpuInstance,
    GpuSkinVertex, GpuVertex, MSAA_SAMPLES, gpu_vertices,
};
use super::mesh::{Mesh, unit_cube, unit_cylinder, unit_sphere};

/// A WGSL shader module.
pub(super) fn shader(device: &wgpu::Device, label: &str, wgsl: &'static str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(wgsl)),
    })
}

/// A bind group layout of one uniform buffer of `bytes` at binding 0.
fn uniform_layout(
    device: &wgpu::Device,
    label: &str,
    visibility: wgpu::ShaderStages,
    bytes: u64,
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: wgpu::BufferSize::new(bytes),
            },
            count: None,
        }],
    })
}

/// A pipeline layout of `groups`.
fn pipeline_layout(
    device: &wgpu::Device,
    label: &str,
    groups: &[Option<&wgpu::BindGroupLayout>],
) -> wgpu::PipelineLayout {
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: groups,
        immediate_size: 0,
    })
}

/// The bind group layouts (globals, the composite's texture, the bones) and the pipeline layouts
/// made of them (instanced scene, skin, composite copy).
pub(super) struct Layouts {
    pub(super) globals: wgpu::BindGroupLayout,
    pub(super) composite: wgpu::BindGroupLayout,
    pub(super) bones: wgpu::BindGroupLayout,
    pub(super) scene: wgpu::PipelineLayout,
    pub(super) skin: wgpu::PipelineLayout,
    pub(super) copy: wgpu::PipelineLayout,
}

impl Layouts {
    pub(super) fn new(device: &wgpu::Device) -> Layouts {
        let globals = uniform_layout(
            device,
            "render3d globals layout",
            wgpu::ShaderStages::VERTEX_FRAGMENT,
            GLOBALS_BYTES,
        );
        let composite = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("render3d composite layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let bones = uniform_layout(
            device,
            "render3d bones layout",
            wgpu::ShaderStages::VERTEX,
            BONES_BYTES,
        );
        let scene = pipeline_layout(device, "render3d scene pipeline layout", &[Some(&globals)]);
        let skin = pipeline_layout(
            device,
            "render3d skin pipeline layout",
            &[Some(&globals), Some(&bones)],
        );
        let copy = pipeline_layout(
            device,
            "render3d composite pipeline layout",
            &[Some(&composite)],
        );
        Layouts {
            globals,
            composite,
            bones,
            scene,
            skin,
            copy,
        }
    }
}

/// The scene's depth test (`write`: the ghost tests against the hand without hiding it).
fn scene_depth(write: bool) -> Option<wgpu::DepthStencilState> {
    Some(wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(wgpu::CompareFunction::Less),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    })
}

/// The scene passes' colour target: opaque.
const SCENE_TARGETS: [Option<wgpu::ColorTargetState>; 1] = [Some(wgpu::ColorTargetState {
    format: COLOR_FORMAT,
    blend: None,
    write_mask: wgpu::ColorWrites::ALL,
})];

/// The scene passes' multisampling.
const SCENE_MS: wgpu::MultisampleState = wgpu::MultisampleState {
    count: MSAA_SAMPLES,
    mask: !0,
    alpha_to_coverage_enabled: false,
};

/// The skinned hand and its translucent ghost (blended, no depth write).
pub(super) fn skin_pipelines(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    let skin_attrs = wgpu::vertex_attr_array![
        0 => Float32x3, 1 => Float32x3, 2 => Uint32x4, 3 => Float32x4
    ];
    let skin_buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<GpuSkinVertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &skin_attrs,
    })];
    let skin = Stages {
        label: "render3d skin pipeline",
        layout,
        module,
        vs: "vs_skin",
        fs: "fs_skin",
        buffers: &skin_buffers,
        depth: scene_depth(true),
        multisample: SCENE_MS,
        targets: &SCENE_TARGETS,
        cull: Some(wgpu::Face::Back),
    };
    let ghost_targets = [Some(wgpu::ColorTargetState {
        format: COLOR_FORMAT,
        blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        write_mask: wgpu::ColorWrites::COLOR,
    })];
    let ghost = Stages {
        label: "render3d ghost pipeline",
        fs: "fs_ghost",
        depth: scene_depth(false),
        targets: &ghost_targets,
        ..skin
    };
    let skin_pipeline = pipeline(device, skin);
    (skin_pipeline, pipeline(device, ghost))
}

/// The instanced unit meshes (sensors, grey segments) and the ground grid.
pub(super) fn instanced_pipelines(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
    let instance_attrs = wgpu::vertex_attr_array![
        2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
        6 => Float32x4, 7 => Float32x4, 8 => Float32x4, 9 => Float32x4
    ];
    let buffers = [
        Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<GpuVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &vertex_attrs,
        }),
        Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<GpuInstance>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &instance_attrs,
        }),
    ];
    let mesh = Stages {
        label: "render3d mesh pipeline",
        layout,
        module,
        vs: "vs_mesh",
        fs: "fs_mesh",
        buffers: &buffers,
        depth: scene_depth(true),
        multisample: SCENE_MS,
        targets: &SCENE_TARGETS,
        cull: None,
    };
    let grid = Stages {
        label: "render3d grid pipeline",
        vs: "vs_grid",
        fs: "fs_grid",
        buffers: &[],
        depth: mesh.depth.clone(),
        ..mesh
    };
    let mesh_pipeline = pipeline(device, mesh);
    (mesh_pipeline, pipeline(device, grid))
}

/// The copy of a view's resolved image into the pass it is composited in.
pub(super) fn composite_pipeline(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    composite: CompositeTarget,
) -> wgpu::RenderPipeline {
    let composite_depth = composite
        .depth_format
        .map(|format| wgpu::DepthStencilState {
            format,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        });
    pipeline(
        device,
        Stages {
            label: "render3d composite pipeline",
            layout,
            module,
            vs: "vs_full",
            fs: if composite.format.is_srgb() {
                "fs_copy_decode"
            } else {
                "fs_copy"
            },
            buffers: &[],
            depth: composite_depth,
            multisample: wgpu::MultisampleState {
                count: composite.msaa_samples.max(1),
                mask: !0,
                alpha_to_coverage_enabled: false,
            },
            targets: &[Some(wgpu::ColorTargetState {
                format: composite.format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
            cull: None,
        },
    )
}

/// The unit cylinder, sphere and cube in one vertex and index buffer, with each one's range.
pub(super) fn unit_meshes(device: &wgpu::Device) -> (wgpu::Buffer, wgpu::Buffer, [Range<u32>; 3]) {
    let mut mesh = Mesh::default();
    let ranges = [
        mesh.append(&unit_cylinder(20)),
        mesh.append(&unit_sphere(20, 12)),
        mesh.append(&unit_cube()),
    ];
    let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("render3d unit meshes"),
        contents: bytemuck::cast_slice(&gpu_vertices(&mesh)),
        usage: wgpu::BufferUsages::VERTEX,
    });
    let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("render3d unit mesh indices"),
        contents: bytemuck::cast_slice(&mesh.indices),
        usage: wgpu::BufferUsages::INDEX,
    });
    (vertices, indices, ranges)
}

/// What differs between the renderer's pipelines: one shader module with a vertex and a fragment
/// entry point, its inputs and its targets.
struct Stages<'a> {
    label: &'a str,
    layout: &'a wgpu::PipelineLayout,
    module: &'a wgpu::ShaderModule,
    vs: &'a str,
    fs: &'a str,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    depth: Option<wgpu::DepthStencilState>,
    multisample: wgpu::MultisampleState,
    targets: &'a [Option<wgpu::ColorTargetState>],
    cull: Option<wgpu::Face>,
}

fn pipeline(device: &wgpu::Device, s: Stages<'_>) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(s.label),
        layout: Some(s.layout),
        vertex: wgpu::VertexState {
            module: s.module,
            entry_point: Some(s.vs),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            buffers: s.buffers,
        },
        primitive: wgpu::PrimitiveState {
            cull_mode: s.cull,
            ..wgpu::PrimitiveState::default()
        },
        depth_stencil: s.depth,
        multisample: s.multisample,
        fragment: Some(wgpu::FragmentState {
            module: s.module,
            entry_point: Some(s.fs),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            targets: s.targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}
