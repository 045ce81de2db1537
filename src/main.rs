//! The `endobridge` command line: `demo` (the README's main job) and `bake`.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use endobridge::config::Scene;
use endobridge::preview::{self, Colouring};
use endobridge::scene::{self, BakedScene, Progress, cache};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "endobridge",
    version,
    about = "Hardware-in-the-loop core for endoscopy training simulators"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the rig link alone (no scene yet): handshake, supervision, calibration, and a
    /// zero-force Contact for every sample; prints the link's counters and host latency.
    Rig {
        /// Serial device (or a pty from `endobridge-sim play --pty`).
        #[arg(long, conflicts_with = "udp")]
        serial: Option<String>,
        #[arg(long, default_value_t = 921_600)]
        baud: u32,
        /// Local UDP address to listen on (with --peer).
        #[arg(long, requires = "peer")]
        udp: Option<String>,
        /// The rig's UDP address.
        #[arg(long)]
        peer: Option<String>,
        /// Sign and check every UDP frame with this key (64 hex digits, the rig's; SPEC.md §9).
        #[arg(long, requires = "udp")]
        key_file: Option<PathBuf>,
        /// CAN interface (e.g. can0, vcan0): frames as SPEC.md §6 maps them.
        #[arg(long, conflicts_with_all = ["serial", "udp"])]
        can: Option<String>,
        /// Calibration file (TOML); default: the example gastroscope rig.
        #[arg(long)]
        calibration: Option<PathBuf>,
        /// Stop after this many seconds (default: until Ctrl-C).
        #[arg(long)]
        seconds: Option<f64>,
        /// Record the session (MCAP) here.
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// Run the daemon: load (or bake) the scene, serve the rig, answer every sample with
    /// contact and force, publish poses to the frame loop; until SIGTERM or SIGINT.
    Run {
        /// Daemon configuration (see systemd/endobridge.toml).
        #[arg(long)]
        config: PathBuf,
        /// Use this serial device instead of the configured one (e.g. a simulator's pty).
        #[arg(long)]
        device: Option<String>,
        /// Stop after this many seconds.
        #[arg(long)]
        seconds: Option<f64>,
    },
    /// Render what the scope camera sees at one pose, headless, to a PNG.
    Render {
        /// A scene file, a mesh, a baked cache (.ebscene) or `phantom`.
        #[arg(long, default_value = "phantom")]
        scene: String,
        /// Phantom size (for `phantom`).
        #[arg(long)]
        triangles: Option<usize>,
        /// Insertion depth along the centre line.
        #[arg(long, default_value_t = 100.0)]
        insertion_mm: f64,
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        roll_deg: f64,
        /// Up/down knob (up positive; limits up 210°, down 90°).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        ud_deg: f64,
        /// Left/right knob (right positive; limits ±100°).
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        lr_deg: f64,
        #[arg(long, default_value_t = 640)]
        width: u32,
        #[arg(long, default_value_t = 512)]
        height: u32,
        /// How red-out is decided: whole-buffer (§4.6), centre2x2 (§5.2) or cpu (contact).
        #[arg(long, default_value = "whole-buffer")]
        redout: String,
        /// §5.1's vertex layout: one-pass or two-pass.
        #[arg(long, default_value = "one-pass")]
        layout: String,
        #[arg(long, default_value = "frame.png")]
        out: PathBuf,
    },
    /// Validate a daemon configuration, its calibration and its scene; exit 1 on errors.
    CheckConfig { file: PathBuf },
    /// Replay a recorded session (MCAP, or a raw .bin stream at 1 kHz) through the real
    /// decoder, supervisor, calibration, kinematics and contact model, on the recording's
    /// clock: as fast as possible, or at recorded speed.
    Replay {
        file: PathBuf,
        /// The daemon configuration whose scene, scope and force law to use (default: the
        /// built-in one, the phantom).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Keep the recorded pace instead of running as fast as possible.
        #[arg(long)]
        realtime: bool,
        /// Render the session to a PNG sequence here, with a contact sheet (contact_sheet.png).
        #[arg(long)]
        frames: Option<PathBuf>,
        /// One frame per this much session time.
        #[arg(long, default_value_t = 100)]
        frame_every_ms: u64,
        #[arg(long, default_value_t = 480)]
        width: u32,
        #[arg(long, default_value_t = 384)]
        height: u32,
    },
    /// Bake the built-in phantom and write its cache, stats, textures and preview pictures.
    Demo {
        /// Folder for everything the demo writes.
        #[arg(long, default_value = "demo-out")]
        out: PathBuf,
        /// Phantom size in triangles.
        #[arg(long, default_value_t = 100_000)]
        triangles: usize,
        /// Show the tour in a fullscreen window instead of rendering it headless (a build
        /// with `--features window`, and a display).
        #[arg(long)]
        window: bool,
        /// The window's monitor, by name or index (with --window).
        #[arg(long)]
        monitor: Option<String>,
    },
    /// Bake a scene (TOML), a mesh (OFF, OBJ, STL, ESFF) or `phantom` into a scene cache.
    Bake {
        /// Scene file, mesh file, or `phantom` for the built-in scene.
        input: String,
        /// The cache to write (default: the input's name with `.ebscene`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write the bake statistics as JSON here.
        #[arg(long)]
        stats: Option<PathBuf>,
        /// Override the phantom's triangle count.
        #[arg(long)]
        triangles: Option<usize>,
        /// Also write a picture of the patches (PNG) here.
        #[arg(long)]
        preview: Option<PathBuf>,
        /// Also write the baked vertices as ESFF (thesis A.2, vertex layout of B.1) here.
        #[arg(long)]
        esff: Option<PathBuf>,
    },
}

