//! The built-in phantom: a procedural upper GI tract, the default scene and the scaling
//! benchmark input. Mouth (open) → oesophagus (~250 mm, ~20 mm across, gently S-curved) →
//! the lower sphincter and gastro-oesophageal junction (where the Z-line sits) → a J-shaped
//! stomach (fundus bulge, body ~84 mm across with longitudinal rugae, antrum) → pylorus → a
//! short duodenum closed by a deep conical cap.
//!
//! The tract is swept along a Catmull-Rom axis with rotation-minimising frames (so the rings
//! never twist), then tilted off every coordinate axis so that no slicing direction is free.
//! Rings are spaced in proportion to the local radius, so triangles keep their shape from
//! the narrow oesophagus to the wide stomach, and the one `triangles` parameter scales the
//! mesh from ~10k to ~2M triangles. Where the axis bends tighter than the tube is wide, the
//! radius is clamped to 85% of the bend radius, so the wall never folds through itself.
//! Triangles are wound so that normals point into the lumen.

use super::mesh::Mesh;
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhantomParams {
    /// Target triangle count (the result is within a few percent).
    pub triangles: usize,
    /// Height of the rugae folds in mm (0 = a smooth stomach).
    pub rugae_mm: f64,
}

impl Default for PhantomParams {
    fn default() -> Self {
        Self {
            triangles: 100_000,
            rugae_mm: 3.0,
        }
    }
}

/// A phantom and what is known about it by construction.
#[derive(Clone, Debug)]
pub struct Phantom {
    pub mesh: Mesh,
    /// The true axis, densely sampled (world coordinates), from the mouth to the cap's base
    /// (its cone narrows past where a scope could go).
    pub axis: Vec<DVec3>,
    /// Arc length of the gastro-oesophageal junction along `axis`.
    pub gej_arc_mm: f64,
    /// The gastro-oesophageal junction on the axis (where the Z-line is placed).
    pub gej_point: DVec3,
    /// Arc length of the pylorus along `axis`.
    pub pylorus_arc_mm: f64,
    /// Rings and segments used.
    pub rings: usize,
    pub segments: usize,
    /// How far each vertex's fold (the rugae) stands into the lumen, mm (0 off the folds).
    pub fold_mm: Vec<f64>,
}

/// The point at arc length `s` along a polyline (clamped to its ends).
pub fn point_at_arc(axis: &[DVec3], s: f64) -> DVec3 {
    let mut left = s.max(0.0);
    for w in axis.windows(2) {
        let l = w[0].distance(w[1]);
        if left <= l && l > 0.0 {
            return w[0].lerp(w[1], left / l);
        }
        left -= l;
    }
    axis.last().copied().unwrap_or(DVec3::ZERO)
}

/// Axis control points (mm, z up, mouth at the origin) before the tilt.
const CONTROL: [[f64; 3]; 14] = [
    [0.0, 0.0, 0.0],
    [4.0, 3.0, -80.0],
    [-3.0, 7.0, -160.0],
    [7.0, 4.0, -225.0],
    [14.0, 0.0, -255.0], // gastro-oesophageal junction
    [4.0, -4.0, -292.0],
    [-22.0, -4.0, -340.0],
    [-30.0, 0.0, -398.0],
    [-10.0, 5.0, -480.0],
    [50.0, 6.0, -505.0],
    [105.0, 2.0, -470.0],
    [122.0, -4.0, -420.0], // pylorus
    [130.0, -14.0, -390.0],
    [134.0, -30.0, -356.0],
];
/// How far the cap's tip stands past the last ring, along the axis.
const CAP_DEPTH_MM: f64 = 30.0;
const GEJ_INDEX: usize = 4;
const PYLORUS_INDEX: usize = 11;

