//! `endobridge run` (the daemon) and `endobridge check-config`.

use super::*;

pub(crate) fn run_daemon(
    config: &Path,
    device: Option<String>,
    seconds: Option<f64>,
) -> Result<()> {
    use endobridge::service::{self, RunOptions, config::DaemonConfig};
    let cfg = DaemonConfig::load(config)?;
    let report = service::run(
        &cfg,
        &RunOptions {
            seconds,
            device,
            ..Default::default()
        },
    )?;
    for l in service::metrics_lines(
        &report.link,
        &report.haptic,
        report.frames,
        &report.frame,
        report.stale_ms,
        report.uptime_s,
    ) {
        println!("{l}");
    }
    if let Some(l) = &report.assessment {
        println!("{l}");
    }
    if let Some((p, n)) = &report.recorded {
        println!("recorded {n} events to {}", p.display());
    }
    Ok(())
}

pub(crate) fn check_config(file: &Path) -> Result<()> {
    let r = endobridge::service::check_config(file);
    for l in &r.ok {
        println!("ok       {l}");
    }
    for l in &r.warnings {
        println!("warning  {l}");
    }
    for l in &r.errors {
        println!("error    {l}");
    }
    if !r.errors.is_empty() {
        bail!("{}: {} error(s)", file.display(), r.errors.len());
    }
    Ok(())
}
