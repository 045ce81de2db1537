//! Integration tests of the scene pipeline: the phantom, the hard cases of the scene issue
//! (each must bake with no panic and no NaN or infinity, with a documented result), random
//! meshes (property tests), the cache, and the real BodyParts3D stomach when it is present.

use endobridge::config::{Effect, Scene};
use endobridge::scene::centerline::distance_to_polyline;
use endobridge::scene::lapped::NO_PATCH;
use endobridge::scene::mesh::Mesh;
use endobridge::scene::topology::Orientation;
use endobridge::scene::{self, BakedScene, Silent, cache, phantom};
use glam::{DVec3, Vec3};
use proptest::prelude::*;

fn scene_without_zline() -> Scene {
    let mut s = Scene::builtin();
    s.file.phantom = None;
    s.file.effects.enabled.retain(|e| *e != Effect::Zline);
    s.file.textures.size = 16;
    s.name = "test".into();
    s
}

fn bake(mesh: Mesh) -> BakedScene {
    scene::bake_mesh(&scene_without_zline(), mesh, Orientation::Auto, &Silent).expect("bakes")
}

/// The invariants every bake must keep, whatever the input.
fn check_invariants(b: &BakedScene) {
    let s = &b.meta.stats;
    assert_eq!(s.nonfinite_values, 0, "non-finite values in the bake");
    assert_eq!(b.triangle_patch.len(), b.triangles.len());
    let np = b.meta.patches.len() as u32;
    let mut per_patch = vec![0u32; np as usize];
    for &p in &b.triangle_patch {
        assert!(p < np, "triangle without a patch");
        per_patch[p as usize] += 1;
    }
    for (p, patch) in b.meta.patches.iter().enumerate() {
        assert_eq!(patch.triangles, per_patch[p], "patch {p} count");
    }
    for (t, tri) in b.triangles.iter().enumerate() {
        for &v in tri {
            // each triangle uses only vertices of its own patch: covered by exactly one patch
            assert_eq!(b.vertices[v as usize].patch, b.triangle_patch[t]);
        }
    }
    for v in &b.vertices {
        let n = Vec3::from_array(v.normal);
        let t = Vec3::new(v.tangent[0], v.tangent[1], v.tangent[2]);
        assert!(n.is_finite() && t.is_finite());
        assert!((n.length() - 1.0).abs() < 1e-4, "normal not unit: {n:?}");
        assert!((t.length() - 1.0).abs() < 1e-4, "tangent not unit: {t:?}");
        assert!(
            n.dot(t).abs() < 1e-4,
            "tangent not orthogonal: {}",
            n.dot(t)
        );
        assert!(v.tangent[3] == 1.0 || v.tangent[3] == -1.0);
        assert!((0.0..=1.0).contains(&v.blend), "blend {}", v.blend);
        assert!(v.uv0.iter().chain(&v.uv1).all(|x| x.is_finite()));
    }
    assert!(s.max_uv_stretch.is_finite() && s.mean_uv_stretch >= 1.0 - 1e-9);
    for p in &b.meta.centerline.points {
        assert!(p.is_finite());
    }
}

fn grid(n: usize, f: impl Fn(f64, f64) -> DVec3) -> Mesh {
    let mut pos = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            pos.push(f(i as f64 / n as f64, j as f64 / n as f64));
        }
    }
    let mut tris = Vec::new();
    let q = |i: usize, j: usize| (j * (n + 1) + i) as u32;
    for j in 0..n {
        for i in 0..n {
            tris.push([q(i, j), q(i + 1, j), q(i, j + 1)]);
            tris.push([q(i + 1, j), q(i + 1, j + 1), q(i, j + 1)]);
        }
    }
    Mesh::new(pos, tris)
}

fn small_phantom(triangles: usize) -> Scene {
    let mut s = Scene::builtin();
    s.file.phantom.as_mut().unwrap().triangles = triangles;
    s.file.textures.size = 32;
    s
}

