//! Lapped-texture patches (thesis §4.2, Algorithms 2-4, after Praun et al.): the surface is
//! cut into nearly flat, nearly circular patches, each textured by projecting it into the
//! plane of its seed triangle; border triangles get a second UV set and blend factors
//! (§4.2.3-4.2.4); vertices are duplicated where patches meet (§4.2.5).
//!
//! Where the thesis is loose we decide, and say so here:
//! - Algorithm 4 counts "distortion" in BFS levels: once the first neighbour fails the
//!   inclusion test, the patch stops being circular and may grow `distortion_tolerance` more
//!   levels. Only neighbours that pass the inclusion test (Algorithm 2) join.
//! - Each patch gets a random rotation and offset of its texture frame (from the scene seed):
//!   the thesis projects every patch onto the same texture centre, which repeats visibly.
//! - A ring of border triangles (§4.2.4) is every triangle with a corner on another patch,
//!   not only those sharing an edge with it: a triangle that touches the other patch at one
//!   corner would otherwise show a seam along its edges. The blend factor α of a corner is
//!   0.5 on the patch boundary and 1.0 one ring in (the thesis's 0.5 shared / 1.0 far); with
//!   the two-ring option of Chapter 7 it is 0.5, 0.75, 1.0 over two rings.
//! - Single-triangle patches are merged into the largest neighbouring patch (§5.1).

use super::mesh::{Incidence, Mesh};
use super::topology::NO_NEIGHBOUR;
use glam::{DVec2, DVec3};
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// No patch (no second UV set).
pub const NO_PATCH: u32 = u32::MAX;

/// A UV stretch that cannot be measured (the triangle projects to a line) is reported as this.
pub const STRETCH_CAP: f64 = 1.0e3;

/// The lapped-texture section of the scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LappedParams {
    /// Algorithm 2: a triangle joins when the angle between its normal and the seed's is
    /// below 90° − tolerance.
    pub angle_tolerance_deg: f64,
    /// Algorithm 4: BFS levels a patch may grow after it stops being circular.
    pub distortion_tolerance: u32,
    /// Largest distance from the seed for a triangle to join, in mm (0 = no limit).
    pub max_patch_radius_mm: f64,
    /// Texture density on the surface.
    pub texels_per_mm: f64,
    /// Rings of blending at patch borders: 0 (off), 1 (thesis §4.2.4) or 2 (Chapter 7).
    pub blend_rings: u8,
    /// Merge single-triangle patches into their largest neighbour (§5.1).
    pub merge_single_patches: bool,
}

impl Default for LappedParams {
    fn default() -> Self {
        Self {
            angle_tolerance_deg: 30.0,
            distortion_tolerance: 2,
            max_patch_radius_mm: 30.0,
            texels_per_mm: 8.0,
            blend_rings: 1,
            merge_single_patches: true,
        }
    }
}

/// The plane a patch is projected into.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatchFrame {
    pub origin: DVec3,
    pub u_axis: DVec3,
    pub v_axis: DVec3,
    /// Texture units per mm (texels per mm / texture size).
    pub scale: f64,
    pub offset: DVec2,
}

impl PatchFrame {
    /// Texture coordinate of `p`: its projection into the seed plane (§4.2.2), in texture
    /// units. Computed from `p - origin` so a mesh far from the origin keeps its digits.
    pub fn uv(&self, p: DVec3) -> DVec2 {
        let d = p - self.origin;
        DVec2::new(d.dot(self.u_axis), d.dot(self.v_axis)) * self.scale + self.offset
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Patch {
    pub seed: u32,
    pub triangles: u32,
    pub frame: PatchFrame,
    /// §4.5: mucous is blended over this patch.
    pub mucous: bool,
}

/// The patch cover of a mesh.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Patches {
    pub patches: Vec<Patch>,
    /// The patch of every triangle.
    pub triangle_patch: Vec<u32>,
    pub single_patches_merged: usize,
}

/// Per-triangle blending assignment.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Borders {
    /// The neighbouring patch whose texture blends into this triangle, or [`NO_PATCH`].
    pub second: Vec<u32>,
    /// 0 = interior, 1 = first ring, 2 = second ring.
    pub ring: Vec<u8>,
}

