//! Contact and force (pure): the distance from the scope to the lumen wall, and the force
//! the rig's motors should push with. It sits after `scope::Endoscope` on the haptic path and
//! before the protocol encoder: bytes in, kinematics, then this, then bytes out, with no
//! frame in between (the thesis read collision back from the GPU once per frame, §4.6 and
//! §5.2: ~40 Hz, far too slow for force feedback; [`gpu_twin`] is the CPU copy of that
//! test, kept to measure what it misses).
//!
//! The wall is the baked mesh in a BVH (parry3d's `TriMesh`). Each of the scope's probes (the
//! tip and points along the bending section, `scope::HEAD_PROBES`) is a sphere of the scope's
//! radius; its penetration is the radius minus its signed distance to the wall (positive
//! inside the lumen: baked meshes face inward). The deepest probe is the contact.

pub mod aim;
pub mod force;
pub mod gpu_twin;

pub use force::{ForceModel, ForceParams};

use crate::scope::{HEAD_PROBES, ScopePose};
use glam::{DVec3, Vec3};
use parry3d::bounding_volume::Aabb;
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::{TriMesh, TrianglePointLocation};

/// How the nearest wall point is found. All three give the same contacts (tested); they
/// differ in time (docs/PERFORMANCE.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// parry3d's exact nearest point, however far the wall is.
    Exact,
    /// parry3d's nearest point, abandoned beyond the radius plus a margin: far from every
    /// wall the search stops at the first BVH level.
    MaxDistance,
    /// Triangles whose boxes meet the probe's box (parry3d's BVH), each projected exactly:
    /// the deepest of those near enough.
    Candidates,
}

/// The nearest wall point to one probe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallHit {
    /// Signed: positive inside the lumen, negative when the probe centre is past the wall.
    pub distance_mm: f64,
    pub point: DVec3,
    /// Unit direction the wall pushes the probe (into the lumen).
    pub normal: DVec3,
    pub triangle: u32,
}

/// One sample's contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Contact {
    pub in_contact: bool,
    /// Penetration of the deepest probe (0 when not in contact).
    pub depth_mm: f64,
    /// Push direction in the world (zero when not in contact).
    pub normal_world: DVec3,
    pub triangle: Option<u32>,
    /// Which of `HEAD_PROBES` (3 = the tip).
    pub probe: usize,
    /// Signed distance of the tip centre to the wall, when the wall is within reach.
    pub tip_distance_mm: Option<f64>,
}

/// Why a wall cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum WallError {
    #[error("the scene has no triangles to collide with")]
    Empty,
    #[error("cannot build the collision BVH: {0}")]
    Build(String),
}

/// The lumen wall in a BVH, with inward face normals and the angle-weighted pseudo-normals
/// of its edges and vertices (Bærentzen and Aanæs 2005), which tell inside from outside
/// where the nearest wall point is an edge or a corner: at a polyp's apex or rim one face's
/// normal gives the wrong side, and the depth would jump by the scope's diameter.
pub struct Wall {
    mesh: TriMesh,
    /// Subtracted from every position so f32 keeps its digits far from the origin.
    origin: DVec3,
    normals: Vec<Vec3>,
    /// Each triangle's corners as welded vertices (baked meshes duplicate vertices along
    /// patch borders; the pseudo-normals must see through that).
    corners: Vec<[u32; 3]>,
    vertex_pseudo: Vec<Vec3>,
    /// Per triangle, its edges AB, BC, AC (parry's `TrianglePointLocation::OnEdge` order).
    edge_pseudo: Vec<[Vec3; 3]>,
}

