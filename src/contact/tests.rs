//! Distances, signs and contacts on a cylinder whose answers are known, the three methods
//! against each other, and what the §4.6 twin sees in front of, beside and behind the camera.

use super::gpu_twin::{TwinCamera, centre_2x2_sees, whole_buffer_sees};
use super::*;
use crate::scope::ScopeInput;
use crate::scope::{Endoscope, ScopeProfile};
use glam::{DAffine3, DMat3};
use proptest::prelude::*;

/// A closed cylinder of radius 10 along +Z from 0 to 200 mm, facing inward, far from the
/// origin (f32 must keep its digits by the wall's own origin).
fn cylinder(seg: usize, rings: usize) -> (Vec<DVec3>, Vec<[u32; 3]>, DVec3) {
    let offset = DVec3::new(5000.0, -3000.0, 800.0);
    let mut p = Vec::new();
    for r in 0..=rings {
        let z = 200.0 * r as f64 / rings as f64;
        for s in 0..seg {
            let a = std::f64::consts::TAU * s as f64 / seg as f64;
            p.push(offset + DVec3::new(10.0 * a.cos(), 10.0 * a.sin(), z));
        }
    }
    let mut t = Vec::new();
    let id = |r: usize, s: usize| (r * seg + s % seg) as u32;
    for r in 0..rings {
        for s in 0..seg {
            // wound so the normal points to the axis
            t.push([id(r, s), id(r + 1, s), id(r, s + 1)]);
            t.push([id(r, s + 1), id(r + 1, s), id(r + 1, s + 1)]);
        }
    }
    (p, t, offset)
}

fn wall() -> (Wall, DVec3) {
    let (p, t, o) = cylinder(128, 100);
    (Wall::new(&p, &t).unwrap(), o)
}

/// How far the flat facets are from the axis: r·cos(π/seg).
fn facet() -> f64 {
    10.0 * (std::f64::consts::PI / 128.0).cos()
}

#[test]
fn signed_distance_is_positive_inside_and_negative_past_the_wall() {
    let (w, o) = wall();
    for m in [Method::Exact, Method::MaxDistance, Method::Candidates] {
        let h = w.nearest(o + DVec3::new(7.0, 0.0, 100.0), m, 5.0).unwrap();
        assert!(
            (h.distance_mm - 3.0).abs() < 0.01,
            "{m:?}: {}",
            h.distance_mm
        );
        assert!(
            (h.normal - DVec3::new(-1.0, 0.0, 0.0)).length() < 0.03,
            "{m:?} {h:?}"
        );
        let h = w.nearest(o + DVec3::new(0.0, 11.0, 50.0), m, 5.0).unwrap();
        assert!(
            (h.distance_mm + 1.0).abs() < 0.01,
            "{m:?}: {}",
            h.distance_mm
        );
        assert!((h.normal - DVec3::new(0.0, -1.0, 0.0)).length() < 0.03);
    }
    // far from the wall: exact still answers, the bounded methods say "nothing near"
    let c = o + DVec3::new(0.0, 0.0, 100.0);
    assert!((w.nearest(c, Method::Exact, 5.0).unwrap().distance_mm - facet()).abs() < 0.02);
    assert_eq!(w.nearest(c, Method::MaxDistance, 5.0), None);
    assert_eq!(w.nearest(c, Method::Candidates, 5.0), None);
    assert_eq!(w.nearest(DVec3::NAN, Method::Exact, 5.0), None);
}

#[test]
fn an_empty_wall_is_an_error_not_a_panic() {
    assert!(matches!(Wall::new(&[], &[]), Err(WallError::Empty)));
}

