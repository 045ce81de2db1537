//! Potentially visible sets along the centre line (issue 12 §1): inside a tube almost every
//! triangle is hidden behind a bend, so the bake finds, for each cell of arc length along
//! the centre line, the triangles that can be seen from anywhere in the lumen around it in
//! any direction (so from any roll and any bend of the head, retroflexion included), and
//! the renderer draws only the chunks that hold one of them.
//!
//! How, on the CPU (the bake has no GPU): from sample points spread over the lumen around
//! each cell's centre (the centre itself and points part way to the wall in 26 directions),
//! an ID buffer is cast into the wall's BVH: one ray per direction of a Fibonacci sphere,
//! the first triangle each ray meets is seen, a ray that lands far away is cast again as
//! finer ones (so neighbouring rays land at most `gap_mm` apart, up to 8×8 finer), and where
//! neighbouring rays still land more than half a millimetre apart, every triangle within
//! that distance of the hit is seen too (the wall between the rays). Every sample point belongs to the cell whose
//! centre is nearest; the sets are then made conservative by giving each cell the union of
//! its own and its neighbours' sets and every triangle sharing a corner with one seen, and
//! the renderer widens each triangle to its chunk (a chunk seen by one ray is drawn whole). A camera farther from its cell's centre than that
//! cell's samples reached (the scope pushed through the wall, or a pocket no sample found)
//! draws every chunk: never less than right. Tests hold frames drawn with the sets to frames
//! drawn with every chunk, pixel for pixel, on a sweep of poses between the samples.

use super::centerline::Centerline;
use glam::{DVec3, Vec3};

/// How finely the bake samples visibility.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisibilityParams {
    /// Length of a cell along the centre line.
    pub cell_mm: f64,
    /// Rays cast from each sample point (the ID buffer's pixels, over the whole sphere).
    /// The defaults are the cheapest of those measured that lose no pixel on the phantom's
    /// sweep (docs/PERFORMANCE.md, "Draw only what the scope can see").
    pub rays: usize,
    /// Where between a cell's centre and the wall its sample points lie (fractions of the
    /// distance to the wall in each of 26 directions).
    pub fractions: [f64; 2],
    /// Where neighbouring rays land farther apart than this on the wall, the ray is cast
    /// again as up to 8×8 finer ones.
    pub gap_mm: f64,
}

impl Default for VisibilityParams {
    fn default() -> Self {
        Self {
            cell_mm: 30.0,
            rays: 1024,
            fractions: [0.45, 0.9],
            gap_mm: 6.0,
        }
    }
}

/// The sets: a bit per triangle (of the baked triangles, in their order) per cell.
#[derive(Clone, Debug, PartialEq)]
pub struct Visibility {
    pub cell_mm: f32,
    /// Each cell's centre on the centre line (the baked vertices' frame).
    pub centres: Vec<[f32; 3]>,
    /// How far from its centre a camera may be and still use the cell's set.
    pub reach_mm: Vec<f32>,
    /// Triangles the sets are over.
    pub triangles: usize,
    /// `cells × words()` words; bit `t` of a cell's words: triangle `t` may be seen from it.
    pub bits: Vec<u64>,
}

impl Visibility {
    /// Words per cell.
    pub fn words(&self) -> usize {
        self.triangles.div_ceil(64)
    }

    pub fn cells(&self) -> usize {
        self.centres.len()
    }

    /// The cell whose set holds for a camera at `p` (the baked vertices' frame): the nearest
    /// centre, if `p` is within its reach; None: draw everything.
    pub fn cell_of(&self, p: DVec3) -> Option<usize> {
        let p = p.as_vec3();
        let (k, d2) = self
            .centres
            .iter()
            .enumerate()
            .map(|(k, c)| (k, (Vec3::from(*c) - p).length_squared()))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        (d2.is_finite() && d2.sqrt() <= self.reach_mm[k]).then_some(k)
    }

    /// May triangle `t` be seen from cell `cell`?
    pub fn visible(&self, cell: usize, t: usize) -> bool {
        t < self.triangles && has(&self.bits[cell * self.words()..], t)
    }

    /// Triangles potentially visible from a cell.
    pub fn count(&self, cell: usize) -> usize {
        let w = self.words();
        self.bits[cell * w..(cell + 1) * w]
            .iter()
            .map(|b| b.count_ones() as usize)
            .sum()
    }

