//! The lumen's centre line (thesis §4.7): what the scope's insertion depth is measured along,
//! what the tube's tail follows, and what places the Z-line by arc length.
//!
//! Two methods:
//! - [`CenterlineMethod::Thesis`]: slice with planes parallel to z = 0 every `step_mm`, take
//!   the mean of all intersection points per plane, and smooth them with a cubic B-spline. It
//!   assumes the tract runs along z and a plane meets it once; on a J-shaped stomach both fail.
//! - [`CenterlineMethod::March`] (default): walk along the lumen. Each step slices the mesh
//!   with the plane perpendicular to the current direction, splits the cut into loops, keeps
//!   the loop nearest the predicted centre (the one connected to the previous centre), and
//!   re-slices once through its centroid along the lumen's local axis, which the wall gives:
//!   the axis is the direction most nearly perpendicular to the normals along the cut (the
//!   smallest eigenvector of Σ n nᵀ). Direction from successive centroids alone lags in a
//!   tight bend and tilts the plane into the inner wall; the wall axis does not. Where the
//!   normals disagree with the current direction by more than ~25° (funnel, folds, bulge) the
//!   direction is kept for that step. A cut is implausible when it is far from the prediction,
//!   much wider or much longer than the last (a plane across a bend meets the wall twice);
//!   then the step is retried shorter and along the last wall axis. It starts at the mouth
//!   (the longest boundary loop) of an open mesh, or at one end of the principal axis of a
//!   closed one, and stops where no retry continues (the closed end).
//!
//! Both end in the same B-spline smoothing and arc-length resampling, which are stable with
//! coincident control points (zero-length spans are skipped, never divided by).

use super::mesh::{Bounds, Mesh};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CenterlineMethod {
    Thesis,
    #[default]
    March,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CenterlineParams {
    pub method: CenterlineMethod,
    /// Distance between slices.
    pub step_mm: f64,
    /// Spacing of the resampled output.
    pub sample_mm: f64,
    /// Where to start marching (default: the mouth, or an end of the principal axis).
    pub start: Option<[f64; 3]>,
    /// Initial marching direction (default: into the mesh).
    pub direction: Option<[f64; 3]>,
}

impl Default for CenterlineParams {
    fn default() -> Self {
        Self {
            method: CenterlineMethod::March,
            step_mm: 3.0,
            sample_mm: 1.0,
            start: None,
            direction: None,
        }
    }
}

/// A centre line resampled at (nearly) even arc length.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Centerline {
    pub points: Vec<DVec3>,
    /// Arc length at each point, from 0 at the start.
    pub arc_mm: Vec<f64>,
}

impl Centerline {
    pub fn length_mm(&self) -> f64 {
        self.arc_mm.last().copied().unwrap_or(0.0)
    }

