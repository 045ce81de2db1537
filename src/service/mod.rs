//! The daemon (`endobridge run --config FILE`): the scene loaded (or baked), the rig link with
//! the haptic path inside its task, the newest pose published for the frame loop, systemd's
//! notify protocol, metrics, and a graceful stop. Everything here is IO and wiring; what it
//! computes lives in the pure modules.
//!
//! Threads: the rig link has its own OS thread and single-threaded tokio runtime, at
//! SCHED_FIFO where the system grants it ([`spawn_link`]): decode → kinematics → contact →
//! encode → write, no await in between but the write, never queued behind anything else. The
//! frame loop owns one OS thread and reads the newest [`haptic::FramePose`] from a `watch`
//! channel; it renders headless, presents in a window (the `window` feature), or, without a
//! renderer, only consumes the poses. The main thread runs signals, the watchdog, STATUS= and
//! the metrics. The recorder writes on its own thread behind a bounded queue.
//!
//! One file a role: `rig_thread.rs` (the link's thread, its priority and CPU), `frames.rs`
//! (the frame thread, the renderer's start-up, the window), `recorder.rs`, `live.rs` (the
//! live assessment, the session's report at the stop), `supervise.rs` (signals, the watchdog,
//! STATUS=, the metrics' schedule), `metrics.rs` (what was measured and its lines), `check.rs`
//! (`check-config`); here `run` wires them. The scene and calibration come from
//! [`crate::load`], the daemon's configuration file from [`config`].

mod check;
pub mod config;
pub mod cpus;
mod foxglove;
mod frames;
pub mod haptic;
mod live;
mod metrics;
pub mod notify;
mod recorder;
pub mod replay;
mod rig_thread;
mod supervise;

pub use crate::load::ServiceError;
use crate::load::{calibration_of, load_scene};
pub use check::{CheckReport, check_config};
use foxglove::*;
pub use frames::FrameStats;
use frames::*;
use haptic::haptic_path;
use live::*;
pub use metrics::{Liveness, RunReport, metrics_lines};
use recorder::*;
use rig_thread::*;
pub use rig_thread::{LinkParts, RigThread, spawn_link};
use supervise::supervise;
#[cfg(feature = "demo")]
pub mod tour;

use crate::rig::calibration::Calibration;
use crate::rig::link::{Backoff, LinkConfig};
use crate::rig::transport::{
    LinkProbe, LinkReport, PathWatch, SerialTransport, UdpTransport, run_link_probed,
};
use crate::scene::{self, BakedScene, cache};
use crate::scope::Endoscope;
use config::{DaemonConfig, TransportKind};
use endobridge_stats::LatencyHistogram;
use haptic::{FramePose, HapticPath, HapticStats};
use notify::Notifier;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The poses the haptic path publishes, each with when it was published, for the threads that
/// follow them: the frames, the window, the live assessment and the Foxglove channels.
type Poses = tokio::sync::watch::Receiver<Option<(FramePose, Instant)>>;

/// The newest pose since the last look, if one came. It is copied out at once: the watch's
/// lock is held for the copy alone, never while the pose is used (the rig thread's send waits
/// on it).
fn newest(poses: &mut Poses) -> Option<(FramePose, Instant)> {
    if poses.has_changed().unwrap_or(false) {
        *poses.borrow_and_update()
    } else {
        None
    }
}