    /// Little-endian: cell_mm f32, cells u32, triangles u32, centres 3 f32 each, reach f32
    /// each, then the words.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&self.cell_mm.to_le_bytes());
        out.extend_from_slice(&(self.cells() as u32).to_le_bytes());
        out.extend_from_slice(&(self.triangles as u32).to_le_bytes());
        for c in &self.centres {
            for x in c {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        for r in &self.reach_mm {
            out.extend_from_slice(&r.to_le_bytes());
        }
        for b in &self.bits {
            out.extend_from_slice(&b.to_le_bytes());
        }
        out
    }

    /// The inverse of [`Self::to_bytes`]; an empty slice is no sets. Any other length than
    /// the header says is an error.
    pub fn from_bytes(b: &[u8]) -> Result<Option<Self>, String> {
        if b.is_empty() {
            return Ok(None);
        }
        let f32_at = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        let u32_at = |o: usize| u32::from_le_bytes(b[o..o + 4].try_into().unwrap());
        if b.len() < 12 {
            return Err("visibility section shorter than its header".into());
        }
        let (cell_mm, cells, triangles) = (f32_at(0), u32_at(4) as usize, u32_at(8) as usize);
        let words = triangles.div_ceil(64);
        let want = cells.checked_mul(16).and_then(|h| {
            cells
                .checked_mul(words)?
                .checked_mul(8)?
                .checked_add(h + 12)
        });
        if want != Some(b.len()) {
            return Err(format!(
                "visibility section is {} bytes, its header ({cells} cells, {triangles} triangles) says otherwise",
                b.len()
            ));
        }
        let mut o = 12;
        let mut centres = Vec::with_capacity(cells);
        for _ in 0..cells {
            centres.push([f32_at(o), f32_at(o + 4), f32_at(o + 8)]);
            o += 12;
        }
        let mut reach_mm = Vec::with_capacity(cells);
        for _ in 0..cells {
            reach_mm.push(f32_at(o));
            o += 4;
        }
        let bits = b[o..]
            .chunks_exact(8)
            .map(|w| u64::from_le_bytes(w.try_into().unwrap()))
            .collect();
        Ok(Some(Self {
            cell_mm,
            centres,
            reach_mm,
            triangles,
            bits,
        }))
    }
}

/// `n` directions spread evenly over the sphere (a Fibonacci lattice).
pub fn sphere_directions(n: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f32;
            Vec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// The 26 directions to the faces, edges and corners of a cube.
fn cube_directions() -> Vec<Vec3> {
    let mut d = Vec::new();
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    d.push(Vec3::new(x as f32, y as f32, z as f32).normalize());
                }
            }
        }
    }
    d
}

/// Set bit `i` of a set of 64-bit words.
fn set(bits: &mut [u64], i: usize) {
    bits[i / 64] |= 1 << (i % 64);
}

/// Is bit `i` of a set of 64-bit words set?
fn has(bits: &[u64], i: usize) -> bool {
    bits[i / 64] >> (i % 64) & 1 == 1
}

/// The set bits of a set of 64-bit words, in order.
fn ones(bits: &[u64]) -> impl Iterator<Item = usize> + '_ {
    bits.iter().enumerate().flat_map(|(wi, &word)| {
        let mut m = word;
        std::iter::from_fn(move || {
            (m != 0).then(|| {
                let b = m.trailing_zeros() as usize;
                m &= m - 1;
                wi * 64 + b
            })
        })
    })
}

/// Each vertex's corner, by position: vertices at the same point (the bake splits vertices
/// along patch seams: the copies are one corner) get the same number. Returns the numbers and
/// how many corners there are.
fn corners_by_position(positions: &[[f32; 3]]) -> (Vec<u32>, usize) {
    use rayon::prelude::*;
    let mut order: Vec<u32> = (0..positions.len() as u32).collect();
    let key = |v: &u32| positions[*v as usize].map(f32::to_bits);
    order.par_sort_unstable_by_key(key);
    let mut corner = vec![0u32; positions.len()];
    let mut n = 0u32;
    for (i, v) in order.iter().enumerate() {
        if i > 0 && key(v) != key(&order[i - 1]) {
            n += 1;
        }
        corner[*v as usize] = n;
    }
    (
        corner,
        if positions.is_empty() {
            0
        } else {
            n as usize + 1
        },
    )
}