#[test]
fn phantom_bakes_clean_and_its_centerline_follows_the_known_axis() {
    let s = small_phantom(30_000);
    let b = scene::bake(&s, &Silent).unwrap();
    check_invariants(&b);
    let st = &b.meta.stats;
    assert!(st.boundary_edges > 0, "the mouth is open");
    assert_eq!(st.nonmanifold_edges, 0);
    assert_eq!(
        st.flipped_triangles, 0,
        "the phantom is already wound into the lumen"
    );
    assert!(st.patches > 50 && st.border_triangles > 0 && st.duplicated_vertices > 0);
    // the textures' grain runs down the tract: nearly every patch turned along the line
    assert!(
        st.patches_along as f64 > 0.95 * st.patches as f64,
        "{} of {} patches along the centre line",
        st.patches_along,
        st.patches
    );
    assert!(
        st.centerline_inside_fraction > 0.97,
        "{}",
        st.centerline_inside_fraction
    );
    // against the phantom's own axis
    let p = phantom::build(s.file.phantom.as_ref().unwrap());
    let axis_len: f64 = p.axis.windows(2).map(|w| (w[1] - w[0]).length()).sum();
    let line = &b.meta.centerline;
    let errs: Vec<f64> = line
        .points
        .iter()
        .map(|q| distance_to_polyline(*q, &p.axis))
        .collect();
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    assert!(mean < 4.0, "mean distance to the true axis {mean:.2} mm");
    assert!(
        line.length_mm() > 0.8 * axis_len,
        "centre line {:.0} of {axis_len:.0} mm",
        line.length_mm()
    );
    // issue 21: it runs through the pylorus to the duodenum's closed end (it had stopped in
    // the antrum's rise, 1 mm past the pylorus), and past the antrum it never turns back:
    // each point's place along the true axis (the arc of its nearest point there) grows
    let along = |q: glam::DVec3| {
        let (mut best, mut at, mut arc) = (f64::INFINITY, 0.0, 0.0);
        for w in p.axis.windows(2) {
            let e = w[1] - w[0];
            let t = ((q - w[0]).dot(e) / e.length_squared()).clamp(0.0, 1.0);
            let d = q.distance(w[0] + e * t);
            if d < best {
                (best, at) = (d, arc + t * e.length());
            }
            arc += e.length();
        }
        at
    };
    let end = *p.axis.last().unwrap();
    let last = *line.points.last().unwrap();
    assert!(
        last.distance(end) < 15.0,
        "the line ends {:.1} mm from the duodenum's end",
        last.distance(end)
    );
    let past: Vec<f64> = line
        .points
        .iter()
        .map(|q| along(*q))
        .filter(|a| *a > p.pylorus_arc_mm - 30.0)
        .collect();
    assert!(past.len() > 40, "{} points past the antrum", past.len());
    for w in past.windows(2) {
        assert!(
            w[1] > w[0] - 1.0,
            "turned back: {:.1} after {:.1} mm",
            w[1],
            w[0]
        );
    }
    // the Z-line sits at the junction: vertices near the mouth are oesophagus (negative)
    let z = st.zline_position_mm.unwrap();
    assert!(
        (z - p.gej_arc_mm).abs() < 10.0,
        "z-line at {z}, junction at {}",
        p.gej_arc_mm
    );
    assert!(b.vertices[0].zline_mm < -200.0);
    // every effect enabled: all six textures
    assert_eq!(b.meta.textures.len(), 6);
}

#[test]
fn same_inputs_bake_to_the_same_bytes() {
    let mut s = small_phantom(5_000);
    let a = cache::to_bytes(&scene::bake(&s, &Silent).unwrap());
    let b = cache::to_bytes(&scene::bake(&s, &Silent).unwrap());
    assert!(a == b, "two bakes of one scene differ");
    s.file.seed += 1;
    let c = cache::to_bytes(&scene::bake(&s, &Silent).unwrap());
    assert!(a != c, "the seed changes nothing");
}

#[test]
fn disabled_effects_cost_nothing_at_bake_time() {
    let mut s = small_phantom(5_000);
    s.file.effects.enabled = vec![];
    let b = scene::bake(&s, &Silent).unwrap();
    check_invariants(&b);
    assert_eq!(b.meta.stats.textures, vec!["tissue_stomach".to_string()]);
    assert_eq!(b.meta.stats.border_triangles, 0);
    assert_eq!(b.meta.stats.mucous_patches, 0);
    assert!(
        b.vertices
            .iter()
            .all(|v| v.blend == 1.0 && v.zline_mm == 0.0 && v.mucous == 0.0)
    );
}

