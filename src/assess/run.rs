//! A recording assessed (issue 14): its received bytes through the daemon's own haptic path
//! on the recording's clock (as `endobridge replay` does, so the poses, contacts and forces are
//! the ones the session had), every sample into the [`Assessor`], and at `fps` of session
//! time the ID buffer drawn from the pose of the moment. One scene and one ID buffer serve
//! any number of recordings ([`Assessing::recording`]); each gets a fresh haptic path with
//! the calibration it recorded.

use super::{Anatomy, Assessment, Assessor};
use crate::load;
use crate::render::idbuffer::{IdBuffer, IdLimits};
use crate::scene::BakedScene;
use crate::service::{config::DaemonConfig, haptic::haptic_path, notify::Notifier};
use anyhow::{Context, Result};
use std::path::Path;

/// How the coverage is sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Views a second of session time (0: no coverage, the other metrics only).
    pub fps: f64,
    /// The ID buffer's size.
    pub width: u32,
    pub height: u32,
}

impl Default for Options {
    /// The cheapest of those measured whose coverage stays within one percentage point of
    /// the finest sampling (640×512 at 120 views a second) on three simulated sessions on the
    /// phantom (docs/PERFORMANCE.md, "What coverage costs"): the rate matters far more than
    /// the size.
    fn default() -> Self {
        Self {
            fps: 20.0,
            width: 160,
            height: 128,
        }
    }
}

/// The thresholds of the configuration's scene, read from its file (a cache may have been
/// baked before they changed: they are not part of the bake), or None for a scene that is a
/// cache alone.
pub fn thresholds(cfg: &DaemonConfig) -> Option<super::Params> {
    let s = load::scene_of(cfg).ok()?;
    let from_file = s.file.mesh.is_some() || s.file.phantom.is_some();
    from_file.then_some(s.file.assessment)
}

/// A scene loaded for assessing, and its ID buffer.
pub struct Assessing {
    pub cfg: DaemonConfig,
    pub baked: BakedScene,
    pub anatomy: Anatomy,
    pub options: Options,
    /// How the scene was had (loaded from its cache, baked).
    pub how: String,
    ids: Option<IdBuffer>,
    /// Why there is no coverage (no GPU adapter), when there is none.
    pub no_coverage: Option<String>,
    params: super::Params,
}

impl Assessing {
    /// Load (or bake) the configuration's scene and open the ID buffer. Without a GPU
    /// adapter the other metrics are still assessed and each report says why coverage is not.
    pub fn new(cfg: DaemonConfig, options: Options) -> Result<Self> {
        // (its ID buffer draws every triangle: no visible sets)
        let (baked, how) = load::load_scene(&cfg, &Notifier::default(), load::Drawn::No)?;
        Ok(Self::with_scene(cfg, baked, how, options))
    }

    /// [`Self::new`] with the scene already loaded.
    pub fn with_scene(cfg: DaemonConfig, baked: BakedScene, how: String, options: Options) -> Self {
        let anatomy = Anatomy::of(&baked);
        Self::with_parts(cfg, baked, anatomy, how, options)
    }

    /// [`Self::with_scene`] with the scene's parts already found (the daemon's, whose live
    /// assessment found them at its start).
    pub fn with_parts(
        cfg: DaemonConfig,
        baked: BakedScene,
        anatomy: Anatomy,
        how: String,
        options: Options,
    ) -> Self {
        let params = thresholds(&cfg).unwrap_or(baked.meta.assessment);
        let (ids, no_coverage) = if options.fps > 0.0 {
            // red-out as the daemon's renderer decides it: the wall nearer than the scope's
            // radius
            let limits = IdLimits {
                legible_mm: params.legible_mm,
                legible_deg: params.legible_deg,
                collision_mm: cfg.file.scope.radius_mm,
                ..Default::default()
            };
            match IdBuffer::new(&baked, options.width, options.height, limits) {
                Ok(b) => (Some(b), None),
                Err(e) => (None, Some(format!("coverage not measured: {e}"))),
            }
        } else {
            (None, Some("coverage not measured: --fps 0".into()))
        };
        Self {
            cfg,
            baked,
            anatomy,
            options,
            how,
            ids,
            no_coverage,
            params,
        }
    }

    /// The GPU the ID buffer runs on, if any.
    pub fn adapter(&self) -> Option<&str> {
        self.ids.as_ref().map(|b| b.adapter.as_str())
    }

