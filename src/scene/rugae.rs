//! Gastric folds (rugae) on any mesh (beyond the thesis, whose stomach is smooth): the
//! longitudinal ridges of the stomach's lining, strongest along the greater curvature, that
//! flatten as the stomach is distended with air. Baked as geometry: each vertex moves into
//! the lumen along its normal by the fold's height there, then the normals are made anew, so
//! the ridges are shaded (and felt by the contact model) like any wall. A scene without the
//! `rugae` effect never runs this.
//!
//! The height at a vertex comes from where it sits around the centre line: its angle in the
//! line's rotation-minimising frame (so ridges run along the line without twisting), a fixed
//! number of ridges around (so each ridge is continuous from end to end, meandering a little),
//! and its side: the greater curvature is the side away from the centre line's centre of
//! curvature; where the line is straight, all sides fold alike. The folds fade in and out over
//! the first and last tenth of the line (the openings stay smooth) and never exceed a quarter
//! of the local radius (a narrowing does not close).

use super::centerline::Centerline;
use super::mesh::Mesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RugaeParams {
    /// Height of a fold of the collapsed stomach.
    pub height_mm: f64,
    /// Distance between neighbouring folds around the wall.
    pub spacing_mm: f64,
    /// How far the stomach is distended: 0 collapsed (folds at full height), 1 flat.
    pub distension: f64,
}

impl Default for RugaeParams {
    fn default() -> Self {
        Self {
            height_mm: 3.0,
            spacing_mm: 12.0,
            distension: 0.2,
        }
    }
}

/// A fold's profile across it: 1 on the ridge, falling to 0 in the broad valley between.
pub fn profile(phase: f64) -> f64 {
    phase.cos().max(0.0).powi(2)
}

/// The fold height of each position (mm, into the lumen), for a centre line of the mesh.
pub fn heights(positions: &[DVec3], line: &Centerline, p: &RugaeParams) -> Vec<f64> {
    let n = line.points.len();
    let len = line.length_mm();
    let height = p.height_mm * (1.0 - p.distension.clamp(0.0, 1.0));
    if n < 2 || !(len > 0.0) || !(height > 0.0) || !(p.spacing_mm > 0.0) {
        return vec![0.0; positions.len()];
    }
    let tangents = crate::scene::frames::tangents(&line.points, DVec3::Z);
    let first = crate::scene::frames::any_normal(tangents[0]);
    let normals = crate::scene::frames::rmf_normals(&line.points, &tangents, first);
    let origin = line.points[0];
    let arcs = line.arc_of(positions, origin);
    // the radius the folds are spaced on: the median distance of the wall to the line
    let radial = |q: DVec3, s: f64| {
        let t = line.tangent_at(s);
        let v = q - line.point_at(s);
        v - t * v.dot(t)
    };
    let mut radii: Vec<f64> = positions
        .iter()
        .zip(&arcs)
        .map(|(q, s)| radial(*q, *s).length())
        .collect();
    radii.sort_by(f64::total_cmp);
    let median = radii.get(radii.len() / 2).copied().unwrap_or(0.0);
    let count = (std::f64::consts::TAU * median / p.spacing_mm)
        .round()
        .max(3.0);
    let index = |s: f64| line.arc_mm.partition_point(|a| *a < s).min(n - 1);
    positions
        .iter()
        .zip(&arcs)
        .map(|(q, &s)| {
            let v = radial(*q, s);
            let r = v.length();
            let Some(u) = v.try_normalize() else {
                return 0.0;
            };
            let k = index(s);
            let (nrm, t) = (normals[k], tangents[k]);
            let theta = u.dot(t.cross(nrm)).atan2(u.dot(nrm));
            let meander = 0.35 * (s / 23.0).sin() + 0.2 * (s / 9.0 + 1.3).sin();
            let fold = profile(count * theta + meander);
            // the greater curvature: away from the centre of curvature, over ±20 mm
            let bend = line.tangent_at(s + 20.0) - line.tangent_at(s - 20.0);
            let greater = match bend.try_normalize() {
                Some(towards_centre) => {
                    let side = smoothstep(-0.3, 0.5, -u.dot(towards_centre));
                    // a bend radius under about 240 mm counts fully
                    let straight = (bend.length() * 6.0).clamp(0.0, 1.0);
                    1.0 + (side - 1.0) * straight
                }
                None => 1.0,
            };
            let ends = smoothstep(0.0, 0.1 * len, s) * smoothstep(len, 0.9 * len, s);
            (height * fold * greater * ends).min(0.25 * r)
        })
        .collect()
}

