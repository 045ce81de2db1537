//! PURE: the case's state over a session (issue 13 §2), driven by the rig's buttons and the
//! device's clock, between the haptic path's contact and its force: insufflation (the air
//! button distends the stomach, suction collapses it, a slow leak), the lens's soiling (a
//! touch of the wall smears it, the water button washes it), peristalsis (a ring
//! contraction travelling down the antrum to the pylorus) and the gastric lake (fluid at
//! the stomach's lowest part, drained by suction with the tip in it).
//!
//! The state is a function of the samples alone (their device times and buttons), so a
//! replay of a recording reproduces it exactly, and it is recorded (`/case/state`).
//!
//! The wall's shape follows from it by one mapping, [`Shape::scale`]: a wall point at arc
//! length `s` moves away from its nearest centre-line point by the factor `scale(s)`. The
//! renderer's vertex shader applies it to every vertex (shaders/scene.wgsl `deformed`), the
//! contact model inverts it for every probe ([`Deform`]), so what widens or contracts in the
//! picture is what the scope touches. Only what the scene lists is simulated: a scene without
//! `[insufflation]` and `[peristalsis]` uploads no attribute, runs no deformation and maps no
//! probe.

pub use crate::scene::case_params::{CaseParams, Insufflation, Lake, Lens, Peristalsis};
use crate::scene::centerline::Centerline;
use endobridge_protocol::buttons;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The case's state at one sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CaseState {
    /// Device time of the last update, µs.
    pub device_us: u64,
    /// 0 collapsed to 1 fully distended (0 without `[insufflation]`).
    pub distension: f64,
    /// How much of the lens is smeared, 0 to 1 (0 without `[lens]`).
    pub soil: f64,
    /// The buttons as last sampled.
    pub buttons: u16,
    /// Seconds since the session's first sample (what peristalsis and a bleeding run on).
    pub time_s: f64,
    /// How deep the gastric lake stands over the stomach's lowest point, mm (0 without
    /// `[lake]`), and whether the tip is under its surface.
    #[serde(default)]
    pub lake_mm: f64,
    #[serde(default)]
    pub submerged: bool,
}

/// The longest step one sample may advance the state: a device clock that jumps (a gap, a
/// firmware restart) does not fill or empty the stomach at once.
pub const MAX_STEP_S: f64 = 0.1;

/// The case's state over a session.
#[derive(Clone, Debug)]
pub struct Case {
    pub params: CaseParams,
    pub state: CaseState,
    started_us: Option<u64>,
    /// The lake's lowest point and the way up (against gravity), from the bake.
    lake_plane: Option<(DVec3, DVec3)>,
}

impl Case {
    pub fn new(params: CaseParams) -> Self {
        Self {
            params,
            state: CaseState {
                distension: params.insufflation.map(|i| i.start).unwrap_or(0.0),
                lake_mm: params.lake.map(|l| l.level_mm).unwrap_or(0.0),
                ..Default::default()
            },
            started_us: None,
            lake_plane: None,
        }
    }

    /// Where the lake lies: the stomach's lowest point and the way up (the bake's
    /// `SceneMeta::lake_bottom` and `-[patient] down`).
    pub fn with_lake_plane(mut self, bottom: DVec3, up: DVec3) -> Self {
        self.lake_plane = up.try_normalize().map(|u| (bottom, u));
        self
    }

    /// How far `p` is under the lake's surface, mm (negative: above it; None: no lake).
    pub fn under_surface_mm(&self, p: DVec3) -> Option<f64> {
        let (bottom, up) = self.lake_plane?;
        self.params.lake?;
        Some(self.state.lake_mm - (p - bottom).dot(up))
    }

    /// Is `p` under the lake's surface (false without a lake, or for a point not finite)?
    pub fn is_submerged(&self, p: DVec3) -> bool {
        p.is_finite() && self.under_surface_mm(p).is_some_and(|d| d > 0.0)
    }

