//! PURE: the scene pipeline. A mesh file or the built-in phantom goes in; a [`BakedScene`]
//! comes out, holding everything the renderer and the haptic path read: split vertices with
//! normals, tangents, two UV sets, blend factors, mucous and Z-line coordinates; patches; the
//! centre line; textures; and the statistics of the bake (thesis §4.9 step 1, §4.2-4.8).
//!
//! No GPU, no sockets, no files except through [`io`] and [`cache`]: every stage is a function
//! of its inputs and the scene seed, so the same inputs bake to the same bytes.

pub mod cache;
pub mod case_params;
pub mod centerline;
pub mod file;
pub mod frames;
pub mod io;
pub mod lapped;
pub mod lesions;
pub mod mesh;
pub mod normals;
pub mod phantom;
pub mod regions;
pub mod rugae;
pub mod tangents;
#[cfg(test)]
pub mod test_meshes;
pub mod textures;
pub mod topology;
pub mod visibility;
pub mod zline;

use crate::scene::file::{Effect, Scene};
use glam::{DVec2, DVec3};
use mesh::{Incidence, Mesh};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One vertex as the GPU sees it (72 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BakedVertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    /// Tangent xyz and the bitangent's handedness in w (±1).
    pub tangent: [f32; 4],
    /// Own patch's texture coordinates.
    pub uv0: [f32; 2],
    /// The blending neighbour's texture coordinates (= uv0 where there is none).
    pub uv1: [f32; 2],
    /// Weight of uv0's colour (§4.2.4): 1 inside a patch, 0.5 on its border.
    pub blend: f32,
    /// 1 where the patch carries mucous (§4.5).
    pub mucous: f32,
    /// Signed mm past the Z-line, positive on the stomach side (§4.8).
    pub zline_mm: f32,
    pub patch: u32,
}

/// What the bake measured. Field names are the stats JSON keys.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BakeStats {
    pub source: String,
    pub vertices: usize,
    pub triangles: usize,
    pub source_vertices: usize,
    pub patches: usize,
    pub single_patches_merged: usize,
    /// Patches whose texture was turned to run along the centre line (issue 21).
    #[serde(default)]
    pub patches_along: usize,
    pub border_triangles: usize,
    pub duplicated_vertices: usize,
    pub boundary_edges: usize,
    pub nonmanifold_edges: usize,
    pub inconsistent_edges: usize,
    pub flipped_triangles: usize,
    pub degenerate_triangles: usize,
    pub components: usize,
    pub polygons_triangulated: usize,
    pub welded_vertices: usize,
    pub max_uv_stretch: f64,
    pub mean_uv_stretch: f64,
    pub nonfinite_values: usize,
    pub centerline_points: usize,
    pub centerline_length_mm: f64,
    pub centerline_inside_fraction: f64,
    pub centerline_wall_ratio_mean: f64,
    pub centerline_wall_ratio_min: f64,
    /// Branch points the centre line passed (it goes on into the widest lumen).
    #[serde(default)]
    pub centerline_branches: Vec<centerline::Branch>,
    pub mucous_patches: usize,
    /// An open mesh under `orientation = "auto"`: how many of its triangles were turned over
    /// so that its normals face the lumen its centre line lies in (0: kept as wound; None: no
    /// open component, or an orientation the scene gave).
    #[serde(default)]
    pub open_turned_over: Option<usize>,
    /// Triangles the split of a coarse mesh's long edges added (`[mesh] max_edge_mm`), and
    /// then the rounding of its crests (`lesions::round_turns`).
    #[serde(default)]
    pub smoothed_triangles_added: usize,
    /// The Z-line the default effects would draw was left out: the mesh's junction is not
    /// known (no `[zline] position_mm`) and the scene did not ask for it by name.
    #[serde(default)]
    pub zline_left_out: bool,
    pub zline_position_mm: Option<f64>,
    /// The highest gastric fold baked in (the `rugae` effect), mm.
    #[serde(default)]
    pub rugae_max_mm: f64,
    /// Lesions placed, the triangles their refinement added, and the largest relief, mm.
    #[serde(default)]
    pub lesions: usize,
    #[serde(default)]
    pub lesion_triangles_added: usize,
    #[serde(default)]
    pub lesion_relief_mm: f64,
    /// What the bake found doubtful in the case (a lesion past the pylorus, a wave past the
    /// line's end), said as warnings.
    #[serde(default)]
    pub case_warnings: Vec<String>,
    pub textures: Vec<String>,
    /// Wall time of each stage, in order.
    pub stage_ms: Vec<(String, f64)>,
    pub total_ms: f64,
}

/// Everything the bake produced that is not a bulk array.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneMeta {
    /// Hash of the scene, mesh bytes and bake version: a cache whose hash differs is stale.
    pub input_hash: u64,
    pub seed: u64,
    pub material: crate::scene::file::Material,
    pub effects: crate::scene::file::Effects,
    pub zline: zline::ZlineParams,
    pub patches: Vec<lapped::Patch>,
    pub centerline: centerline::Centerline,
    pub textures: Vec<textures::Texture>,
    pub stats: BakeStats,
    /// The lesions where the bake put them (issue 13).
    #[serde(default)]
    pub lesions: Vec<lesions::Placed>,
    /// The gastro-oesophageal junction's arc length along the centre line, when known (the
    /// phantom's, or `[zline] position_mm`), whether or not the Z-line effect is on: the
    /// anatomy the regions and the scope's "in the stomach" come from.
    #[serde(default)]
    pub junction_mm: Option<f64>,
    /// The wall's stiffness per region as the scene gives it.
    #[serde(default)]
    pub stiffness: crate::scene::file::Stiffness,
    #[serde(default)]
    pub patient: lesions::Patient,
    /// What changes over a session (insufflation, the lens, peristalsis), with the
    /// peristaltic wave's ends placed from the anatomy where the scene leaves them out.
    #[serde(default)]
    pub case: crate::scene::case_params::CaseParams,
    /// The pylorus's arc length along the centre line, when known (the phantom's).
    #[serde(default)]
    pub pylorus_mm: Option<f64>,
    /// The stomach's lowest point with respect to gravity (`[patient] down`), where the
    /// gastric lake stands, for a scene with `[lake]`.
    #[serde(default)]
    pub lake_bottom: Option<[f64; 3]>,
    /// `[assessment]`: what the session reports judge by.
    #[serde(default)]
    pub assessment: crate::scene::case_params::Params,
}

