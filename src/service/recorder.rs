//! The recorder's start-up (MCAP on its own thread behind a bounded queue) and the checks of
//! its directory that `run` and `check-config` share.

use super::*;

/// One MCAP file per start in `record_dir`, when configured.
pub(super) fn start_recorder(
    cfg: &DaemonConfig,
    calibration: &Calibration,
    scene_hash: String,
) -> Result<Option<(crate::session::Recorder, std::path::PathBuf)>, ServiceError> {
    let Some(dir) = &cfg.file.service.record_dir else {
        return Ok(None);
    };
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
    let path = dir.join(format!("session-{stamp}-{}.mcap", std::process::id()));
    let r = crate::session::Recorder::start(
        &path,
        &crate::session::SessionInfo {
            calibration_toml: toml::to_string(calibration).unwrap_or_default(),
            scene_hash,
        },
        65_536,
    )
    .map_err(|e| ServiceError::Other(e.to_string()))?;
    tracing::info!(path = %path.display(), "recording the session to {}", path.display());
    Ok(Some((r, path)))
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
