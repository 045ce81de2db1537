//! The wgpu renderer (IO: it owns a GPU device): what the scope camera sees, headless into an
//! offscreen target read back as an image, or drawn onto a window's surface
//! ([`Renderer::draw_to`], `window.rs`). It takes a [`BakedScene`] once (vertex and index
//! buffers in §5.1's one- or two-pass layout, `layout.rs`; textures) and a tip pose per frame
//! (`scope::ScopePose::world_from_tip`); the shading is shaders/scene.wgsl (thesis §4.9 step
//! 3), with each effect the scene does not enable folded away by `override` constants when
//! the pipeline is made, and its texture neither declared (`shaders.rs`) nor bound.
//!
//! Red-out (§4.6): with the effect on, the fragment stage also writes a collision target,
//! black where the wall is nearer the lens than the threshold; the frame reads back either
//! the whole target or, as §5.2 does, only its 2×2 centre, or takes the CPU contact result.
//! Any black pixel (or a CPU contact) turns the whole view red.

pub mod layout;
pub mod shaders;
pub mod sheet;
pub mod tube;
pub mod twin;
#[cfg(feature = "window")]
pub mod window;

use crate::config::Effect;
use crate::scene::BakedScene;
use glam::{DAffine3, DMat4, DVec3};
pub use layout::VertexLayout;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no GPU adapter: {0}. On Debian, `apt-get install mesa-vulkan-drivers libvulkan1` gives \
         lavapipe, a software Vulkan rasteriser (WGPU_BACKEND=vulkan); the daemon keeps serving \
         the haptic path without a renderer"
    )]
    NoAdapter(String),
    #[error("GPU device: {0}")]
    Device(String),
    #[error("target {width}×{height}: {msg}")]
    Target {
        width: u32,
        height: u32,
        msg: String,
    },
    #[error("read-back: {0}")]
    Readback(String),
    #[error("window: {0}")]
    Window(String),
}

/// How red-out is decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RedoutSource {
    /// §4.6: read back the whole collision target.
    WholeBuffer,
    /// §5.2: read back only its 2×2 centre.
    Centre2x2,
    /// The haptic path's contact result (no read-back at all).
    Cpu,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view of the (undistorted) camera.
    pub fov_x_deg: f64,
    pub near_mm: f64,
    pub far_mm: f64,
    /// The light at the tip: brightness at `light_ref_mm`, clamped nearer than `light_near_mm`.
    pub light_intensity: f32,
    pub light_near_mm: f32,
    pub light_ref_mm: f32,
    /// Red-out when the wall is nearer the lens than this.
    pub collision_mm: f32,
    pub redout: RedoutSource,
    /// Barrel distortion: the corners move outward by this fraction of their radius.
    pub distortion_k: f32,
    /// Vignette radius and edge, in half-heights from the centre.
    pub vignette_radius: f32,
    pub vignette_edge: f32,
    /// What the frame shows: the shading, or a value the tests compare with a CPU twin.
    pub debug_view: DebugView,
    /// §5.1: one pass of fat vertices, or the patch borders fat and the rest slim.
    pub layout: VertexLayout,
    /// Draw the visible chunks nearest first (fewer fragments shaded only to be hidden).
    pub front_to_back: bool,
    /// Level of detail: chunks wholly farther than this from the camera are drawn from a
    /// simplified copy (meshoptimizer, chunk borders locked so no cracks open); None: off.
    pub lod_beyond_mm: Option<f32>,
    /// The simplifier's largest allowed move of the surface, mm.
    pub lod_error_mm: f32,
}

/// shaders/scene.wgsl's DEBUG_VIEW: the value written to red instead of the shading.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DebugView {
    #[default]
    Off = 0,
    /// The §4.2.4 blend factor as the rasteriser interpolates it.
    Blend = 1,
    /// The §4.8 Z-line weight (`scene::zline::zline_weight`).
    ZlineWeight = 2,
    /// The light's falloff (`twin::falloff`) over its value at the near clamp.
    Falloff = 3,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 640,
            height: 512,
            fov_x_deg: 120.0,
            near_mm: 0.5,
            far_mm: 250.0,
            light_intensity: 0.85,
            light_near_mm: 3.0,
            light_ref_mm: 11.0,
            collision_mm: 4.5,
            redout: RedoutSource::WholeBuffer,
            distortion_k: 0.35,
            vignette_radius: 0.85,
            vignette_edge: 0.06,
            debug_view: DebugView::Off,
            layout: VertexLayout::OnePass,
            front_to_back: true,
            lod_beyond_mm: None,
            lod_error_mm: 0.25,
        }
    }
}

/// One rendered frame.
pub struct Frame {
    pub image: image::RgbaImage,
    /// The view went red (§4.6).
    pub redout: bool,
    /// Collision pixels found by the read-back (None: not read back).
    pub collision_pixels: Option<u64>,
    /// Wall time of the frame: encode, submit, wait, read back.
    pub ms: f64,
    /// Of which the collision read-back.
    pub collision_ms: f64,
}

/// GPU memory the scene uses, by what it is for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GpuBytes {
    pub vertices: u64,
    pub indices: u64,
    pub textures: Vec<(String, u64)>,
    pub targets: u64,
}

const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const COLLISION_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The red of red-out.
pub const REDOUT_RGBA: [u8; 4] = [176, 16, 12, 255];

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FrameUniform {
    clip_from_world: [[f32; 4]; 4],
    camera: [f32; 4],
    light: [f32; 4],
    ambient: [f32; 4],
    diffuse: [f32; 4],
    specular: [f32; 4],
}

/// What one tissue pipeline draws (§5.1: one part, or the border and the interior).
struct GpuPart {
    pipeline: wgpu::RenderPipeline,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// (first index, index count, box min, box max) of each chunk, relative to `origin`.
    chunks: Vec<Chunk>,
    /// (first index, index count) of each chunk's coarse copy (empty: no level of detail).
    lods: Vec<(u32, u32)>,
}

pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// The tissue's pipelines with their buffers, drawn in order into one depth buffer.
    parts: Vec<GpuPart>,
    bind_group: wgpu::BindGroup,
    uniform: wgpu::Buffer,
    /// Indices in the scene (three a triangle), over all parts.
    pub index_count: u32,
    /// Vertices uploaded, over all parts (§5.1's two passes duplicate those on a border).
    pub vertex_count: usize,
    /// Triangles drawn in the last frame (after culling).
    pub last_drawn_triangles: u64,
    colour: wgpu::Texture,
    collision: Option<wgpu::Texture>,
    depth: wgpu::Texture,
    readback: wgpu::Buffer,
    collision_readback: Option<wgpu::Buffer>,
    pub options: RenderOptions,
    pub adapter: String,
    /// The adapter itself (a window configures its surface with it).
    gpu: wgpu::Adapter,
    pub bytes: GpuBytes,
    redout_enabled: bool,
    /// §4.7, when the scene enables the tube: pipeline, vertex and index buffers.
    tube: Option<(wgpu::RenderPipeline, wgpu::Buffer, wgpu::Buffer)>,
    /// The lens post pass, when the scene enables distortion or vignette: the tissue pass
    /// then draws into `scene_colour`, and the post pass from it into `colour`.
    post: Option<(PostPass, wgpu::Texture)>,
    material: crate::config::Material,
    zline_blend_mm: f32,
    /// World positions are sent relative to this, so f32 keeps its digits.
    origin: DVec3,
}

/// A triangle-list pipeline into the colour (and collision) targets with the shared depth
/// buffer: the tissue's and the tube's.
#[allow(clippy::too_many_arguments)]
fn mesh_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    (label, vs, fs): (&str, &str, &str),
    stride: u64,
    attrs: &[wgpu::VertexAttribute],
    constants: &[(&str, f64)],
    targets: &[Option<wgpu::ColorTargetState>],
) -> wgpu::RenderPipeline {
    let options = wgpu::PipelineCompilationOptions {
        constants,
        zero_initialize_workgroup_memory: false,
    };
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(vs),
            compilation_options: options.clone(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: stride,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: attrs,
            })],
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            // the camera is inside the lumen and inside the tube's loops: no culling
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(fs),
            compilation_options: options,
            targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// shaders/post.wgsl's pass over the whole target, from `source` into one target of `format`:
/// the lens (distortion and vignette as its constants say), or with both off a blit.
/// `uniform`: barrel k, aspect, vignette radius, vignette edge.
fn post_pass(
    device: &wgpu::Device,
    source: &wgpu::Texture,
    uniform: [f32; 4],
    constants: &[(&str, f64)],
    format: wgpu::TextureFormat,
) -> PostPass {
    use wgpu::util::DeviceExt;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("post.wgsl"),
        source: wgpu::ShaderSource::Wgsl(shaders::POST.into()),
    });
    let ubuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("post"),
        contents: bytemuck::cast_slice(&uniform),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("post"),
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("post"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_full"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("fs_post"),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                zero_initialize_workgroup_memory: false,
            },
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    });
    let view = source.create_view(&Default::default());
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("post"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: ubuf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(&sampler),
            },
        ],
    });
    PostPass {
        pipeline,
        bind_group,
    }
}

/// A render pass into one colour target, cleared to `clear`, without depth.
fn colour_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    view: &wgpu::TextureView,
    label: &str,
    clear: wgpu::Color,
) -> wgpu::RenderPass<'e> {
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(clear),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// A full-target pass of post.wgsl, ready to draw ([`post_pass`]).
struct PostPass {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
}

impl PostPass {
    fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// The levels of a mip chain down to 1×1 by 2×2 box filtering (the textures tile, so the
/// box wraps at odd sizes), concatenated level by level: the count and the bytes.
fn mip_chain(w: u32, h: u32, rgba: &[u8]) -> (u32, Vec<u8>) {
    let mut out = rgba.to_vec();
    let (mut cw, mut ch) = (w, h);
    let mut prev = rgba.to_vec();
    let mut levels = 1;
    while cw > 1 || ch > 1 {
        let (nw, nh) = ((cw / 2).max(1), (ch / 2).max(1));
        let mut next = vec![0u8; (nw * nh * 4) as usize];
        for y in 0..nh {
            for x in 0..nw {
                for c in 0..4 {
                    let mut sum = 0u32;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let (sx, sy) = ((x * 2 + dx) % cw, (y * 2 + dy) % ch);
                        sum += prev[((sy * cw + sx) * 4 + c) as usize] as u32;
                    }
                    next[((y * nw + x) * 4 + c) as usize] = ((sum + 2) / 4) as u8;
                }
            }
        }
        out.extend_from_slice(&next);
        prev = next;
        (cw, ch) = (nw, nh);
        levels += 1;
    }
    (levels, out)
}

/// The colour target copied onto a target of another format ([`Renderer::blit_to`]).
pub struct Blit {
    pass: PostPass,
    pub format: wgpu::TextureFormat,
}

fn srgb_to_linear(v: f64) -> f64 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// A culling chunk: first index, index count, box min and max (relative to the origin).
type Chunk = (u32, u32, glam::Vec3, glam::Vec3);

/// Triangles per culling chunk.
const CHUNK: usize = 256;

/// Index list in Morton order of the triangles' centroids, cut into chunks with boxes.
fn chunk_triangles(v: &[[f32; 3]], tris: &[[u32; 3]]) -> (Vec<u32>, Vec<Chunk>) {
    use glam::Vec3;
    let pos = |i: u32| {
        v.get(i as usize)
            .map(|v| Vec3::from(*v))
            .unwrap_or(Vec3::ZERO)
    };
    let cent: Vec<Vec3> = tris
        .iter()
        .map(|t| (pos(t[0]) + pos(t[1]) + pos(t[2])) / 3.0)
        .collect();
    let (lo, hi) = cent.iter().fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(l, h), c| (l.min(*c), h.max(*c)),
    );
    let span = (hi - lo).max(Vec3::splat(1e-6));
    let spread = |x: u32| {
        let mut x = x & 0x3ff;
        x = (x | (x << 16)) & 0x030000ff;
        x = (x | (x << 8)) & 0x0300f00f;
        x = (x | (x << 4)) & 0x030c30c3;
        (x | (x << 2)) & 0x09249249
    };
    let mut order: Vec<(u32, u32)> = cent
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let q = ((*c - lo) / span * 1023.0).clamp(Vec3::ZERO, Vec3::splat(1023.0));
            (
                spread(q.x as u32) | spread(q.y as u32) << 1 | spread(q.z as u32) << 2,
                i as u32,
            )
        })
        .collect();
    order.sort_unstable();
    let mut idx = Vec::with_capacity(tris.len() * 3);
    let mut chunks = Vec::new();
    for c in order.chunks(CHUNK) {
        let start = idx.len() as u32;
        let (mut l, mut h) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for &(_, t) in c {
            for &i in &tris[t as usize] {
                idx.push(i);
                l = l.min(pos(i));
                h = h.max(pos(i));
            }
        }
        chunks.push((start, idx.len() as u32 - start, l, h));
    }
    (idx, chunks)
}

