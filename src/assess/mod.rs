//! Assessment (issue 14): what the trainee did in a session, as the numbers a trainer reads.
//! Pure: [`Assessor`] takes the haptic path's poses (every sample) and the ID buffer's views
//! (a few a second) and keeps the metrics; [`anatomy`] says which part of the wall each
//! triangle is and where it lies on the unwrapped map. The IO is at the edges: [`run`]
//! replays a recording through the daemon's haptic path and `render::idbuffer`, [`page`]
//! writes the report (PNG, HTML, JSON) and the summary table.
//!
//! Every number has its definition in [`DEFINITIONS`], which the report prints beside it.

pub mod anatomy;
pub mod page;
pub mod run;

pub use anatomy::{Anatomy, Part};

use crate::pose::FramePose;
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The ID buffer's pixel: 0 where no wall is drawn, else the triangle's index + 1 in the low
/// bits and these flags (`shaders/idbuffer.wgsl` writes the same).
pub const LEGIBLE: u32 = 1 << 31;
/// The wall at this pixel is nearer the lens than the collision threshold (red-out, §4.6).
pub const NEAR: u32 = 1 << 30;
/// The pixel shows the wall's outer side (the lens is through the wall).
pub const OUTSIDE: u32 = 1 << 29;
pub const ID_MASK: u32 = OUTSIDE - 1;

/// The tip reaches the pylorus within this distance of its point on the centre line.
pub const PYLORUS_REACH_MM: f64 = 20.0;
/// The tip is "in the stomach" this far past the junction along the line.
pub const IN_STOMACH_MM: f64 = 20.0;
/// Samples further apart than this on the device's clock are a gap in the recording.
pub const GAP_US: u64 = 200_000;
/// The timeline's row spacing.
pub const ROW_US: u64 = 100_000;

pub use crate::scene::case_params::Params;

/// What each number means (printed in the report beside it, and in the JSON).
pub const DEFINITIONS: [(&str, &str); 16] = [
    (
        "seen",
        "share of a part's area that appeared in a sampled frame nearer the lens than legible_mm and at most legible_deg from face-on (a triangle counts when one pixel of the ID buffer shows it so)",
    ),
    (
        "stomach",
        "cardia, fundus, body and antrum together (not the duodenum)",
    ),
    (
        "cardia",
        "the stomach within 20 mm of the junction's point on the centre line",
    ),
    (
        "fundus",
        "the rest of the stomach above the cardia's lower edge (20 mm below the junction, towards the head along the oesophagus's lower end), the wall that bulges up beside the oesophagus included",
    ),
    (
        "antrum",
        "the last third of the centre line from the junction to the pylorus",
    ),
    ("body", "the rest of the stomach up to the pylorus"),
    (
        "oesophagus",
        "the wall above the junction within 1.8 times the oesophagus's median distance from the centre line",
    ),
    (
        "duodenum_part",
        "the wall 10 mm past the plane through the pylorus, within 60 mm of it",
    ),
    (
        "zline",
        "first time the tip's nearest point on the centre line is at or past the junction",
    ),
    (
        "pylorus",
        "first time the tip is within 20 mm of the pylorus's point on the centre line, or past it (where the scene does not say where its pylorus is, the centre line's end)",
    ),
    (
        "duodenum",
        "first time the tip is 10 mm past the plane through the pylorus across the centre line, within 60 mm of it (where the mesh has a duodenum)",
    ),
    (
        "retroflexion",
        "the head bent at least retroflexion_deg with the tip 20 mm past the junction; the cardia is inspected when cardia_inspected of it was seen while retroflexed",
    ),
    (
        "redout",
        "time whose sampled frame shows the wall nearer the lens than the collision threshold, or the lens through the wall (the picture a real scope shows red)",
    ),
    (
        "contact",
        "time the contact model had the scope's head against the wall (every sample)",
    ),
    ("path", "length of the tip's path, every sample"),
    (
        "forces",
        "the force commanded to the rig: its maximum, its mean over the time in contact, and the time above comfort_n",
    ),
];

