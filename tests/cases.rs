//! The case (issue 13), from outside: lesions placed by the scene are baked where it says,
//! the contact model touches exactly the shape that is drawn (a polyp at its apex and along
//! its rim, with the probe's centre on either side of the wall), the regions come from the
//! anatomy and give the force its stiffness, and the hard placements (on the Z-line, across
//! patch borders) bake clean.

use endobridge::config::{Effect, Scene};
use endobridge::contact::{Method, Probe, Wall};
use endobridge::scene::lesions::{Lesion, LesionKind};
use endobridge::scene::mesh::Mesh;
use endobridge::scene::regions::Region;
use endobridge::scene::topology::Orientation;
use endobridge::scene::{self, BakedScene, Silent};
use glam::DVec3;

/// A straight tube of radius `r` along +Z, inward-facing.
fn tube(r: f64, len: f64, rings: usize, seg: usize) -> Mesh {
    Mesh::straight_tube(r, len, rings, seg)
}

fn lesion(kind: LesionKind, at_mm: f64, angle_deg: f64, size_mm: f64) -> Lesion {
    Lesion {
        kind,
        at_mm,
        angle_deg,
        size_mm,
        height_mm: None,
    }
}

fn bake_tube(lesions: Vec<Lesion>) -> BakedScene {
    let mut s = Scene::builtin();
    s.file.phantom = None;
    s.file.effects.enabled.retain(|e| *e != Effect::Zline);
    s.file.textures.size = 16;
    s.file.lesions = lesions;
    s.name = "tube".into();
    // 200 mm long, 2.5 mm rings, 48 around: triangles of about 2 mm, coarser than the polyp
    scene::bake_mesh(&s, tube(15.0, 200.0, 80, 48), Orientation::Keep, &Silent).expect("bakes")
}

/// The contact of one probe sphere (radius 4.5 mm) at `p`, every method: a pose whose every
/// head probe is at `p`, through `Probe::contact` as the haptic path calls it.
fn touch(wall: &std::sync::Arc<Wall>, p: DVec3) -> Vec<(f64, DVec3)> {
    let line =
        endobridge::scene::centerline::resample(&[DVec3::ZERO, DVec3::new(0.0, 0.0, 200.0)], 1.0);
    let mut scope = endobridge::scope::Endoscope::new(Default::default(), &line, None);
    let mut pose = scope.pose(&Default::default());
    pose.head_points = [p; endobridge::scope::HEAD_PROBES.len()];
    // the base on the axis, level with the point: the chain from it to the probe tells a
    // probe past the wall from one far inside the lumen
    pose.world_from_base.translation = DVec3::new(0.0, 0.0, p.z);
    [Method::Exact, Method::MaxDistance, Method::Candidates]
        .into_iter()
        .map(|m| {
            let c = Probe::new(wall.clone(), 4.5, m).contact(&pose);
            (c.depth_mm, c.normal_world)
        })
        .collect()
}

/// Along a path, the depth never jumps and the push never turns abruptly, for every method;
/// returns the depths of the first.
fn smooth_along(
    wall: &std::sync::Arc<Wall>,
    path: &[DVec3],
    max_jump_mm: f64,
    max_turn_deg: f64,
) -> Vec<f64> {
    let mut prev: Option<Vec<(f64, DVec3)>> = None;
    let mut depths = Vec::new();
    for (k, p) in path.iter().enumerate() {
        let now = touch(wall, *p);
        if let Some(before) = &prev {
            for (m, (a, b)) in before.iter().zip(&now).enumerate() {
                assert!(
                    (a.0 - b.0).abs() <= max_jump_mm,
                    "method {m}: the depth jumps {:.3} → {:.3} mm at step {k} ({p})",
                    a.0,
                    b.0
                );
                if a.0 > 0.05 && b.0 > 0.05 {
                    let turn = a.1.angle_between(b.1).to_degrees();
                    assert!(
                        turn < max_turn_deg,
                        "method {m}: the push turns {turn:.1}° at step {k} ({p})"
                    );
                }
            }
        }
        depths.push(now[0].0);
        prev = Some(now);
    }
    depths
}

