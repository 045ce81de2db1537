//! The assessment's ID buffer (issue 14 §1): the scope camera's view at a low resolution with
//! each pixel naming the triangle it shows (shaders/idbuffer.wgsl), read back for
//! `assess::Assessor::view`. Any mesh works: nothing is asked of it but its triangles. The
//! wall is drawn at rest (the case's moving wall is not followed), un-indexed, each corner
//! carrying its triangle's index and the face's normal turned into the lumen.
//!
//! Only the wall near enough to be legible can be legible, and only it can hide legible wall
//! (what hides a point is nearer than it): so the triangles are sorted into cubes of
//! [`CHUNK_MM`] and a view draws only the cubes within `legible_mm` of the lens (and not
//! wholly behind it). On the 100k-triangle phantom that is a few percent of the wall.

use super::*;

/// The camera's limits the ID buffer judges by (`assess::Params` gives them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IdLimits {
    pub legible_mm: f64,
    pub legible_deg: f64,
    pub collision_mm: f64,
    pub fov_x_deg: f64,
    pub near_mm: f64,
}

impl Default for IdLimits {
    fn default() -> Self {
        let r = RenderOptions::default();
        Self {
            legible_mm: 40.0,
            legible_deg: 70.0,
            collision_mm: r.collision_mm as f64,
            fov_x_deg: r.fov_x_deg,
            near_mm: r.near_mm,
        }
    }
}

pub struct IdBuffer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    vertices: wgpu::Buffer,
    vertex_count: u32,
    /// (first corner, corner count, box min, box max) of each cube, relative to the origin.
    chunks: Vec<(u32, u32, DVec3, DVec3)>,
    /// Corners drawn by the last view.
    pub drawn: u32,
    /// Draw only the cubes within reach (on unless a test compares without).
    pub culling: bool,
    uniform: wgpu::Buffer,
    group: wgpu::BindGroup,
    target: wgpu::Texture,
    depth: wgpu::Texture,
    readback: wgpu::Buffer,
    width: u32,
    height: u32,
    origin: DVec3,
    limits: IdLimits,
    /// The adapter's name (what the report's costs were measured on).
    pub adapter: String,
}

/// shaders/idbuffer.wgsl (tests/render.rs validates it with naga).
pub const SHADER: &str = include_str!("../../shaders/idbuffer.wgsl");
/// Position, triangle index, normal: 28 bytes a corner.
const STRIDE: u64 = 28;
/// The side of the cubes the triangles are sorted into.
pub const CHUNK_MM: f64 = 16.0;