/// How far past the pylorus the centre line must run for the duodenum's lining to be drawn,
/// mm (the lining's blend, 6 mm, and a margin).
pub const DUODENUM_REACH_MM: f64 = 20.0;

impl SceneMeta {
    /// Where the duodenum's lining begins (issue 21), in the Z-line coordinate the vertices
    /// carry (`BakedVertex::zline_mm`): the pylorus's arc length less the Z-line's. None where
    /// either is not known or the coordinate is not an arc length (no Z-line, or `mode = "z"`).
    /// Also None where the centre line does not reach well past the pylorus (wall past the
    /// line's end all counts as at its end: the pyloric channel would take the lining).
    /// The Z-line's serration at the pylorus is added back (the coordinate carries it).
    pub fn duodenum_from_zline_mm(&self) -> Option<f64> {
        let (at, pylorus) = (self.zline.position_mm?, self.pylorus_mm?);
        let line = &self.centerline;
        let arc = self.effects.has(crate::scene::file::Effect::Zline)
            && self.zline.mode == zline::ZlineMode::Arc;
        let reaches = line.length_mm() > pylorus + DUODENUM_REACH_MM;
        (arc && reaches).then(|| {
            let p = line.point_at(pylorus);
            pylorus - at + zline::serration_at(line, at, self.zline.serration_mm, self.seed, p)
        })
    }
}

/// The baked scene: what the renderer uploads and the contact model queries.
#[derive(Clone, Debug, PartialEq)]
pub struct BakedScene {
    pub meta: SceneMeta,
    pub vertices: Vec<BakedVertex>,
    pub triangles: Vec<[u32; 3]>,
    /// Patch of each triangle.
    pub triangle_patch: Vec<u32>,
    /// Blending ring of each triangle (0 = interior): the border triangles of §5.1's
    /// two-pass layout are those with a ring.
    pub triangle_ring: Vec<u8>,
    /// Anatomical region of each triangle (`regions::Region` as u8).
    pub triangle_region: Vec<u8>,
    /// Each vertex's fold height into the lumen, mm, for a scene whose insufflation flattens
    /// the folds (empty otherwise).
    pub vertex_fold_mm: Vec<f32>,
    /// Texture pixels, in the order of `meta.textures`.
    pub texture_data: Vec<Vec<u8>>,
    /// The triangles potentially visible from each cell along the centre line (issue 12):
    /// the renderer draws only those chunks. None: no centre line, draw every chunk.
    pub visibility: Option<visibility::Visibility>,
}

impl BakedScene {
    pub fn texture(&self, name: &str) -> Option<textures::Texture> {
        let i = self.meta.textures.iter().position(|t| t.name == name)?;
        let mut t = self.meta.textures[i].clone();
        t.rgba = self.texture_data[i].clone();
        Some(t)
    }
}

/// Why a bake failed. Nothing is written when it does.
#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    #[error(transparent)]
    Mesh(#[from] io::MeshError),
    #[error("{0}")]
    Scene(String),
    #[error("{0}")]
    Texture(String),
}

/// Bake stages, in order, for progress and timing.
pub const STAGES: [&str; 15] = [
    "read",
    "topology",
    "orient",
    "centerline",
    "lesions",
    "normals",
    "patches",
    "mucous",
    "borders",
    "split",
    "tangents",
    "zline",
    "textures",
    "assemble",
    "visibility",
];