fn catmull_rom(p: &[DVec3], per_span: usize) -> (Vec<DVec3>, Vec<usize>) {
    let mut out = Vec::new();
    let mut starts = Vec::new();
    for i in 0..p.len() - 1 {
        let p0 = if i == 0 { p[0] * 2.0 - p[1] } else { p[i - 1] };
        let p3 = if i + 2 < p.len() {
            p[i + 2]
        } else {
            p[i + 1] * 2.0 - p[i]
        };
        let (p1, p2) = (p[i], p[i + 1]);
        starts.push(out.len());
        for k in 0..per_span {
            let t = k as f64 / per_span as f64;
            let (t2, t3) = (t * t, t * t * t);
            out.push(
                (p1 * 2.0
                    + (p2 - p0) * t
                    + (p0 * 2.0 - p1 * 5.0 + p2 * 4.0 - p3) * t2
                    + (p1 * 3.0 - p0 - p2 * 3.0 + p3) * t3)
                    * 0.5,
            );
        }
    }
    starts.push(out.len());
    out.push(*p.last().unwrap());
    (out, starts)
}

fn smooth(a: f64, b: f64, x: f64) -> f64 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The tilt that takes the phantom off the coordinate axes.
pub fn tilt() -> DMat3 {
    DMat3::from_axis_angle(DVec3::new(1.0, -0.6, 0.25).normalize(), 32f64.to_radians())
}

