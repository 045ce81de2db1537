//! PURE: the lesions a case places on the wall (issue 13 §1), baked into the mesh where they
//! are geometry and described for the shader where they are colour.
//!
//! A lesion is placed by the scene as a training case is written: a position along the centre
//! line (arc length, mm), an angle around it and a size. The bake casts a ray from the centre
//! line at that angle to find the wall point, refines the mesh there (conforming edge
//! bisection, so neither the picture nor the contact model sees a crack), and moves the wall:
//! a polyp rises into the lumen as a smooth dome, an ulcer sinks as a shallow crater. Erosions,
//! erythema and a bleeding point are flat: their colour and gloss are the shader's
//! (shaders/effect/lesions.wgsl), from the placed [`Placed`] records. The contact model reads
//! the same baked wall, so the force follows the shape that is drawn.
//!
//! The triangles in a lesion's footprint are its region (`Region::Lesion`): the force path
//! gives them the lesion's stiffness and the renderer draws them with the lesion pipeline, so
//! a scene with no lesion pays for none.

use super::centerline::Centerline;
use super::mesh::Mesh;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// What kind of lesion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LesionKind {
    /// A raised mound: geometry, so the scope touches it.
    Polyp,
    /// A crater with a whitish fibrin base and a red rim.
    Ulcer,
    /// Flat, whitish spots with a red halo.
    Erosion,
    /// A flat red patch with less gloss.
    Erythema,
    /// A bleeding point: blood trickles down the wall with gravity and pools.
    Bleeding,
}

impl LesionKind {
    /// As the scene file spells it.
    pub fn name(self) -> &'static str {
        match self {
            LesionKind::Polyp => "polyp",
            LesionKind::Ulcer => "ulcer",
            LesionKind::Erosion => "erosion",
            LesionKind::Erythema => "erythema",
            LesionKind::Bleeding => "bleeding",
        }
    }

    /// The code the shader reads.
    pub fn code(self) -> u32 {
        match self {
            LesionKind::Polyp => 0,
            LesionKind::Ulcer => 1,
            LesionKind::Erosion => 2,
            LesionKind::Erythema => 3,
            LesionKind::Bleeding => 4,
        }
    }
}

/// One lesion as the scene file gives it (`[[lesions]]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lesion {
    pub kind: LesionKind,
    /// Arc length along the centre line, from its start (the mouth), mm.
    pub at_mm: f64,
    /// Angle around the centre line, degrees, in its rotation-minimising frame carried from
    /// the start (the same frame the folds use).
    #[serde(default)]
    pub angle_deg: f64,
    /// Diameter on the wall, mm.
    pub size_mm: f64,
    /// How far a polyp rises (default: 0.6 × its diameter) or an ulcer sinks (default: 1 mm).
    pub height_mm: Option<f64>,
}

/// The most lesions a scene may place (the shader's uniform array).
pub const MAX_LESIONS: usize = 8;

impl Lesion {
    /// The height the wall moves by: positive into the lumen, negative into the wall; 0 for
    /// the flat kinds.
    pub fn relief_mm(&self) -> f64 {
        match self.kind {
            LesionKind::Polyp => self.height_mm.unwrap_or(0.6 * self.size_mm),
            LesionKind::Ulcer => -self.height_mm.unwrap_or(1.0),
            _ => 0.0,
        }
    }

    pub fn validate(&self, k: usize) -> Result<(), String> {
        let name = format!("[[lesions]] #{} ({})", k + 1, self.kind.name());
        if !(self.at_mm.is_finite() && self.at_mm >= 0.0) {
            return Err(format!(
                "{name}: at_mm = {} must be a number ≥ 0",
                self.at_mm
            ));
        }
        if !self.angle_deg.is_finite() {
            return Err(format!(
                "{name}: angle_deg = {} must be a number",
                self.angle_deg
            ));
        }
        if !(self.size_mm.is_finite() && (1.0..=40.0).contains(&self.size_mm)) {
            return Err(format!(
                "{name}: size_mm = {} must be in 1..40",
                self.size_mm
            ));
        }
        if let Some(h) = self.height_mm {
            let most = match self.kind {
                LesionKind::Polyp => self.size_mm,
                LesionKind::Ulcer => 0.5 * self.size_mm,
                _ => {
                    return Err(format!(
                        "{name}: height_mm applies to a polyp or an ulcer only"
                    ));
                }
            };
            if !(h.is_finite() && h > 0.0 && h <= most) {
                return Err(format!(
                    "{name}: height_mm = {h} must be in 0..{most} (the diameter for a polyp, half of it for an ulcer)"
                ));
            }
        }
        Ok(())
    }
}