/// Hears about bake progress (the CLI draws bars; the library stays silent).
pub trait Progress: Sync {
    fn stage(&self, _index: usize, _name: &'static str) {}
    fn done(&self, _index: usize, _name: &'static str, _ms: f64) {}
}

/// Progress that goes nowhere.
pub struct Silent;
impl Progress for Silent {}

struct Clock<'a> {
    progress: &'a dyn Progress,
    stats: Vec<(String, f64)>,
    started: Instant,
    at: Instant,
    index: usize,
    /// A tracing span per stage (`bake_stage{stage=…}`), so a log line says where it was.
    span: Option<tracing::span::EnteredSpan>,
}

impl<'a> Clock<'a> {
    fn new(progress: &'a dyn Progress) -> Self {
        progress.stage(0, STAGES[0]);
        let now = Instant::now();
        Self {
            progress,
            stats: Vec::new(),
            started: now,
            at: now,
            index: 0,
            span: Some(tracing::info_span!("bake_stage", stage = STAGES[0]).entered()),
        }
    }
    /// Close the current stage (which must be `name`) and open the next.
    fn lap(&mut self, name: &'static str) {
        debug_assert_eq!(STAGES[self.index], name);
        let ms = self.at.elapsed().as_secs_f64() * 1e3;
        self.stats.push((name.to_string(), ms));
        self.span = None;
        self.progress.done(self.index, name, ms);
        self.index += 1;
        if let Some(next) = STAGES.get(self.index) {
            self.progress.stage(self.index, next);
            self.span = Some(tracing::info_span!("bake_stage", stage = *next).entered());
        }
        self.at = Instant::now();
    }
}

/// What the bake makes of the same inputs, named: changed when the bake's own algorithms change
/// their output (issue 21: the textures rebuilt, coarse meshes split), so that a cache baked
/// before is stale, not fresh, though its scene file and mesh are the same.
const BAKE_REVISION: &str =
    "issue-21 textures, open orientation, coarse edges, patches along, round crests";

/// The shortest edge [`lesions::round_turns`] splits a split mesh's crests to, mm: a fold's
/// crest of 2.4 mm radius turns by 12° across it (sharper crests stay sharper than that).
const ROUND_MIN_EDGE_MM: f64 = 0.5;

/// Hash of everything a bake depends on.
pub fn input_hash(scene: &Scene, mesh_bytes: &[u8]) -> u64 {
    let mut h = crc32fast::Hasher::new();
    h.update(cache::FORMAT_VERSION.to_le_bytes().as_slice());
    h.update(env!("CARGO_PKG_VERSION").as_bytes());
    h.update(BAKE_REVISION.as_bytes());
    // the assessment's thresholds are not baked into anything: changing one bakes nothing
    // again (the reports read them from the scene file)
    let mut file = scene.file.clone();
    file.assessment = Default::default();
    h.update(serde_json::to_string(&file).unwrap_or_default().as_bytes());
    h.update(mesh_bytes);
    let len = (mesh_bytes.len() as u64).wrapping_mul(0x9E37_79B9) ^ scene.file.seed;
    ((len & 0xFFFF_FFFF) << 32) | h.finalize() as u64
}

/// The hash a bake of `scene` would carry, without baking (the phantom is not even built):
/// what tells whether a cache is still fresh.
pub fn source_hash(scene: &Scene) -> Result<u64, BakeError> {
    let bytes = match &scene.file.mesh {
        Some(src) => {
            let path = scene.resolve(&src.path);
            std::fs::read(&path).map_err(|e| {
                BakeError::Scene(format!("{}: cannot read the mesh: {e}", path.display()))
            })?
        }
        None => {
            serde_json::to_vec(&scene.file.phantom.clone().unwrap_or_default()).unwrap_or_default()
        }
    };
    Ok(input_hash(scene, &bytes))
}

/// The mesh a scene names, with what reading it reported, its bytes (for the hash) and, for
/// the phantom, the junction point that places the Z-line.
pub struct SourceMesh {
    pub mesh: Mesh,
    pub report: io::ReadReport,
    pub bytes: Vec<u8>,
    pub orientation: topology::Orientation,
    pub junction: Option<DVec3>,
    /// The pylorus, where the mesh's maker knows it (the phantom).
    pub pylorus: Option<DVec3>,
    /// Each vertex's fold height into the lumen (mm), where the maker raised folds (the
    /// phantom's rugae): what insufflation flattens.
    pub folds: Option<Vec<f64>>,
    /// Split edges longer than this at bake (`[mesh] max_edge_mm`; 0: none).
    pub max_edge_mm: f64,
    pub name: String,
}

pub fn read_source(scene: &Scene) -> Result<SourceMesh, BakeError> {
    match &scene.file.mesh {
        Some(src) => {
            let path = scene.resolve(&src.path);
            let is_stl = io::MeshFormat::from_path(&path) == Some(io::MeshFormat::Stl);
            let weld = src.weld.unwrap_or(is_stl);
            let (mut mesh, mut report) = io::load_mesh(
                &path,
                if is_stl && weld {
                    src.weld_tolerance
                } else {
                    0.0
                },
            )?;
            if weld && !is_stl {
                let diag = mesh.bounds().map(|b| b.diagonal()).unwrap_or(0.0);
                report.welded_vertices = mesh.weld(diag * src.weld_tolerance);
            }
            let bytes = std::fs::read(&path).unwrap_or_default();
            Ok(SourceMesh {
                mesh,
                report,
                bytes,
                orientation: src.orientation,
                junction: None,
                pylorus: None,
                folds: None,
                max_edge_mm: src.max_edge_mm,
                name: path.display().to_string(),
            })
        }
        None => {
            let params = scene.file.phantom.clone().unwrap_or_default();
            let p = phantom::build(&params);
            Ok(SourceMesh {
                mesh: p.mesh,
                report: io::ReadReport::default(),
                bytes: serde_json::to_vec(&params).unwrap_or_default(),
                orientation: topology::Orientation::Keep,
                junction: Some(p.gej_point),
                pylorus: Some(phantom::point_at_arc(&p.axis, p.pylorus_arc_mm)),
                folds: Some(p.fold_mm),
                max_edge_mm: 0.0,
                name: format!("builtin:phantom ({} triangles)", params.triangles),
            })
        }
    }
}

/// Bake a scene. Fails before producing anything if the input is bad.
pub fn bake(scene: &Scene, progress: &dyn Progress) -> Result<BakedScene, BakeError> {
    let mut clock = Clock::new(progress);
    let src = read_source(scene)?;
    bake_source(scene, src, &mut clock, true)
}

/// [`bake`] for a scene that will not be drawn (a replay or an assessment without frames): all
/// of it but the visible sets, which only the renderer reads and which are most of a bake's
/// time. A renderer given such a scene draws every chunk: right, only slower.
pub fn bake_undrawn(scene: &Scene, progress: &dyn Progress) -> Result<BakedScene, BakeError> {
    let mut clock = Clock::new(progress);
    let src = read_source(scene)?;
    bake_source(scene, src, &mut clock, false)
}

/// Bake an in-memory mesh with a scene's parameters (what tests and tools use).
pub fn bake_mesh(
    scene: &Scene,
    mesh: Mesh,
    orientation: topology::Orientation,
    progress: &dyn Progress,
) -> Result<BakedScene, BakeError> {
    let mut clock = Clock::new(progress);
    io::require_faces(&scene.name, &mesh)?;
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(BakeError::Scene(format!(
            "{}: vertex {i} is not finite",
            scene.name
        )));
    }
    if let Some(t) = mesh
        .triangles
        .iter()
        .position(|t| t.iter().any(|&v| v as usize >= mesh.positions.len()))
    {
        return Err(BakeError::Scene(format!(
            "{}: triangle {t} indexes a vertex out of range",
            scene.name
        )));
    }
    let mut bytes: Vec<u8> = bytemuck::cast_slice::<DVec3, u8>(&mesh.positions).to_vec();
    bytes.extend_from_slice(bytemuck::cast_slice(&mesh.triangles));
    let src = SourceMesh {
        mesh,
        report: io::ReadReport::default(),
        bytes,
        orientation,
        junction: None,
        pylorus: None,
        folds: None,
        max_edge_mm: 0.0,
        name: scene.name.clone(),
    };
    bake_source(scene, src, &mut clock, true)
}

