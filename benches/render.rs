//! Frame time of the renderer (`cargo bench --bench render`), on whatever adapter wgpu picks
//! (WGPU_BACKEND=vulkan with lavapipe on a machine without a GPU): each effect alone on top of
//! plain lit tissue, none, and all, at 640×512 and 1280×1024, on the phantom at 100k and 1M
//! triangles; the median over many frames with the first excluded. Also the cost of the red-out
//! read-backs (whole buffer, 2×2 centre, none: CPU contact) and the GPU memory of each effect.
//! Prints the Markdown tables of docs/PERFORMANCE.md and draws docs/render.png.
//! And §5.1's two vertex layouts (one pass of fat vertices, or two passes with the interior
//! slim): vertex-buffer bytes and frame time. `cargo bench --bench render -- quick` runs 100k
//! at 640×512 only; `-- layout` only the layout comparison (`-- layout window` with the
//! window's path: no read-back, blitted onto a 1280×1024 surface, at reduced render scales).

use endobridge::config::Effect;
use endobridge::render::{RedoutSource, RenderOptions, Renderer, VertexLayout};
use endobridge::rig::calibration::ScopeInput;
use endobridge::scene::BakedScene;
use endobridge::scope::{Endoscope, ScopeProfile};
use std::time::Instant;

#[path = "common/outputs.rs"]
mod outputs;
#[path = "common/phantom.rs"]
mod phantom;
#[path = "common/plot.rs"]
mod plot;
use phantom::bake;

fn with(b: &BakedScene, effects: &[Effect]) -> BakedScene {
    let mut c = b.clone();
    c.meta.effects.enabled = effects.to_vec();
    c
}