/// A lesion where the bake put it: what the shader and the tests read.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placed {
    pub kind: LesionKind,
    /// The wall point the lesion is centred on, before its relief.
    pub centre: [f64; 3],
    /// Unit normal of the wall there, into the lumen (the relief moves along it).
    pub axis: [f64; 3],
    pub radius_mm: f64,
    /// Signed relief (into the lumen positive).
    pub relief_mm: f64,
    /// Arc length along the centre line where it was placed.
    pub at_mm: f64,
}

impl Placed {
    pub fn centre(&self) -> DVec3 {
        DVec3::from_array(self.centre)
    }
    pub fn axis(&self) -> DVec3 {
        DVec3::from_array(self.axis)
    }
    /// The apex: the centre moved by the relief.
    pub fn apex(&self) -> DVec3 {
        self.centre() + self.axis() * self.relief_mm
    }
    /// Distance across the wall from the centre, over the radius (0 at the centre, 1 at the
    /// rim), and the offset along the axis, of a point.
    pub fn local(&self, p: DVec3) -> (f64, f64) {
        let q = p - self.centre();
        let a = q.dot(self.axis());
        let r = (q - self.axis() * a).length();
        (r / self.radius_mm, a)
    }
    /// Whether a wall point (before the relief) lies in the footprint: within the radius across
    /// the wall and near the wall's sheet (not the lumen's far side).
    pub fn covers(&self, p: DVec3) -> bool {
        let (rho, a) = self.local(p);
        rho < 1.0 && a.abs() < self.sheet_mm()
    }

    /// How far off the tangent plane a point of the lesion's own wall may lie (the wall's
    /// curvature and a fold under it), while the lumen's far side stays out of reach.
    pub fn sheet_mm(&self) -> f64 {
        (0.6 * self.radius_mm).max(4.0)
    }
}

/// The relief's profile across the footprint: 1 at the centre, 0 with zero slope at the rim
/// (a polyp's dome, an ulcer's crater): (1 − ρ²)² smoothed to a dome, C¹ everywhere.
pub fn profile(rho: f64) -> f64 {
    if !(rho.is_finite()) || rho >= 1.0 {
        return 0.0;
    }
    let r2 = rho.max(0.0) * rho.max(0.0);
    // a flatter top than (1 − ρ²)² alone: a dome, not a bell
    let bell = (1.0 - r2) * (1.0 - r2);
    let dome = (1.0 - r2).sqrt();
    // blend: the dome's top, the bell's foot (zero slope at the rim)
    let w = (1.0 - r2).powi(2);
    w * dome + (1.0 - w) * bell
}

/// Downhill along a wall whose normal is `axis`: gravity's part in the wall's plane, unit; on
/// a wall facing straight up or down (no downhill), any direction in the plane.
pub fn downhill(axis: DVec3, down: DVec3) -> DVec3 {
    let a = axis.normalize_or_zero();
    (down - a * down.dot(a))
        .try_normalize()
        .unwrap_or_else(|| a.any_orthonormal_vector())
}

/// Which way gravity pulls, in the mesh's frame (`[patient]`): for the gastric lake and a
/// bleeding point's trickle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Patient {
    /// The direction of gravity in the mesh's coordinates. The default suits the built-in
    /// phantom (z from the head to the feet, the pylorus toward +x, the patient's right):
    /// the patient lies on the left side, as for a gastroscopy, so down is −x.
    pub down: [f64; 3],
}

impl Default for Patient {
    fn default() -> Self {
        Self {
            down: [-1.0, 0.0, 0.0],
        }
    }
}

impl Patient {
    pub fn down(&self) -> DVec3 {
        DVec3::from_array(self.down)
            .try_normalize()
            .unwrap_or(DVec3::NEG_X)
    }

    pub fn validate(&self) -> Result<(), String> {
        let d = DVec3::from_array(self.down);
        if !(d.is_finite() && d.length() > 1e-9) {
            return Err(format!(
                "[patient] down = {:?} must be a direction (three numbers, not all 0)",
                self.down
            ));
        }
        Ok(())
    }
}

/// Why a lesion cannot be placed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlaceError {
    #[error(
        "[[lesions]] #{index} ({}): at_mm = {at_mm} is past the centre line's end ({length_mm:.0} mm)",
        kind.name()
    )]
    PastTheEnd {
        index: usize,
        kind: LesionKind,
        at_mm: f64,
        length_mm: f64,
    },
    #[error(
        "[[lesions]] #{index} ({}): no wall found from the centre line at {at_mm} mm, {angle_deg}° (an open end there?)",
        kind.name()
    )]
    NoWall {
        index: usize,
        kind: LesionKind,
        at_mm: f64,
        angle_deg: f64,
    },
    #[error("{0}")]
    Bvh(String),
}

