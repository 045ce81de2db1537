//! The parts of the wall an assessment counts (issue 14 §1): each triangle of the baked scene
//! is oesophagus, cardia, fundus, body, antrum or duodenum, from the same anatomy the regions
//! come from (`scene::regions`: the junction's arc along the centre line) and the pylorus's
//! arc where the scene knows it; and each has a place on the unwrapped map (arc along the
//! centre line against the angle around it). Any mesh with a centre line works; where the
//! scene knows no junction the line's start is the cardia, and where it knows no pylorus the
//! line's end is.
//!
//! The definitions (README, "report"; the report's page says them too):
//! - cardia: the stomach within [`CARDIA_MM`] of the junction's point on the centre line;
//! - fundus: the rest of the stomach above the cardia's lower edge (the level [`CARDIA_MM`]
//!   below the junction), "above" along the oesophagus's direction at its lower end (the
//!   patient's head, whichever way the mesh lies);
//! - antrum: the last third of the centre line from the junction to the pylorus;
//! - body: the rest of the stomach up to the pylorus;
//! - duodenum: past the plane through the pylorus across the centre line by
//!   [`DUODENUM_PAST_MM`], within [`DUODENUM_WITHIN_MM`] of it (only where the mesh goes on).
//!
//! The oesophagus is the bake's region (`scene::regions`, which puts a fundus bulging up
//! beside the junction in the stomach though its nearest line point is the oesophagus's).

use crate::scene::BakedScene;
use crate::scene::centerline::LineProjector;
use crate::scene::regions::Region;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The stomach within this distance of the junction's point is the cardia.
pub const CARDIA_MM: f64 = 20.0;
/// The duodenum starts this far past the pylorus along the line.
pub const DUODENUM_PAST_MM: f64 = 10.0;
/// ... and within this distance of the pylorus's point.
pub const DUODENUM_WITHIN_MM: f64 = 60.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
pub enum Part {
    Oesophagus = 0,
    Cardia = 1,
    Fundus = 2,
    Body = 3,
    Antrum = 4,
    Duodenum = 5,
}

impl Part {
    pub const ALL: [Part; 6] = [
        Part::Oesophagus,
        Part::Cardia,
        Part::Fundus,
        Part::Body,
        Part::Antrum,
        Part::Duodenum,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Part::Oesophagus => "oesophagus",
            Part::Cardia => "cardia",
            Part::Fundus => "fundus",
            Part::Body => "body",
            Part::Antrum => "antrum",
            Part::Duodenum => "duodenum",
        }
    }
    /// Parts of the stomach proper (what "the stomach" sums).
    pub fn in_stomach(self) -> bool {
        matches!(
            self,
            Part::Cardia | Part::Fundus | Part::Body | Part::Antrum
        )
    }
}

/// Where the landmarks lie along the centre line (mm of arc), and the points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Marks {
    pub junction_mm: f64,
    /// The scene knows where its junction is (else the line's start stands for it).
    pub junction_known: bool,
    pub pylorus_mm: f64,
    pub pylorus_known: bool,
    pub length_mm: f64,
    /// The mesh goes on past the pylorus (a duodenum to reach).
    pub has_duodenum: bool,
    #[serde(skip)]
    pub junction: DVec3,
    #[serde(skip)]
    pub pylorus: DVec3,
    /// Towards the patient's head at the junction.
    #[serde(skip)]
    pub cranial: DVec3,
    /// The line's direction at the pylorus (onward, into the duodenum).
    #[serde(skip)]
    pub onward: DVec3,
}

impl Marks {
    /// Is `p` in the duodenum: past the pylorus's plane, near the pylorus?
    pub fn past_pylorus(&self, p: DVec3) -> bool {
        self.pylorus_known
            && (p - self.pylorus).dot(self.onward) > DUODENUM_PAST_MM
            && p.distance(self.pylorus) < DUODENUM_WITHIN_MM
    }
}

/// Every triangle's part, area and place on the unwrapped map.
#[derive(Clone, Debug)]
pub struct Anatomy {
    pub part: Vec<Part>,
    pub area_mm2: Vec<f64>,
    /// Each corner's (angle around the line in radians, −π..π; arc along it, mm).
    pub unwrap: Vec<[[f32; 2]; 3]>,
    pub marks: Marks,
    /// Total area of each part (by `Part as usize`).
    pub total_mm2: [f64; 6],
}