/// indicatif bar over the bake stages (hidden when stderr is not a terminal).
struct Bars {
    bar: indicatif::ProgressBar,
}

impl Bars {
    fn new() -> Self {
        let bar = indicatif::ProgressBar::new(scene::STAGES.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} bake [{bar:30.cyan/blue}] {pos}/{len} {msg:12} {elapsed}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        Self { bar }
    }
}

impl Progress for Bars {
    fn stage(&self, _i: usize, name: &'static str) {
        self.bar.set_message(name);
    }
    fn done(&self, _i: usize, name: &'static str, ms: f64) {
        self.bar.println(format!("  {name:<12} {ms:9.1} ms"));
        self.bar.inc(1);
    }
}

fn scene_for(input: &str, triangles: Option<usize>) -> Result<Scene> {
    Ok(Scene::from_source(input, triangles, Path::new("."))?)
}

fn run_bake(scene: &Scene) -> Result<BakedScene> {
    let bars = Bars::new();
    let baked = scene::bake(scene, &bars);
    bars.bar.finish_and_clear();
    Ok(baked?)
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    cache::write_atomic(path, text.as_bytes())?;
    Ok(())
}

fn print_summary(b: &BakedScene) {
    let s = &b.meta.stats;
    println!("source            {}", s.source);
    println!("triangles         {}", s.triangles);
    println!(
        "vertices          {} ({} duplicated at patch borders)",
        s.vertices, s.duplicated_vertices
    );
    println!(
        "patches           {} ({} single-triangle patches merged)",
        s.patches, s.single_patches_merged
    );
    println!("border triangles  {}", s.border_triangles);
    println!(
        "edges             {} boundary, {} non-manifold; {} triangles flipped",
        s.boundary_edges, s.nonmanifold_edges, s.flipped_triangles
    );
    println!(
        "uv stretch        mean {:.3}, max {:.3}",
        s.mean_uv_stretch, s.max_uv_stretch
    );
    println!(
        "centre line       {} points, {:.1} mm, {:.1}% inside the lumen, wall/radius {:.2}",
        s.centerline_points,
        s.centerline_length_mm,
        100.0 * s.centerline_inside_fraction,
        s.centerline_wall_ratio_mean
    );
    if let Some(z) = s.zline_position_mm {
        println!("z-line            at {z:.1} mm");
    }
    println!("mucous patches    {}", s.mucous_patches);
    println!("non-finite values {}", s.nonfinite_values);
    println!("bake time         {:.0} ms", s.total_ms);
}