    /// Advance to a sample: its device time, its buttons, whether the tip touches the wall.
    /// Every button at once is well defined (air and suction add their rates); a clock that
    /// goes back or jumps advances by at most [`MAX_STEP_S`].
    pub fn update(&mut self, device_us: u64, pressed: u16, tip_touches: bool) -> CaseState {
        self.update_at(device_us, pressed, tip_touches, DVec3::NAN)
    }

    /// [`update`](Self::update) with the tip's position: suction with the tip under the
    /// lake's surface drains the lake instead of the air.
    pub fn update_at(
        &mut self,
        device_us: u64,
        pressed: u16,
        tip_touches: bool,
        tip: DVec3,
    ) -> CaseState {
        let submerged = self.is_submerged(tip);
        let st = &mut self.state;
        st.submerged = submerged;
        let dt = match self.started_us {
            None => {
                self.started_us = Some(device_us);
                0.0
            }
            Some(_) if device_us > st.device_us => {
                ((device_us - st.device_us) as f64 * 1e-6).min(MAX_STEP_S)
            }
            Some(_) => 0.0,
        };
        st.device_us = device_us;
        st.buttons = pressed;
        st.time_s += dt;
        let on = |b: u16| f64::from(u8::from(pressed & b != 0));
        // suction drains the lake while the tip is in it, the air otherwise
        if let Some(l) = &self.params.lake
            && submerged
        {
            st.lake_mm = (st.lake_mm - l.suction_mm_per_s * on(buttons::SUCTION) * dt).max(0.0);
        }
        if let Some(i) = &self.params.insufflation {
            let suction = if submerged { 0.0 } else { on(buttons::SUCTION) };
            let rate = i.air_per_s * on(buttons::AIR) - i.suction_per_s * suction - i.leak_per_s;
            st.distension = (st.distension + rate * dt).clamp(0.0, 1.0);
        }
        if let Some(l) = &self.params.lens {
            let mut soil = st.soil;
            if tip_touches {
                soil += l.soil_per_s * dt;
            }
            if pressed & buttons::WATER != 0 {
                soil -= l.wash_per_s * dt;
            }
            st.soil = soil.clamp(0.0, 1.0);
        }
        *st
    }

    /// The wall's shape now.
    pub fn shape(&self, line_length_mm: f64, junction_mm: Option<f64>) -> Shape {
        Shape::of(&self.params, &self.state, line_length_mm, junction_mm)
    }
}

/// The wall's shape at one moment: how far each arc length's wall stands from the centre
/// line, as a factor of its rest distance. Shared by the shader (through four numbers in the
/// frame's uniform) and the contact model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shape {
    /// The stomach's widening now (distension × widening).
    pub widen: f64,
    /// Where the stomach begins and over how long it takes over from the oesophagus.
    pub stomach_from_mm: f64,
    pub transition_mm: f64,
    /// The peristaltic ring: its centre's arc length, its depth (0: none) and width.
    pub ring_mm: f64,
    pub ring_depth: f64,
    pub ring_width_mm: f64,
    /// How much of each fold's height is gone (flatten × distension).
    pub flatten: f64,
}

impl Shape {
    /// The wall at rest.
    pub const REST: Shape = Shape {
        widen: 0.0,
        stomach_from_mm: 0.0,
        transition_mm: 1.0,
        ring_mm: 0.0,
        ring_depth: 0.0,
        ring_width_mm: 1.0,
        flatten: 0.0,
    };