impl IdBuffer {
    /// Open a GPU and upload the scene's triangles for views of `width × height`.
    pub fn new(
        scene: &BakedScene,
        width: u32,
        height: u32,
        limits: IdLimits,
    ) -> Result<Self, RenderError> {
        use wgpu::util::DeviceExt;
        if width == 0 || height == 0 || width > 4096 || height > 4096 {
            return Err(RenderError::Target {
                width,
                height,
                msg: "each side of the ID buffer must be 1 to 4096 pixels".into(),
            });
        }
        if scene.triangles.len() >= super::super::assess::ID_MASK as usize {
            return Err(RenderError::Target {
                width,
                height,
                msg: format!(
                    "{} triangles are more than the ID buffer can name",
                    scene.triangles.len()
                ),
            });
        }
        let instance = instance::headless_instance();
        let (adapter, name, device, queue) = open_gpu(&instance, None)?;
        drop(adapter);
        let origin = uploads::scene_origin(scene);
        let mut data: Vec<u8> = Vec::with_capacity(scene.triangles.len() * 3 * STRIDE as usize);
        let corners = |tri: &[u32; 3]| {
            tri.map(|i| glam::Vec3::from(scene.vertices[i as usize].position).as_dvec3() - origin)
        };
        // the triangles in cubes, cube by cube
        let cube = |tri: &[u32; 3]| {
            let c = corners(tri);
            let m = (c[0] + c[1] + c[2]) / 3.0 / CHUNK_MM;
            (m.x.floor() as i64, m.y.floor() as i64, m.z.floor() as i64)
        };
        let mut order: Vec<(usize, (i64, i64, i64))> = scene
            .triangles
            .iter()
            .enumerate()
            .map(|(t, tri)| (t, cube(tri)))
            .collect();
        order.sort_by_key(|(t, k)| (*k, *t));
        let mut chunks: Vec<(u32, u32, DVec3, DVec3)> = Vec::new();
        let mut last_key = None;
        for (k, &(t, key)) in order.iter().enumerate() {
            let tri = &scene.triangles[t];
            let v = tri.map(|i| &scene.vertices[i as usize]);
            let p = corners(tri);
            let (lo, hi) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
            if last_key != Some(key) {
                chunks.push(((k * 3) as u32, 0, lo, hi));
                last_key = Some(key);
            }
            let c = chunks.last_mut().expect("a chunk");
            c.1 += 3;
            c.2 = c.2.min(lo);
            c.3 = c.3.max(hi);
            let mut n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
            let smooth: DVec3 = v
                .iter()
                .map(|v| glam::Vec3::from(v.normal).as_dvec3())
                .sum();
            if n.dot(smooth) < 0.0 {
                n = -n;
            }
            for q in p {
                data.extend_from_slice(bytemuck::cast_slice(&q.as_vec3().to_array()));
                data.extend_from_slice(&(t as u32).to_le_bytes());
                data.extend_from_slice(bytemuck::cast_slice(&n.as_vec3().to_array()));
            }
        }
        if data.len() as u64 > device.limits().max_buffer_size {
            return Err(RenderError::Target {
                width,
                height,
                msg: format!(
                    "{} triangles need a {} MB vertex buffer, more than this GPU's largest ({} MB)",
                    scene.triangles.len(),
                    data.len() >> 20,
                    device.limits().max_buffer_size >> 20
                ),
            });
        }
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("id corners"),
            contents: &data,
            usage: wgpu::BufferUsages::VERTEX,
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("id view"),
            size: 96,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("idbuffer.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Uint32, 2 => Float32x3];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("id"),
            layout: None,
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_id"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: STRIDE,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attributes,
                })],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                cull_mode: None,
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: wgpu::TextureFormat::Depth32Float,
                depth_write_enabled: Some(true),
                // reversed depth, as the renderer draws
                depth_compare: Some(wgpu::CompareFunction::Greater),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_id"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: wgpu::TextureFormat::R32Uint,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("id view"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let texture = |label, format, usage| {
            super::targets::target_2d(&device, label, (width, height), format, usage)
        };
        let target = texture(
            "ids",
            wgpu::TextureFormat::R32Uint,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = texture(
            "id depth",
            wgpu::TextureFormat::Depth32Float,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("ids read-back"),
            size: padded_row(width, 4) as u64 * height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self {
            device,
            queue,
            pipeline,
            vertices,
            vertex_count: (scene.triangles.len() * 3) as u32,
            chunks,
            drawn: 0,
            culling: true,
            uniform,
            group,
            target,
            depth,
            readback,
            width,
            height,
            origin,
            limits,
            adapter: name,
        })
    }

    /// Corners in all (three a triangle): what [`Self::drawn`] is a share of.
    pub fn corners(&self) -> u32 {
        self.vertex_count
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Clip from world for a tip pose, as `Renderer::clip_from_world` makes it (reversed,
    /// infinite depth; the tip frame x right, y down, z forward).
    fn clip_from_world(&self, world_from_tip: &DAffine3) -> DMat4 {
        let aspect = self.width as f64 / self.height as f64;
        let fov_y = 2.0 * ((self.limits.fov_x_deg.to_radians() / 2.0).tan() / aspect).atan();
        let proj = glam::dcamera::lh::proj::directx::perspective_infinite_reverse(
            fov_y,
            aspect,
            self.limits.near_mm,
        );
        let flip = DMat4::from_scale(DVec3::new(1.0, -1.0, 1.0));
        let mut local = *world_from_tip;
        local.translation -= self.origin;
        proj * flip * DMat4::from(local.inverse())
    }

    /// The view from a tip pose: one value per pixel, row by row (0: no wall; else the
    /// triangle's index + 1 and `assess::LEGIBLE`, `NEAR`, `OUTSIDE`).
    pub fn view(&mut self, world_from_tip: &DAffine3) -> Result<Vec<u32>, RenderError> {
        let mut words = [0f32; 24];
        words[..16].copy_from_slice(
            &self
                .clip_from_world(world_from_tip)
                .as_mat4()
                .to_cols_array(),
        );
        let eye = (world_from_tip.translation - self.origin).as_vec3();
        words[16..19].copy_from_slice(&eye.to_array());
        words[20] = self.limits.legible_mm as f32;
        words[21] = self.limits.legible_deg.to_radians().cos() as f32;
        words[22] = self.limits.collision_mm as f32;
        self.queue
            .write_buffer(&self.uniform, 0, bytemuck::cast_slice(&words));
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("id") });
        {
            let target = self.target.create_view(&Default::default());
            let depth = self.depth.create_view(&Default::default());
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("id"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: super::depth_attachment(
                    &depth,
                    true,
                    wgpu::StoreOp::Discard,
                ),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.group, &[]);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            // the cubes within the legible distance, not wholly behind the lens
            let eye = world_from_tip.translation - self.origin;
            let ahead = world_from_tip.matrix3.z_axis;
            let reach = self.limits.legible_mm.max(self.limits.collision_mm);
            self.drawn = 0;
            let mut run: Option<(u32, u32)> = None;
            for &(first, count, lo, hi) in &self.chunks {
                let nearest = eye.clamp(lo, hi);
                let corners_ahead = (0..8).any(|k| {
                    let c = DVec3::new(
                        if k & 1 == 0 { lo.x } else { hi.x },
                        if k & 2 == 0 { lo.y } else { hi.y },
                        if k & 4 == 0 { lo.z } else { hi.z },
                    );
                    (c - eye).dot(ahead) > -self.limits.near_mm
                });
                if self.culling && (nearest.distance(eye) > reach || !corners_ahead) {
                    continue;
                }
                self.drawn += count;
                // neighbouring cubes in one draw
                run = match run {
                    Some((a, n)) if a + n == first => Some((a, n + count)),
                    Some((a, n)) => {
                        pass.draw(a..a + n, 0..1);
                        Some((first, count))
                    }
                    None => Some((first, count)),
                };
            }
            if let Some((a, n)) = run {
                pass.draw(a..a + n, 0..1);
            }
        }
        let row = padded_row(self.width, 4);
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.target,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([enc.finish()]);
        let data = read_back(&self.device, &self.readback)?;
        let mut out = Vec::with_capacity((self.width * self.height) as usize);
        for y in 0..self.height as usize {
            let r = &data[y * row as usize..][..self.width as usize * 4];
            out.extend(
                r.chunks_exact(4)
                    .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])),
            );
        }
        Ok(out)
    }
}
