//! Test meshes for the centre line (tests only): lumens shaped like real segmentations rather
//! than like the phantom. A Y-branching airway, a curved tube, a lumen with a narrowing and a
//! tube with holes in its wall, all open at their ends, wound with normals into the lumen, and
//! placed ~1100 mm from the origin and rotated off the axes as BodyParts3D and CT meshes are.
//! Each comes with its true main axis (the lumen the centre line should follow), so tests can
//! measure coverage, distance and tangent error against it.

use super::centerline::Centerline;
use super::mesh::Mesh;
use glam::{DMat3, DQuat, DVec3, EulerRot};
use std::collections::HashMap;

/// A test lumen and what is known about it by construction.
#[derive(Clone, Debug)]
pub struct Lumen {
    pub mesh: Mesh,
    /// The main lumen's true axis, densely sampled: from the opening the scope enters through
    /// to the far end, through the widest branch at a branch.
    pub axis: Vec<DVec3>,
    /// Local lumen radius at each axis point.
    pub radius: Vec<f64>,
    /// Arc length along `axis` of the branch point, if any, and the branch left there.
    pub branch_arc_mm: Option<f64>,
    pub left_axis: Vec<DVec3>,
}

/// Where the test meshes are put: ~1140 mm from the origin.
pub const FAR: DVec3 = DVec3::new(900.0, -600.0, 350.0);

/// A rotation off every coordinate axis.
pub fn tilt(yaw: f64, pitch: f64, roll: f64) -> DMat3 {
    DMat3::from_quat(DQuat::from_euler(EulerRot::ZYX, yaw, pitch, roll))
}

impl Lumen {
    /// The same lumen under `world_from_local = (rotation, offset)`.
    pub fn placed(mut self, rotation: DMat3, offset: DVec3) -> Self {
        let f = |p: &mut DVec3| *p = rotation * *p + offset;
        self.mesh.positions.iter_mut().for_each(f);
        self.axis.iter_mut().for_each(f);
        self.left_axis.iter_mut().for_each(f);
        self
    }

    /// Placed far from the origin and tilted, as the tests use it.
    pub fn far(self) -> Self {
        self.placed(tilt(0.7, -0.5, 0.3), FAR)
    }

    pub fn axis_length_mm(&self) -> f64 {
        polyline_length(&self.axis)
    }
}

pub fn polyline_length(p: &[DVec3]) -> f64 {
    p.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Nearest point of a polyline to `q`: (arc length there, distance, segment index).
pub fn project(q: DVec3, line: &[DVec3]) -> (f64, f64, usize) {
    let mut best = (0.0, f64::INFINITY, 0);
    let mut s0 = 0.0;
    for (i, w) in line.windows(2).enumerate() {
        let f = super::centerline::segment_fraction(q, w[0], w[1]);
        let d = q.distance(w[0].lerp(w[1], f));
        let len = w[0].distance(w[1]);
        if d < best.1 {
            best = (s0 + f * len, d, i);
        }
        s0 += len;
    }
    best
}

/// How a centre line fits a lumen's true axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fit {
    /// Fraction of the axis's length spanned by line points within half a radius of it.
    pub coverage: f64,
    /// Distance of the line's first point from the axis's first point.
    pub start_off_mm: f64,
    /// Largest distance of a line point from the axis, in local radii, away from the branch
    /// (where the lumen's centre is not on either branch's axis).
    pub max_off_radii: f64,
    /// Largest angle between the line's tangent and the axis's, away from the branch.
    pub max_tangent_deg: f64,
}