#[test]
fn two_rings_blend_further_in() {
    let mut s = small_phantom(10_000);
    let one = scene::bake(&s, &Silent).unwrap();
    s.file.lapped.blend_rings = 2;
    let two = scene::bake(&s, &Silent).unwrap();
    check_invariants(&two);
    assert!(two.meta.stats.border_triangles > one.meta.stats.border_triangles);
    assert!(two.vertices.iter().any(|v| v.blend == 0.75));
    assert!(
        one.vertices
            .iter()
            .all(|v| v.blend == 0.5 || v.blend == 1.0)
    );
}

#[test]
fn border_seams_show_the_same_mix_from_both_sides() {
    // §4.2.4: at a vertex shared by two patches, each side blends 50/50 with the other, so
    // side A's (uv0, uv1) is side B's (uv1, uv0) and the colour is continuous across the seam.
    let b = scene::bake(&small_phantom(10_000), &Silent).unwrap();
    let mut by_pos: std::collections::HashMap<[u32; 3], Vec<usize>> = Default::default();
    for (i, v) in b.vertices.iter().enumerate() {
        by_pos
            .entry(v.position.map(f32::to_bits))
            .or_default()
            .push(i);
    }
    let (mut pairs, mut matched) = (0, 0);
    for group in by_pos.values().filter(|g| g.len() == 2) {
        let (a, c) = (&b.vertices[group[0]], &b.vertices[group[1]]);
        if a.patch != c.patch && a.blend == 0.5 && c.blend == 0.5 {
            pairs += 1;
            matched += (a.uv1 == c.uv0 && c.uv1 == a.uv0) as usize;
        }
    }
    assert!(pairs > 100, "only {pairs} two-patch seam vertices");
    assert!(
        matched as f64 > 0.9 * pairs as f64,
        "{matched} of {pairs} seam vertices mix the same pair"
    );
}

// ---- hard cases (scene issue §5): no panic, no NaN/inf, a documented result ----

#[test]
fn zero_area_sliver_and_collinear_triangles() {
    let mut m = grid(6, |u, v| DVec3::new(u * 10.0, v * 10.0, 0.0));
    let n = m.positions.len() as u32;
    // a collinear triple, a triangle repeating a vertex, and a 1e-9 mm sliver
    m.positions.extend([
        DVec3::new(20.0, 0.0, 0.0),
        DVec3::new(21.0, 0.0, 0.0),
        DVec3::new(22.0, 0.0, 0.0),
    ]);
    m.positions.push(DVec3::new(10.0, 5.0, 1e-9));
    m.triangles.push([n, n + 1, n + 2]);
    m.triangles.push([0, 0, 1]);
    m.triangles.push([6, 13, n + 3]);
    let b = bake(m);
    check_invariants(&b);
    assert!(b.meta.stats.degenerate_triangles >= 2);
}

#[test]
fn duplicate_vertices_split_adjacency_unless_welded() {
    let mut m = grid(4, |u, v| DVec3::new(u * 10.0, v * 10.0, 0.0));
    // duplicate vertex 12 and let one triangle use the copy
    m.positions.push(m.positions[12]);
    let copy = (m.positions.len() - 1) as u32;
    let t = m.triangles.iter().position(|t| t.contains(&12)).unwrap();
    for v in m.triangles[t].iter_mut() {
        if *v == 12 {
            *v = copy;
        }
    }
    let b = bake(m.clone());
    check_invariants(&b);
    let before = b.meta.stats.boundary_edges;
    let mut welded = m;
    assert_eq!(welded.weld(1e-6), 1);
    let w = bake(welded);
    assert!(
        w.meta.stats.boundary_edges < before,
        "{} vs {before}",
        w.meta.stats.boundary_edges
    );
}

#[test]
fn uv_degenerate_triangle_gets_a_finite_tangent() {
    // a fan whose last triangle stands at 90° to the rest: projected into a neighbour's
    // plane it has no UV area (merged single patches end up exactly like this)
    let m = Mesh::new(
        vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::Y,
            DVec3::new(-1.0, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        ],
        vec![[0, 1, 2], [0, 2, 3], [0, 4, 1]],
    );
    let b = bake(m);
    check_invariants(&b);
}

