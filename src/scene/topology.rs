//! Mesh topology: the dual graph (thesis §4.2.1, Algorithm 1), edge statistics, connected
//! components and orientation. Runs right after reading; everything that walks the surface
//! (patch growth, blending rings, orientation) uses the dual graph built here.

use super::mesh::Mesh;

/// Marks "no neighbour across this edge" in the dual graph (boundary, non-manifold or
/// degenerate edge).
pub const NO_NEIGHBOUR: u32 = u32::MAX;

/// The dual graph and what building it found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    /// Per triangle, the neighbour across edge k = (corner k, corner k+1), or [`NO_NEIGHBOUR`].
    pub dual: Vec<[u32; 3]>,
    /// Edges used by one triangle only, directed as their triangle traverses them.
    pub boundary: Vec<(u32, u32)>,
    /// Edges used by three or more triangles: they get no dual edge.
    pub nonmanifold_edges: usize,
    /// Manifold edges whose two triangles traverse them the same way (inconsistent winding).
    pub inconsistent_edges: usize,
}

/// Algorithm 1: one triplet ⟨u, v, t⟩ per edge, sorted, and a dual edge between the two
/// triangles of every repeated ⟨u, v⟩. The sort is a counting sort on the lower vertex u,
/// then each vertex's few edges (the higher vertex v and the packed triangle and edge slot in
/// one u64) sorted in place: the order of one sort of every triplet, in two passes over them
/// instead of a comparison sort of millions; the buckets are sorted and read on both cores.
pub fn dual_graph(mesh: &Mesh) -> Topology {
    let nt = mesh.triangles.len();
    // a triangle's edges (k, from, to); an edge of a collapsed triangle joins nothing
    let edges = |tri: &[u32; 3]| {
        let tri = *tri;
        (0..3)
            .map(move |k| (k, tri[k], tri[(k + 1) % 3]))
            .filter(|&(_, a, b)| a != b)
    };
    let nv = mesh
        .triangles
        .iter()
        .flatten()
        .max()
        .map_or(0, |&v| v as usize + 1);
    let mut start = vec![0u32; nv + 1];
    for tri in &mesh.triangles {
        for (_, a, b) in edges(tri) {
            start[a.min(b) as usize + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    // each vertex's bucket holds its edges to higher vertices as (higher vertex << 32 |
    // packed triangle, slot and direction): sorting a bucket's u64s sorts by the edge key
    // (the lower vertex is the bucket's), then as one sort of every triplet would
    let mut fill = start.clone();
    let mut triplets = vec![0u64; start[nv] as usize];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for (k, a, b) in edges(tri) {
            let at = &mut fill[a.min(b) as usize];
            // slot (2 bits) and direction (1 bit) ride along with the triangle index
            let packed = ((t as u32) << 3) | ((k as u32) << 1) | (a > b) as u32;
            triplets[*at as usize] = ((a.max(b) as u64) << 32) | packed as u64;
            *at += 1;
        }
    }
    drop(fill);
    // the buckets sorted and read on both cores, in runs of vertices of about equal work;
    // each run's findings are joined in the vertices' order: the same graph as one pass
    use rayon::prelude::*;
    let runs = (rayon::current_num_threads() * 8).max(1);
    let per_run = (triplets.len() / runs).max(1);
    let mut bounds = vec![0usize];
    for v in 1..nv {
        if start[v] as usize >= bounds.len() * per_run && start[v] < start[nv] {
            bounds.push(v);
        }
    }
    bounds.push(nv);
    let mut pieces: Vec<(usize, &mut [u64])> = Vec::with_capacity(bounds.len());
    let mut rest = triplets.as_mut_slice();
    for w in bounds.windows(2) {
        let len = (start[w[1]] - start[w[0]]) as usize;
        let (head, tail) = rest.split_at_mut(len);
        pieces.push((w[0], head));
        rest = tail;
    }
    let found: Vec<Found> = pieces
        .into_par_iter()
        .map(|(first, piece)| {
            let mut f = Found::default();
            let mut at = 0usize;
            for v in first.. {
                if at == piece.len() {
                    break;
                }
                let len = (start[v + 1] - start[v]) as usize;
                let bucket = &mut piece[at..at + len];
                at += len;
                bucket.sort_unstable();
                f.read_bucket(v as u32, bucket);
            }
            f
        })
        .collect();
    let mut topo = Topology {
        dual: vec![[NO_NEIGHBOUR; 3]; nt],
        ..Default::default()
    };
    for f in found {
        for (slot, neighbour) in f.links {
            topo.dual[slot as usize / 3][slot as usize % 3] = neighbour;
        }
        topo.boundary.extend(f.boundary);
        topo.nonmanifold_edges += f.nonmanifold_edges;
        topo.inconsistent_edges += f.inconsistent_edges;
    }
    topo
}

/// What one run of vertices' buckets found: dual edges as (triangle × 3 + slot, neighbour),
/// boundary edges in order, and the counts.
#[derive(Default)]
struct Found {
    links: Vec<(u32, u32)>,
    boundary: Vec<(u32, u32)>,
    nonmanifold_edges: usize,
    inconsistent_edges: usize,
}

impl Found {
    /// The sorted edges of lower vertex `lo`: each higher vertex's run is a boundary edge
    /// (one triangle), a dual edge (two) or a non-manifold edge (more).
    fn read_bucket(&mut self, lo: u32, bucket: &[u64]) {
        let mut i = 0;
        while i < bucket.len() {
            let hi = (bucket[i] >> 32) as u32;
            let mut j = i + 1;
            while j < bucket.len() && (bucket[j] >> 32) as u32 == hi {
                j += 1;
            }
            match j - i {
                1 => {
                    let packed = bucket[i] as u32;
                    self.boundary
                        .push(if packed & 1 == 1 { (hi, lo) } else { (lo, hi) });
                }
                2 => {
                    let (p, q) = (bucket[i] as u32, bucket[i + 1] as u32);
                    let (tp, tq) = (p >> 3, q >> 3);
                    if tp != tq {
                        self.links.push((tp * 3 + ((p >> 1) & 3), tq));
                        self.links.push((tq * 3 + ((q >> 1) & 3), tp));
                        if (p & 1) == (q & 1) {
                            self.inconsistent_edges += 1;
                        }
                    }
                }
                _ => self.nonmanifold_edges += 1,
            }
            i = j;
        }
    }
}

/// Connected components of the dual graph: a component id per triangle, and the count.
pub fn components(topo: &Topology) -> (Vec<u32>, usize) {
    let nt = topo.dual.len();
    let mut comp = vec![u32::MAX; nt];
    let mut n = 0u32;
    let mut stack = Vec::new();
    for s in 0..nt {
        if comp[s] != u32::MAX {
            continue;
        }
        comp[s] = n;
        stack.push(s as u32);
        while let Some(t) = stack.pop() {
            for &u in &topo.dual[t as usize] {
                if u != NO_NEIGHBOUR && comp[u as usize] == u32::MAX {
                    comp[u as usize] = n;
                    stack.push(u);
                }
            }
        }
        n += 1;
    }
    (comp, n as usize)
}

/// How to orient faces, from the scene file.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Orientation {
    /// Closed components: make the winding consistent and every normal point into the lumen.
    /// Open components keep their winding.
    #[default]
    Auto,
    /// Keep every triangle as the file winds it.
    Keep,
    /// Reverse every triangle (for an open mesh wound outward).
    Flip,
}

/// Reverse triangle `t` and keep its dual-graph slots pointing at the right edges.
fn flip(mesh: &mut Mesh, topo: &mut Topology, t: usize) {
    let tri = &mut mesh.triangles[t];
    tri.swap(1, 2);
    // edges ab, bc, ca become ac, cb, ba: slots 0 and 2 trade places
    topo.dual[t].swap(0, 2);
}

/// Which components are open: a triangle of it lacks a neighbour on a real edge.
fn open_components(mesh: &Mesh, topo: &Topology, comp: &[u32], ncomp: usize) -> Vec<bool> {
    let mut open = vec![false; ncomp];
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            if topo.dual[t][k] == NO_NEIGHBOUR && tri[k] != tri[(k + 1) % 3] {
                open[comp[t] as usize] = true;
            }
        }
    }
    open
}

