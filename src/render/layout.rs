//! Vertex layouts on the GPU (thesis §5.1), pure: what the renderer uploads.
//!
//! §5.1 weighs two layouts for the lapped textures' second UV set and blend factor, which only
//! the border triangles of the patches need: **one pass**, every vertex carrying them ([`Fat`],
//! 68 bytes), one pipeline; or **two passes**, the border triangles from fat vertices and the
//! rest from [`Slim`] ones (56 bytes), two pipelines sharing the depth buffer. A scene without
//! lapped blending needs neither attribute: all its vertices are slim, in one pass.
//! The `patch` of the baked vertex is never uploaded (the shader does not read it).

use crate::scene::BakedVertex;

/// A vertex of the own patch only (shader locations 0-3, 6, 7: `vs_slim`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Slim {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub tangent: [f32; 4],
    pub uv0: [f32; 2],
    pub mucous: f32,
    pub zline_mm: f32,
}

/// A slim vertex and the lapped textures' second UV set and blend factor after it (shader
/// locations 4 and 5: every location 0-7).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Fat {
    pub slim: Slim,
    pub uv1: [f32; 2],
    pub blend: f32,
}

impl From<&BakedVertex> for Slim {
    fn from(v: &BakedVertex) -> Self {
        Self {
            position: v.position,
            normal: v.normal,
            tangent: v.tangent,
            uv0: v.uv0,
            mucous: v.mucous,
            zline_mm: v.zline_mm,
        }
    }
}

impl From<&BakedVertex> for Fat {
    fn from(v: &BakedVertex) -> Self {
        Self {
            slim: v.into(),
            uv1: v.uv1,
            blend: v.blend,
        }
    }
}

/// Which of §5.1's layouts the renderer uses when the scene enables lapped blending.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VertexLayout {
    /// Every vertex fat, one pipeline.
    OnePass,
    /// Border triangles fat, the rest slim; two pipelines, one depth buffer. The default:
    /// the same frame, and the interior's fragments skip the neighbour patch's fetches
    /// (docs/PERFORMANCE.md, "The frame at display rate").
    #[default]
    TwoPass,
}

/// Which tissue a part's fragments show, when the scene has a Z-line (§4.8): a triangle
/// whose three corners lie beyond the junction's blend band on one side shows only that
/// side's tissue everywhere (its fragments' weights are exactly 0 or 1), so its pipeline
/// fetches one texture, not both (issue 12 §2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Region {
    /// No Z-line, or the triangle touches the band: the shader weighs both tissues.
    Band,
    /// Wholly below the band: the scene's own tissue only.
    Own,
    /// Wholly above it: the oesophagus's tissue only.
    Oesophagus,
}

/// The region of a triangle with Z-line coordinates `mm` for a band `blend_mm` wide
/// (shaders/scene.wgsl's zline_weight: 1 from `blend_mm / 2` on, 0 up to `-blend_mm / 2`;
/// with no width, 1 from 0 on).
pub fn region(mm: [f32; 3], blend_mm: f32) -> Region {
    let (lo, hi) = (mm[0].min(mm[1]).min(mm[2]), mm[0].max(mm[1]).max(mm[2]));
    let half = blend_mm.max(0.0) / 2.0;
    if blend_mm > 0.0 {
        if lo >= half {
            return Region::Own;
        }
        if hi <= -half {
            return Region::Oesophagus;
        }
    } else {
        if lo >= 0.0 {
            return Region::Own;
        }
        if hi < 0.0 {
            return Region::Oesophagus;
        }
    }
    Region::Band
}

