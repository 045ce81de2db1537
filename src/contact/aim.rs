//! PURE: a scope pose that looks at a point of the wall, found the way a trainee finds it:
//! by insertion and the two knobs, not by placing a free camera. The gallery's view of each
//! case and the tests that look at a lesion use it.

use super::Wall;
use crate::scope::{Endoscope, ScopeInput};
use glam::DVec3;

/// What a search found: the input, and how far off the image's centre the point is and how
/// far from the lens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aim {
    pub input: ScopeInput,
    pub off_axis_rad: f64,
    pub distance_mm: f64,
}

/// A pose that looks at a lesion (its apex, facing its axis) from about 15 mm plus one and a
/// half radii, the tip 1 mm clear of the wall: the gallery's views and the case bench's poses.
pub fn aim_at_lesion(
    scope: &mut Endoscope,
    wall: &Wall,
    lesion: &crate::scene::lesions::Placed,
) -> Option<Aim> {
    let clearance = scope.profile.radius_mm + 1.0;
    aim_at(
        scope,
        wall,
        lesion.apex(),
        lesion.axis(),
        lesion.at_mm,
        15.0 + 1.5 * lesion.radius_mm,
        clearance,
    )
}

/// The insertion (back from `at_mm` by up to 90 mm, or 20 mm past it) and knobs (in 10° steps
/// within the profile's limits) that put `target` nearest the image's centre from about
/// `distance_mm` away, with nothing of the wall between the lens and the target, the tip clear
/// of the wall by `clearance_mm`. `surface_normal` (into the lumen) moves the target off the
/// wall a little for the line-of-sight test. None: no such pose.
pub fn aim_at(
    scope: &mut Endoscope,
    wall: &Wall,
    target: DVec3,
    surface_normal: DVec3,
    at_mm: f64,
    distance_mm: f64,
    clearance_mm: f64,
) -> Option<Aim> {
    let p = scope.profile;
    let deg = std::f64::consts::PI / 180.0;
    let seen = target + surface_normal.normalize_or_zero() * 0.5;
    let mut best: Option<(f64, Aim)> = None;
    let mut ins = (at_mm - 90.0).max(0.0);
    while ins <= (at_mm + 20.0).min(scope.length_mm()) {
        let mut ud = -p.down_limit_deg;
        while ud <= p.up_limit_deg {
            let mut lr = -p.left_right_limit_deg;
            while lr <= p.left_right_limit_deg {
                let input = ScopeInput {
                    insertion_mm: ins,
                    bend_ud_rad: ud * deg,
                    bend_lr_rad: lr * deg,
                    ..Default::default()
                };
                let pose = scope.pose(&input);
                let tip = pose.tip_mm();
                let to = target - tip;
                let d = to.length();
                if d > 1.0 {
                    let off = pose.view_dir().angle_between(to / d);
                    // near the centre, from about the distance asked, and facing the wall
                    // rather than grazing it
                    let facing = (-to / d).angle_between(surface_normal);
                    let score = off + 0.02 * (d - distance_mm).abs() + 0.3 * facing;
                    if off < 0.5
                        && best.as_ref().is_none_or(|(s, _)| score < *s)
                        && !wall.crosses(tip, seen)
                        && wall
                            .nearest(tip, crate::contact::Method::Exact, 1e9)
                            .is_some_and(|h| h.distance_mm > clearance_mm)
                    {
                        best = Some((
                            score,
                            Aim {
                                input,
                                off_axis_rad: off,
                                distance_mm: d,
                            },
                        ));
                    }
                }
                lr += 10.0;
            }
            ud += 10.0;
        }
        ins += 5.0;
    }
    best.map(|(_, a)| a)
}
