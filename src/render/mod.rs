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

#[cfg(test)]
mod any_mesh_tests;
mod culling;
pub mod exposure;
mod frame;
pub mod idbuffer;
mod instance;
pub mod layout;
pub mod pacing;
mod pipelines;
mod redout;
pub mod shaders;
pub mod sheet;
mod targets;
pub mod tube;
pub mod twin;
mod uploads;
#[cfg(feature = "window")]
pub mod window;

use crate::scene::BakedScene;
use crate::scene::file::Effect;
use glam::{DAffine3, DMat4, DVec3};
pub use layout::VertexLayout;
pub use pipelines::Blit;
use pipelines::{PostPass, colour_pass, post_pass};
pub use redout::lens_through_wall;
use std::time::Instant;
use twin::srgb_to_linear;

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
    /// The draw distance; None (the default): none, the light's falloff fades the far wall.
    pub far_mm: Option<f64>,
    /// The light at the tip: brightness at `light_ref_mm`, clamped nearer than `light_near_mm`.
    pub light_intensity: f32,
    pub light_near_mm: f32,
    pub light_ref_mm: f32,
    /// The exposure's gain when the scene has no automatic exposure.
    pub exposure_gain: f32,
    /// Automatic exposure: the centre-weighted median of the video signal it aims at (0 to 1,
    /// gamma-encoded, after the tone curve) and its time constant.
    pub exposure_key: f32,
    pub exposure_tau_s: f32,
    /// Red-out when the wall is nearer the lens than this.
    pub collision_mm: f32,
    pub redout: RedoutSource,
    /// Barrel distortion: the corners move outward by this fraction of their radius.
    pub distortion_k: f32,
    /// The video processor (issue 21): the sensor noise's standard deviation (of the
    /// gamma-encoded signal, 0 to 1), the sharpening's amount, and the lens's colour fringe at
    /// the rim, pixels of the output.
    pub noise_sigma: f32,
    pub sharpen: f32,
    pub chroma_px: f32,
    /// Vignette radius and edge, in half-heights from the centre.
    pub vignette_radius: f32,
    pub vignette_edge: f32,
    /// The field's shape: the octagon of a real video processor's mask (issue 21; its
    /// half-height `vignette_radius`, `twin::field_radius`), or a circle.
    pub octagon: bool,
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
    /// Draw only the chunks the bake found potentially visible from the camera's cell along
    /// the centre line (`scene::visibility`); off: every chunk in the frustum.
    pub visibility: bool,
    /// With the Z-line, draw the triangles wholly on one side of its band with a pipeline
    /// that fetches only that side's tissue (`layout::Region`), and with mucous those the film
    /// cannot cover with one that fetches no film (`layout::Split`); off: every fragment
    /// weighs both tissues and the film.
    pub tissue_parts: bool,
    /// Draw the depth alone first, then shade only the nearest fragment of each pixel (its
    /// test Equal): no fragment is shaded to be hidden, for the price of a second vertex pass
    /// (docs/PERFORMANCE.md measures it: on lavapipe it does not win).
    pub depth_prepass: bool,
    /// Dynamic resolution (issue 23 §2): the tissue pass may draw at a fraction of this size
    /// ([`Renderer::set_render_scale`]), which the lens pass scales up to it. A scene without
    /// the lens then gets the lens pass with its effects off, as a scaler; off (the default),
    /// nothing of it runs.
    pub scalable: bool,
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
    /// The lighting of white tissue on its smooth normal, red channel: `twin::falloff`,
    /// `twin::wet_specular` and `twin::expose` together.
    Lighting = 4,
    /// The bumped normal (the normal map in the baked tangent frame) against the direction
    /// to the lens: N·L.
    BumpedNormal = 5,
    /// The gloss map's value.
    Gloss = 6,
    /// The shading normal as the frame uses it (the maps of both UV sets blended) against the
    /// direction to the lens: what must not jump at a patch border.
    ShadingNormal = 7,
}