    pub fn of(
        params: &CaseParams,
        state: &CaseState,
        line_length_mm: f64,
        junction_mm: Option<f64>,
    ) -> Shape {
        let mut s = Shape::REST;
        if let Some(i) = &params.insufflation {
            s.widen = i.widening * state.distension;
            s.flatten = i.flatten * state.distension;
            s.stomach_from_mm = junction_mm.unwrap_or(0.0);
            s.transition_mm = i.transition_mm.max(1e-3);
        }
        if let Some(p) = &params.peristalsis {
            let from = p.from_mm.unwrap_or(line_length_mm - 120.0).max(0.0);
            let to = p.to_mm.unwrap_or(line_length_mm - 30.0).max(from);
            let phase = state.time_s.rem_euclid(p.period_s);
            if phase < p.travel_s {
                let f = phase / p.travel_s;
                s.ring_mm = from + (to - from) * f;
                // the ring forms and fades over the first and last fifth of its travel
                s.ring_depth = p.depth * smoothstep(0.0, 0.2, f) * smoothstep(1.0, 0.8, f);
            }
            s.ring_width_mm = p.width_mm.max(1e-3);
        }
        s
    }

    /// Is this the wall at rest (nothing moves)?
    pub fn at_rest(&self) -> bool {
        self.widen == 0.0 && self.ring_depth == 0.0 && self.flatten == 0.0
    }

    /// The factor a wall point's distance from the centre line is multiplied by, at arc `s`:
    /// the stomach's widening (none in the oesophagus, a smooth step over the transition)
    /// times the ring's contraction. Always in [0.2, 2]: never through the line, never
    /// wider than twice; its twin in the shader is `deform_scale`.
    pub fn scale(&self, s: f64) -> f64 {
        let w = smoothstep(
            self.stomach_from_mm,
            self.stomach_from_mm + self.transition_mm,
            s,
        );
        let d = (s - self.ring_mm) / self.ring_width_mm;
        let ring = self.ring_depth * (-0.5 * d * d).exp();
        let k = (1.0 + self.widen * w) * (1.0 - ring);
        if k.is_finite() {
            k.clamp(0.2, 2.0)
        } else {
            1.0
        }
    }

