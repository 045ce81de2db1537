//! Endoscope kinematics (pure): calibrated rig inputs in ([`ScopeInput`]), the pose of the
//! tip and the shape of the tube out ([`ScopePose`], [`TubeCurve`]). It sits between
//! `rig::Calibration` and `contact::Probe` on the haptic path, and feeds the renderer through
//! the service's watch channel.
//!
//! The model: the shaft follows the scene's centre line by arc length (insertion depth), the
//! scope turns about its own axis (roll), and the bending section at the tip bends as one
//! constant-curvature arc whose curvature vector is (left/right, up/down) in the rolled frame
//! of its base. Up/down and left/right are clamped to the profile's limits per knob. In the
//! stomach the tube as drawn follows §4.7: the tail runs along the centre line to the stomach
//! entry, the head is a B-spline through the tail's last three centre points and the tip.

pub mod filter;
pub use crate::scene::frames;

/// What the scope model receives: the rig's reading in physical units (the calibration in
/// `rig::calibration` makes it from encoder counts; replays and tests make it directly).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScopeInput {
    pub insertion_mm: f64,
    pub roll_rad: f64,
    pub bend_ud_rad: f64,
    pub bend_lr_rad: f64,
    pub buttons: u16,
}
use crate::scene::centerline::{Centerline, bspline};
use glam::{DAffine3, DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

/// The mechanical profile of a scope model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScopeProfile {
    /// Length of the bending section at the tip.
    pub bending_length_mm: f64,
    /// Outer radius of the insertion tube and tip.
    pub radius_mm: f64,
    pub up_limit_deg: f64,
    pub down_limit_deg: f64,
    pub left_right_limit_deg: f64,
    /// Below this bend the reported bend plane holds its last value (knob noise around zero
    /// must not spin it).
    pub plane_hold_deg: f64,
    /// Arc length where the stomach begins (§4.7's "camera in stomach"); by default the
    /// scene's Z-line, which is the gastro-oesophageal junction.
    pub stomach_from_mm: Option<f64>,
}

impl Default for ScopeProfile {
    /// A typical adult gastroscope.
    fn default() -> Self {
        Self {
            bending_length_mm: 30.0,
            radius_mm: 4.5,
            up_limit_deg: 210.0,
            down_limit_deg: 90.0,
            left_right_limit_deg: 100.0,
            plane_hold_deg: 1.0,
            stomach_from_mm: None,
        }
    }
}

impl ScopeProfile {
    /// Every value out of its range, each naming its key.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        let pos = [
            ("bending_length_mm", self.bending_length_mm),
            ("radius_mm", self.radius_mm),
        ];
        for (k, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                out.push(format!("[scope] {k} = {v} must be a positive number"));
            }
        }
        let lim = [
            ("up_limit_deg", self.up_limit_deg),
            ("down_limit_deg", self.down_limit_deg),
            ("left_right_limit_deg", self.left_right_limit_deg),
            ("plane_hold_deg", self.plane_hold_deg),
        ];
        for (k, v) in lim {
            if !(v.is_finite() && (0.0..=360.0).contains(&v)) {
                out.push(format!("[scope] {k} = {v} must be between 0 and 360"));
            }
        }
        if let Some(s) = self.stomach_from_mm
            && !(s.is_finite() && s >= 0.0)
        {
            out.push(format!("[scope] stomach_from_mm = {s} must be ≥ 0"));
        }
        out
    }

    /// The first of [`Self::problems`].
    pub fn validate(&self) -> Result<(), String> {
        self.problems().into_iter().next().map_or(Ok(()), Err)
    }
}

/// Points along the bending section that the contact model probes, as fractions of its
/// length from base to tip; the last is the tip itself.
pub const HEAD_PROBES: [f64; 4] = [0.25, 0.5, 0.75, 1.0];

/// Where the scope is, for one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScopePose {
    /// Camera and light at the origin of the tip frame, looking along its +Z, with +X the
    /// image's right and +Y its down (right-handed, the camera convention of OpenCV): the
    /// up/down knob bends toward −Y, the left/right knob toward +X.
    pub world_from_tip: DAffine3,
    /// Base of the bending section in the world: position and rotation.
    pub world_from_base: DAffine3,
    /// Insertion actually used (the input clamped to the scene).
    pub insertion_mm: f64,
    /// Arc length of the bending section's base on the centre line (negative: outside the
    /// mouth, on the line's extension).
    pub base_arc_mm: f64,
    /// The insertion was outside [0, length of the centre line] and was clamped.
    pub clamped: bool,
    /// Total bend angle and the plane it bends in, as the image shows it (0 = right, π/2 = up).
    pub bend_rad: f64,
    pub bend_plane_rad: f64,
    /// Up/down and left/right after the profile's limits.
    pub bend_ud_rad: f64,
    pub bend_lr_rad: f64,
    /// The tip is past the stomach entry (§4.7).
    pub in_stomach: bool,
    /// World positions of [`HEAD_PROBES`].
    pub head_points: [DVec3; HEAD_PROBES.len()],
}