    /// Assess one recording (MCAP, or a raw `.bin` stream at 1 kHz). Fails only when the
    /// file cannot be read at all or holds no recording; damage is reported in
    /// [`Assessment::missing`]. `progress` is told the pieces replayed.
    pub fn recording(
        &mut self,
        path: &Path,
        progress: Option<&indicatif::ProgressBar>,
    ) -> Result<Assessment> {
        use crate::session::Source;
        let name = path.display().to_string();
        let mut missing = Vec::new();
        let source = Source::read(path)?;
        if let Source::Mcap(r) = &source {
            missing.extend(r.health.lines(&name).iter().map(|l| l.trim().to_string()));
        }
        let (meta, pieces) = (source.metadata(), source.pieces());
        if let Some(pb) = progress {
            pb.set_length(pieces as u64);
            pb.set_position(0);
        }
        if pieces == 0 {
            // what the reader found is the reason
            let why = missing.join("; ");
            anyhow::bail!(
                "{name}: no received bytes in it: nothing to assess{}",
                if why.is_empty() {
                    String::new()
                } else {
                    format!(" ({why})")
                }
            );
        }
        let cal = match source.recorded_calibration() {
            Some(t) => {
                crate::rig::calibration::Calibration::parse(&format!("{name} (calibration)"), t)
                    .with_context(|| format!("{name}: its recorded calibration does not parse"))?
            }
            None => {
                if matches!(source, Source::Mcap(_)) {
                    missing.push(format!(
                        "{name} records no calibration: the configuration's is used"
                    ));
                }
                load::calibration_of(&self.cfg)?
            }
        };
        let here = format!("{:016x}", self.baked.meta.input_hash);
        if let Some(h) = meta.get("scene_hash")
            && !h.is_empty()
            && *h != here
        {
            missing.push(format!(
                "{name} was recorded on scene {h}, assessed on scene {here}: the coverage and landmarks are of this scene"
            ));
        }
        if let Some(why) = &self.no_coverage {
            missing.push(why.clone());
        }
        let mut haptic = haptic_path(&self.cfg, &self.baked, cal)?;
        let wall = haptic.probe.wall.clone();
        let fps = if self.ids.is_some() {
            self.options.fps
        } else {
            0.0
        };
        let mut a = Assessor::new(&self.anatomy, &self.baked.meta.centerline, self.params, fps);
        let link = crate::rig::link::LinkConfig {
            stale_after_us: self.cfg.file.rig.stale_after_ms * 1000,
            sample_rate_hz: self.cfg.file.rig.sample_rate_hz,
            ..Default::default()
        };
        let every_us = if fps > 0.0 {
            (1e6 / fps).round().max(1.0) as u64
        } else {
            u64::MAX
        };
        let mut next_us: Option<u64> = None;
        let mut view_error: Option<String> = None;
        let ids = &mut self.ids;
        let mut on_frame = |ctx: crate::rig::transport::FrameContext| {
            let sample = matches!(
                ctx.frame.message,
                endobridge_protocol::Message::RigSample(_)
            );
            let answer = haptic.answer(&ctx);
            if let (true, Some(p)) = (sample, haptic.last) {
                a.sample(&p);
                // on the session's clock (which goes on where the rig's restarts)
                let now = a.clock_us();
                let due = next_us.is_none_or(|n| now >= n);
                if due && let Some(b) = ids.as_mut() {
                    // the next view a period on from this one's slot (not from this sample:
                    // the views keep their rate on a clock whose samples jitter)
                    let slot = next_us.unwrap_or(now);
                    next_us = Some(slot.max(now.saturating_sub(every_us)) + every_us);
                    match b.view(&p.pose.world_from_tip) {
                        Ok(v) => {
                            let (w, h) = b.size();
                            let outside = wall
                                .nearest(
                                    p.pose.world_from_tip.translation,
                                    crate::contact::Method::Exact,
                                    f64::MAX,
                                )
                                .is_some_and(|hit| hit.distance_mm < 0.0);
                            a.view(&v, w, h, outside);
                        }
                        Err(e) => {
                            if view_error.is_none() {
                                view_error = Some(e.to_string());
                            }
                        }
                    }
                }
            }
            answer
        };
        // the pieces counted as they go (the progress bar's position)
        let counted = |k: usize| {
            if let Some(pb) = progress
                && k % 256 == 0
            {
                pb.set_position(k as u64);
            }
        };
        let r = crate::service::replay::replay(
            source.chunks().enumerate().map(|(k, c)| {
                counted(k);
                c
            }),
            link,
            &mut on_frame,
            false,
        );
        if let Some(pb) = progress {
            pb.set_position(pieces as u64);
        }
        if let Some(e) = view_error {
            missing.push(format!("some views of the ID buffer failed: {e}"));
        }
        let c = r.counters;
        if c.decode_errors > 0 {
            missing.push(format!(
                "{} frames did not decode ({} with a bad CRC): their samples are not assessed",
                c.decode_errors, c.crc_errors
            ));
        }
        if c.sequence_gaps > 0 {
            missing.push(format!(
                "{} sequence gaps: samples the rig sent never arrived",
                c.sequence_gaps
            ));
        }
        if c.frames == 0 {
            anyhow::bail!(
                "{name}: nothing in it decodes as the rig's frames ({} bytes): not a recording of a session",
                source.bytes()
            );
        }
        let seen = a.seen().to_vec();
        let mut out = a.finish(&name, missing);
        out.seen = seen;
        out.scene_hash = format!("{:016x}", self.baked.meta.input_hash);
        Ok(out)
    }
}