#[allow(clippy::too_many_arguments)]
fn serve_rig(
    serial: Option<String>,
    baud: u32,
    udp: Option<String>,
    peer: Option<String>,
    key_file: Option<PathBuf>,
    can: Option<String>,
    calibration: Option<PathBuf>,
    seconds: Option<f64>,
    record: Option<PathBuf>,
) -> Result<()> {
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
        c.frames, c.samples, c.decode_errors, c.crc_errors, c.version_errors, c.unknown_messages, c.auth_failures
    );
    println!(
        "sequence gaps {}, duplicates {}, stale events {}, reconnects {}",
        c.sequence_gaps, c.duplicates, c.stale_events, c.reconnects
    );
    println!("host latency {}", report.host_latency.summary());
    let cc = calibrator.lock().unwrap().counters;
    println!(
        "calibration clamped {:?}, non-finite {:?} (insertion, roll, up/down, left/right)",
        cc.clamped, cc.nonfinite
    );
    Ok(())
}

fn replay(
    file: &Path,
    config: Option<&Path>,
    realtime: bool,
    frames: Option<(PathBuf, u64, u32, u32)>,
) -> Result<()> {
    use endobridge::service::{self, config::DaemonConfig, notify::Notifier, replay};
    use endobridge::session::{self, raw::RawStream};
    let name = file.display().to_string();
    // an MCAP recording is read whole, damaged parts skipped and named; a raw stream is
    // replayed from the file's bytes as read
    enum Source {
        Mcap(session::Recording),
        Raw(RawStream),
    }
    let source = if file.extension().and_then(|e| e.to_str()) == Some("bin") {
        Source::Raw(RawStream::read(file, 1000)?)
    } else {
        Source::Mcap(session::read_recording(file)?)
    };
    let no_meta = std::collections::BTreeMap::new();
    let (meta, pieces_total, bytes) = match &source {
        Source::Mcap(r) => {
            for l in r.health.lines(&name) {
                eprintln!("warning: {l}");
            }
            (
                &r.metadata,
                r.rx.len(),
                r.rx.iter().map(|c| c.1.len()).sum::<usize>(),
            )
        }
        Source::Raw(s) => (&no_meta, s.len(), s.len_bytes()),
    };
    if pieces_total == 0 {
        bail!("{name}: no received bytes to replay")
    }
    let cfg = match config {
        Some(p) => DaemonConfig::load(p)?,
        None => DaemonConfig::builtin(),
    };
    let cal = match meta.get("calibration").filter(|t| !t.is_empty()) {
        Some(t) => {
            endobridge::rig::calibration::Calibration::parse(&format!("{name} (calibration)"), t)?
        }
        None => service::calibration_of(&cfg)?,
    };
    let (baked, how) = service::load_scene(&cfg, &Notifier::default())?;
    eprintln!("{how}");
    let mut haptic = service::haptic_path(&cfg, &baked, cal)?;
    let mut renderer = match &frames {
        Some((dir, _, w, h)) => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
            Some(endobridge::render::Renderer::new(
                &baked,
                endobridge::render::RenderOptions {
                    width: *w,
                    height: *h,
                    redout: cfg.file.service.redout,
                    ..Default::default()
                },
            )?)
        }
        None => None,
    };
    drop(baked);
    let bar = indicatif::ProgressBar::new(pieces_total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} replay [{bar:30.cyan/blue}] {pos}/{len} chunks {msg} {elapsed}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    if renderer.is_none() {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut sheet: Vec<endobridge::render::sheet::SheetFrame> = Vec::new();
    let mut next_frame_us = 0u64;
    let mut saved = 0usize;
    let mut frame_error: Option<anyhow::Error> = None;
    let link = endobridge::rig::link::LinkConfig {
        stale_after_us: cfg.file.rig.stale_after_ms * 1000,
        sample_rate_hz: cfg.file.rig.sample_rate_hz,
        ..Default::default()
    };
    let mut on_frame = |ctx: endobridge::rig::transport::FrameContext| {
        let answer = haptic.answer(&ctx);
        bar.inc(1);
        if let (Some(r), Some(p), Some((dir, every, _, _))) =
            (renderer.as_mut(), haptic.last, &frames)
            && answer.is_some()
            && p.device_us >= next_frame_us
            && frame_error.is_none()
        {
            next_frame_us = p.device_us + every * 1000;
            let tube = haptic.scope.tube(&p.pose, 2.0);
            match r.render_view(&p.pose.world_from_tip, Some(&tube), p.contact.in_contact) {
                Ok(f) => {
                    let path = dir.join(format!("frame_{:08}.png", p.device_us / 1000));
                    if let Err(e) = f.image.save(&path) {
                        frame_error = Some(anyhow::anyhow!("{}: {e}", path.display()));
                    }
                    saved += 1;
                    bar.set_message(format!("{saved} frames"));
                    sheet.push(endobridge::render::sheet::SheetFrame {
                        t_s: p.device_us as f64 / 1e6,
                        image: f.image,
                        in_contact: p.contact.in_contact,
                    });
                }
                Err(e) => frame_error = Some(e.into()),
            }
        }
        answer
    };
    let r = match &source {
        Source::Mcap(rec) => replay::replay(&rec.rx, link, &mut on_frame, realtime),
        Source::Raw(s) => replay::replay(s.chunks(), link, &mut on_frame, realtime),
    };
    bar.finish_and_clear();
    if let Some(e) = frame_error {
        return Err(e);
    }
    if let Some((dir, ..)) = &frames {
        // at most 48 thumbnails, evenly through the session
        let step = sheet.len().div_ceil(48).max(1);
        let picked: Vec<_> = sheet.into_iter().step_by(step).collect();
        let path = dir.join("contact_sheet.png");
        endobridge::render::sheet::contact_sheet(&picked, 8, 200)
            .save(&path)
            .with_context(|| format!("{}: cannot write", path.display()))?;
        println!(
            "frames {saved} PNGs in {}, contact sheet {} ({} thumbnails)",
            dir.display(),
            path.display(),
            picked.len()
        );
    }
    let c = r.counters;
    println!(
        "replayed {} ({} chunks, {bytes} bytes, {:.2} s of session) in {:.3} s ({:.0}x real time)",
        file.display(),
        r.pieces,
        r.span_s,
        r.took_s,
        r.span_s / r.took_s.max(1e-9)
    );
    println!(
        "frames {} (samples {}), decode errors {} (CRC {}), version errors {}, sequence gaps {}, duplicates {}, stale events {}",
        c.frames,
        c.samples,
        c.decode_errors,
        c.crc_errors,
        c.version_errors,
        c.sequence_gaps,
        c.duplicates,
        c.stale_events
    );
    let h = haptic.stats;
    println!(
        "contacts {} sent: {} samples in contact ({} touches), deepest {:.2} mm, strongest {:.2} N",
        r.contacts.len(),
        h.in_contact,
        h.touches,
        h.max_depth_mm,
        h.max_force_n
    );
    println!(
        "answers {}, contact digest {:08x}, frame digest {:08x} (the same recording always gives the same digests)",
        r.sent,
        replay::contact_digest(&r.contacts),
        r.tx_digest
    );
    // the exit status says whether the file was whole (README, "replay")
    let status = match &source {
        Source::Mcap(rec) if !rec.health.damage.is_empty() => {
            println!(
                "damaged: {} part(s) of {name} skipped ({} bytes; see the warnings above): exit status {}",
                rec.health.damage.len(),
                rec.health.skipped_bytes(),
                session::EXIT_DAMAGED
            );
            session::EXIT_DAMAGED
        }
        Source::Mcap(rec) if rec.health.cut_short.is_some() => {
            println!(
                "cut short: {name} has no end (replayed up to its last complete chunk): exit status {}",
                session::EXIT_CUT_SHORT
            );
            session::EXIT_CUT_SHORT
        }
        Source::Raw(s) if c.decode_errors > 0 => {
            // a raw stream has no checksums of its own: frames that do not decode are its damage
            let at: Vec<String> = r
                .undecoded
                .iter()
                .take(8)
                .filter_map(|&(k, _, n)| s.offset_of(k).map(|o| format!("{n} at byte {o}")))
                .collect();
            let more = if r.undecoded.len() > at.len() { ", ..." } else { "" };
            eprintln!(
                "warning: {name} is damaged: {} frames do not decode ({}{more}); the decoder picked up again at the next delimiter after each",
                c.decode_errors,
                at.join(", ")
            );
            println!(
                "damaged: {} frames of {name} do not decode: exit status {}",
                c.decode_errors,
                session::EXIT_DAMAGED
            );
            session::EXIT_DAMAGED
        }
        _ => 0,
    };
    if status != 0 {
        use std::io::Write;
        let _ = std::io::stdout().flush();
        std::process::exit(status);
    }
    Ok(())
}