/// One part's coverage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Seen {
    pub area_mm2: f64,
    pub seen_mm2: f64,
    pub fraction: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Landmarks {
    /// Seconds from the session's start; None: not reached (or not in this scene: see
    /// `in_scene`).
    pub zline_s: Option<f64>,
    pub stomach_s: Option<f64>,
    pub pylorus_s: Option<f64>,
    pub duodenum_s: Option<f64>,
    /// Which of them this scene has (a mesh without a known junction has no Z-line).
    pub in_scene: Vec<String>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Retroflexion {
    pub done: bool,
    pub first_s: Option<f64>,
    pub time_s: f64,
    pub max_bend_deg: f64,
    /// Share of the cardia seen while retroflexed, and whether that makes it inspected.
    pub cardia_seen: f64,
    pub cardia_inspected: bool,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Times {
    pub total_s: f64,
    pub to_pylorus_s: Option<f64>,
    /// None when no view was sampled (red-out is decided on the views).
    pub redout_s: Option<f64>,
    pub contact_s: f64,
    pub path_mm: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Forces {
    pub max_n: f64,
    pub mean_in_contact_n: f64,
    pub above_comfort_s: f64,
    pub comfort_n: f64,
}

/// The timeline's row: the state every [`ROW_US`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub t_s: f64,
    pub insertion_mm: f64,
    pub roll_deg: f64,
    pub ud_deg: f64,
    pub lr_deg: f64,
    /// Of the samples since the last row: any in contact, the largest force.
    pub contact: bool,
    pub force_n: f64,
    /// The last sampled frame's red-out verdict.
    pub redout: bool,
    /// The tip's nearest point on the centre line.
    pub tip_arc_mm: f64,
}

/// How the coverage was sampled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Sampling {
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub frames: u64,
    pub samples: u64,
}

/// The assessment of one session: the JSON the report writes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Assessment {
    pub file: String,
    /// The scene assessed on (its source's hash, as the daemon records it): a stored report
    /// is reused only for the same scene.
    #[serde(default)]
    pub scene_hash: String,
    /// The recording was whole, and every stretch of it had samples.
    pub complete: bool,
    /// What was missing or damaged, one line each (empty when complete).
    pub missing: Vec<String>,
    /// By part name, and "stomach" for its four parts together; empty when coverage was
    /// not measured (no views: `--fps 0`, or no GPU), which `missing` says.
    pub coverage: std::collections::BTreeMap<String, Seen>,
    pub landmarks: Landmarks,
    pub retroflexion: Retroflexion,
    pub time: Times,
    pub forces: Forces,
    pub params: Params,
    pub sampling: Sampling,
    pub timeline: Vec<Row>,
    pub definitions: std::collections::BTreeMap<String, String>,
    /// Per triangle, bit 0 seen and bit 1 seen while retroflexed (what the page's maps
    /// draw; not in the JSON).
    #[serde(skip)]
    pub seen: Vec<u8>,
}

/// The metrics of one session, kept as the poses and views come.
pub struct Assessor<'a> {
    anatomy: &'a Anatomy,
    line: Option<crate::scene::centerline::LineProjector>,
    params: Params,
    /// Per triangle: bit 0 seen, bit 1 seen while retroflexed.
    seen: Vec<u8>,
    /// The session's own clock, µs: the device's time since the first sample, carried on
    /// where the device's clock jumps back (a rig that restarted counts from 0 again).
    clock_us: u64,
    last: Option<(u64, DVec3)>,
    retroflexed: bool,
    contact_us: u64,
    force_us: f64,
    above_us: u64,
    max_force: f64,
    path_mm: f64,
    landmarks: Landmarks,
    retro: Retroflexion,
    retro_us: u64,
    red_frames: u64,
    last_red: bool,
    frames: u64,
    samples: u64,
    rows: Vec<Row>,
    row: Row,
    next_row_us: u64,
    gaps: Vec<(f64, f64)>,
    /// Where the device's clock went back (session time, by how much).
    clock_back: Vec<(f64, f64)>,
    fps: f64,
    size: (u32, u32),
}

