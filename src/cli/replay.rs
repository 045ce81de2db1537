//! `endobridge replay`: a recording through the daemon's haptic path on its own clock.

use super::*;

/// One pose's frame with its tube, the case's state as recorded, the exposure on the
/// recording's clock.
fn draw(
    r: &mut endobridge::render::Renderer,
    scope: &endobridge::scope::Endoscope,
    p: &endobridge::pose::FramePose,
) -> Result<endobridge::render::Frame, endobridge::render::RenderError> {
    let tube = scope.tube(&p.pose, 2.0);
    r.set_frame_time(p.device_us as f64 * 1e-6);
    r.set_shape(p.shape);
    r.set_lens_smear(p.case.soil);
    r.set_lake_level(p.case.lake_mm);
    let touching = p.contact.in_contact && !p.case.submerged;
    r.render_view(&p.pose.world_from_tip, Some(&tube), touching)
}

/// `replay --export`: where, and how often the scope and the camera.
pub(crate) struct ExportArgs {
    pub out: PathBuf,
    pub scene_hz: f64,
    pub camera_hz: f64,
    pub size: (u32, u32),
}

pub(crate) fn replay(
    file: &Path,
    config: Option<&Path>,
    realtime: bool,
    frames: Option<(PathBuf, u64, u32, u32)>,
    export: Option<ExportArgs>,
) -> Result<()> {
    use endobridge::load;
    use endobridge::service::{self, config::DaemonConfig, notify::Notifier, replay};
    use endobridge::session::{self, Source};
    let name = file.display().to_string();
    if let Some(e) = &export {
        if e.out.extension().is_none_or(|x| x != "mcap") {
            bail!("--export {}: give a path ending in .mcap", e.out.display());
        }
        for (flag, hz) in [("--export-hz", e.scene_hz), ("--camera-hz", e.camera_hz)] {
            if !(hz.is_finite() && (0.0..=1000.0).contains(&hz)) {
                bail!("{flag} {hz}: give a rate between 0 (none) and 1000");
            }
        }
        if std::fs::canonicalize(&e.out).ok() == std::fs::canonicalize(file).ok() && e.out.exists()
        {
            bail!(
                "--export {}: that is the recording being replayed",
                e.out.display()
            );
        }
    }
    // an MCAP recording is read whole, damaged parts skipped and named; a raw stream is
    // replayed from the file's bytes as read
    let source = Source::read(file)?;
    if let Source::Mcap(r) = &source {
        for l in r.health.lines(&name) {
            eprintln!("warning: {l}");
        }
    }
    let (pieces_total, bytes) = (source.pieces(), source.bytes());
    if pieces_total == 0 {
        bail!("{name}: no received bytes to replay")
    }
    let cfg = match config {
        Some(p) => DaemonConfig::load(p)?,
        None => DaemonConfig::builtin(),
    };
    let cal = match source.recorded_calibration() {
        Some(t) => {
            endobridge::rig::calibration::Calibration::parse(&format!("{name} (calibration)"), t)?
        }
        None => load::calibration_of(&cfg)?,
    };
    // the renderer below is the only reader of the visible sets
    let camera = export.as_ref().is_some_and(|e| e.camera_hz > 0.0);
    let drawn = if frames.is_some() || camera {
        load::Drawn::Yes
    } else {
        load::Drawn::No
    };
    let (baked, how) = load::load_scene(&cfg, &Notifier::default(), drawn)?;
    eprintln!("{how}");
    // a recording of another scene replays, but its contacts are not the live run's
    let scene_hash = format!("{:016x}", baked.meta.input_hash);
    // the force's lines on the plots, as the daemon gives them
    let limits = endobridge::session::foxglove::Limits::of(
        &endobridge::assess::run::thresholds(&cfg).unwrap_or(baked.meta.assessment),
        &cfg.file.force,
    );
    if let Some(recorded) = source
        .metadata()
        .get("scene_hash")
        // (a hash as the daemon writes it: 16 hex digits; another was not made by a bake)
        .filter(|h| h.len() == 16 && h.chars().all(|c| c.is_ascii_hexdigit()) && **h != scene_hash)
    {
        eprintln!(
            "warning: {name} was recorded on another scene (hash {recorded}) than {} gives ({scene_hash}): the contacts will differ from the live run's; give the daemon's configuration with --config",
            config.map_or("the built-in configuration".to_string(), |p| p
                .display()
                .to_string())
        );
    }
    let calibration_toml = toml::to_string(&cal).unwrap_or_default();
    let mut haptic = service::haptic::haptic_path(&cfg, &baked, cal)?;
    if let Some((dir, ..)) = &frames {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    let size = match (&frames, &export) {
        (Some((_, _, w, h)), _) => (*w, *h),
        (None, Some(e)) => e.size,
        _ => (0, 0),
    };
    let mut renderer = if drawn == load::Drawn::Yes {
        Some(endobridge::render::Renderer::sharing_wall(
            &baked,
            endobridge::render::RenderOptions {
                width: size.0,
                height: size.1,
                redout: cfg.file.service.redout,
                ..Default::default()
            },
            haptic.probe.wall.clone(),
        )?)
    } else {
        None
    };
    // the viewable copy: endobridge's channels (the received bytes first, as recorded) and
    // Foxglove's, written through the daemon's own recorder, waiting rather than dropping
    let exporter = match &export {
        Some(e) => {
            let rec = session::Recorder::start(
                &e.out,
                &session::SessionInfo {
                    calibration_toml,
                    scene_hash: scene_hash.clone(),
                },
                4096,
            )?;
            let h = rec.handle.clone();
            use endobridge::session::foxglove as fox;
            if let Some(w) = fox::wall_of(0, &baked, cfg.file.service.foxglove_wall_triangles) {
                h.record_waiting(fox::event(0, fox::Topic::Wall, &w));
            }
            for (t, b) in source.chunks() {
                h.record_waiting(session::Event::Rx {
                    host_us: t,
                    bytes: bytes::Bytes::copy_from_slice(b),
                });
            }
            Some((rec, h))
        }
        None => None,
    };
    // the recording's first received bytes: where the replay's clock (`ctx.now_us`) starts
    let t0 = source.chunks().next().map_or(0, |(t, _)| t);
    // the scope's and the camera's periods (µs; None: off), each kept by an `Every` on the
    // host's clock, which only moves forward (a rig that restarts starts its own again)
    let every = |hz: f64| (hz > 0.0).then(|| (1e6 / hz) as u64);
    let scene_every = export.as_ref().and_then(|e| every(e.scene_hz));
    let camera_every = export.as_ref().and_then(|e| every(e.camera_hz));
    let (mut scene_due, mut camera_due) = (
        endobridge::rig::link::Every::default(),
        endobridge::rig::link::Every::default(),
    );
    let mut cameras = 0usize;
    drop(baked);
    let bar = indicatif::ProgressBar::new(pieces_total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} replay [{bar:30.cyan/blue}] {pos}/{len} chunks {msg} {elapsed}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    if renderer.is_none() && exporter.is_none() {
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
        // a copy whose writing failed (a full disk) is not fed further: the failure is said
        // at the end
        if let Some((_, h)) = exporter.as_ref().filter(|(_, h)| h.failed().is_none()) {
            use endobridge::session::foxglove as fox;
            // the replay's clock starts at the first chunk; the copy keeps the recording's
            let t = ctx.now_us + t0;
            if let endobridge_protocol::Message::RigSample(s) = ctx.frame.message {
                h.record_waiting(session::Event::Sample {
                    host_us: t,
                    device_us: ctx.frame.header.time_us,
                    seq: ctx.frame.header.seq,
                    sample: s,
                });
            }
            if let (Some(endobridge_protocol::Message::Contact(c)), Some(p)) =
                (&answer, haptic.last)
            {
                h.record_waiting(session::Event::Contact {
                    host_us: t,
                    contact: *c,
                });
                if let Some(every) = scene_every
                    && scene_due.ready(t, every)
                {
                    let curve = haptic.scope.tube(&p.pose, 2.0);
                    for e in fox::scope(t, &p, &curve, &limits) {
                        h.record_waiting(e);
                    }
                }
                if let (Some(r), Some(every)) = (renderer.as_mut(), camera_every)
                    && frame_error.is_none()
                    && camera_due.ready(t, every)
                {
                    match draw(r, &haptic.scope, &p) {
                        Ok(f) => {
                            if let Some(c) = fox::camera(t, &f.image) {
                                h.record_waiting(fox::event(t, fox::Topic::Camera, &c));
                                cameras += 1;
                                bar.set_message(format!("{cameras} camera frames"));
                            }
                        }
                        Err(e) => frame_error = Some(e.into()),
                    }
                }
            }
        }
        if let (Some(r), Some(p), Some((dir, every, _, _))) =
            (renderer.as_mut(), haptic.last, &frames)
            && answer.is_some()
            && p.device_us >= next_frame_us
            && frame_error.is_none()
        {
            next_frame_us = p.device_us + every * 1000;
            match draw(r, &haptic.scope, &p) {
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
    let r = replay::replay(source.chunks(), link, &mut on_frame, realtime);
    bar.finish_and_clear();
    if let Some(e) = frame_error {
        return Err(e);
    }
    if let (Some((rec, h)), Some(e)) = (exporter, &export) {
        // the link's counters over the session, as the daemon records them
        for (t, c) in &r.counters_over_time {
            h.record_waiting(session::Event::Link {
                host_us: *t + t0,
                json: c.to_json(),
            });
        }
        drop(h);
        let report = rec.finish();
        if report.failed() {
            bail!("--export {}: {report}", e.out.display());
        }
        let size = std::fs::metadata(&e.out).map(|m| m.len()).unwrap_or(0);
        println!(
            "exported {} ({} messages, {:.1} MB{}): open it in Foxglove",
            e.out.display(),
            report.written,
            size as f64 / 1e6,
            if cameras > 0 {
                format!(", {cameras} camera frames")
            } else {
                String::new()
            }
        );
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
            let more = if r.undecoded.len() > at.len() {
                ", ..."
            } else {
                ""
            };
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