/// Find each lesion's wall point: a ray from the centre line at `at_mm`, in the direction at
/// `angle_deg` in the line's rotation-minimising frame, to the first wall.
pub fn place(
    mesh: &Mesh,
    line: &Centerline,
    lesions: &[Lesion],
) -> Result<Vec<Placed>, PlaceError> {
    use parry3d::query::{Ray, RayCast};
    use parry3d::shape::TriMesh;
    if lesions.is_empty() {
        return Ok(Vec::new());
    }
    let n = line.points.len();
    let length = line.length_mm();
    let origin = mesh.bounds().map(|b| b.center()).unwrap_or(DVec3::ZERO);
    let verts = mesh
        .positions
        .iter()
        .map(|p| (*p - origin).as_vec3())
        .collect();
    let tri = TriMesh::new(verts, mesh.triangles.clone())
        .map_err(|e| PlaceError::Bvh(format!("{e:?}")))?;
    let tangents = crate::scene::frames::tangents(&line.points, DVec3::Z);
    let normals = if n > 0 {
        crate::scene::frames::rmf_normals(
            &line.points,
            &tangents,
            crate::scene::frames::any_normal(tangents[0]),
        )
    } else {
        Vec::new()
    };
    let mut out = Vec::with_capacity(lesions.len());
    for (i, l) in lesions.iter().enumerate() {
        if n < 2 || l.at_mm > length {
            return Err(PlaceError::PastTheEnd {
                index: i + 1,
                kind: l.kind,
                at_mm: l.at_mm,
                length_mm: length,
            });
        }
        let k = line.arc_mm.partition_point(|a| *a < l.at_mm).min(n - 1);
        let (t, nrm) = (tangents[k], normals[k]);
        let theta = l.angle_deg.to_radians();
        let dir = (nrm * theta.cos() + t.cross(nrm) * theta.sin()).normalize();
        let c = line.point_at(l.at_mm);
        let ray = Ray::new((c - origin).as_vec3(), dir.as_vec3());
        let no_wall = || PlaceError::NoWall {
            index: i + 1,
            kind: l.kind,
            at_mm: l.at_mm,
            angle_deg: l.angle_deg,
        };
        let hit = tri
            .cast_local_ray_and_get_normal(&ray, 1e4, false)
            .ok_or_else(no_wall)?;
        let p = c + dir * hit.time_of_impact as f64;
        // into the lumen: back toward the centre line
        let mut axis = hit.normal.as_dvec3().normalize_or_zero();
        if axis.dot(dir) > 0.0 {
            axis = -axis;
        }
        if axis == DVec3::ZERO {
            axis = -dir;
        }
        out.push(Placed {
            kind: l.kind,
            centre: p.to_array(),
            axis: axis.to_array(),
            radius_mm: 0.5 * l.size_mm,
            relief_mm: l.relief_mm(),
            at_mm: l.at_mm,
        });
    }
    Ok(out)
}

/// Split the mesh's edges near each lesion with relief until none is longer than a tenth of
/// its diameter, by conforming bisection (both triangles of an edge are split, so no crack
/// opens). The new vertex is not the edge's midpoint but the midpoint of the cubic (Hermite)
/// curve the ends' normals imply, so the refined wall stays as round as the smooth shading
/// showed it (midpoints on the flat faces lit the refined patch as facets). Returns how many
/// triangles were added. Orientation is kept.
pub fn refine(mesh: &mut Mesh, placed: &[Placed]) -> usize {
    refine_carrying(mesh, placed, &mut Vec::new())
}

/// [`refine`], giving each new vertex the mean of its edge's ends in `carried` (one value per
/// vertex, such as the height of a fold; left alone when empty).
pub fn refine_carrying(mesh: &mut Mesh, placed: &[Placed], carried: &mut Vec<f64>) -> usize {
    let before = mesh.triangles.len();
    if placed.iter().all(|l| l.relief_mm == 0.0) {
        return 0;
    }
    let faces = super::normals::face_normals(mesh);
    let mut vn = super::normals::vertex_normals(mesh, &faces);
    for l in placed.iter().filter(|l| l.relief_mm != 0.0) {
        let target = (0.2 * l.radius_mm).max(0.2);
        let reach = 1.3 * l.radius_mm;
        let near = |p: DVec3| {
            let (rho, a) = l.local(p);
            rho * l.radius_mm < reach && a.abs() < reach
        };
        for _pass in 0..40 {
            if !split_pass(mesh, &mut vn, carried, &near, &|_, _, _, len| len > target) {
                break;
            }
        }
    }
    mesh.triangles.len() - before
}

