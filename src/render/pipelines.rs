//! The render pipelines: the tissue's and the tube's (triangle lists into the colour, and
//! collision, targets with the shared depth buffer) and the lens post pass.

use super::*;

/// How a mesh pipeline uses the shared depth buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Depth {
    /// Test (nearer passes) and write: the frame without a depth pre-pass, and the tube.
    Test,
    /// The depth pre-pass: test and write the depth alone, no fragment shader.
    PrePass,
    /// After the pre-pass: shade only the fragment whose depth is the nearest (Equal).
    Equal,
    /// Tested but not written: a blended overlay over what is drawn (the lake's surface).
    Overlay,
}

/// A triangle-list pipeline into the colour (and collision) targets with the shared depth
/// buffer: the tissue's and the tube's.
#[allow(clippy::too_many_arguments)]
pub(super) fn mesh_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    (label, vs, fs): (&str, &str, &str),
    stride: u64,
    attrs: &[wgpu::VertexAttribute],
    constants: &[(&str, f64)],
    targets: &[Option<wgpu::ColorTargetState>],
    depth: Depth,
) -> wgpu::RenderPipeline {
    mesh_pipeline_with(
        device,
        layout,
        module,
        (label, vs, fs),
        &[Some(wgpu::VertexBufferLayout {
            array_stride: stride,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: attrs,
        })],
        constants,
        targets,
        depth,
    )
}

/// The deformation's attribute of a moving wall (issue 13: each vertex's offset from its
/// centre-line point and that point's arc length), in vertex buffer slot 1.
const DEFORM_ATTRS: [wgpu::VertexAttribute; 2] =
    wgpu::vertex_attr_array![8 => Float32x4, 9 => Float32];

