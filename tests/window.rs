//! The cabinet's window (cargo feature `window`), on a real display server: CI runs it under
//! Xvfb (`xvfb-run -s "-screen 0 320x240x24" cargo test --features window --test window`)
//! with lavapipe presenting to the X server, and sets ENDOBRIDGE_REQUIRE_WINDOW=1 so that it
//! cannot be skipped there. winit lets a process run one event loop: one test.

use endobridge::config::Scene;
use endobridge::render::window::{self, FrameInput, WindowOptions};
use endobridge::render::{RenderOptions, Renderer};
use endobridge::rig::calibration::ScopeInput;
use endobridge::scope::{Endoscope, ScopeProfile};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[test]
fn a_fullscreen_window_presents_the_frames_the_headless_renderer_draws() {
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        assert!(
            std::env::var_os("ENDOBRIDGE_REQUIRE_WINDOW").is_none(),
            "no display, and ENDOBRIDGE_REQUIRE_WINDOW is set"
        );
        eprintln!("no display: window test skipped (run it under xvfb-run)");
        return;
    }
    let mut s = Scene::builtin();
    s.file
        .phantom
        .get_or_insert_with(Default::default)
        .triangles = 20_000;
    // the sensor's noise draws a grain of its own each frame (from the session's time): the
    // presented frame is compared pixel for pixel with a headless one, so without it
    s.file
        .effects
        .enabled
        .retain(|e| *e != endobridge::config::Effect::SensorNoise);
    let b = endobridge::scene::bake(&s, &endobridge::scene::Silent).unwrap();
    let mut scope = Endoscope::new(
        ScopeProfile::default(),
        &b.meta.centerline,
        b.meta.stats.zline_position_mm,
    );
    let p = scope.pose(&ScopeInput {
        insertion_mm: 120.0,
        ..Default::default()
    });
    let input = FrameInput {
        world_from_tip: p.world_from_tip,
        tube: Some(scope.tube(&p, 2.0)),
        cpu_contact: false,
        shape: endobridge::case::Shape::REST,
        lens_smear: 0.0,
        lake_mm: 0.0,
    };
    let frames = 24;
    let mut asked = 0;
    let mut shown = Vec::new();
    let report = window::run(
        &b,
        None,
        RenderOptions::default(),
        WindowOptions {
            monitor: Some("0".into()),
            fullscreen: true,
            max_frames: Some(frames),
            capture_last: true,
            render_scale: 1.0,
        },
        || {
            asked += 1;
            Some(input.clone())
        },
        |f| shown.push(*f),
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    eprintln!(
        "monitors {:?}; chose {}; {} Hz; adapter {}",
        report.monitors,
        report.monitor,
        report.refresh_hz.unwrap_or(0.0),
        report.adapter
    );
    assert_eq!(report.frames, frames);
    assert_eq!(shown.len() as u64, frames);
    assert!(asked as u64 >= frames, "a pose taken for every frame");
    assert_eq!(
        report.present_mode, "Fifo",
        "presents at the display's rate"
    );
    assert!(!report.monitors.is_empty());
    // fullscreen: the surface is the monitor's size (CI's Xvfb screen is 320×240)
    if let Ok(want) = std::env::var("ENDOBRIDGE_TEST_SCREEN") {
        let (w, h) = want.split_once('x').unwrap();
        assert_eq!(
            report.surface_size,
            (w.parse().unwrap(), h.parse().unwrap()),
            "{:?}",
            report.monitors
        );
    }
    assert_eq!(report.render_size, report.surface_size, "render scale 1");
    let intervals = &report.intervals_ms;
    let mut sorted = intervals.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    eprintln!(
        "presented {} frames at {}×{}, {}; median interval {:.1} ms",
        report.frames,
        report.surface_size.0,
        report.surface_size.1,
        report.format,
        sorted[sorted.len() / 2]
    );
    // what was presented is the headless frame of the same pose at the same size
    let Some(last) = &report.last_frame else {
        eprintln!("the surface does not allow copies: presented pixels not checked");
        return;
    };
    let (w, h) = report.surface_size;
    let mut r = Renderer::new(&b, RenderOptions::sized(w, h)).unwrap();
    let want = r
        .render_view(&input.world_from_tip, input.tube.as_ref(), false)
        .unwrap()
        .image;
    assert_eq!(last.dimensions(), want.dimensions());
    let off = last
        .pixels()
        .zip(want.pixels())
        .filter(|(p, q)| (0..3).any(|k| (p[k] as i32 - q[k] as i32).abs() > 2))
        .count();
    assert!(
        off * 100 < (w * h) as usize,
        "{off} of {} presented pixels differ from the headless frame",
        w * h
    );
    assert!(last.pixels().any(|p| p[0] > 40), "the view is not black");
}

/// The demo's tour through the real daemon with `--window`: the frames go to a fullscreen
/// window (another process: its own event loop).
#[test]
fn the_demo_tour_shows_its_frames_in_the_window() {
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        assert!(std::env::var_os("ENDOBRIDGE_REQUIRE_WINDOW").is_none());
        return;
    }
    let out = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .args([
            "demo",
            "--window",
            "--monitor",
            "0",
            "--triangles",
            "20000",
            "--out",
        ])
        .arg(out.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let line = |key: &str| {
        text.lines()
            .find(|l| l.trim_start().starts_with(key))
            .unwrap_or_else(|| panic!("no {key} line in\n{text}"))
            .to_string()
    };
    let frames = line("frames");
    assert!(frames.contains("on window on monitor 0"), "{frames}");
    let n: u64 = frames.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(n > 30, "{frames}");
    let m2p = line("motion to photon");
    assert!(!m2p.contains(" 0 frames"), "{m2p}");
    assert!(line("contact sheet").contains("window"));
    // READY=1 waits for the window's first frame: the watchdog never sees a frame loop that
    // has not started (the daemon warned once, before)
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("made no progress"), "{err}");
    eprintln!("{frames}\n{m2p}");
}