/// The bake of a mesh read; the visible sets only when `drawn`.
fn bake_source(
    scene: &Scene,
    src: SourceMesh,
    clock: &mut Clock,
    drawn: bool,
) -> Result<BakedScene, BakeError> {
    use rayon::prelude::*;
    let f = &scene.file;
    let mut effects = f.effects.clone();
    // a scene that names only its mesh gets the default effects; the Z-line among them needs
    // a junction to stand at, which a bare mesh does not have: left out, and said so
    let zline_left_out = effects.defaulted
        && effects.has(Effect::Zline)
        && f.zline.position_mm.is_none()
        && src.junction.is_none();
    if zline_left_out {
        effects.enabled.retain(|e| *e != Effect::Zline);
    }
    let effects = &effects;
    let hash = input_hash(scene, &src.bytes);
    let mut mesh = src.mesh;
    // the folds' heights, for insufflation to flatten (only a scene with it keeps them)
    let keep_folds = f.insufflation.is_some();
    let mut folds: Vec<f64> = match (&src.folds, keep_folds) {
        (Some(h), true) if h.len() == mesh.positions.len() => h.clone(),
        (_, true) => vec![0.0; mesh.positions.len()],
        _ => Vec::new(),
    };
    let mut stats = BakeStats {
        zline_left_out,
        source: src.name.clone(),
        source_vertices: mesh.positions.len(),
        polygons_triangulated: src.report.polygons_triangulated,
        welded_vertices: src.report.welded_vertices,
        ..Default::default()
    };
    clock.lap("read");

    let mut topo = topology::dual_graph(&mesh);
    clock.lap("topology");

    stats.flipped_triangles = topology::orient(&mut mesh, &mut topo, src.orientation);
    stats.boundary_edges = topo.boundary.len();
    stats.nonmanifold_edges = topo.nonmanifold_edges;
    stats.inconsistent_edges = topo.inconsistent_edges;
    stats.components = topology::components(&topo).1;
    clock.lap("orient");

    let (mut line, mut q) = centerline::compute_and_measure(&mesh, &topo.boundary, &f.centerline);
    // an open mesh's winding says nothing of where its lumen is: with `orientation = "auto"`
    // it is turned over when its centre line then lies in the lumen and did not before
    // (issue 21: an open airway wound outward rendered blank or red-out)
    if src.orientation == topology::Orientation::Auto && stats.boundary_edges > 0 {
        stats.open_turned_over = Some(0);
        if q.inside_fraction < 0.5 {
            let (mut m2, mut t2) = (mesh.clone(), topo.clone());
            let n = topology::flip_open(&mut m2, &mut t2);
            let (l2, q2) = centerline::compute_and_measure(&m2, &t2.boundary, &f.centerline);
            if q2.inside_fraction > q.inside_fraction {
                stats.open_turned_over = Some(n);
                stats.flipped_triangles += n;
                (mesh, topo, line, q) = (m2, t2, l2, q2);
            }
        }
    }
    // a coarse mesh's long edges split onto its round wall (issue 21 §8: straight silhouettes),
    // after its orientation and centre line (neither needs them), before everything per vertex
    if src.max_edge_mm > 0.0 {
        let added = lesions::smooth_coarse(&mut mesh, src.max_edge_mm, &mut folds);
        if added > 0 {
            stats.smoothed_triangles_added = added;
            topo = topology::dual_graph(&mesh);
        }
    }
    stats.centerline_points = line.points.len();
    stats.centerline_length_mm = line.length_mm();
    stats.centerline_inside_fraction = q.inside_fraction;
    stats.centerline_wall_ratio_mean = q.wall_ratio_mean;
    stats.centerline_wall_ratio_min = q.wall_ratio_min;
    stats.centerline_branches = line.branches.clone();
    clock.lap("centerline");

    // the case's lesions: placed from the centre line, the mesh refined and moved where they
    // are geometry (before the normals, so everything after sees the shape)
    let placed = lesions::place(&mesh, &line, &f.lesions)
        .map_err(|e| BakeError::Scene(format!("{}: {e}", scene.name)))?;
    if !placed.is_empty() {
        stats.lesions = placed.len();
        stats.lesion_triangles_added = lesions::refine_carrying(&mut mesh, &placed, &mut folds);
        stats.lesion_relief_mm = lesions::apply_relief(&mut mesh, &placed);
        if stats.lesion_triangles_added > 0 {
            topo = topology::dual_graph(&mesh);
        }
    }
    clock.lap("lesions");

    let mut faces = normals::face_normals(&mesh);
    let mut vnormals = normals::vertex_normals(&mesh, &faces);
    if effects.has(Effect::Rugae) {
        // folds as geometry: the wall moved into the lumen, its normals made anew (none on a
        // lesion: a polyp is not folded)
        let mut h = rugae::heights(&mesh.positions, &line, &f.rugae);
        for (h, p) in h.iter_mut().zip(&mesh.positions) {
            if lesions::lesion_of(&placed, *p).is_some() {
                *h = 0.0;
            }
        }
        stats.rugae_max_mm = rugae::apply(&mut mesh, &vnormals, &h);
        for (f, h) in folds.iter_mut().zip(&h) {
            *f += h.max(0.0);
        }
        faces = normals::face_normals(&mesh);
        vnormals = normals::vertex_normals(&mesh, &faces);
    }
    // where a coarse mesh was split, its final shape's crests made round too (the folds' as
    // well as the mesh's own): no silhouette drawn as a straight run (issue 21 §8); a fine
    // mesh (a segmentation's export) is left as it is
    if stats.smoothed_triangles_added > 0 {
        let added = lesions::round_turns(
            &mut mesh,
            lesions::MAX_TURN_DEG,
            ROUND_MIN_EDGE_MM,
            &mut folds,
        );
        if added > 0 {
            stats.smoothed_triangles_added += added;
            topo = topology::dual_graph(&mesh);
            faces = normals::face_normals(&mesh);
            vnormals = normals::vertex_normals(&mesh, &faces);
        }
    }
    stats.degenerate_triangles = faces.iter().filter(|n| n.is_none()).count();
    clock.lap("normals");

    let tex_size = f.textures.size;
    let mut cover = lapped::grow_patches(
        &mesh, &topo.dual, &faces, &vnormals, &f.lapped, tex_size, f.seed,
    );
    stats.patches = cover.patches.len();
    stats.single_patches_merged = cover.single_patches_merged;
    // the textures' grain (the palisade vessels, the mucus's strands) down the tube
    if let Some(proj) =
        centerline::LineProjector::new(&line, line.points.first().copied().unwrap_or_default())
    {
        stats.patches_along = lapped::orient_along(
            &mut cover.patches,
            |p| Some(line.tangent_at(proj.arc_of(p))),
            f.seed,
        );
    }
    clock.lap("patches");

    if effects.has(Effect::Mucous) {
        stats.mucous_patches =
            lapped::place_mucous(&mut cover.patches, f.mucous.probability, f.seed);
    }
    clock.lap("mucous");

    let inc = Incidence::new(&mesh);
    let rings = if effects.has(Effect::LappedBlending) {
        f.lapped.blend_rings
    } else {
        0
    };
    let borders = lapped::assign_borders(&mesh, &inc, &cover.triangle_patch, rings);
    stats.border_triangles = borders.ring.iter().filter(|r| **r > 0).count();
    clock.lap("borders");

    let split = lapped::split_vertices(&mesh, &inc, &cover.triangle_patch, &borders, rings);
    let referenced = (0..inc.vertex_count())
        .filter(|&v| !inc.corners(v).is_empty())
        .count();
    stats.duplicated_vertices = split.vertices.len() - referenced;
    clock.lap("split");

    let uv0: Vec<DVec2> = split
        .vertices
        .par_iter()
        .map(|sv| {
            cover.patches[sv.patch as usize]
                .frame
                .uv(mesh.positions[sv.source as usize])
        })
        .collect();
    let mut acc = vec![tangents::TangentAcc::default(); split.vertices.len()];
    // UV stretch over every triangle's own texture map
    let (mut s_sum, mut a_sum, mut s_max) = (0.0, 0.0, 1.0f64);
    for (t, tri) in split.triangles.iter().enumerate() {
        let p = mesh.corners(t);
        let uv = [
            uv0[tri[0] as usize],
            uv0[tri[1] as usize],
            uv0[tri[2] as usize],
        ];
        if let Some(s) = lapped::uv_stretch(p, uv) {
            let a = mesh.area_vector(t).length();
            s_sum += s * a;
            a_sum += a;
            s_max = s_max.max(s);
        }
        if effects.has(Effect::NormalMap)
            && let Some((tt, bb)) = tangents::triangle_tangent(p, uv)
        {
            for &v in tri {
                acc[v as usize].t += tt;
                acc[v as usize].b += bb;
            }
        }
    }
    stats.max_uv_stretch = s_max;
    stats.mean_uv_stretch = if a_sum > 0.0 { s_sum / a_sum } else { 1.0 };
    let tangent4: Vec<glam::DVec4> = split
        .vertices
        .par_iter()
        .zip(acc.par_iter())
        .map(|(sv, a)| {
            let fallback = cover.patches[sv.patch as usize].frame.u_axis;
            tangents::finish(vnormals[sv.source as usize], *a, fallback)
        })
        .collect();
    clock.lap("tangents");

    let origin = mesh.bounds().map(|b| b.center()).unwrap_or(DVec3::ZERO);
    let junction_mm = match (f.zline.position_mm, f.zline.mode, src.junction) {
        (Some(p), zline::ZlineMode::Arc, _) => Some(p),
        (_, _, Some(j)) => Some(line.arc_of(&[j], origin)[0]),
        _ => None,
    };
    let pylorus_mm = src.pylorus.map(|p| line.arc_of(&[p], origin)[0]);
    if let Some(py) = pylorus_mm {
        for (k, l) in f.lesions.iter().enumerate() {
            if l.at_mm > py + 10.0 {
                stats.case_warnings.push(format!(
                    "[[lesions]] #{} ({}) at {:.0} mm is past the pylorus ({py:.0} mm along this mesh's centre line, which depends on the phantom's triangle count): it is in the duodenum",
                    k + 1,
                    l.kind.name(),
                    l.at_mm
                ));
            }
        }
    }
    // peristalsis runs down the antrum to the pylorus where the mesh says where that is
    let mut case = f.case();
    if let (Some(p), Some(py)) = (case.peristalsis.as_mut(), pylorus_mm) {
        p.from_mm = p.from_mm.or(Some((py - 90.0).max(0.0)));
        p.to_mm = p.to_mm.or(Some((py - 5.0).max(0.0)));
    }
    if let Some(p) = &case.peristalsis
        && let Some(to) = p.to_mm
        && to > line.length_mm()
    {
        return Err(BakeError::Scene(format!(
            "{}: [peristalsis] to_mm = {to} is past the centre line's end ({:.0} mm)",
            scene.name,
            line.length_mm()
        )));
    }
    let mut zline_coord = vec![0.0f64; mesh.positions.len()];
    let mut zline = f.zline.clone();
    if effects.has(Effect::Zline) {
        let position = match (zline.position_mm, zline.mode, src.junction) {
            (Some(p), _, _) => p,
            (None, zline::ZlineMode::Arc, Some(j)) => line.arc_of(&[j], origin)[0],
            (None, zline::ZlineMode::Z, Some(j)) => j.z,
            (None, _, None) => {
                return Err(BakeError::Scene(format!(
                    "{}: the scene enables the zline effect but [zline] position_mm is not set (arc length along the centre line, or z in mode \"z\")",
                    scene.name
                )));
            }
        };
        zline.position_mm = Some(position);
        stats.zline_position_mm = Some(position);
        zline_coord = match zline.mode {
            zline::ZlineMode::Arc => {
                // the serrated junction: each vertex's angle around the line at the junction
                line.arc_of(&mesh.positions, origin)
                    .into_iter()
                    .zip(&mesh.positions)
                    .map(|(s, p)| {
                        let tongue =
                            zline::serration_at(&line, position, zline.serration_mm, f.seed, *p);
                        s - position + tongue
                    })
                    .collect()
            }
            zline::ZlineMode::Z => mesh
                .positions
                .iter()
                .map(|p| zline::z_coordinate(p.z, position, zline.stomach_side))
                .collect(),
        };
    }
    clock.lap("zline");

    let texture_list = make_textures(scene, effects)?;
    stats.textures = texture_list.iter().map(|t| t.name.clone()).collect();
    clock.lap("textures");

    let mucous = if effects.has(Effect::Mucous) {
        mucous_field(
            &split,
            &cover.patches,
            mesh.positions.len(),
            MUCOUS_SMOOTHING,
        )
    } else {
        vec![0.0; mesh.positions.len()]
    };
    let vertices: Vec<BakedVertex> = split
        .vertices
        .par_iter()
        .enumerate()
        .map(|(i, sv)| {
            let p = mesh.positions[sv.source as usize];
            let uv1 = if sv.second == lapped::NO_PATCH {
                uv0[i]
            } else {
                cover.patches[sv.second as usize].frame.uv(p)
            };
            BakedVertex {
                position: p.as_vec3().to_array(),
                normal: vnormals[sv.source as usize].as_vec3().to_array(),
                tangent: tangent4[i].as_vec4().to_array(),
                uv0: uv0[i].as_vec2().to_array(),
                uv1: uv1.as_vec2().to_array(),
                blend: sv.blend,
                mucous: mucous[sv.source as usize],
                zline_mm: zline_coord[sv.source as usize] as f32,
                patch: sv.patch,
            }
        })
        .collect();
    stats.vertices = vertices.len();
    stats.triangles = split.triangles.len();
    stats.nonfinite_values = count_nonfinite(&vertices, &line);
    let vertex_fold_mm: Vec<f32> = if keep_folds {
        split
            .vertices
            .iter()
            .map(|sv| folds.get(sv.source as usize).copied().unwrap_or(0.0) as f32)
            .collect()
    } else {
        Vec::new()
    };
    let positions: Vec<[f32; 3]> = vertices.iter().map(|v| v.position).collect();
    let triangle_region = regions::triangle_regions(
        &positions,
        &split.triangles,
        &line,
        junction_mm,
        f.material.tissue,
        &placed,
    );
    // the gastric lake's bottom: the stomach's lowest vertex along gravity
    let lake_bottom = f.lake.and_then(|_| {
        let down = f.patient.down();
        split
            .triangles
            .iter()
            .zip(&triangle_region)
            .filter(|(_, r)| **r != regions::Region::Oesophagus as u8)
            .flat_map(|(t, _)| t.iter())
            .map(|&v| glam::Vec3::from(positions[v as usize]).as_dvec3())
            .max_by(|a, b| a.dot(down).total_cmp(&b.dot(down)))
            .map(|p| p.to_array())
    });
    clock.lap("assemble");
    let visibility = drawn
        .then(|| {
            visibility::compute(
                &positions,
                &split.triangles,
                &line,
                &visibility::VisibilityParams::default(),
            )
        })
        .flatten();
    clock.lap("visibility");
    stats.stage_ms = std::mem::take(&mut clock.stats);
    stats.total_ms = clock.started.elapsed().as_secs_f64() * 1e3;

    let mut metas = Vec::new();
    let mut data = Vec::new();
    for mut t in texture_list {
        data.push(std::mem::take(&mut t.rgba));
        metas.push(t);
    }
    Ok(BakedScene {
        meta: SceneMeta {
            input_hash: hash,
            seed: f.seed,
            material: f.material.clone(),
            effects: effects.clone(),
            zline,
            patches: cover.patches,
            centerline: line,
            textures: metas,
            stats,
            lesions: placed,
            junction_mm,
            stiffness: f.stiffness,
            patient: f.patient,
            assessment: f.assessment,
            case,
            pylorus_mm,
            lake_bottom,
        },
        vertices,
        triangles: split.triangles,
        triangle_patch: cover.triangle_patch,
        triangle_ring: borders.ring,
        triangle_region,
        vertex_fold_mm,
        texture_data: data,
        visibility,
    })
}