/// Percent of pixels whose colour moved by more than 8 in any channel.
fn changed_percent(img: &image::RgbaImage, reference: &image::RgbaImage) -> f64 {
    let changed = img
        .pixels()
        .zip(reference.pixels())
        .filter(|(p, q)| (0..3).any(|c| (p[c] as i32 - q[c] as i32).abs() > 8))
        .count();
    100.0 * changed as f64 / (img.width() * img.height()).max(1) as f64
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Median frame time in ms over `n` frames after one warm-up frame.
fn frame_ms(
    r: &mut Renderer,
    view: &(glam::DAffine3, endobridge::scope::TubeCurve),
    n: usize,
) -> f64 {
    let _ = r.render_view(&view.0, Some(&view.1), false).unwrap();
    let times: Vec<f64> = (0..n)
        .map(|_| {
            let t = Instant::now();
            let _ = r.render_view(&view.0, Some(&view.1), false).unwrap();
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    median(times)
}

/// §5.1: both layouts with every effect on, and a scene without lapped blending (all slim).
fn layouts(b: &BakedScene, view: &(glam::DAffine3, endobridge::scope::TubeCurve), w: u32, h: u32) {
    let border = b.triangle_ring.iter().filter(|r| **r > 0).count();
    println!(
        "\n| layout ({} triangles, {:.0}% on patch borders, {w}×{h}, all effects) | vertices | vertex bytes | median ms | FPS |",
        b.triangles.len(),
        100.0 * border as f64 / b.triangles.len().max(1) as f64
    );
    println!("|---|---:|---:|---:|---:|");
    let no_lapped: Vec<Effect> = Effect::ALL
        .into_iter()
        .filter(|e| *e != Effect::LappedBlending)
        .collect();
    let frames = if w >= 1280 { 12 } else { 20 };
    for (name, layout, effects) in [
        (
            "one pass, every vertex 68 B",
            VertexLayout::OnePass,
            Effect::ALL.to_vec(),
        ),
        (
            "two passes, border 68 B + interior 56 B",
            VertexLayout::TwoPass,
            Effect::ALL.to_vec(),
        ),
        (
            "no lapped blending: one pass, 56 B",
            VertexLayout::OnePass,
            no_lapped,
        ),
    ] {
        let scene = with(b, &effects);
        let mut r = Renderer::new(
            &scene,
            RenderOptions {
                width: w,
                height: h,
                layout,
                ..Default::default()
            },
        )
        .unwrap();
        let ms = frame_ms(&mut r, view, frames);
        println!(
            "| {name} | {} | {:.2} MB | {ms:.1} | {:.1} |",
            r.vertex_count,
            r.bytes.vertices as f64 / 1e6,
            1000.0 / ms
        );
    }
}

/// The window's path (no colour read-back): the frame drawn and blitted onto a surface-like
/// 1280×1024 BGRA target, waited for; the renderer at full and at reduced size; red-out from
/// the contact model, as the daemon does by default (no collision read-back either).
fn window_path(b: &BakedScene, view: &(glam::DAffine3, endobridge::scope::TubeCurve)) {
    let (sw, sh) = (1280u32, 1024u32);
    println!(
        "\n| window's path onto {sw}×{sh} ({} triangles, all effects, no read-back, red-out from the contact model) | rendered at | median ms | FPS |",
        b.triangles.len()
    );
    println!("|---|---:|---:|---:|");
    for scale in [1.0f32, 0.75, 0.5] {
        let (w, h) = (
            (sw as f32 * scale).round() as u32,
            (sh as f32 * scale).round() as u32,
        );
        let mut r = Renderer::new(
            b,
            RenderOptions {
                width: w,
                height: h,
                redout: RedoutSource::Cpu,
                ..Default::default()
            },
        )
        .unwrap();
        let format = wgpu::TextureFormat::Bgra8UnormSrgb;
        let blit = r.blit_to(format);
        let target = r.surface_stand_in(sw, sh, format);
        let mut once = || {
            let t = Instant::now();
            r.draw_to(&target, &blit, &view.0, Some(&view.1), false)
                .unwrap();
            r.wait().unwrap();
            t.elapsed().as_secs_f64() * 1e3
        };
        once();
        let ms = median((0..12).map(|_| once()).collect());
        println!(
            "| render scale {scale} | {w}×{h} | {ms:.1} | {:.1} |",
            1000.0 / ms
        );
    }
}

/// Level of detail (accuracy against time): chunks beyond a distance drawn from their
/// simplified copies; frame time, triangles drawn and pixels changed against no LOD.
fn lod_rows(b: &BakedScene, view: &(glam::DAffine3, endobridge::scope::TubeCurve), w: u32, h: u32) {
    println!(
        "\n| LOD ({} triangles, {w}×{h}, all effects) | median ms | triangles drawn | pixels changed vs none |",
        b.triangles.len()
    );
    println!("|---|---:|---:|---:|");
    let frames = if w >= 1280 { 12 } else { 20 };
    let render_at = |lod: Option<f32>| {
        let mut r = Renderer::new(
            b,
            RenderOptions {
                width: w,
                height: h,
                lod_beyond_mm: lod,
                ..Default::default()
            },
        )
        .unwrap();
        let ms = frame_ms(&mut r, view, frames);
        let img = r.render_view(&view.0, Some(&view.1), false).unwrap().image;
        (ms, r.last_drawn_triangles, img)
    };
    let (ms, tris, reference) = render_at(None);
    println!("| none | {ms:.1} | {tris} | 0.00% |");
    for lod in [100.0f32, 60.0, 40.0, 25.0] {
        let (ms, tris, img) = render_at(Some(lod));
        println!(
            "| beyond {lod} mm | {ms:.1} | {tris} | {:.2}% |",
            changed_percent(&img, &reference)
        );
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let only_layout = std::env::args().any(|a| a == "layout");
    let sizes: &[usize] = if quick {
        &[100_000]
    } else {
        &[100_000, 1_000_000]
    };
    let res = &outputs::outputs(if quick {
        &[(160, 128), (640, 512)]
    } else {
        &[(640, 512), (1280, 1024)]
    })[..];
    let mut rows_for_plot: Vec<(String, f64)> = Vec::new();
    let mut adapter = String::new();
    for &n in sizes {
        let b = bake(n);
        let mut scope = Endoscope::new(
            ScopeProfile::default(),
            &b.meta.centerline,
            b.meta.stats.zline_position_mm,
        );
        let pose = scope.pose(&ScopeInput {
            insertion_mm: 120.0,
            ..Default::default()
        });
        let view = (pose.world_from_tip, scope.tube(&pose, 2.0));
        let mut configs: Vec<(String, Vec<Effect>)> = vec![("none".into(), vec![])];
        // (the folds, `rugae`, are baked into the mesh: no frame effect to time)
        for e in Effect::ALL.into_iter().filter(|e| *e != Effect::Rugae) {
            configs.push((format!("{e:?} alone"), vec![e]));
        }
        configs.push(("all".into(), Effect::ALL.to_vec()));
        if only_layout {
            for &(w, h) in res {
                layouts(&b, &view, w, h);
            }
            if std::env::args().any(|a| a == "window") {
                window_path(&b, &view);
            }
            if std::env::args().any(|a| a == "lod") {
                for &(w, h) in res {
                    lod_rows(&b, &view, w, h);
                }
            }
            continue;
        }
        for &(w, h) in res {
            println!("\n### {} triangles at {w}×{h}\n", b.triangles.len());
            println!("| effects | median ms | FPS | GPU memory (MB) |");
            println!("|---|---:|---:|---:|");
            let frames = if w >= 1280 { 12 } else { 20 };
            for (name, effects) in &configs {
                let scene = with(&b, effects);
                let mut r = match Renderer::new(&scene, RenderOptions::sized(w, h)) {
                    Ok(r) => r,
                    Err(e) => {
                        println!("no adapter: {e}");
                        return;
                    }
                };
                adapter = r.adapter.clone();
                let ms = frame_ms(&mut r, &view, frames);
                let by = &r.bytes;
                let mb = (by.vertices
                    + by.indices
                    + by.targets
                    + by.textures.iter().map(|t| t.1).sum::<u64>()) as f64
                    / 1e6;
                println!("| {name} | {ms:.1} | {:.0} | {mb:.1} |", 1000.0 / ms);
                if n == 100_000 && w == 640 {
                    rows_for_plot.push((name.clone(), ms));
                }
            }
            // the read-back of §4.6 and §5.2 against none (red-out from the CPU contact)
            println!(
                "\n| red-out source ({w}×{h}, all effects) | median ms | of which read-back |"
            );
            println!("|---|---:|---:|");
            let mut base = 0.0;
            for src in [
                RedoutSource::Cpu,
                RedoutSource::Centre2x2,
                RedoutSource::WholeBuffer,
            ] {
                let mut r = Renderer::new(
                    &b,
                    RenderOptions {
                        width: w,
                        height: h,
                        redout: src,
                        ..Default::default()
                    },
                )
                .unwrap();
                let ms = frame_ms(&mut r, &view, frames);
                if src == RedoutSource::Cpu {
                    base = ms;
                }
                println!(
                    "| {src:?} | {ms:.1} | {:.1} ms ({:.0}%) |",
                    ms - base,
                    100.0 * (ms - base).max(0.0) / ms
                );
            }
        }
        for &(w, h) in res {
            layouts(&b, &view, w, h);
        }
        if !quick {
            window_path(&b, &view);
            for &(w, h) in res {
                lod_rows(&b, &view, w, h);
            }
        }
        // draw distance: what the far plane costs and what it changes (accuracy against time)
        if n == 100_000 {
            println!(
                "\n| far plane (640×512, all effects) | median ms | triangles drawn | pixels changed vs 2000 mm |"
            );
            println!("|---:|---:|---:|---:|");
            let render_at = |far: f64| {
                let mut r = Renderer::new(
                    &b,
                    RenderOptions {
                        far_mm: Some(far),
                        ..Default::default()
                    },
                )
                .unwrap();
                let ms = frame_ms(&mut r, &view, 20);
                let img = r.render_view(&view.0, Some(&view.1), false).unwrap().image;
                (ms, r.last_drawn_triangles, img)
            };
            let (_, _, reference) = render_at(2000.0);
            for far in [100.0, 150.0, 250.0, 400.0, 2000.0] {
                let (ms, tris, img) = render_at(far);
                println!(
                    "| {far} mm | {ms:.1} | {tris} | {:.2}% |",
                    changed_percent(&img, &reference)
                );
            }
        }
        // memory each effect adds, by resource
        let r = Renderer::new(&b, RenderOptions::default()).unwrap();
        println!(
            "\nGPU memory at {} triangles, 640×512, all effects: vertices {:.1} MB, indices {:.1} MB, targets and read-back {:.1} MB; textures and tube buffers:",
            b.triangles.len(),
            r.bytes.vertices as f64 / 1e6,
            r.bytes.indices as f64 / 1e6,
            r.bytes.targets as f64 / 1e6
        );
        for (name, bytes) in &r.bytes.textures {
            println!("- {name}: {:.2} MB", *bytes as f64 / 1e6);
        }
    }
    println!("\nadapter: {adapter}");
    if !quick && !only_layout {
        plot(&rows_for_plot, &adapter);
    }
}

fn plot(rows: &[(String, f64)], adapter: &str) {
    use plotters::prelude::*;
    plot::register_sans_serif();
    let path = &plot::plot_path("render.png");
    let root = plot::canvas(path, (900, 520));
    let max = rows.iter().map(|r| r.1).fold(1.0, f64::max) * 1.15;
    let mut chart = plot::chart(
        &root,
        format!(
            "Frame time per effect, 100k phantom, 640×512 ({})",
            plot::card(adapter)
        ),
        20,
        20,
        (40, 170),
    )
    .build_cartesian_2d(0.0..max, (0..rows.len()).into_segmented())
    .unwrap();
    let names: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_desc("median ms per frame")
        .y_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => names.get(*i).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .label_style(("sans-serif", 14))
        .draw()
        .unwrap();
    chart
        .draw_series(rows.iter().enumerate().map(|(i, r)| {
            Rectangle::new(
                [
                    (0.0, SegmentValue::Exact(i)),
                    (r.1, SegmentValue::Exact(i + 1)),
                ],
                BLUE.mix(0.6).filled(),
            )
        }))
        .unwrap();
    root.present().unwrap();
    println!("(plot: docs/render.png)");
}
