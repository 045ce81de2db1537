//! The hard cases of the kinematics: zero bend, the limits, retroflexion, many turns of
//! roll, insertion out of range, knob noise at zero, coincident control points, and frames
//! that never jump.

use super::*;
use crate::scene::centerline::resample;
use proptest::prelude::*;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// A 400 mm line that bends one way and then the other (an inflection at its middle), like
/// the oesophagus's S-curve, sampled every 2 mm.
fn s_line() -> Centerline {
    let poly: Vec<DVec3> = (0..=400)
        .map(|i| {
            let z = i as f64;
            DVec3::new(
                40.0 * (z / 400.0 * std::f64::consts::TAU).sin(),
                10.0 * (z / 200.0),
                z,
            )
        })
        .collect();
    resample(&poly, 2.0)
}

fn scope() -> Endoscope {
    Endoscope::new(ScopeProfile::default(), &s_line(), Some(300.0))
}

fn input(insertion_mm: f64, roll_rad: f64, ud_deg: f64, lr_deg: f64) -> ScopeInput {
    ScopeInput {
        insertion_mm,
        roll_rad,
        bend_ud_rad: ud_deg * DEG,
        bend_lr_rad: lr_deg * DEG,
        buttons: 0,
    }
}

fn assert_rotation(m: DMat3) {
    let e = (m.transpose() * m - DMat3::IDENTITY).to_cols_array();
    assert!(e.iter().all(|x| x.abs() < 1e-9), "not orthonormal: {m:?}");
    assert!((m.determinant() - 1.0).abs() < 1e-9);
}

#[test]
fn zero_bend_is_straight_and_exact() {
    let mut s = scope();
    let p = s.pose(&input(150.0, 0.3, 0.0, 0.0));
    let base = p.world_from_base;
    let expect = base.translation + base.matrix3.z_axis * 30.0;
    assert!((p.tip_mm() - expect).length() < 1e-12);
    assert_eq!(p.bend_rad, 0.0);
    assert!((p.view_dir() - base.matrix3.z_axis).length() < 1e-15);
    assert_rotation(p.world_from_tip.matrix3);
}

#[test]
fn the_series_meets_the_closed_form_at_the_switch() {
    // at the series switch, and where the naive closed form has lost half its digits
    for phi in [2e-4 - 1e-12, 2e-4, 2e-4 + 1e-12, 1e-3, -1e-3, 1e-8, 3.5] {
        let (a, b) = arc_coefficients(phi);
        // long-hand series, good to 1e-17 for |φ| ≤ 1e-3
        let p2 = phi * phi;
        let (sa, sb) = (
            0.5 - p2 / 24.0 + p2 * p2 / 720.0,
            1.0 - p2 / 6.0 + p2 * p2 / 120.0,
        );
        if phi.abs() <= 1e-3 {
            assert!((a - sa).abs() < 1e-15, "{phi}: {a} vs {sa}");
            assert!((b - sb).abs() < 1e-15, "{phi}: {b} vs {sb}");
        } else {
            assert!((a - (1.0 - phi.cos()) / p2).abs() < 1e-15);
            assert!((b - phi.sin() / phi).abs() < 1e-15);
        }
    }
    // the naive formula really is wrong here: the test above is not vacuous
    let naive = (1.0 - 1e-3f64.cos()) / 1e-6;
    assert!((naive - arc_coefficients(1e-3).0).abs() > 1e-12);
    assert_eq!(arc_coefficients(0.0), (0.5, 1.0));
    // tiny bends move the tip continuously from the straight pose
    let mut s = scope();
    let p0 = s.pose(&input(150.0, 0.0, 0.0, 0.0)).tip_mm();
    for e in [1e-15, 1e-12, 1e-9, 1e-6, 1e-4] {
        let p = s.pose(&input(150.0, 0.0, e / DEG, 0.0)).tip_mm();
        let moved = (p - p0).length();
        // the tip moves by lb·θ/2 sideways, to first order
        assert!(
            (moved - 15.0 * e).abs() <= 1e-9 * (1.0 + 15.0 * e),
            "θ={e}: moved {moved}"
        );
    }
}

#[test]
fn bends_at_exactly_the_limits_and_beyond_them() {
    let mut s = scope();
    for (ud, lr, want) in [
        (210.0, 0.0, 210.0),
        (-90.0, 0.0, 90.0),
        (0.0, 100.0, 100.0),
        (0.0, -100.0, 100.0),
        (250.0, 0.0, 210.0), // past the limit: clamped
        (-120.0, 0.0, 90.0),
        (0.0, 180.0, 100.0),
    ] {
        let p = s.pose(&input(150.0, 0.0, ud, lr));
        let angle = p.bend_rad / DEG;
        assert!((angle - want).abs() < 1e-9, "ud {ud} lr {lr}: bend {angle}");
        // the view turned by the bend angle from the base tangent (mod the 180° ambiguity of
        // angle_between, so compare the cosine)
        let cos = p.view_dir().dot(p.world_from_base.matrix3.z_axis);
        assert!((cos - (want * DEG).cos()).abs() < 1e-9);
        assert_rotation(p.world_from_tip.matrix3);
    }
}