impl Lumen {
    /// Measure `line` against the true axis; distance and tangent are not checked within
    /// `skip_mm` of the branch point (where the true axis has a corner).
    pub fn fit(&self, line: &Centerline, skip_mm: f64) -> Fit {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut off, mut ang) = (0.0f64, 0.0f64);
        for (p, &s) in line.points.iter().zip(&line.arc_mm) {
            let (sa, d, i) = project(*p, &self.axis);
            let r = self.radius[i].max(1e-9);
            if d <= 0.5 * r {
                lo = lo.min(sa);
                hi = hi.max(sa);
            }
            let near_branch = self.branch_arc_mm.is_some_and(|b| (sa - b).abs() < skip_mm);
            if !near_branch {
                off = off.max(d / r);
            }
            let at_end = sa < 2.0 || sa > self.axis_length_mm() - 2.0;
            if !near_branch && !at_end && line.points.len() > 1 {
                let t = line.tangent_at(s);
                let a = (self.axis[i + 1] - self.axis[i]).normalize();
                ang = ang.max(t.dot(a).clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
        Fit {
            coverage: if hi > lo {
                (hi - lo) / self.axis_length_mm()
            } else {
                0.0
            },
            start_off_mm: line
                .points
                .first()
                .map(|p| p.distance(self.axis[0]))
                .unwrap_or(f64::INFINITY),
            max_off_radii: off,
            max_tangent_deg: ang,
        }
    }
}

/// Rotation-minimising frames along a polyline (double reflection, Wang et al. 2008).
fn frames(axis: &[DVec3]) -> Vec<(DVec3, DVec3)> {
    let n = axis.len();
    let tangent = |i: usize| (axis[(i + 1).min(n - 1)] - axis[i.saturating_sub(1)]).normalize();
    let t0 = tangent(0);
    let (u0, _) = t0.any_orthonormal_pair();
    let mut out = vec![(u0, t0.cross(u0))];
    for i in 1..n {
        let (u, _) = out[i - 1];
        let (ti, tj) = (tangent(i - 1), tangent(i));
        let v1 = axis[i] - axis[i - 1];
        let c1 = v1.length_squared().max(1e-300);
        let ul = u - v1 * (2.0 / c1 * v1.dot(u));
        let tl = ti - v1 * (2.0 / c1 * v1.dot(ti));
        let v2 = tj - tl;
        let c2 = v2.length_squared();
        let un = if c2 > 1e-300 {
            ul - v2 * (2.0 / c2 * v2.dot(ul))
        } else {
            ul
        };
        let un = (un - tj * un.dot(tj)).normalize();
        out.push((un, tj.cross(un)));
    }
    out
}

/// A tube swept along `axis` with radius `radius[i]` at ring i, `seg` vertices a ring, open at
/// both ends, normals into the lumen.
pub fn sweep(axis: &[DVec3], radius: &[f64], seg: usize) -> Mesh {
    let fr = frames(axis);
    let mut pos = Vec::with_capacity(axis.len() * seg);
    for (i, c) in axis.iter().enumerate() {
        let (u, v) = fr[i];
        for j in 0..seg {
            let th = j as f64 / seg as f64 * std::f64::consts::TAU;
            pos.push(*c + (u * th.cos() + v * th.sin()) * radius[i]);
        }
    }
    let mut tris = Vec::new();
    let q = |i: usize, j: usize| (i * seg + j % seg) as u32;
    for i in 0..axis.len() - 1 {
        for j in 0..seg {
            tris.push([q(i, j), q(i + 1, j), q(i, j + 1)]);
            tris.push([q(i, j + 1), q(i + 1, j), q(i + 1, j + 1)]);
        }
    }
    let mut m = Mesh::new(pos, tris);
    // wind inward: towards the ring's centre
    let centre_of = |v: u32| axis[v as usize / seg];
    for t in 0..m.triangles.len() {
        let [a, b, c] = m.corners(t);
        let n = (b - a).cross(c - a);
        if n.dot(centre_of(m.triangles[t][0]) - a) < 0.0 {
            m.triangles[t].swap(1, 2);
        }
    }
    m
}

/// Points of a polyline every `ds` mm from `a` to `b`.
fn segment(a: DVec3, b: DVec3, ds: f64) -> Vec<DVec3> {
    let n = ((a.distance(b) / ds).ceil() as usize).max(1);
    (0..=n).map(|i| a.lerp(b, i as f64 / n as f64)).collect()
}

fn lumen(axis: Vec<DVec3>, radius: Vec<f64>, seg: usize) -> Lumen {
    Lumen {
        mesh: sweep(&axis, &radius, seg),
        axis,
        radius,
        branch_arc_mm: None,
        left_axis: Vec::new(),
    }
}

/// (b) A tube 20 mm across bent through 120° on a 100 mm radius, with 30 mm straight at each
/// end, open at both ends (~270 mm of axis).
pub fn curved_tube() -> Lumen {
    let mut axis = segment(DVec3::ZERO, DVec3::Z * 30.0, 2.0);
    let (rb, sweep_rad) = (100.0, 120f64.to_radians());
    let n = (rb * sweep_rad / 2.0).ceil() as usize;
    for i in 1..=n {
        let a = sweep_rad * i as f64 / n as f64;
        axis.push(DVec3::new(rb * (1.0 - a.cos()), 0.0, 30.0 + rb * a.sin()));
    }
    let end = *axis.last().unwrap();
    let dir = DVec3::new(sweep_rad.sin(), 0.0, sweep_rad.cos());
    axis.extend(segment(end, end + dir * 30.0, 2.0).into_iter().skip(1));
    let radius = vec![10.0; axis.len()];
    lumen(axis, radius, 40)
}

/// (c) A straight lumen 240 mm long whose radius goes 20 → 6 → 20 mm (a smooth stricture
/// 80 mm long in the middle), open at both ends.
pub fn narrowing() -> Lumen {
    let axis = segment(DVec3::ZERO, DVec3::Z * 240.0, 1.5);
    let radius = axis
        .iter()
        .map(|p| {
            let x = ((p.z - 120.0) / 40.0).clamp(-1.0, 1.0);
            20.0 - 14.0 * 0.5 * (1.0 + (x * std::f64::consts::PI).cos())
        })
        .collect();
    lumen(axis, radius, 64)
}

/// (d) A straight tube 20 mm across and 200 mm long with holes in its wall: three windows of
/// about a sixth of the circumference by 8 mm, and a few single missing triangles.
pub fn holed_tube() -> Lumen {
    let axis = segment(DVec3::ZERO, DVec3::Z * 200.0, 2.0);
    let radius = vec![10.0; axis.len()];
    let seg = 36;
    let mut l = lumen(axis, radius, seg);
    // triangle 2 (i seg + j) + k lies in ring gap i, sector j
    let mut drop = std::collections::HashSet::new();
    for (ring, sector) in [(20usize, 0usize), (45, 12), (70, 25)] {
        for i in ring..ring + 4 {
            for j in sector..sector + 6 {
                drop.insert(2 * (i * seg + j % seg));
                drop.insert(2 * (i * seg + j % seg) + 1);
            }
        }
    }
    for t in [
        2 * (30 * seg + 5),
        2 * (55 * seg + 20) + 1,
        2 * (85 * seg + 33),
    ] {
        drop.insert(t);
    }
    let tris = std::mem::take(&mut l.mesh.triangles);
    l.mesh.triangles = tris
        .into_iter()
        .enumerate()
        .filter(|(t, _)| !drop.contains(t))
        .map(|(_, t)| t)
        .collect();
    l
}

/// Distance from `p` to the segment ab.
fn to_segment(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let e = b - a;
    let f = ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0);
    p.distance(a + e * f)
}

/// Polynomial smooth minimum (Quilez) with blend width k.
fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// (a) A Y-branching airway: a trunk 20 mm across and 80 mm long splits into a wider branch
/// (16 mm across, 40° off the trunk) and a narrower one (10 mm, 25° the other way), each
/// 100 mm long. The wider branch turns more, so following the straightest branch is wrong.
/// Built as the zero set of a smooth union of three cylinders (marching tetrahedra), so the
/// carina is one manifold surface as in a segmentation, and cut open at the three ends.
pub fn y_branch() -> Lumen {
    y_branch_at(40.0, 25.0)
}

/// [`y_branch`] with the wider branch `wide_deg` off the trunk and the narrower one
/// `narrow_deg` the other way.
pub fn y_branch_at(wide_deg: f64, narrow_deg: f64) -> Lumen {
    let j = DVec3::Z * 80.0;
    let (aw, an) = (wide_deg.to_radians(), narrow_deg.to_radians());
    let dw = DVec3::new(aw.sin(), 0.0, aw.cos());
    let dn = DVec3::new(-an.sin(), 0.0, an.cos());
    let (rt, rw, rn, len) = (10.0, 8.0, 5.0, 100.0);
    let f = |p: DVec3| {
        let t = to_segment(p, DVec3::Z * -20.0, j) - rt;
        let w = to_segment(p, j, j + dw * (len + 20.0)) - rw;
        let n = to_segment(p, j, j + dn * (len + 20.0)) - rn;
        smin(smin(t, w, 3.0), n, 3.0)
    };
    let keep = |p: DVec3| p.z >= 0.0 && (p - j).dot(dw) <= len && (p - j).dot(dn) <= len;
    let reach = |dir: DVec3, r: f64| (j + dir * (len + 6.0)).abs() + r + 6.0;
    let lo = DVec3::new(-reach(dn, rn).x, -16.0, -6.0);
    let hi = DVec3::new(reach(dw, rw).x, 16.0, reach(dn, rn).z.max(reach(dw, rw).z));
    let mesh = crop(polygonize(&f, lo, hi, 1.25), keep);
    let mut axis = segment(DVec3::ZERO, j, 1.0);
    axis.extend(segment(j, j + dw * len, 1.0).into_iter().skip(1));
    let radius = axis
        .iter()
        .map(|p| if p.z <= j.z { rt } else { rw })
        .collect();
    Lumen {
        mesh,
        axis,
        radius,
        branch_arc_mm: Some(80.0),
        left_axis: segment(j, j + dn * len, 1.0),
    }
}

/// Triangles whose centroid passes `keep`, and only the vertices they use.
pub fn crop(m: Mesh, keep: impl Fn(DVec3) -> bool) -> Mesh {
    let mut remap = vec![u32::MAX; m.positions.len()];
    let mut pos = Vec::new();
    let mut tris = Vec::new();
    for t in 0..m.triangles.len() {
        let [a, b, c] = m.corners(t);
        if !keep((a + b + c) / 3.0) {
            continue;
        }
        tris.push(m.triangles[t].map(|v| {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = pos.len() as u32;
                pos.push(m.positions[v as usize]);
            }
            remap[v as usize]
        }));
    }
    Mesh::new(pos, tris)
}