/// Reverse every triangle of the open components (those with a boundary edge or a
/// non-manifold edge): an open mesh wound outward turned to face its lumen. Returns the number
/// of triangles reversed.
pub fn flip_open(mesh: &mut Mesh, topo: &mut Topology) -> usize {
    let (comp, ncomp) = components(topo);
    let open = open_components(mesh, topo, &comp, ncomp);
    let mut n = 0;
    for t in 0..mesh.triangles.len() {
        if open[comp[t] as usize] {
            flip(mesh, topo, t);
            n += 1;
        }
    }
    // a boundary edge belongs to an open component: each is walked the other way now
    topo.boundary.iter_mut().for_each(|e| *e = (e.1, e.0));
    n
}

/// Orient the mesh for a camera inside the lumen. Returns the number of triangles whose
/// winding was reversed. A closed component is one with no boundary and no non-manifold edge
/// among its triangles; its signed volume is positive when normals point outward, so such a
/// component is flipped whole.
pub fn orient(mesh: &mut Mesh, topo: &mut Topology, mode: Orientation) -> usize {
    let nt = mesh.triangles.len();
    match mode {
        Orientation::Keep => 0,
        Orientation::Flip => {
            for t in 0..nt {
                flip(mesh, topo, t);
            }
            topo.boundary.iter_mut().for_each(|e| *e = (e.1, e.0));
            nt
        }
        Orientation::Auto => {
            let (comp, ncomp) = components(topo);
            // A component is open if any of its triangles lacks a neighbour on a real edge.
            let open = open_components(mesh, topo, &comp, ncomp);
            let mut flipped = vec![false; nt];
            // 1. consistent winding inside each closed component (BFS from its first triangle)
            let mut seen = vec![false; nt];
            let mut queue = std::collections::VecDeque::new();
            for s in 0..nt {
                if seen[s] || open[comp[s] as usize] {
                    continue;
                }
                seen[s] = true;
                queue.push_back(s);
                while let Some(t) = queue.pop_front() {
                    for k in 0..3 {
                        let u = topo.dual[t][k];
                        if u == NO_NEIGHBOUR || seen[u as usize] {
                            continue;
                        }
                        let u = u as usize;
                        let (a, b) = (mesh.triangles[t][k], mesh.triangles[t][(k + 1) % 3]);
                        // consistent when u traverses the shared edge as b → a
                        let tu = mesh.triangles[u];
                        let same_way = (0..3).any(|m| tu[m] == a && tu[(m + 1) % 3] == b);
                        if same_way {
                            flip(mesh, topo, u);
                            flipped[u] = !flipped[u];
                        }
                        seen[u] = true;
                        queue.push_back(u);
                    }
                }
            }
            // 2. closed components with outward normals are turned inside out
            let mut members: Vec<Vec<usize>> = vec![Vec::new(); ncomp];
            for t in 0..nt {
                if !open[comp[t] as usize] {
                    members[comp[t] as usize].push(t);
                }
            }
            for m in members.iter().filter(|m| !m.is_empty()) {
                if mesh.signed_volume(m.iter().copied()) > 0.0 {
                    for &t in m {
                        flip(mesh, topo, t);
                        flipped[t] = !flipped[t];
                    }
                }
            }
            topo.inconsistent_edges = count_inconsistent(mesh, topo);
            flipped.iter().filter(|f| **f).count()
        }
    }
}