pub fn build(params: &PhantomParams) -> Phantom {
    let rot = tilt();
    let ctrl: Vec<DVec3> = CONTROL
        .iter()
        .map(|c| rot * DVec3::from_array(*c))
        .collect();
    let (dense, starts) = catmull_rom(&ctrl, 200);
    // arc length along the dense axis
    let mut arc = vec![0.0];
    for w in dense.windows(2) {
        arc.push(arc.last().unwrap() + (w[1] - w[0]).length());
    }
    let total = *arc.last().unwrap();
    let s_gej = arc[starts[GEJ_INDEX]];
    let s_pyl = arc[starts[PYLORUS_INDEX]];
    let at = |s: f64| -> (DVec3, usize) {
        let i = arc.partition_point(|&a| a <= s).clamp(1, arc.len() - 1) - 1;
        let f = ((s - arc[i]) / (arc[i + 1] - arc[i]).max(1e-12)).clamp(0.0, 1.0);
        (dense[i].lerp(dense[i + 1], f), i)
    };
    // curvature along the dense axis (turning angle per length)
    let curvature = |i: usize| -> f64 {
        let i = i.clamp(1, dense.len() - 2);
        let a = (dense[i] - dense[i - 1]).normalize_or_zero();
        let b = (dense[i + 1] - dense[i]).normalize_or_zero();
        let len = 0.5 * ((dense[i] - dense[i - 1]).length() + (dense[i + 1] - dense[i]).length());
        a.angle_between(b) / len.max(1e-9)
    };
    let radius_profile = |s: f64| -> f64 {
        let oes = 10.0 + 0.6 * (s / 37.0).sin();
        let sphincter = -1.5 * (-((s - (s_gej - 8.0)) / 8.0).powi(2)).exp();
        let stomach = 42.0;
        let antrum = 42.0 - 22.0 * smooth(s_pyl - 110.0, s_pyl - 10.0, s);
        let body = oes + sphincter + (stomach - oes) * smooth(s_gej + 2.0, s_gej + 45.0, s);
        let r = if s < s_pyl - 110.0 {
            body
        } else {
            antrum.min(body)
        };
        let pylorus = 6.0;
        let duodenum = 13.0;
        let r = r + (pylorus - r) * smooth(s_pyl - 12.0, s_pyl, s);
        r + (duodenum - pylorus) * smooth(s_pyl + 4.0, s_pyl + 18.0, s) * (s > s_pyl) as i32 as f64
    };
    // bend-safe radius: the minimum of 0.85 / curvature within ±20 mm, then averaged over
    // ±20 mm so that the clamp itself does not make ripples
    let bend: Vec<f64> = (0..dense.len())
        .map(|j| 0.85 / curvature(j).max(1e-6))
        .collect();
    let window = |i: usize| {
        let lo = arc.partition_point(|&a| a < arc[i] - 20.0);
        let hi = arc.partition_point(|&a| a <= arc[i] + 20.0).max(lo + 1);
        lo..hi
    };
    let min_r: Vec<f64> = (0..dense.len())
        .map(|i| {
            bend[window(i)]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    let max_r: Vec<f64> = (0..dense.len())
        .map(|i| {
            let w = window(i);
            let n = w.len() as f64;
            min_r[w].iter().sum::<f64>() / n
        })
        .collect();
    let radius = |s: f64| -> f64 {
        let (_, i) = at(s);
        radius_profile(s).min(max_r[i])
    };
    // rotation-minimising frames by the double-reflection method (Wang et al. 2008)
    let tangent = |i: usize| -> DVec3 {
        let j = i.min(dense.len() - 2);
        (dense[j + 1] - dense[j]).normalize()
    };
    let mut frames = Vec::with_capacity(dense.len());
    let t0 = tangent(0);
    let mut r0 = t0.any_orthonormal_vector();
    frames.push((t0, r0));
    for i in 0..dense.len() - 1 {
        let v1 = dense[i + 1] - dense[i];
        let c1 = v1.dot(v1);
        let (ti, ri) = frames[i];
        let r_l = ri - v1 * (2.0 / c1 * v1.dot(ri));
        let t_l = ti - v1 * (2.0 / c1 * v1.dot(ti));
        let t1 = tangent(i + 1);
        let v2 = t1 - t_l;
        let c2 = v2.dot(v2);
        r0 = if c2 > 1e-18 {
            r_l - v2 * (2.0 / c2 * v2.dot(r_l))
        } else {
            r_l
        };
        frames.push((t1, r0));
    }
    // ring placement: equal steps of ∫ ds / r
    let n_u = 4000;
    let mut u_acc = vec![0.0];
    for k in 0..n_u {
        let s = total * (k as f64 + 0.5) / n_u as f64;
        u_acc.push(u_acc.last().unwrap() + total / n_u as f64 / radius(s));
    }
    let u_total = *u_acc.last().unwrap();
    let target = params.triangles.max(200) as f64;
    let segments = ((target / 2.0 * std::f64::consts::TAU / u_total)
        .sqrt()
        .round() as usize)
        .max(8);
    let rings = ((target - segments as f64) / (2.0 * segments as f64))
        .round()
        .max(2.0) as usize;
    let s_of_u = |u: f64| -> f64 {
        let k = u_acc.partition_point(|&a| a <= u).clamp(1, u_acc.len() - 1) - 1;
        let f = ((u - u_acc[k]) / (u_acc[k + 1] - u_acc[k]).max(1e-15)).clamp(0.0, 1.0);
        total * (k as f64 + f) / n_u as f64
    };
    let fundus_dir = rot * DVec3::new(-0.3, 0.0, 1.0).normalize();
    let mut positions = Vec::with_capacity((rings + 1) * segments + 1);
    let mut fold_mm = Vec::with_capacity((rings + 1) * segments + 1);
    for i in 0..=rings {
        let s = s_of_u(u_total * i as f64 / rings as f64);
        let (c, k) = at(s);
        let (t, n1) = frames[k];
        let n2 = t.cross(n1);
        let r = radius(s);
        let in_stomach =
            smooth(s_gej + 25.0, s_gej + 55.0, s) * (1.0 - smooth(s_pyl - 40.0, s_pyl - 15.0, s));
        for j in 0..segments {
            let th = j as f64 / segments as f64 * std::f64::consts::TAU;
            let dir = n1 * th.cos() + n2 * th.sin();
            // rugae: longitudinal folds that stand into the lumen
            let fold = (0.5 + 0.5 * (14.0 * th + 0.25 * (s / 17.0).sin()).cos()).powi(6);
            let raised = params.rugae_mm * fold * in_stomach;
            let mut rr = r - raised;
            // fundus: the stomach bulges up beside the junction
            let bulge = (-((s - (s_gej + 40.0)) / 22.0).powi(2)).exp()
                * dir.dot(fundus_dir).max(0.0).powi(2);
            rr += 14.0 * bulge * (rr / 42.0);
            positions.push(c + dir * rr);
            fold_mm.push(raised * (1.0 + 14.0 * bulge / 42.0));
        }
    }
    let mut triangles = Vec::with_capacity(2 * rings * segments + segments);
    let q = |i: usize, j: usize| (i * segments + j % segments) as u32;
    for i in 0..rings {
        for j in 0..segments {
            let (a, b, c, d) = (q(i, j), q(i, j + 1), q(i + 1, j), q(i + 1, j + 1));
            // (a, b, c) would face outward (θ × axis points away from the axis)
            triangles.push([a, c, b]);
            triangles.push([b, c, d]);
        }
    }
    // the cap: a deep cone, its tip 30 mm on along the axis, not a flat disc (issue 21: the
    // disc faced the lamp square on and shone as a bright plate at the end of the bulb's view;
    // the cone's wall is seen aslant and darkens into its tip, as a lumen going on does). One
    // vertex moves: the mesh before it is the same to the bit.
    let (last_ring, k_end) = at(total);
    let end = last_ring + frames[k_end].0 * CAP_DEPTH_MM;
    let (gej_point, _) = at(s_gej);
    let cap = positions.len() as u32;
    positions.push(end);
    fold_mm.push(0.0);
    for j in 0..segments {
        triangles.push([cap, q(rings, j + 1), q(rings, j)]);
    }
    Phantom {
        mesh: Mesh::new(positions, triangles),
        axis: dense,
        gej_arc_mm: s_gej,
        gej_point,
        pylorus_arc_mm: s_pyl,
        rings,
        segments,
        fold_mm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::centerline::distance_to_polyline;

    #[test]
    fn sizes_scale_with_one_parameter() {
        for target in [10_000, 100_000] {
            let p = build(&PhantomParams {
                triangles: target,
                ..Default::default()
            });
            let n = p.mesh.triangles.len() as f64;
            assert!((n / target as f64 - 1.0).abs() < 0.05, "{target}: {n}");
        }
    }

    #[test]
    fn anatomy_is_in_range_and_normals_face_the_lumen() {
        let p = build(&PhantomParams {
            triangles: 20_000,
            ..Default::default()
        });
        assert!((240.0..270.0).contains(&p.gej_arc_mm), "{}", p.gej_arc_mm);
        let m = &p.mesh;
        let mut inward = 0;
        let mut max_r: f64 = 0.0;
        for t in 0..m.triangles.len() {
            let [a, b, c] = m.corners(t);
            let centre = (a + b + c) / 3.0;
            let n = m.area_vector(t);
            // nearest axis point
            let q = p
                .axis
                .iter()
                .min_by(|x, y| x.distance(centre).total_cmp(&y.distance(centre)))
                .unwrap();
            max_r = max_r.max(q.distance(centre));
            inward += (n.dot(*q - centre) > 0.0) as usize;
        }
        assert!(inward as f64 / m.triangles.len() as f64 > 0.99, "{inward}");
        assert!((30.0..=55.0).contains(&max_r), "stomach radius {max_r}");
        // oesophagus about 20 mm across at 120 mm
        let mid = p.axis.iter().position(|_| true).unwrap();
        let _ = mid;
        let ring = 120.0;
        let mut acc = 0.0;
        let mut s = 0.0;
        for w in p.axis.windows(2) {
            s += (w[1] - w[0]).length();
            if s >= ring {
                let r: f64 = m
                    .positions
                    .iter()
                    .filter(|v| {
                        (**v - w[0]).dot((w[1] - w[0]).normalize()).abs() < 2.0
                            && v.distance(w[0]) < 25.0
                    })
                    .map(|v| v.distance(w[0]))
                    .sum::<f64>();
                let cnt = m
                    .positions
                    .iter()
                    .filter(|v| {
                        (**v - w[0]).dot((w[1] - w[0]).normalize()).abs() < 2.0
                            && v.distance(w[0]) < 25.0
                    })
                    .count();
                acc = r / cnt as f64;
                break;
            }
        }
        assert!((8.0..12.0).contains(&acc), "oesophagus radius {acc}");
        // not axis-aligned: the oesophagus direction is well off every axis
        let d = (p.axis[200] - p.axis[0]).normalize();
        assert!(d.abs().max_element() < 0.95, "{d:?}");
        assert!(distance_to_polyline(m.positions[0], &p.axis) > 5.0);
    }

    #[test]
    fn mouth_open_rest_closed() {
        let p = build(&PhantomParams {
            triangles: 10_000,
            ..Default::default()
        });
        let topo = crate::scene::topology::dual_graph(&p.mesh);
        assert_eq!(topo.boundary.len(), p.segments);
        assert_eq!(topo.nonmanifold_edges, 0);
        assert_eq!(topo.inconsistent_edges, 0);
    }
}
