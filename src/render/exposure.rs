//! The video processor's automatic exposure (beyond the thesis): a real endoscope's processor
//! meters the picture and sets the gain so that the wall is neither blown out when it comes
//! near the lens nor lost in the dark when the view opens, with a time constant (it follows
//! a change in a fraction of a second, it does not jump).
//!
//! Metering is done on the CPU, on the scene itself, not on the rendered frame (no read-back,
//! no frame of latency): rays from the lens over the picture's field (round or octagonal), centre-weighted, into
//! the wall's BVH (parry3d, as the contact model uses); each ray's wall gets the light the
//! tissue shader gives it (the light at the tip, its falloff, the wall's angle, the mean
//! albedo of the tissue it meets). The gain puts the video signal's weighted median at `key`,
//! unless that would push the bright tenth of the picture (the near wall) past `SIGNAL_PEAK`
//! (a processor's peak metering, which keeps the wall at the lens from blowing out:
//! `twin::signal_target`); `twin::exposure_step` follows it with time constant `tau_s`. Off (the scene does not enable `auto-exposure`), nothing of this is
//! built or run, and the frame uses `RenderOptions::exposure_gain`.

use super::RenderOptions;
use super::twin;
use crate::contact::Wall;
use crate::scene::BakedScene;
use glam::{DAffine3, DVec3};

/// The gain's range (a processor's is limited: in the dark it amplifies noise).
pub const GAIN_MIN: f32 = 0.05;
pub const GAIN_MAX: f32 = 150.0;
/// The most the video signal's bright tenth may reach (0 to 1, gamma-encoded; its median goes
/// to `RenderOptions::exposure_key`).
pub const SIGNAL_PEAK: f32 = 0.82;
/// Rays across the picture's diameter.
const GRID: usize = 13;
/// Rays go no farther than this.
const REACH_MM: f64 = 2000.0;

pub struct AutoExposure {
    /// Unit directions in the tip frame (x right, y down, z forward) and their weights.
    rays: Vec<(DVec3, f64)>,
    light: (f32, f32, f32),
    /// The tissue's mean albedo (linear RGB) and the ambient's luminance.
    albedo: [f32; 3],
    /// Above the Z-line the oesophagus's albedo (paler than the stomach's: a processor that
    /// metered it as stomach blew the oesophagus out), by each ray's hit along the centre
    /// line: the projector, the junction's arc and the other tissue's albedo.
    zline: Option<(crate::scene::centerline::LineProjector, f64, [f32; 3])>,
    /// The wet sheen's strength and shininess (the bright wall facing the lens).
    sheen: (f32, f32),
    ambient: f32,
    key: f32,
    tau_s: f32,
    gain: f32,
    last_t: Option<f64>,
}

impl AutoExposure {
    pub fn new(scene: &BakedScene, o: &RenderOptions) -> Self {
        let aspect = o.width as f64 / o.height as f64;
        let tan_y = (o.fov_x_deg.to_radians() / 2.0).tan() / aspect;
        // what the picture shows: the vignette's field (round or octagonal), or without one
        // the whole frame
        let vignette = scene.meta.effects.has(crate::scene::file::Effect::Vignette);
        let radius = if vignette {
            (o.vignette_radius as f64).min(aspect).max(0.1)
        } else {
            (aspect * aspect + 1.0).sqrt()
        };
        let octagon = vignette && o.octagon;
        let across = if octagon {
            (radius * twin::OCTAGON_WIDTH as f64).min(aspect)
        } else {
            radius
        };
        let mut rays = Vec::new();
        for j in 0..GRID {
            for i in 0..GRID {
                let p = [
                    ((i as f64 + 0.5) / GRID as f64 * 2.0 - 1.0) * across,
                    ((j as f64 + 0.5) / GRID as f64 * 2.0 - 1.0) * radius,
                ];
                let r = twin::field_radius([p[0] as f32, p[1] as f32], octagon) as f64;
                if r > radius || p[0].abs() > aspect || p[1].abs() > 1.0 {
                    continue;
                }
                // centre-weighted: the middle counts twice the rim
                let w = 2.0 - r / radius;
                rays.push((DVec3::new(p[0] * tan_y, p[1] * tan_y, 1.0).normalize(), w));
            }
        }
        let m = &scene.meta.material;
        let lum = |c: [f32; 3]| twin::luminance(c.map(f64::from)) as f32;
        let tint = |c: [f32; 3]| std::array::from_fn(|k| c[k] * m.diffuse[k]);
        let albedo = tint(
            scene
                .texture(m.tissue_texture(&scene.meta.effects))
                .map(|t| mean_colour(&t.rgba))
                .unwrap_or([0.5; 3]),
        );
        let zline = match (
            scene.meta.effects.has(crate::scene::file::Effect::Zline),
            scene.meta.zline.mode,
            scene.meta.stats.zline_position_mm,
        ) {
            (true, crate::scene::zline::ZlineMode::Arc, Some(at)) => {
                let line = &scene.meta.centerline;
                let origin = line.points.first().copied().unwrap_or_default();
                let oesophagus = tint(
                    scene
                        .texture(crate::scene::textures::OESOPHAGUS)
                        .map(|t| mean_colour(&t.rgba))
                        .unwrap_or([0.5; 3]),
                );
                crate::scene::centerline::LineProjector::new(line, origin)
                    .map(|p| (p, at, oesophagus))
            }
            _ => None,
        };
        Self {
            zline,
            rays,
            light: (o.light_intensity, o.light_near_mm, o.light_ref_mm),
            albedo,
            sheen: (m.sheen, m.sheen_shininess),
            ambient: lum(m.ambient),
            key: o.exposure_key,
            tau_s: o.exposure_tau_s,
            gain: 1.0,
            last_t: None,
        }
    }

