//! The frame thread: the newest pose from the haptic path drawn headless, or presented in
//! the cabinet's window (`window` feature), or only consumed without a renderer; the
//! renderer's start-up before READY=1, and the frames' statistics.

use super::*;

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
    /// Dynamic resolution (issue 23 §2): the last frame's internal size, the smallest and
    /// the largest scale it drew at, and how often the size changed (None: not scaling).
    pub internal: Option<(u32, u32)>,
    pub scale_range: Option<(f64, f64)>,
    pub scale_changes: u64,
    /// A frame's own time (encode, submit, wait, read back), µs.
    pub frame_time: LatencyHistogram,
    /// The frame thread's own CPU time by step (issue 23 §3), summed over the frames
    /// (`render::CpuSteps`; its `wait` the time it waited for the rasteriser).
    pub cpu_steps: crate::render::CpuSteps,
}

/// The frame loop: at up to `frame_hz` it takes the newest pose (with the time the haptic
/// path published it), builds the tube curve, and renders the frame headless when there is a
/// renderer (red-out from the configured source); without one it only consumes the poses.
#[allow(clippy::too_many_arguments)]
pub(super) fn frame_loop(
    rx: Poses,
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
    (mut pacing, recorder, camera_hz): (
        Option<crate::render::pacing::Pacing>,
        Option<crate::session::RecorderHandle>,
        f64,
    ),
) {
    use crate::session::foxglove as fox;
    let mut next_sheet_us = 0u64;
    // the camera for Foxglove: its period (host µs; None: off), kept on the host's clock
    let camera_every = (camera_hz > 0.0).then(|| (1e6 / camera_hz) as u64);
    let mut camera_due = crate::rig::link::Every::default();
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
                        let photon_us = published.elapsed().as_micros() as u64;
                        // the next frame's size, from this one's time
                        let scale = pacing.as_mut().map(|c| {
                            let s = c.scale();
                            r.set_render_scale(c.frame(f.ms));
                            (s, c.changes)
                        });
                        if let Ok(mut s) = stats.lock() {
                            s.motion_to_photon.record(photon_us);
                            s.frame_time.record((f.ms * 1e3) as u64);
                            s.cpu_steps.add(&r.last_cpu);
                            s.redout_frames += f.redout as u64;
                            s.rendered += 1;
                            if let Some((scale, changes)) = scale {
                                s.internal = Some(f.internal);
                                s.scale_changes = changes;
                                s.scale_range = Some(match s.scale_range {
                                    Some((lo, hi)) => (lo.min(scale), hi.max(scale)),
                                    None => (scale, scale),
                                });
                            }
                        }
                        // the camera for Foxglove, JPEG, at its rate (off by default)
                        // (on the host's clock, which only moves forward: the rig's starts
                        // again when it restarts)
                        if let (Some(rec), Some(every)) = (&recorder, camera_every)
                            && camera_due.ready(p.host_us, every)
                            && let Some(c) = fox::camera(p.host_us, &f.image)
                        {
                            rec.record(fox::event(p.host_us + photon_us, fox::Topic::Camera, &c));
                        }
                        if let Some(rec) = &recorder {
                            rec.record(crate::session::Event::Frame {
                                host_us: p.host_us + photon_us,
                                device_us: p.device_us,
                                width: f.internal.0,
                                height: f.internal.1,
                                ms: f.ms,
                                motion_to_photon_us: photon_us,
                                cpu_us: r.last_cpu.total(),
                                redout: f.redout,
                            });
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
pub(super) fn window_loop(
    (scene, wall): (&crate::scene::BakedScene, Arc<crate::contact::Wall>),
    options: crate::render::RenderOptions,
    win: crate::render::window::WindowOptions,
    rx: &Poses,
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

/// The renderer the frame thread will own (or why there is none), with its options.
pub(super) struct Frames {
    pub(super) renderer: Option<crate::render::Renderer>,
    pub(super) options: crate::render::RenderOptions,
    pub(super) stats: Arc<Mutex<FrameStats>>,
    /// A window opens its renderer on its own thread, with an adapter that can present.
    #[cfg(feature = "window")]
    pub(super) window_scene: Option<(BakedScene, Arc<crate::contact::Wall>)>,
}

/// Open the headless renderer and draw one frame before READY=1: drivers compile the
/// pipelines' shaders at their first draw (lavapipe: hundreds of ms), which must not fall into
/// the session. Without an adapter the haptic path goes on alone. `[service] render = "auto"`
/// renders only where the frames are seen: in the window, by a taker of frames
/// (`frames_taken`: the demo's contact sheet), or as the recorded or live camera
/// (`foxglove_camera_hz` above 0 with `record_dir` or `[foxglove] listen`).
pub(super) fn start_renderer(
    cfg: &DaemonConfig,
    baked: &BakedScene,
    scope: &Endoscope,
    wall: Arc<crate::contact::Wall>,
    frames_taken: bool,
) -> Frames {
    let sv = &cfg.file.service;
    let render = sv.render.renders(cfg.file.frames_seen(frames_taken));
    let options = crate::render::RenderOptions {
        width: sv.render_width,
        height: sv.render_height,
        // headless frames hold the rate by their size (a window keeps its render scale)
        scalable: sv.dynamic_resolution && !sv.window,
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
                "none (nothing shows the frames: [service] render = \"auto\" renders for a window or the Foxglove camera; true renders headless)".into()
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

/// The frame thread and what the watchdog and the metrics read of it.
pub(super) struct FrameThread {
    pub(super) thread: std::thread::JoinHandle<()>,
    pub(super) stop: Arc<AtomicBool>,
    /// Turns of the frame loop (the watchdog's evidence that it lives).
    pub(super) turns: Arc<AtomicU64>,
    pub(super) stats: Arc<Mutex<FrameStats>>,
    /// The live assessment's line, when it runs.
    pub(super) assessment: Option<Arc<Mutex<String>>>,
}

/// Start the frame loop on its own thread; with a window, wait (at most 60 s) until it shows
/// its first frame, so the watchdog never sees a frame loop that has not started yet.
pub(super) fn start_frame_thread(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    frames: Frames,
    scope: Endoscope,
    pose_rx: Poses,
    notifier: &Notifier,
    recorder: Option<crate::session::RecorderHandle>,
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
    let camera_hz = sv.foxglove_camera_hz;
    let pacing = (sv.dynamic_resolution && frames.renderer.is_some()).then(|| {
        crate::render::pacing::Pacing::new(crate::render::pacing::PacingParams::holding(
            hz,
            sv.min_render_scale,
        ))
    });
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
            frame_loop(
                pose_rx,
                scope,
                renderer,
                hz,
                t2,
                fs,
                s2,
                sheet,
                (pacing, recorder, camera_hz),
            )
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
