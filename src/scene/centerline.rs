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
//!   then the step is retried shorter and along the last wall axis. The nearest loop must be
//!   plausible; other plausible loops reached from the last centre through the lumen and
//!   parted from it by a wall mean the lumen has split (a branch): the walk goes on into the
//!   widest and records the branch point with the widths there ([`Branch`]). A cut broken by
//!   a hole in the wall is closed by chords across the gap; one that is mostly gap (the
//!   ragged rim of an open end) is not trusted. It starts at the widest opening (the boundary
//!   loop spanning the largest area) of an open mesh, or at `start` heading in through the
//!   opening nearest to it, or at one end of the principal axis of a closed mesh; it stops
//!   where no retry continues (a closed end, or past an open one).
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
    /// Where to start marching: the opening the scope enters through (default: the widest
    /// opening, or an end of the principal axis of a closed mesh).
    pub start: Option<[f64; 3]>,
    /// Initial marching direction (default: into the mesh through the opening nearest the
    /// start).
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
    /// Where the lumen split and the line went on into the widest branch, in order.
    #[serde(default)]
    pub branches: Vec<Branch>,
}

/// A branch point the centre line passed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Branch {
    /// Arc length along the line where the split was first seen.
    pub arc_mm: f64,
    /// Width of the lumen followed there (twice its cross-section's mean radius).
    pub followed_mm: f64,
    /// Widths of the lumens left, widest first.
    pub left_mm: Vec<f64>,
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
        use rayon::prelude::*;
        match LineProjector::new(self, origin) {
            Some(p) => queries.par_iter().map(|q| p.arc_of(*q)).collect(),
            None => vec![0.0; queries.len()],
        }
    }
}

/// The nearest point of a centre line, reused for many queries (parry's BVH over its
/// segments, built once).
pub struct LineProjector {
    line: parry3d::shape::Polyline,
    arc: Vec<f64>,
    points: Vec<DVec3>,
    origin: DVec3,
    length: f64,
}

