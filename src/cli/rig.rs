//! `endobridge rig`: link diagnostics without a scene (bring-up of rig firmware).

use super::*;

// `endobridge rig`'s flags (the subcommand's help is its doc in main.rs)
#[derive(clap::Args)]
pub(crate) struct RigArgs {
    /// Serial device (or a pty from `endobridge-sim play --pty`).
    #[arg(long, conflicts_with = "udp")]
    pub serial: Option<String>,
    #[arg(long, default_value_t = 921_600)]
    pub baud: u32,
    /// Local UDP address to listen on (with --peer).
    #[arg(long, requires = "peer")]
    pub udp: Option<String>,
    /// The rig's UDP address.
    #[arg(long)]
    pub peer: Option<String>,
    /// Sign and check every UDP frame with this key (64 hex digits, the rig's; SPEC.md §9).
    #[arg(long, requires = "udp")]
    pub key_file: Option<PathBuf>,
    /// CAN interface (e.g. can0, vcan0): frames as SPEC.md §6 maps them.
    #[arg(long, conflicts_with_all = ["serial", "udp"])]
    pub can: Option<String>,
    /// Calibration file (TOML); default: the example gastroscope rig.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Record the session (MCAP) here.
    #[arg(long)]
    pub record: Option<PathBuf>,
}

pub(crate) fn serve_rig(args: RigArgs) -> Result<()> {
    let RigArgs {
        serial,
        baud,
        udp,
        peer,
        key_file,
        can,
        calibration,
        seconds,
        record,
    } = args;
    use endobridge::rig::calibration::{Calibration, Calibrator};
    use endobridge::rig::link::{Backoff, LinkConfig};
    use endobridge::rig::transport::FrameContext;
    use endobridge_protocol::{Contact, Message, contact_flags};
    let cal = match &calibration {
        Some(p) => Calibration::load(p)?,
        None => Calibration::example(),
    };
    let recorder = match &record {
        Some(p) => Some(endobridge::session::Recorder::start(
            p,
            &endobridge::session::SessionInfo {
                calibration_toml: toml::to_string(&cal).unwrap_or_default(),
                scene_hash: String::new(),
            },
            65_536,
        )?),
        None => None,
    };
    let handle = recorder.as_ref().map(|r| r.handle.clone());
    let calibrator = std::sync::Arc::new(std::sync::Mutex::new(Calibrator::new(cal)));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let c2 = calibrator.clone();
    let answer = move |ctx: FrameContext| match ctx.frame.message {
        Message::RigSample(s) => {
            let _input = c2.lock().unwrap().apply(&s);
            // no contact model yet (the daemon issue): report no contact, command no force
            Some(Message::Contact(Contact {
                answers_seq: ctx.frame.header.seq,
                flags: contact_flags::FORCE_INHIBITED,
                ..Default::default()
            }))
        }
        _ => None,
    };
    // Ctrl-C (and SIGTERM) stop it cleanly with or without --seconds: counters printed, a
    // zero-force Contact sent
    let stopper = async move {
        use tokio::signal::unix::{SignalKind, signal};
        let mut term = signal(SignalKind::terminate()).ok();
        let until = async {
            match seconds {
                Some(s) => tokio::time::sleep(std::time::Duration::from_secs_f64(s)).await,
                None => std::future::pending().await,
            }
        };
        tokio::select! {
            _ = until => {}
            _ = tokio::signal::ctrl_c() => eprintln!("SIGINT: stopping"),
            _ = async { match term.as_mut() { Some(t) => { t.recv().await; } None => std::future::pending().await } } => eprintln!("SIGTERM: stopping"),
        }
        let _ = stop_tx.send(true);
    };
    use endobridge::service::config::{RigSection, TransportKind};
    let mut rig = RigSection::default();
    match (serial, udp, peer, can) {
        (_, _, _, Some(iface)) => {
            rig.transport = TransportKind::Can;
            rig.can = iface;
        }
        (Some(path), _, _, None) => {
            rig.device = path;
            rig.baud = baud;
        }
        (None, Some(local), Some(peer), None) => {
            rig.transport = TransportKind::Udp;
            (rig.udp_bind, rig.udp_peer) = (local, peer);
        }
        _ => bail!("say where the rig is: --serial PATH, --udp ADDR --peer ADDR, or --can IFACE"),
    }
    if let Some(k) = &key_file {
        use endobridge::service::config::{key_file_mode_warning, read_key_file};
        rig.udp_key = Some(read_key_file("--key-file", k)?);
        if let Some(w) = key_file_mode_warning("--key-file", k) {
            eprintln!("warning: {w}");
        }
    }
    let mut link = endobridge::service::spawn_link(
        &rig,
        None,
        endobridge::service::LinkParts {
            config: LinkConfig::default(),
            backoff: Backoff::new(rig.reconnect_initial_ms, rig.reconnect_max_ms),
            answer,
            stop: stop_rx,
            recorder: handle.clone(),
            probe: Default::default(),
        },
    )?;
    // the signal handlers are installed before the rig thread can print anything
    rt.block_on(async {
        tokio::select! {
            _ = stopper => {}
            _ = &mut link.done => {}
        }
    });
    let report = link.finish()?;
    if let (Some(r), Some(p)) = (recorder, &record) {
        let dropped = r.handle.dropped();
        let written = r.finish().warn_on_failure();
        println!(
            "recorded {written} events to {} ({dropped} dropped)",
            p.display()
        );
    }
    let c = report.counters;
    println!(
        "frames {} (samples {}), decode errors {} (CRC {}; each a resync), version errors {}, unknown {}, auth failures {}",
        c.frames,
        c.samples,
        c.decode_errors,
        c.crc_errors,
        c.version_errors,
        c.unknown_messages,
        c.auth_failures
    );
    println!(
        "sequence gaps {}, duplicates {}, stale events {}, reconnects {}, bad payloads {}, HelloRequests {}",
        c.sequence_gaps,
        c.duplicates,
        c.stale_events,
        c.reconnects,
        c.bad_payloads,
        c.hello_requests
    );
    println!(
        "stale input bytes {} (thrown away at open), resumed {} (without a Hello), kept handshakes refused {}",
        c.stale_input_bytes, c.resumes, c.resume_refused
    );
    println!("host latency {}", report.host_latency.summary());
    let cc = calibrator.lock().unwrap().counters;
    println!(
        "calibration clamped {:?}, non-finite {:?} (insertion, roll, up/down, left/right)",
        cc.clamped, cc.nonfinite
    );
    Ok(())
}