/// One pass of conforming bisection (the body of [`refine_carrying`]): of each triangle all
/// of whose corners are `near`, its longest edge of those `want(triangle, a, b, length)` picks is
/// split at the Hermite midpoint its ends' normals `vn` imply, both triangles of the edge at
/// once (no crack); a triangle already split this pass waits for the next. False when
/// nothing was split.
fn split_pass(
    mesh: &mut Mesh,
    vn: &mut Vec<DVec3>,
    carried: &mut Vec<f64>,
    near: &dyn Fn(DVec3) -> bool,
    want: &dyn Fn(usize, usize, usize, f64) -> bool,
) -> bool {
    // the longest edge of each triangle, where wanted, both ends near
    let mut splits: Vec<((u32, u32), f64)> = Vec::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if !tri.iter().all(|&v| near(mesh.positions[v as usize])) {
            continue;
        }
        let mut best: Option<((u32, u32), f64)> = None;
        for e in 0..3 {
            let (a, b) = (tri[e], tri[(e + 1) % 3]);
            let len = mesh.positions[a as usize].distance(mesh.positions[b as usize]);
            if best.is_none_or(|(_, l)| len > l) && want(t, a as usize, b as usize, len) {
                best = Some(((a.min(b), a.max(b)), len));
            }
        }
        splits.extend(best);
    }
    if splits.is_empty() {
        return false;
    }
    // (only when something is split) the edges of the triangles near that may be split
    // (both ends on an edge to split: a late pass splits a few hundred of 250,000), and
    // which triangles hold them
    let mut ends = vec![false; mesh.positions.len()];
    for ((a, b), _) in &splits {
        ends[*a as usize] = true;
        ends[*b as usize] = true;
    }
    let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if tri.iter().filter(|&&v| ends[v as usize]).count() < 2
            || !tri.iter().any(|&v| near(mesh.positions[v as usize]))
        {
            continue;
        }
        for e in 0..3 {
            let (a, b) = (tri[e], tri[(e + 1) % 3]);
            if !(ends[a as usize] && ends[b as usize]) {
                continue;
            }
            edges
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push(t as u32);
        }
    }
    splits.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
    let mut touched = vec![false; mesh.triangles.len()];
    for ((a, b), _) in splits {
        let Some(ts) = edges.get(&(a, b)) else {
            continue;
        };
        if ts.iter().any(|&t| touched[t as usize]) {
            continue;
        }
        let m = mesh.positions.len() as u32;
        let (pa, pb) = (mesh.positions[a as usize], mesh.positions[b as usize]);
        let (na, nb) = (vn[a as usize], vn[b as usize]);
        let e = pb - pa;
        // Hermite: tangents are the edge projected into each end's tangent plane
        let lift = (nb * e.dot(nb) - na * e.dot(na)) / 8.0;
        let lift = if lift.is_finite() && lift.length() < 0.25 * e.length() {
            lift
        } else {
            DVec3::ZERO
        };
        mesh.positions.push((pa + pb) * 0.5 + lift);
        vn.push((na + nb).normalize_or(na));
        if carried.len() > a.max(b) as usize {
            let v = 0.5 * (carried[a as usize] + carried[b as usize]);
            carried.push(v);
        }
        for &t in ts {
            touched[t as usize] = true;
            let tri = mesh.triangles[t as usize];
            // the corner opposite the edge, and the edge's direction in this triangle
            let e = (0..3)
                .find(|&e| {
                    let (x, y) = (tri[e], tri[(e + 1) % 3]);
                    (x.min(y), x.max(y)) == (a, b)
                })
                .unwrap_or(0);
            let (x, y, z) = (tri[e], tri[(e + 1) % 3], tri[(e + 2) % 3]);
            mesh.triangles[t as usize] = [x, m, z];
            mesh.triangles.push([m, y, z]);
            touched.push(true);
        }
    }
    true
}

/// Split every edge of a coarse mesh longer than `max_edge_mm` (issue 21: its silhouettes'
/// straight runs), at the Hermite midpoints its vertex normals imply, so the refined wall
/// is as round as its smooth shading showed it; `carried` per vertex as in
/// [`refine_carrying`]. At most 16 passes; returns the triangles added. Orientation is kept.
pub fn smooth_coarse(mesh: &mut Mesh, max_edge_mm: f64, carried: &mut Vec<f64>) -> usize {
    let before = mesh.triangles.len();
    if !(max_edge_mm > 0.0) || !max_edge_mm.is_finite() {
        return 0;
    }
    // a fine mesh (most: a segmentation's export, the 1M benches) costs one look at its edges
    let long = mesh.triangles.iter().any(|t| {
        (0..3).any(|e| {
            let (a, b) = (t[e] as usize, t[(e + 1) % 3] as usize);
            mesh.positions[a].distance(mesh.positions[b]) > max_edge_mm
        })
    });
    if !long {
        return 0;
    }
    let faces = super::normals::face_normals(mesh);
    let mut vn = super::normals::vertex_normals(mesh, &faces);
    for _pass in 0..16 {
        let long = |_, _, _, len| len > max_edge_mm;
        if !split_pass(mesh, &mut vn, carried, &|_| true, &long) {
            break;
        }
    }
    mesh.triangles.len() - before
}