    /// The four numbers the shader reads (shaders/common.wgsl `Frame::shape`, `Frame::ring`).
    pub fn uniform(&self) -> [[f32; 4]; 2] {
        [
            [
                self.widen as f32,
                self.stomach_from_mm as f32,
                self.transition_mm as f32,
                self.flatten as f32,
            ],
            [
                self.ring_mm as f32,
                self.ring_depth as f32,
                self.ring_width_mm as f32,
                0.0,
            ],
        ]
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    if e0 == e1 {
        return if x >= e0 { 1.0 } else { 0.0 };
    }
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// The centre line as the deformation needs it: each point's nearest line point and arc
/// length, from a BVH over the line's segments (built once).
pub struct Deform {
    line: parry3d::shape::Polyline,
    arcs: Vec<f64>,
    origin: DVec3,
}

impl Deform {
    pub fn new(line: &Centerline) -> Option<Self> {
        if line.points.len() < 2 {
            return None;
        }
        let origin = line.points[0];
        let verts = line
            .points
            .iter()
            .map(|p| (*p - origin).as_vec3())
            .collect();
        Some(Self {
            line: parry3d::shape::Polyline::new(verts, None),
            arcs: line.arc_mm.clone(),
            origin,
        })
    }

    /// The nearest centre-line point to `p` and its arc length.
    pub fn project(&self, p: DVec3) -> (DVec3, f64) {
        use parry3d::query::PointQueryWithLocation;
        use parry3d::shape::SegmentPointLocation;
        let (proj, (seg, loc)) = self
            .line
            .project_local_point_and_get_location((p - self.origin).as_vec3(), false);
        let i = seg as usize;
        let (a0, a1) = (
            self.arcs.get(i).copied().unwrap_or(0.0),
            self.arcs.get(i + 1).copied().unwrap_or(0.0),
        );
        let arc = match loc {
            SegmentPointLocation::OnVertex(0) => a0,
            SegmentPointLocation::OnVertex(_) => a1,
            SegmentPointLocation::OnEdge(b) => a0 * b[0] as f64 + a1 * b[1] as f64,
        };
        (proj.point.as_dvec3() + self.origin, arc)
    }

    /// Where a point of the deformed lumen was at rest, and the factor its distances from the
    /// wall are scaled by: the contact model queries the rest wall there and scales back.
    pub fn to_rest(&self, p: DVec3, shape: &Shape) -> (DVec3, f64) {
        if shape.at_rest() {
            return (p, 1.0);
        }
        let (c, arc) = self.project(p);
        let k = shape.scale(arc);
        (c + (p - c) / k, k)
    }

    /// Where a rest point is in the deformed wall.
    pub fn from_rest(&self, p: DVec3, shape: &Shape) -> DVec3 {
        self.from_rest_folded(p, shape, 0.0)
    }

    /// Where a rest point of the wall is in the deformed wall, the fold there `fold` high for
    /// each mm from the line (the vertex attribute's `fold`): the fold flattens, the point
    /// moves out by that part of its height (shaders/scene.wgsl `deformed`).
    pub fn from_rest_folded(&self, p: DVec3, shape: &Shape, fold: f64) -> DVec3 {
        if shape.at_rest() {
            return p;
        }
        let (c, arc) = self.project(p);
        c + (p - c) * (shape.scale(arc) * (1.0 + fold * shape.flatten))
    }

    /// Each wall vertex's fold height over its distance from the line (what the vertex
    /// attribute carries and the contact model interpolates): 0 where no fold stands.
    pub fn relative_folds(&self, positions: &[[f32; 3]], fold_mm: &[f32]) -> Vec<f32> {
        self.attributes(positions, fold_mm)
            .into_iter()
            .map(|a| a[4])
            .collect()
    }

    /// The moving wall's vertex attribute (shaders/scene.wgsl `DeformIn`), one centre-line
    /// projection per vertex: its offset from its line point, that point's arc length, and
    /// its fold's height over the offset's length (0 without `fold_mm`, one per vertex).
    pub fn attributes(&self, positions: &[[f32; 3]], fold_mm: &[f32]) -> Vec<[f32; 5]> {
        use rayon::prelude::*;
        positions
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let p = glam::Vec3::from(*p).as_dvec3();
                let (c, arc) = self.project(p);
                let o = p - c;
                let r = o.length();
                let h = fold_mm.get(i).copied().unwrap_or(0.0);
                let g = if r > 1e-6 && h.is_finite() && h > 0.0 {
                    (h as f64 / r) as f32
                } else {
                    0.0
                };
                [o.x as f32, o.y as f32, o.z as f32, arc as f32, g]
            })
            .collect()
    }
}

/// The wall moved by a shape, as the contact model maps it.
pub struct Moved<'a> {
    pub deform: &'a Deform,
    pub shape: Shape,
    /// Each wall vertex's relative fold height ([`Deform::relative_folds`]; empty: none).
    pub folds: &'a [f32],
}

