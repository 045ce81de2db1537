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

pub mod config;
pub mod cpus;
pub mod haptic;
pub mod notify;
pub mod replay;

pub use crate::load::{ServiceError, calibration_of, load_scene, scene_hash, scene_of};
pub use haptic::haptic_path;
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

/// What `run` measured, for the exit report and the tests.
#[derive(Clone, Debug, Default)]
pub struct RunReport {
    pub link: LinkReport,
    pub haptic: HapticStats,
    pub frames: u64,
    pub frame: FrameStats,
    pub stale_ms: u64,
    pub uptime_s: f64,
    pub recorded: Option<(std::path::PathBuf, u64)>,
    /// The session's report (its JSON), when one was written.
    pub report: Option<std::path::PathBuf>,
    /// The live assessment's last line (`[service] report`), for the exit's metrics.
    pub assessment: Option<String>,
}

/// One line per subject, for SIGUSR1, the periodic report and the exit.
pub fn metrics_lines(
    link: &LinkReport,
    h: &HapticStats,
    frames: u64,
    frame: &FrameStats,
    stale_ms: u64,
    uptime_s: f64,
) -> Vec<String> {
    let c = &link.counters;
    vec![
        format!(
            "metrics: uptime {uptime_s:.1} s; rig {} samples ({:.0}/s), {} frames, {} decode errors ({} CRC), {} version errors, {} auth failures, {} sequence gaps, {} stale events, {} reconnects, {stale_ms} ms not up",
            c.samples,
            c.samples as f64 / uptime_s.max(1e-9),
            c.frames,
            c.decode_errors,
            c.crc_errors,
            c.version_errors,
            c.auth_failures,
            c.sequence_gaps,
            c.stale_events,
            c.reconnects
        ),
        format!("metrics: host latency {}", link.host_latency.summary()),
        format!(
            "metrics: rig clock {}; time round trip {}; {} duplicates or older (not answered), {} HelloRequests, {} Errors sent, {} unknown messages, {} bad payloads, {} stale input bytes thrown away at open, {} links resumed without a Hello, {} kept handshakes refused",
            match link.clock_offset_us {
                Some(o) => format!("offset {o} µs (device − host)"),
                None => "offset unknown (no TimePong yet)".into(),
            },
            link.time_round_trip.summary().replace("answers", "pongs"),
            c.duplicates,
            c.hello_requests,
            c.errors_sent,
            c.unknown_messages,
            c.bad_payloads,
            c.stale_input_bytes,
            c.resumes,
            c.resume_refused
        ),
        format!(
            "metrics: contacts {} samples in contact ({} touches), deepest {:.2} mm, strongest {:.2} N, {} answers with force inhibited, {} rig faults",
            h.in_contact, h.touches, h.max_depth_mm, h.max_force_n, h.inhibited, h.rig_faults
        ),
        format!(
            "metrics: frames {} rendered ({:.1}/s) on {}, {} red-out, {frames} frame-loop turns; motion to photon {}",
            frame.rendered,
            frame.rendered as f64 / uptime_s.max(1e-9),
            frame.renderer,
            frame.redout_frames,
            frame
                .motion_to_photon
                .summary()
                .replace("answers", "frames")
        ),
    ]
}

/// The watchdog's rule: fed only when both the rig task and the frame loop moved since the
/// last look (a hung haptic path or a hung renderer must get the daemon restarted).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Liveness {
    last: Option<(u64, u64)>,
}