impl<'a> Assessor<'a> {
    /// `fps`: how many views a second of session time the coverage samples (the red-out
    /// time counts each view as 1/fps s).
    pub fn new(
        anatomy: &'a Anatomy,
        line: &crate::scene::centerline::Centerline,
        params: Params,
        fps: f64,
    ) -> Self {
        // without a centre line there are no landmarks to reach
        let has_line = line.points.len() >= 2;
        let mut in_scene = Vec::new();
        if has_line && anatomy.marks.junction_known {
            in_scene.push("zline".to_string());
        }
        if has_line {
            in_scene.push("stomach".into());
            // without a known pylorus the line's end stands for it (a stomach mesh's centre
            // line runs from one opening to the other)
            in_scene.push("pylorus".into());
        }
        if has_line && anatomy.marks.has_duodenum {
            in_scene.push("duodenum".into());
        }
        Self {
            anatomy,
            line: crate::scene::centerline::LineProjector::new(
                line,
                line.points.first().copied().unwrap_or_default(),
            ),
            params,
            seen: vec![0; anatomy.part.len()],
            clock_us: 0,
            last: None,
            retroflexed: false,
            contact_us: 0,
            force_us: 0.0,
            above_us: 0,
            max_force: 0.0,
            path_mm: 0.0,
            landmarks: Landmarks {
                in_scene,
                ..Default::default()
            },
            retro: Retroflexion::default(),
            retro_us: 0,
            red_frames: 0,
            last_red: false,
            frames: 0,
            samples: 0,
            rows: Vec::new(),
            row: Row::default(),
            next_row_us: 0,
            gaps: Vec::new(),
            clock_back: Vec::new(),
            fps,
            size: (0, 0),
        }
    }

    /// The session's clock, µs since its first sample (what views are scheduled on).
    pub fn clock_us(&self) -> u64 {
        self.clock_us
    }

    /// One sample of the haptic path (every one the link answered).
    pub fn sample(&mut self, p: &FramePose) {
        let t = p.device_us;
        let tip = p.pose.tip_mm();
        // without a centre line there is no anatomy to reach: only the insertion
        let s = match &self.line {
            Some(l) => l.arc_of(tip),
            None => p.pose.insertion_mm,
        };
        self.samples += 1;
        let m = self.anatomy.marks;
        let at = self.clock_us as f64 * 1e-6;
        // the step since the last sample: a gap is time that passed unseen; a clock that went
        // back is a rig that restarted, and the session's clock goes on from where it was
        let (step, dt) = match self.last {
            Some((tl, _)) if t >= tl && t - tl > GAP_US => {
                self.gaps.push((at, (t - tl) as f64 * 1e-6));
                (t - tl, 0)
            }
            Some((tl, _)) if t >= tl => (t - tl, t - tl),
            Some((tl, _)) => {
                self.clock_back.push((at, (tl - t) as f64 * 1e-6));
                (0, 0)
            }
            None => (0, 0),
        };
        self.clock_us += step;
        let since = self.clock_us as f64 * 1e-6;
        if let Some((_, prev)) = self.last
            && dt > 0
        {
            self.path_mm += prev.distance(tip);
        }
        self.last = Some((t, tip));
        if p.contact.in_contact {
            self.contact_us += dt;
            self.force_us += p.force_n * dt as f64;
        }
        if p.force_n > self.params.comfort_n {
            self.above_us += dt;
        }
        self.max_force = self.max_force.max(p.force_n);
        let first = |slot: &mut Option<f64>, hit: bool| {
            if hit && slot.is_none() {
                *slot = Some(since);
            }
        };
        let line = self.line.is_some();
        first(
            &mut self.landmarks.zline_s,
            line && m.junction_known && s >= m.junction_mm,
        );
        let in_stomach = line && s >= m.junction_mm + IN_STOMACH_MM;
        first(&mut self.landmarks.stomach_s, in_stomach);
        first(
            &mut self.landmarks.pylorus_s,
            line && (tip.distance(m.pylorus) <= PYLORUS_REACH_MM || s >= m.pylorus_mm),
        );
        first(
            &mut self.landmarks.duodenum_s,
            line && m.has_duodenum && m.past_pylorus(tip),
        );
        let bend = p.pose.bend_rad.to_degrees();
        self.retro.max_bend_deg = self.retro.max_bend_deg.max(bend);
        self.retroflexed = in_stomach && bend >= self.params.retroflexion_deg;
        if self.retroflexed {
            self.retro_us += dt;
            first(&mut self.retro.first_s, true);
        }
        // the timeline
        self.row.contact |= p.contact.in_contact;
        self.row.force_n = self.row.force_n.max(p.force_n);
        if self.clock_us >= self.next_row_us {
            self.next_row_us = self.clock_us + ROW_US;
            let i = &p.input;
            self.rows.push(Row {
                t_s: since,
                insertion_mm: p.pose.insertion_mm,
                roll_deg: i.roll_rad.to_degrees(),
                ud_deg: i.bend_ud_rad.to_degrees(),
                lr_deg: i.bend_lr_rad.to_degrees(),
                contact: self.row.contact,
                force_n: self.row.force_n,
                redout: self.last_red,
                tip_arc_mm: s,
            });
            self.row = Row::default();
        }
    }