impl ScopePose {
    pub fn tip_mm(&self) -> DVec3 {
        self.world_from_tip.translation
    }
    pub fn view_dir(&self) -> DVec3 {
        self.world_from_tip.matrix3.z_axis
    }
}

/// The tube the renderer sweeps (§4.7): points from the mouth to the tip, with unit tangents
/// and rotation-minimising normals, and how many of the points belong to the tail.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TubeCurve {
    pub points: Vec<DVec3>,
    pub tangents: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    pub tail_points: usize,
    pub radius_mm: f64,
}

/// sin x / x, with its series where the quotient would be 0/0.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// (1 − cos φ)/φ² and sin φ/φ of a constant-curvature arc. The first is computed as
/// ½·sinc²(φ/2): `1 − cos φ` cancels every digit as φ shrinks (at φ = 10⁻³ half of them are
/// already gone) and ends at 0/0; sinc uses its series near zero.
pub fn arc_coefficients(phi: f64) -> (f64, f64) {
    let h = sinc(phi / 2.0);
    (0.5 * h * h, sinc(phi))
}

/// The curvature vector of the bending section in its base frame (x right, y down): up is −y.
/// Its length is the total bend angle; it has no direction to lose at zero bend.
pub fn bend_vector(ud_rad: f64, lr_rad: f64) -> DVec3 {
    DVec3::new(lr_rad, -ud_rad, 0.0)
}

/// The scope over one scene's centre line.
#[derive(Clone, Debug)]
pub struct Endoscope {
    pub profile: ScopeProfile,
    line: Centerline,
    /// Vertex tangents (central differences) and rotation-minimising normals: the roll
    /// reference that does not twist along the line.
    tangents: Vec<DVec3>,
    normals: Vec<DVec3>,
    stomach_from_mm: Option<f64>,
    last_plane_rad: f64,
}

impl Endoscope {
    /// `stomach_from_mm` is used when the profile does not name one (the scene's Z-line).
    pub fn new(profile: ScopeProfile, line: &Centerline, stomach_from_mm: Option<f64>) -> Self {
        let mut line = line.clone();
        if line.points.is_empty() {
            // no centre line: a straight one along +Z, so the service still runs
            line.points = vec![DVec3::ZERO, DVec3::new(0.0, 0.0, 1000.0)];
            line.arc_mm = vec![0.0, 1000.0];
        } else if line.points.len() == 1 {
            line.points.push(line.points[0] + DVec3::Z);
            line.arc_mm.push(line.arc_mm[0] + 1.0);
        }
        let tangents = frames::tangents(&line.points, DVec3::Z);
        let first = frames::any_normal(tangents[0]);
        let normals = frames::rmf_normals(&line.points, &tangents, first);
        Self {
            stomach_from_mm: profile.stomach_from_mm.or(stomach_from_mm),
            profile,
            line,
            tangents,
            normals,
            last_plane_rad: 0.0,
        }
    }

    pub fn length_mm(&self) -> f64 {
        self.line.length_mm()
    }

    pub fn stomach_from_mm(&self) -> Option<f64> {
        self.stomach_from_mm
    }