/// Start logging: to journald when systemd connected our output to it (the fields, such as
/// `seq` or `stale_after_ms`, become journal fields), to stderr otherwise, through a
/// non-blocking writer (a slow terminal or pipe never holds up the rig thread: a line is
/// dropped first). `RUST_LOG` (e.g. `RUST_LOG=endobridge::rig=debug`) filters; without it,
/// `level` and above. Keep the returned guard until exit: it flushes what is queued.
pub fn init_logs(level: tracing::Level) -> Option<tracing_appender::non_blocking::WorkerGuard> {
    use tracing_subscriber::prelude::*;
    let filter = match std::env::var("RUST_LOG") {
        Ok(v) if !v.trim().is_empty() => {
            tracing_subscriber::EnvFilter::try_new(&v).unwrap_or_else(|e| {
                eprintln!("RUST_LOG={v:?}: {e}; logging at {level}");
                tracing_subscriber::EnvFilter::new(level.as_str())
            })
        }
        _ => tracing_subscriber::EnvFilter::new(level.as_str()),
    };
    if std::env::var_os("JOURNAL_STREAM").is_some()
        && let Ok(j) = tracing_journald::layer()
    {
        let _ = tracing_subscriber::registry()
            .with(j.with_syslog_identifier("endobridge".into()))
            .with(filter)
            .try_init();
        return None;
    }
    let (writer, guard) = tracing_appender::non_blocking::NonBlockingBuilder::default()
        .lossy(true)
        .finish(std::io::stderr());
    let _ = tracing_subscriber::fmt()
        .with_writer(writer)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .with_env_filter(filter)
        .try_init();
    Some(guard)
}

/// Options of one run beyond the configuration file.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Stop after this long (tests, benches); None: until SIGTERM or SIGINT.
    pub seconds: Option<f64>,
    /// Override the configured serial device (tests and the simulator's pty).
    pub device: Option<String>,
    /// Send a rendered frame here every `sheet_every_ms` of rig time (the demo's contact
    /// sheet).
    pub frames_out: Option<std::sync::mpsc::Sender<crate::render::sheet::SheetFrame>>,
    pub sheet_every_ms: u64,
}