    /// One view of the ID buffer (`width × height` pixels, [`LEGIBLE`] and the other flags),
    /// for the pose of the last sample; `lens_outside`: the lens is past the wall (its
    /// signed distance to it is negative), which red-out counts too.
    pub fn view(&mut self, ids: &[u32], width: u32, height: u32, lens_outside: bool) {
        self.frames += 1;
        self.size = (width, height);
        let flag = 1 | if self.retroflexed { 2 } else { 0 };
        let (mut near, mut outside) = (0u64, 0u64);
        for &v in ids {
            if v == 0 {
                continue;
            }
            near += (v & NEAR != 0) as u64;
            outside += (v & OUTSIDE != 0) as u64;
            if v & LEGIBLE != 0
                && let Some(k) = (v & ID_MASK).checked_sub(1)
                && let Some(s) = self.seen.get_mut(k as usize)
            {
                *s |= flag;
            }
        }
        // the renderer's verdict (render::redout): any pixel too near, or most of the view
        // the wall's outer side, or the lens outside the lumen
        let red =
            near > 0 || crate::contact::lens_through_wall(outside, width, height) || lens_outside;
        self.last_red = red;
        self.red_frames += red as u64;
    }

    /// One line of what the session has done so far, for the daemon's metrics (no coverage:
    /// the daemon draws no ID buffer while the session runs).
    pub fn live_line(&self) -> String {
        let at = |v: Option<f64>| v.map_or("-".to_string(), |t| format!("{t:.1} s"));
        let l = &self.landmarks;
        let total = self.clock_us as f64 * 1e-6;
        format!(
            "metrics: assessment (live; coverage in the report at the end) {total:.1} s of session; reached Z-line {}, stomach {}, pylorus {}, duodenum {}; retroflexion {} ({:.1} s, max bend {:.0} deg); contact {:.1} s; tip path {:.0} mm; force max {:.2} N, {:.1} s above {:.1} N",
            at(l.zline_s),
            at(l.stomach_s),
            at(l.pylorus_s),
            at(l.duodenum_s),
            at(self.retro.first_s),
            self.retro_us as f64 * 1e-6,
            self.retro.max_bend_deg,
            self.contact_us as f64 * 1e-6,
            self.path_mm,
            self.max_force,
            self.above_us as f64 * 1e-6,
            self.params.comfort_n
        )
    }

    /// Every triangle's flags so far (bit 0 seen, bit 1 seen while retroflexed).
    pub fn seen(&self) -> &[u8] {
        &self.seen
    }