    /// What the lens sees from this pose, before any gain: each ray's radiance (linear RGB)
    /// and its weight.
    pub fn meter(&self, wall: &Wall, world_from_tip: &DAffine3) -> Vec<([f32; 3], f64)> {
        let from = world_from_tip.translation;
        self.rays
            .iter()
            .map(|(dir, w)| {
                let d = world_from_tip.matrix3 * *dir;
                let l = match wall.cast(from, d, REACH_MM) {
                    Some((t, n)) => {
                        let (i, near, reference) = self.light;
                        let cos = n.dot(d).abs() as f32;
                        let (sheen, eta) = self.sheen;
                        let albedo = match &self.zline {
                            Some((line, at, oesophagus)) => {
                                let s = line.arc_of(from + d * t) - at;
                                // the Z-line's own blend is a few mm: a ray's side is enough
                                let w = twin::smoothstep(-10.0, 10.0, s as f32);
                                std::array::from_fn(|k| {
                                    oesophagus[k] + (self.albedo[k] - oesophagus[k]) * w
                                })
                            }
                            None => self.albedo,
                        };
                        let light = i * twin::falloff(t as f32, near, reference);
                        albedo.map(|a| a * self.ambient + light * (a * cos + sheen * cos.powf(eta)))
                    }
                    None => [0.0; 3],
                };
                (l, *w)
            })
            .collect()
    }

    /// Meter this pose and follow the gain toward it; `t_s` the frame's session time. A frame
    /// without a time (a single render, a test) or the first one starts at its target.
    pub fn update(
        &mut self,
        wall: Option<&Wall>,
        world_from_tip: &DAffine3,
        t_s: Option<f64>,
    ) -> f32 {
        let samples = wall
            .map(|w| self.meter(w, world_from_tip))
            .unwrap_or_default();
        let target = twin::signal_target(&samples, self.key, SIGNAL_PEAK, GAIN_MIN, GAIN_MAX);
        self.gain = match (self.last_t, t_s) {
            (Some(t0), Some(t)) => {
                twin::exposure_step(self.gain, target, (t - t0) as f32, self.tau_s)
            }
            _ => target,
        };
        self.last_t = t_s;
        self.gain
    }

    /// The next update starts at its target (no time constant from the last frame).
    pub fn settle(&mut self) {
        self.last_t = None;
    }

    /// The gain of the last frame.
    pub fn gain(&self) -> f32 {
        self.gain
    }
}

/// Mean colour of sRGB texels, linear.
fn mean_colour(rgba: &[u8]) -> [f32; 3] {
    let n = rgba.len() / 4;
    if n == 0 {
        return [0.5; 3];
    }
    let step = (n / 4096).max(1);
    let mut sum = [0.0f64; 3];
    let mut count = 0;
    for p in rgba.chunks_exact(4).step_by(step) {
        for k in 0..3 {
            sum[k] += twin::srgb_to_linear(p[k] as f64 / 255.0);
        }
        count += 1;
    }
    sum.map(|s| (s / count as f64) as f32)
}