proptest! {
    #[test]
    fn the_three_methods_agree_within_reach(x in -9.9f64..9.9, y in -9.9f64..9.9, z in 1.0f64..199.0) {
        static WALL: std::sync::OnceLock<(Wall, DVec3)> = std::sync::OnceLock::new();
        let (w, o) = WALL.get_or_init(wall);
        let p = *o + DVec3::new(x, y, z);
        let exact = w.nearest(p, Method::Exact, 6.0).unwrap();
        let a = w.nearest(p, Method::MaxDistance, 6.0);
        let b = w.nearest(p, Method::Candidates, 6.0);
        if exact.distance_mm.abs() < 5.9 {
            let (a, b) = (a.unwrap(), b.unwrap());
            prop_assert!((a.distance_mm - exact.distance_mm).abs() < 1e-4);
            prop_assert!((b.distance_mm - exact.distance_mm).abs() < 1e-4);
            // equidistant triangles may give different points, each at that distance
            prop_assert!(((b.point - p).length() - exact.distance_mm.abs()).abs() < 1e-3);
        } else if exact.distance_mm > 6.1 {
            prop_assert!(a.is_none() && b.is_none());
        }
    }
}

fn straight_line(o: DVec3) -> crate::scene::centerline::Centerline {
    crate::scene::centerline::resample(&[o, o + DVec3::new(0.0, 0.0, 200.0)], 2.0)
}

#[test]
fn a_scope_bent_into_the_wall_is_in_contact_with_its_deepest_probe() {
    let (w, o) = wall();
    let probe = Probe::new(w, 4.5, Method::Candidates);
    let mut scope = Endoscope::new(ScopeProfile::default(), &straight_line(o), None);
    let centred = scope.pose(&ScopeInput {
        insertion_mm: 100.0,
        ..Default::default()
    });
    let c = probe.contact(&centred);
    assert!(!c.in_contact && c.depth_mm == 0.0 && c.triangle.is_none());
    // bent 90°: the arc's tip reaches lb·(1 − cos θ)/θ = 19.1 mm sideways, past the wall
    let bent = scope.pose(&ScopeInput {
        insertion_mm: 100.0,
        bend_lr_rad: std::f64::consts::FRAC_PI_2,
        ..Default::default()
    });
    let c = probe.contact(&bent);
    assert!(c.in_contact);
    let side = (bent.tip_mm() - o).truncate().length();
    assert!(side > 10.0);
    // the tip centre is past the wall: its depth is the radius plus how far past
    assert_eq!(c.probe, 3, "{c:?} {:?}", bent.head_points);
    assert!(
        (c.depth_mm - (4.5 + side - facet())).abs() < 0.05,
        "{} vs {}",
        c.depth_mm,
        side
    );
    // the wall pushes the tip back toward the axis
    let radial = (bent.tip_mm() - o).truncate().normalize();
    assert!(c.normal_world.truncate().normalize().dot(-radial) > 0.99);
}

fn look(at: DVec3, from: DVec3, up: DVec3) -> DAffine3 {
    let z = (at - from).normalize();
    let x = up.cross(z).normalize();
    DAffine3 {
        matrix3: DMat3::from_cols(x, z.cross(x), z),
        translation: from,
    }
}

#[test]
fn the_gpu_twin_sees_in_front_and_the_2x2_read_misses_beside_and_behind() {
    let (w, o) = wall();
    let cam = TwinCamera::default();
    // 3 mm from the wall at +X (threshold 4.5 mm: a contact)
    let from = o + DVec3::new(7.0, 0.0, 100.0);
    let front = look(from + DVec3::X, from, DVec3::Z);
    let beside = look(from + DVec3::Z, from, DVec3::X);
    let behind = look(from - DVec3::X, from, DVec3::Z);
    assert!(whole_buffer_sees(&w, &cam, &front, 4.5, 32));
    assert!(centre_2x2_sees(&w, &cam, &front, 4.5));
    // beside: the wall fills the edge of the picture, not its centre
    assert!(whole_buffer_sees(&w, &cam, &beside, 4.5, 32));
    assert!(!centre_2x2_sees(&w, &cam, &beside, 4.5));
    // behind: nothing near is in the picture at all, though the contact is real
    assert!(!whole_buffer_sees(&w, &cam, &behind, 4.5, 32));
    assert!(!centre_2x2_sees(&w, &cam, &behind, 4.5));
    let probe_hit = w.nearest(from, Method::Exact, 10.0).unwrap();
    assert!(probe_hit.distance_mm < 4.5);
}
