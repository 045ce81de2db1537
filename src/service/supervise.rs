//! Supervision on the main thread: signals, systemd's watchdog fed only while both loops move,
//! STATUS= and the metrics, until a stop, the deadline or the rig thread's end.

use super::*;

/// The main thread's loop until SIGTERM, SIGINT, the deadline or the rig thread's end (true:
/// it ended on its own): the watchdog fed only while both loops move, STATUS= refreshed with
/// it (a recording that stopped on a write error says so there), metrics every
/// `metrics_every_s` and on SIGUSR1.
pub(super) async fn supervise(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    notifier: &Notifier,
    (started, probe, haptic, frame, recording): (
        Instant,
        &LinkProbe,
        &Mutex<HapticStats>,
        &FrameThread,
        Option<&crate::session::RecorderHandle>,
    ),
    live: &LiveView,
    rig_done: &mut tokio::sync::oneshot::Receiver<()>,
) -> bool {
    use tokio::signal::unix::{SignalKind, signal};
    let snapshot = |uptime: f64| {
        let link = probe.snapshot.lock().map(|s| s.clone()).unwrap_or_default();
        let h = haptic.lock().map(|h| *h).unwrap_or_default();
        let fs = frame.stats.lock().map(|s| s.clone()).unwrap_or_default();
        let mut lines = metrics_lines(
            &link,
            &h,
            frame.turns.load(Relaxed),
            &fs,
            probe.stale_us.load(Relaxed) / 1000,
            uptime,
        );
        if let Some(r) = recording {
            lines.push(r.status().metrics_line());
        }
        lines.extend(live.metrics_line());
        if let Some(l) = frame.assessment.as_ref().and_then(|l| l.lock().ok()) {
            lines.push(l.clone());
        }
        lines
    };
    let (Ok(mut term), Ok(mut int), Ok(mut usr1)) = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
        signal(SignalKind::user_defined1()),
    ) else {
        tracing::error!("cannot install signal handlers; stopping");
        return false;
    };
    let metrics_every = cfg.file.service.metrics_every_s;
    let deadline = opts
        .seconds
        .map(|s| tokio::time::Instant::now() + Duration::from_secs_f64(s));
    let beat = notifier
        .watchdog_period()
        .map(|w| w / 2)
        .unwrap_or(Duration::from_secs(1))
        .min(Duration::from_secs(1));
    // the first look one beat after the baseline (an interval's first tick is immediate)
    let mut tick = tokio::time::interval_at(tokio::time::Instant::now() + beat, beat);
    let mut liveness = Liveness::default();
    liveness.check(probe.ticks.load(Relaxed), frame.turns.load(Relaxed));
    let mut last_metrics = Instant::now();
    // the link serves from before the renderer started: the first rate counts from here
    let mut last_samples = (
        probe
            .snapshot
            .lock()
            .map(|s| s.counters.samples)
            .unwrap_or(0),
        Instant::now(),
    );
    loop {
        let until_deadline = async {
            match deadline {
                Some(d) => tokio::time::sleep_until(d).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = term.recv() => { tracing::info!("SIGTERM: stopping"); return false; }
            _ = int.recv() => { tracing::info!("SIGINT: stopping"); return false; }
            _ = until_deadline => return false,
            _ = &mut *rig_done => {
                // the rig thread ended on its own: only a panic does that
                tracing::error!("the rig task stopped; stopping");
                return true;
            }
            _ = usr1.recv() => {
                for l in snapshot(started.elapsed().as_secs_f64()) { println!("{l}"); }
            }
            _ = tick.tick() => {
                let (ticks, f) = (probe.ticks.load(Relaxed), frame.turns.load(Relaxed));
                if liveness.check(ticks, f) {
                    notifier.watchdog();
                } else {
                    tracing::warn!(rig_ticks = ticks, frames = f, "a loop made no progress (rig ticks {ticks}, frames {f}): the watchdog is not fed");
                }
                let samples = probe.snapshot.lock().map(|s| s.counters.samples).unwrap_or(0);
                let rate = (samples.saturating_sub(last_samples.0)) as f64 / last_samples.1.elapsed().as_secs_f64().max(1e-3);
                last_samples = (samples, Instant::now());
                let link = probe.describe.lock().map(|d| d.clone()).unwrap_or_default();
                let h = haptic.lock().map(|h| *h).unwrap_or_default();
                let state = if probe.up.load(Relaxed) { "up" } else { "not up" };
                let rec = recording
                    .and_then(|r| r.failed())
                    .map(|e| format!("; recording stopped: {e}"))
                    .unwrap_or_default();
                notifier.status(&format!("rig {state} on {link}: {rate:.0} samples/s, {} touches, {} samples in contact{rec}", h.touches, h.in_contact));
                if metrics_every > 0.0 && last_metrics.elapsed().as_secs_f64() >= metrics_every {
                    last_metrics = Instant::now();
                    for l in snapshot(started.elapsed().as_secs_f64()) { tracing::info!("{l}"); }
                }
            }
        }
    }
}
