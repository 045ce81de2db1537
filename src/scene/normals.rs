//! Face normals and angle-weighted vertex normals (thesis §4.9 steps 1b and 1c).
//!
//! Stable at the edges: a zero-area or sliver triangle has no normal of its own and adds
//! nothing to its vertices (its corner angles are not used); a vertex whose triangles are all
//! degenerate takes the summed area vectors of its triangles, and if even that is zero, +Z.
//! Every normal that leaves this module is finite and of unit length.

use super::mesh::{Incidence, Mesh, is_degenerate};
use glam::DVec3;

/// Used where no direction can be derived at all (a vertex with only collapsed triangles).
pub const FALLBACK_NORMAL: DVec3 = DVec3::Z;

/// Unit face normal per triangle; `None` for a degenerate triangle.
pub fn face_normals(mesh: &Mesh) -> Vec<Option<DVec3>> {
    use rayon::prelude::*;
    (0..mesh.triangles.len())
        .into_par_iter()
        .map(|t| {
            if is_degenerate(mesh, t) {
                None
            } else {
                Some(mesh.area_vector(t).normalize())
            }
        })
        .collect()
}

/// Interior angle at `p` between the edges to `a` and `b`, robust for tiny angles
/// (atan2 of |cross| and dot rather than acos of a ratio).
fn corner_angle(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let (u, v) = (a - p, b - p);
    u.cross(v).length().atan2(u.dot(v))
}

/// Angle-weighted vertex normals (§4.9 1c): each triangle adds its unit normal times its
/// interior angle at the vertex.
///
/// Each triangle's shares at its three corners are made on both cores, in one pass over the
/// triangles (the angles' `atan2` is most of the cost); then each vertex sums its own corners'
/// shares, on both cores, in the triangles' order ([`Incidence`]: compressed rows of each
/// vertex's corners, filled in that order), so every sum takes the same additions in the same
/// order as a single loop over the triangles would: the normals are the same to the bit on any
/// number of cores.
pub fn vertex_normals(mesh: &Mesh, faces: &[Option<DVec3>]) -> Vec<DVec3> {
    use rayon::prelude::*;
    // per corner: the face normal times the corner's angle, or (a degenerate triangle) its
    // area vector, for a vertex with nothing else
    let mut shares = vec![DVec3::ZERO; mesh.triangles.len() * 3];
    shares
        .par_chunks_mut(3)
        .enumerate()
        .for_each(|(t, out)| match faces[t] {
            Some(f) => {
                let c = mesh.corners(t);
                for k in 0..3 {
                    out[k] = f * corner_angle(c[k], c[(k + 1) % 3], c[(k + 2) % 3]);
                }
            }
            None => out.fill(mesh.area_vector(t)),
        });
    let incidence = Incidence::new(mesh);
    (0..mesh.positions.len())
        .into_par_iter()
        .map(|v| {
            let (mut n, mut area) = (DVec3::ZERO, DVec3::ZERO);
            for &corner in incidence.corners(v) {
                let share = shares[corner as usize];
                if faces[corner as usize / 3].is_some() {
                    n += share;
                } else {
                    area += share;
                }
            }
            n.try_normalize()
                .or_else(|| area.try_normalize())
                .unwrap_or(FALLBACK_NORMAL)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The normals as first written: one loop over the triangles adds each share to its
    /// vertex.
    fn vertex_normals_in_one_loop(mesh: &Mesh, faces: &[Option<DVec3>]) -> Vec<DVec3> {
        let mut acc = vec![DVec3::ZERO; mesh.positions.len()];
        let mut area_acc = vec![DVec3::ZERO; mesh.positions.len()];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let c = mesh.corners(t);
            for k in 0..3 {
                match faces[t] {
                    Some(n) => {
                        acc[tri[k] as usize] +=
                            n * corner_angle(c[k], c[(k + 1) % 3], c[(k + 2) % 3])
                    }
                    None => area_acc[tri[k] as usize] += mesh.area_vector(t),
                }
            }
        }
        acc.iter()
            .zip(&area_acc)
            .map(|(n, a)| {
                n.try_normalize()
                    .or_else(|| a.try_normalize())
                    .unwrap_or(FALLBACK_NORMAL)
            })
            .collect()
    }

    #[test]
    fn each_vertex_summing_its_own_corners_gives_the_one_loops_normals_to_the_bit() {
        use rand::{RngExt, SeedableRng};
        for seed in 0..10u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let nv = 50 + 40 * seed as usize;
            let mut positions: Vec<DVec3> = (0..nv)
                .map(|_| DVec3::new(rng.random(), rng.random(), rng.random()) * 100.0)
                .collect();
            // collinear corners and a point twice: degenerate triangles among the others
            positions[1] = positions[0] * 2.0;
            positions[2] = positions[0] * 3.0;
            positions[4] = positions[3];
            let mut triangles: Vec<[u32; 3]> = (0..nv * 3)
                .map(|_| std::array::from_fn(|_| rng.random_range(0..nv as u32)))
                .collect();
            triangles.extend([[0, 1, 2], [3, 4, 5], [6, 6, 7]]);
            let m = Mesh::new(positions, triangles);
            let f = face_normals(&m);
            assert!(f.iter().filter(|x| x.is_none()).count() >= 3);
            let (new, old) = (vertex_normals(&m, &f), vertex_normals_in_one_loop(&m, &f));
            let bits = |v: &[DVec3]| -> Vec<[u64; 3]> {
                v.iter().map(|n| n.to_array().map(f64::to_bits)).collect()
            };
            assert_eq!(bits(&new), bits(&old), "seed {seed}");
        }
    }

    #[test]
    fn angle_weighting_on_a_cube_corner() {
        // A corner with one big face split in two triangles must not lean towards that face:
        // angle weights sum to 90° per face whatever the split.
        let m = Mesh::new(
            vec![
                DVec3::ZERO,
                DVec3::X,
                DVec3::Y,
                DVec3::Z,
                DVec3::new(1.0, 1.0, 0.0),
            ],
            // floor (z=0) split in two around the corner, walls x=0 and y=0, normals inward
            vec![[0, 1, 4], [0, 4, 2], [0, 3, 1], [0, 2, 3]],
        );
        let f = face_normals(&m);
        let n = vertex_normals(&m, &f);
        let expect = DVec3::ONE.normalize();
        assert!((n[0] - expect).length() < 1e-12, "{:?}", n[0]);
    }

    #[test]
    fn degenerate_triangles_stay_finite() {
        let m = Mesh::new(
            vec![
                DVec3::ZERO,
                DVec3::X,
                DVec3::new(2.0, 0.0, 0.0),
                DVec3::ZERO,
            ],
            vec![[0, 1, 2], [0, 3, 1]],
        );
        let f = face_normals(&m);
        assert!(f.iter().all(|x| x.is_none()));
        let n = vertex_normals(&m, &f);
        assert!(
            n.iter()
                .all(|v| v.is_finite() && (v.length() - 1.0).abs() < 1e-12)
        );
    }
}