/// What one cell's samples saw: triangles hit, voxels of wall between rays, and how far from
/// the cell's centre its samples lay.
#[derive(Clone)]
struct Seen {
    triangles: Vec<u64>,
    voxels: Vec<u64>,
    reach: f32,
}

impl Seen {
    fn join(&mut self, other: &Seen) {
        for (x, y) in self.triangles.iter_mut().zip(&other.triangles) {
            *x |= y;
        }
        for (x, y) in self.voxels.iter_mut().zip(&other.voxels) {
            *x |= y;
        }
        self.reach = self.reach.max(other.reach);
    }
}

/// The wall's triangles by the cubes of a grid over the mesh: each cube lists the triangles
/// whose bounding boxes reach into it. Marking the cubes a box around a hit overlaps, and the
/// cubes' triangles once per cell afterwards, sees every triangle whose bounding box meets
/// the box (the point they share lies in a cube both reach), and a few around it: never
/// fewer than a query of the wall's tree per hit, at a few bit sets per hit instead of a
/// walk of the tree.
struct Voxels {
    min: Vec3,
    size: f32,
    dims: [usize; 3],
    /// each cube's number among the cubes some triangle reaches (u32::MAX: none)
    index: Vec<u32>,
    /// the numbered cubes' offsets into `listed`, one more than there are
    start: Vec<u32>,
    listed: Vec<u32>,
}

impl Voxels {
    /// Cubes of `size` mm (larger where the grid would pass 2^22 cubes) over the triangles of
    /// `vertices` and `indices`, numbered in that order.
    fn new(vertices: &[Vec3], indices: &[[u32; 3]], size: f32) -> Self {
        let boxes: Vec<(Vec3, Vec3)> = indices
            .iter()
            .map(|t| {
                let c = t.map(|i| vertices[i as usize]);
                (c[0].min(c[1]).min(c[2]), c[0].max(c[1]).max(c[2]))
            })
            .collect();
        let (lo, hi) = boxes.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), b| (lo.min(b.0), hi.max(b.1)),
        );
        let mut grid = Self {
            min: lo,
            size: 1.0,
            dims: [0; 3],
            index: Vec::new(),
            start: vec![0],
            listed: Vec::new(),
        };
        if boxes.is_empty() || !(hi - lo).is_finite() {
            return grid;
        }
        // (any size keeps the sets conservative: a size that is none is 1 mm)
        let size = if size > 0.0 && size.is_finite() {
            size
        } else {
            1.0
        };
        let extent = (hi - lo).max(Vec3::splat(1e-3));
        grid.size = size.max((extent.x * extent.y * extent.z / (1 << 22) as f32).cbrt());
        grid.dims = (extent / grid.size)
            .floor()
            .to_array()
            .map(|d| d as usize + 1);
        // the cubes some triangle reaches, numbered; then how many each holds, then which
        let mut count: Vec<u32> = vec![0; grid.dims.iter().product()];
        for b in &boxes {
            grid.each_cube(b.0, b.1, |c| count[c] += 1);
        }
        let mut start = vec![0u32];
        grid.index = count
            .iter()
            .map(|&n| {
                if n == 0 {
                    return u32::MAX;
                }
                start.push(start.last().unwrap() + n);
                start.len() as u32 - 2
            })
            .collect();
        let mut fill = start.clone();
        let mut listed = vec![0u32; *start.last().unwrap() as usize];
        for (t, b) in boxes.iter().enumerate() {
            grid.each_cube(b.0, b.1, |c| {
                let i = grid.index[c] as usize;
                listed[fill[i] as usize] = t as u32;
                fill[i] += 1;
            });
        }
        (grid.start, grid.listed) = (start, listed);
        grid
    }

    /// How many cubes some triangle reaches.
    fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// Every cube of the grid the box `lo..=hi` overlaps, by its place in the grid.
    fn each_cube(&self, lo: Vec3, hi: Vec3, mut f: impl FnMut(usize)) {
        let at = |p: Vec3, d: usize| {
            let q = (p[d] - self.min[d]) / self.size;
            // (outside the grid: clamped, so that a box wholly outside meets no cube)
            q.floor().clamp(-1.0, self.dims[d] as f32) as i64
        };
        let r: [(i64, i64); 3] =
            std::array::from_fn(|d| (at(lo, d).max(0), at(hi, d).min(self.dims[d] as i64 - 1)));
        for z in r[2].0..=r[2].1 {
            for y in r[1].0..=r[1].1 {
                for x in r[0].0..=r[0].1 {
                    f(x as usize + self.dims[0] * (y as usize + self.dims[1] * z as usize));
                }
            }
        }
    }

    /// Mark the numbered cubes within `half` of `at` (a box).
    fn mark(&self, at: Vec3, half: f32, bits: &mut [u64]) {
        self.each_cube(at - Vec3::splat(half), at + Vec3::splat(half), |c| {
            let i = self.index[c];
            if i != u32::MAX {
                set(bits, i as usize);
            }
        });
    }

    /// The triangles that reach into a numbered cube.
    fn triangles(&self, cube: usize) -> &[u32] {
        &self.listed[self.start[cube] as usize..self.start[cube + 1] as usize]
    }
}