/// One output vertex: a source vertex as seen by one patch (and one blending neighbour).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SplitVertex {
    pub source: u32,
    pub patch: u32,
    pub second: u32,
    pub blend: f32,
}

/// Vertices duplicated per (patch, blending neighbour) and triangles re-indexed onto them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Split {
    pub vertices: Vec<SplitVertex>,
    pub triangles: Vec<[u32; 3]>,
}

/// Seed normal: the face normal, or for a degenerate seed the mean of its vertex normals.
fn seed_normal(mesh: &Mesh, faces: &[Option<DVec3>], vnormals: &[DVec3], t: usize) -> DVec3 {
    faces[t].unwrap_or_else(|| {
        let tri = mesh.triangles[t];
        (vnormals[tri[0] as usize] + vnormals[tri[1] as usize] + vnormals[tri[2] as usize])
            .try_normalize()
            .unwrap_or(DVec3::Z)
    })
}

fn centroid(mesh: &Mesh, t: usize) -> DVec3 {
    let [a, b, c] = mesh.corners(t);
    (a + b + c) / 3.0
}

/// Algorithms 3 and 4: grow patches from seeds in a random order.
pub fn grow_patches(
    mesh: &Mesh,
    dual: &[[u32; 3]],
    faces: &[Option<DVec3>],
    vnormals: &[DVec3],
    params: &LappedParams,
    texture_size: u32,
    seed: u64,
) -> Patches {
    let nt = mesh.triangles.len();
    let mut order: Vec<u32> = (0..nt as u32).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7061_7463_6865_7321);
    order.shuffle(&mut rng);
    let cos_limit = params.angle_tolerance_deg.to_radians().sin(); // cos(90° - tol)
    let r2_limit = if params.max_patch_radius_mm > 0.0 {
        params.max_patch_radius_mm.powi(2)
    } else {
        f64::INFINITY
    };
    let scale = params.texels_per_mm / texture_size.max(1) as f64;
    let mut patch_of = vec![NO_PATCH; nt];
    let mut level = vec![0u32; nt];
    let mut patches: Vec<Patch> = Vec::new();
    let mut queue = std::collections::VecDeque::new();
    for &s in &order {
        let s = s as usize;
        if patch_of[s] != NO_PATCH {
            continue;
        }
        let p = patches.len() as u32;
        let ns = seed_normal(mesh, faces, vnormals, s);
        let origin = centroid(mesh, s);
        let (a0, b0) = ns.any_orthonormal_pair();
        let angle = rng.random::<f64>() * std::f64::consts::TAU;
        let (sn, cs) = angle.sin_cos();
        let frame = PatchFrame {
            origin,
            u_axis: a0 * cs + b0 * sn,
            v_axis: b0 * cs - a0 * sn,
            scale,
            offset: DVec2::new(rng.random::<f64>(), rng.random::<f64>()),
        };
        let mut count = 0u32;
        let mut circular = true;
        let mut break_level = 0u32;
        let mut distortion = 0u32;
        patch_of[s] = p;
        level[s] = 0;
        queue.clear();
        queue.push_back(s);
        while let Some(n) = queue.pop_front() {
            count += 1;
            if distortion >= params.distortion_tolerance {
                continue;
            }
            for &x in &dual[n] {
                if x == NO_NEIGHBOUR || patch_of[x as usize] != NO_PATCH {
                    continue;
                }
                let x = x as usize;
                let include = faces[x].is_none_or(|nx| nx.dot(ns) > cos_limit)
                    && centroid(mesh, x).distance_squared(origin) <= r2_limit;
                if include {
                    patch_of[x] = p;
                    level[x] = level[n] + 1;
                    queue.push_back(x);
                    if !circular {
                        distortion = distortion.max(level[x].saturating_sub(break_level));
                    }
                } else if circular {
                    circular = false;
                    break_level = level[n] + 1;
                }
            }
        }
        patches.push(Patch {
            seed: s as u32,
            triangles: count,
            frame,
            mucous: false,
        });
    }
    let mut merged = 0;
    if params.merge_single_patches {
        merged = merge_singles(mesh, dual, &mut patches, &mut patch_of);
    }
    Patches {
        patches,
        triangle_patch: patch_of,
        single_patches_merged: merged,
    }
}