impl RenderOptions {
    /// The defaults at `width`×`height`.
    pub fn sized(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            ..Default::default()
        }
    }
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 640,
            height: 512,
            fov_x_deg: 120.0,
            near_mm: 0.5,
            far_mm: None,
            light_intensity: 0.85,
            light_near_mm: 3.0,
            light_ref_mm: 11.0,
            exposure_gain: 1.0,
            exposure_key: 0.45,
            exposure_tau_s: 0.25,
            collision_mm: 4.5,
            redout: RedoutSource::WholeBuffer,
            distortion_k: 0.35,
            noise_sigma: 0.012,
            sharpen: 0.6,
            chroma_px: 1.5,
            // the octagon inside what the barrel distortion's source covers (k 0.35 at 5:4:
            // the corner of its flat top, R × 1.18 - (1.75 - 1) R across, maps inside while
            // R (1 + 0.2134 R²) ≤ 1)
            vignette_radius: 0.86,
            vignette_edge: 0.012,
            octagon: true,
            debug_view: DebugView::Off,
            layout: VertexLayout::TwoPass,
            front_to_back: true,
            lod_beyond_mm: None,
            lod_error_mm: 0.25,
            visibility: true,
            tissue_parts: true,
            depth_prepass: false,
            scalable: false,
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
    /// The size the tissue pass drew at (the output's, unless dynamic resolution scaled it).
    pub internal: (u32, u32),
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
    /// rgb ambient, a the exposure's gain
    ambient: [f32; 4],
    /// rgb diffuse, a the wet sheen's strength
    diffuse: [f32; 4],
    specular: [f32; 4],
    /// x the sheen's shininess, y the mucous opacity, w the session's time
    wet: [f32; 4],
    /// The moving wall (`case::Shape::uniform`).
    shape: [f32; 4],
    ring: [f32; 4],
    /// The gastric lake: the way up, and 1 in w when the lens is under its surface.
    lake: [f32; 4],
}

/// What one tissue pipeline draws (§5.1: one part, or the border and the interior).
struct GpuPart {
    pipeline: wgpu::RenderPipeline,
    vertices: wgpu::Buffer,
    /// The moving wall's attribute (slot 1), when the scene's case deforms it.
    deform: Option<wgpu::Buffer>,
    indices: wgpu::Buffer,
    /// (first index, index count, box min, box max) of each chunk, relative to `origin`.
    chunks: Vec<Chunk>,
    /// Per cell of the potentially visible sets, a bit per chunk (empty: none).
    visible: Vec<Vec<u64>>,
    /// Which of the renderer's bind groups it draws with.
    group: usize,
    /// Its depth pre-pass pipeline, when the renderer draws one.
    prepass: Option<wgpu::RenderPipeline>,
    /// (first index, index count) of each chunk's coarse copy (empty: no level of detail).
    lods: Vec<(u32, u32)>,
}

/// The CPU time of one frame on the thread that renders it, µs, by step (issue 23 §3: on a
/// GPU this, not the rasteriser, is the limit). `wait` is not CPU work: the time the thread
/// waited for the GPU's frame (red-out's and the colour's read-back), the rasteriser itself on
/// a software adapter.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CpuSteps {
    /// The tube's sweep (§4.7) and its upload.
    pub tube: f64,
    /// The exposure's metering rays (`exposure.rs`).
    pub exposure: f64,
    /// The frame's uniforms and the lake's quad, written to the queue.
    pub uniforms: f64,
    /// The camera's cell of the visible sets, and the chunks in the frustum and the set.
    pub culling: f64,
    /// Recording the passes' commands.
    pub encode: f64,
    /// Handing them to the queue.
    pub submit: f64,
    /// Red-out: counting the collision target's pixels, the lens-outside test.
    pub redout: f64,
    /// Copying the colour read-back out of the mapped buffer into the frame's image, and
    /// red-out's fill (headless only).
    pub copy_out: f64,
    /// Waiting for the GPU (not CPU work).
    pub wait: f64,
}

impl CpuSteps {
    /// Sums another frame's steps into these.
    pub fn add(&mut self, o: &CpuSteps) {
        self.tube += o.tube;
        self.exposure += o.exposure;
        self.uniforms += o.uniforms;
        self.culling += o.culling;
        self.encode += o.encode;
        self.submit += o.submit;
        self.redout += o.redout;
        self.copy_out += o.copy_out;
        self.wait += o.wait;
    }