/// The vertices one pipeline draws, as bytes, with their triangles (indices into them) and
/// positions (for culling).
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// Fat: the pipeline reads the second UV set and the blend factor.
    pub fat: bool,
    /// The tissue its fragments show.
    pub region: Region,
    /// Whether the mucous film may cover it (false: its pipeline folds the film away).
    pub film: bool,
    /// Which lesion's colour may reach its triangles: 0 none (its pipeline evaluates no
    /// lesion), k + 1 the k-th only, [`SEVERAL_LESIONS`] more than one.
    pub lesion: u8,
    pub bytes: Vec<u8>,
    /// The moving wall's attribute of each vertex (offset from its centre-line point, that
    /// point's arc length), when the scene's case deforms the wall (empty: it does not).
    pub deform: Vec<[f32; 5]>,
    pub stride: usize,
    pub positions: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Each triangle's index in the scene's triangles.
    pub source: Vec<u32>,
    /// The highest Z-line coordinate of its vertices (how far past the Z-line it reaches:
    /// the duodenum's lining is folded away from the parts that stop short of it).
    pub zline_max_mm: f32,
}

impl Part {
    /// The triangles `keep` selects, with only the vertices they use (renumbered).
    fn of(
        vertices: &[BakedVertex],
        triangles: &[([u32; 3], u32)],
        keep: &[bool],
        fat: bool,
        region: Region,
        film: bool,
        lesion: u8,
        deform: &[[f32; 5]],
    ) -> Self {
        let mut new_index = vec![u32::MAX; vertices.len()];
        let mut used = Vec::new();
        let mut tris = Vec::new();
        let mut source = Vec::new();
        for ((t, from), k) in triangles.iter().zip(keep) {
            if !*k {
                continue;
            }
            source.push(*from);
            tris.push(t.map(|i| {
                let slot = &mut new_index[i as usize];
                if *slot == u32::MAX {
                    *slot = used.len() as u32;
                    used.push(i as usize);
                }
                *slot
            }));
        }
        let bytes = if fat {
            let v: Vec<Fat> = used.iter().map(|&i| Fat::from(&vertices[i])).collect();
            bytemuck::cast_slice(&v).to_vec()
        } else {
            let v: Vec<Slim> = used.iter().map(|&i| Slim::from(&vertices[i])).collect();
            bytemuck::cast_slice(&v).to_vec()
        };
        Self {
            fat,
            region,
            film,
            lesion,
            bytes,
            deform: if deform.is_empty() {
                Vec::new()
            } else {
                used.iter()
                    .map(|&i| deform.get(i).copied().unwrap_or_default())
                    .collect()
            },
            stride: if fat {
                std::mem::size_of::<Fat>()
            } else {
                std::mem::size_of::<Slim>()
            },
            positions: used.iter().map(|&i| vertices[i].position).collect(),
            triangles: tris,
            source,
            zline_max_mm: used
                .iter()
                .map(|&i| vertices[i].zline_mm)
                .fold(f32::NEG_INFINITY, f32::max),
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }
}

/// [`Part::lesion`] of triangles more than one lesion reaches.
pub const SEVERAL_LESIONS: u8 = 255;

/// How far [`parts`] splits the mesh by what its fragments show.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Split {
    /// The Z-line's blend band (mm): each part split by [`Region`].
    pub zline_blend_mm: Option<f32>,
    /// The triangles with no mucous film (every corner's baked weight 0, so every fragment's
    /// is 0 and the film covers nothing: shaders/scene.wgsl `mucous_cover`) split off, for a
    /// pipeline that fetches no mucous texture.
    pub film: bool,
    /// Where the duodenum's lining begins in the Z-line coordinate (issue 21): the triangles
    /// with a corner past it split off, so that only their pipeline weighs the lining.
    pub duodenum_mm: Option<f32>,
}