impl crate::contact::WallMap for Moved<'_> {
    fn to_rest(&self, p: DVec3) -> (DVec3, f64) {
        self.deform.to_rest(p, &self.shape)
    }
    fn from_rest(&self, p: DVec3) -> DVec3 {
        self.deform.from_rest(p, &self.shape)
    }
    fn from_rest_on(&self, p: DVec3, corners: [u32; 3], bary: [f32; 3]) -> DVec3 {
        let fold: f64 = corners
            .iter()
            .zip(bary)
            .map(|(v, b)| self.folds.get(*v as usize).copied().unwrap_or(0.0) as f64 * b as f64)
            .sum();
        self.deform.from_rest_folded(p, &self.shape, fold)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn insufflated() -> Case {
        Case::new(CaseParams {
            insufflation: Some(Insufflation::default()),
            lens: Some(Lens::default()),
            ..Default::default()
        })
    }

    #[test]
    fn air_distends_suction_collapses_and_both_stop_at_their_limits() {
        let mut c = insufflated();
        assert_eq!(c.state.distension, 0.3);
        // air held for five minutes at 1 kHz: up at 0.12/s less the leak, then held at 1
        let mut t = 0u64;
        let mut at_1s = 0.0;
        for k in 0..300_000u64 {
            t += 1000;
            c.update(t, buttons::AIR, false);
            if k == 999 {
                at_1s = c.state.distension;
            }
            assert!((0.0..=1.0).contains(&c.state.distension));
        }
        assert!((at_1s - (0.3 + 0.116 * 0.999)).abs() < 1e-6, "{at_1s}");
        assert_eq!(c.state.distension, 1.0);
        // suction held for minutes: down to 0 and held there
        for _ in 0..300_000u64 {
            t += 1000;
            c.update(t, buttons::SUCTION, false);
        }
        assert_eq!(c.state.distension, 0.0);
        // (the first sample starts the clock)
        assert!(
            (c.state.time_s - 599.999).abs() < 1e-6,
            "{}",
            c.state.time_s
        );
    }

    #[test]
    fn every_button_at_once_and_buttons_flickering_at_1khz_stay_finite_and_bounded() {
        let mut c = insufflated();
        let all = buttons::AIR | buttons::WATER | buttons::SUCTION;
        let mut t = 0;
        for _ in 0..10_000 {
            t += 1000;
            let s = c.update(t, all, true);
            assert!(s.distension.is_finite() && (0.0..=1.0).contains(&s.distension));
            assert!(s.soil.is_finite() && (0.0..=1.0).contains(&s.soil));
        }
        // air and suction together: their rates add (0.12 − 0.25 − 0.004 a second)
        assert_eq!(c.state.distension, 0.0);
        // flickering air (every other sample) fills at half the rate
        let mut c = insufflated();
        let mut t = 0;
        for k in 0..10_001u64 {
            c.update(t, if k % 2 == 0 { buttons::AIR } else { 0 }, false);
            t += 1000;
        }
        let want = 0.3 + (0.12 * 0.5 - 0.004) * 10.0;
        assert!(
            (c.state.distension - want).abs() < 1e-3,
            "{}",
            c.state.distension
        );
    }

    #[test]
    fn a_touch_smears_the_lens_and_water_washes_it() {
        let mut c = insufflated();
        let mut t = 0;
        for _ in 0..250 {
            t += 1000;
            c.update(t, 0, true);
        }
        assert!((c.state.soil - 0.498).abs() < 1e-9, "{}", c.state.soil);
        for _ in 0..2000 {
            t += 1000;
            c.update(t, buttons::WATER, false);
        }
        assert_eq!(c.state.soil, 0.0);
    }

    #[test]
    fn a_clock_that_jumps_or_goes_back_moves_the_state_by_one_step_at_most() {
        let mut c = insufflated();
        c.update(1_000_000, buttons::AIR, false);
        c.update(100_000_000, buttons::AIR, false); // 99 s later
        assert!((c.state.distension - (0.3 + 0.116 * MAX_STEP_S)).abs() < 1e-9);
        let before = c.state;
        c.update(5, buttons::AIR, false); // back in time: a firmware restart
        assert_eq!(c.state.distension, before.distension);
    }

    #[test]
    fn the_shape_widens_the_stomach_only_and_the_ring_travels_to_the_pylorus() {
        let mut c = Case::new(CaseParams {
            insufflation: Some(Insufflation {
                start: 1.0,
                leak_per_s: 0.0,
                ..Default::default()
            }),
            peristalsis: Some(Peristalsis::default()),
            ..Default::default()
        });
        c.update(0, 0, false);
        let s = c.shape(700.0, Some(250.0));
        assert_eq!(s.scale(100.0), 1.0, "the oesophagus does not distend");
        assert!((s.scale(400.0) - 1.3).abs() < 1e-9);
        assert!(s.scale(260.0) > 1.0 && s.scale(260.0) < 1.3);
        // the ring: none at the start of a period, half-way along at half its travel
        assert_eq!(s.ring_depth, 0.0);
        let mut t = 0;
        while c.state.time_s < 6.0 - 1e-9 {
            t += 1000;
            c.update(t, 0, false);
        }
        let s = c.shape(700.0, Some(250.0));
        assert!(
            (s.ring_mm - (580.0 + 90.0 * 0.5)).abs() < 0.1,
            "{}",
            s.ring_mm
        );
        assert!((s.scale(s.ring_mm) - 1.3 * 0.6).abs() < 1e-6);
        // at rest again between waves
        while c.state.time_s < 15.0 {
            t += 1000;
            c.update(t, 0, false);
        }
        assert_eq!(c.shape(700.0, Some(250.0)).ring_depth, 0.0);
        // never through the line, never past twice
        let wild = Shape {
            widen: 50.0,
            ring_depth: 0.99,
            ..Shape::REST
        };
        for s in [0.0, 10.0, f64::NAN] {
            let k = wild.scale(s);
            assert!((0.2..=2.0).contains(&k), "{k}");
        }
    }

    #[test]
    fn suction_with_the_tip_in_the_lake_drains_it_and_not_the_air() {
        let mut c = Case::new(CaseParams {
            insufflation: Some(Insufflation {
                leak_per_s: 0.0,
                ..Default::default()
            }),
            lake: Some(Lake::default()),
            ..Default::default()
        })
        .with_lake_plane(DVec3::ZERO, DVec3::Z);
        assert_eq!(c.state.lake_mm, 15.0);
        // the tip 5 mm deep in the fluid, suction for 2 s: the level falls by 4 mm
        let mut t = 0;
        for _ in 0..=2000 {
            c.update_at(t, buttons::SUCTION, false, DVec3::new(0.0, 0.0, 10.0));
            t += 1000;
        }
        assert!((c.state.lake_mm - 11.0).abs() < 1e-6, "{}", c.state.lake_mm);
        assert_eq!(
            c.state.distension, 0.3,
            "the air is not sucked while in the fluid"
        );
        assert!(c.state.submerged);
        // above the surface suction takes the air, the lake stays
        for _ in 0..1000 {
            c.update_at(t, buttons::SUCTION, false, DVec3::new(0.0, 0.0, 30.0));
            t += 1000;
        }
        assert!(!c.state.submerged);
        assert!((c.state.lake_mm - 11.0).abs() < 1e-6);
        assert!(c.state.distension < 0.06);
        // drained down to the tip (above it suction takes air again) ...
        for _ in 0..20_000 {
            c.update_at(t, buttons::SUCTION, false, DVec3::new(0.0, 0.0, 0.5));
            t += 1000;
        }
        assert!((c.state.lake_mm - 0.5).abs() < 0.01, "{}", c.state.lake_mm);
        // ... and with the tip at the bottom to nothing, never below
        for _ in 0..2_000 {
            c.update_at(t, buttons::SUCTION, false, DVec3::ZERO);
            t += 1000;
        }
        assert_eq!(c.state.lake_mm, 0.0);
        assert_eq!(c.under_surface_mm(DVec3::new(0.0, 0.0, 0.5)), Some(-0.5));
    }

    #[test]
    fn to_rest_undoes_from_rest() {
        let line = crate::scene::centerline::resample(
            &[
                DVec3::ZERO,
                DVec3::new(0.0, 0.0, 100.0),
                DVec3::new(50.0, 0.0, 150.0),
            ],
            1.0,
        );
        let d = Deform::new(&line).unwrap();
        let shape = Shape {
            widen: 0.3,
            ..Shape::REST
        };
        for p in [
            DVec3::new(10.0, 0.0, 50.0),
            DVec3::new(0.0, -8.0, 90.0),
            DVec3::new(30.0, 12.0, 130.0),
        ] {
            let q = d.from_rest(p, &shape);
            assert!((q - p).length() > 1.0);
            let (back, k) = d.to_rest(q, &shape);
            assert!((back - p).length() < 1e-3, "{p} → {q} → {back}");
            assert!((k - 1.3).abs() < 1e-9);
        }
        assert_eq!(d.to_rest(DVec3::X, &Shape::REST), (DVec3::X, 1.0));
    }
}