#[test]
fn a_polyp_is_baked_where_the_scene_puts_it_and_the_force_follows_its_shape() {
    let b = bake_tube(vec![lesion(LesionKind::Polyp, 100.0, 0.0, 12.0)]);
    let st = &b.meta.stats;
    assert_eq!(st.nonfinite_values, 0);
    assert_eq!(st.lesions, 1);
    assert!(st.lesion_triangles_added > 100, "{st:?}");
    assert!((st.lesion_relief_mm - 7.2).abs() < 0.3, "{st:?}");
    let l = b.meta.lesions[0];
    // on the wall, half-way along the tube, rising toward the axis
    let c = l.centre();
    assert!((c.truncate().length() - 15.0).abs() < 0.3, "{c}");
    assert!((c.z - 100.0).abs() < 2.0, "{c}");
    assert!(l.axis().dot(-c.truncate().extend(0.0).normalize()) > 0.97);
    let wall = std::sync::Arc::new(Wall::from_baked(&b).unwrap());
    let axis = l.axis();
    let along = DVec3::Z;

    // over the apex, 1 mm into it: the depth rises from 0 over the rim to 1 mm at the apex
    // and falls again, continuously, the push turning smoothly over the dome
    let over: Vec<DVec3> = (-300..=300)
        .map(|k| l.apex() + axis * 3.5 + along * (k as f64 * 0.05))
        .collect();
    let d = smooth_along(&wall, &over, 0.08, 12.0);
    let top = d.iter().cloned().fold(0.0, f64::max);
    assert!(
        (top - 1.0).abs() < 0.15,
        "deepest over the apex {top:.3} mm"
    );
    assert!(
        d[0] == 0.0 && d[d.len() - 1] == 0.0,
        "no touch beyond the polyp"
    );
    // a scope only touches the polyp where the wall has it: the straight tube, 11.5 mm from
    // the axis, is 3.5 mm from a 4.5 mm probe centred 7.2 + 3.5 mm above the wall
    let touching = d.iter().filter(|x| **x > 0.0).count() as f64 * 0.05;
    assert!(
        (2.0..12.0).contains(&touching),
        "touching over {touching:.1} mm"
    );

    // pressed through the apex (the probe's centre past the wall): deeper, still continuous,
    // and pushed back out (the face normals alone gave the wrong side at the dome's vertices);
    // under a dome's tip the shortest way out turns fast (its radius of curvature is under
    // 2 mm), so only the depth is held to be smooth
    let through: Vec<DVec3> = (-60..=60)
        .map(|k| l.apex() - axis * 1.0 + along * (k as f64 * 0.05))
        .collect();
    let d = smooth_along(&wall, &through, 0.08, 180.0);
    // within 1 mm of the apex the centre is inside the dome: deeper than the probe's radius
    assert!(d[40..=80].iter().all(|x| *x > 4.5), "{:?}", &d[40..=80]);

    // along the rim, where the dome meets the wall (a concave crease), round it
    let (e1, e2) = (along, axis.cross(along));
    let rim: Vec<DVec3> = (0..=720)
        .map(|k| {
            let a = (k as f64 * 0.5).to_radians();
            l.centre() + axis * 4.0 + (e1 * a.cos() + e2 * a.sin()) * (0.8 * l.radius_mm + 3.0)
        })
        .collect();
    let d = smooth_along(&wall, &rim, 0.08, 12.0);
    assert!(d.iter().all(|x| *x > 0.0), "the rim is touched all round");
}

#[test]
fn an_ulcer_sinks_and_flat_lesions_change_no_geometry() {
    let plain = bake_tube(vec![]);
    let flat = bake_tube(vec![
        lesion(LesionKind::Erosion, 60.0, 0.0, 10.0),
        lesion(LesionKind::Erythema, 100.0, 90.0, 16.0),
        lesion(LesionKind::Bleeding, 140.0, 180.0, 6.0),
    ]);
    // no relief, no refinement: the same wall, the footprints a region of their own
    assert_eq!(flat.meta.stats.lesion_triangles_added, 0);
    assert_eq!(flat.triangles.len(), plain.triangles.len());
    let pos = |b: &BakedScene| -> Vec<[f32; 3]> { b.vertices.iter().map(|v| v.position).collect() };
    assert_eq!(pos(&flat), pos(&plain));
    let lesion_area: usize = flat
        .triangle_region
        .iter()
        .filter(|r| **r == Region::Lesion as u8)
        .count();
    assert!(lesion_area > 50, "{lesion_area}");
    assert!(
        plain
            .triangle_region
            .iter()
            .all(|r| *r == Region::Stomach as u8)
    );
    // an ulcer: a crater 1.2 mm deep
    let mut u = lesion(LesionKind::Ulcer, 100.0, 0.0, 14.0);
    u.height_mm = Some(1.2);
    let b = bake_tube(vec![u]);
    let l = b.meta.lesions[0];
    let deepest = b
        .vertices
        .iter()
        .map(|v| glam::Vec3::from(v.position).as_dvec3())
        .filter(|p| l.covers(*p - l.axis() * l.relief_mm))
        .map(|p| (p - l.centre()).dot(l.axis()))
        .fold(0.0, f64::min);
    assert!(
        (deepest + 1.2).abs() < 0.1,
        "crater floor at {deepest:.2} mm"
    );
}