/// The most a wall may turn within one triangle once [`round_turns`] has run, degrees. At
/// 12° the shared BodyParts3D stomach with the gallery's folds draws no silhouette edge from
/// 40 px at 1280×1024 in the gallery's views (the longest 38 px, 137 px as segmented; with
/// the views 3 mm along, 4 up to 49 px), for 257,000 triangles against 74,000 split to 2 mm
/// alone (docs/PERFORMANCE.md, issue 21).
pub const MAX_TURN_DEG: f64 = 12.0;

/// Split where the wall turns by more than `max_turn_deg` within a triangle (between its
/// corners' normals, or between its own and a corner's: the crest of a sharp ridge), its
/// longest edge, down to `min_edge_mm`, at the Hermite midpoints: the crests of folds and
/// the rims of rings, where the silhouettes are (a wall seen from its lumen has none where
/// it is concave), are made round, and the flat wall is left as it is. `carried` per vertex
/// as in [`refine_carrying`]; at most 16 passes, the normals made anew for each (on the
/// shared stomach with its folds the 16th still found 12 of 261,000 triangles to split: the
/// cap, not convergence, ends it there); returns the triangles added.
pub fn round_turns(
    mesh: &mut Mesh,
    max_turn_deg: f64,
    min_edge_mm: f64,
    carried: &mut Vec<f64>,
) -> usize {
    let before = mesh.triangles.len();
    if !(max_turn_deg > 0.0) || !(min_edge_mm > 0.0) || !min_edge_mm.is_finite() {
        return 0;
    }
    use rayon::prelude::*;
    let cos_max = max_turn_deg.to_radians().cos();
    for _pass in 0..16 {
        let faces = super::normals::face_normals(mesh);
        let mut vn = super::normals::vertex_normals(mesh, &faces);
        // which edges of each triangle to split, decided on the mesh as it is before the pass
        // (each by its first corner: a triangle's three are distinct)
        let (now, pos) = (&vn, &mesh.positions);
        // the wall bulges into the lumen (its normals') between two corners where its normal
        // turns the way one goes: a crest, not a valley
        let convex = |a: usize, b: usize| (now[b] - now[a]).dot(pos[b] - pos[a]) > 0.0;
        let wanted: Vec<[u32; 3]> = mesh
            .triangles
            .par_iter()
            .zip(&faces)
            .map(|(tri, face)| {
                let c = tri.map(|v| v as usize);
                let bulges = (0..3).any(|e| convex(c[e], c[(e + 1) % 3]));
                let mut out = [u32::MAX; 3];
                for e in 0..3 {
                    let (a, b) = (c[e], c[(e + 1) % 3]);
                    let face = face.unwrap_or(now[a]);
                    let turns = now[a].dot(now[b]) < cos_max
                        || c.iter().any(|&v| face.dot(now[v]) < cos_max);
                    if bulges && turns && pos[a].distance(pos[b]) > min_edge_mm {
                        out[e] = tri[e];
                    }
                }
                out
            })
            .collect();
        let want = |t: usize, a: usize, _: usize, _: f64| wanted[t].contains(&(a as u32));
        if !split_pass(mesh, &mut vn, carried, &|_| true, &want) {
            break;
        }
    }
    mesh.triangles.len() - before
}

/// Move the wall by each lesion's relief (along its axis, by the profile across it). Returns
/// the largest move, mm.
pub fn apply_relief(mesh: &mut Mesh, placed: &[Placed]) -> f64 {
    let mut largest = 0.0f64;
    for l in placed.iter().filter(|l| l.relief_mm != 0.0) {
        let axis = l.axis();
        for p in mesh.positions.iter_mut() {
            if !l.covers(*p) {
                continue;
            }
            let (rho, _) = l.local(*p);
            let h = l.relief_mm * profile(rho);
            if h.is_finite() && h != 0.0 {
                *p += axis * h;
                largest = largest.max(h.abs());
            }
        }
    }
    largest
}

/// How far a bleeding point's trickle and pool may reach down the wall, mm
/// (shaders/effect/lesions.wgsl: 35 mm of trickle, a pool of up to 0.6 r + 4 mm at its end).
pub const TRICKLE_REACH_MM: f64 = 35.0;