#[test]
fn nonmanifold_edge_is_reported_not_fatal() {
    let m = Mesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z, DVec3::NEG_Y],
        vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    );
    let b = bake(m);
    check_invariants(&b);
    assert_eq!(b.meta.stats.nonmanifold_edges, 1);
}

#[test]
fn open_boundary_and_single_triangle() {
    let b = bake(Mesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::Y],
        vec![[0, 1, 2]],
    ));
    check_invariants(&b);
    let s = &b.meta.stats;
    assert_eq!(
        (s.patches, s.boundary_edges, s.single_patches_merged),
        (1, 3, 0)
    );
    assert_eq!(b.vertices.len(), 3);
    assert!(s.centerline_points >= 1);
}

#[test]
fn two_disconnected_components() {
    let mut a = grid(5, |u, v| DVec3::new(u * 10.0, v * 10.0, 0.0));
    let bmesh = grid(5, |u, v| DVec3::new(u * 10.0 + 100.0, 0.0, v * 10.0));
    let off = a.positions.len() as u32;
    a.positions.extend(bmesh.positions);
    a.triangles
        .extend(bmesh.triangles.iter().map(|t| t.map(|v| v + off)));
    let b = bake(a);
    check_invariants(&b);
    assert_eq!(b.meta.stats.components, 2);
    // no patch spans both components
    for p in 0..b.meta.patches.len() as u32 {
        let xs: Vec<f32> = b
            .vertices
            .iter()
            .filter(|v| v.patch == p)
            .map(|v| v.position[0])
            .collect();
        let lo = xs.iter().cloned().fold(f32::MAX, f32::min);
        let hi = xs.iter().cloned().fold(f32::MIN, f32::max);
        assert!(hi < 50.0 || lo > 50.0, "patch {p} spans both");
    }
}

#[test]
fn far_from_origin_keeps_precision() {
    // the same small tube at the origin and at z = 1100 mm must bake to the same UV stretch
    // and patch count: differences are taken before narrowing to f32
    // 26 segments: no two triangle normals sit exactly at the 60° inclusion limit, where
    // the last bit of rounding may legitimately decide either way
    let tube = |o: DVec3| {
        let mut m = grid(26, |u, v| {
            let th = u * std::f64::consts::TAU;
            o + DVec3::new(10.0 * th.cos(), 10.0 * th.sin(), v * 60.0)
        });
        m.weld(1e-6);
        m
    };
    let near = bake(tube(DVec3::ZERO));
    let far = bake(tube(DVec3::new(30.0, -150.0, 1100.0)));
    check_invariants(&far);
    assert_eq!(near.meta.stats.patches, far.meta.stats.patches);
    assert!((near.meta.stats.mean_uv_stretch - far.meta.stats.mean_uv_stretch).abs() < 1e-9);
    let d: f32 = near
        .vertices
        .iter()
        .zip(&far.vertices)
        .map(|(a, b)| (a.uv0[0] - b.uv0[0]).abs().max((a.uv0[1] - b.uv0[1]).abs()))
        .fold(0.0, f32::max);
    assert!(d < 1e-5, "uv differs by {d} far from the origin");
}

#[test]
fn tube_parallel_to_the_slicing_planes() {
    // along x: every z-plane cuts it lengthwise; marching still finds the axis
    let mut m = grid(32, |u, v| {
        let th = v * std::f64::consts::TAU;
        DVec3::new(u * 200.0, 10.0 * th.cos(), 10.0 * th.sin())
    });
    m.weld(1e-6); // close the seam of the rolled-up grid
    let b = bake(m);
    check_invariants(&b);
    let line = &b.meta.centerline;
    assert!(line.length_mm() > 180.0, "{}", line.length_mm());
    assert!(line.points.iter().all(|p| p.y.hypot(p.z) < 1.0));
}