    /// Everything the thread spent, less the wait.
    pub fn total(&self) -> f64 {
        self.tube
            + self.exposure
            + self.uniforms
            + self.culling
            + self.encode
            + self.submit
            + self.redout
            + self.copy_out
    }
}

pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// The tissue's pipelines with their buffers, drawn in order into one depth buffer.
    parts: Vec<GpuPart>,
    /// Group 0: the textures where they belong, and (with the Z-line) the oesophagus's
    /// texture as the tissue for the part wholly above the junction.
    bind_groups: Vec<wgpu::BindGroup>,
    uniform: wgpu::Buffer,
    /// Indices in the scene (three a triangle), over all parts.
    pub index_count: u32,
    /// Vertices uploaded, over all parts (§5.1's two passes duplicate those on a border).
    pub vertex_count: usize,
    /// Triangles drawn in the last frame (after culling).
    pub last_drawn_triangles: u64,
    /// The cell of the potentially visible sets the last frame used (None: every chunk
    /// was a candidate: no sets, off, or the camera beyond every cell's reach).
    pub last_cell: Option<usize>,
    /// What the last frame cost the calling thread, step by step (issue 23 §3): every step
    /// after `render_view`; after `draw_to` (the window's path) the steps up to the submit.
    pub last_cpu: CpuSteps,
    /// The cells of the scene's potentially visible sets (their bits are in the parts).
    cells: Option<crate::scene::visibility::Visibility>,
    targets: targets::Targets,
    pub options: RenderOptions,
    pub adapter: String,
    /// The adapter itself (a window configures its surface with it).
    gpu: wgpu::Adapter,
    pub bytes: GpuBytes,
    redout_enabled: bool,
    /// §4.7, when the scene enables the tube: pipeline, vertex and index buffers.
    tube: Option<(wgpu::RenderPipeline, wgpu::Buffer, wgpu::Buffer)>,
    /// The lens post pass, when the scene enables distortion or vignette: the tissue pass
    /// then draws into `targets.scene_colour`, and the post pass from it into `colour`.
    post: Option<PostPass>,
    /// Dynamic resolution: the bilinear scaler from `targets.scaled` to `colour`.
    upscale: Option<PostPass>,
    material: crate::scene::file::Material,
    /// The scene's effects (a window's blit is its lens pass when it has one).
    effects: crate::scene::file::Effects,
    zline_blend_mm: f32,
    /// World positions are sent relative to this, so f32 keeps its digits.
    origin: DVec3,
    /// The video processor's automatic exposure, when the scene enables it.
    pub exposure: Option<exposure::AutoExposure>,
    /// The lumen's wall in a BVH, when the exposure or red-out needs it.
    wall: Option<std::sync::Arc<crate::contact::Wall>>,
    /// The session time of the next frame ([`Self::set_frame_time`]); None: no time, what
    /// has a time constant starts over at its target.
    frame_time_s: Option<f64>,
    /// The last session time given (what moves on the wall: a bleeding point's trickle).
    session_time_s: f64,
    /// The wall's shape for the next frame (the case's insufflation and peristalsis).
    shape: crate::case::Shape,
    /// How much of the lens is smeared, for a scene with `[lens]` (None: no smear pass).
    smear: Option<f64>,
    /// The fraction of the output's size the tissue pass draws at (dynamic resolution,
    /// `RenderOptions::scalable`; 1 otherwise).
    scale: f64,
    /// The gastric lake, for a scene with `[lake]`: its pipeline and quad, where it lies, and
    /// its level now (mm over the bottom).
    lake: Option<pipelines::LakeGpu>,
    lake_mm: f64,
    /// The lake stands in the stomach: the centre line and the junction's arc along it, where
    /// the scene knows its junction (a lens in the oesophagus is never under the lake, though
    /// its surface's plane, with the patient on the side, may lie above it)
    lake_in: Option<(crate::scene::centerline::LineProjector, f64)>,
    /// The headless frame of red-out at the output's size: made at the first red frame,
    /// copied onto each one after.
    redout_frame: Option<image::RgbaImage>,
}