    /// The assessment, with `missing` (what the reader found damaged or absent) and the gaps
    /// in the samples added to it.
    pub fn finish(self, file: &str, mut missing: Vec<String>) -> Assessment {
        let a = self.anatomy;
        let mut seen = [0.0; 6];
        let mut cardia_retro = 0.0;
        for (t, f) in self.seen.iter().enumerate() {
            if f & 1 != 0 {
                seen[a.part[t] as usize] += a.area_mm2[t];
            }
            if f & 2 != 0 && a.part[t] == Part::Cardia {
                cardia_retro += a.area_mm2[t];
            }
        }
        let mut coverage = std::collections::BTreeMap::new();
        let measured = self.frames > 0;
        let part = |area: f64, s: f64| Seen {
            area_mm2: area,
            seen_mm2: s,
            fraction: if area > 0.0 { s / area } else { 0.0 },
        };
        for p in a.present().into_iter().filter(|_| measured) {
            coverage.insert(
                p.name().to_string(),
                part(a.total_mm2[p as usize], seen[p as usize]),
            );
        }
        let stomach = |v: &[f64; 6]| {
            Part::ALL
                .iter()
                .filter(|p| p.in_stomach())
                .map(|p| v[*p as usize])
                .sum::<f64>()
        };
        if measured {
            coverage.insert(
                "stomach".into(),
                part(stomach(&a.total_mm2), stomach(&seen)),
            );
        }
        for (at, len) in &self.gaps {
            missing.push(format!(
                "no samples for {len:.2} s from {at:.2} s: nothing of that stretch is assessed"
            ));
        }
        if self.samples == 0 {
            missing.push("no sample decoded: nothing to assess".into());
        }
        let total_s = self.clock_us as f64 * 1e-6;
        for (at, back) in &self.clock_back {
            missing.push(format!(
                "the rig's clock went back {back:.3} s at {at:.2} s (it restarted): the session's time goes on from there"
            ));
        }
        let contact_s = self.contact_us as f64 * 1e-6;
        let cardia_total = a.total_mm2[Part::Cardia as usize];
        let cardia_seen = if cardia_total > 0.0 {
            cardia_retro / cardia_total
        } else {
            0.0
        };
        let period = if self.fps > 0.0 { 1.0 / self.fps } else { 0.0 };
        Assessment {
            file: file.to_string(),
            scene_hash: String::new(),
            complete: missing.is_empty(),
            missing,
            coverage,
            retroflexion: Retroflexion {
                done: self.retro.first_s.is_some(),
                time_s: self.retro_us as f64 * 1e-6,
                cardia_seen,
                cardia_inspected: measured
                    && self.retro.first_s.is_some()
                    && cardia_total > 0.0
                    && cardia_seen >= self.params.cardia_inspected,
                ..self.retro
            },
            time: Times {
                total_s,
                to_pylorus_s: self.landmarks.pylorus_s,
                redout_s: measured.then(|| self.red_frames as f64 * period),
                contact_s,
                path_mm: self.path_mm,
            },
            landmarks: self.landmarks,
            forces: Forces {
                max_n: self.max_force,
                mean_in_contact_n: if self.contact_us > 0 {
                    self.force_us / self.contact_us as f64
                } else {
                    0.0
                },
                above_comfort_s: self.above_us as f64 * 1e-6,
                comfort_n: self.params.comfort_n,
            },
            params: self.params,
            sampling: Sampling {
                width: self.size.0,
                height: self.size.1,
                fps: self.fps,
                frames: self.frames,
                samples: self.samples,
            },
            timeline: self.rows,
            definitions: DEFINITIONS
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
            seen: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{self, Silent};

    #[test]
    fn thresholds_out_of_range_are_refused_naming_the_key() {
        assert!(Params::default().validate().is_ok());
        let mistake = |text: &str| {
            crate::scene::file::Scene::parse("s.toml", text, std::path::Path::new("."))
                .unwrap_err()
                .to_string()
        };
        for (k, bad) in [
            ("comfort_n", "-1.0"),
            ("legible_mm", "0.0"),
            ("legible_deg", "90.0"),
            ("retroflexion_deg", "nan"),
            ("cardia_inspected", "1.5"),
        ] {
            let text = format!("[phantom]\ntriangles = 10000\n[assessment]\n{k} = {bad}\n");
            let e = mistake(&text);
            assert!(e.contains(&format!("[assessment] {k}")), "{k}: {e}");
        }
        let e = mistake("[phantom]\n[assessment]\ncomfort = 2.0\n");
        assert!(e.contains("comfort"), "{e}");
    }

    #[test]
    fn changing_a_threshold_bakes_nothing_again() {
        let at = |extra: &str| {
            let s = crate::scene::file::Scene::parse(
                "s.toml",
                &format!("[phantom]\ntriangles = 10000\n{extra}"),
                std::path::Path::new("."),
            )
            .unwrap();
            crate::scene::source_hash(&s).unwrap()
        };
        let base = at("");
        assert_eq!(
            at("[assessment]\ncomfort_n = 0.5\nlegible_mm = 30.0\n"),
            base
        );
        // while what is baked does change it
        assert_ne!(at("[lapped]\nblend_rings = 2\n"), base);
    }

    /// The poses of a scope held at `insertion_mm`, at these device times (µs).
    fn held(b: &crate::scene::BakedScene, insertion_mm: f64, times: &[u64]) -> Vec<FramePose> {
        let mut scope = crate::scope::Endoscope::new(
            Default::default(),
            &b.meta.centerline,
            b.meta.junction_mm,
        );
        let input = crate::rig::calibration::ScopeInput {
            insertion_mm,
            ..Default::default()
        };
        let pose = scope.pose(&input);
        times
            .iter()
            .map(|&t| FramePose {
                pose,
                contact: Default::default(),
                force_n: 0.0,
                seq: 0,
                device_us: t,
                host_us: 0,
                input,
                region: None,
                case: Default::default(),
                shape: crate::case::Shape::REST,
            })
            .collect()
    }

    #[test]
    fn the_sessions_clock_goes_on_where_the_rigs_goes_back_and_a_gap_is_said() {
        let b = small_phantom();
        let an = Anatomy::of(b);
        let mut a = Assessor::new(&an, &b.meta.centerline, Params::default(), 10.0);
        // 1 s at 1 kHz; the rig restarts (its clock from 0 again) for 0.5 s; 0.3 s unseen;
        // 0.2 s more
        let mut t: Vec<u64> = (0..=1000).map(|k| 5_000_000 + k * 1000).collect();
        t.extend((0..=500).map(|k| k * 1000));
        t.extend((0..=200).map(|k| 800_000 + k * 1000));
        for p in held(b, 300.0, &t) {
            a.sample(&p);
        }
        assert_eq!(a.clock_us(), 1_000_000 + 500_000 + 300_000 + 200_000);
        let r = a.finish("t", Vec::new());
        assert!((r.time.total_s - 2.0).abs() < 1e-9, "{}", r.time.total_s);
        for said in [
            "clock went back 6.000 s at 1.00 s",
            "no samples for 0.30 s from 1.50 s",
        ] {
            assert!(
                r.missing.iter().any(|m| m.contains(said)),
                "{:?}",
                r.missing
            );
        }
        // the timeline's rows go on through both, 10 a second
        assert!(
            (19..=21).contains(&r.timeline.len()),
            "{}",
            r.timeline.len()
        );
        assert!(r.timeline.windows(2).all(|w| w[1].t_s > w[0].t_s));
        // held in the stomach, straight: the Z-line and the stomach at once, no retroflexion
        assert_eq!(r.landmarks.zline_s, Some(0.0));
        assert!(!r.retroflexion.done && r.time.path_mm == 0.0);
    }

    /// A 10k-triangle phantom, baked once for these tests.
    fn small_phantom() -> &'static crate::scene::BakedScene {
        static P: std::sync::OnceLock<crate::scene::BakedScene> = std::sync::OnceLock::new();
        P.get_or_init(|| {
            let s = crate::scene::file::Scene::parse(
                "p.toml",
                "seed = 1\n[phantom]\ntriangles = 10000\n[textures]\nsize = 16\n",
                std::path::Path::new("."),
            )
            .unwrap();
            scene::bake(&s, &Silent).unwrap()
        })
    }

    #[test]
    fn the_parts_cover_the_wall_once_and_follow_the_anatomy() {
        let b = small_phantom();
        let a = Anatomy::of(b);
        // every triangle in one part: the parts' areas add up to the wall's
        let sum: f64 = a.total_mm2.iter().sum();
        let wall: f64 = a.area_mm2.iter().sum();
        assert!((sum - wall).abs() < 1e-6 * wall);
        assert!(a.marks.junction_known && a.marks.pylorus_known && a.marks.has_duodenum);
        // along the line: the oesophagus before the junction, the antrum near the pylorus
        let mean_arc = |p: Part| {
            let (mut s, mut n) = (0.0, 0.0);
            for (t, q) in a.part.iter().enumerate() {
                if *q == p {
                    s += a.unwrap[t].iter().map(|c| c[1] as f64).sum::<f64>() / 3.0;
                    n += 1.0;
                }
            }
            s / n
        };
        let m = a.marks;
        assert!(mean_arc(Part::Oesophagus) < m.junction_mm);
        assert!(mean_arc(Part::Cardia) < mean_arc(Part::Body));
        assert!(mean_arc(Part::Body) < mean_arc(Part::Antrum));
        assert!(mean_arc(Part::Antrum) > m.junction_mm + (m.pylorus_mm - m.junction_mm) / 2.0);
        // every cardia triangle near the junction, every fundus one above its level
        for (t, q) in a.part.iter().enumerate() {
            let c: glam::DVec3 = b.triangles[t]
                .iter()
                .map(|i| glam::DVec3::from(b.vertices[*i as usize].position.map(f64::from)))
                .sum::<glam::DVec3>()
                / 3.0;
            match q {
                Part::Cardia => assert!(c.distance(m.junction) <= anatomy::CARDIA_MM),
                Part::Fundus => {
                    assert!((c - m.junction).dot(m.cranial) > -anatomy::CARDIA_MM)
                }
                Part::Duodenum => assert!(m.past_pylorus(c)),
                _ => {}
            }
        }
    }

    #[test]
    fn a_view_marks_only_legible_pixels_seen_and_red_out_follows_the_renderer() {
        let b = small_phantom();
        let an = Anatomy::of(b);
        let mut a = Assessor::new(&an, &b.meta.centerline, Params::default(), 10.0);
        // 4 × 4 pixels: two legible (triangles 0 and 5), one seen too obliquely (7), one
        // showing the outer side (9), the rest empty
        let mut ids = vec![0u32; 16];
        ids[0] = 1 | LEGIBLE;
        ids[1] = 6 | LEGIBLE;
        ids[2] = 8;
        ids[3] = 10 | OUTSIDE;
        a.view(&ids, 4, 4, false);
        assert_eq!(a.seen()[0] & 1, 1);
        assert_eq!(a.seen()[5] & 1, 1);
        assert_eq!(a.seen()[7], 0);
        assert_eq!(a.seen()[9], 0);
        assert!(!a.last_red);
        // one pixel too near: red-out; most of the view the outer side: red-out too
        ids[4] = 12 | NEAR;
        a.view(&ids, 4, 4, false);
        assert!(a.last_red);
        let mut out = vec![11 | OUTSIDE; 16];
        a.view(&out, 4, 4, false);
        assert!(a.last_red);
        out[..9].fill(0);
        a.view(&out, 4, 4, false);
        assert!(!a.last_red);
        a.view(&out, 4, 4, true);
        assert!(
            a.last_red,
            "the lens outside the lumen is red-out whatever it sees"
        );
        // an index past the wall is ignored, not a panic
        a.view(&[u32::MAX >> 3 | LEGIBLE], 1, 1, false);
        let r = a.finish("t", Vec::new());
        assert_eq!(r.sampling.frames, 6);
        assert!(
            (r.time.redout_s.unwrap() - 0.3).abs() < 1e-9,
            "three red views of six"
        );
        assert!(r.missing.iter().any(|m| m.contains("no sample")));
    }
}