/// The demo's second half: the shipped scenarios through the daemon's haptic path on the
/// baked phantom, a table of what they touched, and a picture of the scope in each.
fn demo_sessions(baked: &BakedScene, out: &Path, view: glam::Vec3) -> Result<()> {
    use endobridge::preview::Overlay;
    use endobridge::service::{self, config::DaemonConfig, replay};
    let cfg = DaemonConfig::builtin();
    let mut haptic = service::haptic_path(
        &cfg,
        baked,
        endobridge::rig::calibration::Calibration::example(),
    )?;
    let mut overlays = Vec::new();
    println!();
    println!("scenario        samples  in contact  touches  deepest  strongest  haptic path p99");
    let mut red = Vec::new();
    for (name, rgb) in [
        ("retroflexion", [255, 240, 60]),
        ("intubation", [90, 230, 90]),
        ("wall-push", [255, 150, 30]),
    ] {
        let Some(sc) = endobridge_sim::builtin(name) else {
            continue;
        };
        let chunks = sc.chunks(usize::MAX);
        haptic.stats = Default::default();
        let mut times = endobridge_stats::LatencyHistogram::default();
        let mut deepest: Option<endobridge::service::haptic::FramePose> = None;
        let mut touches: Vec<glam::DVec3> = Vec::new();
        let link = endobridge::rig::link::LinkConfig::default();
        replay::replay(
            &chunks,
            link,
            &mut |ctx| {
                let t = std::time::Instant::now();
                let r = haptic.answer(&ctx);
                times.record(t.elapsed().as_micros() as u64);
                if let Some(p) = haptic.last {
                    // the moment worth drawing: deepest in the wall, most bent, furthest in
                    let bent = |q: &endobridge::service::haptic::FramePose| {
                        q.contact.depth_mm + q.pose.bend_rad + q.pose.insertion_mm * 1e-3
                    };
                    if deepest.as_ref().is_none_or(|d| bent(&p) > bent(d)) {
                        deepest = Some(p);
                    }
                    if p.contact.in_contact && p.seq % 50 == 0 {
                        touches.push(p.pose.tip_mm());
                    }
                }
                r
            },
            false,
        );
        let h = haptic.stats;
        println!(
            "{name:<14} {:>8}  {:>10}  {:>7}  {:>5.1} mm  {:>7.2} N  {:>9} µs",
            h.samples,
            h.in_contact,
            h.touches,
            h.max_depth_mm,
            h.max_force_n,
            times.quantile(0.99).unwrap_or(0)
        );
        if let Some(p) = deepest {
            let tube = haptic.scope.tube(&p.pose, 2.0);
            overlays.push(Overlay {
                points: tube.points,
                rgb,
                radius_px: 2,
            });
        }
        red.extend(touches);
    }
    overlays.push(Overlay {
        points: red,
        rgb: [230, 30, 30],
        radius_px: 3,
    });
    let pic = out.join("scope.png");
    preview::render_with(baked, Colouring::Tissue, view, 900, 1200, &overlays)
        .save(&pic)
        .with_context(|| format!("{}: cannot write", pic.display()))?;
    println!(
        "scope picture     {} (the tube at each scenario's deepest or most bent moment: intubation green, wall push orange, retroflexion yellow; tip positions in contact red)",
        pic.display()
    );
    Ok(())
}

