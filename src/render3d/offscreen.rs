//! Rendering without a window: own wgpu instance, adapter and device, then a read-back of the pixels.

use std::time::Duration;

use egui_wgpu::wgpu;

use super::gpu_data::COLOR_FORMAT;
use super::{Camera, HandRenderer, HandScene};

/// Longest wait for the GPU (lavapipe is slow but never this slow for one frame).
const WAIT: Duration = Duration::from_secs(30);

/// Why an offscreen render failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no graphics adapter available ({0}); install Mesa's lavapipe (mesa-vulkan-drivers) for CPU rendering"
    )]
    NoAdapter(String),
    #[error("the graphics device could not be opened: {0}")]
    RequestDevice(#[from] wgpu::RequestDeviceError),
    #[error("image size {width}x{height} is not renderable (1..={max} pixels per side)")]
    InvalidSize { width: u32, height: u32, max: u32 },
    #[error("reading the rendered image back failed: {0}")]
    Readback(String),
}

/// The adapter for offscreen work: a CPU (lavapipe) Vulkan adapter if there is one, else whatever
/// wgpu offers first on any backend.
fn pick_adapter() -> Result<wgpu::Adapter, RenderError> {
    let vulkan = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapters = pollster::block_on(vulkan.enumerate_adapters(wgpu::Backends::VULKAN));
    if let Some(cpu) = adapters
        .into_iter()
        .find(|a| a.get_info().device_type == wgpu::DeviceType::Cpu)
    {
        return Ok(cpu);
    }
    let any = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    pollster::block_on(any.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::LowPower,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    }))
    .map_err(|e| RenderError::NoAdapter(e.to_string()))
}

/// Renders `scene` seen by `camera` into a `width` × `height` image and returns it as tightly packed
/// RGBA8 rows, top row first: sRGB-encoded colours on an opaque background, ready to save as PNG.
pub fn render_offscreen(
    scene: &HandScene,
    camera: &Camera,
    width: u32,
    height: u32,
) -> Result<Vec<u8>, RenderError> {
    let adapter = pick_adapter()?;
    let max = adapter.limits().max_texture_dimension_2d;
    if width == 0 || height == 0 || width > max || height > max {
        return Err(RenderError::InvalidSize { width, height, max });
    }
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("render3d offscreen"),
        required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))?;
    let mut renderer = HandRenderer::new(&device, COLOR_FORMAT);
    let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("render3d offscreen"),
    });
    renderer.render(
        &device,
        &queue,
        &mut encoder,
        scene,
        camera,
        [width, height],
    );
    let texture = renderer
        .color_texture()
        .ok_or_else(|| RenderError::Readback("nothing was rendered".to_owned()))?;

    let unpadded = width as usize * 4;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as usize;
    let padded = unpadded.div_ceil(align) * align;
    let buffer = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("render3d readback"),
        size: (padded * height as usize) as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    encoder.copy_texture_to_buffer(
        texture.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded as u32),
                rows_per_image: None,
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
    let submitted = queue.submit(std::iter::once(encoder.finish()));
    let (tx, rx) = std::sync::mpsc::channel();
    buffer
        .slice(..)
        .map_async(wgpu::MapMode::Read, move |r| drop(tx.send(r)));
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(submitted),
            timeout: Some(WAIT),
        })
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    rx.recv_timeout(WAIT)
        .map_err(|e| RenderError::Readback(e.to_string()))?
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    let mapped = buffer
        .slice(..)
        .get_mapped_range()
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    let mut out = Vec::with_capacity(unpadded * height as usize);
    for row in mapped.chunks_exact(padded) {
        out.extend_from_slice(&row[..unpadded]);
    }
    drop(mapped);
    buffer.unmap();
    Ok(out)
}