fn small_phantom() -> Scene {
    let mut s = Scene::builtin();
    s.file.phantom.as_mut().unwrap().triangles = 20_000;
    s.file.textures.size = 32;
    s
}

#[test]
fn the_regions_are_the_anatomy_not_the_zline_effect() {
    let with = scene::bake(&small_phantom(), &Silent).unwrap();
    let mut s = small_phantom();
    s.file.effects.enabled.retain(|e| *e != Effect::Zline);
    let without = scene::bake(&s, &Silent).unwrap();
    assert!(without.meta.stats.zline_position_mm.is_none());
    let j = without
        .meta
        .junction_mm
        .expect("the phantom knows its junction");
    assert!((j - with.meta.junction_mm.unwrap()).abs() < 1e-9);
    assert_eq!(Some(j), with.meta.stats.zline_position_mm);
    assert_eq!(with.triangle_region, without.triangle_region);
    let count = |r: Region| {
        with.triangle_region
            .iter()
            .filter(|x| **x == r as u8)
            .count()
    };
    let (o, st) = (count(Region::Oesophagus), count(Region::Stomach));
    assert!(o > 1000 && st > 5000, "oesophagus {o}, stomach {st}");
    // the scope's "in the stomach" follows the anatomy too (service::haptic::haptic_path)
    let cfg = endobridge::service::config::DaemonConfig::parse(
        "d.toml",
        "[rig]\ntransport = \"serial\"\ndevice = \"/dev/null\"\n",
        std::path::Path::new("."),
    )
    .unwrap();
    let cal = endobridge::rig::calibration::Calibration::example();
    let mut h = endobridge::service::haptic::haptic_path(&cfg, &without, cal).unwrap();
    let input = |mm: f64| endobridge::rig::calibration::ScopeInput {
        insertion_mm: mm,
        ..Default::default()
    };
    assert!(!h.scope.pose(&input(j - 5.0)).in_stomach);
    assert!(h.scope.pose(&input(j + 5.0)).in_stomach);
}

#[test]
fn lesions_on_the_zline_and_across_patch_borders_bake_clean() {
    let base = scene::bake(&small_phantom(), &Silent).unwrap();
    let j = base.meta.junction_mm.unwrap();
    let mut s = small_phantom();
    let mut ulcer = lesion(LesionKind::Ulcer, j, 45.0, 14.0);
    ulcer.height_mm = Some(1.5);
    s.file.lesions = vec![
        ulcer,
        lesion(LesionKind::Polyp, j + 120.0, 200.0, 12.0),
        lesion(LesionKind::Erythema, j - 20.0, 300.0, 20.0),
    ];
    let b = scene::bake(&s, &Silent).unwrap();
    let st = &b.meta.stats;
    assert_eq!(st.nonfinite_values, 0, "{st:?}");
    assert_eq!(st.lesions, 3);
    // the ulcer straddles the junction: its footprint has Z-line coordinates on both sides,
    // and it spans more than one patch
    let l = b.meta.lesions[0];
    let mut zmin = f32::MAX;
    let mut zmax = f32::MIN;
    let mut patches = std::collections::BTreeSet::new();
    for (t, tri) in b.triangles.iter().enumerate() {
        let c = tri
            .iter()
            .map(|&v| glam::Vec3::from(b.vertices[v as usize].position).as_dvec3())
            .sum::<DVec3>()
            / 3.0;
        if endobridge::scene::lesions::lesion_of(&b.meta.lesions[..1], c).is_some() {
            assert_eq!(b.triangle_region[t], Region::Lesion as u8);
            patches.insert(b.triangle_patch[t]);
            for &v in tri {
                zmin = zmin.min(b.vertices[v as usize].zline_mm);
                zmax = zmax.max(b.vertices[v as usize].zline_mm);
            }
        }
    }
    assert!(
        zmin < 0.0 && zmax > 0.0,
        "Z-line coordinates {zmin}..{zmax}"
    );
    assert!(patches.len() >= 2, "{patches:?}");
    assert!(l.relief_mm < 0.0);
    // every vertex normal and tangent is a unit vector
    for v in &b.vertices {
        let n = glam::Vec3::from(v.normal).length();
        assert!((n - 1.0).abs() < 1e-3, "{n}");
    }
}