    /// Segment index and fraction for arc length `s`, clamped to the line.
    fn locate(&self, s: f64) -> (usize, f64) {
        let n = self.points.len();
        if n < 2 {
            return (0, 0.0);
        }
        let s = if s.is_finite() {
            s.clamp(0.0, self.length_mm())
        } else {
            0.0
        };
        let i = self.arc_mm.partition_point(|&a| a <= s).clamp(1, n - 1) - 1;
        let len = self.arc_mm[i + 1] - self.arc_mm[i];
        let f = if len > 0.0 {
            ((s - self.arc_mm[i]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (i, f)
    }

    /// Point at arc length `s` (clamped to the ends).
    pub fn point_at(&self, s: f64) -> DVec3 {
        match self.points.len() {
            0 => DVec3::ZERO,
            1 => self.points[0],
            _ => {
                let (i, f) = self.locate(s);
                self.points[i].lerp(self.points[i + 1], f)
            }
        }
    }

    /// Unit tangent at arc length `s`; +Z for a line without length.
    pub fn tangent_at(&self, s: f64) -> DVec3 {
        if self.points.len() < 2 {
            return DVec3::Z;
        }
        let (i, _) = self.locate(s);
        (self.points[i + 1] - self.points[i])
            .try_normalize()
            .or_else(|| (*self.points.last().unwrap() - self.points[0]).try_normalize())
            .unwrap_or(DVec3::Z)
    }

    /// Arc length of the point of the line nearest to each query point (parry's BVH over the
    /// line's segments). Points are taken relative to `origin` so f32 keeps its digits.
    pub fn arc_of(&self, queries: &[DVec3], origin: DVec3) -> Vec<f64> {
        use parry3d::query::PointQueryWithLocation;
        use parry3d::shape::{Polyline, SegmentPointLocation};
        use rayon::prelude::*;
        if self.points.len() < 2 {
            return vec![0.0; queries.len()];
        }
        let verts = self
            .points
            .iter()
            .map(|p| (*p - origin).as_vec3())
            .collect();
        let line = Polyline::new(verts, None);
        queries
            .par_iter()
            .map(|q| {
                let (proj, (seg, loc)) =
                    line.project_local_point_and_get_location((*q - origin).as_vec3(), false);
                let seg = (seg as usize).min(self.points.len() - 2);
                let s = match loc {
                    SegmentPointLocation::OnVertex(k) => self.arc_mm[seg + k as usize],
                    SegmentPointLocation::OnEdge(_) => {
                        self.arc_mm[seg]
                            + (proj.point.as_dvec3() + origin - self.points[seg]).length()
                    }
                };
                s.clamp(0.0, self.length_mm())
            })
            .collect()
    }
}

/// A closed (or, at the edge of the search, open) curve where a plane cuts the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutLoop {
    pub centroid: DVec3,
    /// Mean distance of the cut from its centroid.
    pub mean_radius: f64,
    pub length: f64,
    /// The lumen's local axis: the direction most nearly perpendicular to the wall normals
    /// along the cut (sign arbitrary; zero when the normals do not decide it).
    pub axis: DVec3,
    /// Distance from the cut's query point to the nearest point of this loop.
    pub nearest_mm: f64,
    /// Whether the query point is on the lumen side (the normal side) of that nearest point.
    pub inside: bool,
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix (power iteration on
/// trace·I − M), or zero when the matrix is zero.
fn smallest_eigenvector(m: [[f64; 3]; 3]) -> DVec3 {
    let tr = m[0][0] + m[1][1] + m[2][2];
    if !(tr > 0.0) {
        return DVec3::ZERO;
    }
    let s = |v: DVec3| {
        let a = v.to_array();
        DVec3::from_array(std::array::from_fn(|i| {
            tr * a[i] - (m[i][0] * a[0] + m[i][1] * a[1] + m[i][2] * a[2])
        }))
    };
    let mut v = DVec3::new(0.577, 0.577, 0.578);
    for _ in 0..48 {
        match s(v).try_normalize() {
            Some(n) => v = n,
            None => return DVec3::ZERO,
        }
    }
    v
}

/// Uniform grid of triangle bounding boxes, for slicing without visiting every triangle.
pub struct TriangleGrid {
    origin: DVec3,
    cell: f64,
    dims: [usize; 3],
    offsets: Vec<u32>,
    items: Vec<u32>,
}

impl TriangleGrid {
    pub fn new(mesh: &Mesh, bounds: Bounds) -> Self {
        let nt = mesh.triangles.len().max(1);
        let ext = (bounds.max - bounds.min).max(DVec3::splat(1e-9));
        // about eight triangles per cell on a surface, at most 256 cells along the longest side
        let cell = ((ext.x * ext.y + ext.y * ext.z + ext.z * ext.x) * 2.0 / nt as f64 * 8.0)
            .sqrt()
            .max(ext.max_element() / 256.0);
        let dims = [
            ((ext.x / cell).ceil() as usize).max(1),
            ((ext.y / cell).ceil() as usize).max(1),
            ((ext.z / cell).ceil() as usize).max(1),
        ];
        let ncell = dims[0] * dims[1] * dims[2];
        let range = |t: usize| -> ([usize; 3], [usize; 3]) {
            let [a, b, c] = mesh.corners(t);
            let lo = (a.min(b).min(c) - bounds.min) / cell;
            let hi = (a.max(b).max(c) - bounds.min) / cell;
            let clampi = |v: f64, d: usize| (v.floor().max(0.0) as usize).min(d - 1);
            (
                [
                    clampi(lo.x, dims[0]),
                    clampi(lo.y, dims[1]),
                    clampi(lo.z, dims[2]),
                ],
                [
                    clampi(hi.x, dims[0]),
                    clampi(hi.y, dims[1]),
                    clampi(hi.z, dims[2]),
                ],
            )
        };
        let mut counts = vec![0u32; ncell + 1];
        let idx = |x: usize, y: usize, z: usize| (z * dims[1] + y) * dims[0] + x;
        for t in 0..mesh.triangles.len() {
            let (lo, hi) = range(t);
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        counts[idx(x, y, z) + 1] += 1;
                    }
                }
            }
        }
        for i in 0..ncell {
            counts[i + 1] += counts[i];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; counts[ncell] as usize];
        for t in 0..mesh.triangles.len() {
            let (lo, hi) = range(t);
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let c = idx(x, y, z);
                        items[fill[c] as usize] = t as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        Self {
            origin: bounds.min,
            cell,
            dims,
            offsets: counts,
            items,
        }
    }

    /// Triangles in cells that meet the plane (`point`, `normal`) within `radius` of `point`.
    /// Walks only the cells the plane passes through: columns along the two axes where the
    /// normal is smallest, and in each column the cells between the plane's lowest and
    /// highest point over the column.
    fn near_plane(
        &self,
        point: DVec3,
        normal: DVec3,
        radius: f64,
        stamp: &mut Stamp,
        out: &mut Vec<u32>,
    ) {
        out.clear();
        stamp.next();
        let an = normal.abs().to_array();
        let k = if an[0] >= an[1] && an[0] >= an[2] {
            0
        } else if an[1] >= an[2] {
            1
        } else {
            2
        };
        let (a, b) = ((k + 1) % 3, (k + 2) % 3);
        let n = normal.to_array();
        if !(an[k] > 0.0) {
            return;
        }
        let o = self.origin.to_array();
        let p = point.to_array();
        let cell_range = |axis: usize, lo: f64, hi: f64| -> Option<(usize, usize)> {
            let d = self.dims[axis];
            let l = ((lo - o[axis]) / self.cell).floor();
            let h = ((hi - o[axis]) / self.cell).floor();
            if h < 0.0 || l >= d as f64 {
                return None;
            }
            Some((l.max(0.0) as usize, (h as usize).min(d - 1)))
        };
        let (Some((a0, a1)), Some((b0, b1))) = (
            cell_range(a, p[a] - radius, p[a] + radius),
            cell_range(b, p[b] - radius, p[b] + radius),
        ) else {
            return;
        };
        // plane: n·(x - p) = 0  =>  x_k = p_k - (n_a (x_a - p_a) + n_b (x_b - p_b)) / n_k
        let plane_k = |xa: f64, xb: f64| p[k] - (n[a] * (xa - p[a]) + n[b] * (xb - p[b])) / n[k];
        let mut idx = [0usize; 3];
        for ia in a0..=a1 {
            for ib in b0..=b1 {
                let (xa0, xb0) = (o[a] + ia as f64 * self.cell, o[b] + ib as f64 * self.cell);
                let (xa1, xb1) = (xa0 + self.cell, xb0 + self.cell);
                let zs = [
                    plane_k(xa0, xb0),
                    plane_k(xa1, xb0),
                    plane_k(xa0, xb1),
                    plane_k(xa1, xb1),
                ];
                let zlo = zs
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min)
                    .max(p[k] - radius);
                let zhi = zs
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max)
                    .min(p[k] + radius);
                if zlo > zhi {
                    continue;
                }
                let Some((k0, k1)) = cell_range(k, zlo, zhi) else {
                    continue;
                };
                idx[a] = ia;
                idx[b] = ib;
                for ik in k0..=k1 {
                    idx[k] = ik;
                    let c = (idx[2] * self.dims[1] + idx[1]) * self.dims[0] + idx[0];
                    for &t in &self.items[self.offsets[c] as usize..self.offsets[c + 1] as usize] {
                        if stamp.mark(t) {
                            out.push(t);
                        }
                    }
                }
            }
        }
    }
}

