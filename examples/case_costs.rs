//! What the case costs (`cargo run --release --example case_costs [-- quick]`), issue 13:
//! the frame and the haptic path on the 100k phantom with nothing of a case, with the
//! lesions case (assets/scenes/lesions.toml) and with the moving case
//! (assets/scenes/insufflation.toml: insufflation, peristalsis, the lens's smear), measured
//! the same way in one run: frames at the poses that look at each lesion and at four poses
//! along the tract (headless, read back, median of 10 after 2, the scenes' frames
//! interleaved), and the haptic path over the
//! simulator's `buttons` scenario (24 s at 1 kHz; per sample p50, p99, max). The figures of
//! docs/PERFORMANCE.md ("What a case costs").
use endobridge::config::Scene;
use endobridge::render::{RenderOptions, Renderer};
use endobridge::rig::calibration::ScopeInput;
use std::path::Path;
use std::time::Instant;

fn load(name: &str, path: Option<&str>) -> (String, endobridge::scene::BakedScene) {
    let s = match path {
        Some(p) => Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(p)).unwrap(),
        None => Scene::builtin(),
    };
    eprintln!("baking {name}");
    (
        name.to_string(),
        endobridge::scene::bake(&s, &endobridge::scene::Silent).unwrap(),
    )
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let scenes = [
        load("no case (the phantom)", None),
        load("lesions case", Some("assets/scenes/lesions.toml")),
        load("moving case", Some("assets/scenes/insufflation.toml")),
    ];
    let cfg = endobridge::service::config::DaemonConfig::parse(
        "d.toml",
        "[rig]\ntransport = \"serial\"\ndevice = \"/dev/null\"\n",
        Path::new("."),
    )
    .unwrap();
    // the poses: each lesion as the gallery finds it, and four along the tract
    let mut poses: Vec<(String, ScopeInput)> = Vec::new();
    {
        let lesions = &scenes[1].1;
        let h = endobridge::service::haptic::haptic_path(
            &cfg,
            lesions,
            endobridge::rig::calibration::Calibration::example(),
        )
        .unwrap();
        let mut scope = h.scope;
        for l in &lesions.meta.lesions {
            if let Some(a) = endobridge::contact::aim::aim_at_lesion(&mut scope, &h.probe.wall, l) {
                poses.push((l.kind.name().to_string(), a.input));
            }
        }
    }
    for (ins, ud) in [(150.0, 0.0), (300.0, 60.0), (420.0, 120.0), (520.0, 190.0)] {
        poses.push((
            format!("{ins:.0} mm, up {ud:.0}"),
            ScopeInput {
                insertion_mm: ins,
                bend_ud_rad: f64::to_radians(ud),
                ..Default::default()
            },
        ));
    }
    let sizes: &[(u32, u32)] = if quick {
        &[(640, 512)]
    } else {
        &[(640, 512), (1280, 1024)]
    };
    let frames = if quick { 4 } else { 10 };
    let mut adapter = String::new();
    println!("Frame time (median ms of {frames} frames), per pose:\n");
    for &(w, h) in sizes {
        print!("| {w}×{h} |");
        for (name, _) in &scenes {
            print!(" {name} |");
        }
        println!("\n|---|{}", "---:|".repeat(scenes.len()));
        // the three renderers side by side, their frames interleaved (this machine's speed
        // drifts by a third over a minute: one scene after another would measure the drift)
        let mut rigs = Vec::new();
        for (_, baked) in &scenes {
            let hp = endobridge::service::haptic::haptic_path(
                &cfg,
                baked,
                endobridge::rig::calibration::Calibration::example(),
            )
            .unwrap();
            let mut r =
                Renderer::sharing_wall(baked, RenderOptions::sized(w, h), hp.probe.wall.clone())
                    .expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
            adapter = r.adapter.clone();
            // the moving case half distended, its ring mid-way, a light smear: all of it runs
            let state = endobridge::case::CaseState {
                distension: 0.5,
                soil: 0.3,
                time_s: 5.0,
                ..Default::default()
            };
            r.set_shape(endobridge::case::Shape::of(
                &baked.meta.case,
                &state,
                baked.meta.centerline.length_mm(),
                baked.meta.junction_mm,
            ));
            r.set_lens_smear(0.3);
            r.set_frame_time(5.0);
            rigs.push((hp.scope, r));
        }
        let mut table: Vec<Vec<f64>> = vec![Vec::new(); poses.len()];
        for (k, (_, input)) in poses.iter().enumerate() {
            let views: Vec<_> = rigs
                .iter_mut()
                .map(|(scope, _)| {
                    let p = scope.pose(input);
                    let tube = scope.tube(&p, 2.0);
                    (p, tube)
                })
                .collect();
            let mut ms = vec![Vec::new(); rigs.len()];
            for f in 0..frames + 2 {
                for (c, ((_, r), (p, tube))) in rigs.iter_mut().zip(&views).enumerate() {
                    let t = r
                        .render_view(&p.world_from_tip, Some(tube), false)
                        .unwrap()
                        .ms;
                    if f >= 2 {
                        ms[c].push(t);
                    }
                }
            }
            for m in ms.iter_mut() {
                table[k].push(percentile(m, 0.5));
            }
        }
        for ((name, _), row) in poses.iter().zip(&table) {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:.1}")).collect();
            println!("| {name} | {} |", cells.join(" | "));
        }
        let med: Vec<String> = (0..scenes.len())
            .map(|c| {
                let mut col: Vec<f64> = table.iter().map(|r| r[c]).collect();
                format!("**{:.1}**", percentile(&mut col, 0.5))
            })
            .collect();
        println!("| median of the poses | {} |\n", med.join(" | "));
    }
    println!("adapter: {adapter}\n");

    // the haptic path over the buttons scenario
    let scenario = endobridge_sim::builtin("buttons").unwrap();
    let samples: Vec<endobridge_protocol::RigSample> = (0..scenario.sample_count())
        .map(|n| scenario.sample_at(scenario.time_of(n)))
        .collect();
    println!(
        "The haptic path per sample over the `buttons` scenario ({} samples), µs:\n",
        samples.len()
    );
    println!("| scene | p50 | p99 | max | samples in contact |\n|---|---:|---:|---:|---:|");
    for (name, baked) in &scenes {
        let mut best: Option<(f64, f64, f64, u64)> = None;
        for _ in 0..3 {
            let mut h = endobridge::service::haptic::haptic_path(
                &cfg,
                baked,
                endobridge::rig::calibration::Calibration::example(),
            )
            .unwrap();
            let mut us = Vec::with_capacity(samples.len());
            for (k, s) in samples.iter().enumerate() {
                let t = Instant::now();
                std::hint::black_box(h.sample(k as u16, k as u64 * 1000, s, true));
                us.push(t.elapsed().as_secs_f64() * 1e6);
            }
            let row = (
                percentile(&mut us, 0.5),
                percentile(&mut us, 0.99),
                percentile(&mut us, 1.0),
                h.stats.in_contact,
            );
            if best.is_none_or(|b| row.1 < b.1) {
                best = Some(row);
            }
        }
        let (p50, p99, max, contact) = best.unwrap();
        println!("| {name} | {p50:.1} | {p99:.1} | {max:.0} | {contact} |");
    }
}