fn render_one(
    scene: &str,
    triangles: Option<usize>,
    input: endobridge::rig::calibration::ScopeInput,
    (width, height): (u32, u32),
    (redout, layout): (&str, &str),
    out: &Path,
) -> Result<()> {
    use endobridge::render::{RedoutSource, RenderOptions, Renderer, VertexLayout};
    let redout: RedoutSource = serde_json::from_value(serde_json::Value::String(redout.into()))
        .map_err(|_| anyhow::anyhow!("--redout {redout}: give whole-buffer, centre2x2 or cpu"))?;
    let layout: VertexLayout = serde_json::from_value(serde_json::Value::String(layout.into()))
        .map_err(|_| anyhow::anyhow!("--layout {layout}: give one-pass or two-pass"))?;
    let baked = if scene.ends_with(".ebscene") {
        cache::load(Path::new(scene), None)?
    } else {
        run_bake(&scene_for(scene, triangles)?)?
    };
    let cfg = endobridge::service::config::DaemonConfig::builtin();
    let mut haptic = endobridge::service::haptic_path(
        &cfg,
        &baked,
        endobridge::rig::calibration::Calibration::example(),
    )?;
    let pose = haptic.scope.pose(&input);
    let contact = haptic.probe.contact(&pose);
    let mut r = Renderer::new(
        &baked,
        RenderOptions {
            width,
            height,
            redout,
            layout,
            ..Default::default()
        },
    )?;
    let tube = haptic.scope.tube(&pose, 2.0);
    let f = r.render_view(&pose.world_from_tip, Some(&tube), contact.in_contact)?;
    f.image
        .save(out)
        .with_context(|| format!("{}: cannot write", out.display()))?;
    println!(
        "rendered {width}×{height} on {} in {:.1} ms{} ({} vertices, {:.2} MB of vertex buffers, {layout:?}); tip at {:.1} mm, {} ; wrote {}",
        r.adapter,
        f.ms,
        if f.redout { " (red-out)" } else { "" },
        r.vertex_count,
        r.bytes.vertices as f64 / 1e6,
        pose.insertion_mm,
        match contact.tip_distance_mm {
            Some(d) => format!("wall {d:.1} mm from the tip centre"),
            None => "no wall within reach".into(),
        },
        out.display()
    );
    Ok(())
}

