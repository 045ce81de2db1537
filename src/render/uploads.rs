//! What the renderer uploads once: the tissue's vertex and index buffers (§5.1's parts, in
//! chunks) and the textures the scene's effects use, each with its mip chain.

use super::*;

/// The levels of a mip chain down to 1×1 by 2×2 box filtering (the textures tile, so the
/// box wraps at odd sizes), concatenated level by level: the count and the bytes.
pub(super) fn mip_chain(w: u32, h: u32, rgba: &[u8]) -> (u32, Vec<u8>) {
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

/// The centre of the scene's box: world positions are uploaded relative to it, so f32 keeps
/// its digits far from the origin.
pub(super) fn scene_origin(scene: &BakedScene) -> DVec3 {
    if scene.vertices.is_empty() {
        return DVec3::ZERO;
    }
    let (lo, hi) = scene.vertices.iter().fold(
        (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
        |(lo, hi), v| {
            let p = glam::Vec3::from(v.position).as_dvec3();
            (lo.min(p), hi.max(p))
        },
    );
    (lo + hi) * 0.5
}

/// One of §5.1's parts on the GPU, before its pipeline is made.
pub(super) struct UploadedMesh {
    pub fat: bool,
    pub region: layout::Region,
    pub film: bool,
    /// Which lesion reaches its triangles (`layout::Part::lesion`).
    pub lesion: u8,
    /// `layout::Part::zline_max_mm`.
    pub zline_max_mm: f32,
    /// The moving wall's attribute (slot 1), when the case deforms the wall.
    pub deform: Option<wgpu::Buffer>,
    pub stride: usize,
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub chunks: Vec<Chunk>,
    /// Per cell of the scene's potentially visible sets, a bit per chunk (empty: draw all).
    pub visible: Vec<Vec<u64>>,
    pub lods: Vec<(u32, u32)>,
    /// Indices of the full-detail list (the coarse copies follow it).
    pub full_indices: u32,
    pub vertex_count: usize,
}

/// §5.1: the parts to draw, each in Morton order of its triangles' centroids, cut into
/// chunks with bounding boxes (each frame draws only the chunks in the view frustum: most of
/// the tract is behind the camera or beside it), with a coarse copy of each chunk when the
/// level of detail is on.
pub(super) fn mesh_parts(
    device: &wgpu::Device,
    scene: &BakedScene,
    origin: DVec3,
    options: &RenderOptions,
    bytes: &mut GpuBytes,
) -> Vec<UploadedMesh> {
    use wgpu::util::DeviceExt;
    let mut shifted = scene.vertices.clone();
    for v in &mut shifted {
        v.position = (glam::Vec3::from(v.position).as_dvec3() - origin)
            .as_vec3()
            .to_array();
    }
    // the triangles in a lesion's footprint, when the scene places any
    let lesion: Vec<u8> = if scene.meta.lesions.is_empty() {
        Vec::new()
    } else {
        use rayon::prelude::*;
        scene
            .triangles
            .par_iter()
            .map(|t| {
                let c = t.map(|i| {
                    scene
                        .vertices
                        .get(i as usize)
                        .map(|v| glam::Vec3::from(v.position).as_dvec3())
                        .unwrap_or(DVec3::ZERO)
                });
                let down = scene.meta.patient.down();
                let mut reached = scene
                    .meta
                    .lesions
                    .iter()
                    .enumerate()
                    .filter(|(_, l)| crate::scene::lesions::shades_triangle(l, down, c))
                    .map(|(k, _)| k as u8 + 1);
                match (reached.next(), reached.next()) {
                    (None, _) => 0,
                    (Some(k), None) => k,
                    (Some(_), Some(_)) => layout::SEVERAL_LESIONS,
                }
            })
            .collect()
    };
    // the moving wall (insufflation, peristalsis): each vertex's offset from its centre-line
    // point and that point's arc length, for the vertex shader
    let deform: Vec<[f32; 5]> = match scene
        .meta
        .case
        .deforms()
        .then(|| crate::case::Deform::new(&scene.meta.centerline))
        .flatten()
    {
        Some(d) => {
            let positions: Vec<[f32; 3]> = scene.vertices.iter().map(|v| v.position).collect();
            d.attributes(&positions, &scene.vertex_fold_mm)
        }
        None => Vec::new(),
    };
    // how far the widest shape moves a wall point per mm from the line (ring only contracts)
    let widest = scene
        .meta
        .case
        .insufflation
        .map(|i| i.widening)
        .unwrap_or(0.0) as f32;
    let mesh_parts = layout::parts(
        &shifted,
        &scene.triangles,
        &scene.triangle_ring,
        &lesion,
        &deform,
        scene.meta.effects.has(Effect::LappedBlending),
        options.layout,
        layout::Split {
            zline_blend_mm: (scene.meta.effects.has(Effect::Zline) && options.tissue_parts)
                .then_some(scene.meta.zline.blend_mm as f32),
            film: scene.meta.effects.has(Effect::Mucous) && options.tissue_parts,
            duodenum_mm: scene
                .meta
                .duodenum_from_zline_mm()
                .filter(|_| options.tissue_parts)
                .map(|d| d as f32),
        },
    );
    let mut out = Vec::new();
    for part in &mesh_parts {
        let (mut idx, mut chunks, order) =
            culling::chunk_triangles(&part.positions, &part.triangles);
        if !part.deform.is_empty() {
            // a moving wall: each chunk's box grown by the most its vertices can move out
            for c in chunks.iter_mut() {
                let grow = idx[c.0 as usize..(c.0 + c.1) as usize]
                    .iter()
                    .map(|&i| {
                        let d = part.deform[i as usize];
                        glam::Vec3::new(d[0], d[1], d[2]).length() * (1.0 + widest) * (1.0 + d[4])
                            - glam::Vec3::new(d[0], d[1], d[2]).length()
                    })
                    .fold(0.0f32, f32::max);
                c.2 -= glam::Vec3::splat(grow);
                c.3 += glam::Vec3::splat(grow);
            }
        }
        // the visible sets hold for the wall at rest only: a moving wall draws every chunk in
        // the frustum
        let visible = match (
            &scene.visibility,
            options.visibility,
            part.deform.is_empty(),
        ) {
            (Some(vis), true, true) => {
                culling::chunk_visibility(vis, &part.source, &order, chunks.len())
            }
            _ => Vec::new(),
        };
        let full_indices = idx.len() as u32;
        // off, the level of detail costs nothing
        let lods = match options.lod_beyond_mm {
            Some(_) => {
                culling::lod_chunks(&part.positions, &mut idx, &chunks, options.lod_error_mm)
            }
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
        let deform = (!part.deform.is_empty()).then(|| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vertices (moving wall)"),
                contents: bytemuck::cast_slice(&part.deform),
                usage: wgpu::BufferUsages::VERTEX,
            })
        });
        bytes.vertices += vertices.size() + deform.as_ref().map(|d| d.size()).unwrap_or(0);
        bytes.indices += indices.size();
        out.push(UploadedMesh {
            fat: part.fat,
            region: part.region,
            film: part.film,
            lesion: part.lesion,
            zline_max_mm: part.zline_max_mm,
            deform,
            stride: part.stride,
            vertices,
            indices,
            chunks,
            visible,
            lods,
            full_indices,
            vertex_count: part.vertex_count(),
        });
    }
    out
}