/// The reverse-Z depth attachment of a pass: `view` cleared to 0 (the far plane), or its
/// earlier pass's depth loaded, and kept for a later pass or discarded.
pub(crate) fn depth_attachment(
    view: &wgpu::TextureView,
    clear: bool,
    store: wgpu::StoreOp,
) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
    Some(wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: Some(wgpu::Operations {
            load: if clear {
                wgpu::LoadOp::Clear(0.0)
            } else {
                wgpu::LoadOp::Load
            },
            store,
        }),
        stencil_ops: None,
    })
}

/// Is the §4.6 collision target drawn? Only for red-out read back from it: with red-out from
/// the haptic path's contact (`RedoutSource::Cpu`) no pixel of it would be read, so the
/// tissue and tube pipelines write the colour alone (issue 12 §2).
pub(crate) fn collision_target(
    effects: &crate::scene::file::Effects,
    options: &RenderOptions,
) -> bool {
    effects.has(Effect::Redout) && options.redout != RedoutSource::Cpu
}

/// A culling chunk: first index, index count, box min and max (relative to the origin).
type Chunk = (u32, u32, glam::Vec3, glam::Vec3);

/// A read-back buffer's bytes, once the GPU has written them (the frame's and the ID
/// buffer's).
pub(crate) fn read_back(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
) -> Result<Vec<u8>, RenderError> {
    read_back_with(device, buffer, <[u8]>::to_vec).map(|(data, _)| data)
}

/// What `f` makes of a buffer's bytes read back from the GPU, read in the mapped range itself
/// (no copy of the whole buffer first), and how long it waited for the GPU, µs (`f`'s own
/// work is not counted there).
pub(crate) fn read_back_with<R>(
    device: &wgpu::Device,
    buffer: &wgpu::Buffer,
    f: impl FnOnce(&[u8]) -> R,
) -> Result<(R, f64), RenderError> {
    let t = Instant::now();
    let (tx, rx) = std::sync::mpsc::channel();
    buffer.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    rx.recv()
        .map_err(|e| RenderError::Readback(e.to_string()))?
        .map_err(|e| RenderError::Readback(e.to_string()))?;
    let waited = t.elapsed().as_secs_f64() * 1e6;
    let out = f(&buffer
        .get_mapped_range(..)
        .map_err(|e| RenderError::Readback(format!("{e:?}")))?);
    buffer.unmap();
    Ok((out, waited))
}

fn padded_row(width: u32, bytes_per_pixel: u32) -> u32 {
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    (width * bytes_per_pixel).div_ceil(align) * align
}

/// An adapter (WGPU_BACKEND, WGPU_ADAPTER_NAME and WGPU_POWER_PREF are honoured) that can
/// present to `surface` when one is given, its name, and its device.
fn open_gpu(
    instance: &wgpu::Instance,
    surface: Option<&wgpu::Surface<'_>>,
) -> Result<(wgpu::Adapter, String, wgpu::Device, wgpu::Queue), RenderError> {
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference:
            wgpu::PowerPreference::from_env().unwrap_or(wgpu::PowerPreference::HighPerformance),
        force_fallback_adapter: false,
        compatible_surface: surface,
        apply_limit_buckets: false,
    }))
    .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
    let info = adapter.get_info();
    let name = format!("{} ({:?}, {})", info.name, info.backend, info.driver);
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("endobridge"),
        required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
        ..Default::default()
    }))
    .map_err(|e| RenderError::Device(e.to_string()))?;
    Ok((adapter, name, device, queue))
}

impl Renderer {
    /// Open a GPU (WGPU_BACKEND and WGPU_ADAPTER_NAME are honoured), upload the scene, and
    /// make the pipeline for the scene's effects.
    pub fn new(scene: &BakedScene, options: RenderOptions) -> Result<Self, RenderError> {
        let instance = instance::headless_instance();
        Self::with_instance(&instance, None, scene, options)
    }

    /// [`Self::new`] on a given instance, with an adapter that can present to `surface`:
    /// the GPU opened, the scene uploaded (`uploads.rs`), the pipelines made for its effects
    /// (`pipelines.rs`) and the targets of the frame (`targets.rs`).
    pub fn with_instance(
        instance: &wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
        scene: &BakedScene,
        options: RenderOptions,
    ) -> Result<Self, RenderError> {
        Self::build(instance, surface, scene, options, None)
    }