/// The demo's last act: the daemon over an internal pty, the `tour` scenario, frames.
fn demo_tour(
    triangles: usize,
    cache: &Path,
    out: &Path,
    window: Option<Option<String>>,
) -> Result<()> {
    use endobridge::service::{config::DaemonConfig, tour};
    let mut cfg = DaemonConfig::builtin();
    if let Some(monitor) = window {
        cfg.file.service.window = true;
        cfg.file.service.window_monitor = monitor;
    }
    cfg.file.scene.triangles = Some(triangles);
    cfg.file.scene.cache = Some(cache.display().to_string());
    cfg.file.service.render_width = 480;
    cfg.file.service.render_height = 384;
    cfg.file.service.frame_hz = 30.0;
    let sc = endobridge_sim::builtin("tour").context("the tour scenario")?;
    println!();
    println!(
        "tour              the daemon on an internal pty, {:.0} s of the `tour` scenario at {} Hz (real time)...",
        sc.duration_s(),
        sc.rate_hz
    );
    let r = tour::tour(&cfg, &sc, &out.join("contact_sheet.png"))?;
    let h = &r.run.haptic;
    let f = &r.run.frame;
    println!(
        "  samples         {} sent, {} answered",
        r.samples, r.answers
    );
    println!(
        "  round trip      {} (rig side: sample written to its Contact read)",
        r.round_trip.summary()
    );
    println!("  host latency    {}", r.run.link.host_latency.summary());
    println!(
        "  contacts        {} samples in contact ({} touches), deepest {:.1} mm, strongest {:.2} N",
        h.in_contact, h.touches, h.max_depth_mm, h.max_force_n
    );
    println!(
        "  frames          {} rendered ({:.1} FPS) on {}, {} red-out",
        f.rendered,
        f.rendered as f64 / r.scenario_s.max(1e-9),
        f.renderer,
        f.redout_frames
    );
    println!(
        "  motion to photon {}",
        f.motion_to_photon.summary().replace("answers", "frames")
    );
    if cfg.file.service.window {
        println!("  contact sheet   none (the frames went to the window)");
    } else {
        println!(
            "  contact sheet   {} ({} frames, every 0.5 s; red frames: in contact)",
            r.sheet.display(),
            r.sheet_frames
        );
    }
    Ok(())
}

fn run_daemon(config: &Path, device: Option<String>, seconds: Option<f64>) -> Result<()> {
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
    if let Some((p, n)) = &report.recorded {
        println!("recorded {n} events to {}", p.display());
    }
    Ok(())
}