/// The parts to draw: with lapped blending, one fat part ([`VertexLayout::OnePass`]) or the
/// border triangles (`ring > 0`) fat and the others slim ([`VertexLayout::TwoPass`]); without
/// it, one slim part. Each is split further as `split` says (by [`Region`] across the
/// Z-line's band, and by whether the mucous film can cover it; empty parts left out). The
/// triangles `lesion` marks (which lesion reaches them, as [`Part::lesion`]; empty: none) go
/// to parts of their own, one for each lesion.
/// `deform` (one per vertex; empty: none) is the moving wall's attribute, carried along.
/// Triangles with an index out of range are dropped.
pub fn parts(
    vertices: &[BakedVertex],
    triangles: &[[u32; 3]],
    ring: &[u8],
    lesion: &[u8],
    deform: &[[f32; 5]],
    lapped: bool,
    layout: VertexLayout,
    split: Split,
) -> Vec<Part> {
    // the valid triangles, each with whether it is on a patch border
    let (valid, border): (Vec<([u32; 3], u32)>, Vec<bool>) = triangles
        .iter()
        .zip(0..)
        .filter(|(t, _)| t.iter().all(|i| (*i as usize) < vertices.len()))
        .map(|(t, k)| ((*t, k as u32), ring.get(k).is_some_and(|r| *r > 0)))
        .unzip();
    let all = vec![true; valid.len()];
    let groups = match (lapped, layout) {
        (false, _) => vec![(all, false)],
        (true, VertexLayout::OnePass) => vec![(all, true)],
        (true, VertexLayout::TwoPass) => {
            let interior: Vec<bool> = border.iter().map(|b| !b).collect();
            vec![(border, true), (interior, false)]
        }
    };
    let regions: Vec<Region> = valid
        .iter()
        .map(|(t, _)| match split.zline_blend_mm {
            Some(b) => region(t.map(|i| vertices[i as usize].zline_mm), b),
            None => Region::Band,
        })
        .collect();
    let filmed: Vec<bool> = valid
        .iter()
        .map(|(t, _)| !split.film || t.iter().any(|&i| vertices[i as usize].mucous > 0.0))
        .collect();
    let on_lesion: Vec<u8> = valid
        .iter()
        .map(|(_, k)| lesion.get(*k as usize).copied().unwrap_or(0))
        .collect();
    let past: Vec<bool> = valid
        .iter()
        .map(|(t, _)| {
            split
                .duodenum_mm
                .is_some_and(|d| t.iter().any(|&i| vertices[i as usize].zline_mm > d))
        })
        .collect();
    let mut lesion_ids: Vec<u8> = on_lesion.clone();
    lesion_ids.push(0);
    lesion_ids.sort_unstable();
    lesion_ids.dedup();
    let mut out = Vec::new();
    for (keep, fat) in groups {
        for r in [Region::Own, Region::Band, Region::Oesophagus] {
            for film in [true, false] {
                for &les in &lesion_ids {
                    for duodenal in [false, true] {
                        let k: Vec<bool> = (0..valid.len())
                            .map(|t| {
                                keep[t]
                                    && regions[t] == r
                                    && filmed[t] == film
                                    && on_lesion[t] == les
                                    && past[t] == duodenal
                            })
                            .collect();
                        // (unsplit, each layout's parts are there even when empty)
                        let unsplit = split == Split::default()
                            && r == Region::Band
                            && film
                            && les == 0
                            && !duodenal;
                        if unsplit || k.iter().any(|k| *k) {
                            out.push(Part::of(vertices, &valid, &k, fat, r, film, les, deform));
                        }
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`parts`] of a scene without lesions and without a moving wall.
    fn plain(
        v: &[BakedVertex],
        t: &[[u32; 3]],
        ring: &[u8],
        lapped: bool,
        layout: VertexLayout,
        split: Split,
    ) -> Vec<Part> {
        parts(v, t, ring, &[], &[], lapped, layout, split)
    }

    /// [`plain`] without lapped blending or rings, in two passes: how `split` alone divides.
    fn split_only(v: &[BakedVertex], t: &[[u32; 3]], split: Split) -> Vec<Part> {
        plain(v, t, &vec![0; t.len()], false, VertexLayout::TwoPass, split)
    }
    use proptest::prelude::*;

    #[test]
    fn the_gpu_vertices_are_68_and_56_bytes() {
        assert_eq!(std::mem::size_of::<Fat>(), 68);
        assert_eq!(std::mem::size_of::<Slim>(), 56);
    }

    fn vertex(k: u32) -> BakedVertex {
        BakedVertex {
            position: [k as f32, (k * 3 % 7) as f32, 1.0],
            uv0: [k as f32 * 0.1, 0.0],
            uv1: [0.0, k as f32 * 0.1],
            blend: if k.is_multiple_of(2) { 0.5 } else { 1.0 },
            zline_mm: k as f32 - 3.0,
            ..bytemuck::Zeroable::zeroed()
        }
    }

    proptest! {
        #[test]
        fn two_pass_draws_every_triangle_once_with_the_same_corners(
            tris in prop::collection::vec((0u32..40, 0u32..40, 0u32..40, 0u8..3), 0..120)
        ) {
            let v: Vec<BakedVertex> = (0..40).map(vertex).collect();
            let t: Vec<[u32; 3]> = tris.iter().map(|x| [x.0, x.1, x.2]).collect();
            let ring: Vec<u8> = tris.iter().map(|x| x.3).collect();
            let parts = plain(&v, &t, &ring, true, VertexLayout::TwoPass, Split::default());
            prop_assert_eq!(parts.len(), 2);
            let (fat, slim) = (&parts[0], &parts[1]);
            prop_assert!(fat.fat && !slim.fat);
            prop_assert_eq!(fat.bytes.len(), fat.vertex_count() * 68);
            prop_assert_eq!(slim.bytes.len(), slim.vertex_count() * 56);
            // the border part holds exactly the ringed triangles, the other the rest, in order,
            // each corner at the same place
            let corners = |p: &Part| -> Vec<[[f32; 3]; 3]> {
                p.triangles.iter().map(|t| t.map(|i| p.positions[i as usize])).collect()
            };
            let want = |b: bool| -> Vec<[[f32; 3]; 3]> {
                t.iter().zip(&ring).filter(|(_, r)| (**r > 0) == b)
                    .map(|(t, _)| t.map(|i| v[i as usize].position)).collect()
            };
            prop_assert_eq!(corners(fat), want(true));
            prop_assert_eq!(corners(slim), want(false));
            // only used vertices are uploaded
            for p in &parts {
                let mut used = vec![false; p.vertex_count()];
                for t in &p.triangles { for &i in t { used[i as usize] = true; } }
                prop_assert!(used.iter().all(|u| *u));
            }
            // and the fat part carries the blend factors of its corners
            let blends: Vec<Fat> = fat.bytes.chunks_exact(68).map(bytemuck::pod_read_unaligned).collect();
            for (tri, src) in fat.triangles.iter().zip(t.iter().zip(&ring).filter(|(_, r)| **r > 0)) {
                for k in 0..3 {
                    prop_assert_eq!(blends[tri[k] as usize].blend, v[src.0[k] as usize].blend);
                }
            }
        }
    }

    #[test]
    fn the_zline_splits_each_part_by_the_tissue_its_fragments_show() {
        // a band 4 mm wide: from 2 mm on the own tissue, up to -2 mm the oesophagus's
        assert_eq!(region([2.0, 5.0, 9.0], 4.0), Region::Own);
        assert_eq!(region([1.99, 5.0, 9.0], 4.0), Region::Band);
        assert_eq!(region([-2.0, -5.0, -9.0], 4.0), Region::Oesophagus);
        assert_eq!(region([-2.0, -5.0, 0.0], 4.0), Region::Band);
        // no width: a step at 0, which belongs to the own tissue
        assert_eq!(region([0.0, 1.0, 2.0], 0.0), Region::Own);
        assert_eq!(region([-0.1, -1.0, -2.0], 0.0), Region::Oesophagus);
        assert_eq!(region([-0.1, 1.0, 2.0], 0.0), Region::Band);
        // vertex k has zline_mm k - 3: triangles below, across and above the band
        let v: Vec<BakedVertex> = (0..12).map(vertex).collect();
        let t = vec![[0, 1, 2], [2, 3, 4], [8, 9, 10], [9, 10, 11], [1, 2, 3]];
        let p = plain(
            &v,
            &t,
            &[0, 1, 0, 1, 0],
            true,
            VertexLayout::TwoPass,
            Split {
                zline_blend_mm: Some(2.0),
                film: false,
                duodenum_mm: None,
            },
        );
        let found: Vec<(bool, Region, Vec<u32>)> = p
            .iter()
            .map(|p| (p.fat, p.region, p.source.clone()))
            .collect();
        assert_eq!(
            found,
            vec![
                (true, Region::Own, vec![3]),
                (true, Region::Band, vec![1]),
                (false, Region::Own, vec![2]),
                (false, Region::Band, vec![4]),
                (false, Region::Oesophagus, vec![0]),
            ]
        );
    }

    #[test]
    fn triangles_past_the_pylorus_are_split_off_and_know_how_far_they_reach() {
        // issue 21: vertex k has zline_mm k - 3; the duodenum's lining from 4 mm on: only the
        // triangles with a corner past it are in the part whose pipeline weighs the lining
        let v: Vec<BakedVertex> = (0..12).map(vertex).collect();
        let t = vec![[0, 1, 2], [5, 6, 7], [6, 7, 8], [9, 10, 11]];
        let p = split_only(
            &v,
            &t,
            Split {
                duodenum_mm: Some(4.0),
                ..Split::default()
            },
        );
        let found: Vec<(Vec<u32>, f32)> = p
            .iter()
            .map(|p| (p.source.clone(), p.zline_max_mm))
            .collect();
        assert_eq!(found, vec![(vec![0, 1], 4.0), (vec![2, 3], 8.0)]);
    }

    #[test]
    fn triangles_the_film_cannot_cover_are_split_off() {
        // vertex k has mucous weight 0 for k < 6, then 0.5
        let mut v: Vec<BakedVertex> = (0..12).map(vertex).collect();
        for (k, x) in v.iter_mut().enumerate() {
            x.mucous = if k < 6 { 0.0 } else { 0.5 };
        }
        let t = vec![[0, 1, 2], [4, 5, 6], [8, 9, 10], [1, 3, 5]];
        let film = Split {
            film: true,
            ..Split::default()
        };
        let p = split_only(&v, &t, film);
        let found: Vec<(bool, Vec<u32>)> = p.iter().map(|p| (p.film, p.source.clone())).collect();
        // one corner with film is enough for the part that weighs it
        assert_eq!(found, vec![(true, vec![1, 2]), (false, vec![0, 3])]);
        // not asked: one part, which weighs the film as the scene says
        let p = split_only(&v, &t, Split::default());
        assert_eq!((p.len(), p[0].film), (1, true));
    }

    #[test]
    fn without_lapped_blending_every_vertex_is_slim_and_bad_indices_are_dropped() {
        let v: Vec<BakedVertex> = (0..4).map(vertex).collect();
        let t = vec![[0, 1, 2], [1, 2, 9], [1, 2, 3]];
        let ringed = |lapped, layout| plain(&v, &t, &[1, 1, 0], lapped, layout, Split::default());
        let p = ringed(false, VertexLayout::TwoPass);
        assert_eq!(p.len(), 1);
        assert!(!p[0].fat);
        assert_eq!(p[0].triangles.len(), 2);
        assert_eq!(p[0].bytes.len(), 4 * 56);
        // each kept triangle knows where it came from in the scene
        assert_eq!(p[0].source, [0, 2]);
        let one = ringed(true, VertexLayout::OnePass);
        assert_eq!((one.len(), one[0].bytes.len()), (1, 4 * 68));
        // the ring of the dropped triangle does not shift onto the next one
        let two = ringed(true, VertexLayout::TwoPass);
        assert_eq!((two[0].triangles.len(), two[1].triangles.len()), (1, 1));
    }
}
