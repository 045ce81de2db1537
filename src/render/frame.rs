//! One frame: the passes encoded (tissue, tube, lens), submitted, and read back or drawn
//! onto a window's surface.

use super::*;

impl Renderer {
    /// The post pass's video processor words: the noise, the sharpening, the fringe, and
    /// the frame's noise seed, from the session's time (a replay draws the same grain).
    fn video_uniform(&self) -> [f32; 4] {
        let o = &self.options;
        let seed = ((self.session_time_s * 1000.0).rem_euclid(65536.0)).floor() as f32;
        [o.noise_sigma, o.sharpen, o.chroma_px, seed]
    }

    /// Does the scene draw the scope's tube (§4.7)? Without it no tube curve is needed.
    pub fn draws_tube(&self) -> bool {
        self.tube.is_some()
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
        // reversed depth: the near plane at 1, infinity (or the draw distance) at 0
        let proj = match o.far_mm {
            None => glam::dcamera::lh::proj::directx::perspective_infinite_reverse(
                fov_y, aspect, o.near_mm,
            ),
            Some(far) => {
                glam::dcamera::lh::proj::directx::perspective(fov_y, aspect, far, o.near_mm)
            }
        };
        let flip = DMat4::from_scale(DVec3::new(1.0, -1.0, 1.0));
        let mut local = *world_from_tip;
        local.translation -= self.origin;
        proj * flip * DMat4::from(local.inverse())
    }