#[test]
fn a_lesion_the_scene_gets_wrong_is_an_error_that_names_it() {
    // each scene file's mistake, and what its error must name
    for (text, says) in [
        (
            "[[lesions]]\nkind = \"tumour\"\nat_mm = 10.0\nsize_mm = 5.0\n",
            &["case.toml", "tumour"][..],
        ),
        (
            "[[lesions]]\nkind = \"polyp\"\nat_mm = 10.0\nsize_mm = 80.0\n",
            &["#1 (polyp): size_mm = 80"],
        ),
        (
            "[stiffness]\nlesion_n_per_mm = 9.0\n",
            &["[stiffness] lesion_n_per_mm = 9"],
        ),
        ("[patient]\ndown = [0.0, 0.0, 0.0]\n", &["[patient] down"]),
    ] {
        let e = Scene::parse("case.toml", text, std::path::Path::new("."))
            .unwrap_err()
            .to_string();
        assert!(says.iter().all(|w| e.contains(w)), "{text:?}: {e}");
    }
    // placed past the line's end: the bake says so, and nothing is written
    let mut s = small_phantom();
    s.file.lesions = vec![lesion(LesionKind::Polyp, 5000.0, 0.0, 10.0)];
    let e = scene::bake(&s, &Silent).unwrap_err().to_string();
    assert!(e.contains("past the centre line's end"), "{e}");
    // the shipped case parses and bakes
    let case = Scene::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/lesions.toml"),
    )
    .unwrap();
    assert_eq!(case.file.lesions.len(), 5);
}

#[test]
fn the_stiffness_of_the_region_touched_pushes_back() {
    // the lesions case's stiffness: a stiffer polyp than the wall round it
    let case = Scene::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/lesions.toml"),
    )
    .unwrap();
    let k = case.file.stiffness.resolve(0.6);
    assert_eq!(k, [0.4, 0.6, 1.2]);
    let b = bake_tube(vec![lesion(LesionKind::Polyp, 100.0, 0.0, 12.0)]);
    let wall = Wall::from_baked(&b).unwrap();
    let probe = Probe::new(wall, 4.5, Method::Candidates);
    let scope = endobridge::scope::Endoscope::new(
        Default::default(),
        &b.meta.centerline,
        b.meta.junction_mm,
    );
    let mut h = endobridge::service::haptic::HapticPath::new(
        endobridge::rig::calibration::Calibration::example(),
        Default::default(),
        scope,
        probe,
        endobridge::contact::ForceParams {
            damping_n_s_per_mm: 0.0,
            ..Default::default()
        },
    )
    .with_regions(b.triangle_region.clone(), [0.4, 0.6, 1.2]);
    // a touch of the plain wall and one of the polyp, each held past the ramp
    let l = b.meta.lesions[0];
    let mut found = std::collections::BTreeMap::new();
    for tri in 0..b.triangles.len() as u32 {
        if let Some(r) = h.region_of(tri) {
            found.entry(r).or_insert(tri);
        }
    }
    assert!(found.contains_key(&Region::Lesion) && found.contains_key(&Region::Stomach));
    // the force law the path applies, region by region, on the probe's contacts
    let template = h.scope.pose(&Default::default());
    let pose_at = |p: DVec3| {
        let mut pose = template;
        for q in pose.head_points.iter_mut() {
            *q = p;
        }
        pose.world_from_base.translation = DVec3::new(0.0, 0.0, p.z);
        pose
    };
    for (p, want_k) in [
        (l.apex() + l.axis() * 3.5, 1.2),
        (DVec3::new(0.0, -11.5, 60.0), 0.6),
    ] {
        let c = h.probe.contact(&pose_at(p));
        assert!(c.in_contact, "{p}");
        let region = c.triangle.and_then(|t| h.region_of(t)).unwrap();
        let k = [0.4, 0.6, 1.2][region as usize];
        assert_eq!(k, want_k, "{region:?} at {p}");
        h.force.reset();
        h.force.force_n_with(0, c.depth_mm, k, true);
        let f = h.force.force_n_with(600_000, c.depth_mm, k, true);
        assert!(
            (f - k * c.depth_mm).abs() < 1e-9,
            "{f} vs {k} × {}",
            c.depth_mm
        );
    }
}

fn case_phantom(extra: &str) -> BakedScene {
    let text = format!(
        "seed = 2015\n[phantom]\ntriangles = 20000\n[textures]\nsize = 64\n{extra}\n[effects]\nenabled = [\"lapped-blending\", \"normal-map\", \"gloss\", \"zline\"]\n"
    );
    let s = Scene::parse("case.toml", &text, std::path::Path::new(".")).unwrap();
    scene::bake(&s, &Silent).unwrap()
}

