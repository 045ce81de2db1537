//! The rig thread: the link on an OS thread of its own with a single-threaded tokio runtime,
//! at SCHED_FIFO where the system grants it and on a CPU of its own where there are two;
//! its start-up on the transport the configuration names.

use super::*;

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
pub(super) fn request_realtime(priority: u8) {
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
pub(super) fn own_cpu() {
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
pub(super) fn leave_the_rig_its_cpu(what: &str) {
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

pub(super) fn start_rig(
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