impl Liveness {
    /// `rig_ticks` and `frames` are counters that only grow while their loop runs.
    pub fn check(&mut self, rig_ticks: u64, frames: u64) -> bool {
        let alive = self.last.is_none_or(|(r, f)| rig_ticks > r && frames > f);
        self.last = Some((rig_ticks, frames));
        alive
    }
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

/// Everything a rig link task needs but its transport.
pub struct LinkParts<H> {
    pub config: LinkConfig,
    pub backoff: Backoff,
    pub answer: H,
    pub stop: tokio::sync::watch::Receiver<bool>,
    pub recorder: Option<crate::session::RecorderHandle>,
    pub probe: Arc<LinkProbe>,
}

/// The rig link's own OS thread (its own single-threaded tokio runtime, SCHED_FIFO where the
/// system grants it): the haptic path is never queued behind the frame loop, the signal and
/// watchdog loop, the recorder or the logger.
pub struct RigThread {
    pub join: std::thread::JoinHandle<LinkReport>,
    /// Resolves (with an error if the thread panicked) when the link task ends.
    pub done: tokio::sync::oneshot::Receiver<()>,
}

impl RigThread {
    /// Wait for the thread: its report, or why there is none.
    pub fn finish(self) -> Result<LinkReport, ServiceError> {
        self.join
            .join()
            .map_err(|_| ServiceError::Other("the rig thread panicked".into()))
    }
}

/// Ask for SCHED_FIFO at `priority` for the calling thread; one log line either way.
fn request_realtime(priority: u8) {
    if priority == 0 {
        tracing::info!("rig thread at normal priority ([rig] realtime_priority = 0)");
        return;
    }
    let param = libc::sched_param {
        sched_priority: priority as libc::c_int,
    };
    // SAFETY: pthread_self() is the calling thread; param lives on this frame
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if r == 0 {
        tracing::info!(
            priority,
            "rig thread runs at real-time priority (SCHED_FIFO {priority})"
        );
    } else {
        let e = std::io::Error::from_raw_os_error(r);
        tracing::warn!(
            priority,
            "rig thread: real-time priority {priority} refused ({e}); it runs at normal priority \
             (grant it with LimitRTPRIO={priority} in the unit, or `ulimit -r {priority}`)"
        );
    }
}

/// Move the calling thread (the rig's) onto the CPU the placement keeps for it; one log line.
fn own_cpu() {
    match cpus::placement() {
        Some((cpu, _)) => match cpus::pin(&[cpu]) {
            Ok(()) => tracing::info!("rig thread on CPU {cpu} of its own"),
            Err(e) => tracing::warn!("rig thread: cannot move onto CPU {cpu} ({e})"),
        },
        None => tracing::info!("rig thread shares the only CPU ([rig] own_cpu needs two)"),
    }
}

/// Keep every thread the daemon has (the logger's, the bake's pool, this one) and every
/// thread started from now on (the renderer's workers, the frame thread) off the rig's CPU;
/// one log line (`what`: the moment).
fn leave_the_rig_its_cpu(what: &str) {
    if let Some((cpu, rest)) = cpus::placement() {
        match cpus::pin_all(&rest) {
            Ok(n) => {
                tracing::info!("{what}: {n} threads on CPUs {rest:?}, off the rig's CPU {cpu}")
            }
            Err(e) => tracing::warn!("{what}: cannot keep the threads off CPU {cpu} ({e})"),
        }
    }
}

/// Start the rig link on its own thread on the transport `rig` names (`device` overrides the
/// serial device): the daemon's and `endobridge rig`'s one way to open a rig.
pub fn spawn_link<H>(
    rig: &config::RigSection,
    device: Option<String>,
    mut p: LinkParts<H>,
) -> Result<RigThread, ServiceError>
where
    H: FnMut(crate::rig::transport::FrameContext) -> Option<endobridge_protocol::Message>
        + Send
        + 'static,
{
    let addr = |k: &str, v: &str| -> Result<std::net::SocketAddr, ServiceError> {
        v.parse()
            .map_err(|e| ServiceError::Other(format!("[rig] {k} = {v:?}: {e} (want ip:port)")))
    };
    let udp = match rig.transport {
        TransportKind::Udp => Some((
            addr("udp_bind", &rig.udp_bind)?,
            addr("udp_peer", &rig.udp_peer)?,
        )),
        _ => None,
    };
    // [rig] udp_key_file signs the UDP link (SPEC.md §9); the other transports keep the
    // caller's LinkConfig
    if let (TransportKind::Udp, Some(k)) = (rig.transport, &rig.udp_key) {
        p.config.auth = Some(k.clone());
    }
    // the handshake kept across restarts in systemd's runtime directory (SPEC.md §8.5), for
    // unsigned links (a keyed session cannot outlive the process that drew its nonce)
    if p.config.handshake_file.is_none() && p.config.auth.is_none() {
        p.config.handshake_file = crate::rig::keep::runtime_file();
    }
    let rig = rig.clone();
    let (done_tx, done) = tokio::sync::oneshot::channel();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| ServiceError::Other(format!("tokio runtime: {e}")))?;
    let join = std::thread::Builder::new()
        .name(cpus::RIG_THREAD.into())
        .spawn(move || {
            let _rig = tracing::info_span!("rig").entered();
            request_realtime(rig.realtime_priority);
            if rig.own_cpu {
                own_cpu();
            } else {
                tracing::info!("rig thread shares every CPU ([rig] own_cpu = false)");
            }
            // one block per transport type (the trait's futures differ per concrete type)
            macro_rules! run {
                ($open:expr, $watch:expr) => {
                    rt.block_on(run_link_probed(
                        $open, p.config, p.backoff, p.answer, p.stop, p.recorder, p.probe, $watch,
                    ))
                };
            }
            let report = match rig.transport {
                TransportKind::Serial => {
                    let path = device.unwrap_or_else(|| rig.device.clone());
                    let baud = rig.baud;
                    let watch = Some(PathWatch::new(&path));
                    run!(
                        move || {
                            let p = path.clone();
                            async move { SerialTransport::open(&p, baud) }
                        },
                        watch
                    )
                }
                TransportKind::Udp => {
                    let (bind, peer) = udp.expect("checked above");
                    run!(move || UdpTransport::connect(bind, peer), None)
                }
                TransportKind::Hid => {
                    let (vid, pid) = (rig.hid_vendor, rig.hid_product);
                    run!(
                        move || async move { crate::rig::hid::HidTransport::open(vid, pid) },
                        None
                    )
                }
                TransportKind::Can => {
                    let iface = rig.can.clone();
                    run!(
                        move || {
                            let i = iface.clone();
                            async move { crate::rig::can::CanTransport::open(&i) }
                        },
                        None
                    )
                }
            };
            let _ = done_tx.send(());
            report
        })
        .map_err(|e| ServiceError::Other(format!("rig thread: {e}")))?;
    Ok(RigThread { join, done })
}