    /// [`Self::new`] querying `wall` (the haptic path's BVH of the same scene,
    /// `contact::Probe::wall`) for red-out and the exposure, instead of building its own:
    /// on a 1M-triangle scene that is half a second of start-up and the BVH's memory saved.
    pub fn sharing_wall(
        scene: &BakedScene,
        options: RenderOptions,
        wall: std::sync::Arc<crate::contact::Wall>,
    ) -> Result<Self, RenderError> {
        let instance = instance::headless_instance();
        Self::build(&instance, None, scene, options, Some(wall))
    }

    pub(super) fn build(
        instance: &wgpu::Instance,
        surface: Option<&wgpu::Surface<'_>>,
        scene: &BakedScene,
        options: RenderOptions,
        wall: Option<std::sync::Arc<crate::contact::Wall>>,
    ) -> Result<Self, RenderError> {
        let (w, h) = (options.width, options.height);
        if w == 0 || h == 0 || w > 8192 || h > 8192 {
            return Err(RenderError::Target {
                width: w,
                height: h,
                msg: "each side must be 1 to 8192 pixels".into(),
            });
        }
        let (gpu, adapter, device, queue) = open_gpu(instance, surface)?;
        let effects = &scene.meta.effects;
        let redout_enabled = effects.has(Effect::Redout);
        let origin = uploads::scene_origin(scene);
        let mut bytes = GpuBytes::default();
        let meshes = uploads::mesh_parts(&device, scene, origin, &options, &mut bytes);
        let textures = uploads::textures(&device, &queue, scene, &mut bytes);
        let lesions = uploads::lesions(&device, scene, origin, &mut bytes);
        let (layout, bind_groups, uniform) =
            uploads::bind_group(&device, &textures, lesions.as_ref());
        let pipelines = pipelines::Tissue::new(&device, &layout, scene, &options);
        let index_count = meshes.iter().map(|m| m.full_indices).sum();
        let vertex_count = meshes.iter().map(|m| m.vertex_count).sum();
        let parts = meshes
            .into_iter()
            .map(|m| GpuPart {
                pipeline: pipelines.for_part(
                    &device,
                    &m,
                    if options.depth_prepass {
                        pipelines::Depth::Equal
                    } else {
                        pipelines::Depth::Test
                    },
                ),
                prepass: options
                    .depth_prepass
                    .then(|| pipelines.for_part(&device, &m, pipelines::Depth::PrePass)),
                group: usize::from(m.region == layout::Region::Oesophagus),
                vertices: m.vertices,
                deform: m.deform,
                indices: m.indices,
                chunks: m.chunks,
                visible: m.visible,
                lods: m.lods,
            })
            .collect();
        let tube = effects
            .has(Effect::Tube)
            .then(|| pipelines.tube(&device, &mut bytes));
        let targets = targets::Targets::new(&device, scene, &options, &mut bytes);
        let post = targets.scene_colour.as_ref().map(|source| {
            pipelines::lens(
                &device,
                source,
                effects,
                &options,
                COLOUR_FORMAT,
                scene.meta.case.lens.is_some() || scene.meta.case.lake.is_some(),
            )
        });
        let upscale = targets.scaled.as_ref().map(|source| {
            pipelines::post_pass(
                &device,
                source,
                [0.0, options.width as f32 / options.height as f32, 0.0, 0.0],
                &[("DISTORT", 0.0), ("VIGNETTE", 0.0)],
                COLOUR_FORMAT,
            )
        });
        let lake = match (scene.meta.case.lake, scene.meta.lake_bottom) {
            (Some(_), Some(b)) => Some(pipelines.lake(
                &device,
                glam::DVec3::from_array(b),
                -scene.meta.patient.down(),
                &mut bytes,
            )),
            _ => None,
        };
        let exposure = effects
            .has(Effect::AutoExposure)
            .then(|| exposure::AutoExposure::new(scene, &options));
        // the wall's BVH: what the exposure meters, and where red-out asks whether the lens
        // is still inside the lumen (built only for a scene with either effect)
        let wall = (effects.has(Effect::AutoExposure) || redout_enabled)
            .then(|| {
                wall.or_else(|| {
                    crate::contact::Wall::from_baked(scene)
                        .ok()
                        .map(std::sync::Arc::new)
                })
            })
            .flatten();
        Ok(Self {
            device,
            queue,
            parts,
            bind_groups,
            uniform,
            index_count,
            vertex_count,
            last_drawn_triangles: 0,
            last_cell: None,
            last_cpu: CpuSteps::default(),
            cells: scene
                .visibility
                .as_ref()
                .filter(|_| options.visibility)
                .map(|v| crate::scene::visibility::Visibility {
                    bits: Vec::new(),
                    ..v.clone()
                }),
            targets,
            options,
            adapter,
            gpu,
            bytes,
            redout_enabled,
            tube,
            post,
            upscale,
            material: scene.meta.material.clone(),
            effects: scene.meta.effects.clone(),
            zline_blend_mm: scene.meta.zline.blend_mm as f32,
            origin,
            exposure,
            wall,
            frame_time_s: None,
            session_time_s: 0.0,
            shape: crate::case::Shape::REST,
            scale: 1.0,
            smear: (scene.meta.case.lens.is_some() || scene.meta.case.lake.is_some())
                .then_some(0.0),
            lake_mm: scene.meta.case.lake.map(|l| l.level_mm).unwrap_or(0.0),
            lake_in: lake.as_ref().and(scene.meta.junction_mm).and_then(|j| {
                let line = &scene.meta.centerline;
                let origin = line.points.first().copied().unwrap_or_default();
                crate::scene::centerline::LineProjector::new(line, origin).map(|p| (p, j))
            }),
            lake,
            redout_frame: None,
        })
    }

