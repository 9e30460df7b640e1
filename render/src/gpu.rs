//! The wgpu side: a headless Vulkan device, two pipelines (opaque, then
//! translucent with blending and no depth writes), a multisampled colour
//! target resolved into a texture that is copied to a buffer and read back.

use std::future::Future;
use std::pin::pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Wake, Waker};

use crate::{Image, RenderError, Result};

/// Floats per vertex: position, normal, rgba, pattern, padding.
pub const VERTEX_FLOATS: usize = 12;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Samples per pixel when the adapter supports them for both targets.
const MSAA: u32 = 4;

/// The shader's uniform block (WGSL `Globals`).
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct Globals {
    /// Column-major view-projection.
    pub view_proj: [f32; 16],
    pub light_dir: [f32; 4],
    pub eye: [f32; 4],
    pub shading: [f32; 4],
    pub sky: [f32; 4],
}

impl Globals {
    fn bytes(&self) -> Vec<u8> {
        [&self.view_proj[..], &self.light_dir, &self.eye, &self.shading, &self.sky].concat().iter().flat_map(|v| v.to_le_bytes()).collect()
    }
}

const GLOBALS_BYTES: u64 = 4 * (16 + 4 * 4);

/// Wakes the thread that waits in [`block_on`].
struct ThreadWaker(std::thread::Thread);

impl Wake for ThreadWaker {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }
}

/// Runs a future to completion on this thread (wgpu's native futures are
/// ready at once or after a device poll; no async runtime is needed).
fn block_on<F: Future>(f: F) -> F::Output {
    let mut f = pin!(f);
    let waker = Waker::from(Arc::new(ThreadWaker(std::thread::current())));
    let mut cx = Context::from_waker(&waker);
    loop {
        if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
            return v;
        }
        std::thread::park();
    }
}

pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    opaque: wgpu::RenderPipeline,
    blend: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    msaa_view: Option<wgpu::TextureView>,
    resolved: wgpu::Texture,
    resolved_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    vertices: Option<wgpu::Buffer>,
    index_buf: Option<wgpu::Buffer>,
    width: u32,
    height: u32,
    padded_row: u32,
    /// Errors the device reported outside a call's own checks (validation,
    /// out of memory): they fail the render that follows.
    errors: Arc<Mutex<Vec<String>>>,
    pub adapter: String,
}

