//! `endobridge demo`: bake the phantom, play the scenarios through the haptic path and the
//! daemon's tour, write the pictures.

use super::*;

/// `endobridge demo`: the README's main job on the built-in phantom.
pub(crate) fn demo(
    out: PathBuf,
    triangles: usize,
    window: bool,
    monitor: Option<String>,
) -> Result<()> {
    if window && !cfg!(feature = "window") {
        bail!(
            "--window: this endobridge was built without the window feature \
                     (cargo run --release --features window -- demo --window)"
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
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
    preview::render(&baked, Colouring::Patches, view, 900, 1200).save(out.join("patches.png"))?;
    preview::render(&baked, Colouring::Tissue, view, 900, 1200).save(out.join("tissue.png"))?;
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
    Ok(())
}

/// The demo's second half: the shipped scenarios through the daemon's haptic path on the
/// baked phantom, a table of what they touched, and a picture of the scope in each.
pub(crate) fn demo_sessions(baked: &BakedScene, out: &Path, view: glam::Vec3) -> Result<()> {
    use endobridge::preview::Overlay;
    use endobridge::service::{self, config::DaemonConfig, replay};
    let cfg = DaemonConfig::builtin();
    let mut haptic = service::haptic::haptic_path(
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

/// The demo's last act: the daemon over an internal pty, the `tour` scenario, frames.
pub(crate) fn demo_tour(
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
    // the tour recorded, and its report written when it ends, as the cabinet's daemon does
    let sessions = out.join("sessions");
    cfg.file.service.record_dir = Some(sessions.display().to_string());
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
    if let Some(l) = &r.run.assessment {
        println!(
            "  assessment      {}",
            l.trim_start_matches("metrics: assessment ")
        );
    }
    if let Some(json) = &r.run.report {
        let a: endobridge::assess::Assessment = serde_json::from_slice(
            &std::fs::read(json).with_context(|| format!("{}: cannot read", json.display()))?,
        )?;
        let seen = |k: &str| endobridge::assess::page::pct(&a, k);
        println!(
            "  report          {} (and .html, .json): mucosa seen: oesophagus {}, stomach {}; the cardia {} in retroflexion",
            json.with_extension("png").display(),
            seen("oesophagus"),
            seen("stomach"),
            if a.retroflexion.cardia_inspected {
                "inspected"
            } else {
                "not inspected"
            }
        );
    }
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