/// The baked vertices as ESFF (thesis A.2) in the thesis's own vertex layout (B.1): position,
/// normal, tangent, texture coordinate, patch colour, border flag, blend factor, second texture
/// coordinate, mucous flag. For the thesis's tools and for people who want to read the bake.
pub fn to_esff(b: &BakedScene) -> String {
    use io::thesis::{EsffAttribute, THESIS_LAYOUT};
    let n = b.vertices.len();
    let mesh = Mesh::new(
        b.vertices
            .iter()
            .map(|v| glam::Vec3::from_array(v.position).as_dvec3())
            .collect(),
        b.triangles.clone(),
    );
    let mut ring = vec![0u8; n];
    for (t, tri) in b.triangles.iter().enumerate() {
        for &v in tri {
            ring[v as usize] = ring[v as usize].max(b.triangle_ring[t]);
        }
    }
    let attr = |k: usize, f: &dyn Fn(usize, &BakedVertex) -> Vec<f32>| EsffAttribute {
        name: THESIS_LAYOUT[k].0.to_string(),
        width: THESIS_LAYOUT[k].1,
        values: b
            .vertices
            .iter()
            .enumerate()
            .flat_map(|(i, v)| f(i, v))
            .map(f64::from)
            .collect(),
    };
    let colour = |p: u32| {
        let h = p.wrapping_mul(2_654_435_761);
        vec![
            (h & 0xff) as f32 / 255.0,
            ((h >> 8) & 0xff) as f32 / 255.0,
            ((h >> 16) & 0xff) as f32 / 255.0,
        ]
    };
    let attrs = vec![
        attr(1, &|_, v| v.normal.to_vec()),
        attr(2, &|_, v| v.tangent[..3].to_vec()),
        attr(3, &|_, v| v.uv0.to_vec()),
        attr(4, &|_, v| colour(v.patch)),
        attr(5, &|i, _| vec![(ring[i] > 0) as u8 as f32]),
        attr(6, &|_, v| vec![v.blend]),
        attr(7, &|_, v| v.uv1.to_vec()),
        attr(8, &|_, v| vec![v.mucous]),
    ];
    let _ = n;
    io::thesis::write_esff(&mesh, &attrs)
}

