//! Curve helpers for the scope: tangents of a sampled curve and rotation-minimising frames
//! (the double-reflection method of Wang, Jüttler, Zheng and Liu, 2008). Frenet frames follow
//! the curvature vector and flip at every inflection (the S-bend of the oesophagus has
//! several); a rotation-minimising frame turns only as much as the tangent does, so the roll
//! reference and the tube's texture never jump.

use glam::DVec3;

/// Unit tangents of a polyline by central differences. Where the neighbours coincide (a
/// repeated point, or coincident B-spline control points) the previous tangent is kept, and
/// a curve without any length gets `fallback`.
pub fn tangents(points: &[DVec3], fallback: DVec3) -> Vec<DVec3> {
    let n = points.len();
    let mut out = Vec::with_capacity(n);
    let mut prev: Option<DVec3> = None;
    for i in 0..n {
        let a = points[i.saturating_sub(1)];
        let b = points[(i + 1).min(n - 1)];
        let t = (b - a).try_normalize().or(prev);
        out.push(t.unwrap_or(DVec3::ZERO));
        prev = t.or(prev);
    }
    // the leading points that had no direction of their own take the first one found
    let first = out
        .iter()
        .copied()
        .find(|t| *t != DVec3::ZERO)
        .unwrap_or(fallback.try_normalize().unwrap_or(DVec3::Z));
    for t in out.iter_mut() {
        if *t == DVec3::ZERO {
            *t = first;
        } else {
            break;
        }
    }
    out
}

/// Any unit vector perpendicular to `t`.
pub fn any_normal(t: DVec3) -> DVec3 {
    let helper = if t.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    (helper - t * t.dot(helper))
        .try_normalize()
        .unwrap_or(DVec3::Y)
}

/// Rotation-minimising normals along `points` with unit `tangents`, starting from `first`
/// (projected to be perpendicular to the first tangent). Coincident points carry the frame
/// over unchanged; every normal is unit and perpendicular to its tangent.
pub fn rmf_normals(points: &[DVec3], tangents: &[DVec3], first: DVec3) -> Vec<DVec3> {
    let n = points.len().min(tangents.len());
    let mut out = Vec::with_capacity(n);
    if n == 0 {
        return out;
    }
    let t0 = tangents[0];
    let mut r = (first - t0 * t0.dot(first))
        .try_normalize()
        .unwrap_or_else(|| any_normal(t0));
    out.push(r);
    for i in 0..n - 1 {
        let v1 = points[i + 1] - points[i];
        let c1 = v1.dot(v1);
        let (r_l, t_l) = if c1 > 1e-24 {
            (
                r - v1 * (2.0 / c1 * v1.dot(r)),
                tangents[i] - v1 * (2.0 / c1 * v1.dot(tangents[i])),
            )
        } else {
            (r, tangents[i])
        };
        let v2 = tangents[i + 1] - t_l;
        let c2 = v2.dot(v2);
        let next = if c2 > 1e-24 {
            r_l - v2 * (2.0 / c2 * v2.dot(r_l))
        } else {
            r_l
        };
        // re-orthonormalise so rounding cannot accumulate over thousands of points
        let t = tangents[i + 1];
        r = (next - t * t.dot(next))
            .try_normalize()
            .unwrap_or_else(|| any_normal(t));
        out.push(r);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An S-curve in a plane: the curvature changes sign at x = 0, where Frenet flips.
    fn s_curve(n: usize) -> Vec<DVec3> {
        (0..n)
            .map(|i| {
                let x = -3.0 + 6.0 * i as f64 / (n - 1) as f64;
                DVec3::new(x, x.powi(3) - 3.0 * x, 0.3 * x)
            })
            .collect()
    }

    #[test]
    fn rmf_never_jumps_where_frenet_flips() {
        let p = s_curve(2000);
        let t = tangents(&p, DVec3::Z);
        let r = rmf_normals(&p, &t, DVec3::Z);
        let mut worst_excess = 0.0f64;
        for i in 0..p.len() - 1 {
            assert!((r[i].length() - 1.0).abs() < 1e-12);
            assert!(r[i].dot(t[i]).abs() < 1e-12);
            // a rotation-minimising frame turns by no more than its tangent does
            let turn_t = t[i].angle_between(t[i + 1]);
            let turn_r = r[i].angle_between(r[i + 1]);
            worst_excess = worst_excess.max(turn_r - turn_t);
        }
        assert!(
            worst_excess < 1e-3,
            "the frame turned {worst_excess} rad more than the tangent"
        );
        // the Frenet normal (curvature direction) does flip on this curve: the test is real
        let frenet =
            |i: usize| ((t[i + 1] - t[i - 1]) - t[i] * t[i].dot(t[i + 1] - t[i - 1])).normalize();
        assert!(frenet(500).dot(frenet(1500)) < -0.5);
    }

    #[test]
    fn coincident_points_keep_the_frame_and_stay_finite() {
        let p = vec![
            DVec3::ZERO,
            DVec3::ZERO,
            DVec3::X,
            DVec3::X,
            DVec3::X,
            DVec3::new(2.0, 1.0, 0.0),
        ];
        let t = tangents(&p, DVec3::Z);
        let r = rmf_normals(&p, &t, DVec3::Y);
        for (t, r) in t.iter().zip(&r) {
            assert!(t.is_finite() && r.is_finite());
            assert!((t.length() - 1.0).abs() < 1e-12 && (r.length() - 1.0).abs() < 1e-12);
            assert!(t.dot(*r).abs() < 1e-12);
        }
        // a curve that is one point: fallback tangent, any normal
        let p = vec![DVec3::ONE; 4];
        let t = tangents(&p, DVec3::Z);
        assert!(t.iter().all(|t| *t == DVec3::Z));
        let r = rmf_normals(&p, &t, DVec3::Z); // first normal parallel to the tangent
        assert!(
            r.iter()
                .all(|r| r.is_finite() && r.dot(DVec3::Z).abs() < 1e-12)
        );
    }
}
