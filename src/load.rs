//! A daemon configuration's scene and calibration, had from one place by the daemon, `report`,
//! `replay`, `render` and the assessment of a recording: the scene file (or mesh, or phantom)
//! it names, its cache loaded when it matches the source and baked (and written) when it does
//! not, and the rig's calibration.

use crate::rig::calibration::Calibration;
use crate::scene::file::Scene;
use crate::scene::{self, BakedScene, cache};
use crate::service::config::DaemonConfig;
use crate::service::notify::Notifier;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The daemon's configuration or the scene file: both are read one way.
    #[error(transparent)]
    Config(#[from] crate::scene::file::ConfigError),
    #[error(transparent)]
    Bake(#[from] scene::BakeError),
    #[error(transparent)]
    Calibration(#[from] crate::rig::calibration::CalibrationError),
    #[error("collision wall: {0}")]
    Wall(#[from] crate::contact::WallError),
    #[error("{0}")]
    Other(String),
}

/// The scene a configuration names (not yet baked).
pub fn scene_of(cfg: &DaemonConfig) -> Result<Scene, ServiceError> {
    let s = &cfg.file.scene;
    Ok(Scene::from_source(&s.source, s.triangles, &cfg.base_dir)?)
}

/// The hash of the configuration's scene source (what its cache and its recordings carry),
/// without baking or loading it.
pub fn scene_hash(cfg: &DaemonConfig) -> Result<u64, ServiceError> {
    Ok(scene::source_hash(&scene_of(cfg)?)?)
}

/// Whether what loads a scene will draw it: the visible sets are baked only for a scene that is
/// drawn or cached (a cache serves the daemon too).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Drawn {
    Yes,
    No,
}

/// Load the cache when it matches the scene; bake (and write the cache) when it does not.
/// Returns the scene and a line saying which happened.
pub fn load_scene(
    cfg: &DaemonConfig,
    notifier: &Notifier,
    drawn: Drawn,
) -> Result<(BakedScene, String), ServiceError> {
    let scene = scene_of(cfg)?;
    let hash = scene::source_hash(&scene)?;
    let cache_path = cfg.file.scene.cache.as_ref().map(|c| cfg.resolve(c));
    if let Some(p) = &cache_path {
        let t = Instant::now();
        match cache::load(p, Some(hash)) {
            Ok(b) => {
                let line = format!(
                    "scene {}: {} triangles, loaded from {} in {:.0} ms",
                    b.meta.stats.source,
                    b.triangles.len(),
                    p.display(),
                    t.elapsed().as_secs_f64() * 1e3
                );
                return Ok((b, line));
            }
            Err(e) => tracing::info!("{e}; baking the scene"),
        }
    }
    struct Log<'a>(&'a Notifier);
    impl scene::Progress for Log<'_> {
        fn stage(&self, i: usize, name: &'static str) {
            self.0.status(&format!(
                "baking the scene: {name} ({}/{})",
                i + 1,
                scene::STAGES.len()
            ));
        }
        fn done(&self, i: usize, name: &'static str, ms: f64) {
            tracing::info!("bake {}/{} {name}: {ms:.0} ms", i + 1, scene::STAGES.len());
        }
    }
    let t = Instant::now();
    let sets = drawn == Drawn::Yes || cache_path.is_some();
    let baked = if sets {
        scene::bake(&scene, &Log(notifier))?
    } else {
        scene::bake_undrawn(&scene, &Log(notifier))?
    };
    let mut line = format!(
        "scene {}: {} triangles, baked in {:.1} s{}",
        baked.meta.stats.source,
        baked.triangles.len(),
        t.elapsed().as_secs_f64(),
        if sets {
            ""
        } else {
            " (without the visible sets: nothing is drawn)"
        }
    );
    if let Some(p) = &cache_path {
        match cache::save(p, &baked) {
            Ok(()) => line.push_str(&format!("; cache written to {}", p.display())),
            Err(e) => tracing::warn!("{e}; running without a cache"),
        }
    }
    Ok((baked, line))
}

pub fn calibration_of(cfg: &DaemonConfig) -> Result<Calibration, ServiceError> {
    Ok(match &cfg.file.rig.calibration {
        Some(p) => Calibration::load(&cfg.resolve(p))?,
        None => Calibration::example(),
    })
}
