//! The recorder's start-up (MCAP on its own thread behind a bounded queue) and the checks of
//! its directory that `run` and `check-config` share.

use super::*;

/// The recorder's thread and what it writes to: a file, the live server, or both.
pub(super) struct Recording {
    pub recorder: crate::session::Recorder,
    /// The MCAP file, one per start in `record_dir`, when configured.
    pub path: Option<std::path::PathBuf>,
}

/// The live view (`[foxglove] listen`) as the metrics tell it.
pub(super) enum LiveView {
    Off,
    Serving(Arc<crate::session::websocket::LiveServer>),
    /// Configured, but it could not listen: why.
    Failed(String),
}

impl LiveView {
    pub fn metrics_line(&self) -> Option<String> {
        match self {
            LiveView::Off => None,
            LiveView::Serving(l) => Some(l.metrics_line()),
            LiveView::Failed(e) => Some(format!("metrics: Foxglove live off: {e}")),
        }
    }
}

impl Recording {
    pub fn handle(&self) -> crate::session::RecorderHandle {
        self.recorder.handle.clone()
    }
    /// The handle, when the session goes to a file (for the metrics and STATUS=).
    pub fn recorded(&self) -> Option<crate::session::RecorderHandle> {
        self.path.as_ref().map(|_| self.handle())
    }
}

/// The recorder, when `record_dir` or `[foxglove] listen` is configured, and the live view.
/// A live server that cannot listen (the port taken) is an error in the log and the metrics,
/// not a stop: the rig is served.
pub(super) fn start_recorder(
    cfg: &DaemonConfig,
    calibration: &Calibration,
    scene_hash: String,
) -> Result<(Option<Recording>, LiveView), ServiceError> {
    let view = match cfg.file.foxglove.listen.as_deref() {
        None => LiveView::Off,
        Some(l) => match config::listen_addr(l).and_then(|addr| {
            crate::session::websocket::LiveServer::start(addr, cfg.file.foxglove.backlog)
                .map_err(|e| e.to_string())
        }) {
            Ok(live) => {
                tracing::info!(
                    "Foxglove live on ws://{} (open it in Foxglove: Open connection, Foxglove WebSocket)",
                    live.addr()
                );
                LiveView::Serving(Arc::new(live))
            }
            Err(e) => {
                tracing::error!("{e}; the session goes on without the live view");
                LiveView::Failed(e)
            }
        },
    };
    let live = match &view {
        LiveView::Serving(l) => Some(l.clone()),
        _ => None,
    };
    let path = match &cfg.file.service.record_dir {
        Some(dir) => {
            let dir = cfg.resolve(dir);
            std::fs::create_dir_all(&dir).map_err(|e| {
                ServiceError::Other(format!(
                    "[service] record_dir = {}: cannot create: {e}",
                    dir.display()
                ))
            })?;
            let stamp = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            Some(dir.join(format!("session-{stamp}-{}.mcap", std::process::id())))
        }
        None if live.is_some() => None,
        None => return Ok((None, view)),
    };
    let recorder = crate::session::Recorder::start_live(
        path.as_deref(),
        live.clone(),
        &crate::session::SessionInfo {
            calibration_toml: toml::to_string(calibration).unwrap_or_default(),
            scene_hash,
        },
        65_536,
    )
    .map_err(|e| ServiceError::Other(e.to_string()))?;
    if let Some(path) = &path {
        tracing::info!(path = %path.display(), "recording the session to {}", path.display());
    }
    Ok((Some(Recording { recorder, path }), view))
}

/// What is wrong with a `record_dir`: Err when the daemon cannot record there, Ok(warning)
/// when it will create it, None when it is a directory.
pub(super) fn record_dir_problem(d: &std::path::Path) -> Option<Result<String, String>> {
    match std::fs::metadata(d) {
        Ok(m) if m.is_dir() => None,
        Ok(_) => Some(Err(format!(
            "[service] record_dir = {}: is a file, not a directory: name a directory to record into",
            d.display()
        ))),
        Err(e)
            if matches!(
                e.kind(),
                std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
            ) =>
        {
            // the nearest existing ancestor must be a directory too
            let mut up = d.parent();
            while let Some(p) = up {
                if let Ok(m) = std::fs::metadata(p) {
                    if !m.is_dir() {
                        return Some(Err(format!(
                            "[service] record_dir = {}: {} is a file, so the directory cannot be created",
                            d.display(),
                            p.display()
                        )));
                    }
                    break;
                }
                up = p.parent();
            }
            Some(Ok(format!(
                "record_dir {}: does not exist; the daemon creates it",
                d.display()
            )))
        }
        Err(e) => Some(Err(format!("[service] record_dir = {}: {e}", d.display()))),
    }
}