/// Floats in the bake that are NaN or infinite (must be 0).
pub fn count_nonfinite(vertices: &[BakedVertex], line: &centerline::Centerline) -> usize {
    let v: usize = vertices
        .iter()
        .map(|v| {
            let floats: &[f32] =
                &bytemuck::cast_slice::<BakedVertex, f32>(std::slice::from_ref(v))[..17];
            floats.iter().filter(|x| !x.is_finite()).count()
        })
        .sum();
    let c = line.points.iter().filter(|p| !p.is_finite()).count()
        + line.arc_mm.iter().filter(|a| !a.is_finite()).count();
    v + c
}

/// Rounds of neighbour averaging of the mucous weight: its edge then spans a few rings of
/// triangles, wide enough for the shader's threshold to draw a soft, irregular edge.
const MUCOUS_SMOOTHING: usize = 6;

/// §4.5's mucous patches as a weight per source vertex, 0 to 1: the share of its copies whose
/// patch has mucous, then averaged with its neighbours `rounds` times, so the weight falls off
/// smoothly across the patch's border instead of stepping on it (the border is the patch's
/// polygon outline; the shader thresholds the smooth weight against the film's thickness).
pub fn mucous_field(
    split: &lapped::Split,
    patches: &[lapped::Patch],
    sources: usize,
    rounds: usize,
) -> Vec<f32> {
    let mut sum = vec![0.0f32; sources];
    let mut count = vec![0u32; sources];
    for sv in &split.vertices {
        if let (Some(p), Some(s)) = (
            patches.get(sv.patch as usize),
            sum.get_mut(sv.source as usize),
        ) {
            *s += p.mucous as u8 as f32;
            count[sv.source as usize] += 1;
        }
    }
    let mut w: Vec<f32> = sum
        .iter()
        .zip(&count)
        .map(|(s, c)| if *c > 0 { s / *c as f32 } else { 0.0 })
        .collect();
    let edges: Vec<(usize, usize)> = split
        .triangles
        .iter()
        .flat_map(|t| {
            let v = t.map(|i| {
                split
                    .vertices
                    .get(i as usize)
                    .map(|sv| sv.source as usize)
                    .unwrap_or(usize::MAX)
            });
            [(v[0], v[1]), (v[1], v[2]), (v[2], v[0])]
        })
        .filter(|(a, b)| *a < sources && *b < sources)
        .collect();
    for _ in 0..rounds {
        let mut acc = w.clone();
        let mut n = vec![1.0f32; sources];
        for &(a, b) in &edges {
            acc[a] += w[b];
            acc[b] += w[a];
            n[a] += 1.0;
            n[b] += 1.0;
        }
        for ((x, a), k) in w.iter_mut().zip(&acc).zip(&n) {
            *x = a / k;
        }
    }
    w
}