/// Welded corners, vertex and edge pseudo-normals of a triangle soup.
fn pseudo_normals(
    verts: &[Vec3],
    triangles: &[[u32; 3]],
    normals: &[Vec3],
) -> (Vec<[u32; 3]>, Vec<Vec3>, Vec<[Vec3; 3]>) {
    use std::collections::HashMap;
    let mut ids: HashMap<[u32; 3], u32> = HashMap::with_capacity(verts.len());
    let weld: Vec<u32> = verts
        .iter()
        .map(|v| {
            let n = ids.len() as u32;
            *ids.entry(v.to_array().map(f32::to_bits)).or_insert(n)
        })
        .collect();
    let corners: Vec<[u32; 3]> = triangles
        .iter()
        .map(|t| t.map(|i| weld.get(i as usize).copied().unwrap_or(0)))
        .collect();
    let mut vertex = vec![Vec3::ZERO; ids.len()];
    let mut edges: HashMap<(u32, u32), Vec3> = HashMap::with_capacity(triangles.len() * 2);
    let at = |i: u32| verts.get(i as usize).copied().unwrap_or(Vec3::ZERO);
    for ((t, c), n) in triangles.iter().zip(&corners).zip(normals) {
        let p = t.map(at);
        for k in 0..3 {
            let (a, b) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
            let angle = a.angle_between(b);
            if angle.is_finite() {
                vertex[c[k] as usize] += *n * angle;
            }
            let (u, v) = (c[k], c[(k + 1) % 3]);
            *edges.entry((u.min(v), u.max(v))).or_default() += *n;
        }
    }
    let vertex: Vec<Vec3> = vertex.into_iter().map(|v| v.normalize_or_zero()).collect();
    let edge = corners
        .iter()
        .zip(normals)
        .map(|(c, n)| {
            [(c[0], c[1]), (c[1], c[2]), (c[0], c[2])].map(|(u, v)| {
                edges
                    .get(&(u.min(v), u.max(v)))
                    .map(|s| s.normalize_or(*n))
                    .unwrap_or(*n)
            })
        })
        .collect();
    (corners, vertex, edge)
}

