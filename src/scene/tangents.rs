//! Tangent frames for normal mapping (thesis §4.3.3 and §4.9 steps 1e-1f): a tangent per
//! triangle from its texture coordinates, averaged per (split) vertex, made orthogonal to the
//! vertex normal, with the handedness of the bitangent in `w`.
//!
//! The thesis's formula divides by the UV determinant `(u1-u0)(v2-v0) - (v1-v0)(u2-u0)`, which
//! is zero for a triangle whose texture image has no area. Such a triangle adds nothing, and a
//! vertex left without any tangent takes its patch's U axis (the direction the texture's `u`
//! runs in, exact for a projected patch); if that is parallel to the normal, any unit vector
//! orthogonal to it. So every tangent is finite, unit and orthogonal to its normal.

use glam::{DVec2, DVec3, DVec4};

/// Relative size below which a UV determinant counts as zero.
const UV_DET_EPS: f64 = 1e-14;

/// Per-triangle (T, B) = (∂p/∂u, ∂p/∂v) by §4.3.3, or `None` for a UV-degenerate triangle.
pub fn triangle_tangent(p: [DVec3; 3], uv: [DVec2; 3]) -> Option<(DVec3, DVec3)> {
    let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
    let (d1, d2) = (uv[1] - uv[0], uv[2] - uv[0]);
    let det = d1.x * d2.y - d1.y * d2.x;
    let scale = d1.length_squared().max(d2.length_squared());
    if !(det.abs() > UV_DET_EPS * scale) || scale == 0.0 {
        return None;
    }
    let t = (e1 * d2.y - e2 * d1.y) / det;
    let b = (e2 * d1.x - e1 * d2.x) / det;
    (t.is_finite() && b.is_finite()).then_some((t, b))
}

/// Gram-Schmidt `t` against unit `n`; `fallback` (then any orthogonal) when `t` is parallel.
pub fn orthonormal_tangent(n: DVec3, t: DVec3, fallback: DVec3) -> DVec3 {
    let ortho = |v: DVec3| (v - n * n.dot(v)).try_normalize();
    ortho(t)
        .or_else(|| ortho(fallback))
        .unwrap_or_else(|| n.any_orthonormal_vector())
}

/// Accumulated tangent data of one vertex.
#[derive(Clone, Copy, Debug, Default)]
pub struct TangentAcc {
    pub t: DVec3,
    pub b: DVec3,
}

/// The final tangent `(T, w)` with `w = ±1` such that `B = w · (N × T)` (§4.9 3(c)iii D).
pub fn finish(n: DVec3, acc: TangentAcc, fallback: DVec3) -> DVec4 {
    let t = orthonormal_tangent(n, acc.t, fallback);
    let w = if n.cross(t).dot(acc.b) < 0.0 {
        -1.0
    } else {
        1.0
    };
    t.extend(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_map_gives_axes() {
        let p = [
            DVec3::ZERO,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.0, 3.0, 0.0),
        ];
        let uv = [DVec2::ZERO, DVec2::new(1.0, 0.0), DVec2::new(0.0, 1.0)];
        let (t, b) = triangle_tangent(p, uv).unwrap();
        assert!((t - DVec3::new(2.0, 0.0, 0.0)).length() < 1e-12);
        assert!((b - DVec3::new(0.0, 3.0, 0.0)).length() < 1e-12);
        let f = finish(DVec3::Z, TangentAcc { t, b }, DVec3::X);
        assert_eq!(f, DVec4::new(1.0, 0.0, 0.0, 1.0));
        // mirrored texture flips the handedness
        let uvm = [DVec2::ZERO, DVec2::new(1.0, 0.0), DVec2::new(0.0, -1.0)];
        let (t, b) = triangle_tangent(p, uvm).unwrap();
        assert_eq!(finish(DVec3::Z, TangentAcc { t, b }, DVec3::X).w, -1.0);
    }

    #[test]
    fn uv_degenerate_triangle_still_gets_a_unit_orthogonal_tangent() {
        let p = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let uv = [DVec2::ZERO, DVec2::new(1.0, 1.0), DVec2::new(2.0, 2.0)];
        assert!(triangle_tangent(p, uv).is_none());
        for fallback in [DVec3::X, DVec3::Z, DVec3::ZERO] {
            let t = finish(DVec3::Z, TangentAcc::default(), fallback);
            let t3 = t.truncate();
            assert!(t3.is_finite());
            assert!((t3.length() - 1.0).abs() < 1e-12);
            assert!(t3.dot(DVec3::Z).abs() < 1e-12);
        }
    }
}
