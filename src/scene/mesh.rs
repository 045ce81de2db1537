//! The triangle mesh every reader produces and every bake stage consumes.
//!
//! Positions are `f64` while baking: BodyParts3D organs sit ~1100 mm from the origin, where an
//! `f32` has a step of ~0.1 µm, and differences of nearby positions lose digits. Bake stages
//! work on differences (edges, offsets from a patch origin) in `f64` and only the output is
//! narrowed to `f32`.

use glam::DVec3;

/// An indexed triangle mesh in millimetres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// Axis-aligned bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: DVec3,
    pub max: DVec3,
}

impl Bounds {
    pub fn diagonal(&self) -> f64 {
        (self.max - self.min).length()
    }
    pub fn center(&self) -> DVec3 {
        (self.max + self.min) * 0.5
    }
}

impl Mesh {
    pub fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self {
            positions,
            triangles,
        }
    }

    /// The simplest lumen: a straight tube of `radius_mm` along +Z from 0 to `length_mm`,
    /// `rings + 1` rings of `segments` corners, open at both ends and wound so that its
    /// normals face the axis (what a bake expects). The tests', benches' and examples' tube.
    pub fn straight_tube(radius_mm: f64, length_mm: f64, rings: usize, segments: usize) -> Self {
        let mut p = Vec::with_capacity((rings + 1) * segments);
        for k in 0..=rings {
            for s in 0..segments {
                let a = std::f64::consts::TAU * s as f64 / segments as f64;
                let z = length_mm * k as f64 / rings as f64;
                p.push(DVec3::new(radius_mm * a.cos(), radius_mm * a.sin(), z));
            }
        }
        let id = |k: usize, s: usize| (k * segments + s % segments) as u32;
        let mut t = Vec::with_capacity(2 * rings * segments);
        for k in 0..rings {
            for s in 0..segments {
                t.push([id(k, s), id(k + 1, s), id(k, s + 1)]);
                t.push([id(k, s + 1), id(k + 1, s), id(k + 1, s + 1)]);
            }
        }
        Self::new(p, t)
    }

    /// Bounds of the referenced and unreferenced vertices alike; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<Bounds> {
        let first = *self.positions.first()?;
        let mut b = Bounds {
            min: first,
            max: first,
        };
        for p in &self.positions {
            b.min = b.min.min(*p);
            b.max = b.max.max(*p);
        }
        Some(b)
    }

    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Twice the area vector of triangle `t` (unnormalised face normal, right-hand rule).
    pub fn area_vector(&self, t: usize) -> DVec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a)
    }

    /// Signed volume enclosed by the mesh (positive when wound counter-clockwise seen from
    /// outside). Computed relative to the bounds' centre so that a mesh far from the origin
    /// does not cancel digits.
    pub fn signed_volume(&self, tris: impl Iterator<Item = usize>) -> f64 {
        let origin = self.bounds().map(|b| b.center()).unwrap_or(DVec3::ZERO);
        tris.map(|t| {
            let [a, b, c] = self.corners(t);
            (a - origin).dot((b - origin).cross(c - origin)) / 6.0
        })
        .sum()
    }

    /// Merge vertices closer than `tolerance` (STL has no shared vertices). Returns the number
    /// of vertices removed. Uses a hash grid with cell = tolerance and checks the 8 cells that
    /// can hold a point within the tolerance, so the result does not depend on where the grid
    /// lines fall for points that are not near a cell corner.
    pub fn weld(&mut self, tolerance: f64) -> usize {
        use std::collections::HashMap;
        if !(tolerance > 0.0) || self.positions.is_empty() {
            return 0;
        }
        let cell = |p: DVec3| -> [i64; 3] {
            let q = p / tolerance;
            [q.x.floor() as i64, q.y.floor() as i64, q.z.floor() as i64]
        };
        let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut remap = vec![0u32; self.positions.len()];
        let mut kept: Vec<DVec3> = Vec::with_capacity(self.positions.len() / 4);
        let tol2 = tolerance * tolerance;
        for (i, &p) in self.positions.iter().enumerate() {
            let c = cell(p);
            let q = p / tolerance;
            let frac = [q.x - q.x.floor(), q.y - q.y.floor(), q.z - q.z.floor()];
            let step = |k: usize| if frac[k] < 0.5 { -1 } else { 1 };
            let mut found = None;
            'search: for dx in [0, step(0)] {
                for dy in [0, step(1)] {
                    for dz in [0, step(2)] {
                        if let Some(list) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &k in list {
                                if kept[k as usize].distance_squared(p) <= tol2 {
                                    found = Some(k);
                                    break 'search;
                                }
                            }
                        }
                    }
                }
            }
            remap[i] = match found {
                Some(k) => k,
                None => {
                    let k = kept.len() as u32;
                    kept.push(p);
                    grid.entry(c).or_default().push(k);
                    k
                }
            };
        }
        let removed = self.positions.len() - kept.len();
        for t in &mut self.triangles {
            for v in t.iter_mut() {
                *v = remap[*v as usize];
            }
        }
        self.positions = kept;
        removed
    }
}