/// Visit marks that reset in O(1).
struct Stamp {
    marks: Vec<u32>,
    now: u32,
}

impl Stamp {
    fn new(n: usize) -> Self {
        Self {
            marks: vec![0; n],
            now: 0,
        }
    }
    fn next(&mut self) {
        self.now = self.now.wrapping_add(1);
        if self.now == 0 {
            self.marks.iter_mut().for_each(|m| *m = 0);
            self.now = 1;
        }
    }
    fn mark(&mut self, t: u32) -> bool {
        let m = &mut self.marks[t as usize];
        let fresh = *m != self.now;
        *m = self.now;
        fresh
    }
}

/// Reusable state for slicing one mesh many times.
pub struct Slicer<'a> {
    mesh: &'a Mesh,
    grid: &'a TriangleGrid,
    stamp: Stamp,
    cand: Vec<u32>,
}

impl<'a> Slicer<'a> {
    pub fn new(mesh: &'a Mesh, grid: &'a TriangleGrid) -> Self {
        Self {
            mesh,
            grid,
            stamp: Stamp::new(mesh.triangles.len()),
            cand: Vec::new(),
        }
    }

    /// The loops where the plane through `point` with unit `normal` cuts the mesh within
    /// about `radius` of `point`.
    pub fn cut(&mut self, point: DVec3, normal: DVec3, radius: f64) -> Vec<CutLoop> {
        let mut cand = std::mem::take(&mut self.cand);
        self.grid
            .near_plane(point, normal, radius, &mut self.stamp, &mut cand);
        let mut node: HashMap<(u32, u32), u32> = HashMap::new();
        let mut parent: Vec<u32> = Vec::new();
        let mut segs: Vec<(u32, DVec3, DVec3, DVec3)> = Vec::new();
        fn find(parent: &mut [u32], mut x: u32) -> u32 {
            while parent[x as usize] != x {
                parent[x as usize] = parent[parent[x as usize] as usize];
                x = parent[x as usize];
            }
            x
        }
        for &t in &cand {
            let tri = self.mesh.triangles[t as usize];
            let p = self.mesh.corners(t as usize);
            // a vertex exactly on the plane counts as above it, so every crossing is two edges
            let d: [f64; 3] = std::array::from_fn(|k| (p[k] - point).dot(normal));
            let above = d.map(|x| x >= 0.0);
            if above[0] == above[1] && above[1] == above[2] {
                continue;
            }
            let mut hits: [(u32, DVec3); 2] = [(0, DVec3::ZERO); 2];
            let mut n = 0;
            for k in 0..3 {
                let j = (k + 1) % 3;
                if above[k] != above[j] {
                    let f = d[k] / (d[k] - d[j]);
                    let x = p[k] + (p[j] - p[k]) * f;
                    let key = (tri[k].min(tri[j]), tri[k].max(tri[j]));
                    let next = parent.len() as u32;
                    let id = *node.entry(key).or_insert_with(|| {
                        parent.push(next);
                        next
                    });
                    if n < 2 {
                        hits[n] = (id, x);
                    }
                    n += 1;
                }
            }
            if n == 2 {
                let (a, b) = (find(&mut parent, hits[0].0), find(&mut parent, hits[1].0));
                if a != b {
                    parent[a as usize] = b;
                }
                let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                segs.push((hits[0].0, hits[0].1, hits[1].1, n));
            }
        }
        self.cand = cand;
        // accumulate per component
        let mut comp: HashMap<u32, (DVec3, f64, [[f64; 3]; 3])> = HashMap::new();
        let mut roots = Vec::with_capacity(segs.len());
        for &(id, a, b, n) in &segs {
            let r = find(&mut parent, id);
            roots.push(r);
            let len = (b - a).length();
            let e = comp.entry(r).or_insert((DVec3::ZERO, 0.0, [[0.0; 3]; 3]));
            e.0 += (a + b) * 0.5 * len;
            e.1 += len;
            let na = n.to_array();
            for i in 0..3 {
                for j in 0..3 {
                    e.2[i][j] += len * na[i] * na[j];
                }
            }
        }
        let mut near: HashMap<u32, (f64, bool)> = HashMap::new();
        let mut spread: HashMap<u32, f64> = HashMap::new();
        for (&(_, a, b, n), r) in segs.iter().zip(&roots) {
            let e = b - a;
            let l2 = e.length_squared();
            let f = if l2 > 0.0 {
                ((point - a).dot(e) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = a + e * f;
            let dist = point.distance(q);
            let slot = near.entry(*r).or_insert((f64::INFINITY, false));
            if dist < slot.0 {
                *slot = (dist, (point - q).dot(n) > 0.0);
            }
            let (sum, len, _) = comp[r];
            if len > 0.0 {
                let c = sum / len;
                *spread.entry(*r).or_insert(0.0) += ((a + b) * 0.5 - c).length() * (b - a).length();
            }
        }
        let mut loops: Vec<CutLoop> = comp
            .iter()
            .filter(|(_, (_, len, _))| *len > 0.0)
            .map(|(r, (sum, len, m))| CutLoop {
                centroid: *sum / *len,
                mean_radius: spread.get(r).copied().unwrap_or(0.0) / *len,
                length: *len,
                axis: smallest_eigenvector(*m),
                nearest_mm: near.get(r).map(|x| x.0).unwrap_or(f64::INFINITY),
                inside: near.get(r).is_some_and(|x| x.1),
            })
            .collect();
        // deterministic order whatever the hash map did
        loops.sort_by(|a, b| {
            a.centroid
                .to_array()
                .partial_cmp(&b.centroid.to_array())
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        loops
    }
}

/// Uniform cubic B-spline through `control` (ends clamped by tripling the end points),
/// evaluated `per_span` times per span.
pub fn bspline(control: &[DVec3], per_span: usize) -> Vec<DVec3> {
    if control.len() < 2 {
        return control.to_vec();
    }
    let mut c = Vec::with_capacity(control.len() + 4);
    c.extend([control[0], control[0]]);
    c.extend_from_slice(control);
    let last = *control.last().unwrap();
    c.extend([last, last]);
    let mut out = Vec::with_capacity((c.len() - 3) * per_span + 1);
    for i in 0..c.len() - 3 {
        for k in 0..per_span {
            let t = k as f64 / per_span as f64;
            let (t2, t3) = (t * t, t * t * t);
            let b0 = (1.0 - t).powi(3) / 6.0;
            let b1 = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0;
            let b2 = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0;
            let b3 = t3 / 6.0;
            out.push(c[i] * b0 + c[i + 1] * b1 + c[i + 2] * b2 + c[i + 3] * b3);
        }
    }
    out.push(last);
    out
}

/// Resample a polyline every `spacing` mm of arc length (the last point is kept).
pub fn resample(poly: &[DVec3], spacing: f64) -> Centerline {
    let mut out = Centerline::default();
    let Some(&first) = poly.first() else {
        return out;
    };
    let spacing = if spacing > 0.0 { spacing } else { 1.0 };
    out.points.push(first);
    out.arc_mm.push(0.0);
    let mut s_total = 0.0;
    let mut next = spacing;
    for w in poly.windows(2) {
        let len = (w[1] - w[0]).length();
        if !(len > 0.0) {
            continue; // coincident control points: nothing to walk
        }
        while next <= s_total + len {
            let f = (next - s_total) / len;
            out.points.push(w[0].lerp(w[1], f));
            out.arc_mm.push(next);
            next += spacing;
        }
        s_total += len;
    }
    let last = *poly.last().unwrap();
    if s_total - out.arc_mm.last().unwrap() > 1e-9 {
        out.points.push(last);
        out.arc_mm.push(s_total);
    }
    out
}

/// §4.7: centres of the cuts by planes z = const, every `step` mm.
pub fn thesis_centres(mesh: &Mesh, step: f64) -> Vec<DVec3> {
    let Some(b) = mesh.bounds() else {
        return Vec::new();
    };
    let step = if step > 0.0 { step } else { 1.0 };
    let z0 = b.min.z;
    let planes = (((b.max.z - z0) / step).floor() as usize + 1).min(1 << 20);
    let mut acc = vec![(DVec3::ZERO, 0usize); planes];
    for t in 0..mesh.triangles.len() {
        let p = mesh.corners(t);
        let zmin = p[0].z.min(p[1].z).min(p[2].z);
        let zmax = p[0].z.max(p[1].z).max(p[2].z);
        let k0 = ((zmin - z0) / step).ceil().max(0.0) as usize;
        let k1 = (((zmax - z0) / step).floor() as usize).min(planes - 1);
        for (k, slot) in acc.iter_mut().enumerate().take(k1 + 1).skip(k0) {
            let z = z0 + k as f64 * step;
            for e in 0..3 {
                let (a, c) = (p[e], p[(e + 1) % 3]);
                if (a.z >= z) != (c.z >= z) {
                    let f = (z - a.z) / (c.z - a.z);
                    slot.0 += a.lerp(c, f);
                    slot.1 += 1;
                }
            }
        }
    }
    acc.into_iter()
        .filter(|(_, n)| *n > 0)
        .map(|(s, n)| s / n as f64)
        .collect()
}

/// Where marching starts: the longest boundary loop of an open mesh, heading into the mesh;
/// otherwise one end of the principal axis.
fn march_start(mesh: &Mesh, boundary: &[(u32, u32)]) -> (DVec3, DVec3) {
    let n = mesh.positions.len().max(1) as f64;
    let mean = mesh.positions.iter().copied().sum::<DVec3>() / n;
    if !boundary.is_empty() {
        let next: HashMap<u32, u32> = boundary.iter().copied().collect();
        let mut used = std::collections::HashSet::new();
        let mut best: Option<(f64, DVec3, DVec3)> = None;
        for &(a, _) in boundary {
            if used.contains(&a) {
                continue;
            }
            let mut ring = vec![a];
            used.insert(a);
            let mut cur = a;
            while let Some(&b) = next.get(&cur) {
                if b == a || !used.insert(b) {
                    break;
                }
                ring.push(b);
                cur = b;
            }
            let pts: Vec<DVec3> = ring.iter().map(|&v| mesh.positions[v as usize]).collect();
            let len: f64 = (0..pts.len())
                .map(|i| (pts[(i + 1) % pts.len()] - pts[i]).length())
                .sum();
            let c = pts.iter().copied().sum::<DVec3>() / pts.len() as f64;
            // Newell normal of the loop
            let mut nrm = DVec3::ZERO;
            for i in 0..pts.len() {
                nrm += (pts[i] - c).cross(pts[(i + 1) % pts.len()] - c);
            }
            let mut d = nrm.try_normalize().unwrap_or(DVec3::Z);
            if d.dot(mean - c) < 0.0 {
                d = -d;
            }
            if best.is_none_or(|b| len > b.0) {
                best = Some((len, c, d));
            }
        }
        if let Some((_, c, d)) = best {
            return (c, d);
        }
    }
    // principal axis by power iteration on the covariance
    let mut cov = [[0.0f64; 3]; 3];
    for p in &mesh.positions {
        let d = (*p - mean).to_array();
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j];
            }
        }
    }
    let mut a = DVec3::new(1.0, 0.7, 0.3).normalize();
    for _ in 0..64 {
        let v = a.to_array();
        let m = DVec3::new(
            cov[0][0] * v[0] + cov[0][1] * v[1] + cov[0][2] * v[2],
            cov[1][0] * v[0] + cov[1][1] * v[1] + cov[1][2] * v[2],
            cov[2][0] * v[0] + cov[2][1] * v[1] + cov[2][2] * v[2],
        );
        a = m.try_normalize().unwrap_or(a);
    }
    let lo = mesh
        .positions
        .iter()
        .map(|p| (*p - mean).dot(a))
        .fold(f64::INFINITY, f64::min);
    (mean + a * lo, a)
}

/// Marching centres along the lumen (see the module docs).
pub fn march_centres(
    mesh: &Mesh,
    grid: &TriangleGrid,
    boundary: &[(u32, u32)],
    params: &CenterlineParams,
) -> Vec<DVec3> {
    if mesh.triangles.is_empty() {
        return Vec::new();
    }
    let mut slicer = Slicer::new(mesh, grid);
    let diag = mesh.bounds().map(|b| b.diagonal()).unwrap_or(1.0);
    let h = if params.step_mm > 0.0 {
        params.step_mm
    } else {
        3.0
    };
    let (mut c, mut d) = march_start(mesh, boundary);
    if let Some(s) = params.start {
        c = DVec3::from_array(s);
    }
    if let Some(dir) = params.direction {
        d = DVec3::from_array(dir).try_normalize().unwrap_or(d);
    }
    let mut r = diag / 10.0;
    let mut prev_len = f64::INFINITY; // the first cut may be any size
    let mut last_axis = DVec3::ZERO;
    let mut centres = vec![c];
    let max_steps = ((4.0 * diag / h) as usize).clamp(8, 1 << 16);
    let nearest = |loops: &[CutLoop], to: DVec3| {
        loops
            .iter()
            .copied()
            .min_by(|a, b| a.centroid.distance(to).total_cmp(&b.centroid.distance(to)))
    };
    // The wall's normals are perpendicular to the lumen's axis: re-cut along the axis they
    // give, so a lagging direction cannot tilt the plane into a bend's inner wall. Where
    // folds, a funnel or a bulge make the normals disagree (the axis they give is more than
    // ~25° off the current direction), keep the current direction for that step.
    let along = |a: DVec3, prev: DVec3| {
        let a = if a.dot(prev) < 0.0 { -a } else { a };
        if a.dot(prev) > 0.9 { a } else { prev }
    };
    // One step of length `h_try` from (c, d) with radius r: the next centre, direction and
    // cut, or None when the cut is missing, belongs to another part of the tract, jumps in
    // size (a plane across a bend meets the wall twice) or makes no progress.
    let attempt = |slicer: &mut Slicer,
                   c: DVec3,
                   d: DVec3,
                   r: f64,
                   prev_len: f64,
                   h_try: f64|
     -> Option<(DVec3, DVec3, CutLoop)> {
        let search = (3.0 * r).max(6.0 * h_try);
        let pred = c + d * h_try;
        let plausible = |l: &CutLoop, at: DVec3| {
            l.centroid.distance(at) <= (1.5 * r).max(2.0 * h_try)
                && l.mean_radius <= 1.5 * r + h_try
                && l.length <= 1.6 * prev_len + std::f64::consts::TAU * h_try
        };
        let l1 = nearest(&slicer.cut(pred, d, search), pred)?;
        if !plausible(&l1, pred) {
            return None;
        }
        let d1 = along(l1.axis, d);
        let l2 = nearest(&slicer.cut(l1.centroid, d1, search), l1.centroid).unwrap_or(l1);
        // keep the refined cut only if it is plausible and moved on; a plane that pivoted on
        // a wide, uneven stomach can land behind the last centre
        let (next, d2, l) =
            if plausible(&l2, l1.centroid) && (l2.centroid - c).dot(d) > 0.25 * h_try {
                (l2.centroid, along(l2.axis, d1), l2)
            } else {
                (l1.centroid, d1, l1)
            };
        ((next - c).dot(d) > 0.0).then_some((next, d2, l))
    };
    // a walk along a lumen moves away from where it was a few steps ago; a centre that comes
    // closer to the centre of five steps back than the current one has doubled back (a cut
    // through a narrow ring that found the wider part behind it)
    let doubles_back = |centres: &[DVec3], next: DVec3| {
        let n = centres.len();
        n > 5 && {
            let q = centres[n - 6];
            q.distance(next) < q.distance(centres[n - 1]) - h
        }
    };
    for step in 0..max_steps {
        // a step that fails is retried at half and a quarter of the length before the walk
        // ends: a tight bend needs shorter steps, a closed end fails at every length
        // If the current direction keeps failing, it lags a bend: the last cut's wall axis
        // (trusted for direction changes up to 60° here) is tried before giving up.
        let wall = if last_axis.dot(d) < 0.0 {
            -last_axis
        } else {
            last_axis
        };
        let mut tries = vec![(d, h), (d, h / 2.0)];
        if wall.dot(d) > 0.5 {
            tries.extend([(wall, h), (wall, h / 2.0)]);
        }
        tries.push((d, h / 4.0));
        let Some((next, d2, l)) = tries
            .iter()
            .filter_map(|&(dir, ht)| attempt(&mut slicer, c, dir, r, prev_len, ht))
            .find(|(next, _, _)| !doubles_back(&centres, *next))
        else {
            break;
        };
        if step > 2 && l.mean_radius < 0.25 * h {
            centres.push(next);
            break; // the cut shrank to a point: a closed end
        }
        r = l.mean_radius.max(h * 0.5);
        prev_len = l.length;
        last_axis = l.axis;
        centres.push(next);
        c = next;
        d = d2;
    }
    centres
}

/// The centre line of a mesh by the chosen method.
pub fn compute(mesh: &Mesh, boundary: &[(u32, u32)], params: &CenterlineParams) -> Centerline {
    let Some(b) = mesh.bounds() else {
        return Centerline::default();
    };
    compute_with(mesh, &TriangleGrid::new(mesh, b), boundary, params)
}

/// [`compute`] with a grid built once and shared with [`quality_with`].
pub fn compute_with(
    mesh: &Mesh,
    grid: &TriangleGrid,
    boundary: &[(u32, u32)],
    params: &CenterlineParams,
) -> Centerline {
    let centres = match params.method {
        CenterlineMethod::Thesis => thesis_centres(mesh, params.step_mm),
        CenterlineMethod::March => march_centres(mesh, grid, boundary, params),
    };
    resample(&bspline(&centres, 8), params.sample_mm)
}

/// The centre line and its quality, sharing one slicing grid.
pub fn compute_and_measure(
    mesh: &Mesh,
    boundary: &[(u32, u32)],
    params: &CenterlineParams,
) -> (Centerline, CenterlineQuality) {
    let Some(b) = mesh.bounds() else {
        return Default::default();
    };
    let grid = TriangleGrid::new(mesh, b);
    let line = compute_with(mesh, &grid, boundary, params);
    let q = quality_with(mesh, &grid, &line);
    (line, q)
}

/// Distance from `p` to a polyline.
pub fn distance_to_polyline(p: DVec3, line: &[DVec3]) -> f64 {
    match line.len() {
        0 => f64::INFINITY,
        1 => p.distance(line[0]),
        _ => line
            .windows(2)
            .map(|w| {
                let e = w[1] - w[0];
                let l2 = e.length_squared();
                let f = if l2 > 0.0 {
                    ((p - w[0]).dot(e) / l2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                p.distance(w[0] + e * f)
            })
            .fold(f64::INFINITY, f64::min),
    }
}

/// How good a centre line is, measured on the mesh.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CenterlineQuality {
    /// Samples checked (at most 256, evenly spread).
    pub samples: usize,
    /// Fraction of them inside the lumen (on the normal side of the nearest wall point).
    pub inside_fraction: f64,
    /// Mean and minimum of (distance to the wall) / (local radius of the cut there): 1 on
    /// the axis of a round tube, 0 on the wall.
    pub wall_ratio_mean: f64,
    pub wall_ratio_min: f64,
}

/// Measure `line` against the mesh, whose normals point into the lumen.
pub fn quality(mesh: &Mesh, line: &Centerline) -> CenterlineQuality {
    let Some(b) = mesh.bounds() else {
        return CenterlineQuality::default();
    };
    quality_with(mesh, &TriangleGrid::new(mesh, b), line)
}

/// Quality by cross-sections: each sample is cut with the plane across the line there; the
/// loop around it gives the local radius (its mean radius), the wall distance (to its nearest
/// point) and inside-ness (the sample is on the normal side of that point). Samples run in
/// parallel, each thread with its own slicer.
pub fn quality_with(mesh: &Mesh, grid: &TriangleGrid, line: &Centerline) -> CenterlineQuality {
    use rayon::prelude::*;
    let n = line.points.len();
    if n == 0 || mesh.triangles.is_empty() {
        return CenterlineQuality::default();
    }
    let diag = mesh.bounds().map(|b| b.diagonal()).unwrap_or(1.0);
    let k = n.min(256);
    let results: Vec<(bool, f64)> = (0..k)
        .into_par_iter()
        .map_init(
            || Slicer::new(mesh, grid),
            |slicer, i| {
                let idx = if k == 1 { 0 } else { i * (n - 1) / (k - 1) };
                let p = line.points[idx];
                let t = line.tangent_at(line.arc_mm[idx]);
                let pick = |loops: Vec<CutLoop>| {
                    loops.into_iter().min_by(|a, c| {
                        a.nearest_mm
                            .total_cmp(&c.nearest_mm)
                            .then(a.centroid.distance(p).total_cmp(&c.centroid.distance(p)))
                    })
                };
                let mut best = pick(slicer.cut(p, t, 40.0));
                if best.is_none_or(|l| l.mean_radius > 24.0) {
                    best = pick(slicer.cut(p, t, diag / 3.0)).or(best);
                }
                match best {
                    Some(l) if l.mean_radius > 0.0 => (l.inside, l.nearest_mm / l.mean_radius),
                    _ => (false, 0.0),
                }
            },
        )
        .collect();
    let inside = results.iter().filter(|r| r.0).count();
    let sum: f64 = results.iter().map(|r| r.1).sum();
    let min = results.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    CenterlineQuality {
        samples: k,
        inside_fraction: inside as f64 / k as f64,
        wall_ratio_mean: sum / k as f64,
        wall_ratio_min: if min.is_finite() { min } else { 0.0 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Open tube of radius r along `axis`, normals inward, `rings` × `seg`.
    pub fn tube(axis: DVec3, r: f64, len: f64, rings: usize, seg: usize) -> Mesh {
        let a = axis.normalize();
        let (u, v) = a.any_orthonormal_pair();
        let mut pos = Vec::new();
        for i in 0..=rings {
            for j in 0..seg {
                let th = j as f64 / seg as f64 * std::f64::consts::TAU;
                pos.push(a * (len * i as f64 / rings as f64) + (u * th.cos() + v * th.sin()) * r);
            }
        }
        let mut tris = Vec::new();
        for i in 0..rings {
            for j in 0..seg {
                let q = |ii: usize, jj: usize| (ii * seg + jj % seg) as u32;
                let (a0, b0, c0, d0) = (q(i, j), q(i, j + 1), q(i + 1, j), q(i + 1, j + 1));
                tris.push([a0, c0, b0]);
                tris.push([b0, c0, d0]);
            }
        }
        Mesh::new(pos, tris)
    }

    #[test]
    fn resample_and_lookup_are_stable_with_coincident_points() {
        let pts = vec![DVec3::ZERO, DVec3::ZERO, DVec3::X * 10.0, DVec3::X * 10.0];
        let c = resample(&pts, 1.0);
        assert_eq!(c.points.len(), 11);
        assert!((c.length_mm() - 10.0).abs() < 1e-12);
        assert_eq!(c.point_at(2.5), DVec3::X * 2.5);
        assert_eq!(c.point_at(-5.0), DVec3::ZERO);
        assert_eq!(c.point_at(99.0), DVec3::X * 10.0);
        assert_eq!(c.point_at(f64::NAN), DVec3::ZERO);
        assert_eq!(c.tangent_at(3.0), DVec3::X);
        // all control points in one place
        let one = resample(&bspline(&[DVec3::ONE; 5], 8), 1.0);
        assert_eq!(one.points.len(), 1);
        assert_eq!(one.tangent_at(0.0), DVec3::Z);
        assert!(one.point_at(3.0).is_finite());
    }

    #[test]
    fn bspline_ends_on_its_end_points() {
        let ctrl = [
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(2.0, 1.0, 0.0),
            DVec3::new(3.0, 3.0, 0.0),
        ];
        let s = bspline(&ctrl, 8);
        assert!((s[0] - ctrl[0]).length() < 1e-12);
        assert!((*s.last().unwrap() - ctrl[3]).length() < 1e-12);
    }

    #[test]
    fn march_follows_a_tube_parallel_to_the_slicing_planes() {
        // axis along x: the thesis's z-planes cut it lengthwise; marching must not care
        let m = tube(DVec3::X, 10.0, 200.0, 100, 32);
        let topo = crate::scene::topology::dual_graph(&m);
        let line = compute(&m, &topo.boundary, &CenterlineParams::default());
        assert!(line.length_mm() > 180.0, "{}", line.length_mm());
        for p in &line.points {
            assert!(p.y.hypot(p.z) < 0.5, "off axis: {p:?}");
        }
        let q = quality(&m, &line);
        assert_eq!(q.inside_fraction, 1.0);
        assert!(q.wall_ratio_mean > 0.95, "{q:?}");
        // the thesis method on the same tube collapses onto a single plane's worth of points
        let thesis = compute(
            &m,
            &topo.boundary,
            &CenterlineParams {
                method: CenterlineMethod::Thesis,
                ..Default::default()
            },
        );
        assert!(thesis.length_mm() < 25.0, "{}", thesis.length_mm());
    }

    #[test]
    fn arc_of_projects_onto_the_line() {
        let c = resample(&[DVec3::ZERO, DVec3::X * 100.0], 1.0);
        let far = DVec3::new(0.0, 0.0, 1100.0);
        let c2 = Centerline {
            points: c.points.iter().map(|p| *p + far).collect(),
            arc_mm: c.arc_mm.clone(),
        };
        let s = c2.arc_of(
            &[
                far + DVec3::new(42.5, 7.0, 0.0),
                far + DVec3::new(-5.0, 0.0, 0.0),
            ],
            far,
        );
        assert!((s[0] - 42.5).abs() < 1e-3, "{s:?}");
        assert_eq!(s[1], 0.0);
    }
}