fn daemon_path(b: &BakedScene) -> endobridge::service::haptic::HapticPath {
    let cfg = endobridge::service::config::DaemonConfig::parse(
        "d.toml",
        "[rig]\ntransport = \"serial\"\ndevice = \"/dev/null\"\n",
        std::path::Path::new("."),
    )
    .unwrap();
    endobridge::service::haptic::haptic_path(
        &cfg,
        b,
        endobridge::rig::calibration::Calibration::example(),
    )
    .unwrap()
}

#[test]
fn the_air_button_widens_the_stomach_the_scope_touches_as_the_picture_draws_it() {
    use endobridge::case::{Deform, Shape};
    let b = case_phantom("[insufflation]\nstart = 0.0\nair_per_s = 0.5\nleak_per_s = 0.0\n");
    assert!(b.meta.case.deforms());
    let mut h = daemon_path(&b);
    let j = b.meta.junction_mm.unwrap();
    // the rest of the haptic path as the daemon runs it: air held for 2.5 s at 1 kHz
    let sample = |buttons: u16| endobridge_protocol::RigSample {
        insertion_counts: 30_000, // 300 mm: in the stomach
        buttons,
        ..Default::default()
    };
    let mut t = 1_000_000u64;
    let mut fp = None;
    for k in 0..2500u16 {
        t += 1000;
        fp = Some(
            h.sample(k, t, &sample(endobridge_protocol::buttons::AIR), true)
                .1,
        );
    }
    let fp = fp.unwrap();
    assert!((fp.case.distension - 1.0).abs() < 1e-9, "{:?}", fp.case);
    let shape = fp.shape;
    assert!((shape.widen - 0.3).abs() < 1e-9);
    assert!(
        (shape.flatten - 0.8).abs() < 1e-9,
        "the folds flatten: {shape:?}"
    );
    // the picture's wall: every vertex moved as the vertex shader moves it (its twin), the
    // phantom's folds flattened by 80%
    let d = Deform::new(&b.meta.centerline).unwrap();
    let positions: Vec<[f32; 3]> = b.vertices.iter().map(|v| v.position).collect();
    assert_eq!(b.vertex_fold_mm.len(), positions.len());
    let folds = d.relative_folds(&positions, &b.vertex_fold_mm);
    let moved: Vec<DVec3> = b
        .vertices
        .iter()
        .zip(&folds)
        .map(|(v, g)| {
            let p = glam::Vec3::from(v.position).as_dvec3();
            d.from_rest_folded(p, &shape, *g as f64)
        })
        .collect();
    // a fold's crest moves out by its flattened height more than the valley beside it
    let (crest, _) = b
        .vertex_fold_mm
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    let crest_mm = b.vertex_fold_mm[crest] as f64;
    assert!(
        crest_mm > 2.0,
        "the phantom's folds are {crest_mm:.1} mm high"
    );
    let p = glam::Vec3::from(positions[crest]).as_dvec3();
    let (c, arc) = d.project(p);
    let out = (moved[crest] - c).length() - (p - c).length() * shape.scale(arc);
    assert!(
        (out - 0.8 * crest_mm * shape.scale(arc)).abs() < 1e-3,
        "the crest moved out {out:.2} mm beyond the widening"
    );
    let drawn = Wall::new(&moved, &b.triangles).unwrap();
    // probes through the stomach and the oesophagus, near the wall: the mapped contact model
    // measures the distance the drawn wall has, within a small part of the widening
    let rest = Wall::from_baked(&b).unwrap();
    let probe = Probe::new(rest, 4.5, Method::Exact);
    let mut compared = 0;
    let mut errors = Vec::new();
    for s in (30..(b.meta.centerline.length_mm() as i64 - 30)).step_by(20) {
        let s = s as f64;
        let c = b.meta.centerline.point_at(s);
        let t = b.meta.centerline.tangent_at(s);
        let e = t.any_orthonormal_vector();
        // 3 mm short of the moved wall along one direction: where a probe of 4.5 mm touches
        let Some((dist, _)) = drawn.cast(c, e, 500.0) else {
            continue;
        };
        let p = c + e * (dist - 3.0).max(0.5 * dist);
        let want = drawn.nearest(p, Method::Exact, 1e9).unwrap().distance_mm;
        let template = h.scope.pose(&Default::default());
        let mut pose = template;
        pose.head_points = [p; endobridge::scope::HEAD_PROBES.len()];
        pose.world_from_base.translation = c;
        let got = probe
            .contact_mapped(
                &pose,
                &endobridge::case::Moved {
                    deform: &d,
                    shape,
                    folds: &folds,
                },
            )
            .tip_distance_mm
            .unwrap();
        errors.push(((got - want).abs(), s));
        compared += 1;
        // and the oesophagus stays as it was
        if s < j - 10.0 {
            assert!((shape.scale(s) - 1.0).abs() < 1e-12);
        }
    }
    assert!(compared >= 20, "{compared}");
    // the contact model's distance against the drawn wall's (widened, its folds flattened):
    // within 0.15 mm for nine probes in ten, within 1 mm everywhere (the most: where the centre line bends sharply, at the
    // lesser curvature, the wall scaled about different line points crowds itself)
    errors.sort_by(|a, b| a.0.total_cmp(&b.0));
    let p90 = errors[errors.len() * 9 / 10].0;
    let worst = errors[errors.len() - 1];
    assert!(p90 < 0.15, "90% of probes within {p90:.3} mm: {errors:?}");
    assert!(worst.0 < 1.0, "{:.3} mm at {:.0} mm", worst.0, worst.1);
    // suction takes it back to rest, and the contact there is the rest wall's
    for k in 0..5000u16 {
        t += 1000;
        h.sample(k, t, &sample(endobridge_protocol::buttons::SUCTION), true);
    }
    assert_eq!(h.last.unwrap().case.distension, 0.0);
    assert!(h.last.unwrap().shape.at_rest());
    let _ = Shape::REST;
}