/// How far a patch laid along a direction may turn from it, either way (°): enough that
/// neighbouring patches do not line their texture up into one visible grain.
pub const ALONG_JITTER_DEG: f64 = 20.0;

/// Turn each patch's texture frame in its plane so that its v axis runs along `along` at the
/// patch's origin (projected into the plane), within [`ALONG_JITTER_DEG`] drawn from `seed`;
/// a patch where `along` gives nothing, or lies across the plane, keeps its random turn.
/// Praun et al.'s lapped textures orient patches by a tangent field for a texture that has a
/// direction; here the direction is the centre line's, so the oesophagus's palisade vessels
/// and the mucus's strands run down the tube (issue 21). A turn in the plane keeps every
/// triangle's stretch: only which way the texture's grain runs changes. Returns how many
/// patches were turned.
pub fn orient_along(
    patches: &mut [Patch],
    along: impl Fn(DVec3) -> Option<DVec3>,
    seed: u64,
) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x616c_6f6e_6721);
    let mut turned = 0;
    for p in patches.iter_mut() {
        let jitter = (rng.random::<f64>() * 2.0 - 1.0) * ALONG_JITTER_DEG.to_radians();
        let f = &mut p.frame;
        let n = f.u_axis.cross(f.v_axis);
        // a direction nearly along the normal has no meaningful projection
        let Some(d) = along(f.origin)
            .and_then(|a| a.try_normalize())
            .filter(|a| a.dot(n).abs() < 0.95)
            .and_then(|a| (a - n * a.dot(n)).try_normalize())
        else {
            continue;
        };
        // the line's sense is no property of the wall (a line traced from the other end is
        // the same line): of ±d, the one nearer the random frame's v
        let d = if d.dot(f.v_axis) < 0.0 { -d } else { d };
        let (sn, cs) = jitter.sin_cos();
        let v = d * cs + n.cross(d) * sn;
        f.v_axis = v;
        f.u_axis = v.cross(n);
        turned += 1;
    }
    turned
}

/// A merged triangle may not be stretched more than this by its new patch's projection.
pub const MERGE_STRETCH_LIMIT: f64 = 3.0;

/// §5.1: move every single-triangle patch's triangle into its largest neighbouring patch,
/// then renumber the surviving patches in their original order. The thesis merges blindly;
/// a single triangle is single because its normal differs from its neighbours', and
/// projecting it into a plane at up to 90° smears the texture into a line. So the largest
/// neighbour whose projection stretches the triangle by at most [`MERGE_STRETCH_LIMIT`] takes
/// it, and a triangle no neighbour can take stays a patch of its own.
fn merge_singles(
    mesh: &Mesh,
    dual: &[[u32; 3]],
    patches: &mut Vec<Patch>,
    patch_of: &mut [u32],
) -> usize {
    let mut merged = 0;
    let mut cands: Vec<u32> = Vec::with_capacity(3);
    for p in 0..patches.len() {
        if patches[p].triangles != 1 {
            continue;
        }
        let t = patches[p].seed as usize;
        cands.clear();
        for &u in &dual[t] {
            if u != NO_NEIGHBOUR {
                let q = patch_of[u as usize];
                if q as usize != p && !cands.contains(&q) {
                    cands.push(q);
                }
            }
        }
        cands.sort_by_key(|&q| (std::cmp::Reverse(patches[q as usize].triangles), q));
        let corners = mesh.corners(t);
        let best = cands.iter().copied().find(|&q| {
            let f = &patches[q as usize].frame;
            uv_stretch(corners, corners.map(|c| f.uv(c))).is_none_or(|s| s <= MERGE_STRETCH_LIMIT)
        });
        if let Some(q) = best {
            patch_of[t] = q;
            patches[q as usize].triangles += 1;
            patches[p].triangles = 0;
            merged += 1;
        }
    }
    let mut remap = vec![NO_PATCH; patches.len()];
    let mut kept = Vec::with_capacity(patches.len() - merged);
    for (p, patch) in patches.drain(..).enumerate() {
        if patch.triangles > 0 {
            remap[p] = kept.len() as u32;
            kept.push(patch);
        }
    }
    *patches = kept;
    for q in patch_of.iter_mut() {
        *q = remap[*q as usize];
    }
    merged
}