/// Whether a lesion's colour may reach a wall point (`margin_mm` more for a triangle's size):
/// the renderer draws the triangles it reaches with the lesion pipeline. Wider than the
/// footprint: an ulcer's halo reaches 1.5 radii (and the outline's wobble 10% more), a
/// bleeding point's blood runs down the wall from it.
pub fn shades(l: &Placed, down: DVec3, p: DVec3, margin_mm: f64) -> bool {
    let q = p - l.centre();
    let axis = l.axis();
    let a = q.dot(axis);
    let flat = q - axis * a;
    let r = l.radius_mm;
    match l.kind {
        LesionKind::Bleeding => {
            // a capsule from the point downhill as far as the trickle runs, as wide as its
            // pool, on the wall's sheet (the shader's `near`: within 4 mm plus half the
            // distance down it)
            let d = downhill(axis, down);
            let along = flat.dot(d).clamp(0.0, TRICKLE_REACH_MM);
            let off = (flat - d * along).length();
            let pool = 0.6 * r + 4.0;
            let s = flat.length();
            off < pool + margin_mm && a.abs() < 4.0 + 0.5 * s + margin_mm
        }
        _ => {
            flat.length() < 1.7 * r + margin_mm
                && a.abs() < 1.7 * l.sheet_mm() + l.relief_mm.abs() + margin_mm
        }
    }
}

/// Whether a lesion's colour may reach a triangle (any corner within reach, with the
/// triangle's longest edge as the margin), gravity pulling along `down`.
pub fn shades_triangle(l: &Placed, down: DVec3, corners: [DVec3; 3]) -> bool {
    let margin = (0..3)
        .map(|k| corners[k].distance(corners[(k + 1) % 3]))
        .fold(0.0, f64::max);
    corners.iter().any(|c| shades(l, down, *c, margin))
}