/// The textures the scene's effects read, as (binding, view): the scene's own tissue always
/// (binding 2; stomach unless its [material] says otherwise), the others only where the
/// scene enables their effect (shaders::TEXTURE_PIECES). A disabled effect's texture is
/// neither uploaded nor bound, and its shader piece declares none.
pub(super) fn textures(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    scene: &BakedScene,
    bytes: &mut GpuBytes,
) -> Vec<(u32, wgpu::TextureView)> {
    let m = &scene.meta.material;
    let gloss = format!("gloss_{}", m.gloss_map);
    let effects = &scene.meta.effects;
    use crate::scene::textures as tx;
    let mut wanted: Vec<(u32, &str, bool)> = vec![(2, m.tissue_texture(effects), true)];
    for p in &shaders::TEXTURE_PIECES {
        if effects.has(p.effect) {
            wanted.push(match p.effect {
                Effect::Zline => (p.binding, tx::OESOPHAGUS, true),
                Effect::Mucous => (p.binding, tx::MUCOUS, true),
                Effect::NormalMap => (p.binding, tx::NORMAL_MAP, false),
                _ => (p.binding, gloss.as_str(), false),
            });
        }
    }
    wanted
        .into_iter()
        .map(|(binding, name, srgb)| {
            (
                binding,
                upload_texture(device, queue, scene, name, srgb, bytes),
            )
        })
        .collect()
}