#[test]
fn a_scene_without_a_case_moves_nothing_and_records_no_case() {
    let b = case_phantom("");
    assert!(!b.meta.case.deforms());
    assert_eq!(b.meta.case, endobridge::case::CaseParams::default());
    let mut h = daemon_path(&b);
    let (_, fp) = h.sample(
        1,
        1000,
        &endobridge_protocol::RigSample {
            insertion_counts: 30_000,
            buttons: 7,
            ..Default::default()
        },
        true,
    );
    // every button pressed: nothing simulated, nothing moves
    assert!(fp.shape.at_rest());
    assert_eq!((fp.case.distension, fp.case.soil), (0.0, 0.0));
}

#[test]
fn a_session_that_presses_the_buttons_replays_to_the_same_case_and_its_recording_says_so() {
    use endobridge::service::replay;
    let b = case_phantom(
        "[insufflation]\nstart = 0.2\n[lens]\n[peristalsis]\nperiod_s = 10.0\ntravel_s = 6.0\n",
    );
    let scenario = endobridge_sim::builtin("buttons").unwrap();
    let chunks = scenario.chunks(usize::MAX);
    let link = endobridge::rig::link::LinkConfig {
        stale_after_us: 2_000_000,
        ..Default::default()
    };
    // the daemon's haptic path over the stream, the case's state after every sample kept
    let run = || {
        let mut h = daemon_path(&b);
        let mut states = Vec::new();
        let r = replay::replay(
            &chunks,
            link.clone(),
            &mut |ctx| {
                let a = h.answer(&ctx);
                if a.is_some() {
                    states.push(h.last.unwrap().case);
                }
                a
            },
            false,
        );
        (r.contacts, states)
    };
    let (contacts, states) = run();
    assert_eq!(states.len(), scenario.sample_count());
    // the same samples, the same case and the same contacts
    let (again, states_again) = run();
    assert_eq!(
        replay::contact_digest(&contacts),
        replay::contact_digest(&again)
    );
    assert_eq!(states, states_again);
    let at = |t: f64| states[(t * 1000.0) as usize];
    // the leak alone for 4.5 s, then air from 4.5 s: 0.2 − 0.004 × 4.5 + (0.12 − 0.004) × 5.9
    let want = 0.2 - 0.004 * 4.5 + 0.116 * 5.9;
    assert!((at(10.4).distension - want).abs() < 0.002, "{:?}", at(10.4));
    // the touch at 12 s smeared the lens, the water from 13 s washed it
    assert!(at(12.9).soil > 0.3, "{:?}", at(12.9));
    assert_eq!(at(15.5).soil, 0.0);
    // suction from 16 s to 22 s emptied the stomach; every button flickering keeps it there
    assert_eq!(at(22.0).distension, 0.0);
    assert!(
        states
            .iter()
            .all(|s| (0.0..=1.0).contains(&s.distension) && s.soil.is_finite())
    );
    assert!(states[22_500..24_000].iter().any(|s| s.buttons == 7));
    // force stays inside its limit the whole way, the wall moving under the scope
    assert!(contacts.iter().all(|c| c.force_mn <= 3000));

    // the recording: /case/state, ten times a second and at every change of the buttons
    let path = std::env::temp_dir().join(format!("endobridge-case-{}.mcap", std::process::id()));
    let rec = endobridge::session::Recorder::start(
        &path,
        &endobridge::session::SessionInfo {
            calibration_toml: String::new(),
            scene_hash: "test".into(),
        },
        1 << 16,
    )
    .unwrap();
    for s in states.iter().step_by(100) {
        rec.handle.record(endobridge::session::Event::Case {
            host_us: s.device_us,
            state: *s,
        });
    }
    let report = rec.finish();
    assert_eq!(report.dropped, 0);
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let mut read = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/case/state" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            read.push((
                m.publish_time / 1000,
                v["distension"].as_f64().unwrap(),
                v["buttons"].as_u64().unwrap(),
            ));
        }
    }
    assert_eq!(read.len(), states.len().div_ceil(100));
    for (r, s) in read.iter().zip(states.iter().step_by(100)) {
        assert_eq!(r.0, s.device_us);
        assert!((r.1 - s.distension).abs() < 1e-6);
        assert_eq!(r.2, s.buttons as u64);
    }
}