/// §4.5: each patch carries mucous with probability `probability`, drawn from the scene seed.
pub fn place_mucous(patches: &mut [Patch], probability: f64, seed: u64) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x6d75_636f_7573_2121);
    let p = probability.clamp(0.0, 1.0);
    let mut n = 0;
    for patch in patches {
        patch.mucous = rng.random_bool(p);
        n += patch.mucous as usize;
    }
    n
}

/// Does any triangle at vertex `v` belong to patch `p`?
fn touches(mesh_inc: &Incidence, patch_of: &[u32], v: u32, p: u32) -> bool {
    mesh_inc
        .corners(v as usize)
        .iter()
        .any(|&c| patch_of[c as usize / 3] == p)
}

/// The most frequent candidate, lowest id on ties.
fn vote(cands: &mut [u32]) -> Option<u32> {
    cands.sort_unstable();
    let mut best: Option<(usize, u32)> = None;
    let mut i = 0;
    while i < cands.len() {
        let mut j = i;
        while j < cands.len() && cands[j] == cands[i] {
            j += 1;
        }
        if best.is_none_or(|(n, _)| j - i > n) {
            best = Some((j - i, cands[i]));
        }
        i = j;
    }
    best.map(|b| b.1)
}

/// §4.2.3-4.2.4 (and Chapter 7 for two rings): choose for each triangle near a patch border
/// the neighbouring patch that blends into it.
pub fn assign_borders(mesh: &Mesh, inc: &Incidence, patch_of: &[u32], rings: u8) -> Borders {
    let nt = mesh.triangles.len();
    let mut b = Borders {
        second: vec![NO_PATCH; nt],
        ring: vec![0; nt],
    };
    if rings == 0 {
        return b;
    }
    let mut cands = Vec::with_capacity(32);
    for t in 0..nt {
        let q = patch_of[t];
        cands.clear();
        for &v in &mesh.triangles[t] {
            let start = cands.len();
            for &c in inc.corners(v as usize) {
                let p = patch_of[c as usize / 3];
                if p != q && !cands[start..].contains(&p) {
                    cands.push(p);
                }
            }
        }
        if let Some(p) = vote(&mut cands) {
            b.second[t] = p;
            b.ring[t] = 1;
        }
    }
    if rings >= 2 {
        for t in 0..nt {
            if b.ring[t] != 0 {
                continue;
            }
            let q = patch_of[t];
            cands.clear();
            for &v in &mesh.triangles[t] {
                let start = cands.len();
                for &c in inc.corners(v as usize) {
                    let u = c as usize / 3;
                    if patch_of[u] == q && b.ring[u] == 1 && !cands[start..].contains(&b.second[u])
                    {
                        cands.push(b.second[u]);
                    }
                }
            }
            if let Some(p) = vote(&mut cands) {
                b.second[t] = p;
                b.ring[t] = 2;
            }
        }
    }
    b
}

/// Blend factor α of vertex `v` seen from patch `q` blending with `p` (§4.2.4): the weight
/// of the own texture. 0.5 where `v` lies on `p`, rising to 1.0 `rings` rings in.
pub fn blend_factor(
    mesh: &Mesh,
    inc: &Incidence,
    patch_of: &[u32],
    v: u32,
    q: u32,
    p: u32,
    rings: u8,
) -> f32 {
    if p == NO_PATCH || rings == 0 {
        return 1.0;
    }
    if touches(inc, patch_of, v, p) {
        return 0.5;
    }
    if rings >= 2 {
        let near = inc.corners(v as usize).iter().any(|&c| {
            let u = c as usize / 3;
            patch_of[u] == q
                && mesh.triangles[u]
                    .iter()
                    .any(|&w| w != v && touches(inc, patch_of, w, p))
        });
        if near {
            return 0.75;
        }
    }
    1.0
}