impl Anatomy {
    /// The parts and the map of a baked scene (its centre line, junction and pylorus).
    pub fn of(scene: &BakedScene) -> Self {
        let line = &scene.meta.centerline;
        let length = line.length_mm();
        let junction_mm = scene.meta.junction_mm.unwrap_or(0.0).clamp(0.0, length);
        let pylorus_mm = scene
            .meta
            .pylorus_mm
            .unwrap_or(length)
            .clamp(junction_mm, length.max(junction_mm));
        let at = |s: f64| {
            if line.points.is_empty() {
                DVec3::ZERO
            } else {
                line.point_at(s)
            }
        };
        let junction = at(junction_mm);
        // the oesophagus's direction over its last 40 mm, upwards; the line's own start
        // where there is no oesophagus
        let cranial = (at((junction_mm - 40.0).max(0.0)) - junction)
            .try_normalize()
            .or_else(|| (-line.tangent_at(junction_mm)).try_normalize())
            .unwrap_or(DVec3::Z);
        let mut marks = Marks {
            junction_mm,
            junction_known: scene.meta.junction_mm.is_some(),
            pylorus_mm,
            pylorus_known: scene.meta.pylorus_mm.is_some(),
            length_mm: length,
            has_duodenum: false,
            junction,
            pylorus: at(pylorus_mm),
            cranial,
            onward: line.tangent_at(pylorus_mm),
        };
        let pos = |i: u32| DVec3::from(scene.vertices[i as usize].position.map(f64::from));
        // every vertex's arc and angle in the line's rotation-minimising frame
        let projector = LineProjector::new(line, line.points.first().copied().unwrap_or_default());
        let tangents = crate::scene::frames::tangents(&line.points, DVec3::Z);
        let normals = match tangents.first() {
            Some(t) => crate::scene::frames::rmf_normals(
                &line.points,
                &tangents,
                crate::scene::frames::any_normal(*t),
            ),
            None => Vec::new(),
        };
        let place = |p: DVec3| -> ([f32; 2], f64) {
            let Some(pr) = &projector else {
                return ([0.0, 0.0], 0.0);
            };
            let s = pr.arc_of(p);
            let k = line
                .arc_mm
                .partition_point(|a| *a < s)
                .min(line.points.len() - 1);
            let (t, n) = (tangents[k], normals[k]);
            let b = t.cross(n);
            let d = p - line.point_at(s);
            ([d.dot(b).atan2(d.dot(n)) as f32, s as f32], s)
        };
        let vertex_place: Vec<([f32; 2], f64)> = {
            use rayon::prelude::*;
            (0..scene.vertices.len() as u32)
                .into_par_iter()
                .map(|i| place(pos(i)))
                .collect()
        };
        let n = scene.triangles.len();
        let mut part = Vec::with_capacity(n);
        let mut area = Vec::with_capacity(n);
        let mut unwrap = Vec::with_capacity(n);
        let mut total = [0.0; 6];
        let region_of = |t: usize| {
            scene
                .triangle_region
                .get(t)
                .and_then(|r| Region::from_code(*r))
                .unwrap_or(Region::Stomach)
        };
        let mean = |tri: &[u32; 3], k: fn(&([f32; 2], f64)) -> f64| {
            tri.iter()
                .map(|i| k(&vertex_place[*i as usize]))
                .sum::<f64>()
                / 3.0
        };
        for (t, tri) in scene.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(pos);
            let centroid = (a + b + c) / 3.0;
            let s = mean(tri, |v| v.1);
            let region = region_of(t);
            let p = if region == Region::Oesophagus {
                Part::Oesophagus
            } else if centroid.distance(junction) <= CARDIA_MM {
                Part::Cardia
            } else if marks.past_pylorus(centroid) {
                Part::Duodenum
            } else if (centroid - junction).dot(cranial) > -CARDIA_MM {
                Part::Fundus
            } else if s >= junction_mm + (pylorus_mm - junction_mm) * 2.0 / 3.0 {
                Part::Antrum
            } else {
                Part::Body
            };
            let ar = (b - a).cross(c - a).length() * 0.5;
            total[p as usize] += ar;
            part.push(p);
            area.push(ar);
            // the duodenum lies past the pylorus (where the mesh's line may end: the phantom's
            // runs into it): on the map, below the pylorus by how far past its plane each
            // corner is
            unwrap.push(if p == Part::Duodenum {
                tri.map(|i| {
                    let [angle, _] = vertex_place[i as usize].0;
                    let past = (pos(i) - marks.pylorus).dot(marks.onward).max(0.0);
                    [angle, (pylorus_mm + past) as f32]
                })
            } else {
                tri.map(|i| vertex_place[i as usize].0)
            });
        }
        marks.has_duodenum = total[Part::Duodenum as usize] > 0.0;
        Self {
            part,
            area_mm2: area,
            unwrap,
            marks,
            total_mm2: total,
        }
    }

    /// The parts this scene has (a part with no area is left out of the report).
    pub fn present(&self) -> Vec<Part> {
        Part::ALL
            .into_iter()
            .filter(|p| self.total_mm2[*p as usize] > 0.0)
            .collect()
    }
}