/// Run the daemon until SIGTERM/SIGINT (or `opts.seconds`). Returns what it measured. The
/// steps, in order: check what cannot work, load the scene and build the haptic path, open the
/// renderer, start the recorder, start the rig thread, start the frame thread, READY=1, then
/// supervise (signals, watchdog, STATUS=, metrics) until asked to stop, and stop in order.
pub fn run(cfg: &DaemonConfig, opts: &RunOptions) -> Result<RunReport, ServiceError> {
    let started = Instant::now();
    let _session = tracing::info_span!("session", pid = std::process::id()).entered();
    let notifier = Notifier::from_env();
    preflight(cfg)?;
    for w in &cfg.warnings {
        tracing::warn!("{}: {w}", cfg.name);
    }
    notifier.status("loading the scene");
    let calibration = calibration_of(cfg)?;
    let (baked, how) = load_scene(cfg, &notifier, crate::load::Drawn::Yes)?;
    tracing::info!("{how}");
    let t = Instant::now();
    let haptic = haptic_path(cfg, &baked, calibration.clone())?;
    tracing::info!(
        triangles = haptic.probe.wall.triangles(),
        "collision BVH over {} triangles built in {:.0} ms; contact by {:?}",
        haptic.probe.wall.triangles(),
        t.elapsed().as_secs_f64() * 1e3,
        cfg.file.contact.method
    );
    let scope = haptic.scope.clone();
    let fox_scope = scope.clone();
    let wall = haptic.probe.wall.clone();
    let scene_hash = format!("{:016x}", baked.meta.input_hash);
    // before the recorder's and the rig's threads are made: they start off the rig's CPU
    // (the rig thread then moves onto it), and so does the renderer's device below
    if cfg.file.rig.own_cpu {
        leave_the_rig_its_cpu("before the rig and the renderer");
    }
    let (recorder, live_view) = start_recorder(cfg, &calibration, scene_hash)?;
    // the link first (issue 20): the rig's Hello is answered while the renderer starts (and
    // a renderer that cannot start holds nothing up); force stays inhibited until the
    // handshake, as always
    let rig = start_rig(cfg, opts, haptic, recorder.as_ref().map(Recording::handle))?;
    let link_started_ms = started.elapsed().as_secs_f64() * 1e3;
    notifier.status(&format!(
        "{how}; rig link serving (from {link_started_ms:.0} ms after start); renderer starting"
    ));
    let t_renderer = Instant::now();
    let frames = start_renderer(cfg, &baked, &scope, wall, opts.frames_out.is_some());
    let renderer_ms = t_renderer.elapsed().as_secs_f64() * 1e3;
    // and after: Mesa widens its shader cache's thread to every CPU
    if cfg.file.rig.own_cpu && frames.renderer.is_some() {
        leave_the_rig_its_cpu("after the renderer");
    }
    // the lumen wall for Foxglove's 3D panel (issue 24): its positions copied out here, after
    // the link serves, and welded and decimated on the Foxglove thread
    let wall_source = (recorder.is_some() && cfg.file.service.foxglove_hz > 0.0)
        .then(|| crate::session::foxglove::WallSource::of(&baked));
    // the scene file's thresholds, as the report at the end takes them: the live
    // assessment's, and the comfort line on Foxglove's plots
    let thresholds = crate::assess::run::thresholds(cfg).unwrap_or(baked.meta.assessment);
    let limits = crate::session::foxglove::Limits::of(&thresholds, &cfg.file.force);
    // what the live assessment needs of the scene (issue 14), before the scene is let go
    let anatomy = cfg.file.service.report.then(|| {
        (
            crate::assess::Anatomy::of(&baked),
            baked.meta.centerline.clone(),
            thresholds,
        )
    });
    // the scene is kept for the session's report (issue 14), else freed now
    let for_report = (cfg.file.service.report && cfg.file.service.record_dir.is_some())
        .then(|| (baked, how.clone()));
    let renderer_said = frames
        .stats
        .lock()
        .map(|s| s.renderer.clone())
        .unwrap_or_default();
    let mut frame = start_frame_thread(
        cfg,
        opts,
        frames,
        scope,
        rig.pose_rx.clone(),
        &notifier,
        recorder.as_ref().map(Recording::handle),
    )?;
    let live = anatomy.map(|a| start_live(a, rig.pose_rx.clone(), frame.stop.clone()));
    let foxglove = start_foxglove(
        cfg,
        (fox_scope, wall_source, limits),
        rig.pose_rx.clone(),
        recorder.as_ref().map(Recording::handle),
        frame.stop.clone(),
    );
    frame.assessment = live.as_ref().map(|l| l.line.clone());
    let times = format!(
        "rig link serving from {link_started_ms:.0} ms after start, renderer ({renderer_said}) \
         ready {renderer_ms:.0} ms after that"
    );
    tracing::info!("start: {times}");
    notifier.ready(&format!("{how}; {times}"));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| ServiceError::Other(format!("tokio runtime: {e}")))?;
    let Running {
        stop_tx,
        mut thread,
        probe,
        haptic,
        ..
    } = rig;
    let recording = recorder.as_ref().and_then(Recording::recorded);
    let link_died = rt.block_on(supervise(
        cfg,
        opts,
        &notifier,
        (started, &probe, &haptic, &frame, recording.as_ref()),
        &live_view,
        &mut thread.done,
    ));
    // stop in order: the rig commands zero force and closes, the frames stop, the
    // recording is finished
    notifier.stopping(recording.is_some());
    let _ = stop_tx.send(true);
    frame.stop.store(true, Relaxed);
    let link_report = thread.finish();
    let _ = frame.thread.join();
    if let Some(f) = foxglove {
        let _ = f.join();
    }
    let (assessment, parts) = match live {
        Some(l) => {
            let parts = l.thread.join().ok();
            (l.line.lock().map(|s| s.clone()).ok(), parts)
        }
        None => (None, None),
    };
    if link_died {
        return Err(ServiceError::Other(match link_report {
            Err(e) => format!("the rig task failed: {e}"),
            Ok(_) => "the rig task stopped on its own".into(),
        }));
    }
    let link_report = link_report?;
    let recorded = recorder.and_then(|r| {
        let n = r.recorder.finish().warn_on_failure();
        let path = r.path?;
        tracing::info!("recorded {n} events to {}", path.display());
        Some((path, n))
    });
    // the rig is at zero force and closed: the session's report, from its recording
    let report = match (&recorded, for_report) {
        (Some((path, _)), Some((baked, how))) => {
            // the stop's timeout pushed out while the report is written: every 10 s by 30 s,
            // for at most as long as the session ran (a report takes about a thirteenth)
            let writing = Arc::new(AtomicBool::new(true));
            let keep = {
                let (n, w) = (notifier.clone(), writing.clone());
                let until = Instant::now() + started.elapsed().max(Duration::from_secs(60));
                std::thread::spawn(move || {
                    while w.load(Relaxed) && Instant::now() < until {
                        n.extend("writing the session's report", 30.0);
                        for _ in 0..100 {
                            if !w.load(Relaxed) {
                                break;
                            }
                            std::thread::sleep(Duration::from_millis(100));
                        }
                    }
                })
            };
            let done = session_report(cfg, baked, parts, how, path);
            writing.store(false, Relaxed);
            let _ = keep.join();
            match done {
                Ok(p) => {
                    tracing::info!("the session's report: {}", p.display());
                    Some(p)
                }
                Err(e) => {
                    tracing::warn!("no report of {}: {e:#}", path.display());
                    None
                }
            }
        }
        _ => None,
    };
    Ok(RunReport {
        haptic: haptic.lock().map(|h| *h).unwrap_or_default(),
        link: link_report,
        frames: frame.turns.load(Relaxed),
        frame: frame.stats.lock().map(|s| s.clone()).unwrap_or_default(),
        stale_ms: probe.stale_us.load(Relaxed) / 1000,
        uptime_s: started.elapsed().as_secs_f64(),
        recorded,
        report,
        assessment,
    })
}