impl Wall {
    pub fn new(positions: &[DVec3], triangles: &[[u32; 3]]) -> Result<Self, WallError> {
        if triangles.is_empty() || positions.is_empty() {
            return Err(WallError::Empty);
        }
        let (lo, hi) = positions.iter().fold(
            (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let origin = (lo + hi) * 0.5;
        let verts: Vec<Vec3> = positions.iter().map(|p| (*p - origin).as_vec3()).collect();
        let normals: Vec<Vec3> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| verts.get(i as usize).copied().unwrap_or(Vec3::ZERO));
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();
        let (corners, vertex_pseudo, edge_pseudo) = pseudo_normals(&verts, triangles, &normals);
        let mesh = TriMesh::new(verts, triangles.to_vec())
            .map_err(|e| WallError::Build(format!("{e:?}")))?;
        Ok(Self {
            mesh,
            origin,
            normals,
            corners,
            vertex_pseudo,
            edge_pseudo,
        })
    }

    /// The wall of a baked scene (its duplicated border vertices change nothing here).
    pub fn from_baked(scene: &crate::scene::BakedScene) -> Result<Self, WallError> {
        let p: Vec<DVec3> = scene
            .vertices
            .iter()
            .map(|v| Vec3::from(v.position).as_dvec3())
            .collect();
        Self::new(&p, &scene.triangles)
    }

    pub fn triangles(&self) -> usize {
        self.normals.len()
    }

    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// The pseudo-normal of the feature a projection landed on.
    fn pseudo_normal(&self, tri: u32, loc: TrianglePointLocation) -> Vec3 {
        let t = tri as usize;
        let face = self.normals.get(t).copied().unwrap_or(Vec3::ZERO);
        match loc {
            TrianglePointLocation::OnVertex(i) => self
                .corners
                .get(t)
                .and_then(|c| self.vertex_pseudo.get(c[i as usize % 3] as usize))
                .copied()
                .unwrap_or(face),
            TrianglePointLocation::OnEdge(e, _) => self
                .edge_pseudo
                .get(t)
                .map(|es| es[e as usize % 3])
                .unwrap_or(face),
            _ => face,
        }
    }

    fn hit(&self, p: Vec3, q: Vec3, tri: u32, loc: TrianglePointLocation) -> WallHit {
        let n = self.pseudo_normal(tri, loc);
        let d = p - q;
        let len = d.length();
        let side = d.dot(n);
        // the push is along the shortest way back into the lumen, exact at edges and corners
        // on either side of the wall; the pseudo-normal only says which side that is
        let (distance, normal) = if len > 1e-6 && side >= 0.0 {
            (len, d / len)
        } else if len > 1e-6 {
            (-len, -d / len)
        } else {
            (0.0, n)
        };
        WallHit {
            distance_mm: distance as f64,
            point: q.as_dvec3() + self.origin,
            normal: normal.as_dvec3(),
            triangle: tri,
        }
    }

    /// The first wall along the ray from `from` in the unit direction `dir`, within `max_mm`:
    /// its distance and the wall's face normal there (None: no wall that near).
    pub fn cast(&self, from: DVec3, dir: DVec3, max_mm: f64) -> Option<(f64, DVec3)> {
        use parry3d::query::{Ray, RayCast};
        if !(from.is_finite() && dir.is_finite()) {
            return None;
        }
        let ray = Ray::new((from - self.origin).as_vec3(), dir.as_vec3());
        self.mesh
            .cast_local_ray_and_get_normal(&ray, max_mm as f32, false)
            .map(|hit| (hit.time_of_impact as f64, hit.normal.as_dvec3()))
    }

    /// The push on a sphere of `radius_mm` at `p_world` whose centre is inside the lumen: the
    /// directions from every wall triangle it presses into, each weighed by how deep and how
    /// much of the triangle's plane the sphere cuts (Σ (r − d) · min(area, π(r² − d²))).
    /// Where the sphere presses on one smooth surface this is the nearest point's direction;
    /// where it sits in a crease (a polyp's rim against the wall) it turns smoothly from one
    /// side's push to the other's instead of flipping between them. None: nothing pressed.
    pub fn push_normal(&self, p_world: DVec3, radius_mm: f64) -> Option<DVec3> {
        if !(p_world.is_finite() && radius_mm > 0.0) {
            return None;
        }
        let p = (p_world - self.origin).as_vec3();
        let r = radius_mm as f32;
        let aabb = Aabb::new(p - Vec3::splat(r), p + Vec3::splat(r));
        let mut sum = Vec3::ZERO;
        for tri in self.mesh.bvh().intersect_aabb(&aabb) {
            let t = self.mesh.triangle(tri);
            let (proj, loc) = t.project_local_point_and_get_location(p, false);
            let d = p - proj.point;
            let len = d.length();
            if !(len > 1e-6 && len < r) || d.dot(self.pseudo_normal(tri, loc)) < 0.0 {
                continue;
            }
            let area = 0.5 * (t.b - t.a).cross(t.c - t.a).length();
            let cut = std::f32::consts::PI * (r * r - len * len);
            sum += d / len * ((r - len) * area.min(cut));
        }
        sum.try_normalize().map(|n| n.as_dvec3())
    }

    /// The nearest point of the wall as `map` moved it to `p_now`, whose rest place is
    /// `p_rest`: over the rest triangles within `reach_mm` of `p_rest`, each one's nearest
    /// point moved; inside or past the wall as the rest wall's pseudo-normals say.
    pub fn nearest_moved(
        &self,
        p_now: DVec3,
        p_rest: DVec3,
        reach_mm: f64,
        map: &dyn WallMap,
    ) -> Option<WallHit> {
        if !(p_now.is_finite() && p_rest.is_finite() && reach_mm.is_finite()) {
            return None;
        }
        let p = (p_rest - self.origin).as_vec3();
        let r = Vec3::splat(reach_mm as f32);
        let mut best: Option<WallHit> = None;
        for tri in self.mesh.bvh().intersect_aabb(&Aabb::new(p - r, p + r)) {
            let t = self.mesh.triangle(tri);
            let (proj, loc) = t.project_local_point_and_get_location(p, false);
            let inside = (p - proj.point).dot(self.pseudo_normal(tri, loc)) >= 0.0;
            let corners = self
                .mesh
                .indices()
                .get(tri as usize)
                .copied()
                .unwrap_or([0; 3]);
            let bary = loc.barycentric_coordinates().unwrap_or([1.0 / 3.0; 3]);
            let q = map.from_rest_on(proj.point.as_dvec3() + self.origin, corners, bary);
            let d = p_now - q;
            let len = d.length();
            if best.is_none_or(|b| len < b.distance_mm.abs()) {
                let n = if len > 1e-9 {
                    d / len
                } else {
                    self.pseudo_normal(tri, loc).as_dvec3()
                };
                best = Some(WallHit {
                    distance_mm: if inside { len } else { -len },
                    point: q,
                    normal: if inside { n } else { -n },
                    triangle: tri,
                });
            }
        }
        best
    }

    /// Does the segment from `a` to `b` pass through the wall?
    pub fn crosses(&self, a: DVec3, b: DVec3) -> bool {
        use parry3d::query::{Ray, RayCast};
        let d = b - a;
        let len = d.length();
        if !(len > 0.0 && len.is_finite()) {
            return false;
        }
        let ray = Ray::new((a - self.origin).as_vec3(), (d / len).as_vec3());
        self.mesh.cast_local_ray(&ray, len as f32, false).is_some()
    }

    /// The nearest wall point to `p_world`; `reach_mm` bounds the search for the methods
    /// that have one (None: nothing that near).
    pub fn nearest(&self, p_world: DVec3, method: Method, reach_mm: f64) -> Option<WallHit> {
        if !p_world.is_finite() {
            return None;
        }
        let p = (p_world - self.origin).as_vec3();
        match method {
            Method::Exact => {
                let (proj, (tri, loc)) = self.mesh.project_local_point_and_get_location(p, false);
                Some(self.hit(p, proj.point, tri, loc))
            }
            Method::MaxDistance => {
                let (proj, (tri, loc)) = self
                    .mesh
                    .project_local_point_and_get_location_with_max_dist(
                        p,
                        false,
                        reach_mm as f32,
                    )?;
                Some(self.hit(p, proj.point, tri, loc))
            }
            Method::Candidates => {
                let r = Vec3::splat(reach_mm as f32);
                let aabb = Aabb::new(p - r, p + r);
                let mut best: Option<(f32, u32, Vec3, TrianglePointLocation)> = None;
                for tri in self.mesh.bvh().intersect_aabb(&aabb) {
                    let t = self.mesh.triangle(tri);
                    let (proj, loc) = t.project_local_point_and_get_location(p, false);
                    let d2 = (p - proj.point).length_squared();
                    if best.is_none_or(|(b, ..)| d2 < b) {
                        best = Some((d2, tri, proj.point, loc));
                    }
                }
                let (d2, tri, q, loc) = best?;
                (d2.sqrt() <= reach_mm as f32).then(|| self.hit(p, q, tri, loc))
            }
        }
    }
}

/// How the wall has moved from its rest (the case's insufflation and peristalsis): a point
/// of the lumen now to where it was at rest (with the factor the distances there scale by,
/// about), and back.
pub trait WallMap {
    fn to_rest(&self, p: DVec3) -> (DVec3, f64);
    fn from_rest(&self, p: DVec3) -> DVec3;
    /// Where a rest point of the wall, in the triangle with these vertices at these
    /// barycentric coordinates, is now (a fold there flattens with it).
    fn from_rest_on(&self, p: DVec3, _corners: [u32; 3], _bary: [f32; 3]) -> DVec3 {
        self.from_rest(p)
    }
}

/// The wall at rest.
pub struct AtRest;

impl WallMap for AtRest {
    fn to_rest(&self, p: DVec3) -> (DVec3, f64) {
        (p, 1.0)
    }
    fn from_rest(&self, p: DVec3) -> DVec3 {
        p
    }
}

/// The scope's probes against one wall.
pub struct Probe {
    /// Shared: the renderer's red-out and exposure query the same BVH
    /// (`render::Renderer::sharing_wall`).
    pub wall: std::sync::Arc<Wall>,
    pub radius_mm: f64,
    /// Extra search reach beyond the radius (the damper sees the wall coming).
    pub margin_mm: f64,
    pub method: Method,
}

impl Probe {
    pub fn new(wall: impl Into<std::sync::Arc<Wall>>, radius_mm: f64, method: Method) -> Self {
        Self {
            wall: wall.into(),
            radius_mm,
            margin_mm: 1.0,
            method,
        }
    }