/// The sets for a mesh (its normals need not point anywhere: rays see both sides) and its
/// centre line. Triangles with an index out of range are never seen. None when there is no
/// centre line or no wall to cast into.
pub fn compute(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    line: &Centerline,
    params: &VisibilityParams,
) -> Option<Visibility> {
    use parry3d::query::{Ray, RayCast};
    use rayon::prelude::*;
    let length = line.length_mm();
    if line.points.len() < 2 || !(length > 0.0) || !(params.cell_mm > 0.0) {
        return None;
    }
    // cast in a frame near the mesh: f32 keeps its precision far from the world's origin
    let origin = positions
        .iter()
        .fold(DVec3::ZERO, |s, p| s + Vec3::from(*p).as_dvec3())
        / positions.len().max(1) as f64;
    let local = |p: DVec3| (p - origin).as_vec3();
    let valid: Vec<usize> = (0..triangles.len())
        .filter(|&t| triangles[t].iter().all(|&i| (i as usize) < positions.len()))
        .collect();
    let verts: Vec<Vec3> = positions
        .iter()
        .map(|p| local(Vec3::from(*p).as_dvec3()))
        .collect();
    let idx: Vec<[u32; 3]> = valid.iter().map(|&t| triangles[t]).collect();
    let mesh = parry3d::shape::TriMesh::new(verts.clone(), idx.clone()).ok()?;
    let cells = (length / params.cell_mm).ceil().max(1.0) as usize;
    let centres: Vec<DVec3> = (0..cells)
        .map(|k| line.point_at(((k as f64 + 0.5) * params.cell_mm).min(length)))
        .collect();
    let cast = |from: Vec3, dir: Vec3| -> Option<(f32, usize)> {
        let hit = mesh.cast_local_ray_and_get_normal(&Ray::new(from, dir), f32::MAX, false)?;
        // the triangle's index in the mesh (its feature is only the side it was hit on)
        Some((hit.time_of_impact, hit.subshape as usize))
    };
    // sample points: each centre and points part way to the wall around it
    let around = cube_directions();
    let samples: Vec<Vec3> = centres
        .par_iter()
        .flat_map_iter(|c| {
            let c = local(*c);
            let mut s = vec![c];
            for d in &around {
                if let Some((t, _)) = cast(c, *d) {
                    s.extend(params.fractions.iter().map(|f| c + *d * (t * *f as f32)));
                }
            }
            s
        })
        .collect();
    let local_centres: Vec<Vec3> = centres.iter().map(|c| local(*c)).collect();
    let nearest = |p: Vec3| {
        local_centres
            .iter()
            .enumerate()
            .map(|(k, c)| (k, (*c - p).length_squared()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, d2)| (k, d2.sqrt()))
            .unwrap_or((0, 0.0))
    };
    let rays = sphere_directions(params.rays.max(1));
    // the angle between neighbouring rays
    let spacing = (4.0 * std::f32::consts::PI / rays.len() as f32).sqrt();
    let words = triangles.len().div_ceil(64);
    let grid = Voxels::new(&verts, &idx, params.gap_mm as f32);
    if grid.len() == 0 {
        // a wall with no finite extent: no sets (every chunk drawn), never fewer than right
        return None;
    }
    let voxel_words = grid.len().div_ceil(64);
    // each sample's ID buffer, folded into its cell's set: the triangles its rays hit, and
    // the voxels of the wall between neighbouring rays (each voxel stands for the triangles
    // that reach into it; they are marked once per cell below, not once per ray)
    let empty = || Seen {
        triangles: vec![0u64; words],
        voxels: vec![0u64; voxel_words],
        reach: 0.0,
    };
    let raw: Vec<Seen> = samples
        .par_iter()
        .fold(
            || vec![empty(); cells],
            |mut acc, p| {
                let (k, d) = nearest(*p);
                let seen = &mut acc[k];
                seen.reach = seen.reach.max(d);
                // a hit, and where it lands farther than half a millimetre from its
                // neighbours' hits, every triangle within that distance of it: the wall
                // between neighbouring rays
                let mut see = |dir: Vec3, angle: f32, hit: (f32, usize)| {
                    let (t, f) = hit;
                    if let Some(&tri) = valid.get(f) {
                        set(&mut seen.triangles, tri);
                    }
                    let gap = t * angle;
                    if gap > 0.5 {
                        grid.mark(*p + dir * t, gap, &mut seen.voxels);
                    }
                };
                for dir in &rays {
                    // a far hit is looked at again more finely: between the rays a far
                    // wall is wide, and a small piece of it can show in a few pixels
                    let Some(hit) = cast(*p, *dir) else {
                        continue;
                    };
                    let k = ((hit.0 * spacing / params.gap_mm as f32).ceil() as usize).clamp(1, 8);
                    if k == 1 {
                        see(*dir, spacing, hit);
                        continue;
                    }
                    let u = dir.any_orthonormal_vector();
                    let v = dir.cross(u);
                    for i in 0..k {
                        for j in 0..k {
                            let a = ((i as f32 + 0.5) / k as f32 - 0.5) * spacing;
                            let b = ((j as f32 + 0.5) / k as f32 - 0.5) * spacing;
                            let d = (*dir + u * a + v * b).normalize();
                            if let Some(hit) = cast(*p, d) {
                                see(d, spacing / k as f32, hit);
                            }
                        }
                    }
                }
                acc
            },
        )
        .reduce(
            || vec![empty(); cells],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    x.join(&y);
                }
                a
            },
        );
    // each cell's voxels as the triangles that reach into them (in the mesh's order)
    let raw: Vec<(Vec<u64>, f32)> = raw
        .into_par_iter()
        .map(|mut seen| {
            for cube in ones(&seen.voxels) {
                for &f in grid.triangles(cube) {
                    set(&mut seen.triangles, valid[f as usize]);
                }
            }
            (seen.triangles, seen.reach)
        })
        .collect();
    // conservative: each cell also sees what its neighbours see, and every triangle that
    // shares a corner with a seen one (a sliver beside a seen triangle can show between rays)
    let (corner, corners) = corners_by_position(positions);
    let corner_of = |i: u32| corner.get(i as usize).copied();
    let mut bits = vec![0u64; cells * words];
    bits.par_chunks_mut(words.max(1))
        .enumerate()
        .for_each(|(k, out)| {
            // the corners of what the cell and its neighbours saw, then every triangle at one
            let mut at = vec![0u64; corners.div_ceil(64)];
            for j in k.saturating_sub(1)..=(k + 1).min(cells - 1) {
                for t in ones(&raw[j].0) {
                    for c in triangles[t].iter().filter_map(|&i| corner_of(i)) {
                        set(&mut at, c as usize);
                    }
                }
            }
            for (t, tri) in triangles.iter().enumerate() {
                if tri
                    .iter()
                    .filter_map(|&i| corner_of(i))
                    .any(|c| has(&at, c as usize))
                {
                    set(out, t);
                }
            }
        });
    Some(Visibility {
        cell_mm: params.cell_mm as f32,
        centres: centres.iter().map(|c| c.as_vec3().to_array()).collect(),
        // a camera a little beyond the farthest sample is still among the samples' views
        reach_mm: raw
            .iter()
            .map(|(_, r)| (r * 1.1 + 1.0).max(params.cell_mm as f32))
            .collect(),
        triangles: triangles.len(),
        bits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::test_meshes as tm;

    fn line_of(points: Vec<DVec3>) -> Centerline {
        let mut arc = vec![0.0];
        for w in points.windows(2) {
            arc.push(arc.last().unwrap() + (w[1] - w[0]).length());
        }
        Centerline {
            points,
            arc_mm: arc,
            branches: vec![],
        }
    }

    /// An L: 200 mm along z, a quarter turn on a 30 mm radius, 200 mm along x; 20 mm across.
    fn ell() -> (Vec<DVec3>, crate::scene::mesh::Mesh) {
        let mut axis: Vec<DVec3> = (0..=100).map(|i| DVec3::Z * (2.0 * i as f64)).collect();
        for i in 1..=12 {
            let a = std::f64::consts::FRAC_PI_2 * i as f64 / 12.0;
            axis.push(DVec3::new(
                30.0 * (1.0 - a.cos()),
                0.0,
                200.0 + 30.0 * a.sin(),
            ));
        }
        for i in 1..=100 {
            axis.push(DVec3::new(30.0 + 2.0 * i as f64, 0.0, 230.0));
        }
        let r = vec![10.0; axis.len()];
        let mesh = tm::sweep(&axis, &r, 40);
        (axis, mesh)
    }

    #[test]
    fn a_bent_tube_hides_its_far_leg_from_the_near_one_and_the_bytes_round_trip() {
        let (axis, mesh) = ell();
        // far from the origin and tilted, as a scanned mesh is
        let (rot, off) = (tm::tilt(0.4, -0.3, 0.2), DVec3::new(900.0, -600.0, 400.0));
        let axis: Vec<DVec3> = axis.iter().map(|p| rot * *p + off).collect();
        let pos: Vec<[f32; 3]> = mesh
            .positions
            .iter()
            .map(|p| (rot * *p + off).as_vec3().to_array())
            .collect();
        let vis = compute(
            &pos,
            &mesh.triangles,
            &line_of(axis.clone()),
            &VisibilityParams::default(),
        )
        .unwrap();
        let n = mesh.triangles.len();
        let cell = VisibilityParams::default().cell_mm;
        assert_eq!(
            vis.cells(),
            (line_of(axis.clone()).length_mm() / cell).ceil() as usize
        );
        // the far leg's end (x > 150 before placing) is not seen from the first cell, the
        // near leg is; the corner sees more than the start
        let far: Vec<usize> = (0..n)
            .filter(|&t| mesh.corners(t).iter().all(|c| c.x > 150.0))
            .collect();
        let near: Vec<usize> = (0..n)
            .filter(|&t| mesh.corners(t).iter().all(|c| c.z < 20.0))
            .collect();
        assert!(!far.is_empty() && !near.is_empty());
        assert!(far.iter().all(|&t| !vis.visible(0, t)));
        assert!(
            near.iter().all(|&t| vis.visible(0, t)),
            "the wall around the first cell"
        );
        let corner = vis.cells() / 2;
        assert!(vis.count(corner) > vis.count(0));
        // (the first leg is straight: all of it shows from its start, nothing round the bend)
        assert!(vis.count(0) * 4 < n * 3, "{} of {n}", vis.count(0));
        // a camera on the line has a cell; one far outside has none
        assert_eq!(vis.cell_of(axis[0].lerp(axis[1], 0.5)), Some(0));
        assert_eq!(vis.cell_of(axis[0] + DVec3::splat(500.0)), None);
        let back = Visibility::from_bytes(&vis.to_bytes()).unwrap().unwrap();
        assert_eq!(back, vis);
        assert_eq!(Visibility::from_bytes(&[]).unwrap(), None);
        let mut cut = vis.to_bytes();
        cut.pop();
        assert!(Visibility::from_bytes(&cut).is_err());
    }

    #[test]
    fn the_sphere_directions_are_unit_and_balanced() {
        let d = sphere_directions(1000);
        assert!(d.iter().all(|v| (v.length() - 1.0).abs() < 1e-5));
        let mean = d.iter().fold(Vec3::ZERO, |s, v| s + *v) / 1000.0;
        assert!(mean.length() < 0.01, "{mean}");
    }
}