#[allow(clippy::too_many_arguments)]
fn mesh_pipeline_with(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    (label, vs, fs): (&str, &str, &str),
    buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
    constants: &[(&str, f64)],
    targets: &[Option<wgpu::ColorTargetState>],
    depth: Depth,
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
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            // the camera is inside the lumen and inside the tube's loops: no culling
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(!matches!(depth, Depth::Equal | Depth::Overlay)),
            // reversed depth (1 at the near plane, 0 at infinity): f32 keeps its precision
            // over the whole depth of the view, and nothing visible is cut
            depth_compare: Some(if depth == Depth::Equal {
                wgpu::CompareFunction::Equal
            } else {
                wgpu::CompareFunction::Greater
            }),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: (depth != Depth::PrePass).then_some(wgpu::FragmentState {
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
pub(super) fn post_pass(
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
    let mut words = [0f32; 16];
    words[..4].copy_from_slice(&uniform);
    // the source's region: all of it until dynamic resolution says otherwise
    words[12..14].copy_from_slice(&[1.0, 1.0]);
    let ubuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("post"),
        contents: bytemuck::cast_slice(&words),
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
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
        uniform: ubuf,
    }
}

/// A render pass into one colour target, cleared to `clear`, without depth.
pub(super) fn colour_pass<'e>(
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
pub(super) struct PostPass {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    uniform: wgpu::Buffer,
}

impl PostPass {
    /// How much of the lens is smeared, and whether it is under the lake (the fluid view),
    /// for the next draws (a pass made with SMEAR on).
    pub(super) fn set_smear(&self, queue: &wgpu::Queue, amount: f32, submerged: bool) {
        let w = [amount, f32::from(u8::from(submerged))];
        queue.write_buffer(&self.uniform, 16, bytemuck::cast_slice(&w));
    }

    /// Whether the next draws are red-out (a pass made with REDOUT on): the glow in the
    /// field's mask instead of the view.
    pub(super) fn set_redout(&self, queue: &wgpu::Queue, on: bool) {
        let w = [f32::from(u8::from(on))];
        queue.write_buffer(&self.uniform, 24, bytemuck::cast_slice(&w));
    }

    /// The video processor's settings for the next draws: the sensor noise's standard
    /// deviation (of the gamma-encoded signal), the sharpening's amount, the colour fringe at
    /// the rim (pixels) and the frame's noise seed.
    pub(super) fn set_video(&self, queue: &wgpu::Queue, video: [f32; 4]) {
        queue.write_buffer(&self.uniform, 32, bytemuck::cast_slice(&video));
    }

    /// The part of the source the tissue pass drew (dynamic resolution): its width and height
    /// over the source texture's, from its top left corner; the pass scales it to the target.
    pub(super) fn set_view(&self, queue: &wgpu::Queue, drawn: (u32, u32), source: (u32, u32)) {
        let w = [
            drawn.0 as f32 / source.0.max(1) as f32,
            drawn.1 as f32 / source.1.max(1) as f32,
            0.0,
            0.0,
        ];
        queue.write_buffer(&self.uniform, 48, bytemuck::cast_slice(&w));
    }

    pub(super) fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.draw(0..3, 0..1);
    }
}

/// The gastric lake on the GPU: its pipeline and quad, its bottom (world) and the way up.
pub(super) struct LakeGpu {
    pub(super) pipeline: wgpu::RenderPipeline,
    pub(super) vertices: wgpu::Buffer,
    pub(super) bottom: glam::DVec3,
    pub(super) up: glam::DVec3,
}

/// Half the side of the lake's quad, mm: wider than any stomach (what lies outside the lumen
/// is behind its wall).
pub(super) const LAKE_HALF_MM: f64 = 300.0;

/// The colour target copied onto a target of another format ([`Renderer::blit_to`]).
pub struct Blit {
    pub(super) pass: PostPass,
    pub format: wgpu::TextureFormat,
    /// The blit is the lens pass itself, from the scene's colour straight onto the target
    /// (the frame then skips its own lens pass: one full-size pass fewer).
    pub(super) lens: bool,
}

/// What the tissue's pipelines share: the composed shader, the layout, the effects' override
/// constants and the targets (the collision target too when red-out is on).
pub(super) struct Tissue {
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    constants: [(&'static str, f64); 11],
    targets: Vec<Option<wgpu::ColorTargetState>>,
    redout: bool,
}

impl Tissue {
    pub(super) fn new(
        device: &wgpu::Device,
        group: &wgpu::BindGroupLayout,
        scene: &BakedScene,
        options: &RenderOptions,
    ) -> Self {
        let effects = &scene.meta.effects;
        let redout = super::collision_target(effects, options);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                shaders::scene(effects, !scene.meta.lesions.is_empty()).into(),
            ),
        });
        let flag = |e: Effect| if effects.has(e) { 1.0 } else { 0.0 };
        let constants = [
            ("LAPPED", flag(Effect::LappedBlending)),
            ("NORMAL_MAP", flag(Effect::NormalMap)),
            ("GLOSS", flag(Effect::Gloss)),
            ("MUCOUS", flag(Effect::Mucous)),
            ("ZLINE", flag(Effect::Zline)),
            ("DEBUG_VIEW", options.debug_view as u32 as f64),
            ("LESIONS", 0.0),
            ("LESION_ONLY", 255.0),
            // a scene whose own tissue is the oesophagus's (no Z-line)
            (
                "SQUAMOUS",
                f64::from(
                    scene.meta.material.tissue_texture(&scene.meta.effects)
                        == crate::scene::textures::OESOPHAGUS,
                ),
            ),
            // past the pylorus the duodenum's lining (issue 21): set per part, for those that
            // reach it
            ("DUODENUM", 0.0),
            (
                "DUODENUM_MM",
                scene.meta.duodenum_from_zline_mm().unwrap_or(1e9),
            ),
        ];
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(group)],
            immediate_size: 0,
        });
        let mut targets = vec![Some(wgpu::ColorTargetState {
            format: COLOUR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        if redout {
            targets.push(Some(wgpu::ColorTargetState {
                format: COLLISION_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            }));
        }
        Self {
            module,
            layout,
            constants,
            targets,
            redout,
        }
    }

    /// The pipeline of one §5.1 part: fat vertices (both UV sets and the blend factor) or
    /// slim ones, whose pipeline folds lapped blending away; a part wholly on one side of the
    /// Z-line's band folds the Z-line away (its tissue is the one bound as binding 2).
    pub(super) fn for_part(
        &self,
        device: &wgpu::Device,
        part: &super::uploads::UploadedMesh,
        depth: Depth,
    ) -> wgpu::RenderPipeline {
        let (fat, region, film, stride) = (part.fat, part.region, part.film, part.stride);
        // (`layout::Fat` is a slim vertex, then the second UV set and the blend factor)
        let fat_attrs = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2,
            6 => Float32, 7 => Float32, 4 => Float32x2, 5 => Float32
        ];
        let slim_attrs = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2,
            6 => Float32, 7 => Float32
        ];
        let mut c = self.constants;
        if !fat {
            c[0].1 = 0.0;
        }
        if region != super::layout::Region::Band {
            c[4].1 = 0.0;
        }
        if region == super::layout::Region::Oesophagus {
            c[8].1 = 1.0;
        }
        if !film {
            c[3].1 = 0.0;
        }
        // (DUODENUM_MM is 1e9 where the scene has no duodenum's lining: no part reaches it)
        if f64::from(part.zline_max_mm) > c[10].1 {
            c[9].1 = 1.0;
        }
        // only the triangles a lesion reaches evaluate the lesions, and only the one that
        // reaches them (the index its part was split by)
        c[6].1 = if part.lesion != 0 { 1.0 } else { 0.0 };
        c[7].1 = match part.lesion {
            0 | super::layout::SEVERAL_LESIONS => 255.0,
            k => f64::from(k - 1),
        };
        let deformed = part.deform.is_some();
        let (label, vs, attrs): (_, _, &[wgpu::VertexAttribute]) = match (fat, deformed) {
            (true, false) => ("tissue (fat vertices)", "vs_main", &fat_attrs),
            (false, false) => ("tissue (slim vertices)", "vs_slim", &slim_attrs),
            (true, true) => (
                "tissue (fat vertices, moving)",
                "vs_main_deformed",
                &fat_attrs,
            ),
            (false, true) => (
                "tissue (slim vertices, moving)",
                "vs_slim_deformed",
                &slim_attrs,
            ),
        };
        let fs = if self.redout {
            "fs_collision"
        } else {
            "fs_main"
        };
        let main = Some(wgpu::VertexBufferLayout {
            array_stride: stride as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: attrs,
        });
        let extra = Some(wgpu::VertexBufferLayout {
            array_stride: 20,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &DEFORM_ATTRS,
        });
        let buffers = if deformed {
            vec![main, extra]
        } else {
            vec![main]
        };
        mesh_pipeline_with(
            device,
            &self.layout,
            &self.module,
            (label, vs, fs),
            &buffers,
            &c,
            &self.targets,
            depth,
        )
    }

    /// The gastric lake's surface: its pipeline (the tissue's group and depth buffer, tested
    /// and not written; blended over the colour; the collision target masked), and a quad
    /// the frame rewrites at the lake's level.
    pub(super) fn lake(
        &self,
        device: &wgpu::Device,
        bottom: glam::DVec3,
        up: glam::DVec3,
        bytes: &mut GpuBytes,
    ) -> LakeGpu {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("lake.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::lake().into()),
        });
        let mut targets = self.targets.clone();
        if let Some(Some(c)) = targets.get_mut(0) {
            c.blend = Some(wgpu::BlendState::ALPHA_BLENDING);
        }
        if let Some(Some(c)) = targets.get_mut(1) {
            c.write_mask = wgpu::ColorWrites::empty();
        }
        let fs = if self.redout {
            "fs_lake_collision"
        } else {
            "fs_lake"
        };
        let attrs = wgpu::vertex_attr_array![0 => Float32x3];
        let pipeline = mesh_pipeline(
            device,
            &self.layout,
            &module,
            ("lake", "vs_lake", fs),
            12,
            &attrs,
            &[],
            &targets,
            Depth::Overlay,
        );
        let vertices = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("lake quad"),
            size: 4 * 12,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        bytes.textures.push(("lake (quad)".into(), vertices.size()));
        LakeGpu {
            pipeline,
            vertices,
            bottom,
            up: up.normalize_or(glam::DVec3::Z),
        }
    }

    /// §4.7's tube: its pipeline (same group, targets and depth as the tissue), a vertex
    /// buffer the frame rewrites, and its index buffer.
    pub(super) fn tube(
        &self,
        device: &wgpu::Device,
        bytes: &mut GpuBytes,
    ) -> (wgpu::RenderPipeline, wgpu::Buffer, wgpu::Buffer) {
        use wgpu::util::DeviceExt;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("tube.wgsl"),
            source: wgpu::ShaderSource::Wgsl(shaders::tube().into()),
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32];
        let fs = if self.redout {
            "fs_tube_collision"
        } else {
            "fs_tube"
        };
        let p = mesh_pipeline(
            device,
            &self.layout,
            &module,
            ("tube", "vs_tube", fs),
            std::mem::size_of::<tube::TubeVertex>() as u64,
            &attrs,
            &[],
            &self.targets,
            Depth::Test,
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
        bytes.textures.push((
            "tube (vertex and index buffers)".into(),
            vb.size() + ib.size(),
        ));
        (p, vb, ib)
    }
}

/// The lens post pass (distortion and vignette, as the scene enables them) from the tissue
/// pass's target into the colour target.
pub(super) fn lens(
    device: &wgpu::Device,
    source: &wgpu::Texture,
    effects: &crate::scene::file::Effects,
    o: &RenderOptions,
    format: wgpu::TextureFormat,
    smear: bool,
) -> PostPass {
    let flag = |e: Effect| if effects.has(e) { 1.0 } else { 0.0 };
    post_pass(
        device,
        source,
        [
            o.distortion_k,
            o.width as f32 / o.height as f32,
            o.vignette_radius,
            o.vignette_edge,
        ],
        &[
            ("DISTORT", flag(Effect::LensDistortion)),
            ("VIGNETTE", flag(Effect::Vignette)),
            ("SMEAR", if smear { 1.0 } else { 0.0 }),
            ("NOISE", flag(Effect::SensorNoise)),
            ("SHARPEN", flag(Effect::Sharpen)),
            ("CHROMA", flag(Effect::ChromaticAberration)),
            ("OCTAGON", if o.octagon { 1.0 } else { 0.0 }),
            ("REDOUT", flag(Effect::Redout)),
        ],
        format,
    )
}