/// One texture of the scene with its mip chain (distant wall is sampled from a level its
/// size, not aliased); a texture the bake did not make is one white texel.
fn upload_texture(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    scene: &BakedScene,
    name: &str,
    srgb: bool,
    bytes: &mut GpuBytes,
) -> wgpu::TextureView {
    use wgpu::util::DeviceExt;
    let tex = scene.texture(name).filter(|t| {
        t.width > 0 && t.height > 0 && t.rgba.len() == (t.width * t.height * 4) as usize
    });
    let uploaded = tex.is_some();
    let (tw, th, data) = match tex {
        Some(t) => (t.width, t.height, t.rgba),
        None => (1, 1, vec![255u8; 4]),
    };
    let format = if srgb {
        wgpu::TextureFormat::Rgba8UnormSrgb
    } else {
        wgpu::TextureFormat::Rgba8Unorm
    };
    let (levels, data) = mip_chain(tw, th, &data);
    let t = device.create_texture_with_data(
        queue,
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
    t.create_view(&Default::default())
}

/// Group 0 of the tissue and tube shaders: the frame's uniform (binding 0), the sampler (1)
/// and the textures; returns its layout, the groups and the uniform buffer. The first group
/// binds each texture where it belongs; with the Z-line's oesophagus texture (binding 3) a
/// second one binds it as the tissue (binding 2) too, for the part wholly above the
/// junction ([`layout::Region::Oesophagus`]).
/// The lesions' uniform (shaders/effect/lesions.wgsl `Lesions`), when the scene places any:
/// written once, the lesions do not move (their bleeding's time is the frame's).
pub(super) fn lesions(
    device: &wgpu::Device,
    scene: &BakedScene,
    origin: DVec3,
    bytes: &mut GpuBytes,
) -> Option<wgpu::Buffer> {
    use wgpu::util::DeviceExt;
    if scene.meta.lesions.is_empty() {
        return None;
    }
    let data = lesion_uniform(&scene.meta.lesions, origin, scene.meta.patient.down());
    let b = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("lesions"),
        contents: bytemuck::cast_slice(&data),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    bytes.textures.push(("lesions (uniform)".into(), b.size()));
    Some(b)
}

/// The lesions' uniform as floats: a count, then per lesion its centre and radius, axis and
/// kind, downhill direction and relief (16 + 8 × 48 bytes).
pub fn lesion_uniform(
    placed: &[crate::scene::lesions::Placed],
    origin: DVec3,
    down_world: DVec3,
) -> Vec<f32> {
    let mut out = vec![0f32; 4 + crate::scene::lesions::MAX_LESIONS * 12];
    out[0] = f32::from_bits(placed.len().min(crate::scene::lesions::MAX_LESIONS) as u32);
    for (k, l) in placed
        .iter()
        .take(crate::scene::lesions::MAX_LESIONS)
        .enumerate()
    {
        let c = l.centre() - origin;
        let axis = l.axis();
        let down = crate::scene::lesions::downhill(axis, down_world);
        let o = 4 + k * 12;
        out[o..o + 12].copy_from_slice(&[
            c.x as f32,
            c.y as f32,
            c.z as f32,
            l.radius_mm as f32,
            axis.x as f32,
            axis.y as f32,
            axis.z as f32,
            l.kind.code() as f32,
            down.x as f32,
            down.y as f32,
            down.z as f32,
            l.relief_mm as f32,
        ]);
    }
    out
}

pub(super) fn bind_group(
    device: &wgpu::Device,
    textures: &[(u32, wgpu::TextureView)],
    lesions: Option<&wgpu::Buffer>,
) -> (wgpu::BindGroupLayout, Vec<wgpu::BindGroup>, wgpu::Buffer) {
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
    let entries: Vec<_> = [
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
    .chain(textures.iter().map(|(b, _)| tex_entry(*b)))
    .chain(lesions.map(|_| wgpu::BindGroupLayoutEntry {
        binding: super::shaders::LESIONS_BINDING,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }))
    .collect();
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("scene"),
        entries: &entries,
    });
    let mut group = vec![
        wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.as_entire_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 1,
            resource: wgpu::BindingResource::Sampler(&sampler),
        },
    ];
    if let Some(b) = lesions {
        group.push(wgpu::BindGroupEntry {
            binding: super::shaders::LESIONS_BINDING,
            resource: b.as_entire_binding(),
        });
    }
    let oesophagus = textures.iter().find(|(b, _)| *b == 3).map(|(_, v)| v);
    let mut groups = Vec::new();
    for tissue in std::iter::once(None).chain(oesophagus.map(Some)) {
        let mut entries = group.clone();
        for (binding, v) in textures {
            let v = match tissue {
                Some(o) if *binding == 2 => o,
                _ => v,
            };
            entries.push(wgpu::BindGroupEntry {
                binding: *binding,
                resource: wgpu::BindingResource::TextureView(v),
            });
        }
        groups.push(device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(if tissue.is_some() {
                "scene (oesophagus as the tissue)"
            } else {
                "scene"
            }),
            layout: &layout,
            entries: &entries,
        }));
    }
    (layout, groups, uniform)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