#[test]
fn retroflexion_past_180_degrees_looks_back() {
    let mut s = scope();
    let p = s.pose(&input(350.0, 0.0, 200.0, 0.0));
    let base = p.world_from_base;
    let t = base.matrix3.z_axis;
    assert!(
        p.view_dir().dot(t) < -0.9,
        "the camera looks back along the shaft"
    );
    // the chord of a constant-curvature arc: 2·lb·sin(θ/2)/θ
    let theta = 200.0 * DEG;
    let chord = 2.0 * 30.0 * (theta / 2.0).sin() / theta;
    assert!(((p.tip_mm() - base.translation).length() - chord).abs() < 1e-9);
    // bent toward the image's up, which is −Y of the base frame
    assert!((p.tip_mm() - base.translation).dot(-base.matrix3.y_axis) > 10.0);
    // every probe lies within the bending length of the base
    for h in p.head_points {
        assert!((h - base.translation).length() <= 30.0 + 1e-9);
    }
    assert!(p.in_stomach);
}

#[test]
fn many_full_turns_of_roll_are_exact() {
    let mut s = scope();
    let a = s.pose(&input(200.0, 0.7, 40.0, 10.0));
    for turns in [1.0, 100.0, 10_000.0, -10_000.0] {
        let b = s.pose(&input(
            200.0,
            0.7 + turns * std::f64::consts::TAU,
            40.0,
            10.0,
        ));
        assert!((a.tip_mm() - b.tip_mm()).length() < 1e-6, "{turns} turns");
        assert!((a.view_dir() - b.view_dir()).length() < 1e-9);
    }
    // a quarter turn moves "up" to where "left" was: roll is about the shaft
    let q = s.pose(&input(200.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0));
    let z = s.pose(&input(200.0, 0.0, 0.0, 0.0));
    assert!((q.world_from_base.matrix3.x_axis - z.world_from_base.matrix3.y_axis).length() < 1e-9);
}

#[test]
fn insertion_out_of_range_is_clamped_and_reported() {
    let mut s = scope();
    let len = s.length_mm();
    let below = s.pose(&input(-50.0, 0.0, 0.0, 0.0));
    assert!(below.clamped && below.insertion_mm == 0.0);
    // the bending section hangs out of the mouth on the line's extension; the tip is at the mouth
    assert!((below.tip_mm() - s.frame_at(0.0).0).length() < 1e-9);
    assert_eq!(below.base_arc_mm, -30.0);
    let beyond = s.pose(&input(len + 500.0, 0.0, 0.0, 0.0));
    assert!(beyond.clamped);
    // the base stops a bending length before the end; the straight head reaches about there
    assert!((beyond.base_arc_mm - (len - 30.0)).abs() < 1e-9);
    assert!((beyond.tip_mm() - s.frame_at(len).0).length() < 2.0);
    let inside = s.pose(&input(len / 2.0, 0.0, 0.0, 0.0));
    assert!(!inside.clamped);
    let nan = s.pose(&ScopeInput {
        insertion_mm: f64::NAN,
        roll_rad: f64::INFINITY,
        bend_ud_rad: f64::NAN,
        bend_lr_rad: f64::NEG_INFINITY,
        buttons: 0,
    });
    assert!(nan.tip_mm().is_finite() && nan.world_from_tip.matrix3.is_finite());
}

#[test]
fn knob_noise_around_zero_neither_spins_the_plane_nor_jerks_the_tip() {
    let mut s = scope();
    s.pose(&input(150.0, 0.0, 20.0, 0.0)); // bent up: plane π/2
    let mut rng = 12345u64;
    let mut noise = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.002 // ±1 mrad
    };
    let straight = s.pose(&input(150.0, 0.0, 0.0, 0.0)).tip_mm();
    for _ in 0..1000 {
        let p = s.pose(&ScopeInput {
            insertion_mm: 150.0,
            bend_ud_rad: noise(),
            bend_lr_rad: noise(),
            ..Default::default()
        });
        assert_eq!(p.bend_plane_rad, std::f64::consts::FRAC_PI_2);
        assert!((p.tip_mm() - straight).length() < 30.0 * 0.001);
    }
}

#[test]
fn the_pose_moves_smoothly_along_the_line() {
    let mut s = scope();
    let mut prev = s.pose(&input(0.0, 0.0, 30.0, 0.0));
    let mut x = 0.0;
    while x < 399.0 {
        x += 0.1;
        let p = s.pose(&input(x, 0.0, 30.0, 0.0));
        assert!((p.tip_mm() - prev.tip_mm()).length() < 0.12, "at {x} mm");
        let turn = p
            .world_from_tip
            .matrix3
            .x_axis
            .angle_between(prev.world_from_tip.matrix3.x_axis);
        assert!(
            turn < 0.01,
            "the camera's right axis turned {turn} rad at {x} mm"
        );
        prev = p;
    }
}