/// Which lesion (index into `placed`) each point lies on, measured before the relief moved
/// the wall: the points are taken back along the axis first.
pub fn lesion_of(placed: &[Placed], p: DVec3) -> Option<usize> {
    placed.iter().position(|l| {
        let (rho, a) = l.local(p);
        // the relief moved the point along the axis by at most |relief|
        rho < 1.0 && a.abs() < l.sheet_mm() + l.relief_mm.abs()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::centerline;

    /// A straight tube of radius `r` along +Z, inward-facing, `len` mm long.
    fn tube(r: f64, len: f64, rings: usize, seg: usize) -> Mesh {
        Mesh::straight_tube(r, len, rings, seg)
    }

    fn line(len: f64) -> Centerline {
        centerline::resample(&[DVec3::ZERO, DVec3::new(0.0, 0.0, len)], 1.0)
    }

    fn polyp(at: f64, angle: f64, size: f64) -> Lesion {
        Lesion {
            kind: LesionKind::Polyp,
            at_mm: at,
            angle_deg: angle,
            size_mm: size,
            height_mm: None,
        }
    }

    #[test]
    fn the_profile_is_one_at_the_centre_and_flat_to_zero_at_the_rim() {
        assert!((profile(0.0) - 1.0).abs() < 1e-12);
        assert_eq!(profile(1.0), 0.0);
        assert_eq!(profile(2.0), 0.0);
        assert_eq!(profile(f64::NAN), 0.0);
        // monotone, and its slope goes to 0 at the rim (no crease where it meets the wall)
        let mut prev = 1.0;
        for k in 1..=1000 {
            let v = profile(k as f64 / 1000.0);
            assert!(v <= prev + 1e-12, "{k}");
            prev = v;
        }
        let slope = (profile(0.999) - profile(1.0)) / 0.001;
        assert!(slope.abs() < 0.01, "{slope}");
    }

    #[test]
    fn a_polyp_is_placed_on_the_wall_and_rises_into_the_lumen() {
        let mut m = tube(15.0, 200.0, 100, 48);
        let l = line(200.0);
        let placed = place(&m, &l, &[polyp(100.0, 30.0, 10.0)]).unwrap();
        let p = placed[0];
        // on the wall, at the arc length asked for
        let c = p.centre();
        assert!((c.truncate().length() - 15.0).abs() < 0.2, "{c}");
        assert!((c.z - 100.0).abs() < 1.0, "{c}");
        // the axis points back toward the centre line
        assert!(p.axis().dot(-c.truncate().extend(0.0).normalize()) > 0.98);
        assert!((p.relief_mm - 6.0).abs() < 1e-12);
        let tris = m.triangles.len();
        let added = refine(&mut m, &placed);
        assert!(added > 0 && m.triangles.len() == tris + added);
        // every edge in the footprint is at most a tenth of the diameter
        for tri in &m.triangles {
            let pts = tri.map(|v| m.positions[v as usize]);
            if pts.iter().all(|q| p.covers(*q)) {
                for e in 0..3 {
                    assert!(pts[e].distance(pts[(e + 1) % 3]) <= 1.0 + 1e-9);
                }
            }
        }
        let moved = apply_relief(&mut m, &placed);
        assert!((moved - 6.0).abs() < 0.3, "{moved}");
        // the highest point is near the apex
        let top = m
            .positions
            .iter()
            .map(|q| (q.truncate().length(), *q))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        assert!(top.1.distance(p.apex()) < 0.7, "{} vs {}", top.1, p.apex());
    }

    #[test]
    fn a_coarse_tube_is_split_onto_its_round_wall() {
        // issue 21 §8: a tube of 8 segments around (radius 10 mm: 7.7 mm chords), split to
        // 2 mm: every new vertex lies near the round wall the normals imply, not on the chords
        let (r, seg, rings) = (10.0, 8usize, 6usize);
        let mut m = faceted_tube(seg, false);
        let before = m.triangles.len();
        let area = |m: &Mesh| -> f64 {
            m.triangles
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|v| m.positions[v as usize]);
                    (b - a)
                        .cross(c - a)
                        .dot(DVec3::Z.cross(a).normalize_or_zero())
                        .signum()
                })
                .sum()
        };
        let winding = area(&m);
        let added = smooth_coarse(&mut m, 2.0, &mut Vec::new());
        assert!(added > 10 * before, "{added} added to {before}");
        // every edge at most 2 mm (away from the open ends' rings, which have no curve to
        // follow lengthwise either)
        let mut longest = 0.0f64;
        for t in &m.triangles {
            for e in 0..3 {
                let (a, b) = (
                    m.positions[t[e] as usize],
                    m.positions[t[(e + 1) % 3] as usize],
                );
                longest = longest.max(a.distance(b));
            }
        }
        assert!(longest <= 2.0 + 1e-9, "{longest}");
        // the chords' midpoints sat 0.76 mm inside the circle; the split vertices much nearer it
        let worst = m.positions[seg * rings..]
            .iter()
            .map(|p| (p.truncate().length() - r).abs())
            .fold(0.0f64, f64::max);
        assert!(worst < 0.2, "{worst:.3} mm off the round wall");
        // the winding is kept (each triangle's side to the axis unchanged in sign)
        assert_eq!(area(&m).signum(), winding.signum());
        // a fine mesh is left alone
        let mut fine = Mesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]);
        assert_eq!(smooth_coarse(&mut fine, 2.0, &mut Vec::new()), 0);
        assert_eq!(smooth_coarse(&mut fine, f64::NAN, &mut Vec::new()), 0);
    }

    /// A tube of `seg` facets around (radius 10 mm, rings 8 mm apart), its normals outward
    /// (a crest seen from outside: convex) or, `inward`, into the lumen (concave).
    fn faceted_tube(seg: usize, inward: bool) -> Mesh {
        let (r, rings) = (10.0, 6usize);
        let mut positions = Vec::new();
        for k in 0..rings {
            for s in 0..seg {
                let a = std::f64::consts::TAU * s as f64 / seg as f64;
                positions.push(DVec3::new(r * a.cos(), r * a.sin(), 8.0 * k as f64));
            }
        }
        let mut triangles = Vec::new();
        for k in 0..rings - 1 {
            for s in 0..seg {
                let a = (k * seg + s) as u32;
                let b = (k * seg + (s + 1) % seg) as u32;
                // [a, b, a + seg] faces outward (b follows a anticlockwise about +z)
                let (t1, t2) = ([a, b, a + seg as u32], [b, b + seg as u32, a + seg as u32]);
                if inward {
                    triangles.push([t1[0], t1[2], t1[1]]);
                    triangles.push([t2[0], t2[2], t2[1]]);
                } else {
                    triangles.extend([t1, t2]);
                }
            }
        }
        Mesh::new(positions, triangles)
    }

    #[test]
    fn a_crest_is_made_round_and_a_valley_or_flat_wall_is_left_alone() {
        // issue 21 §8: a silhouette seen from the lumen is a crest's. An 8-sided tube seen from
        // outside turns 45° at each corner: rounded until no triangle's corners turn by more
        // than MAX_TURN_DEG (or its edges are at the shortest), its new vertices on the circle
        let mut crest = faceted_tube(8, false);
        let before = crest.triangles.len();
        let added = round_turns(&mut crest, MAX_TURN_DEG, 0.5, &mut Vec::new());
        assert!(added > 4 * before, "{added} added to {before}");
        let faces = super::super::normals::face_normals(&crest);
        let vn = super::super::normals::vertex_normals(&crest, &faces);
        let cos_max = (MAX_TURN_DEG + 1.0).to_radians().cos();
        let (mut sharp, mut all) = (0, 0);
        for t in &crest.triangles {
            let c = t.map(|v| v as usize);
            // the open ends' rings bend their normals lengthwise: judge the middle rings
            if c.iter()
                .any(|&v| !(8.0..=32.0).contains(&crest.positions[v].z))
            {
                continue;
            }
            all += 1;
            let longest = (0..3)
                .map(|e| crest.positions[c[e]].distance(crest.positions[c[(e + 1) % 3]]))
                .fold(0.0, f64::max);
            let turn = (0..3).any(|e| vn[c[e]].dot(vn[c[(e + 1) % 3]]) < cos_max);
            if turn && longest > 0.5 {
                sharp += 1;
            }
        }
        assert!(
            all > 100 && sharp * 50 < all,
            "{sharp} of {all} still turn sharply"
        );
        let worst = crest.positions[8 * 6..]
            .iter()
            .map(|p| (p.truncate().length() - 10.0).abs())
            .fold(0.0f64, f64::max);
        assert!(worst < 0.35, "{worst:.3} mm off the round wall");
        // the same tube seen from its lumen is concave everywhere: nothing to round
        let mut valley = faceted_tube(8, true);
        assert_eq!(
            round_turns(&mut valley, MAX_TURN_DEG, 0.5, &mut Vec::new()),
            0
        );
        // a flat wall: nothing
        let mut flat = Mesh::new(
            vec![
                DVec3::ZERO,
                DVec3::X * 9.0,
                DVec3::Y * 9.0,
                DVec3::new(9.0, 9.0, 0.0),
            ],
            vec![[0, 1, 2], [1, 3, 2]],
        );
        assert_eq!(
            round_turns(&mut flat, MAX_TURN_DEG, 0.5, &mut Vec::new()),
            0
        );
        // and nothing asked
        assert_eq!(
            round_turns(&mut crest.clone(), 0.0, 0.5, &mut Vec::new()),
            0
        );
        assert_eq!(
            round_turns(&mut crest.clone(), 8.0, f64::NAN, &mut Vec::new()),
            0
        );
    }

    #[test]
    fn refinement_leaves_no_crack_and_keeps_the_orientation() {
        let mut m = tube(12.0, 100.0, 40, 32);
        let l = line(100.0);
        let placed = place(&m, &l, &[polyp(50.0, 0.0, 12.0)]).unwrap();
        refine(&mut m, &placed);
        // closed except at the two ends: every interior edge has exactly two triangles, used
        // in opposite directions
        let mut count: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &m.triangles {
            for e in 0..3 {
                *count.entry((t[e], t[(e + 1) % 3])).or_default() += 1;
            }
        }
        let mut boundary = 0;
        for (&(a, b), &c) in &count {
            assert_eq!(c, 1, "edge {a}-{b} used twice in one direction");
            if !count.contains_key(&(b, a)) {
                boundary += 1;
            }
        }
        assert_eq!(boundary, 2 * 32, "only the tube's two open ends");
        // the volume-like signed sum is unchanged in sign: orientation kept
        let v = m.signed_volume(0..m.triangles.len());
        let v0 = tube(12.0, 100.0, 40, 32);
        let v0 = v0.signed_volume(0..v0.triangles.len());
        assert_eq!(v.signum(), v0.signum());
    }

    #[test]
    fn a_lesion_past_the_end_or_facing_an_open_end_is_an_error() {
        let m = tube(15.0, 200.0, 50, 32);
        let l = line(200.0);
        let e = place(&m, &l, &[polyp(250.0, 0.0, 10.0)]).unwrap_err();
        assert!(e.to_string().contains("past the centre line's end"), "{e}");
        // a line beyond the mesh: no wall
        let far = centerline::resample(
            &[DVec3::new(0.0, 0.0, 300.0), DVec3::new(0.0, 0.0, 400.0)],
            1.0,
        );
        let e = place(&m, &far, &[polyp(10.0, 0.0, 10.0)]).unwrap_err();
        assert!(e.to_string().contains("no wall"), "{e}");
    }

    #[test]
    fn values_are_checked_with_the_lesion_named() {
        let mut l = polyp(10.0, 0.0, 0.5);
        assert!(l.validate(0).unwrap_err().contains("#1 (polyp): size_mm"));
        l.size_mm = 10.0;
        l.height_mm = Some(11.0);
        assert!(l.validate(2).unwrap_err().contains("#3"));
        l.height_mm = Some(5.0);
        assert!(l.validate(0).is_ok());
        l.kind = LesionKind::Erythema;
        assert!(
            l.validate(0)
                .unwrap_err()
                .contains("polyp or an ulcer only")
        );
        l.height_mm = None;
        l.at_mm = f64::NAN;
        assert!(l.validate(0).is_err());
    }
}