fn count_inconsistent(mesh: &Mesh, topo: &Topology) -> usize {
    let mut n = 0;
    for (t, tri) in mesh.triangles.iter().enumerate() {
        for k in 0..3 {
            let u = topo.dual[t][k];
            if u == NO_NEIGHBOUR || (u as usize) < t {
                continue;
            }
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let tu = mesh.triangles[u as usize];
            if (0..3).any(|m| tu[m] == a && tu[(m + 1) % 3] == b) {
                n += 1;
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// Algorithm 1 as it was first written: every triplet, one comparison sort.
    fn dual_graph_by_one_sort(mesh: &Mesh) -> Topology {
        let mut triplets: Vec<(u64, u32)> = Vec::new();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if a != b {
                    let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
                    triplets.push((key, ((t as u32) << 3) | ((k as u32) << 1) | (a > b) as u32));
                }
            }
        }
        triplets.sort_unstable();
        let mut topo = Topology {
            dual: vec![[NO_NEIGHBOUR; 3]; mesh.triangles.len()],
            ..Default::default()
        };
        for run in triplets.chunk_by(|x, y| x.0 == y.0) {
            match run {
                [(key, packed)] => {
                    let (lo, hi) = ((key >> 32) as u32, *key as u32);
                    topo.boundary
                        .push(if packed & 1 == 1 { (hi, lo) } else { (lo, hi) });
                }
                [(_, p), (_, q)] if p >> 3 != q >> 3 => {
                    topo.dual[(p >> 3) as usize][((p >> 1) & 3) as usize] = q >> 3;
                    topo.dual[(q >> 3) as usize][((q >> 1) & 3) as usize] = p >> 3;
                    topo.inconsistent_edges += ((p & 1) == (q & 1)) as usize;
                }
                [_, _] => {}
                _ => topo.nonmanifold_edges += 1,
            }
        }
        topo
    }

    #[test]
    fn the_counting_sort_builds_the_graph_one_sort_does() {
        use rand::{RngExt, SeedableRng};
        // random triangles over few vertices: shared, boundary, non-manifold, inconsistent,
        // collapsed (a repeated corner) and repeated triangles all occur
        for seed in 0..20u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let nv = 4 + seed as u32 * 3;
            let triangles: Vec<[u32; 3]> = (0..40 + 30 * seed as usize)
                .map(|_| std::array::from_fn(|_| rng.random_range(0..nv)))
                .collect();
            let m = Mesh::new(vec![DVec3::ZERO; nv as usize], triangles);
            let (new, old) = (dual_graph(&m), dual_graph_by_one_sort(&m));
            assert_eq!(new, old, "seed {seed}");
            assert!(
                old.nonmanifold_edges > 0 || seed > 10,
                "seed {seed} tests little"
            );
        }
        let shared = dual_graph(&tetra(true));
        assert_eq!(shared, dual_graph_by_one_sort(&tetra(true)));
        assert_eq!(dual_graph(&Mesh::new(vec![], vec![])), Topology::default());
    }

    fn tetra(outward: bool) -> Mesh {
        let mut m = Mesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        );
        if !outward {
            m.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        }
        m
    }

    #[test]
    fn dual_graph_of_tetrahedron() {
        let m = tetra(true);
        let topo = dual_graph(&m);
        assert!(topo.boundary.is_empty());
        assert_eq!(topo.nonmanifold_edges, 0);
        assert_eq!(topo.inconsistent_edges, 0);
        for (t, row) in topo.dual.iter().enumerate() {
            let mut r = row.to_vec();
            r.sort();
            let expect: Vec<u32> = (0..4).filter(|&u| u != t as u32).collect();
            assert_eq!(r, expect);
        }
        assert!(m.signed_volume(0..4) > 0.0);
    }

    #[test]
    fn dual_slots_match_edges() {
        let m = tetra(true);
        let topo = dual_graph(&m);
        for (t, tri) in m.triangles.iter().enumerate() {
            for k in 0..3 {
                let u = topo.dual[t][k] as usize;
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                assert!(m.triangles[u].contains(&a) && m.triangles[u].contains(&b));
            }
        }
    }

    #[test]
    fn orient_flips_outward_closed_mesh() {
        let mut m = tetra(true);
        let mut topo = dual_graph(&m);
        assert_eq!(orient(&mut m, &mut topo, Orientation::Auto), 4);
        assert!(m.signed_volume(0..4) < 0.0);
        // already inward: nothing to do
        let mut m = tetra(false);
        let mut topo = dual_graph(&m);
        assert_eq!(orient(&mut m, &mut topo, Orientation::Auto), 0);
    }

    #[test]
    fn orient_repairs_one_inconsistent_triangle() {
        let mut m = tetra(false);
        m.triangles[2].swap(1, 2);
        let mut topo = dual_graph(&m);
        assert_eq!(topo.inconsistent_edges, 3);
        let flipped = orient(&mut m, &mut topo, Orientation::Auto);
        assert_eq!(topo.inconsistent_edges, 0);
        assert!(m.signed_volume(0..4) < 0.0);
        assert_eq!(flipped, 1);
        // slots stay right after flips
        let fresh = dual_graph(&m);
        assert_eq!(fresh.dual, topo.dual);
    }

    #[test]
    fn open_mesh_keeps_winding() {
        let mut m = tetra(true);
        m.triangles.pop();
        let mut topo = dual_graph(&m);
        assert_eq!(topo.boundary.len(), 3);
        assert_eq!(orient(&mut m, &mut topo, Orientation::Auto), 0);
        assert_eq!(orient(&mut m, &mut topo, Orientation::Flip), 3);
    }

    #[test]
    fn nonmanifold_edge_counted_not_linked() {
        // three triangles on edge (0,1)
        let m = Mesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z, DVec3::NEG_Y],
            vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
        );
        let topo = dual_graph(&m);
        assert_eq!(topo.nonmanifold_edges, 1);
        assert!(topo.dual.iter().all(|r| r[0] == NO_NEIGHBOUR));
        assert_eq!(topo.boundary.len(), 6);
        let (_, n) = components(&topo);
        assert_eq!(n, 3);
    }
}