#[test]
fn bodyparts3d_stomach_is_turned_inside_out_and_bakes() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/bodyparts3d/FMA7148_Stomach.off");
    if !path.exists() {
        eprintln!(
            "skipped: {} is absent (the shared data folder is not beside the repository)",
            path.display()
        );
        return;
    }
    let mut s = Scene::for_mesh(&path);
    s.file.textures.size = 16;
    let b = scene::bake(&s, &Silent).unwrap();
    check_invariants(&b);
    let st = &b.meta.stats;
    assert_eq!((st.boundary_edges, st.nonmanifold_edges), (0, 0));
    // its long edges (up to 26 mm) split to 2 mm at most (issue 21 §8), and every triangle
    // of the file's flipped before that
    assert_eq!(st.triangles, 9384 + st.smoothed_triangles_added);
    assert!(
        st.smoothed_triangles_added > 9384,
        "{}",
        st.smoothed_triangles_added
    );
    let longest = b
        .triangles
        .iter()
        .flat_map(|t| (0..3).map(move |e| (t[e] as usize, t[(e + 1) % 3] as usize)))
        .map(|(a, c)| {
            Vec3::from(b.vertices[a].position).distance(Vec3::from(b.vertices[c].position))
        })
        .fold(0.0f32, f32::max);
    assert!(longest <= 2.0 + 1e-3, "longest edge {longest} mm");
    assert_eq!(
        st.flipped_triangles, 9384,
        "outward-wound closed mesh: every triangle flips"
    );
    assert!(
        st.centerline_inside_fraction > 0.9,
        "{}",
        st.centerline_inside_fraction
    );
}

#[test]
fn gastric_folds_on_the_bodyparts3d_stomach_rise_into_the_lumen_and_flatten_when_distended() {
    use endobridge::config::Effect;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/bodyparts3d/FMA7148_Stomach.off");
    if !path.exists() {
        eprintln!("skipped: {} is absent", path.display());
        return;
    }
    let with = |distension: f64| {
        let mut s = Scene::for_mesh(&path);
        s.file.textures.size = 16;
        s.file.effects.enabled.push(Effect::Rugae);
        s.file.rugae.distension = distension;
        scene::bake(&s, &Silent).unwrap()
    };
    let mut plain = Scene::for_mesh(&path);
    plain.file.textures.size = 16;
    let plain = scene::bake(&plain, &Silent).unwrap();
    let folded = with(0.0);
    check_invariants(&folded);
    let st = &folded.meta.stats;
    assert!(
        (2.0..=3.0 + 1e-9).contains(&st.rugae_max_mm),
        "{}",
        st.rugae_max_mm
    );
    // every vertex moved into the lumen (its signed distance to the unfolded wall, positive
    // inside) or stayed, none outward; the valleys, the lesser curvature and the ends stay.
    // (Once folded, the crests are rounded (issue 21 §8), the folds' feet with them: those
    // new vertices lie on the round wall the normals imply, up to 0.16 mm outside the
    // unfolded wall's flat triangles, its chords; 0.25 mm is far less than a fold)
    let wall = endobridge::contact::Wall::from_baked(&plain).unwrap();
    let moved: Vec<f64> = folded
        .vertices
        .iter()
        .map(|v| {
            let p = glam::Vec3::from(v.position).as_dvec3();
            wall.nearest(p, endobridge::contact::Method::Exact, f64::MAX)
                .unwrap()
                .distance_mm
        })
        .collect();
    let outward = moved.iter().cloned().fold(0.0, f64::min);
    assert!(
        outward > -0.25,
        "a vertex {outward} mm outside the unfolded wall"
    );
    let raised = moved.iter().filter(|d| **d > 0.5).count();
    assert!(
        raised * 10 > moved.len() && raised * 10 < moved.len() * 7,
        "{raised} of {} raised",
        moved.len()
    );
    // half distended: half the height; fully: as smooth as without folds
    let half = with(0.5).meta.stats.rugae_max_mm;
    assert!((half - st.rugae_max_mm / 2.0).abs() < 1e-6, "{half}");
    let flat = with(1.0);
    assert_eq!(flat.meta.stats.rugae_max_mm, 0.0);
    assert!(
        flat.vertices
            .iter()
            .zip(&plain.vertices)
            .all(|(a, b)| a.position == b.position)
    );
    // the bake without the effect never moves a vertex (it costs nothing)
    assert_eq!(plain.meta.stats.rugae_max_mm, 0.0);
}

