//! `endobridge check-config`: a configuration loaded, its scene and calibration had, and
//! what would not work said, key by key, without starting anything.

use super::*;
use crate::load::{calibration_of, scene_of};

/// What `check-config` found: facts, warnings (the daemon will run) and errors (it will not).
#[derive(Clone, Debug, Default)]
pub struct CheckReport {
    pub ok: Vec<String>,
    pub warnings: Vec<String>,
    pub errors: Vec<String>,
}

/// Validate a configuration file, its calibration and its scene without starting anything.
/// Every problem is collected, not only the first.
pub fn check_config(path: &std::path::Path) -> CheckReport {
    let mut r = CheckReport::default();
    // every mistake of the file, and then the rest checked as far as the file was read
    let (cfg, errors) = match DaemonConfig::load_all(path) {
        Ok(read) => read,
        Err(e) => {
            r.errors.push(e.to_string());
            return r;
        }
    };
    let read_whole = errors.is_empty();
    if read_whole {
        r.ok.push(format!("{}: configuration valid", path.display()));
    }
    r.errors.extend(
        errors
            .into_iter()
            .map(|e| format!("{}: {e}", path.display())),
    );
    let Some(cfg) = cfg else {
        return r;
    };
    let rest = check_loaded(&cfg);
    // of a file with mistakes, what the rest finds "ok" may be a default the file never set:
    // only its problems are said
    if read_whole {
        r.ok.extend(rest.ok);
    }
    r.warnings.extend(rest.warnings);
    r.errors.extend(rest.errors);
    r
}

/// [`check_config`] of a configuration once read: its warnings, calibration, scene, cache,
/// rig and record_dir.
pub(super) fn check_loaded(cfg: &DaemonConfig) -> CheckReport {
    let mut r = CheckReport::default();
    r.warnings.extend(cfg.warnings.iter().cloned());
    match calibration_of(cfg) {
        Ok(c) => r.ok.push(format!("calibration: {}", c.rig)),
        Err(e) => r.errors.push(e.to_string()),
    }
    match scene_of(cfg) {
        Err(e) => r.errors.push(e.to_string()),
        Ok(scene) => {
            if scene.file.mesh.is_some() {
                match scene::read_source(&scene) {
                    Ok(src) => r.ok.push(format!(
                        "scene: {} ({} triangles)",
                        src.name,
                        src.mesh.triangles.len()
                    )),
                    Err(e) => r.errors.push(format!("scene {}: {e}", scene.name)),
                }
            } else {
                let n = scene.file.phantom.clone().unwrap_or_default().triangles;
                r.ok.push(format!("scene: the built-in phantom ({n} triangles)"));
            }
            if let (Ok(hash), Some(c)) = (scene::source_hash(&scene), &cfg.file.scene.cache) {
                let p = cfg.resolve(c);
                if !p.exists() {
                    r.warnings.push(format!(
                        "cache {}: absent; the daemon bakes the scene at start",
                        p.display()
                    ));
                    if p.parent()
                        .is_some_and(|d| !d.as_os_str().is_empty() && !d.exists())
                    {
                        r.warnings.push(format!(
                            "cache {}: its folder does not exist; the bake will not be kept",
                            p.display()
                        ));
                    }
                } else {
                    match cache::load(&p, Some(hash)) {
                        Ok(_) => {
                            r.ok.push(format!("cache {}: matches the scene", p.display()))
                        }
                        Err(e) => r.warnings.push(format!("{e}; the daemon rebakes at start")),
                    }
                }
            }
        }
    }
    let rig = &cfg.file.rig;
    match rig.transport {
        TransportKind::Serial => {
            if std::path::Path::new(&rig.device).exists() {
                r.ok.push(format!("rig: serial {} @ {}", rig.device, rig.baud));
            } else {
                r.warnings.push(format!(
                    "rig: {} does not exist now; the daemon waits for it",
                    rig.device
                ));
            }
        }
        TransportKind::Udp => {
            let signed = if rig.udp_key.is_some() {
                ", signed (SPEC.md §9)"
            } else {
                ""
            };
            r.ok.push(format!(
                "rig: udp {} ↔ {}{signed}",
                rig.udp_bind, rig.udp_peer
            ));
            let open = rig
                .udp_bind
                .parse::<std::net::SocketAddr>()
                .is_ok_and(|a| !a.ip().is_loopback());
            if open && rig.udp_key.is_none() {
                r.warnings.push(format!(
                    "[rig] udp_bind = {:?} is not a loopback address and no udp_key_file is set: \
                     anyone on that network can send samples and move the motors (set \
                     [rig] udp_key_file, SPEC.md §9; {})",
                    rig.udp_bind,
                    config::MAKE_A_KEY
                ));
            }
        }
        TransportKind::Can => r.ok.push(format!("rig: CAN {}", rig.can)),
        TransportKind::Hid => r.ok.push(format!(
            "rig: USB HID {:04x}:{:04x}",
            rig.hid_vendor, rig.hid_product
        )),
    }
    if let Some(k) = &rig.udp_key_file {
        let path = cfg.resolve(k);
        r.warnings
            .extend(config::key_file_mode_warning("[rig] udp_key_file", &path));
        if rig.transport != TransportKind::Udp {
            r.warnings.push(format!(
                "[rig] udp_key_file = {}: unused, the rig's transport is {} (only UDP links are signed)",
                path.display(),
                format!("{:?}", rig.transport).to_lowercase()
            ));
        }
    }
    if let Some(d) = &cfg.file.service.record_dir {
        match record_dir_problem(&cfg.resolve(d)) {
            Some(Ok(w)) => r.warnings.push(w),
            Some(Err(e)) => r.errors.push(e),
            None => {}
        }
    }
    r
}