fn check_config(file: &Path) -> Result<()> {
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

fn main() -> Result<()> {
    let cli = Cli::parse();
    // the demo's table is for people: only warnings in between
    let _logs = endobridge::service::init_logs(if matches!(cli.command, Command::Demo { .. }) {
        tracing::Level::WARN
    } else {
        tracing::Level::INFO
    });
    match cli.command {
        Command::Rig {
            serial,
            baud,
            udp,
            peer,
            key_file,
            can,
            calibration,
            seconds,
            record,
        } => serve_rig(serial, baud, udp, peer, key_file, can, calibration, seconds, record)?,
        Command::Replay {
            file,
            config,
            realtime,
            frames,
            frame_every_ms,
            width,
            height,
        } => replay(
            &file,
            config.as_deref(),
            realtime,
            frames.map(|d| (d, frame_every_ms.max(1), width, height)),
        )?,
        Command::Run {
            config,
            device,
            seconds,
        } => run_daemon(&config, device, seconds)?,
        Command::CheckConfig { file } => check_config(&file)?,
        Command::Render {
            scene,
            triangles,
            insertion_mm,
            roll_deg,
            ud_deg,
            lr_deg,
            width,
            height,
            redout,
            layout,
            out,
        } => render_one(
            &scene,
            triangles,
            endobridge::rig::calibration::ScopeInput {
                insertion_mm,
                roll_rad: roll_deg.to_radians(),
                bend_ud_rad: ud_deg.to_radians(),
                bend_lr_rad: lr_deg.to_radians(),
                buttons: 0,
            },
            (width, height),
            (&redout, &layout),
            &out,
        )?,
        Command::Bake {
            input,
            out,
            stats,
            triangles,
            preview: pic,
            esff,
        } => {
            let scene = scene_for(&input, triangles)?;
            let out = out.unwrap_or_else(|| {
                let stem = if input == "phantom" {
                    "phantom".into()
                } else {
                    Path::new(&input).with_extension("").display().to_string()
                };
                PathBuf::from(format!("{stem}.ebscene"))
            });
            let baked = run_bake(&scene)?;
            cache::save(&out, &baked)?;
            if let Some(p) = stats {
                write_json(&p, &baked.meta.stats)?;
            }
            if let Some(p) = esff {
                cache::write_atomic(&p, scene::to_esff(&baked).as_bytes())?;
            }
            if let Some(p) = pic {
                preview::render(
                    &baked,
                    Colouring::Patches,
                    glam::Vec3::new(0.3, -1.0, 0.1),
                    900,
                    1200,
                )
                .save(&p)
                .with_context(|| format!("{}: cannot write the preview", p.display()))?;
            }
            print_summary(&baked);
            println!("wrote             {}", out.display());
        }
        Command::Demo {
            out,
            triangles,
            window,
            monitor,
        } => {
            if window && !cfg!(feature = "window") {
                bail!(
                    "--window: this endobridge was built without the window feature \
                     (cargo run --release --features window -- demo --window)"
                );
            }
            std::fs::create_dir_all(&out)
                .with_context(|| format!("{}: cannot create", out.display()))?;
            let scene = scene_for("phantom", Some(triangles))?;
            let baked = run_bake(&scene)?;
            let cache_path = out.join("phantom.ebscene");
            cache::save(&cache_path, &baked)?;
            let t = std::time::Instant::now();
            let again = cache::load(&cache_path, Some(baked.meta.input_hash))?;
            let load_ms = t.elapsed().as_secs_f64() * 1e3;
            if cache::to_bytes(&again) != cache::to_bytes(&baked) {
                bail!("the cache did not load back identically");
            }
            write_json(&out.join("stats.json"), &baked.meta.stats)?;
            let textures: Vec<_> = baked
                .meta
                .textures
                .iter()
                .filter_map(|t| baked.texture(&t.name))
                .collect();
            for t in &textures {
                t.save_png(&out.join(format!("{}.png", t.name)))?;
            }
            preview::texture_sheet(&textures, 256).save(out.join("textures.png"))?;
            let view = glam::Vec3::new(0.3, -1.0, 0.1);
            preview::render(&baked, Colouring::Patches, view, 900, 1200)
                .save(out.join("patches.png"))?;
            preview::render(&baked, Colouring::Tissue, view, 900, 1200)
                .save(out.join("tissue.png"))?;
            print_summary(&baked);
            println!(
                "cache             {} ({:.1} MB, loads in {load_ms:.1} ms)",
                cache_path.display(),
                std::fs::metadata(&cache_path)?.len() as f64 / 1e6
            );
            println!(
                "pictures          {0}/patches.png, {0}/tissue.png, {0}/textures.png ({1}), one PNG per texture",
                out.display(),
                textures
                    .iter()
                    .map(|t| t.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
            demo_sessions(&baked, &out, view)?;
            demo_tour(
                triangles,
                &cache_path,
                &out,
                window.then(|| monitor.clone()),
            )?;
        }
    }
    Ok(())
}