/// What a bake's statistics say is likely wrong with the input, for a person to act on: a
/// centre line outside the lumen (an open mesh wound outward: normals point out of it), or
/// no centre line at all (nothing to follow).
pub fn warnings(s: &BakeStats) -> Vec<String> {
    let mut out = s.case_warnings.clone();
    if s.centerline_points < 2 || !(s.centerline_length_mm > 1.0) {
        out.push(format!(
            "no centre line ({} points, {:.1} mm): the mesh has no lumen to follow, and the scope stays at its start",
            s.centerline_points, s.centerline_length_mm
        ));
    } else if s.centerline_inside_fraction < 0.5 {
        out.push(format!(
            "the centre line is {:.1}% inside the lumen: {}",
            100.0 * s.centerline_inside_fraction,
            if s.open_turned_over.is_some() {
                "neither winding of this open mesh puts it in the lumen; the lumen may not be where the mesh says"
            } else if s.boundary_edges > 0 {
                "an open mesh keeps its winding, and this one's normals point outward; give `orientation = \"flip\"` under [mesh] in a scene file"
            } else {
                "the lumen may not be where the normals say"
            }
        ));
    }
    out
}

/// Generate (or load) the textures the enabled effects need, in parallel.
fn make_textures(
    scene: &Scene,
    effects: &crate::scene::file::Effects,
) -> Result<Vec<textures::Texture>, BakeError> {
    use textures as tx;
    let p = &scene.file.textures;
    let seed = scene.file.seed;
    let s32 = (seed ^ (seed >> 32)) as u32;
    type Job<'a> = (
        &'static str,
        &'a Option<String>,
        Box<dyn Fn() -> tx::Texture + Send + Sync + 'a>,
    );
    // the scene's own tissue (every mesh is textured), and the oesophagus's above a Z-line
    let own = scene.file.material.tissue_texture(effects);
    let mut jobs: Vec<Job> = Vec::new();
    if own == tx::STOMACH {
        jobs.push((
            tx::STOMACH,
            &p.tissue_stomach,
            Box::new(move || tx::tissue_stomach(p.size, s32)),
        ));
    }
    if effects.has(Effect::Zline) || own == tx::OESOPHAGUS {
        jobs.push((
            tx::OESOPHAGUS,
            &p.tissue_oesophagus,
            Box::new(move || tx::tissue_oesophagus(p.size, s32.wrapping_add(10))),
        ));
    }
    if effects.has(Effect::Mucous) {
        jobs.push((
            tx::MUCOUS,
            &p.mucous,
            Box::new(move || tx::mucous(p.size, s32.wrapping_add(20))),
        ));
    }
    if effects.has(Effect::NormalMap) {
        jobs.push((
            tx::NORMAL_MAP,
            &p.normal_map,
            // the stomach's seed: the relief draws its mosaic
            Box::new(move || tx::normal_map(p.size, p.bump_texels, s32)),
        ));
    }
    if effects.has(Effect::Gloss) {
        jobs.push((
            tx::GLOSS_1,
            &p.gloss_1,
            Box::new(move || tx::gloss_spots(p.size, p.gloss_coverage, seed)),
        ));
        jobs.push((
            tx::GLOSS_2,
            &p.gloss_2,
            Box::new(move || tx::gloss_sheens(p.size, s32.wrapping_add(40))),
        ));
    }
    use rayon::prelude::*;
    jobs.par_iter()
        .map(|(name, user, make)| match user {
            Some(path) => tx::load_png(name, &scene.resolve(path)).map_err(BakeError::Texture),
            None => Ok(make()),
        })
        .collect()
}