impl Gpu {
    pub fn new(width: u32, height: u32) -> Result<Gpu> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::VULKAN,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapter = block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let name = format!("{} ({:?}, {} {})", info.name, info.device_type, info.driver, info.driver_info);
        let limit = adapter.limits().max_texture_dimension_2d;
        if width > limit || height > limit {
            return Err(RenderError::Invalid(format!("{width}x{height}: the device {name} renders at most {limit} pixels a side")));
        }
        let (device, queue) = block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("mxt-render"),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(format!("{name}: {e}")))?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let samples =
            if [COLOR_FORMAT, DEPTH_FORMAT].iter().all(|f| adapter.get_texture_format_features(*f).flags.sample_count_supported(MSAA)) {
                MSAA
            } else {
                1
            };

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mxt-render shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(GLOBALS_BYTES),
                },
                count: None,
            }],
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: GLOBALS_BYTES,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: globals.as_entire_binding() }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mxt-render"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32];
        let pipeline = |blend: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(if blend { "translucent" } else { "opaque" }),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[wgpu::VertexBufferLayout {
                        array_stride: (VERTEX_FLOATS * 4) as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attributes,
                    }],
                },
                // No culling: every shape is closed, and the ground is seen from both sides.
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(!blend),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState { count: samples, ..Default::default() },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: blend.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let (opaque, blend) = (pipeline(false), pipeline(true));

        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let texture = |label, format, sample_count, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let resolved = texture("colour", COLOR_FORMAT, 1, attach | wgpu::TextureUsages::COPY_SRC);
        let resolved_view = resolved.create_view(&Default::default());
        let msaa_view =
            (samples > 1).then(|| texture("colour (multisampled)", COLOR_FORMAT, samples, attach).create_view(&Default::default()));
        let depth_view = texture("depth", DEPTH_FORMAT, samples, attach).create_view(&Default::default());
        let padded_row = (4 * width).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let gpu = Gpu {
            device,
            queue,
            opaque,
            blend,
            globals,
            bind_group,
            msaa_view,
            resolved,
            resolved_view,
            depth_view,
            readback,
            vertices: None,
            index_buf: None,
            width,
            height,
            padded_row,
            errors,
            adapter: name,
        };
        gpu.check()?;
        Ok(gpu)
    }

    /// Fails with the errors the device reported since the last check.
    fn check(&self) -> Result<()> {
        let mut errors = self.errors.lock().map_err(|_| RenderError::Device("error log poisoned".into()))?;
        if errors.is_empty() {
            return Ok(());
        }
        let all = errors.drain(..).collect::<Vec<_>>().join("; ");
        Err(RenderError::Device(format!("{}: {all}", self.adapter)))
    }

    /// A buffer of `usage` holding at least `bytes`, reused while large enough.
    fn ensure(device: &wgpu::Device, slot: &mut Option<wgpu::Buffer>, bytes: u64, usage: wgpu::BufferUsages, label: &str) {
        if slot.as_ref().is_none_or(|b| b.size() < bytes) {
            // Grow by half again, so a slowly growing scene does not reallocate every frame.
            let size = (bytes + bytes / 2).max(1024).next_multiple_of(wgpu::COPY_BUFFER_ALIGNMENT);
            *slot = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
    }

    /// Draws `indices[..opaque]` opaque, the rest translucent, and reads the image back.
    pub fn draw(&mut self, verts: &[f32], indices: &[u32], opaque: u32, globals: &Globals) -> Result<Image> {
        let vbytes: Vec<u8> = verts.iter().flat_map(|v| v.to_le_bytes()).collect();
        let ibytes: Vec<u8> = indices.iter().flat_map(|v| v.to_le_bytes()).collect();
        if !indices.is_empty() {
            Self::ensure(&self.device, &mut self.vertices, vbytes.len() as u64, wgpu::BufferUsages::VERTEX, "vertices");
            Self::ensure(&self.device, &mut self.index_buf, ibytes.len() as u64, wgpu::BufferUsages::INDEX, "indices");
        }
        self.queue.write_buffer(&self.globals, 0, &globals.bytes());
        if let (Some(v), Some(i)) = (&self.vertices, &self.index_buf) {
            if !indices.is_empty() {
                self.queue.write_buffer(v, 0, &vbytes);
                self.queue.write_buffer(i, 0, &ibytes);
            }
        }
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let sky = globals.sky;
            let (view, resolve_target) = match &self.msaa_view {
                Some(m) => (m, Some(&self.resolved_view)),
                None => (&self.resolved_view, None),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("frame"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r: sky[0].into(), g: sky[1].into(), b: sky[2].into(), a: 1.0 }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if let (Some(v), Some(i)) = (&self.vertices, &self.index_buf) {
                if !indices.is_empty() {
                    pass.set_bind_group(0, &self.bind_group, &[]);
                    pass.set_vertex_buffer(0, v.slice(..));
                    pass.set_index_buffer(i.slice(..), wgpu::IndexFormat::Uint32);
                    let total = indices.len() as u32;
                    if opaque > 0 {
                        pass.set_pipeline(&self.opaque);
                        pass.draw_indexed(0..opaque, 0, 0..1);
                    }
                    if total > opaque {
                        pass.set_pipeline(&self.blend);
                        pass.draw_indexed(opaque..total, 0, 0..1);
                    }
                }
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.resolved,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row), rows_per_image: Some(self.height) },
            },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
        let submission = self.queue.submit([encoder.finish()]);
        let mapped = Arc::new(Mutex::new(None));
        let slot = mapped.clone();
        self.readback.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            if let Ok(mut s) = slot.lock() {
                *s = Some(r);
            }
        });
        self.device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: None })
            .map_err(|e| RenderError::Device(format!("{}: {e}", self.adapter)))?;
        self.check()?;
        match mapped.lock().ok().and_then(|mut s| s.take()) {
            Some(Ok(())) => {}
            Some(Err(e)) => return Err(RenderError::Device(format!("{}: reading the frame back: {e}", self.adapter))),
            None => return Err(RenderError::Device(format!("{}: the frame was not read back", self.adapter))),
        }
        let row = 4 * self.width as usize;
        let mut rgb = Vec::with_capacity(3 * (self.width * self.height) as usize);
        {
            let data = self.readback.slice(..).get_mapped_range();
            for y in 0..self.height as usize {
                let start = y * self.padded_row as usize;
                for px in data[start..start + row].chunks_exact(4) {
                    rgb.extend_from_slice(&px[..3]);
                }
            }
        }
        self.readback.unmap();
        Ok(Image { width: self.width, height: self.height, rgb })
    }
}