/// What the frame loop measured.
#[derive(Clone, Debug, Default)]
pub struct FrameStats {
    /// Pose published by the haptic path → its frame finished (read back), µs.
    pub motion_to_photon: LatencyHistogram,
    pub redout_frames: u64,
    /// Frames rendered (one per new pose at most).
    pub rendered: u64,
    /// The renderer in use, or why there is none.
    pub renderer: String,
}

/// The frame loop: at up to `frame_hz` it takes the newest pose (with the time the haptic
/// path published it), builds the tube curve, and renders the frame headless when there is a
/// renderer (red-out from the configured source); without one it only consumes the poses.
#[allow(clippy::too_many_arguments)]
fn frame_loop(
    rx: tokio::sync::watch::Receiver<Option<(FramePose, Instant)>>,
    scope: Endoscope,
    mut renderer: Option<crate::render::Renderer>,
    frame_hz: f64,
    frames: Arc<AtomicU64>,
    stats: Arc<Mutex<FrameStats>>,
    stop: Arc<AtomicBool>,
    sheet: Option<(
        std::sync::mpsc::Sender<crate::render::sheet::SheetFrame>,
        u64,
    )>,
) {
    let mut next_sheet_us = 0u64;
    let period = Duration::from_secs_f64(1.0 / frame_hz);
    let mut next = Instant::now();
    let started = next;
    let mut last: Option<Instant> = None;
    while !stop.load(Relaxed) {
        let pose = *rx.borrow();
        // a pose already drawn is not drawn again (the rig stopped, or is slower than frames)
        if let Some((p, published)) = pose.filter(|(_, t)| last != Some(*t)) {
            last = Some(published);
            if let Some(r) = renderer.as_mut() {
                // the tube's curve only for a scene that draws the tube
                let tube = r.draws_tube().then(|| scope.tube(&p.pose, 2.0));
                // the exposure's time constant runs on the clock the poses come on
                r.set_frame_time(published.duration_since(started).as_secs_f64());
                r.set_shape(p.shape);
                r.set_lens_smear(p.case.soil);
                r.set_lake_level(p.case.lake_mm);
                let touching = p.contact.in_contact && !p.case.submerged;
                match r.render_view(&p.pose.world_from_tip, tube.as_ref(), touching) {
                    Ok(f) => {
                        if let Ok(mut s) = stats.lock() {
                            s.motion_to_photon
                                .record(published.elapsed().as_micros() as u64);
                            s.redout_frames += f.redout as u64;
                            s.rendered += 1;
                        }
                        if let Some((tx, every_ms)) = &sheet
                            && p.device_us >= next_sheet_us
                        {
                            next_sheet_us = p.device_us + every_ms * 1000;
                            let _ = tx.send(crate::render::sheet::SheetFrame {
                                t_s: p.device_us as f64 / 1e6,
                                image: f.image,
                                in_contact: p.contact.in_contact,
                            });
                        }
                    }
                    Err(e) => {
                        tracing::error!("renderer: {e}; frames stop, the haptic path goes on");
                        renderer = None;
                    }
                }
            }
        }
        frames.fetch_add(1, Relaxed);
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now; // fell behind: do not try to catch up with a burst
        }
    }
}