/// What cannot work is said before the scene is loaded, naming the key.
fn preflight(cfg: &DaemonConfig) -> Result<(), ServiceError> {
    if let Some(d) = &cfg.file.service.record_dir
        && let Some(Err(e)) = record_dir_problem(&cfg.resolve(d))
    {
        return Err(ServiceError::Other(e));
    }
    Ok(())
}

/// The rig thread and what the rest of the daemon sees of it.
struct Running {
    stop_tx: tokio::sync::watch::Sender<bool>,
    thread: RigThread,
    probe: Arc<LinkProbe>,
    /// The haptic path's counters, copied out by the rig thread (with `try_lock` after each
    /// sample, and at its end): the rig thread owns the haptic path and never waits for a
    /// lock the main thread holds.
    haptic: Arc<Mutex<HapticStats>>,
    pose_rx: Poses,
}

/// The haptic path as the rig thread owns it; its counters published on the way.
struct Owned {
    path: HapticPath,
    pose_tx: tokio::sync::watch::Sender<Option<(FramePose, Instant)>>,
    stats: Arc<Mutex<HapticStats>>,
    /// Where the case's state is recorded (only for a scene whose case has any), and the
    /// last state recorded.
    case_recorder: Option<crate::session::RecorderHandle>,
    case_recorded: Option<crate::case::CaseState>,
}

impl Owned {
    fn answer(
        &mut self,
        ctx: &crate::rig::transport::FrameContext,
    ) -> Option<endobridge_protocol::Message> {
        let reply = self.path.answer(ctx);
        if let (Some(_), Some(mut p)) = (&reply, self.path.last) {
            p.host_us = ctx.now_us;
            self.pose_tx.send_replace(Some((p, Instant::now())));
            // the case's state, ten times a second and at every change of the buttons
            if let Some(r) = &self.case_recorder {
                let due = self.case_recorded.is_none_or(|c| {
                    c.buttons != p.case.buttons || p.case.device_us >= c.device_us + 100_000
                });
                if due {
                    r.record(crate::session::Event::Case {
                        host_us: ctx.now_us,
                        state: p.case,
                    });
                    self.case_recorded = Some(p.case);
                }
            }
            // an uncontended try_lock costs tens of ns; a contended one is skipped (the
            // next sample publishes)
            if let Ok(mut s) = self.stats.try_lock() {
                *s = self.path.stats;
            }
        }
        reply
    }
}

impl Drop for Owned {
    fn drop(&mut self) {
        if let Ok(mut s) = self.stats.lock() {
            *s = self.path.stats;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watchdog_is_fed_only_while_both_loops_move() {
        let mut l = Liveness::default();
        assert!(l.check(0, 0), "the first look has nothing to compare");
        assert!(l.check(5, 3));
        assert!(!l.check(5, 4), "the rig task stood still");
        assert!(!l.check(9, 4), "the frame loop stood still");
        assert!(l.check(10, 5));
        assert!(!l.check(10, 5));
    }
}