/// A coarse copy of each chunk (meshoptimizer's simplifier to a quarter of its triangles,
/// within `error_mm`, its border locked so that it meets its neighbours without cracks),
/// appended to `idx`; returns each chunk's (first index, index count) in it.
fn lod_chunks(
    positions: &[[f32; 3]],
    idx: &mut Vec<u32>,
    chunks: &[Chunk],
    error_mm: f32,
) -> Vec<(u32, u32)> {
    use meshopt::SimplifyOptions as O;
    let bytes: &[u8] = bytemuck::cast_slice(positions);
    let Ok(adapter) = meshopt::VertexDataAdapter::new(bytes, 12, 0) else {
        return Vec::new();
    };
    let mut out = Vec::with_capacity(chunks.len());
    for &(start, count, _, _) in chunks {
        let src = idx[start as usize..(start + count) as usize].to_vec();
        let target = (src.len() / 4 / 3 * 3).max(3);
        let coarse = meshopt::simplify(
            &src,
            &adapter,
            target,
            error_mm,
            O::LockBorder | O::Sparse | O::ErrorAbsolute,
            None,
        );
        let keep = if coarse.is_empty() { &src } else { &coarse };
        out.push((idx.len() as u32, keep.len() as u32));
        idx.extend_from_slice(keep);
    }
    out
}

/// The six planes (a, b, c, d with a·x + b·y + c·z + d ≥ 0 inside) of a clip matrix with
/// depth 0..1 (Gribb and Hartmann).
fn frustum_planes(m: &glam::Mat4) -> [glam::Vec4; 6] {
    let r = |i: usize| m.row(i);
    [
        r(3) + r(0),
        r(3) - r(0),
        r(3) + r(1),
        r(3) - r(1),
        r(2),
        r(3) - r(2),
    ]
}

/// Is the box wholly outside one of the planes?
fn box_outside(planes: &[glam::Vec4; 6], lo: glam::Vec3, hi: glam::Vec3) -> bool {
    planes.iter().any(|p| {
        let v = glam::Vec3::new(
            if p.x >= 0.0 { hi.x } else { lo.x },
            if p.y >= 0.0 { hi.y } else { lo.y },
            if p.z >= 0.0 { hi.z } else { lo.z },
        );
        p.truncate().dot(v) + p.w < 0.0
    })
}

/// The instance for headless rendering: what `WGPU_BACKEND` and the other `WGPU_*`
/// variables ask for, with Vulkan made without the window-system (WSI) extensions that a
/// renderer with no window has no use for.
///
/// Why: with `VK_KHR_wayland_surface` enabled, Mesa's implicit device-select layer
/// (`VK_LAYER_MESA_device_select`, installed with lavapipe and every Mesa Vulkan driver)
/// calls `wl_display_connect` while listing the GPUs, to find the one driving the Wayland
/// display, and libwayland prints "error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment." twice where that is unset (under systemd, over ssh) although nothing is
/// wrong. Without the WSI extensions the layer does not look for a display. The window
/// (`window.rs`) makes its own instance, with them.
///
/// A Vulkan-only instance would give up wgpu's choice across backends, so where OpenGL is
/// asked for as well and Vulkan has no better adapter than a CPU one, the adapters of both
/// are ranked as `request_adapter` ranks them and the better backend's instance is used. Any
/// failure falls back to the plain instance.
fn headless_instance() -> wgpu::Instance {
    let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if !desc.backends.contains(wgpu::Backends::VULKAN) {
        return wgpu::Instance::new(desc);
    }
    let hal_desc = wgpu::hal::InstanceDescriptor {
        name: "endobridge",
        flags: desc.flags,
        memory_budget_thresholds: desc.memory_budget_thresholds,
        backend_options: desc.backend_options.clone(),
        telemetry: None,
        display: None,
    };
    let no_wsi: Box<wgpu::hal::vulkan::CreateInstanceCallback> = Box::new(|args| {
        const WSI: [&[u8]; 3] = [
            b"VK_KHR_wayland_surface",
            b"VK_KHR_xcb_surface",
            b"VK_KHR_xlib_surface",
        ];
        args.extensions.retain(|e| !WSI.contains(&e.to_bytes()));
    });
    // SAFETY: the callback only leaves out platform surface extensions. wgpu-hal checks its
    // list of enabled extensions before each use of them (`create_surface_from_wayland`,
    // `_xcb`, `_xlib` return an error when they are missing) and uses them nowhere else, and
    // no surface is ever made on this instance. The hal instance is valid and handed over
    // whole to `from_hal`, which owns it from then on.
    let vulkan =
        unsafe { wgpu::hal::vulkan::Instance::init_with_callback(&hal_desc, Some(no_wsi)) }
            .map(|hal| unsafe { wgpu::Instance::from_hal::<wgpu::hal::api::Vulkan>(hal) });
    let Ok(vulkan) = vulkan else {
        return wgpu::Instance::new(desc);
    };
    let others = desc.backends - wgpu::Backends::VULKAN;
    if others.is_empty() {
        return vulkan;
    }
    // request_adapter's ranking (wgpu-core `get_order`); on a tie the first backend, Vulkan
    let preference =
        wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance);
    let rank = |t: wgpu::DeviceType| match (t, preference) {
        (wgpu::DeviceType::DiscreteGpu, wgpu::PowerPreference::LowPower) => 2,
        (wgpu::DeviceType::IntegratedGpu, wgpu::PowerPreference::LowPower) => 1,
        (wgpu::DeviceType::DiscreteGpu, _) => 1,
        (wgpu::DeviceType::IntegratedGpu, _) => 2,
        (wgpu::DeviceType::Other, _) => 3,
        (wgpu::DeviceType::VirtualGpu, _) => 4,
        (wgpu::DeviceType::Cpu, _) => 5,
    };
    let best = |i: &wgpu::Instance, b: wgpu::Backends| {
        pollster::block_on(i.enumerate_adapters(b))
            .iter()
            .map(|a| rank(a.get_info().device_type))
            .min()
    };
    let on_vulkan = best(&vulkan, wgpu::Backends::VULKAN);
    if preference == wgpu::PowerPreference::None && on_vulkan.is_some()
        || on_vulkan.is_some_and(|r| r < 5)
    {
        return vulkan;
    }
    let rest = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: others,
        ..desc
    });
    match (on_vulkan, best(&rest, others)) {
        (Some(v), Some(o)) if o < v => rest,
        (None, Some(_)) => rest,
        _ => vulkan,
    }
}