fn assert_tube_frames(t: &TubeCurve) {
    assert_eq!(t.points.len(), t.tangents.len());
    assert_eq!(t.points.len(), t.normals.len());
    for i in 0..t.points.len() {
        assert!(t.points[i].is_finite() && t.tangents[i].is_finite() && t.normals[i].is_finite());
        assert!((t.tangents[i].length() - 1.0).abs() < 1e-9);
        assert!((t.normals[i].length() - 1.0).abs() < 1e-9);
        assert!(t.normals[i].dot(t.tangents[i]).abs() < 1e-9);
    }
    for i in 0..t.points.len().saturating_sub(1) {
        let dt = t.tangents[i].angle_between(t.tangents[i + 1]);
        let dn = t.normals[i].angle_between(t.normals[i + 1]);
        assert!(
            dn <= dt + 1e-6,
            "normal jumped {dn} rad where the tangent turned {dt}"
        );
    }
}

#[test]
fn tube_in_the_oesophagus_ends_in_the_bent_arc_at_the_tip() {
    let mut s = scope();
    let p = s.pose(&input(200.0, 1.0, 90.0, -30.0));
    assert!(!p.in_stomach);
    let t = s.tube(&p, 2.0);
    assert!((t.points.last().unwrap() - p.tip_mm()).length() < 1e-9);
    assert!((t.tangents.last().unwrap().dot(p.view_dir())) > 0.99);
    assert!((t.points[0] - s.frame_at(0.0).0).length() < 1e-9);
    assert_tube_frames(&t);
}

#[test]
fn tube_in_the_stomach_is_the_thesis_spline_and_its_frames_never_jump() {
    let mut s = scope();
    let p = s.pose(&input(380.0, 0.4, 210.0, 0.0));
    assert!(p.in_stomach);
    let t = s.tube(&p, 2.0);
    // the tail stops three points before the stomach entry; the head starts there
    let entry = s.frame_at(300.0).0;
    let tail_end = t.points[t.tail_points - 1];
    assert!((tail_end - entry).length() < 8.0);
    assert!((t.points.last().unwrap() - p.tip_mm()).length() < 1e-9);
    assert_tube_frames(&t);
}

#[test]
fn coincident_spline_control_points_stay_finite() {
    // the stomach begins at the mouth: the tail is one point, tripled by the spline's ends
    let mut s = Endoscope::new(ScopeProfile::default(), &s_line(), Some(0.0));
    for insertion in [0.0, 1e-9, 30.0, 31.0] {
        let p = s.pose(&input(insertion, 0.0, 0.0, 0.0));
        let t = s.tube(&p, 2.0);
        assert_tube_frames(&t);
    }
    // a degenerate line: one point, and no line at all
    let one = Centerline {
        points: vec![DVec3::ONE],
        arc_mm: vec![0.0],
        ..Default::default()
    };
    for line in [one, Centerline::default()] {
        let mut s = Endoscope::new(ScopeProfile::default(), &line, None);
        let p = s.pose(&input(10.0, 0.0, 45.0, 0.0));
        assert!(p.tip_mm().is_finite());
        assert_tube_frames(&s.tube(&p, 2.0));
    }
}

#[test]
fn profile_validation_names_the_key() {
    assert!(ScopeProfile::default().validate().is_ok());
    let bad = ScopeProfile {
        radius_mm: -1.0,
        ..Default::default()
    };
    assert!(bad.validate().unwrap_err().contains("radius_mm"));
    let bad = ScopeProfile {
        up_limit_deg: f64::NAN,
        ..Default::default()
    };
    assert!(bad.validate().unwrap_err().contains("up_limit_deg"));
}

proptest! {
    #[test]
    fn every_pose_is_finite_rigid_and_within_reach(
        ins in -100.0f64..600.0,
        roll in -1e4f64..1e4,
        ud in -4.0f64..4.0,
        lr in -4.0f64..4.0,
    ) {
        let mut s = scope();
        let p = s.pose(&ScopeInput { insertion_mm: ins, roll_rad: roll, bend_ud_rad: ud, bend_lr_rad: lr, buttons: 0 });
        prop_assert!(p.tip_mm().is_finite());
        assert_rotation(p.world_from_tip.matrix3);
        assert_rotation(p.world_from_base.matrix3);
        let reach = (p.tip_mm() - p.world_from_base.translation).length();
        prop_assert!(reach <= 30.0 + 1e-9);
        // a constant-curvature arc's chord
        let chord = if p.bend_rad < 1e-9 { 30.0 } else { 60.0 * (p.bend_rad / 2.0).sin() / p.bend_rad };
        prop_assert!((reach - chord).abs() < 1e-6);
        prop_assert!(p.bend_ud_rad <= 210.0 * DEG + 1e-12 && p.bend_ud_rad >= -90.0 * DEG - 1e-12);
        prop_assert!(p.bend_lr_rad.abs() <= 100.0 * DEG + 1e-12);
    }
}