#[cfg(test)]
mod warning_tests {
    use super::*;

    #[test]
    fn a_centre_line_outside_an_open_mesh_says_to_flip_it() {
        let mut s = BakeStats {
            centerline_points: 137,
            centerline_length_mm: 135.1,
            centerline_inside_fraction: 0.0,
            boundary_edges: 380,
            ..Default::default()
        };
        let w = warnings(&s);
        assert!(
            w.len() == 1 && w[0].contains("orientation = \"flip\""),
            "{w:?}"
        );
        s.boundary_edges = 0;
        assert!(!warnings(&s)[0].contains("flip"));
        s.centerline_inside_fraction = 0.97;
        assert!(warnings(&s).is_empty());
        s.centerline_points = 1;
        s.centerline_length_mm = 0.0;
        assert!(warnings(&s)[0].contains("no centre line"));
    }
}

#[cfg(test)]
mod any_mesh {
    use super::*;

    /// An OFF file of a mesh (what a user's segmentation export gives).
    fn write_off(path: &std::path::Path, m: &mesh::Mesh) {
        use std::fmt::Write;
        let mut s = format!("OFF\n{} {} 0\n", m.positions.len(), m.triangles.len());
        for p in &m.positions {
            writeln!(s, "{} {} {}", p.x, p.y, p.z).unwrap();
        }
        for t in &m.triangles {
            writeln!(s, "3 {} {} {}", t[0], t[1], t[2]).unwrap();
        }
        std::fs::write(path, s).unwrap();
    }

    #[test]
    fn an_open_mesh_wound_outward_is_turned_to_its_lumen_and_a_minimal_scene_bakes() {
        // issue 21 §7: an open, branching airway far from the origin whose normals point out of
        // its lumen, in a scene file that names only the mesh
        let lumen = test_meshes::y_branch();
        let mut outward = lumen.mesh.clone();
        for t in &mut outward.triangles {
            t.swap(1, 2);
        }
        let dir = tempfile::tempdir().unwrap();
        let mut results = Vec::new();
        for (name, mesh) in [("inward", &lumen.mesh), ("outward", &outward)] {
            write_off(&dir.path().join(format!("{name}.off")), mesh);
            let text = format!("[mesh]\npath = \"{name}.off\"\n");
            let scene =
                crate::scene::file::Scene::parse(&format!("{name}.toml"), &text, dir.path())
                    .expect("parses");
            assert!(scene.file.effects.defaulted);
            let b = bake(&scene, &Silent).expect("a minimal scene file bakes");
            assert_eq!(b.meta.stats.nonfinite_values, 0);
            let s = b.meta.stats.clone();
            // the default effects' Z-line is left out (no junction is known), and said so
            assert!(s.zline_left_out, "{name}");
            assert!(
                !b.meta.effects.has(crate::scene::file::Effect::Zline),
                "{name}"
            );
            assert!(s.zline_position_mm.is_none());
            // the centre line lies in the lumen, whichever way the file was wound
            assert!(
                s.centerline_inside_fraction > 0.9,
                "{name}: {:.2} inside",
                s.centerline_inside_fraction
            );
            assert!(warnings(&s).is_empty(), "{name}: {:?}", warnings(&s));
            // the scope's entry: the tip in the lumen, clear of the wall, along the first 60 mm
            let mut scope = crate::scope::Endoscope::new(
                Default::default(),
                &b.meta.centerline,
                b.meta.stats.zline_position_mm,
            );
            let wall = crate::contact::Wall::from_baked(&b).unwrap();
            for ins in [5.0, 20.0, 40.0, 60.0] {
                let pose = scope.pose(&crate::scope::ScopeInput {
                    insertion_mm: ins,
                    ..Default::default()
                });
                let hit = wall
                    .nearest(pose.tip_mm(), crate::contact::Method::Exact, 1e9)
                    .expect("a wall");
                assert!(
                    hit.distance_mm > 5.0,
                    "{name}: the tip at {ins} mm is {:.1} mm from the wall",
                    hit.distance_mm
                );
            }
            results.push(s);
        }
        // which winding was chosen: the inward file kept, the outward one turned over whole
        assert_eq!(results[0].open_turned_over, Some(0));
        assert_eq!(results[0].flipped_triangles, 0);
        assert_eq!(
            results[1].open_turned_over,
            Some(outward.triangles.len()),
            "{:?}",
            results[1]
        );
        // a scene that names the Z-line itself still fails without a junction, naming the key
        std::fs::write(
            dir.path().join("z.toml"),
            "[mesh]\npath = \"inward.off\"\n[effects]\nenabled = [\"zline\"]\n",
        )
        .unwrap();
        let z = crate::scene::file::Scene::load(&dir.path().join("z.toml")).unwrap();
        let e = bake(&z, &Silent).unwrap_err().to_string();
        assert!(e.contains("position_mm"), "{e}");
    }
}