/// Vertex → corner incidence in compressed rows: the corners (`3 * triangle + k`) that use
/// each vertex. A triangle that repeats a vertex appears once per repeated corner.
#[derive(Clone, Debug, Default)]
pub struct Incidence {
    offsets: Vec<u32>,
    corners: Vec<u32>,
}

impl Incidence {
    pub fn new(mesh: &Mesh) -> Self {
        let nv = mesh.positions.len();
        let mut offsets = vec![0u32; nv + 1];
        for tri in &mesh.triangles {
            for &v in tri {
                offsets[v as usize + 1] += 1;
            }
        }
        for i in 0..nv {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut corners = vec![0u32; mesh.triangles.len() * 3];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for (k, &v) in tri.iter().enumerate() {
                corners[fill[v as usize] as usize] = (3 * t + k) as u32;
                fill[v as usize] += 1;
            }
        }
        Self { offsets, corners }
    }

    /// Corners (`3 * triangle + k`) that use vertex `v`.
    pub fn corners(&self, v: usize) -> &[u32] {
        &self.corners[self.offsets[v] as usize..self.offsets[v + 1] as usize]
    }

    pub fn vertex_count(&self) -> usize {
        self.offsets.len() - 1
    }
}

/// Zero-area guard: a triangle counts as degenerate when its doubled area is below this
/// fraction of its longest squared edge (slivers and collinear corners included).
pub const DEGENERATE_RATIO: f64 = 1e-12;

/// True when triangle `t` has (numerically) no area.
pub fn is_degenerate(mesh: &Mesh, t: usize) -> bool {
    let [a, b, c] = mesh.corners(t);
    let longest = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    let area2 = (b - a).cross(c - a).length();
    !(area2 > DEGENERATE_RATIO * longest) || longest == 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weld_merges_coincident_and_keeps_distinct() {
        let mut m = Mesh::new(
            vec![
                DVec3::new(0.0, 0.0, 0.0),
                DVec3::new(1.0, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 0.0),
                DVec3::new(1.0 + 1e-9, 0.0, 0.0),
                DVec3::new(0.0, 1.0, 1e-9),
                DVec3::new(1.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2], [3, 5, 4]],
        );
        let removed = m.weld(1e-6);
        assert_eq!(removed, 2);
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles[1], [1, 3, 2]);
    }

    #[test]
    fn weld_across_cell_boundary() {
        // Two points straddling a grid line at distance < tolerance must still merge.
        let tol = 0.1;
        let mut m = Mesh::new(
            vec![DVec3::new(0.0999, 0.0, 0.0), DVec3::new(0.1001, 0.0, 0.0)],
            vec![[0, 1, 1]],
        );
        assert_eq!(m.weld(tol), 1);
    }

    #[test]
    fn signed_volume_far_from_origin() {
        // Unit tetrahedron shifted to z = 1100 mm keeps its volume to many digits.
        let o = DVec3::new(30.0, -150.0, 1100.0);
        let m = Mesh::new(
            vec![o, o + DVec3::X, o + DVec3::Y, o + DVec3::Z],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        );
        let v = m.signed_volume(0..4);
        assert!((v - 1.0 / 6.0).abs() < 1e-12, "{v}");
    }

    #[test]
    fn degenerate_detection() {
        let m = Mesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::new(2.0, 0.0, 0.0), DVec3::Y],
            vec![[0, 1, 2], [0, 1, 3], [0, 0, 1]],
        );
        assert!(is_degenerate(&m, 0));
        assert!(!is_degenerate(&m, 1));
        assert!(is_degenerate(&m, 2));
    }
}