/// The zero set of `f` (negative inside the lumen) over the box `lo`..`hi` with cells of `h`
/// mm, by marching tetrahedra (six per cube, split along the main diagonal, so that faces of
/// neighbouring cubes agree). Vertices on grid edges are shared, so the surface is manifold
/// away from the box; triangles are wound with normals towards f < 0.
pub fn polygonize(f: &dyn Fn(DVec3) -> f64, lo: DVec3, hi: DVec3, h: f64) -> Mesh {
    let n = ((hi - lo) / h).ceil().as_uvec3() + 1;
    let (nx, ny, nz) = (n.x as usize, n.y as usize, n.z as usize);
    let at = |i: usize, j: usize, k: usize| lo + DVec3::new(i as f64, j as f64, k as f64) * h;
    let id = |i: usize, j: usize, k: usize| (k * ny + j) * nx + i;
    let mut val = vec![0.0; nx * ny * nz];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let v = f(at(i, j, k));
                // never exactly zero, so every crossing is on an edge interior
                val[id(i, j, k)] = if v == 0.0 { 1e-9 } else { v };
            }
        }
    }
    const TETS: [[usize; 4]; 6] = [
        [0, 1, 3, 7],
        [0, 1, 5, 7],
        [0, 2, 3, 7],
        [0, 2, 6, 7],
        [0, 4, 5, 7],
        [0, 4, 6, 7],
    ];
    let mut pos: Vec<DVec3> = Vec::new();
    let mut on_edge: HashMap<(usize, usize), u32> = HashMap::new();
    let mut tris: Vec<[u32; 3]> = Vec::new();
    for k in 0..nz - 1 {
        for j in 0..ny - 1 {
            for i in 0..nx - 1 {
                let corner: [usize; 8] =
                    std::array::from_fn(|c| id(i + (c & 1), j + ((c >> 1) & 1), k + (c >> 2)));
                let neg = corner.iter().filter(|&&c| val[c] < 0.0).count();
                if neg == 0 || neg == 8 {
                    continue;
                }
                for tet in TETS {
                    let g = tet.map(|c| corner[c]);
                    let inside: Vec<usize> = g.iter().copied().filter(|&c| val[c] < 0.0).collect();
                    let outside: Vec<usize> =
                        g.iter().copied().filter(|&c| val[c] >= 0.0).collect();
                    let mut vert = |a: usize, b: usize| {
                        let key = (a.min(b), a.max(b));
                        *on_edge.entry(key).or_insert_with(|| {
                            let p = |c: usize| at(c % nx, (c / nx) % ny, c / (nx * ny));
                            let t = (val[a] / (val[a] - val[b])).clamp(0.02, 0.98);
                            pos.push(p(a).lerp(p(b), t));
                            pos.len() as u32 - 1
                        })
                    };
                    match (inside.len(), outside.len()) {
                        (1, 3) | (3, 1) => {
                            let (one, three) = if inside.len() == 1 {
                                (inside[0], &outside)
                            } else {
                                (outside[0], &inside)
                            };
                            let v: Vec<u32> = three.iter().map(|&o| vert(one, o)).collect();
                            tris.push([v[0], v[1], v[2]]);
                        }
                        (2, 2) => {
                            let (a, b, c, d) = (inside[0], inside[1], outside[0], outside[1]);
                            // the quad a-c, a-d, b-d, b-c, as two triangles
                            let q = [vert(a, c), vert(a, d), vert(b, d), vert(b, c)];
                            tris.push([q[0], q[1], q[2]]);
                            tris.push([q[0], q[2], q[3]]);
                        }
                        _ => {}
                    }
                }
            }
        }
    }
    let mut m = Mesh::new(pos, tris);
    // wind towards f < 0 by the field's gradient
    let e = h * 0.25;
    for t in 0..m.triangles.len() {
        let [a, b, c] = m.corners(t);
        let p = (a + b + c) / 3.0;
        let grad = DVec3::new(
            f(p + DVec3::X * e) - f(p - DVec3::X * e),
            f(p + DVec3::Y * e) - f(p - DVec3::Y * e),
            f(p + DVec3::Z * e) - f(p - DVec3::Z * e),
        );
        if (b - a).cross(c - a).dot(grad) > 0.0 {
            m.triangles[t].swap(1, 2);
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::topology;

    #[test]
    fn test_meshes_are_manifold_open_and_wound_into_the_lumen() {
        for (name, l) in [
            ("y", y_branch()),
            ("curved", curved_tube()),
            ("narrowing", narrowing()),
            ("holes", holed_tube()),
        ] {
            let topo = topology::dual_graph(&l.mesh);
            assert_eq!(topo.nonmanifold_edges, 0, "{name}");
            assert_eq!(topo.inconsistent_edges, 0, "{name}");
            assert!(!topo.boundary.is_empty(), "{name} is open");
            assert_eq!(topology::components(&topo).1, 1, "{name}");
            // normals point towards the axis
            let mut wrong = 0;
            for t in 0..l.mesh.triangles.len() {
                let [a, b, c] = l.mesh.corners(t);
                let p = (a + b + c) / 3.0;
                let (_, _, i) = project(p, &l.axis);
                let near = if l.left_axis.len() > 1 {
                    let (_, dl, k) = project(p, &l.left_axis);
                    if dl < project(p, &l.axis).1 {
                        l.left_axis[k]
                    } else {
                        l.axis[i]
                    }
                } else {
                    l.axis[i]
                };
                if (b - a).cross(c - a).dot(near - p) < 0.0 {
                    wrong += 1;
                }
            }
            assert!(
                wrong * 100 < l.mesh.triangles.len(),
                "{name}: {wrong} outward"
            );
        }
    }
}
