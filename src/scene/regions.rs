//! PURE: the anatomical region of every triangle (issue 13 §2): oesophagus, stomach or
//! lesion. The force path reads it for the wall's stiffness and the assessment for where the
//! scope was; it comes from the anatomy (the gastro-oesophageal junction's arc length along
//! the centre line, and the lesions' footprints), never from a visual effect, so turning the
//! Z-line's texture off does not move the stomach.

use super::centerline::Centerline;
use super::lesions::{self, Placed};
use crate::scene::file::Tissue;
use glam::DVec3;
use rayon::prelude::*;

#[repr(u8)]
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Region {
    Oesophagus = 0,
    Stomach = 1,
    Lesion = 2,
}

impl Region {
    pub const ALL: [Region; 3] = [Region::Oesophagus, Region::Stomach, Region::Lesion];

    pub fn from_code(c: u8) -> Option<Region> {
        Region::ALL.get(c as usize).copied()
    }

    pub fn name(self) -> &'static str {
        match self {
            Region::Oesophagus => "oesophagus",
            Region::Stomach => "stomach",
            Region::Lesion => "lesion",
        }
    }
}

/// The region of each triangle: a lesion's where its centroid lies in one's footprint; else
/// the oesophagus above the junction (`junction_mm` along the line) and the stomach below it;
/// with no junction known, the scene's own tissue everywhere. Wall whose nearest line point
/// is above the junction but which lies far from the line (more than [`OESOPHAGUS_SPREAD`]
/// times the oesophagus's own median distance from it, measured away from the junction) is
/// stomach: a fundus that bulges up beside the oesophagus is nearest to its part of the line.
/// Wall of the oesophagus's part of the line farther from it than this many times the
/// oesophagus's median distance is stomach.
pub const OESOPHAGUS_SPREAD: f64 = 1.8;

pub fn triangle_regions(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    line: &Centerline,
    junction_mm: Option<f64>,
    own: Tissue,
    placed: &[Placed],
) -> Vec<u8> {
    let centroid = |t: &[u32; 3]| {
        t.iter()
            .map(|&v| {
                positions
                    .get(v as usize)
                    .map(|p| glam::Vec3::from_array(*p).as_dvec3())
                    .unwrap_or(DVec3::ZERO)
            })
            .sum::<DVec3>()
            / 3.0
    };
    let centroids: Vec<DVec3> = triangles.par_iter().map(centroid).collect();
    let own = match own {
        Tissue::Oesophagus => Region::Oesophagus,
        Tissue::Stomach => Region::Stomach,
    };
    let arcs = match junction_mm {
        Some(_) if line.points.len() >= 2 => {
            let origin = line.points[0];
            Some(line.arc_of(&centroids, origin))
        }
        _ => None,
    };
    // each centroid's distance from its nearest line point, and the oesophagus's own (its
    // median 30 mm and more above the junction)
    let within = match (junction_mm, &arcs) {
        (Some(j), Some(a)) => {
            let d: Vec<f64> = centroids
                .par_iter()
                .zip(a.par_iter())
                .map(|(c, s)| c.distance(line.point_at(*s)))
                .collect();
            let mut own: Vec<f64> = d
                .iter()
                .zip(a)
                .filter(|(_, s)| **s < j - 30.0)
                .map(|(d, _)| *d)
                .collect();
            own.sort_by(f64::total_cmp);
            let limit = own
                .get(own.len() / 2)
                .map_or(f64::INFINITY, |m| m * OESOPHAGUS_SPREAD);
            Some((d, limit))
        }
        _ => None,
    };
    centroids
        .par_iter()
        .enumerate()
        .map(|(t, c)| {
            if lesions::lesion_of(placed, *c).is_some() {
                return Region::Lesion as u8;
            }
            match (junction_mm, &arcs) {
                (Some(j), Some(a)) => {
                    let near_line = within.as_ref().is_none_or(|(d, limit)| d[t] <= *limit);
                    if a[t] < j && near_line {
                        Region::Oesophagus as u8
                    } else {
                        Region::Stomach as u8
                    }
                }
                _ => own as u8,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::centerline;
    use crate::scene::lesions::LesionKind;

    #[test]
    fn regions_follow_the_junction_and_the_lesions_not_an_effect() {
        // three triangles along a line: before the junction, after it, and on a lesion
        let p = [
            [1.0, 0.0, 10.0],
            [0.0, 1.0, 10.0],
            [-1.0, 0.0, 10.0],
            [1.0, 0.0, 90.0],
            [0.0, 1.0, 90.0],
            [-1.0, 0.0, 90.0],
            [10.0, 0.0, 60.0],
            [10.0, 1.0, 60.0],
            [10.0, 0.0, 61.0],
        ];
        let t = [[0, 1, 2], [3, 4, 5], [6, 7, 8]];
        let line = centerline::resample(&[DVec3::ZERO, DVec3::new(0.0, 0.0, 100.0)], 1.0);
        let lesion = Placed {
            kind: LesionKind::Erythema,
            centre: [10.0, 0.3, 60.3],
            axis: [-1.0, 0.0, 0.0],
            radius_mm: 3.0,
            relief_mm: 0.0,
            at_mm: 60.0,
        };
        let r = triangle_regions(&p, &t, &line, Some(50.0), Tissue::Stomach, &[lesion]);
        assert_eq!(r, vec![0, 1, 2]);
        // no junction known: the scene's own tissue, lesions still found
        let r = triangle_regions(&p, &t, &line, None, Tissue::Oesophagus, &[lesion]);
        assert_eq!(r, vec![0, 0, 2]);
        let r = triangle_regions(&p, &t, &line, None, Tissue::Stomach, &[]);
        assert_eq!(r, vec![1, 1, 1]);
        assert_eq!(Region::from_code(2), Some(Region::Lesion));
        assert_eq!(Region::from_code(3), None);
    }

    #[test]
    fn a_fundus_bulging_beside_the_oesophagus_is_stomach() {
        // an oesophagus 10 mm round the line from 0 to 100 mm, the junction at 100 mm, and
        // wall 40 mm beside it at 80 mm (nearest to the oesophagus's part of the line)
        let mut p: Vec<[f32; 3]> = Vec::new();
        let mut t: Vec<[u32; 3]> = Vec::new();
        for k in 0..20 {
            let z = 5.0 * k as f32;
            let n = p.len() as u32;
            p.extend([[10.0, 0.0, z], [0.0, 10.0, z], [0.0, 10.0, z + 1.0]]);
            t.push([n, n + 1, n + 2]);
        }
        let n = p.len() as u32;
        p.extend([[40.0, 0.0, 80.0], [40.0, 1.0, 80.0], [40.0, 0.0, 81.0]]);
        t.push([n, n + 1, n + 2]);
        let line = centerline::resample(&[DVec3::ZERO, DVec3::new(0.0, 0.0, 200.0)], 1.0);
        let r = triangle_regions(&p, &t, &line, Some(100.0), Tissue::Stomach, &[]);
        assert!(
            r[..20].iter().all(|v| *v == Region::Oesophagus as u8),
            "{r:?}"
        );
        assert_eq!(r[20], Region::Stomach as u8);
    }
}