/// Move each vertex into the lumen along its normal by its fold height; returns the largest
/// move.
pub fn apply(mesh: &mut Mesh, normals: &[DVec3], heights: &[f64]) -> f64 {
    let mut largest = 0.0f64;
    for ((p, n), h) in mesh.positions.iter_mut().zip(normals).zip(heights) {
        if h.is_finite() && *h > 0.0 && n.is_finite() {
            *p += *n * *h;
            largest = largest.max(*h);
        }
    }
    largest
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::centerline;

    /// A straight tube along z, radius 40 mm, 300 mm long, open at both ends.
    fn tube() -> Mesh {
        let (rings, seg) = (150usize, 192usize);
        let mut positions = Vec::new();
        for i in 0..rings {
            for j in 0..seg {
                let a = std::f64::consts::TAU * j as f64 / seg as f64;
                positions.push(DVec3::new(40.0 * a.cos(), 40.0 * a.sin(), i as f64 * 2.0));
            }
        }
        let mut triangles = Vec::new();
        for i in 0..rings as u32 - 1 {
            for j in 0..seg as u32 {
                let (a, b) = (i * seg as u32 + j, i * seg as u32 + (j + 1) % seg as u32);
                triangles.push([a, a + seg as u32, b]);
                triangles.push([b, a + seg as u32, b + seg as u32]);
            }
        }
        Mesh::new(positions, triangles)
    }

    /// The tube's axis.
    fn axis() -> Centerline {
        let points: Vec<DVec3> = (0..150)
            .map(|i| DVec3::new(0.0, 0.0, i as f64 * 2.0))
            .collect();
        centerline::resample(&points, 1.0)
    }

    #[test]
    fn folds_run_along_the_line_spaced_and_flatten_when_distended() {
        let m = tube();
        let line = axis();
        let p = RugaeParams {
            height_mm: 3.0,
            spacing_mm: 12.0,
            distension: 0.0,
        };
        let h = heights(&m.positions, &line, &p);
        // one ring in the middle: as many ridges as the circumference over the spacing
        let ring = &h[75 * 192..76 * 192];
        let ridges = (0..192)
            .filter(|&j| ring[j] > 1.5 && ring[(j + 191) % 192] <= 1.5)
            .count();
        let want = (std::f64::consts::TAU * 40.0 / 12.0).round() as usize;
        assert!(ridges.abs_diff(want) <= 1, "{ridges} ridges, {want} wanted");
        assert!(ring.iter().all(|x| (0.0..=3.0 + 1e-9).contains(x)));
        assert!(ring.iter().cloned().fold(0.0, f64::max) > 2.9);
        // the openings stay smooth
        assert!(h[..192].iter().all(|x| *x == 0.0) && h[149 * 192..].iter().all(|x| *x == 0.0));
        // distended halfway: half the height; fully: flat
        let half = heights(
            &m.positions,
            &line,
            &RugaeParams {
                distension: 0.5,
                ..p.clone()
            },
        );
        for (a, b) in h.iter().zip(&half) {
            assert!((a * 0.5 - b).abs() < 1e-9);
        }
        let flat = heights(
            &m.positions,
            &line,
            &RugaeParams {
                distension: 1.0,
                ..p.clone()
            },
        );
        assert!(flat.iter().all(|x| *x == 0.0));
        // a ridge continues along the line: neighbouring rings agree where the fold is high
        let next = &h[76 * 96..77 * 96];
        let agree = (0..96)
            .filter(|&j| (ring[j] > 1.5) == (next[j] > 1.5))
            .count();
        assert!(agree > 90, "{agree} of 96");
    }

    #[test]
    fn folds_keep_to_the_greater_curvature_of_a_bent_line_and_never_close_a_narrowing() {
        // a line bent in the x-z plane (centre of curvature towards +x): the -x side folds
        let points: Vec<DVec3> = (0..=180)
            .map(|i| {
                let a = (i as f64).to_radians() * 0.5;
                DVec3::new(150.0 - 150.0 * a.cos(), 0.0, 150.0 * a.sin())
            })
            .collect();
        let line = centerline::resample(&points, 1.0);
        let mid = line.point_at(line.length_mm() / 2.0);
        let t = line.tangent_at(line.length_mm() / 2.0);
        let towards_centre = (DVec3::new(150.0, 0.0, 0.0) - mid).normalize();
        let side = |dir: DVec3, r: f64| {
            // the highest fold over a small arc of the wall on that side
            (0..40)
                .map(|k| {
                    let a = (k as f64 - 20.0) * 0.02;
                    let b = t.cross(dir);
                    mid + (dir * a.cos() + b * a.sin()) * r
                })
                .collect::<Vec<_>>()
        };
        let p = RugaeParams::default();
        let outer = heights(&side(-towards_centre, 40.0), &line, &p);
        let inner = heights(&side(towards_centre, 40.0), &line, &p);
        let max = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
        assert!(max(&outer) > 2.0, "greater curvature {:?}", max(&outer));
        assert!(max(&inner) < 0.2, "lesser curvature {:?}", max(&inner));
        // 4 mm from the line: at most a quarter of that
        let narrow = heights(&side(-towards_centre, 4.0), &line, &p);
        assert!(max(&narrow) <= 1.0 + 1e-9);
    }
}