    /// A pass that copies the frame onto another target of `format` (a window's surface),
    /// scaling to the target's size: for a scene with the lens (distortion, vignette), the
    /// lens pass itself from the scene's colour, so the frame skips its own (one full-size
    /// pass fewer, and at a reduced render scale the picture is resampled once, not twice);
    /// else the lens post pass with both its effects off, from the colour target.
    pub fn blit_to(&self, format: wgpu::TextureFormat) -> Blit {
        if let Some(scene_colour) = &self.targets.scene_colour {
            return Blit {
                pass: pipelines::lens(
                    &self.device,
                    scene_colour,
                    &self.effects,
                    &self.options,
                    format,
                    self.smear.is_some(),
                ),
                format,
                lens: true,
            };
        }
        let aspect = self.options.width as f32 / self.options.height as f32;
        Blit {
            pass: post_pass(
                &self.device,
                &self.targets.colour,
                [0.0, aspect, 0.0, 0.0],
                &[("DISTORT", 0.0), ("VIGNETTE", 0.0)],
                format,
            ),
            format,
            lens: false,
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
        let mut enc = self.encode_frame(world_from_tip, tube_curve, !blit.lens);
        self.copy_collision(&mut enc);
        let collision = self.collision_region().is_some();
        if collision {
            // the red-out decision needs the collision pixels before the target is drawn
            self.queue.submit([enc.finish()]);
            enc = self.device.create_command_encoder(&Default::default());
        }
        let (_, redout, _) = self.read_collision(world_from_tip, cpu_contact)?;
        let view = target.create_view(&Default::default());
        {
            // red-out: the lens pass draws its glow in the field's mask; a blit without the
            // lens fills the frame
            let [r, g, b, _] = REDOUT_RGBA.map(|v| srgb_to_linear(v as f64 / 255.0));
            let clear = if redout && !blit.lens {
                wgpu::Color { r, g, b, a: 1.0 }
            } else {
                wgpu::Color::BLACK
            };
            if blit.lens {
                blit.pass.set_video(&self.queue, self.video_uniform());
                blit.pass.set_redout(&self.queue, redout);
            }
            let o = &self.options;
            blit.pass
                .set_view(&self.queue, self.internal_size(), (o.width, o.height));
            if blit.lens
                && let Some(amount) = self.smear
            {
                blit.pass.set_smear(
                    &self.queue,
                    amount as f32,
                    self.under_the_lake(world_from_tip.translation),
                );
            }
            let mut pass = colour_pass(&mut enc, &view, "blit", clear);
            if !redout || blit.lens {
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
        targets::target_2d(
            &self.device,
            "surface stand-in",
            (width, height),
            format,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        )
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

    pub(super) fn map(&self, buffer: &wgpu::Buffer) -> Result<Vec<u8>, RenderError> {
        read_back(&self.device, buffer)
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

    /// The frame's passes (tissue, tube, and the lens when `lens`) into the colour target, in
    /// a new encoder.
    fn encode_frame(
        &mut self,
        world_from_tip: &DAffine3,
        tube_curve: Option<&crate::scope::TubeCurve>,
        lens: bool,
    ) -> wgpu::CommandEncoder {
        let mut lap = Lap::new();
        let mut cpu = super::CpuSteps::default();
        let mut tube_rings = 0;
        if let (Some((_, vb, _)), Some(curve)) = (&self.tube, tube_curve) {
            let v = tube::sweep(curve, self.origin, 8.0);
            tube_rings = v.len() / tube::SEGMENTS;
            if tube_rings >= 2 {
                self.queue.write_buffer(vb, 0, bytemuck::cast_slice(&v));
            }
        }
        cpu.tube = lap.us();
        let o = self.options;
        // the video processor's exposure: metered on the scene (exposure.rs), or fixed
        let gain = match &mut self.exposure {
            Some(e) => e.update(
                self.wall.as_deref(),
                world_from_tip,
                self.frame_time_s.take(),
            ),
            None => o.exposure_gain,
        };
        cpu.exposure = lap.us();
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
            ambient: [m.ambient[0], m.ambient[1], m.ambient[2], gain],
            diffuse: [m.diffuse[0], m.diffuse[1], m.diffuse[2], m.sheen],
            specular: [m.specular[0], m.specular[1], m.specular[2], m.shininess],
            wet: [
                m.sheen_shininess,
                m.mucous_opacity,
                0.0,
                self.session_time_s as f32,
            ],
            shape: self.shape.uniform()[0],
            ring: self.shape.uniform()[1],
            lake: match &self.lake {
                Some(l) => [
                    l.up.x as f32,
                    l.up.y as f32,
                    l.up.z as f32,
                    f32::from(u8::from(self.under_the_lake(world_from_tip.translation))),
                ],
                None => [0.0; 4],
            },
        };
        // the lake's surface at its level: a quad round the bottom, in the shifted world
        let lake_drawn = match &self.lake {
            Some(l) if self.lake_mm > 0.0 => {
                let c = l.bottom + l.up * self.lake_mm - self.origin;
                let e1 = l.up.any_orthonormal_vector() * pipelines::LAKE_HALF_MM;
                let e2 = l.up.cross(e1);
                let quad: Vec<[f32; 3]> = [c - e1 - e2, c + e1 - e2, c - e1 + e2, c + e1 + e2]
                    .iter()
                    .map(|p| p.as_vec3().to_array())
                    .collect();
                self.queue
                    .write_buffer(&l.vertices, 0, bytemuck::cast_slice(&quad));
                true
            }
            _ => false,
        };
        self.queue
            .write_buffer(&self.uniform, 0, bytemuck::bytes_of(&u));
        cpu.uniforms = lap.us();
        let colour_view = match &self.targets.scene_colour {
            Some(scene_colour) => scene_colour.create_view(&Default::default()),
            None => self.targets.colour.create_view(&Default::default()),
        };
        let depth_view = self.targets.depth.create_view(&Default::default());
        let collision_view = self
            .targets
            .collision
            .as_ref()
            .map(|t| t.create_view(&Default::default()));
        // frustum culling by chunk, and the bake's visible sets of the camera's cell
        let planes = culling::frustum_planes(&clip_from_world);
        let cell = self
            .cells
            .as_ref()
            .and_then(|v| v.cell_of(world_from_tip.translation));
        self.last_cell = cell;
        let visible = self.visible_chunks(&planes, cam.as_vec3(), cell);
        self.last_drawn_triangles = visible.iter().map(|c| c.3 as u64 / 3).sum();
        cpu.culling = lap.us();
        let prepass = self.parts.iter().any(|p| p.prepass.is_some());
        // dynamic resolution: the tissue draws into the top left of its targets
        let (iw, ih) = self.internal_size();
        let mut enc = self.device.create_command_encoder(&Default::default());
        if prepass {
            // the depth alone first: the shading pass then shades each pixel once, the
            // nearest fragment (its depth test is Equal)
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("depth pre-pass"),
                color_attachments: &[],
                depth_stencil_attachment: super::depth_attachment(
                    &depth_view,
                    true,
                    wgpu::StoreOp::Store,
                ),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_viewport(0.0, 0.0, iw as f32, ih as f32, 0.0, 1.0);
            self.draw_chunks(&mut pass, &visible, true);
        }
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
                depth_stencil_attachment: super::depth_attachment(
                    &depth_view,
                    !prepass,
                    wgpu::StoreOp::Discard,
                ),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_viewport(0.0, 0.0, iw as f32, ih as f32, 0.0, 1.0);
            // the tube first: in retroflexion it is the nearest thing in view, and the early
            // depth test then rejects the wall behind it before it is shaded (after a depth
            // pre-pass too: the wall's Equal test fails where the tube is nearer)
            if let Some((p, vb, ib)) = &self.tube
                && tube_rings >= 2
            {
                pass.set_bind_group(0, &self.bind_groups[0], &[]);
                pass.set_pipeline(p);
                pass.set_vertex_buffer(0, vb.slice(..));
                pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..tube::index_count(tube_rings), 0, 0..1);
            }
            self.draw_chunks(&mut pass, &visible, false);
            // the lake's surface last, blended over the wall (a strip of two triangles)
            if let (true, Some(l)) = (lake_drawn, &self.lake) {
                pass.set_bind_group(0, &self.bind_groups[0], &[]);
                pass.set_pipeline(&l.pipeline);
                pass.set_vertex_buffer(0, l.vertices.slice(..));
                pass.draw(0..3, 0..1);
                pass.draw(1..4, 0..1);
            }
        }
        if let Some(post) = self.post.as_ref().filter(|_| lens) {
            let full = (self.options.width, self.options.height);
            // scaled: the lens pass (and the video processor's noise, sharpening and fringe)
            // at the internal size too, then one bilinear pass up to the output; their cost
            // per pixel of the output was most of a small frame's
            let upscale = self.upscale.as_ref().filter(|_| (iw, ih) != full);
            let mut video = self.video_uniform();
            if upscale.is_some() {
                // the fringe is given in pixels of the output
                video[2] *= iw as f32 / full.0 as f32;
            }
            post.set_video(&self.queue, video);
            post.set_view(&self.queue, (iw, ih), full);
            if let Some(amount) = self.smear {
                post.set_smear(
                    &self.queue,
                    amount as f32,
                    self.under_the_lake(world_from_tip.translation),
                );
            }
            let out = self.targets.colour.create_view(&Default::default());
            match (upscale, &self.targets.scaled) {
                (Some(up), Some(scaled)) => {
                    let mid = scaled.create_view(&Default::default());
                    {
                        let mut pass = colour_pass(&mut enc, &mid, "lens", wgpu::Color::BLACK);
                        pass.set_viewport(0.0, 0.0, iw as f32, ih as f32, 0.0, 1.0);
                        post.draw(&mut pass);
                    }
                    up.set_view(&self.queue, (iw, ih), full);
                    let mut pass = colour_pass(&mut enc, &out, "upscale", wgpu::Color::BLACK);
                    up.draw(&mut pass);
                }
                _ => {
                    let mut pass = colour_pass(&mut enc, &out, "lens", wgpu::Color::BLACK);
                    post.draw(&mut pass);
                }
            }
        }
        cpu.encode = lap.us();
        self.last_cpu = cpu;
        enc
    }

    /// The chunks to draw, as (distance² or 0, part, first index, index count): those in the
    /// frustum and, with a cell, in its visible set; a chunk wholly beyond the level of
    /// detail's distance from its coarse copy; nearest first over all the parts when asked
    /// (the early depth test then rejects what lies behind the near wall before it is
    /// shaded; parts drawn one after another would shade a far part's wall first).
    fn visible_chunks(
        &self,
        planes: &[glam::Vec4; 6],
        cam: glam::Vec3,
        cell: Option<usize>,
    ) -> Vec<(f32, usize, u32, u32)> {
        let lod2 = self.options.lod_beyond_mm.map(|d| d * d);
        let mut visible = Vec::new();
        for (pi, part) in self.parts.iter().enumerate() {
            let bits = cell.and_then(|c| part.visible.get(c));
            visible.extend(
                part.chunks
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| bits.is_none_or(|b| b[k / 64] >> (k % 64) & 1 == 1))
                    .filter(|(_, (_, _, lo, hi))| !culling::box_outside(planes, *lo, *hi))
                    .map(|(k, &(start, count, lo, hi))| {
                        let d = (cam - cam.clamp(lo, hi)).length_squared();
                        let (start, count) = match (lod2, part.lods.get(k)) {
                            (Some(l), Some(&coarse)) if d > l => coarse,
                            _ => (start, count),
                        };
                        let key = if self.options.front_to_back { d } else { 0.0 };
                        (key, pi, start, count)
                    }),
            );
        }
        if self.options.front_to_back {
            // stable: equally near chunks keep their part's order
            visible.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        visible
    }

    /// Draw the chunks: consecutive ranges of one part as one draw, the part's pipeline (its
    /// depth pre-pass pipeline for `prepass`) set when the part changes.
    fn draw_chunks(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        visible: &[(f32, usize, u32, u32)],
        prepass: bool,
    ) {
        let mut current: Option<usize> = None;
        let mut run: Option<(u32, u32)> = None;
        for &(_, pi, start, count) in visible {
            if current != Some(pi) {
                if let Some((a, b)) = run.take() {
                    pass.draw_indexed(a..b, 0, 0..1);
                }
                let part = &self.parts[pi];
                pass.set_bind_group(0, &self.bind_groups[part.group], &[]);
                match (&part.prepass, prepass) {
                    (Some(p), true) => pass.set_pipeline(p),
                    _ => pass.set_pipeline(&part.pipeline),
                }
                pass.set_vertex_buffer(0, part.vertices.slice(..));
                if let Some(d) = &part.deform {
                    pass.set_vertex_buffer(1, d.slice(..));
                }
                pass.set_index_buffer(part.indices.slice(..), wgpu::IndexFormat::Uint32);
                current = Some(pi);
            }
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

    /// [`Self::render`] with the scope's tube (§4.7) drawn where the scene enables it.
    pub fn render_view(
        &mut self,
        world_from_tip: &DAffine3,
        tube_curve: Option<&crate::scope::TubeCurve>,
        cpu_contact: bool,
    ) -> Result<Frame, RenderError> {
        let t0 = Instant::now();
        let mut enc = self.encode_frame(world_from_tip, tube_curve, true);
        let o = self.options;
        let (w, h) = (o.width, o.height);
        let row = padded_row(w, 4);
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.targets.colour,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.targets.readback,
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
        let mut lap = Lap::new();
        let cmd = enc.finish();
        self.last_cpu.encode += lap.us();
        self.queue.submit([cmd]);
        self.last_cpu.submit = lap.us();
        let read_collision = self.collision_region().is_some();
        let (collision_pixels, redout, waited) =
            self.read_collision(world_from_tip, cpu_contact)?;
        let collision_us = lap.us();
        let collision_ms = if read_collision {
            collision_us / 1e3
        } else {
            0.0
        };
        self.last_cpu.redout = collision_us - waited;
        // the rows copied straight out of the mapped buffer, without their padding
        let (mut image, colour_wait) =
            super::read_back_with(&self.device, &self.targets.readback, |data| {
                let mut image = image::RgbaImage::new(w, h);
                for y in 0..h as usize {
                    let src = &data[y * row as usize..y * row as usize + w as usize * 4];
                    image.as_mut()[y * w as usize * 4..(y + 1) * w as usize * 4]
                        .copy_from_slice(src);
                }
                image
            })?;
        if redout {
            // §4.6: "make the screen red", as the lens pass draws it (its glow in the field's
            // mask) where the scene has the lens, else the whole frame
            if self
                .redout_frame
                .as_ref()
                .is_none_or(|red| red.dimensions() != (w, h))
            {
                let lens = self.post.is_some();
                let o = &self.options;
                let field = (self.effects.has(Effect::Vignette))
                    .then_some((o.vignette_radius, o.vignette_edge));
                let distort = (self.effects.has(Effect::LensDistortion))
                    .then_some((o.distortion_k, w as f32 / h as f32));
                self.redout_frame = Some(image::RgbaImage::from_fn(w, h, |x, y| {
                    let p = twin::pixel_to_point(x, y, w, h);
                    image::Rgba(if lens {
                        twin::redout_pixel(p, distort, field, o.octagon)
                    } else {
                        REDOUT_RGBA
                    })
                }));
            }
            if let Some(red) = &self.redout_frame {
                image.copy_from_slice(red.as_raw());
            }
        }
        // (the copy out of the mapped buffer into the image, and red-out's fill)
        self.last_cpu.copy_out = lap.us() - colour_wait;
        self.last_cpu.wait = waited + colour_wait;
        Ok(Frame {
            image,
            redout,
            collision_pixels,
            ms: t0.elapsed().as_secs_f64() * 1e3,
            collision_ms,
            internal: self.internal_size(),
        })
    }
}

/// Microseconds since the last lap (a frame's steps, `CpuSteps`).
struct Lap(Instant);

impl Lap {
    fn new() -> Self {
        Self(Instant::now())
    }

    fn us(&mut self) -> f64 {
        let now = Instant::now();
        let us = now.duration_since(self.0).as_secs_f64() * 1e6;
        self.0 = now;
        us
    }
}