#[test]
fn peristalsis_at_the_pylorus_squeezes_the_scope_smoothly_and_never_past_the_limits() {
    // by default the wave runs down the antrum and ends just before the pylorus
    let b = case_phantom("[peristalsis]\n");
    let pylorus = b.meta.pylorus_mm.expect("the phantom knows its pylorus");
    let p = b.meta.case.peristalsis.unwrap();
    assert!((p.to_mm.unwrap() - (pylorus - 5.0)).abs() < 1e-9, "{p:?}");
    assert!(
        (p.from_mm.unwrap() - (pylorus - 90.0)).abs() < 1e-9,
        "{p:?}"
    );
    // here one that runs through the pylorus, with the scope's tip in it, for two waves
    let b = case_phantom(&format!(
        "[peristalsis]\nperiod_s = 8.0\ntravel_s = 6.0\ndepth = 0.6\nfrom_mm = {}\nto_mm = {}\n",
        pylorus - 60.0,
        pylorus + 10.0
    ));
    let mut h = daemon_path(&b);
    let ins = (pylorus * 100.0) as i32;
    let mut depths = Vec::new();
    let mut t = 0u64;
    for k in 0..16_000u32 {
        t += 1000;
        let (c, fp) = h.sample(
            k as u16,
            t,
            &endobridge_protocol::RigSample {
                insertion_counts: ins,
                ..Default::default()
            },
            true,
        );
        assert!(fp.contact.depth_mm.is_finite() && c.force_mn <= 3000);
        depths.push(fp.contact.depth_mm);
    }
    // the ring closes on the scope: deeper than at rest by most of a millimetre
    let deepest = depths.iter().cloned().fold(0.0, f64::max);
    let rest = depths[50];
    assert!(
        deepest > rest + 0.5,
        "the ring squeezes the scope: {rest:.2} mm at rest, {deepest:.2} mm at most"
    );
    // continuously: from one sample to the next by a fraction of a millimetre
    let jump = depths
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max);
    assert!(jump < 0.2, "the depth jumps {jump:.3} mm in 1 ms");
    // the second wave as the first
    let (a, b2) = (&depths[..8000], &depths[8000..]);
    let (ma, mb) = (
        a.iter().cloned().fold(0.0, f64::max),
        b2.iter().cloned().fold(0.0, f64::max),
    );
    assert!((ma - mb).abs() < 0.05, "{ma} {mb}");
}