    /// The deepest contact over the probes of a pose.
    ///
    /// A bounded search finds nothing both far inside the lumen and far past the wall; the
    /// chain of probes tells the two apart: the base of the bending section is on the centre
    /// line, and a probe whose segment from the previous one crosses the wall is past it, so
    /// it and every probe after it are measured exactly (a scope pushed deep through the wall
    /// must push back hardest, not go quiet).
    pub fn contact(&self, pose: &ScopePose) -> Contact {
        self.contact_mapped(pose, &AtRest)
    }

    /// The deepest contact with a wall that has moved (the case's insufflation, peristalsis:
    /// `case::Moved`): each probe is taken to where it was at rest, the rest wall's nearest
    /// point found there and moved as the picture moves it, and the distance measured to it,
    /// so the probe meets the wall the picture shows.
    pub fn contact_mapped(&self, pose: &ScopePose, map: &dyn WallMap) -> Contact {
        let to_rest = |p: DVec3| map.to_rest(p);
        let reach = self.radius_mm + self.margin_mm;
        let mut out = Contact::default();
        let mut prev = to_rest(pose.world_from_base.translation).0;
        let mut exact = self.method == Method::Exact;
        let mut deepest: Option<(DVec3, f64, f64)> = None;
        for (k, p) in pose.head_points.iter().enumerate() {
            let (p, scale) = to_rest(*p);
            let p = &p;
            let m = if exact { Method::Exact } else { self.method };
            let mut hit = self.wall.nearest(*p, m, reach / scale);
            if hit.is_none() && self.wall.crosses(prev, *p) {
                exact = true;
                hit = self.wall.nearest(*p, Method::Exact, reach / scale);
            }
            prev = *p;
            let Some(mut h) = hit else {
                continue;
            };
            // (where the wall has not widened or narrowed, scale 1, its folds stand as they
            // were for the contact model: a scene that flattens folds widens the stomach)
            if scale != 1.0 && h.distance_mm.abs() > 3.0 * reach {
                // far from any touch (an exact query's distance across the lumen): the scale
                // is near enough, and a search that wide would cost the sample's budget
                h.distance_mm *= scale;
            } else if scale != 1.0 {
                // the wall as the picture moved it: every rest triangle near, its nearest point
                // moved, the nearest of those (one triangle's alone can be another part of the
                // wall than the moved wall's nearest, where the wall bends or folds)
                let here = map.from_rest(*p);
                if let Some(m) = self.wall.nearest_moved(
                    here,
                    *p,
                    // (and a flattened fold's height more)
                    1.5 * reach / scale + (h.distance_mm.abs() - reach).max(0.0) + 3.0,
                    map,
                ) {
                    h = m;
                }
            }
            exact |= h.distance_mm < 0.0;
            if k == HEAD_PROBES.len() - 1 {
                out.tip_distance_mm = Some(h.distance_mm);
            }
            let depth = self.radius_mm - h.distance_mm;
            if depth > 0.0 && depth.is_finite() && depth > out.depth_mm {
                out = Contact {
                    in_contact: true,
                    depth_mm: depth,
                    normal_world: h.normal,
                    triangle: Some(h.triangle),
                    probe: k,
                    tip_distance_mm: out.tip_distance_mm,
                };
                deepest = Some((*p, h.distance_mm, scale));
            }
        }
        // the push of everything the deepest probe presses into, so a crease (a polyp's rim
        // against the wall) does not flip it between one side and the other; past the wall the
        // nearest point's way back stands
        if let Some((p, d, scale)) = deepest
            && d > 0.0
            && let Some(n) = self.wall.push_normal(p, self.radius_mm / scale)
        {
            out.normal_world = n;
        }
        out
    }
}

/// The lens is through the wall when more than half of the region read back shows the wall's
/// outer side (a few such pixels are a fold's silhouette, or a mesh's flipped triangle).
pub fn lens_through_wall(outside: u64, w: u32, h: u32) -> bool {
    outside * 2 > w as u64 * h as u64
}

#[cfg(test)]
mod tests;