// ---- property tests on random meshes ----

fn random_mesh() -> impl Strategy<Value = Mesh> {
    (
        2usize..9,
        proptest::collection::vec(-1.0f64..1.0, 97),
        0usize..6,
        any::<bool>(),
    )
        .prop_map(|(n, noise, collapse, far)| {
            let o = if far {
                DVec3::new(0.0, -150.0, 1100.0)
            } else {
                DVec3::ZERO
            };
            let mut m = grid(n, |u, v| o + DVec3::new(u * 20.0, v * 20.0, 0.0));
            for (i, p) in m.positions.iter_mut().enumerate() {
                p.z += noise[i % noise.len()] * 4.0;
                p.x += noise[(i * 7) % noise.len()] * 0.5;
            }
            // collapse a few triangles to degenerate ones
            let nt = m.triangles.len();
            for k in 0..collapse.min(nt) {
                let t = &mut m.triangles[(k * 5) % nt];
                t[2] = t[1];
            }
            m
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_meshes_keep_every_invariant(m in random_mesh()) {
        let b = bake(m);
        check_invariants(&b);
    }
}

#[test]
fn no_patch_marker_never_reaches_a_vertex() {
    let b = bake(grid(6, |u, v| DVec3::new(u * 10.0, v * 10.0, 0.0)));
    assert!(b.vertices.iter().all(|v| v.patch != NO_PATCH));
}

#[test]
fn esff_export_reads_back_in_the_thesis_layout() {
    let b = scene::bake(&small_phantom(3_000), &Silent).unwrap();
    let text = scene::to_esff(&b);
    let e = endobridge::scene::io::thesis::parse_esff("out.esff", &text).unwrap();
    assert_eq!(e.mesh.positions.len(), b.vertices.len());
    assert_eq!(e.mesh.triangles, b.triangles);
    let names: Vec<&str> = e.attributes.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "nor",
            "tan",
            "uv_texture",
            "patch_col_texture",
            "is_partial_patch",
            "partial_blending",
            "bound_uv_texture1",
            "is_mucous_present"
        ]
    );
    let blend = &e.attributes[5].values;
    assert!(
        blend
            .iter()
            .zip(&b.vertices)
            .all(|(x, v)| (*x as f32 - v.blend).abs() < 1e-6)
    );
}

#[test]
fn zline_in_thesis_z_mode() {
    // §4.8 as the thesis has it: a z value; vertices below it are stomach (positive)
    let mut s = small_phantom(5_000);
    s.file.zline.mode = endobridge::scene::zline::ZlineMode::Z;
    s.file.zline.position_mm = Some(-150.0);
    let b = scene::bake(&s, &Silent).unwrap();
    check_invariants(&b);
    for v in &b.vertices {
        assert!((v.zline_mm - (-150.0 - v.position[2])).abs() < 1e-3);
    }
    // a mesh without a junction and no position: a clear error, not a silent default
    let mut s = scene_without_zline();
    s.file.effects.enabled.push(Effect::Zline);
    let e = scene::bake_mesh(
        &s,
        grid(3, |u, v| DVec3::new(u, v, 0.0)),
        Orientation::Auto,
        &Silent,
    )
    .unwrap_err();
    assert!(e.to_string().contains("position_mm"), "{e}");
}

#[test]
fn user_png_replaces_a_generated_texture() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("mine.png");
    image::RgbaImage::from_pixel(8, 4, image::Rgba([1, 2, 3, 255]))
        .save(&png)
        .unwrap();
    let mut s = small_phantom(3_000);
    s.base_dir = dir.path().to_path_buf();
    s.file.textures.normal_map = Some("mine.png".into());
    let b = scene::bake(&s, &Silent).unwrap();
    let t = b.texture("normal_map").unwrap();
    assert_eq!((t.width, t.height), (8, 4));
    assert_eq!(t.pixel(7, 3), [1, 2, 3, 255]);
    // a missing file is named
    s.file.textures.normal_map = Some("absent.png".into());
    let e = scene::bake(&s, &Silent).unwrap_err().to_string();
    assert!(e.contains("absent.png") && e.contains("normal_map"), "{e}");
}