impl LineProjector {
    /// None for a line of fewer than two points. Points are taken relative to `origin` so
    /// f32 keeps its digits.
    pub fn new(c: &Centerline, origin: DVec3) -> Option<Self> {
        if c.points.len() < 2 {
            return None;
        }
        let verts = c.points.iter().map(|p| (*p - origin).as_vec3()).collect();
        Some(Self {
            line: parry3d::shape::Polyline::new(verts, None),
            arc: c.arc_mm.clone(),
            points: c.points.clone(),
            origin,
            length: c.length_mm(),
        })
    }
    /// Arc length of the line's point nearest to `p`.
    pub fn arc_of(&self, p: DVec3) -> f64 {
        use parry3d::query::PointQueryWithLocation;
        use parry3d::shape::SegmentPointLocation;
        let (proj, (seg, loc)) = self
            .line
            .project_local_point_and_get_location((p - self.origin).as_vec3(), false);
        let seg = (seg as usize).min(self.points.len() - 2);
        let s = match loc {
            SegmentPointLocation::OnVertex(k) => self.arc[seg + k as usize],
            SegmentPointLocation::OnEdge(_) => {
                self.arc[seg] + (proj.point.as_dvec3() + self.origin - self.points[seg]).length()
            }
        };
        s.clamp(0.0, self.length)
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
    /// Share of `length` that is chords across gaps in the wall (holes, a ragged open end):
    /// 0 for a loop the mesh closes, 1 when loose ends were left that no chord could join.
    pub gap_fraction: f64,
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

    /// Triangles in cells that meet the box `lo`..`hi`.
    fn in_box(&self, lo: DVec3, hi: DVec3, stamp: &mut Stamp, out: &mut Vec<u32>) {
        out.clear();
        stamp.next();
        let cell_of = |v: DVec3| {
            let q = ((v - self.origin) / self.cell).floor();
            [q.x, q.y, q.z]
        };
        let (l, h) = (cell_of(lo), cell_of(hi));
        let mut r = [(0usize, 0usize); 3];
        for k in 0..3 {
            if h[k] < 0.0 || l[k] >= self.dims[k] as f64 {
                return;
            }
            r[k] = (
                l[k].max(0.0) as usize,
                (h[k] as usize).min(self.dims[k] - 1),
            );
        }
        for z in r[2].0..=r[2].1 {
            for y in r[1].0..=r[1].1 {
                for x in r[0].0..=r[0].1 {
                    let c = (z * self.dims[1] + y) * self.dims[0] + x;
                    for &t in &self.items[self.offsets[c] as usize..self.offsets[c + 1] as usize] {
                        if stamp.mark(t) {
                            out.push(t);
                        }
                    }
                }
            }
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

    /// Whether the segment `a`..`b` passes through the wall (meets a triangle strictly
    /// between its ends; Möller–Trumbore): what tells a lumen reached through the lumen
    /// (a branch) from one behind a wall (another part of the tract).
    pub fn crosses_wall(&mut self, a: DVec3, b: DVec3) -> bool {
        let mut cand = std::mem::take(&mut self.cand);
        self.grid
            .in_box(a.min(b), a.max(b), &mut self.stamp, &mut cand);
        let e = b - a;
        let hit = cand.iter().any(|&t| {
            let [p0, p1, p2] = self.mesh.corners(t as usize);
            let (e1, e2) = (p1 - p0, p2 - p0);
            let pv = e.cross(e2);
            let det = e1.dot(pv);
            if det.abs() <= 1e-12 * e1.length() * e2.length() * e.length() {
                return false; // parallel or degenerate: no crossing to count
            }
            let tv = a - p0;
            let u = tv.dot(pv) / det;
            let qv = tv.cross(e1);
            let v = e.dot(qv) / det;
            let t = e2.dot(qv) / det;
            u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 1e-9 && t < 1.0 - 1e-9
        });
        self.cand = cand;
        hit
    }

    /// The loops where the plane through `point` with unit `normal` cuts the mesh within
    /// about `radius` of `point`. A loop broken by a hole in the wall (or by the ragged edge of
    /// an open end) comes as open pieces; their ends are joined by chords ([`bridge`]), so a
    /// hole still gives a closed loop with a fair centroid, and [`CutLoop::gap_fraction`] says
    /// how much of it was bridged.
    pub fn cut(&mut self, point: DVec3, normal: DVec3, radius: f64) -> Vec<CutLoop> {
        let mut cand = std::mem::take(&mut self.cand);
        self.grid
            .near_plane(point, normal, radius, &mut self.stamp, &mut cand);
        let mut node: HashMap<(u32, u32), u32> = HashMap::new();
        let mut parent: Vec<u32> = Vec::new();
        let mut node_pos: Vec<DVec3> = Vec::new();
        let mut degree: Vec<u32> = Vec::new();
        let mut segs: Vec<(u32, DVec3, DVec3, DVec3)> = Vec::new();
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
                        node_pos.push(x);
                        degree.push(0);
                        next
                    });
                    if n < 2 {
                        hits[n] = (id, x);
                    }
                    n += 1;
                }
            }
            if n == 2 && hits[0].0 != hits[1].0 {
                let (a, b) = (find(&mut parent, hits[0].0), find(&mut parent, hits[1].0));
                if a != b {
                    parent[a as usize] = b;
                }
                degree[hits[0].0 as usize] += 1;
                degree[hits[1].0 as usize] += 1;
                let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                segs.push((hits[0].0, hits[0].1, hits[1].1, n));
            }
        }
        self.cand = cand;
        // loose ends inside the search window are gaps in the wall; those at its edge are
        // only where the window clipped a loop wider than itself (as before: not a gap)
        let ends: Vec<u32> = (0..degree.len() as u32)
            .filter(|&v| {
                degree[v as usize] == 1
                    && (node_pos[v as usize] - point).abs().max_element() < radius
            })
            .collect();
        let mut seg_len: HashMap<u32, f64> = HashMap::new();
        for &(id, a, b, _) in &segs {
            *seg_len.entry(find(&mut parent, id)).or_insert(0.0) += a.distance(b);
        }
        let chords = bridge(&ends, &node_pos, &mut parent, &seg_len);
        self.loops_of(point, &segs, &chords, &ends, &mut parent)
    }

    /// Sum up each component of the cut (its segments and chords) into a [`CutLoop`].
    fn loops_of(
        &self,
        point: DVec3,
        segs: &[(u32, DVec3, DVec3, DVec3)],
        chords: &[(u32, u32, DVec3, DVec3)],
        ends: &[u32],
        parent: &mut [u32],
    ) -> Vec<CutLoop> {
        // per component: length-weighted sum of midpoints, length, Σ n nᵀ, chord length
        type Sums = (DVec3, f64, [[f64; 3]; 3], f64);
        let mut comp: HashMap<u32, Sums> = HashMap::new();
        let all = segs
            .iter()
            .map(|&(id, a, b, n)| (id, a, b, Some(n)))
            .chain(chords.iter().map(|&(id, _, a, b)| (id, a, b, None)));
        for (id, a, b, n) in all.clone() {
            let len = (b - a).length();
            let e = comp
                .entry(find(parent, id))
                .or_insert((DVec3::ZERO, 0.0, [[0.0; 3]; 3], 0.0));
            e.0 += (a + b) * 0.5 * len;
            e.1 += len;
            match n {
                Some(n) => {
                    let na = n.to_array();
                    for i in 0..3 {
                        for j in 0..3 {
                            e.2[i][j] += len * na[i] * na[j];
                        }
                    }
                }
                None => e.3 += len,
            }
        }
        let mut unpaired: std::collections::HashSet<u32> = std::collections::HashSet::new();
        let paired: std::collections::HashSet<u32> =
            chords.iter().flat_map(|c| [c.0, c.1]).collect();
        for &v in ends {
            if !paired.contains(&v) {
                unpaired.insert(find(parent, v));
            }
        }
        let mut near: HashMap<u32, (f64, bool)> = HashMap::new();
        let mut spread: HashMap<u32, f64> = HashMap::new();
        for (id, a, b, n) in all {
            let r = find(parent, id);
            let (sum, len, _, _) = comp[&r];
            if len > 0.0 {
                let c = sum / len;
                *spread.entry(r).or_insert(0.0) += ((a + b) * 0.5 - c).length() * (b - a).length();
            }
            // the wall is where the mesh is: chords are not measured to
            let Some(n) = n else { continue };
            let e = b - a;
            let l2 = e.length_squared();
            let f = if l2 > 0.0 {
                ((point - a).dot(e) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = a + e * f;
            let dist = point.distance(q);
            let slot = near.entry(r).or_insert((f64::INFINITY, false));
            if dist < slot.0 {
                *slot = (dist, (point - q).dot(n) > 0.0);
            }
        }
        let mut loops: Vec<CutLoop> = comp
            .iter()
            .filter(|(_, (_, len, _, _))| *len > 0.0)
            .map(|(r, (sum, len, m, gap))| CutLoop {
                centroid: *sum / *len,
                mean_radius: spread.get(r).copied().unwrap_or(0.0) / *len,
                length: *len,
                axis: smallest_eigenvector(*m),
                nearest_mm: near.get(r).map(|x| x.0).unwrap_or(f64::INFINITY),
                inside: near.get(r).is_some_and(|x| x.1),
                gap_fraction: if unpaired.contains(r) { 1.0 } else { gap / len },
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

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        parent[x as usize] = parent[parent[x as usize] as usize];
        x = parent[x as usize];
    }
    x
}

/// Join the loose ends of a cut (nodes on one segment only: where a hole or an open end broke
/// the loop) by chords, shortest first, each end once. A chord joins two pieces, or closes
/// one piece, only if it is short beside them (under a third of their length together), so
/// the pieces of two different lumens stay apart. Returns the chords as (a node of theirs,
/// its other node, from, to); the pieces they join are merged in `parent`.
fn bridge(
    ends: &[u32],
    node_pos: &[DVec3],
    parent: &mut [u32],
    seg_len: &HashMap<u32, f64>,
) -> Vec<(u32, u32, DVec3, DVec3)> {
    // a ragged cut with very many loose ends is not a hole to bridge
    if ends.len() < 2 || ends.len() > 256 {
        return Vec::new();
    }
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for i in 0..ends.len() {
        for j in i + 1..ends.len() {
            let d = node_pos[ends[i] as usize].distance(node_pos[ends[j] as usize]);
            pairs.push((d, i, j));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut used = vec![false; ends.len()];
    let mut length: HashMap<u32, f64> = seg_len.clone();
    let mut chords = Vec::new();
    for (d, i, j) in pairs {
        if used[i] || used[j] {
            continue;
        }
        let (ri, rj) = (find(parent, ends[i]), find(parent, ends[j]));
        let li = length.get(&ri).copied().unwrap_or(0.0);
        let lj = if ri == rj {
            0.0
        } else {
            length.get(&rj).copied().unwrap_or(0.0)
        };
        if d > (li + lj) / 3.0 {
            continue;
        }
        used[i] = true;
        used[j] = true;
        if ri != rj {
            parent[ri as usize] = rj;
            length.insert(rj, li + lj + d);
        } else {
            length.insert(ri, li + d);
        }
        chords.push((
            ends[i],
            ends[j],
            node_pos[ends[i] as usize],
            node_pos[ends[j] as usize],
        ));
    }
    chords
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

/// The boundary loops of an open mesh, each as its ring of vertices.
fn boundary_rings(boundary: &[(u32, u32)]) -> Vec<Vec<u32>> {
    let next: HashMap<u32, u32> = boundary.iter().copied().collect();
    let mut used = std::collections::HashSet::new();
    let mut rings = Vec::new();
    for &(a, _) in boundary {
        if !used.insert(a) {
            continue;
        }
        let mut ring = vec![a];
        let mut cur = a;
        while let Some(&b) = next.get(&cur) {
            if b == a || !used.insert(b) {
                break;
            }
            ring.push(b);
            cur = b;
        }
        rings.push(ring);
    }
    rings
}

/// A boundary loop seen as an opening of the lumen.
#[derive(Clone, Copy, Debug)]
struct Opening {
    /// Length-weighted centroid of the loop's edges.
    centre: DVec3,
    /// Unit normal of the loop (Newell), sign not yet chosen.
    normal: DVec3,
    /// Area the loop spans: what makes an opening wide. A tear along the wall or a ragged
    /// edge is long but spans little, so the length alone picks the wrong loop.
    area: f64,
}

fn opening(mesh: &Mesh, ring: &[u32]) -> Option<Opening> {
    let pts: Vec<DVec3> = ring.iter().map(|&v| mesh.positions[v as usize]).collect();
    let (mut sum, mut len) = (DVec3::ZERO, 0.0);
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        sum += (a + b) * 0.5 * a.distance(b);
        len += a.distance(b);
    }
    if !(len > 0.0) {
        return None;
    }
    let c = sum / len;
    let mut nrm = DVec3::ZERO;
    for i in 0..pts.len() {
        nrm += (pts[i] - c).cross(pts[(i + 1) % pts.len()] - c);
    }
    Some(Opening {
        centre: c,
        normal: nrm.try_normalize()?,
        area: nrm.length() * 0.5,
    })
}

/// The normal of an opening turned into the mesh: towards the vertices near it (within a
/// few of its radii), which lie on the lumen's side; a mesh's overall mean can lie beside
/// the opening of a bent tube. Falls back on the mean when nothing is near.
fn inward(mesh: &Mesh, o: &Opening, mean: DVec3) -> DVec3 {
    let reach = 3.0 * (o.area / std::f64::consts::PI).sqrt();
    let side: f64 = mesh
        .positions
        .iter()
        .filter(|p| p.distance(o.centre) <= reach)
        .map(|p| (*p - o.centre).dot(o.normal))
        .sum();
    let side = if side != 0.0 {
        side
    } else {
        (mean - o.centre).dot(o.normal)
    };
    if side < 0.0 { -o.normal } else { o.normal }
}

/// Where marching starts and its direction. An open mesh starts at its widest opening
/// (the boundary loop spanning the largest area), or with `start` given at that point,
/// heading in through the opening nearest to it; a closed mesh at one end of its principal
/// axis (or at `start`), heading along the axis into the mesh.
fn march_start(mesh: &Mesh, boundary: &[(u32, u32)], start: Option<DVec3>) -> (DVec3, DVec3) {
    let n = mesh.positions.len().max(1) as f64;
    let mean = mesh.positions.iter().copied().sum::<DVec3>() / n;
    let openings: Vec<Opening> = boundary_rings(boundary)
        .iter()
        .filter_map(|r| opening(mesh, r))
        .collect();
    let pick = match start {
        Some(s) => openings
            .iter()
            .min_by(|a, b| a.centre.distance(s).total_cmp(&b.centre.distance(s))),
        None => openings.iter().max_by(|a, b| a.area.total_cmp(&b.area)),
    };
    if let Some(o) = pick {
        return (start.unwrap_or(o.centre), inward(mesh, o, mean));
    }
    let a = principal_axis(mesh, mean);
    match start {
        Some(s) if (mean - s).dot(a) < 0.0 => (s, -a),
        Some(s) => (s, a),
        None => {
            let lo = mesh
                .positions
                .iter()
                .map(|p| (*p - mean).dot(a))
                .fold(f64::INFINITY, f64::min);
            (mean + a * lo, a)
        }
    }
}

/// Principal axis of the vertices (power iteration on their covariance).
fn principal_axis(mesh: &Mesh, mean: DVec3) -> DVec3 {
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
    a
}

/// The marching centres and the branches the walk passed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct March {
    pub centres: Vec<DVec3>,
    /// Per branch: the centre where the lumen was first seen split, the width of the lumen
    /// followed and those of the lumens left (widest first).
    pub branches: Vec<(DVec3, f64, Vec<f64>)>,
}

/// A cut loop's width: twice the mean radius of the cross-section through its centroid
/// along its own wall axis (a plane across a branch cuts it obliquely and would overstate it).
fn width(slicer: &mut Slicer, l: &CutLoop, d: DVec3, search: f64) -> f64 {
    let a = if l.axis.dot(d) < 0.0 { -l.axis } else { l.axis };
    let a = if a.dot(d) > 0.5 { a } else { d };
    let again = slicer.cut(l.centroid, a, search);
    let own = again
        .iter()
        .filter(|m| m.gap_fraction <= MAX_GAP)
        .min_by(|x, y| {
            x.centroid
                .distance(l.centroid)
                .total_cmp(&y.centroid.distance(l.centroid))
        });
    2.0 * own.map_or(l.mean_radius, |m| m.mean_radius.min(l.mean_radius))
}

/// The widths where a cut found the lumen split: the one followed, and those left.
type Split = (f64, Vec<f64>);

/// Largest share of a loop that may be chords across holes for the march to trust it: more
/// is the ragged rim of an open end, whose pieces pull the centroid onto the wall.
const MAX_GAP: f64 = 0.25;

/// The loop a step goes on in, among the plausible loops of a cut (those connected to the
/// last centre): the nearest to the prediction; or where the cut meets several (the lumen has
/// split: a branch), the widest, with the widths of the followed and the left lumens.
fn choose(
    slicer: &mut Slicer,
    loops: Vec<CutLoop>,
    pred: DVec3,
    d: DVec3,
    search: f64,
) -> Option<(CutLoop, Option<Split>)> {
    match loops.len() {
        0 => None,
        1 => Some((loops[0], None)),
        _ => {
            let mut w: Vec<(f64, CutLoop)> = loops
                .into_iter()
                .map(|l| (width(slicer, &l, d, search), l))
                .collect();
            // widest first; equal widths (a symmetric split) go to the nearer
            w.sort_by(|a, b| {
                b.0.total_cmp(&a.0).then(
                    a.1.centroid
                        .distance(pred)
                        .total_cmp(&b.1.centroid.distance(pred)),
                )
            });
            let left = w[1..].iter().map(|x| x.0).collect();
            Some((w[0].1, Some((w[0].0, left))))
        }
    }
}

/// Marching centres along the lumen (see the module docs).
/// The most steps in a row the march may take off its own direction where every try along
/// it fails (`march_centres`): enough for the antrum's rise to the pylorus (about 60°), not
/// for walking round a closed end.
const MAX_TURNING_STEPS: usize = 4;

pub fn march_centres(
    mesh: &Mesh,
    grid: &TriangleGrid,
    boundary: &[(u32, u32)],
    params: &CenterlineParams,
) -> March {
    if mesh.triangles.is_empty() {
        return March::default();
    }
    let mut slicer = Slicer::new(mesh, grid);
    let diag = mesh.bounds().map(|b| b.diagonal()).unwrap_or(1.0);
    let h = if params.step_mm > 0.0 {
        params.step_mm
    } else {
        3.0
    };
    let (mut c, mut d) = march_start(mesh, boundary, params.start.map(DVec3::from_array));
    if let Some(dir) = params.direction {
        d = DVec3::from_array(dir).try_normalize().unwrap_or(d);
    }
    let mut r = diag / 10.0;
    let mut prev_len = f64::INFINITY; // the first cut may be any size
    let mut last_axis = DVec3::ZERO;
    let mut out = March {
        centres: vec![c],
        branches: Vec::new(),
    };
    let mut in_branch = false;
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
    // One step of length `h_try` from (c, d) with radius r: the next centre, direction, cut
    // and branch seen, or None when the cut is missing, belongs to another part of the tract,
    // jumps in size (a plane across a bend meets the wall twice), is mostly gaps (the rim of
    // an open end) or makes no progress.
    let attempt = |slicer: &mut Slicer,
                   c: DVec3,
                   d: DVec3,
                   r: f64,
                   prev_len: f64,
                   h_try: f64|
     -> Option<(DVec3, DVec3, CutLoop, Option<Split>)> {
        let search = (3.0 * r).max(6.0 * h_try);
        let pred = c + d * h_try;
        // A loop the lumen could make here: not much wider or longer than the last, and not
        // mostly gaps. A branch's loop lies off the axis by about the two lumens' radii, more
        // where the plane cuts it obliquely: seeing the split asks no nearness to the
        // prediction of it (that made a split seen or not by where the steps happened to fall,
        // and so by how the mesh was turned); the walls decide. Only a near one (`plausible`)
        // may be walked into.
        let shaped = |l: &CutLoop| {
            l.mean_radius <= 1.5 * r + h_try
                && l.length <= 1.6 * prev_len + std::f64::consts::TAU * h_try
                && l.gap_fraction <= MAX_GAP
        };
        let plausible = |l: &CutLoop, at: DVec3| {
            l.centroid.distance(at) <= (1.5 * r).max(2.0 * h_try) && shaped(l)
        };
        // The nearest loop must be plausible (else the step fails and is retried): a far
        // loop is never taken in its stead. Others make a branch if they are reached from the
        // last centre through the lumen (not another part of the tract behind a wall) and a
        // wall parts them from the nearest (the carina; a plane across a bend or a closed end
        // meets one lumen twice with no wall between).
        let loops = slicer.cut(pred, d, search);
        let f = nearest(&loops, pred).filter(|l| plausible(l, pred))?;
        // the lumens this cut meets beside the nearest: reached from the last centre through
        // the lumen, with a wall between them and the nearest
        let beside: Vec<CutLoop> = loops
            .iter()
            .copied()
            .filter(|l| {
                *l != f
                    && shaped(l)
                    && !slicer.crosses_wall(c, l.centroid)
                    && slicer.crosses_wall(f.centroid, l.centroid)
            })
            .collect();
        // the walk goes on into the widest of those near the prediction
        let near: Vec<CutLoop> = std::iter::once(f)
            .chain(beside.iter().copied().filter(|l| plausible(l, pred)))
            .collect();
        let (l1, mut branch) = choose(slicer, near, pred, d, search)?;
        if branch.is_none() && !beside.is_empty() {
            let left = beside.iter().map(|l| width(slicer, l, d, search)).collect();
            branch = Some((width(slicer, &l1, d, search), left));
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
        ((next - c).dot(d) > 0.0).then_some((next, d2, l, branch))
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
    let mut turning = 0;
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
        let straight = tries
            .iter()
            .filter_map(|&(dir, ht)| attempt(&mut slicer, c, dir, r, prev_len, ht))
            .find(|(next, _, _, _)| !doubles_back(&out.centres, *next));
        if straight.is_some() {
            turning = 0;
        }
        // Every try along the walk's direction doubled back or found no lumen: where the
        // lumen turns harder than a step can follow (the antrum rising from the angulus toward
        // the pylorus), the plane cuts the lumen beside the walk. The directions on cones of
        // 30° and then 60° round it are tried, and of those that go on along the walk's own
        // direction and away from where the walk was five steps ago, the one that gets
        // farthest from there is taken; at most MAX_TURNING_STEPS in a row (a closed end's
        // cap, cut aslant, is not walked round).
        let found = match straight {
            Some(step) => Some(step),
            None if turning < MAX_TURNING_STEPS => {
                turning += 1;
                let (u, v) = d.any_orthonormal_pair();
                let back = out.centres[out.centres.len().saturating_sub(6)];
                let goes_on = |next: DVec3| {
                    (next - c).dot(d) > 0.125 * h && back.distance(next) > back.distance(c)
                };
                [30f64, 60.0].iter().find_map(|deg| {
                    let (sin, cos) = deg.to_radians().sin_cos();
                    (0..8)
                        .filter_map(|k| {
                            let az = std::f64::consts::TAU * k as f64 / 8.0;
                            let dir = d * cos + (u * az.cos() + v * az.sin()) * sin;
                            attempt(&mut slicer, c, dir, r, prev_len, h / 2.0)
                        })
                        .filter(|(next, _, _, _)| {
                            !doubles_back(&out.centres, *next) && goes_on(*next)
                        })
                        .max_by(|a, b| back.distance(a.0).total_cmp(&back.distance(b.0)))
                })
            }
            None => None,
        };
        let Some((next, d2, l, branch)) = found else {
            break;
        };
        if step > 2 && l.mean_radius < 0.25 * h {
            out.centres.push(next);
            break; // the cut shrank to a point: a closed end
        }
        // a branch is reported where the split is first seen, not at every step past it
        if let Some((followed, left)) = branch {
            if !in_branch {
                out.branches.push((next, followed, left));
            }
            in_branch = true;
        } else {
            in_branch = false;
        }
        r = l.mean_radius.max(h * 0.5);
        prev_len = l.length;
        last_axis = l.axis;
        out.centres.push(next);
        c = next;
        d = d2;
    }
    out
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
    let march = match params.method {
        CenterlineMethod::Thesis => March {
            centres: thesis_centres(mesh, params.step_mm),
            branches: Vec::new(),
        },
        CenterlineMethod::March => march_centres(mesh, grid, boundary, params),
    };
    let mut line = resample(&bspline(&march.centres, 8), params.sample_mm);
    let origin = march.centres.first().copied().unwrap_or(DVec3::ZERO);
    let at: Vec<DVec3> = march.branches.iter().map(|b| b.0).collect();
    line.branches = line
        .arc_of(&at, origin)
        .into_iter()
        .zip(march.branches)
        .map(|(arc_mm, (_, followed_mm, left_mm))| Branch {
            arc_mm,
            followed_mm,
            left_mm,
        })
        .collect();
    line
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

/// Where on the segment from `a` to `b` the point nearest `p` lies, as a fraction 0 to 1 (0
/// for a segment without length).
pub fn segment_fraction(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let e = b - a;
    let l2 = e.length_squared();
    if l2 > 0.0 {
        ((p - a).dot(e) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Distance from `p` to a polyline.
pub fn distance_to_polyline(p: DVec3, line: &[DVec3]) -> f64 {
    match line.len() {
        0 => f64::INFINITY,
        1 => p.distance(line[0]),
        _ => line
            .windows(2)
            .map(|w| p.distance(w[0].lerp(w[1], segment_fraction(p, w[0], w[1]))))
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
                // a sliver of a loop (the ragged rim of an open end) has no meaningful
                // radius: its ratio is capped at twice that of a round tube's axis
                match best {
                    Some(l) if l.mean_radius > 0.0 => {
                        (l.inside, (l.nearest_mm / l.mean_radius).min(2.0))
                    }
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

    // ---- lumens shaped like real segmentations (open, branching, far from the origin) ----

    use crate::scene::test_meshes::{self as tm, Fit, Lumen};

    /// The centre line of a test lumen, its quality and its fit. With `enter` the march is
    /// told where the scope enters (`[centerline] start`, the true axis's first point):
    /// a tube with two equal ends has no widest opening.
    fn measure(l: &Lumen, enter: bool) -> (Centerline, CenterlineQuality, Fit) {
        let topo = crate::scene::topology::dual_graph(&l.mesh);
        let params = CenterlineParams {
            start: enter.then(|| l.axis[0].to_array()),
            ..Default::default()
        };
        let (line, q) = compute_and_measure(&l.mesh, &topo.boundary, &params);
        let fit = l.fit(&line, 25.0);
        (line, q, fit)
    }

    /// What every lumen must give: the centre line starts at the opening, covers ≥ 90% of
    /// the main lumen, stays inside and near the axis, and runs along it (within 20°).
    fn assert_follows(name: &str, l: &Lumen, enter: bool, min_ratio: f64) -> Centerline {
        let (line, q, fit) = measure(l, enter);
        eprintln!(
            "{name}: {} points, {:.1} mm of {:.1}; {fit:?}; {q:?}; {:?}",
            line.points.len(),
            line.length_mm(),
            l.axis_length_mm(),
            line.branches
        );
        let r0 = l.radius[0];
        assert!(
            fit.start_off_mm < 0.5 * r0,
            "{name}: starts off the opening: {fit:?}"
        );
        assert!(fit.coverage >= 0.9, "{name}: covers too little: {fit:?}");
        assert!(
            q.inside_fraction >= 0.95,
            "{name}: outside the lumen: {q:?}"
        );
        assert!(
            q.wall_ratio_mean >= min_ratio,
            "{name}: near the wall: {q:?}"
        );
        assert!(fit.max_off_radii < 0.5, "{name}: off the axis: {fit:?}");
        assert!(
            fit.max_tangent_deg < 20.0,
            "{name}: tangent off the axis: {fit:?}"
        );
        line
    }

    /// One branch, at the carina (where the lumens part: past the junction of the axes by
    /// about the branches' radii), the 16 mm lumen followed and the 10 mm one left.
    fn assert_one_branch(line: &Centerline, l: &Lumen) {
        let [b] = line.branches.as_slice() else {
            panic!("one branch expected: {:?}", line.branches);
        };
        let at = l.branch_arc_mm.unwrap();
        assert!(
            b.arc_mm > at && b.arc_mm < at + 25.0,
            "branch at {b:?}, axes join at {at}"
        );
        assert!((b.followed_mm - 16.0).abs() < 3.0, "{b:?}");
        assert!(
            b.left_mm.len() == 1 && (b.left_mm[0] - 10.0).abs() < 3.0,
            "{b:?}"
        );
    }

    #[test]
    fn march_enters_a_y_branch_at_its_widest_opening_and_takes_the_widest_branch() {
        // far from the origin, the wider branch turning more than the narrower one
        let l = tm::y_branch().far();
        let line = assert_follows("y", &l, false, 0.75);
        assert_one_branch(&line, &l);
        // the wider branch turns far more, or the narrower one goes straight on: the
        // straightest way on is the wrong one
        for (w, n) in [(55.0, 15.0), (70.0, 0.0)] {
            let l = tm::y_branch_at(w, n).far();
            let line = assert_follows(&format!("y {w}/{n}"), &l, false, 0.75);
            assert_one_branch(&line, &l);
        }
    }

    #[test]
    fn march_follows_a_curved_narrowing_or_holed_open_tube_far_from_the_origin() {
        // each without a branch, the share of the true axis it must follow
        for (name, mesh, share) in [
            ("curved", tm::curved_tube(), 0.9),
            ("narrowing", tm::narrowing(), 0.85),
            ("holes", tm::holed_tube(), 0.9),
        ] {
            let line = assert_follows(name, &mesh.far(), true, share);
            assert!(line.branches.is_empty(), "{name}: {:?}", line.branches);
        }
    }

    #[test]
    fn far_from_the_origin_gives_the_same_line_moved() {
        // f64 differences keep the slicing exact enough 1100 mm out: the line moves with the
        // mesh and nothing else changes
        let near = tm::y_branch().placed(tm::tilt(0.7, -0.5, 0.3), DVec3::ZERO);
        let far = tm::y_branch().far();
        let (a, qa, _) = measure(&near, false);
        let (b, qb, _) = measure(&far, false);
        assert_eq!(a.points.len(), b.points.len());
        let d = a
            .points
            .iter()
            .zip(&b.points)
            .map(|(p, q)| (*q - tm::FAR).distance(*p))
            .fold(0.0, f64::max);
        assert!(d < 1e-6, "the line moved by {d} mm more than the mesh");
        assert!((qa.wall_ratio_mean - qb.wall_ratio_mean).abs() < 1e-6);
        assert_eq!(a.branches.len(), b.branches.len());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(10))]
        /// The Y-branch turned and moved anywhere within 1.5 m keeps its centre line.
        #[test]
        fn a_y_branch_turned_and_moved_anywhere_keeps_its_centre_line(
            yaw in -3.1f64..3.1,
            pitch in -1.5f64..1.5,
            roll in -3.1f64..3.1,
            offset in proptest::array::uniform3(-1500.0f64..1500.0),
        ) {
            static Y: std::sync::OnceLock<Lumen> = std::sync::OnceLock::new();
            let l = Y.get_or_init(tm::y_branch).clone();
            let l = l.placed(tm::tilt(yaw, pitch, roll), DVec3::from_array(offset));
            let (line, q, fit) = measure(&l, false);
            proptest::prop_assert!(fit.coverage >= 0.9, "{fit:?}");
            proptest::prop_assert!(fit.start_off_mm < 5.0, "{fit:?}");
            proptest::prop_assert!(q.inside_fraction >= 0.95, "{q:?}");
            proptest::prop_assert!(fit.max_tangent_deg < 20.0, "{fit:?}");
            proptest::prop_assert_eq!(line.branches.len(), 1);
        }
    }

    #[test]
    fn arc_of_projects_onto_the_line() {
        let c = resample(&[DVec3::ZERO, DVec3::X * 100.0], 1.0);
        let far = DVec3::new(0.0, 0.0, 1100.0);
        let c2 = Centerline {
            points: c.points.iter().map(|p| *p + far).collect(),
            arc_mm: c.arc_mm.clone(),
            ..Default::default()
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