    /// Position, tangent and roll-reference normal of the centre line at arc `s`, smooth in
    /// `s` (tangents interpolated between vertices; normals carried by the rotation between
    /// the interpolated tangents). Before the start the line continues straight.
    pub fn frame_at(&self, s: f64) -> (DVec3, DVec3, DVec3) {
        let n = self.line.points.len();
        if s <= 0.0 {
            let t = self.tangents[0];
            return (self.line.points[0] + t * s, t, self.normals[0]);
        }
        let i = self
            .line
            .arc_mm
            .partition_point(|&a| a <= s)
            .clamp(1, n - 1)
            - 1;
        let len = self.line.arc_mm[i + 1] - self.line.arc_mm[i];
        let f = if len > 0.0 {
            ((s - self.line.arc_mm[i]) / len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let p = self.line.points[i].lerp(self.line.points[i + 1], f);
        let t = self.tangents[i]
            .lerp(self.tangents[i + 1], f)
            .try_normalize()
            .unwrap_or(self.tangents[i]);
        let r = DQuat::from_rotation_arc(self.tangents[i], t) * self.normals[i];
        let r = (r - t * t.dot(r))
            .try_normalize()
            .unwrap_or_else(|| frames::any_normal(t));
        (p, t, r)
    }

    /// The pose for one input. Stateful only in the reported bend plane, which holds still
    /// while the bend is below `plane_hold_deg`.
    pub fn pose(&mut self, input: &ScopeInput) -> ScopePose {
        let p = &self.profile;
        let deg = std::f64::consts::PI / 180.0;
        let lb = p.bending_length_mm;
        let fin = |x: f64| if x.is_finite() { x } else { 0.0 };
        let length = self.line.length_mm();
        let raw = fin(input.insertion_mm);
        let insertion = raw.clamp(0.0, length.max(lb));
        let clamped = insertion != raw;
        let base_arc = (insertion - lb).min(length - lb);
        let (base, t, r0) = self.frame_at(base_arc);
        // many full turns: reduce first so the angle keeps its digits
        let roll = fin(input.roll_rad).rem_euclid(std::f64::consts::TAU);
        let x_axis = DQuat::from_axis_angle(t, roll) * r0;
        let y_axis = t.cross(x_axis);
        let world_from_base_rot = DMat3::from_cols(x_axis, y_axis, t);
        let ud = fin(input.bend_ud_rad).clamp(-p.down_limit_deg * deg, p.up_limit_deg * deg);
        let lr = fin(input.bend_lr_rad)
            .clamp(-p.left_right_limit_deg * deg, p.left_right_limit_deg * deg);
        // the bend turns +Z about Z × bend, toward the bend
        let bend = bend_vector(ud, lr);
        let theta = bend.length();
        if theta >= p.plane_hold_deg * deg {
            self.last_plane_rad = ud.atan2(lr);
        }
        let omega = DVec3::Z.cross(bend);
        let along = |f: f64| -> (DVec3, DQuat) {
            let (a, b) = arc_coefficients(f * theta);
            let l = f * lb;
            let local = (bend * (f * a) + DVec3::Z * b) * l;
            (local, DQuat::from_scaled_axis(omega * f))
        };
        let mut head_points = [DVec3::ZERO; HEAD_PROBES.len()];
        for (k, f) in HEAD_PROBES.iter().enumerate() {
            head_points[k] = base + world_from_base_rot * along(*f).0;
        }
        let (tip_local, tip_rot) = along(1.0);
        let world_from_base = DAffine3 {
            matrix3: world_from_base_rot,
            translation: base,
        };
        let world_from_tip = DAffine3 {
            matrix3: world_from_base_rot * DMat3::from_quat(tip_rot),
            translation: base + world_from_base_rot * tip_local,
        };
        ScopePose {
            world_from_tip,
            world_from_base,
            insertion_mm: insertion,
            base_arc_mm: base_arc,
            clamped,
            bend_rad: theta,
            bend_plane_rad: self.last_plane_rad,
            bend_ud_rad: ud,
            bend_lr_rad: lr,
            in_stomach: self.stomach_from_mm.is_some_and(|s| insertion > s),
            head_points,
        }
    }

    /// The tube for a pose, sampled about every `step_mm` along the tail, ending in the
    /// bending section's arc to the tip. In the stomach the shaft leaves the centre line at the
    /// entry: §4.7's B-spline through the last three centre points before it joins the tail
    /// to the base of the bending section.
    pub fn tube(&self, pose: &ScopePose, step_mm: f64) -> TubeCurve {
        let step = if step_mm.is_finite() && step_mm > 0.0 {
            step_mm
        } else {
            2.0
        };
        let lb = self.profile.bending_length_mm;
        let tail_end = match (pose.in_stomach, self.stomach_from_mm) {
            (true, Some(s)) => s.min(pose.base_arc_mm.max(0.0)),
            _ => pose.base_arc_mm,
        };
        let mut points = Vec::new();
        let mut s = 0.0f64.min(tail_end);
        while s < tail_end {
            points.push(self.frame_at(s).0);
            s += step;
        }
        points.push(self.frame_at(tail_end).0);
        let mut tail_points = points.len();
        let base = pose.world_from_base;
        if pose.in_stomach {
            // §4.7: from the last three centre points of the tail, a B-spline to the base of
            // the bending section (the shaft leaves the centre line at the stomach entry)
            let k = points.len();
            let mut control: Vec<DVec3> = points[k.saturating_sub(3)..].to_vec();
            control.push(base.translation);
            let head = bspline(&control, 8);
            points.truncate(k.saturating_sub(3));
            tail_points = points.len();
            points.extend(head);
        }
        // the bending section's arc to the tip: the very curve the camera's pose is on, so in
        // retroflexion the shaft is seen from outside, never from within (a spline from the
        // entry to the tip crossed the camera)
        let n = (lb / step).ceil().max(4.0) as usize;
        let theta_vec = bend_vector(pose.bend_ud_rad, pose.bend_lr_rad);
        for k in 1..=n {
            let f = k as f64 / n as f64;
            let (a, b) = arc_coefficients(f * pose.bend_rad);
            let local = (theta_vec * (f * a) + DVec3::Z * b) * (f * lb);
            points.push(base.transform_point3(local));
        }
        self.finish(points, tail_points)
    }

    fn finish(&self, points: Vec<DVec3>, tail_points: usize) -> TubeCurve {
        let tangents = frames::tangents(&points, self.tangents[0]);
        let normals = frames::rmf_normals(&points, &tangents, self.normals[0]);
        TubeCurve {
            points,
            tangents,
            normals,
            tail_points,
            radius_mm: self.profile.radius_mm,
        }
    }
}

#[cfg(test)]
mod tests;