/// §4.2.5: one output vertex per (source vertex, patch, blending neighbour) in use.
pub fn split_vertices(
    mesh: &Mesh,
    inc: &Incidence,
    patch_of: &[u32],
    borders: &Borders,
    rings: u8,
) -> Split {
    let nt = mesh.triangles.len();
    let mut out = Split {
        vertices: Vec::with_capacity(mesh.positions.len() * 5 / 4),
        triangles: vec![[0; 3]; nt],
    };
    let mut local: Vec<(u32, u32, u32)> = Vec::with_capacity(16);
    for v in 0..inc.vertex_count() {
        local.clear();
        for &c in inc.corners(v) {
            let t = c as usize / 3;
            let key = (patch_of[t], borders.second[t]);
            let idx = match local.iter().find(|e| (e.0, e.1) == key) {
                Some(e) => e.2,
                None => {
                    let idx = out.vertices.len() as u32;
                    out.vertices.push(SplitVertex {
                        source: v as u32,
                        patch: key.0,
                        second: key.1,
                        blend: blend_factor(mesh, inc, patch_of, v as u32, key.0, key.1, rings),
                    });
                    local.push((key.0, key.1, idx));
                    idx
                }
            };
            out.triangles[t][c as usize % 3] = idx;
        }
    }
    out
}