/// The frame loop of a window: the newest pose at each of the display's refreshes, presented
/// fullscreen; motion to photon is pose published → frame presented. Returns when the window
/// closes or fails (logged) or at the stop.
#[cfg(feature = "window")]
#[allow(clippy::too_many_arguments)]
fn window_loop(
    (scene, wall): (&crate::scene::BakedScene, Arc<crate::contact::Wall>),
    options: crate::render::RenderOptions,
    win: crate::render::window::WindowOptions,
    rx: &tokio::sync::watch::Receiver<Option<(FramePose, Instant)>>,
    scope: &Endoscope,
    (frames, stats, stop): (&AtomicU64, &Mutex<FrameStats>, &Arc<AtomicBool>),
    // dropped when the window is gone: a window that fails never keeps READY=1 waiting
    shown: std::sync::mpsc::Sender<()>,
) {
    use crate::render::window::{FrameInput, run};
    let draws_tube = scene.meta.effects.has(crate::scene::file::Effect::Tube);
    let published = std::cell::Cell::new(None::<Instant>);
    let mut last: Option<Instant> = None;
    let result = run(
        scene,
        Some(wall),
        options,
        win,
        || {
            let pose = *rx.borrow();
            let (p, t) = pose.filter(|(_, t)| last != Some(*t))?;
            last = Some(t);
            published.set(Some(t));
            Some(FrameInput {
                world_from_tip: p.pose.world_from_tip,
                tube: draws_tube.then(|| scope.tube(&p.pose, 2.0)),
                // under the lake's surface the view is the fluid's, never red-out
                cpu_contact: p.contact.in_contact && !p.case.submerged,
                shape: p.shape,
                lens_smear: p.case.soil,
                lake_mm: p.case.lake_mm,
            })
        },
        |f| {
            if f.index == 0 {
                let _ = shown.send(());
            }
            frames.fetch_add(1, Relaxed);
            if let Ok(mut s) = stats.lock() {
                if let Some(t) = published.take() {
                    s.motion_to_photon.record(t.elapsed().as_micros() as u64);
                }
                s.redout_frames += f.redout as u64;
                s.rendered += f.posed as u64;
            }
        },
        stop.clone(),
    );
    match result {
        Ok(r) => tracing::info!(
            "window closed after {} frames on {} ({}×{} drawn at {}×{}, {}, {:?} Hz; monitors: {})",
            r.frames,
            r.monitor,
            r.surface_size.0,
            r.surface_size.1,
            r.render_size.0,
            r.render_size.1,
            r.adapter,
            r.refresh_hz,
            r.monitors.join("; ")
        ),
        Err(e) => tracing::error!("{e}; frames stop, the haptic path goes on"),
    }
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
    let (baked, how) = load_scene(cfg, &notifier)?;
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
    let wall = haptic.probe.wall.clone();
    let scene_hash = format!("{:016x}", baked.meta.input_hash);
    // before the recorder's and the rig's threads are made: they start off the rig's CPU
    // (the rig thread then moves onto it), and so does the renderer's device below
    if cfg.file.rig.own_cpu {
        leave_the_rig_its_cpu("before the rig and the renderer");
    }
    let recorder = start_recorder(cfg, &calibration, scene_hash)?;
    // the link first (issue 20): the rig's Hello is answered while the renderer starts (and
    // a renderer that cannot start holds nothing up); force stays inhibited until the
    // handshake, as always
    let rig = start_rig(
        cfg,
        opts,
        haptic,
        recorder.as_ref().map(|(r, _)| r.handle.clone()),
    )?;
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
    // what the live assessment needs of the scene (issue 14), before the scene is let go
    let anatomy = cfg.file.service.report.then(|| {
        (
            crate::assess::Anatomy::of(&baked),
            baked.meta.centerline.clone(),
            // the scene file's thresholds, as the report at the end takes them
            crate::assess::run::thresholds(cfg).unwrap_or(baked.meta.assessment),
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
    let mut frame = start_frame_thread(cfg, opts, frames, scope, rig.pose_rx.clone(), &notifier)?;
    let live = anatomy.map(|a| start_live(a, rig.pose_rx.clone(), frame.stop.clone()));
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
    let recording = recorder.as_ref().map(|(r, _)| r.handle.clone());
    let link_died = rt.block_on(supervise(
        cfg,
        opts,
        &notifier,
        (started, &probe, &haptic, &frame, recording.as_ref()),
        &mut thread.done,
    ));
    // stop in order: the rig commands zero force and closes, the frames stop, the
    // recording is finished
    notifier.stopping(recorder.is_some());
    let _ = stop_tx.send(true);
    frame.stop.store(true, Relaxed);
    let link_report = thread.finish();
    let _ = frame.thread.join();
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
    let recorded = match recorder {
        Some((r, path)) => {
            let n = r.finish().warn_on_failure();
            tracing::info!("recorded {n} events to {}", path.display());
            Some((path, n))
        }
        None => None,
    };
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

/// The live assessment: its thread, and its line for the metrics.
struct Live {
    /// Gives the scene's parts back when it ends (the session's report needs them too).
    thread: std::thread::JoinHandle<crate::assess::Anatomy>,
    line: Arc<Mutex<String>>,
}

/// Follow the poses the haptic path publishes with an `assess::Assessor` (landmarks,
/// retroflexion, contact, path, forces) on a thread of its own, off the haptic path: it reads
/// the newest pose every 2 ms, so its times are good to a few milliseconds (the report at the
/// session's end takes every sample from the recording), until `stop`.
fn start_live(
    (anatomy, line, params): (
        crate::assess::Anatomy,
        crate::scene::centerline::Centerline,
        crate::assess::Params,
    ),
    mut poses: tokio::sync::watch::Receiver<Option<(FramePose, Instant)>>,
    stop: Arc<AtomicBool>,
) -> Live {
    let text = Arc::new(Mutex::new(String::new()));
    let out = text.clone();
    let thread = std::thread::Builder::new()
        .name("assessment".into())
        .spawn(move || {
            let mut a = crate::assess::Assessor::new(&anatomy, &line, params, 0.0);
            follow(&mut a, &mut poses, &stop, &out);
            drop(a);
            anatomy
        })
        .expect("a thread for the live assessment");
    Live { thread, line: text }
}

/// The live assessment's loop, until `stop`: every new pose into `a`, its line into `out`
/// five times a second.
fn follow(
    a: &mut crate::assess::Assessor<'_>,
    poses: &mut tokio::sync::watch::Receiver<Option<(FramePose, Instant)>>,
    stop: &AtomicBool,
    out: &Mutex<String>,
) {
    if let Ok(mut t) = out.lock() {
        *t = a.live_line();
    }
    let mut last_line = Instant::now();
    while !stop.load(Relaxed) {
        // the pose copied out first: the watch's lock is held for the copy alone, never
        // while the sample is assessed (the rig thread's send waits on it)
        let pose = if poses.has_changed().unwrap_or(false) {
            *poses.borrow_and_update()
        } else {
            None
        };
        if let Some((p, _)) = pose {
            a.sample(&p);
        }
        if last_line.elapsed() >= Duration::from_millis(200) {
            last_line = Instant::now();
            if let Ok(mut t) = out.lock() {
                *t = a.live_line();
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if let Ok(mut t) = out.lock() {
        *t = a.live_line();
    }
}

/// The report of a recorded session (`endobridge report`), beside its recording; returns the
/// JSON's path.
fn session_report(
    cfg: &DaemonConfig,
    baked: BakedScene,
    parts: Option<crate::assess::Anatomy>,
    how: String,
    recording: &std::path::Path,
) -> anyhow::Result<std::path::PathBuf> {
    use crate::assess::{page, run};
    let o = run::Options::default();
    let mut s = match parts {
        Some(p) => run::Assessing::with_parts(cfg.clone(), baked, p, how, o),
        None => run::Assessing::with_scene(cfg.clone(), baked, how, o),
    };
    let a = s.recording(recording, None)?;
    let dir = recording
        .parent()
        .map_or_else(|| std::path::PathBuf::from("."), |d| d.to_path_buf());
    let [json, ..] = page::write_report(&a, &s.anatomy, &a.seen, recording, &dir)?;
    Ok(json)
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

/// The renderer the frame thread will own (or why there is none), with its options.
struct Frames {
    renderer: Option<crate::render::Renderer>,
    options: crate::render::RenderOptions,
    stats: Arc<Mutex<FrameStats>>,
    /// A window opens its renderer on its own thread, with an adapter that can present.
    #[cfg(feature = "window")]
    window_scene: Option<(BakedScene, Arc<crate::contact::Wall>)>,
}

/// Open the headless renderer and draw one frame before READY=1: drivers compile the
/// pipelines' shaders at their first draw (lavapipe: hundreds of ms), which must not fall into
/// the session. Without an adapter the haptic path goes on alone. `[service] render = "auto"`
/// renders only where the frames are seen: in the window, or by a taker of frames
/// (`frames_taken`: the demo's contact sheet).
fn start_renderer(
    cfg: &DaemonConfig,
    baked: &BakedScene,
    scope: &Endoscope,
    wall: Arc<crate::contact::Wall>,
    frames_taken: bool,
) -> Frames {
    let sv = &cfg.file.service;
    let render = sv.render.renders(sv.window || frames_taken);
    let options = crate::render::RenderOptions {
        width: sv.render_width,
        height: sv.render_height,
        redout: sv.redout,
        collision_mm: cfg.file.scope.radius_mm as f32,
        layout: sv.vertex_layout,
        lod_beyond_mm: sv.lod_beyond_mm,
        ..Default::default()
    };
    let renderer = if render && !sv.window {
        match crate::render::Renderer::sharing_wall(baked, options, wall.clone()) {
            Ok(mut r) => {
                let mut scope = scope.clone();
                let p = scope.pose(&crate::scope::ScopeInput::default());
                let t = Instant::now();
                let warm = r.render_view(&p.world_from_tip, Some(&scope.tube(&p, 2.0)), false);
                tracing::info!(
                    "renderer on {} at {}×{} (first frame {:.0} ms{})",
                    r.adapter,
                    sv.render_width,
                    sv.render_height,
                    t.elapsed().as_secs_f64() * 1e3,
                    match &warm {
                        Ok(_) => String::new(),
                        Err(e) => format!(", failed: {e}"),
                    }
                );
                warm.is_ok().then_some(r)
            }
            Err(e) => {
                tracing::warn!("{e}");
                None
            }
        }
    } else {
        None
    };
    let stats = Arc::new(Mutex::new(FrameStats {
        renderer: match &renderer {
            _ if sv.window => format!(
                "window on monitor {}",
                sv.window_monitor.as_deref().unwrap_or("0")
            ),
            Some(r) => r.adapter.clone(),
            None if render => "none (no adapter: see the log)".into(),
            None if sv.render == crate::service::config::RenderMode::Auto => {
                "none (nothing shows the frames: [service] render = \"auto\" renders for a window; true renders headless)".into()
            }
            None => "none ([service] render = false)".into(),
        },
        ..Default::default()
    }));
    Frames {
        renderer,
        options,
        stats,
        #[cfg(feature = "window")]
        window_scene: (render && sv.window).then(|| (baked.clone(), wall.clone())),
    }
}

/// One MCAP file per start in `record_dir`, when configured.
fn start_recorder(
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

/// The rig thread and what the rest of the daemon sees of it.
struct Running {
    stop_tx: tokio::sync::watch::Sender<bool>,
    thread: RigThread,
    probe: Arc<LinkProbe>,
    /// The haptic path's counters, copied out by the rig thread (with `try_lock` after each
    /// sample, and at its end): the rig thread owns the haptic path and never waits for a
    /// lock the main thread holds.
    haptic: Arc<Mutex<HapticStats>>,
    pose_rx: tokio::sync::watch::Receiver<Option<(FramePose, Instant)>>,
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
        if let (Some(_), Some(p)) = (&reply, self.path.last) {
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

fn start_rig(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    haptic: HapticPath,
    recorder: Option<crate::session::RecorderHandle>,
) -> Result<Running, ServiceError> {
    let rig = &cfg.file.rig;
    let config = LinkConfig {
        stale_after_us: rig.stale_after_ms * 1000,
        sample_rate_hz: rig.sample_rate_hz,
        ..LinkConfig::default()
    };
    let (pose_tx, pose_rx) = tokio::sync::watch::channel(None::<(FramePose, Instant)>);
    let stats = Arc::new(Mutex::new(HapticStats::default()));
    let case = haptic.case.params;
    let mut owned = Owned {
        path: haptic,
        pose_tx,
        stats: stats.clone(),
        case_recorder: recorder
            .clone()
            .filter(|_| case != crate::case::CaseParams::default()),
        case_recorded: None,
    };
    let (stop_tx, stop) = tokio::sync::watch::channel(false);
    let probe = Arc::new(LinkProbe::default());
    let thread = spawn_link(
        rig,
        opts.device.clone(),
        LinkParts {
            config,
            backoff: Backoff::new(rig.reconnect_initial_ms, rig.reconnect_max_ms),
            answer: move |ctx: crate::rig::transport::FrameContext| owned.answer(&ctx),
            stop,
            recorder,
            probe: probe.clone(),
        },
    )?;
    Ok(Running {
        stop_tx,
        thread,
        probe,
        haptic: stats,
        pose_rx,
    })
}

/// The frame thread and what the watchdog and the metrics read of it.
struct FrameThread {
    thread: std::thread::JoinHandle<()>,
    stop: Arc<AtomicBool>,
    /// Turns of the frame loop (the watchdog's evidence that it lives).
    turns: Arc<AtomicU64>,
    stats: Arc<Mutex<FrameStats>>,
    /// The live assessment's line, when it runs.
    assessment: Option<Arc<Mutex<String>>>,
}

/// Start the frame loop on its own thread; with a window, wait (at most 60 s) until it shows
/// its first frame, so the watchdog never sees a frame loop that has not started yet.
fn start_frame_thread(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    frames: Frames,
    scope: Endoscope,
    pose_rx: tokio::sync::watch::Receiver<Option<(FramePose, Instant)>>,
    notifier: &Notifier,
) -> Result<FrameThread, ServiceError> {
    let sv = &cfg.file.service;
    let turns = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let stats = frames.stats.clone();
    // a window says when its first frame is on the screen (or that it failed)
    let (shown_tx, shown_rx) = std::sync::mpsc::channel::<()>();
    let sheet = opts
        .frames_out
        .clone()
        .map(|tx| (tx, opts.sheet_every_ms.max(1)));
    #[cfg(feature = "window")]
    let window = frames.window_scene.map(|(scene, wall)| {
        (
            scene,
            wall,
            crate::render::window::WindowOptions {
                monitor: sv.window_monitor.clone(),
                fullscreen: sv.window_fullscreen,
                render_scale: sv.window_render_scale,
                ..Default::default()
            },
        )
    });
    let (t2, s2, fs, hz) = (turns.clone(), stop.clone(), stats.clone(), sv.frame_hz);
    let (renderer, _options) = (frames.renderer, frames.options);
    let thread = std::thread::Builder::new()
        .name("endobridge-frame".into())
        .spawn(move || {
            #[cfg(feature = "window")]
            if let Some((scene, wall, win)) = window {
                window_loop(
                    (&scene, wall),
                    _options,
                    win,
                    &pose_rx,
                    &scope,
                    (&t2, &fs, &s2),
                    shown_tx,
                );
                drop(scene);
            }
            #[cfg(not(feature = "window"))]
            drop(shown_tx);
            // headless (or after the window closed: the haptic path goes on, and the frames
            // go on counting for the watchdog)
            frame_loop(pose_rx, scope, renderer, hz, t2, fs, s2, sheet)
        })
        .map_err(|e| ServiceError::Other(format!("frame thread: {e}")))?;
    if sv.window && sv.render.renders(true) {
        notifier.status("opening the window");
        match shown_rx.recv_timeout(Duration::from_secs(60)) {
            Ok(()) => {
                tracing::info!("the window shows its first frame");
                // its renderer was made on the frame thread: Mesa's shader cache thread,
                // started then, widened itself to every CPU
                if cfg.file.rig.own_cpu {
                    leave_the_rig_its_cpu("after the window's renderer");
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                tracing::warn!("the window has shown no frame after 60 s; going on")
            }
        }
    }
    Ok(FrameThread {
        thread,
        stop,
        turns,
        stats,
        assessment: None,
    })
}

/// The main thread's loop until SIGTERM, SIGINT, the deadline or the rig thread's end (true:
/// it ended on its own): the watchdog fed only while both loops move, STATUS= refreshed with
/// it (a recording that stopped on a write error says so there), metrics every
/// `metrics_every_s` and on SIGUSR1.
async fn supervise(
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
fn check_loaded(cfg: &DaemonConfig) -> CheckReport {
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

/// What is wrong with a `record_dir`: Err when the daemon cannot record there, Ok(warning)
/// when it will create it, None when it is a directory.
fn record_dir_problem(d: &std::path::Path) -> Option<Result<String, String>> {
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