    /// The session time of the next frame, for what has a time constant (the exposure): a
    /// replay renders on the recording's clock, not the wall's.
    /// The wall's shape for the next frames (the haptic path's `FramePose::shape`): a scene
    /// whose case deforms the wall draws it so; another ignores it.
    pub fn set_shape(&mut self, shape: crate::case::Shape) {
        self.shape = shape;
    }

    /// How much of the lens is smeared (the haptic path's `FramePose::case.soil`), for a
    /// scene with `[lens]`; another ignores it.
    pub fn set_lens_smear(&mut self, amount: f64) {
        if let Some(s) = self.smear.as_mut() {
            *s = if amount.is_finite() {
                amount.clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
    }

    /// The gastric lake's level for the next frames (the haptic path's
    /// `FramePose::case.lake_mm`), for a scene with `[lake]`; another ignores it.
    pub fn set_lake_level(&mut self, mm: f64) {
        if mm.is_finite() {
            self.lake_mm = mm.max(0.0);
        }
    }

    /// Dynamic resolution (issue 23 §2): the tissue pass of the next frames draws at `scale` of
    /// the output's width and height (`pacing::internal_size`), and the lens pass scales it up
    /// to the output. Only a renderer made `scalable` scales; another stays at 1. Returns the
    /// internal size.
    pub fn set_render_scale(&mut self, scale: f64) -> (u32, u32) {
        if self.upscale.is_some() && scale.is_finite() {
            self.scale = scale.clamp(0.05, 1.0);
        }
        self.internal_size()
    }

    /// The size the tissue pass draws at.
    pub fn internal_size(&self) -> (u32, u32) {
        pacing::internal_size(self.options.width, self.options.height, self.scale)
    }

    /// Is a camera at `p` (world, mm) under the lake's surface? Only in the stomach: past the
    /// junction along the centre line, where the scene knows it.
    pub fn under_the_lake(&self, p: DVec3) -> bool {
        self.lake
            .as_ref()
            .is_some_and(|l| self.lake_mm > 0.0 && (p - l.bottom).dot(l.up) < self.lake_mm)
            && self
                .lake_in
                .as_ref()
                .is_none_or(|(line, junction_mm)| line.arc_of(p) > *junction_mm)
    }

    /// The next frame is a view of its own (a gallery's, a single render): the automatic
    /// exposure starts at its target instead of following on from the last frame's gain
    /// (a gallery's views were all exposed at its first view's gain).
    pub fn settle_exposure(&mut self) {
        if let Some(e) = &mut self.exposure {
            e.settle();
        }
    }

    pub fn set_frame_time(&mut self, t_s: f64) {
        self.frame_time_s = Some(t_s);
        if t_s.is_finite() {
            self.session_time_s = t_s;
        }
    }
}