/// Anisotropic stretch of a triangle's texture map: the ratio of the singular values of its
/// Jacobian (1 = no distortion). `None` for a triangle without area in 3D; [`STRETCH_CAP`]
/// when the texture image of the triangle has no area.
pub fn uv_stretch(p: [DVec3; 3], uv: [DVec2; 3]) -> Option<f64> {
    let e1 = p[1] - p[0];
    let e2 = p[2] - p[0];
    let n = e1.cross(e2);
    let longest = e1
        .length_squared()
        .max(e2.length_squared())
        .max((p[2] - p[1]).length_squared());
    if !(n.length() > 1e-12 * longest) {
        return None;
    }
    // local orthonormal 2D frame of the triangle
    let x = e1.normalize();
    let y = n.normalize().cross(x);
    let q1 = DVec2::new(e1.dot(x), 0.0);
    let q2 = DVec2::new(e2.dot(x), e2.dot(y));
    let d1 = uv[1] - uv[0];
    let d2 = uv[2] - uv[0];
    // J * [q1 q2] = [d1 d2]  =>  J = [d1 d2] * [q1 q2]^-1
    let det_q = q1.x * q2.y - q2.x * q1.y;
    let inv = [[q2.y / det_q, -q2.x / det_q], [-q1.y / det_q, q1.x / det_q]];
    let a = d1.x * inv[0][0] + d2.x * inv[1][0];
    let b = d1.x * inv[0][1] + d2.x * inv[1][1];
    let c = d1.y * inv[0][0] + d2.y * inv[1][0];
    let d = d1.y * inv[0][1] + d2.y * inv[1][1];
    let e = a * a + b * b + c * c + d * d;
    let det = (a * d - b * c).abs();
    let s1 = ((e + (e * e - 4.0 * det * det).max(0.0).sqrt()) / 2.0).sqrt();
    if !(s1 > 0.0) {
        return Some(STRETCH_CAP);
    }
    let s2 = det / s1;
    if !(s2 * STRETCH_CAP > s1) {
        return Some(STRETCH_CAP);
    }
    Some(s1 / s2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patches_laid_along_the_axis_follow_it_and_keep_their_stretch() {
        // issue 21: the textures' grain (palisade vessels, mucus strands) down the tube
        use crate::scene::{normals, test_meshes, topology};
        let lumen = test_meshes::curved_tube();
        let mesh = &lumen.mesh;
        let topo = topology::dual_graph(mesh);
        let faces = normals::face_normals(mesh);
        let vn = normals::vertex_normals(mesh, &faces);
        let cover = grow_patches(
            mesh,
            &topo.dual,
            &faces,
            &vn,
            &LappedParams::default(),
            512,
            3,
        );
        let mut turned = cover.patches.clone();
        let axis = &lumen.axis;
        let dir = |p: DVec3| {
            let (_, _, i) = test_meshes::project(p, axis);
            let i = i.min(axis.len() - 2);
            Some((axis[i + 1] - axis[i]).normalize())
        };
        let n = orient_along(&mut turned, dir, 3);
        assert!(
            n as f64 > 0.95 * turned.len() as f64,
            "{n} of {} turned",
            turned.len()
        );
        let limit = (ALONG_JITTER_DEG + 0.5).to_radians().cos();
        for (before, after) in cover.patches.iter().zip(&turned) {
            let (a, b) = (&before.frame, &after.frame);
            // the same plane, the same handedness, orthonormal
            let (n0, n1) = (a.u_axis.cross(a.v_axis), b.u_axis.cross(b.v_axis));
            assert!(n0.distance(n1) < 1e-9, "{n0} {n1}");
            assert!(b.u_axis.dot(b.v_axis).abs() < 1e-9);
            assert!((b.v_axis.length() - 1.0).abs() < 1e-9);
            // v along the axis (projected into the plane, either sense), within the jitter
            let t = dir(b.origin).unwrap();
            let tp = (t - n1 * t.dot(n1)).normalize();
            assert!(b.v_axis.dot(tp).abs() >= limit, "{}", b.v_axis.dot(tp));
        }
        // every triangle keeps its stretch: the turn is within the plane
        for (t, &p) in cover.triangle_patch.iter().enumerate() {
            let c = mesh.corners(t);
            let (f0, f1) = (&cover.patches[p as usize].frame, &turned[p as usize].frame);
            let s0 = uv_stretch(c, c.map(|q| f0.uv(q)));
            let s1 = uv_stretch(c, c.map(|q| f1.uv(q)));
            match (s0, s1) {
                (Some(a), Some(b)) => assert!((a - b).abs() < 1e-6 * a.max(1.0), "{a} {b}"),
                (a, b) => assert_eq!(a.is_some(), b.is_some()),
            }
        }
        // nothing to follow: every patch keeps its turn
        let mut same = cover.patches.clone();
        assert_eq!(orient_along(&mut same, |_| None, 3), 0);
        assert_eq!(same, cover.patches);
    }

    #[test]
    fn stretch_of_a_tilted_projection_is_one_over_cos() {
        let tilt = 50f64.to_radians();
        let p = [
            DVec3::ZERO,
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, tilt.cos(), tilt.sin()),
        ];
        let uv = [
            DVec2::ZERO,
            DVec2::new(1.0, 0.0),
            DVec2::new(0.0, tilt.cos()),
        ];
        let s = uv_stretch(p, uv).unwrap();
        assert!((s - 1.0 / tilt.cos()).abs() < 1e-9, "{s}");
    }

    #[test]
    fn stretch_edges() {
        let p = [DVec3::ZERO, DVec3::X, DVec3::Y];
        assert_eq!(uv_stretch(p, [DVec2::ZERO, DVec2::X, DVec2::Y]), Some(1.0));
        // texture image collapsed to a line
        assert_eq!(
            uv_stretch(p, [DVec2::ZERO, DVec2::X, DVec2::X * 2.0]),
            Some(STRETCH_CAP)
        );
        assert_eq!(uv_stretch(p, [DVec2::ZERO; 3]), Some(STRETCH_CAP));
        // no area in 3D
        assert_eq!(
            uv_stretch(
                [DVec3::ZERO, DVec3::X, DVec3::X * 2.0],
                [DVec2::ZERO, DVec2::X, DVec2::Y]
            ),
            None
        );
    }

    #[test]
    fn vote_prefers_frequent_then_low() {
        assert_eq!(vote(&mut [5, 3, 5, 3, 7]), Some(3));
        assert_eq!(vote(&mut [9, 2, 9]), Some(9));
        assert_eq!(vote(&mut []), None);
    }
}
