//! The frame's targets: colour (what is shown and read back), the tissue pass's own colour
//! when the lens post pass runs, depth, the §4.6 collision target and the read-back buffers.

use super::*;

pub(super) struct Targets {
    /// What the frame shows (sampled too: a window blits it to its surface).
    pub colour: wgpu::Texture,
    /// The tissue pass's target when the lens post pass runs (it then draws into `colour`).
    pub scene_colour: Option<wgpu::Texture>,
    /// Dynamic resolution (`RenderOptions::scalable`): the lens pass's output at the internal
    /// size, in its top left, which the upscale pass scales to `colour`.
    pub scaled: Option<wgpu::Texture>,
    pub depth: wgpu::Texture,
    /// §4.6, when red-out is on.
    pub collision: Option<wgpu::Texture>,
    pub readback: wgpu::Buffer,
    pub collision_readback: Option<wgpu::Buffer>,
}

/// A 2-D render target of one mip level and one sample (the frame's and the ID buffer's).
pub(super) fn target_2d(
    device: &wgpu::Device,
    label: &str,
    (width, height): (u32, u32),
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

impl Targets {
    pub(super) fn new(
        device: &wgpu::Device,
        scene: &BakedScene,
        options: &RenderOptions,
        bytes: &mut GpuBytes,
    ) -> Self {
        let (w, h) = (options.width, options.height);
        let effects = &scene.meta.effects;
        let target = |label: &str, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            target_2d(device, label, (w, h), format, usage)
        };
        let rt = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let colour = target(
            "colour",
            COLOUR_FORMAT,
            rt | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        // the lens pass: its optics, the video processor's, or the case's smear on the lens
        let lens = effects.has(Effect::LensDistortion)
            || effects.has(Effect::Vignette)
            || effects.has(Effect::SensorNoise)
            || effects.has(Effect::Sharpen)
            || effects.has(Effect::ChromaticAberration)
            || scene.meta.case.lens.is_some()
            || scene.meta.case.lake.is_some()
            || options.scalable;
        let scene_colour = lens.then(|| {
            target(
                "scene colour",
                COLOUR_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            )
        });
        let scaled = (lens && options.scalable).then(|| {
            target(
                "scaled",
                COLOUR_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            )
        });
        let depth = target(
            "depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let redout = super::collision_target(effects, options);
        let collision = redout.then(|| target("collision", COLLISION_FORMAT, rt));
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("colour read-back"),
            size: padded_row(w, 4) as u64 * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let collision_readback = redout.then(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("collision read-back"),
                size: padded_row(w, 1) as u64 * h as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        });
        bytes.targets = (w as u64 * h as u64)
            * (4 + 4
                + if redout { 1 } else { 0 }
                + if lens { 4 } else { 0 }
                + if scaled.is_some() { 4 } else { 0 })
            + readback.size()
            + collision_readback.as_ref().map(|b| b.size()).unwrap_or(0);
        Self {
            colour,
            scene_colour,
            scaled,
            depth,
            collision,
            readback,
            collision_readback,
        }
    }
}