fn padded_row(width: u32, bytes_per_pixel: u32) -> u32 {
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    (width * bytes_per_pixel).div_ceil(align) * align
}

impl Renderer {
    /// Open a GPU (WGPU_BACKEND and WGPU_ADAPTER_NAME are honoured), upload the scene, and
    /// make the pipeline for the scene's effects.
    pub fn new(scene: &BakedScene, options: RenderOptions) -> Result<Self, RenderError> {
        let instance = headless_instance();
        Self::with_instance(&instance, None, scene, options)
    }

    /// [`Self::new`] on a given instance, with an adapter that can present to `surface`.
    pub fn with_instance(
        instance: &wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
        scene: &BakedScene,
        options: RenderOptions,
    ) -> Result<Self, RenderError> {
        let (w, h) = (options.width, options.height);
        if w == 0 || h == 0 || w > 8192 || h > 8192 {
            return Err(RenderError::Target {
                width: w,
                height: h,
                msg: "each side must be 1 to 8192 pixels".into(),
            });
        }
        let adapter =
            pollster::block_on(
                instance.request_adapter(&wgpu::RequestAdapterOptions {
                    power_preference: wgpu::PowerPreference::from_env()
                        .unwrap_or(wgpu::PowerPreference::HighPerformance),
                    force_fallback_adapter: false,
                    compatible_surface: surface,
                    apply_limit_buckets: false,
                }),
            )
            .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?}, {})", info.name, info.backend, info.driver);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("endobridge"),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;
        let effects = &scene.meta.effects;
        let redout_enabled = effects.has(Effect::Redout);

        use wgpu::util::DeviceExt;
        // positions relative to the scene's centre: f32 keeps its digits far from the origin
        let origin = {
            let (lo, hi) = scene.vertices.iter().fold(
                (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
                |(lo, hi), v| {
                    let p = glam::Vec3::from(v.position).as_dvec3();
                    (lo.min(p), hi.max(p))
                },
            );
            if scene.vertices.is_empty() {
                DVec3::ZERO
            } else {
                (lo + hi) * 0.5
            }
        };
        let mut shifted = scene.vertices.clone();
        for v in &mut shifted {
            v.position = (glam::Vec3::from(v.position).as_dvec3() - origin)
                .as_vec3()
                .to_array();
        }
        // §5.1: the parts to draw, each in Morton order of its triangles' centroids, cut into
        // chunks with bounding boxes: each frame draws only the chunks in the view frustum
        // (most of the tract is behind the camera or beside it)
        let mesh_parts = layout::parts(
            &shifted,
            &scene.triangles,
            &scene.triangle_ring,
            effects.has(Effect::LappedBlending),
            options.layout,
        );
        let mut bytes = GpuBytes::default();
        let mut uploaded_parts = Vec::new();
        let mut index_count = 0u32;
        let mut vertex_count = 0usize;
        for part in &mesh_parts {
            let (mut idx, chunks) = chunk_triangles(&part.positions, &part.triangles);
            let full_indices = idx.len() as u32;
            // a coarser copy of each chunk for the distance (only when asked: off, it costs
            // nothing), appended after the full index list
            let lods = match options.lod_beyond_mm {
                Some(_) => lod_chunks(&part.positions, &mut idx, &chunks, options.lod_error_mm),
                None => Vec::new(),
            };
            let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(if part.fat {
                    "vertices (fat)"
                } else {
                    "vertices (slim)"
                }),
                contents: if part.bytes.is_empty() {
                    &[0u8; 68]
                } else {
                    &part.bytes
                },
                usage: wgpu::BufferUsages::VERTEX,
            });
            let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("indices"),
                contents: if idx.is_empty() {
                    &[0u8; 12]
                } else {
                    bytemuck::cast_slice(&idx)
                },
                usage: wgpu::BufferUsages::INDEX,
            });
            bytes.vertices += vertices.size();
            bytes.indices += indices.size();
            index_count += full_indices;
            vertex_count += part.vertex_count();
            uploaded_parts.push((part.fat, part.stride, vertices, indices, (chunks, lods)));
        }
        let gloss = format!("gloss_{}", scene.meta.material.gloss_map);
        // (binding, texture, sRGB): the oesophagus's tissue always, the others only where the
        // scene enables their effect (shaders::TEXTURE_PIECES); a disabled effect's texture is
        // neither uploaded nor bound, and its shader piece declares none
        let mut wanted: Vec<(u32, &str, bool)> = vec![(2, "tissue_oesophagus", true)];
        for p in &shaders::TEXTURE_PIECES {
            if effects.has(p.effect) {
                wanted.push(match p.effect {
                    Effect::Zline => (p.binding, "tissue_stomach", true),
                    Effect::Mucous => (p.binding, "mucous", true),
                    Effect::NormalMap => (p.binding, "normal_map", false),
                    _ => (p.binding, gloss.as_str(), false),
                });
            }
        }
        let mut views = Vec::new();
        for (binding, name, srgb) in wanted {
            let tex = scene.texture(name).filter(|t| {
                t.width > 0 && t.height > 0 && t.rgba.len() == (t.width * t.height * 4) as usize
            });
            let uploaded = tex.is_some();
            let (tw, th, data) = match tex {
                Some(t) => (t.width, t.height, t.rgba),
                // not baked (a scene with no texture effect at all bakes no tissue texture):
                // one white texel, so the tissue is the material's own colour
                None => (1, 1, vec![255u8; 4]),
            };
            let format = if srgb {
                wgpu::TextureFormat::Rgba8UnormSrgb
            } else {
                wgpu::TextureFormat::Rgba8Unorm
            };
            // a mip chain: distant wall is sampled from a level its size, not aliased
            let (levels, data) = mip_chain(tw, th, &data);
            let t = device.create_texture_with_data(
                &queue,
                &wgpu::TextureDescriptor {
                    label: Some(name),
                    size: wgpu::Extent3d {
                        width: tw,
                        height: th,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: levels,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                },
                wgpu::util::TextureDataOrder::LayerMajor,
                &data,
            );
            if uploaded {
                bytes.textures.push((name.to_string(), data.len() as u64));
            }
            views.push((binding, t.create_view(&Default::default())));
        }
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("tissue"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame"),
            size: std::mem::size_of::<FrameUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let tex_entry = |binding: u32| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ]
            .into_iter()
            .chain(views.iter().map(|(b, _)| tex_entry(*b)))
            .collect::<Vec<_>>(),
        });
        let mut entries = vec![
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::Sampler(&sampler),
            },
        ];
        for (binding, v) in &views {
            entries.push(wgpu::BindGroupEntry {
                binding: *binding,
                resource: wgpu::BindingResource::TextureView(v),
            });
        }
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &layout,
            entries: &entries,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::scene(effects).into()),
        });
        let flag = |e: Effect| if effects.has(e) { 1.0 } else { 0.0 };
        let constants = [
            ("LAPPED", flag(Effect::LappedBlending)),
            ("NORMAL_MAP", flag(Effect::NormalMap)),
            ("GLOSS", flag(Effect::Gloss)),
            ("MUCOUS", flag(Effect::Mucous)),
            ("ZLINE", flag(Effect::Zline)),
            ("DEBUG_VIEW", options.debug_view as u32 as f64),
        ];
        let fat_attrs = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2,
            4 => Float32x2, 5 => Float32, 6 => Float32, 7 => Float32
        ];
        let slim_attrs = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2,
            6 => Float32, 7 => Float32
        ];
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let targets_one = [Some(wgpu::ColorTargetState {
            format: COLOUR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let targets_two = [
            targets_one[0].clone(),
            Some(wgpu::ColorTargetState {
                format: COLLISION_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            }),
        ];
        let targets: &[Option<wgpu::ColorTargetState>] = if redout_enabled {
            &targets_two
        } else {
            &targets_one
        };
        let fs = if redout_enabled {
            "fs_collision"
        } else {
            "fs_main"
        };
        let parts = uploaded_parts
            .into_iter()
            .map(|(fat, stride, vertices, indices, (chunks, lods))| {
                // the slim part has no second UV set: its pipeline folds lapped blending away
                let mut c = constants;
                if !fat {
                    c[0].1 = 0.0;
                }
                let (label, vs, attrs): (_, _, &[wgpu::VertexAttribute]) = if fat {
                    ("tissue (fat vertices)", "vs_main", &fat_attrs)
                } else {
                    ("tissue (slim vertices)", "vs_slim", &slim_attrs)
                };
                let pipeline = mesh_pipeline(
                    &device,
                    &pipeline_layout,
                    &module,
                    (label, vs, fs),
                    stride as u64,
                    attrs,
                    &c,
                    targets,
                );
                GpuPart {
                    pipeline,
                    vertices,
                    indices,
                    chunks,
                    lods,
                }
            })
            .collect();
        let tube = effects.has(Effect::Tube).then(|| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("tube.wgsl"),
                source: wgpu::ShaderSource::Wgsl(shaders::tube().into()),
            });
            let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
            let p = mesh_pipeline(
                &device,
                &pipeline_layout,
                &module,
                (
                    "tube",
                    "vs_tube",
                    if redout_enabled {
                        "fs_tube_collision"
                    } else {
                        "fs_tube"
                    },
                ),
                std::mem::size_of::<tube::TubeVertex>() as u64,
                &attrs,
                &[],
                targets,
            );
            let vb = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("tube vertices"),
                size: (tube::MAX_RINGS * tube::SEGMENTS * std::mem::size_of::<tube::TubeVertex>())
                    as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let ib = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("tube indices"),
                contents: bytemuck::cast_slice(&tube::indices(tube::MAX_RINGS)),
                usage: wgpu::BufferUsages::INDEX,
            });
            (p, vb, ib)
        });
        if let Some((_, vb, ib)) = &tube {
            bytes.textures.push((
                "tube (vertex and index buffers)".into(),
                vb.size() + ib.size(),
            ));
        }
        let target = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let rt = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        // (sampled too: a window blits it to its surface)
        let colour = target(
            "colour",
            COLOUR_FORMAT,
            rt | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let lens = effects.has(Effect::LensDistortion) || effects.has(Effect::Vignette);
        let post = lens.then(|| {
            let scene_colour = target(
                "scene colour",
                COLOUR_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            );
            let o = &options;
            let pass = post_pass(
                &device,
                &scene_colour,
                [
                    o.distortion_k,
                    w as f32 / h as f32,
                    o.vignette_radius,
                    o.vignette_edge,
                ],
                &[
                    ("DISTORT", flag(Effect::LensDistortion)),
                    ("VIGNETTE", flag(Effect::Vignette)),
                ],
                COLOUR_FORMAT,
            );
            (pass, scene_colour)
        });
        let depth = target(
            "depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let collision = redout_enabled.then(|| target("collision", COLLISION_FORMAT, rt));
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("colour read-back"),
            size: padded_row(w, 4) as u64 * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let collision_readback = redout_enabled.then(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("collision read-back"),
                size: padded_row(w, 1) as u64 * h as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        });
        bytes.targets = (w as u64 * h as u64)
            * (4 + 4 + if redout_enabled { 1 } else { 0 } + if lens { 4 } else { 0 })
            + readback.size()
            + collision_readback.as_ref().map(|b| b.size()).unwrap_or(0);
        Ok(Self {
            device,
            queue,
            parts,
            bind_group,
            uniform,
            index_count,
            vertex_count,
            last_drawn_triangles: 0,
            colour,
            collision,
            depth,
            readback,
            collision_readback,
            options,
            adapter: adapter_name,
            gpu: adapter,
            bytes,
            redout_enabled,
            tube,
            post,
            material: scene.meta.material.clone(),
            zline_blend_mm: scene.meta.zline.blend_mm as f32,
            origin,
        })
    }

    /// What [`Self::clip_from_world`] subtracts from world positions first (the scene's centre).
    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// Clip from world for a tip pose: the tip frame is x right, y down, z forward.
    pub fn clip_from_world(&self, world_from_tip: &DAffine3) -> DMat4 {
        let o = &self.options;
        let aspect = o.width as f64 / o.height as f64;
        let fov_y = 2.0 * ((o.fov_x_deg.to_radians() / 2.0).tan() / aspect).atan();
        // left-handed, looking along +Z with +Y up, depth 0..1 (wgpu): flip y from the tip's "down"
        let proj =
            glam::dcamera::lh::proj::directx::perspective(fov_y, aspect, o.near_mm, o.far_mm);
        let flip = DMat4::from_scale(DVec3::new(1.0, -1.0, 1.0));
        let mut local = *world_from_tip;
        local.translation -= self.origin;
        proj * flip * DMat4::from(local.inverse())
    }

    /// A pass that copies the colour target onto another target of `format` (a window's
    /// surface): the lens post pass with both its effects off, scaling to the target's size.
    pub fn blit_to(&self, format: wgpu::TextureFormat) -> Blit {
        let aspect = self.options.width as f32 / self.options.height as f32;
        Blit {
            pass: post_pass(
                &self.device,
                &self.colour,
                [0.0, aspect, 0.0, 0.0],
                &[("DISTORT", 0.0), ("VIGNETTE", 0.0)],
                format,
            ),
            format,
        }
    }

    /// Render one frame for a tip pose onto `target` (a window's surface texture, of the
    /// blit's format) without reading the colour back: the frame is drawn as for
    /// [`Self::render_view`], the collision region read back when red-out needs it, and the
    /// target then either filled with the red of red-out or given the frame by the blit.
    /// Returns whether the view went red and the wall time in ms.
    pub fn draw_to(
        &mut self,
        target: &wgpu::Texture,
        blit: &Blit,
        world_from_tip: &DAffine3,
        tube_curve: Option<&crate::scope::TubeCurve>,
        cpu_contact: bool,
    ) -> Result<(bool, f64), RenderError> {
        let t0 = Instant::now();
        let mut enc = self.encode_frame(world_from_tip, tube_curve);
        self.copy_collision(&mut enc);
        let collision = self.collision_region().is_some();
        if collision {
            // the red-out decision needs the collision pixels before the target is drawn
            self.queue.submit([enc.finish()]);
            enc = self.device.create_command_encoder(&Default::default());
        }
        let (_, redout) = self.read_collision(cpu_contact)?;
        let view = target.create_view(&Default::default());
        {
            let [r, g, b, _] = REDOUT_RGBA.map(|v| srgb_to_linear(v as f64 / 255.0));
            let clear = if redout {
                wgpu::Color { r, g, b, a: 1.0 }
            } else {
                wgpu::Color::BLACK
            };
            let mut pass = colour_pass(&mut enc, &view, "blit", clear);
            if !redout {
                blit.pass.draw(&mut pass);
            }
        }
        self.queue.submit([enc.finish()]);
        Ok((redout, t0.elapsed().as_secs_f64() * 1e3))
    }

    /// An offscreen texture like a window's surface texture (render target, copyable): for
    /// tests and benches of [`Self::draw_to`] without a display.
    pub fn surface_stand_in(
        &self,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> wgpu::Texture {
        self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("surface stand-in"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        })
    }

    /// Fill `target` with black (a window before the first pose). Returns as [`Self::draw_to`].
    pub fn clear(&self, target: &wgpu::Texture) -> Result<(bool, f64), RenderError> {
        let t0 = Instant::now();
        let view = target.create_view(&Default::default());
        let mut enc = self.device.create_command_encoder(&Default::default());
        colour_pass(&mut enc, &view, "black", wgpu::Color::BLACK);
        self.queue.submit([enc.finish()]);
        Ok((false, t0.elapsed().as_secs_f64() * 1e3))
    }

    /// Read a whole texture of 4 bytes a pixel back as RGBA (BGRA formats are swizzled).
    pub fn read_texture(&self, texture: &wgpu::Texture) -> Result<image::RgbaImage, RenderError> {
        let (w, h) = (texture.width(), texture.height());
        let row = padded_row(w, 4);
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("texture read-back"),
            size: row as u64 * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = self.device.create_command_encoder(&Default::default());
        enc.copy_texture_to_buffer(
            texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(h),
                },
            },
            texture.size(),
        );
        self.queue.submit([enc.finish()]);
        let data = self.map(&buffer)?;
        let bgra = matches!(
            texture.format(),
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        );
        let mut image = image::RgbaImage::new(w, h);
        for (y, line) in image.as_mut().chunks_exact_mut(w as usize * 4).enumerate() {
            line.copy_from_slice(&data[y * row as usize..y * row as usize + w as usize * 4]);
            if bgra {
                for p in line.chunks_exact_mut(4) {
                    p.swap(0, 2);
                }
            }
        }
        Ok(image)
    }

    /// Wait until the GPU has finished everything submitted (benches of [`Self::draw_to`]).
    pub fn wait(&self) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| RenderError::Readback(e.to_string()))
    }

    /// The device and queue (a window makes its surface with them).
    pub fn device(&self) -> (&wgpu::Device, &wgpu::Queue) {
        (&self.device, &self.queue)
    }

    /// The adapter the renderer runs on.
    pub fn gpu_adapter(&self) -> &wgpu::Adapter {
        &self.gpu
    }

    fn map(&self, buffer: &wgpu::Buffer) -> Result<Vec<u8>, RenderError> {
        let (tx, rx) = std::sync::mpsc::channel();
        buffer.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let data = buffer
            .get_mapped_range(..)
            .map_err(|e| RenderError::Readback(format!("{e:?}")))?
            .to_vec();
        buffer.unmap();
        Ok(data)
    }

    /// Render one frame for a tip pose; `cpu_contact` is the haptic path's contact flag (used
    /// when red-out is driven by the CPU).
    pub fn render(
        &mut self,
        world_from_tip: &DAffine3,
        cpu_contact: bool,
    ) -> Result<Frame, RenderError> {
        self.render_view(world_from_tip, None, cpu_contact)
    }

    /// The frame's passes (tissue, tube, lens) into the colour target, in a new encoder.
    fn encode_frame(
        &mut self,
        world_from_tip: &DAffine3,
        tube_curve: Option<&crate::scope::TubeCurve>,
    ) -> wgpu::CommandEncoder {
        let mut tube_rings = 0;
        if let (Some((_, vb, _)), Some(curve)) = (&self.tube, tube_curve) {
            let v = tube::sweep(curve, self.origin, 8.0);
            tube_rings = v.len() / tube::SEGMENTS;
            if tube_rings >= 2 {
                self.queue.write_buffer(vb, 0, bytemuck::cast_slice(&v));
            }
        }
        let o = self.options;
        let m = &self.material;
        let cam = world_from_tip.translation - self.origin;
        let clip_from_world = self.clip_from_world(world_from_tip).as_mat4();
        let u = FrameUniform {
            clip_from_world: clip_from_world.to_cols_array_2d(),
            camera: [cam.x as f32, cam.y as f32, cam.z as f32, o.collision_mm],
            light: [
                o.light_intensity,
                o.light_near_mm,
                o.light_ref_mm,
                self.zline_blend_mm,
            ],
            ambient: [m.ambient[0], m.ambient[1], m.ambient[2], 0.0],
            diffuse: [m.diffuse[0], m.diffuse[1], m.diffuse[2], 0.0],
            specular: [m.specular[0], m.specular[1], m.specular[2], m.shininess],
        };
        self.queue
            .write_buffer(&self.uniform, 0, bytemuck::bytes_of(&u));
        let colour_view = match &self.post {
            Some((_, scene_colour)) => scene_colour.create_view(&Default::default()),
            None => self.colour.create_view(&Default::default()),
        };
        let depth_view = self.depth.create_view(&Default::default());
        let collision_view = self
            .collision
            .as_ref()
            .map(|t| t.create_view(&Default::default()));
        let mut enc = self.device.create_command_encoder(&Default::default());
        {
            let mut atts = vec![Some(wgpu::RenderPassColorAttachment {
                view: &colour_view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: wgpu::StoreOp::Store,
                },
            })];
            if let Some(v) = &collision_view {
                atts.push(Some(wgpu::RenderPassColorAttachment {
                    view: v,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::WHITE),
                        store: wgpu::StoreOp::Store,
                    },
                }));
            }
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("tissue"),
                color_attachments: &atts,
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            // frustum culling by chunk, consecutive visible chunks drawn as one range; the
            // parts (§5.1's two passes) share the depth buffer
            let planes = frustum_planes(&clip_from_world);
            let cam_f = cam.as_vec3();
            let mut drawn = 0u64;
            for part in &self.parts {
                pass.set_pipeline(&part.pipeline);
                pass.set_vertex_buffer(0, part.vertices.slice(..));
                pass.set_index_buffer(part.indices.slice(..), wgpu::IndexFormat::Uint32);
                // the visible chunks, nearest first when asked: the early depth test then
                // rejects what lies behind the near wall before it is shaded
                let lod2 = self.options.lod_beyond_mm.map(|d| d * d);
                let mut visible: Vec<(f32, u32, u32)> = part
                    .chunks
                    .iter()
                    .enumerate()
                    .filter(|(_, (_, _, lo, hi))| !box_outside(&planes, *lo, *hi))
                    .map(|(k, &(start, count, lo, hi))| {
                        let d = (cam_f - cam_f.clamp(lo, hi)).length_squared();
                        // a chunk wholly beyond the distance is drawn from its coarse copy
                        let (start, count) = match (lod2, part.lods.get(k)) {
                            (Some(l), Some(&coarse)) if d > l => coarse,
                            _ => (start, count),
                        };
                        (
                            if self.options.front_to_back { d } else { 0.0 },
                            start,
                            count,
                        )
                    })
                    .collect();
                if self.options.front_to_back {
                    visible.sort_by(|a, b| a.0.total_cmp(&b.0));
                }
                // consecutive ranges drawn as one
                let mut run: Option<(u32, u32)> = None;
                for &(_, start, count) in &visible {
                    drawn += count as u64 / 3;
                    run = match run {
                        Some((a, b)) if b == start => Some((a, start + count)),
                        Some((a, b)) => {
                            pass.draw_indexed(a..b, 0, 0..1);
                            Some((start, start + count))
                        }
                        None => Some((start, start + count)),
                    };
                }
                if let Some((a, b)) = run {
                    pass.draw_indexed(a..b, 0, 0..1);
                }
            }
            self.last_drawn_triangles = drawn;
            if let Some((p, vb, ib)) = &self.tube
                && tube_rings >= 2
            {
                pass.set_pipeline(p);
                pass.set_vertex_buffer(0, vb.slice(..));
                pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..tube::index_count(tube_rings), 0, 0..1);
            }
        }
        if let Some((post, _)) = &self.post {
            let out = self.colour.create_view(&Default::default());
            let mut pass = colour_pass(&mut enc, &out, "lens", wgpu::Color::BLACK);
            post.draw(&mut pass);
        }
        enc
    }

    /// §4.6 whole buffer, or §5.2's 2×2 centre: the collision target's region read back (x, y,
    /// width, height), or None when red-out is off or comes from the CPU.
    fn collision_region(&self) -> Option<(u32, u32, u32, u32)> {
        let o = &self.options;
        let (w, h) = (o.width, o.height);
        (self.redout_enabled && o.redout != RedoutSource::Cpu).then(|| match o.redout {
            RedoutSource::Centre2x2 => {
                let (cw, ch) = (w.min(2), h.min(2));
                ((w - cw) / 2, (h - ch) / 2, cw, ch)
            }
            _ => (0, 0, w, h),
        })
    }

    fn copy_collision(&self, enc: &mut wgpu::CommandEncoder) {
        if let (Some((cx, cy, cw, ch)), Some(t), Some(b)) = (
            self.collision_region(),
            &self.collision,
            &self.collision_readback,
        ) {
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: t,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: cx, y: cy, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: b,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded_row(cw, 1)),
                        rows_per_image: Some(ch),
                    },
                },
                wgpu::Extent3d {
                    width: cw,
                    height: ch,
                    depth_or_array_layers: 1,
                },
            );
        }
    }

    /// After the submit: the collision pixels read back (None: not read back), and whether
    /// the view goes red.
    fn read_collision(&self, cpu_contact: bool) -> Result<(Option<u64>, bool), RenderError> {
        let pixels = match (self.collision_region(), &self.collision_readback) {
            (Some((_, _, cw, ch)), Some(b)) => {
                let data = self.map(b)?;
                let prow = padded_row(cw, 1) as usize;
                let mut n = 0u64;
                for y in 0..ch as usize {
                    n += data[y * prow..y * prow + cw as usize]
                        .iter()
                        .filter(|v| **v < 128)
                        .count() as u64;
                }
                Some(n)
            }
            _ => None,
        };
        let redout = self.redout_enabled
            && match self.options.redout {
                RedoutSource::Cpu => cpu_contact,
                _ => pixels.unwrap_or(0) > 0,
            };
        Ok((pixels, redout))
    }

    /// [`Self::render`] with the scope's tube (§4.7) drawn where the scene enables it.
    pub fn render_view(
        &mut self,
        world_from_tip: &DAffine3,
        tube_curve: Option<&crate::scope::TubeCurve>,
        cpu_contact: bool,
    ) -> Result<Frame, RenderError> {
        let t0 = Instant::now();
        let mut enc = self.encode_frame(world_from_tip, tube_curve);
        let o = self.options;
        let (w, h) = (o.width, o.height);
        let row = padded_row(w, 4);
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.colour,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        self.copy_collision(&mut enc);
        self.queue.submit([enc.finish()]);
        let tc = Instant::now();
        let read_collision = self.collision_region().is_some();
        let (collision_pixels, redout) = self.read_collision(cpu_contact)?;
        let collision_ms = if read_collision {
            tc.elapsed().as_secs_f64() * 1e3
        } else {
            0.0
        };
        let data = self.map(&self.readback)?;
        let mut image = image::RgbaImage::new(w, h);
        for y in 0..h as usize {
            let src = &data[y * row as usize..y * row as usize + w as usize * 4];
            image.as_mut()[y * w as usize * 4..(y + 1) * w as usize * 4].copy_from_slice(src);
        }
        if redout {
            // §4.6: "make the screen red"
            for p in image.pixels_mut() {
                *p = image::Rgba(REDOUT_RGBA);
            }
        }
        Ok(Frame {
            image,
            redout,
            collision_pixels,
            ms: t0.elapsed().as_secs_f64() * 1e3,
            collision_ms,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Mat4, Vec3};

    #[test]
    fn frustum_culling_keeps_what_is_ahead_and_drops_what_is_behind() {
        // looking along +Z from the origin, 90° wide, depth 0..1 from 1 to 100
        let m = glam::camera::lh::proj::directx::perspective(
            std::f32::consts::FRAC_PI_2,
            1.0,
            1.0,
            100.0,
        );
        let p = frustum_planes(&m);
        let unit = |c: Vec3| (c - Vec3::splat(0.5), c + Vec3::splat(0.5));
        let (lo, hi) = unit(Vec3::new(0.0, 0.0, 10.0));
        assert!(!box_outside(&p, lo, hi), "ahead");
        let (lo, hi) = unit(Vec3::new(0.0, 0.0, -10.0));
        assert!(box_outside(&p, lo, hi), "behind");
        let (lo, hi) = unit(Vec3::new(50.0, 0.0, 10.0));
        assert!(box_outside(&p, lo, hi), "far to the side");
        let (lo, hi) = unit(Vec3::new(0.0, 0.0, 200.0));
        assert!(box_outside(&p, lo, hi), "beyond the far plane");
        // a box around the camera is kept
        assert!(!box_outside(&p, Vec3::splat(-5.0), Vec3::splat(5.0)));
        let _ = Mat4::IDENTITY;
    }

    #[test]
    fn a_mip_chain_halves_down_to_one_texel_and_averages() {
        let (levels, data) = mip_chain(4, 2, &[10u8; 4 * 2 * 4]);
        assert_eq!(levels, 3); // 4×2, 2×1, 1×1
        assert_eq!(data.len(), (8 + 2 + 1) * 4);
        assert!(data.iter().all(|v| *v == 10));
        let checker: Vec<u8> = (0..4)
            .flat_map(|i| [if i % 3 == 0 { 0 } else { 200 }; 4])
            .collect();
        let (l, d) = mip_chain(2, 2, &checker);
        assert_eq!((l, &d[16..20]), (2, &[100u8, 100, 100, 100][..]));
        assert_eq!(mip_chain(1, 1, &[1, 2, 3, 4]), (1, vec![1, 2, 3, 4]));
    }

    /// Edges used by one triangle only: a chunk's border.
    fn border_edges(tris: &[u32]) -> Vec<(u32, u32)> {
        let mut count = std::collections::HashMap::new();
        for t in tris.chunks(3) {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        let mut e: Vec<_> = count
            .into_iter()
            .filter(|(_, n)| *n == 1)
            .map(|(e, _)| e)
            .collect();
        e.sort();
        e
    }

    #[test]
    fn level_of_detail_keeps_every_chunk_border_so_no_crack_opens() {
        // a gently curved 60×60 grid, cut into chunks
        let n = 60u32;
        let pos: Vec<[f32; 3]> = (0..n * n)
            .map(|k| {
                let (x, y) = ((k % n) as f32, (k / n) as f32);
                [x, y, 0.02 * (x * 0.3).sin() * (y * 0.2).cos()]
            })
            .collect();
        let mut tris = Vec::new();
        for y in 0..n - 1 {
            for x in 0..n - 1 {
                let k = y * n + x;
                tris.push([k, k + 1, k + n]);
                tris.push([k + 1, k + n + 1, k + n]);
            }
        }
        let (mut idx, chunks) = chunk_triangles(&pos, &tris);
        let full = idx.len();
        let lods = lod_chunks(&pos, &mut idx, &chunks, 0.25);
        assert_eq!(lods.len(), chunks.len());
        let mut fewer = 0;
        for (&(start, count, _, _), &(ls, lc)) in chunks.iter().zip(&lods) {
            assert!(ls as usize >= full && lc <= count && lc % 3 == 0 && lc > 0);
            let src = &idx[start as usize..(start + count) as usize];
            let coarse = &idx[ls as usize..(ls + lc) as usize];
            assert!(coarse.iter().all(|i| (*i as usize) < pos.len()));
            // the border of the coarse copy is the border of the chunk: the neighbours
            // (coarse or not) meet it without a gap
            assert_eq!(border_edges(src), border_edges(coarse));
            fewer += (lc < count) as usize;
        }
        assert!(
            fewer * 2 > chunks.len(),
            "most chunks simplified: {fewer} of {}",
            chunks.len()
        );
    }

    #[test]
    fn chunks_cover_every_triangle_once() {
        let v: Vec<[f32; 3]> = (0..3000)
            .map(|i| [i as f32, (i * 7 % 13) as f32, 0.0])
            .collect();
        let tris: Vec<[u32; 3]> = (0..2998u32).map(|i| [i, i + 1, i + 2]).collect();
        let (idx, chunks) = chunk_triangles(&v, &tris);
        assert_eq!(idx.len(), tris.len() * 3);
        assert_eq!(
            chunks.iter().map(|c| c.1 as usize).sum::<usize>(),
            idx.len()
        );
        let mut seen: Vec<[u32; 3]> = idx.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        seen.sort();
        let mut want = tris.clone();
        want.sort();
        assert_eq!(seen, want);
    }
}