#[test]
fn the_lake_lies_at_the_lowest_point_and_under_it_the_view_is_the_fluid_s() {
    use endobridge::render::{RenderError, RenderOptions, Renderer};
    let b = case_phantom("[lake]\nlevel_mm = 15.0\n[patient]\ndown = [-1.0, 0.0, 0.0]\n");
    let bottom = glam::DVec3::from_array(b.meta.lake_bottom.expect("a lake has a bottom"));
    // the lowest point of the stomach along gravity (−x): no stomach vertex lies lower
    let lowest = b
        .triangles
        .iter()
        .zip(&b.triangle_region)
        .filter(|(_, r)| **r != Region::Oesophagus as u8)
        .flat_map(|(t, _)| t.iter())
        .map(|&v| -b.vertices[v as usize].position[0] as f64)
        .fold(f64::MIN, f64::max);
    assert!(
        (-bottom.x - lowest).abs() < 1e-3,
        "{bottom} against {lowest}"
    );
    let j = b.meta.junction_mm.unwrap();
    let line = &b.meta.centerline;
    let arc = line.arc_of(&[bottom], line.points[0])[0];
    assert!(
        arc > j,
        "the lake is in the stomach: {arc:.0} mm (junction {j:.0})"
    );
    // the haptic path knows when the tip is in it
    let h = daemon_path(&b);
    assert_eq!(h.case.state.lake_mm, 15.0);
    assert!(
        h.case
            .under_surface_mm(bottom + glam::DVec3::X * 5.0)
            .unwrap()
            > 9.9
    );
    // a camera 5 mm under the surface, looking along the surface, and the same camera with
    // the lake drained: the fluid's view is blurred and tinted yellow-green
    let eye = bottom + glam::DVec3::X * 10.0;
    // level: along the surface, toward the centre line (the wall beyond, under the fluid)
    let towards = line.point_at(arc) - eye;
    let z = (towards - glam::DVec3::X * towards.x).normalize();
    let x = z.cross(glam::DVec3::X).normalize();
    let y = z.cross(x);
    let cam = glam::DAffine3::from_mat3_translation(glam::DMat3::from_cols(x, y, z), eye);
    let mut r = match Renderer::new(&b, RenderOptions::sized(160, 128)) {
        Ok(r) => r,
        Err(RenderError::NoAdapter(e)) if std::env::var_os("ENDOBRIDGE_REQUIRE_GPU").is_none() => {
            eprintln!("no GPU adapter ({e}): the lake's render skipped");
            return;
        }
        Err(e) => panic!("{e}"),
    };
    assert!(r.under_the_lake(eye));
    // the lake stands in the stomach: a lens in the oesophagus below the surface's plane (the
    // patient on the left side puts part of it lower than the lake's level) is not under it
    // (issue 21: the moving case's view down the oesophagus was drawn through the fluid)
    let low = (0..j as usize)
        .map(|s| line.point_at(s as f64))
        .find(|p| (*p - bottom).dot(glam::DVec3::X) < 15.0 - 1.0)
        .expect("the phantom's oesophagus dips below the lake's level, on the left side");
    assert!(!r.under_the_lake(low), "{low} in the oesophagus");
    let wet = r.render_view(&cam, None, false).unwrap().image;
    r.set_lake_level(0.0);
    assert!(!r.under_the_lake(eye));
    let dry = r.render_view(&cam, None, false).unwrap().image;
    let stats = |im: &image::RgbaImage| {
        let (mut g_over_r, mut n, mut grad, mut sum) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for y in 20..108 {
            for x in 20..140 {
                let p = im.get_pixel(x, y);
                let q = im.get_pixel(x + 1, y);
                if p[0] > 10 {
                    g_over_r += p[1] as f64 / p[0] as f64;
                    n += 1.0;
                }
                grad += (p[1] as f64 - q[1] as f64).abs();
                sum += p[1] as f64;
            }
        }
        // the tint, and the contrast from pixel to pixel relative to the brightness
        (g_over_r / n.max(1.0), grad / sum.max(1.0))
    };
    if let Ok(dir) = std::env::var("ENDOBRIDGE_TEST_PICTURES") {
        wet.save(format!("{dir}/lake_wet.png")).unwrap();
        dry.save(format!("{dir}/lake_dry.png")).unwrap();
    }
    let (tint_wet, sharp_wet) = stats(&wet);
    let (tint_dry, sharp_dry) = stats(&dry);
    assert!(
        tint_wet > tint_dry + 0.1,
        "tinted: G/R {tint_wet:.2} against {tint_dry:.2}"
    );
    assert!(
        sharp_wet < 0.8 * sharp_dry,
        "blurred: {sharp_wet:.4} against {sharp_dry:.4}"
    );
}

/// Issue 24: the case's lesions go to Foxglove with the wall, each where the bake put it.
#[test]
fn the_lesions_are_in_the_foxglove_wall_where_the_bake_put_them() {
    let b = bake_tube(vec![
        lesion(LesionKind::Polyp, 100.0, 0.0, 12.0),
        lesion(LesionKind::Erythema, 150.0, 90.0, 8.0),
    ]);
    let u = endobridge::session::foxglove::wall_of(0, &b, 20_000).unwrap();
    let ids: Vec<&str> = u.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["wall", "lesion-0", "lesion-1"]);
    for (e, l) in u.entities[1..].iter().zip(&b.meta.lesions) {
        let p = e.spheres[0]
            .pose
            .as_ref()
            .unwrap()
            .position
            .as_ref()
            .unwrap();
        let at = glam::DVec3::new(p.x, p.y, p.z) * 1000.0;
        assert!(at.distance(l.apex()) < 1e-9, "{at} against {}", l.apex());
        assert_eq!(e.texts[0].text, l.kind.name());
    }
}
