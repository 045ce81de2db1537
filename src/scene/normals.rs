//! Face normals and angle-weighted vertex normals (thesis §4.9 steps 1b and 1c).
//!
//! Stable at the edges: a zero-area or sliver triangle has no normal of its own and adds
//! nothing to its vertices (its corner angles are not used); a vertex whose triangles are all
//! degenerate takes the summed area vectors of its triangles, and if even that is zero, +Z.
//! Every normal that leaves this module is finite and of unit length.

use super::mesh::{Mesh, is_degenerate};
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
pub fn vertex_normals(mesh: &Mesh, faces: &[Option<DVec3>]) -> Vec<DVec3> {
    use rayon::prelude::*;
    // each triangle's share at its corners, on both cores (the angles' atan2 is most of the
    // cost); then summed per vertex in the triangles' order, so the sums are the same to the
    // bit however the shares were made
    let shares: Vec<Option<[DVec3; 3]>> = (0..mesh.triangles.len())
        .into_par_iter()
        .map(|t| {
            let n = faces[t]?;
            let c = mesh.corners(t);
            Some(std::array::from_fn(|k| {
                n * corner_angle(c[k], c[(k + 1) % 3], c[(k + 2) % 3])
            }))
        })
        .collect();
    let mut acc = vec![DVec3::ZERO; mesh.positions.len()];
    let mut area_acc = vec![DVec3::ZERO; mesh.positions.len()];
    for (t, (tri, share)) in mesh.triangles.iter().zip(&shares).enumerate() {
        match share {
            Some(w) => {
                for k in 0..3 {
                    acc[tri[k] as usize] += w[k];
                }
            }
            None => {
                let a = mesh.area_vector(t);
                for &v in tri {
                    area_acc[v as usize] += a;
                }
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

#[cfg(test)]
mod tests {
    use super::*;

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
