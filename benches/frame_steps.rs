//! Issue 12: the frame step by step (`cargo bench --bench frame_steps [-- quick]`), on
//! whatever adapter wgpu picks (lavapipe with WGPU_BACKEND=vulkan on a machine without a GPU).
//! The built-in phantom at 100k and 1M triangles (`quick`: 100k only, `1m`: 1M only), every
//! effect on, at
//! 640×512 and 1280×1024, from issue 11's frame through each step taken since, each step on
//! top of the ones before: median frame time over four poses (the oesophagus, the stomach
//! bent up, the body facing the wall, retroflexion), triangles drawn, and what the step costs
//! in accuracy: pixels that differ from issue 11's frame (any channel by more than 8 levels,
//! and by any amount). Prints the Markdown tables of docs/PERFORMANCE.md ("The frame at
//! display rate") and draws docs/frame_steps.png.

use endobridge::render::{RedoutSource, RenderOptions, Renderer, VertexLayout};
use endobridge::scene::BakedScene;
use endobridge::scope::TubeCurve;
use glam::DAffine3;
use std::time::Instant;

#[path = "common/outputs.rs"]
mod outputs;
#[path = "common/phantom.rs"]
mod phantom;
#[path = "common/plot.rs"]
mod plot;
use phantom::bake;

struct Step {
    name: &'static str,
    /// The plot's label.
    short: &'static str,
    options: fn(RenderOptions) -> RenderOptions,
    /// Drawn onto a surface (the window's path: no colour read-back) at this render scale;
    /// None: rendered headless and read back.
    surface: Option<f32>,
}

/// One pass over one vertex layout, the tissue in one part, red-out read from the whole
/// collision target: the steps before the tissue's parts.
fn one_pass(o: RenderOptions) -> RenderOptions {
    RenderOptions {
        tissue_parts: false,
        layout: VertexLayout::OnePass,
        redout: RedoutSource::WholeBuffer,
        ..o
    }
}

/// Two passes, red-out from the haptic path's contact: the steps from there on.
fn from_contact(o: RenderOptions) -> RenderOptions {
    RenderOptions {
        layout: VertexLayout::TwoPass,
        redout: RedoutSource::Cpu,
        ..o
    }
}

fn steps() -> Vec<Step> {
    vec![
        Step {
            name: "issue 11's frame",
            short: "issue 11",
            options: |o| RenderOptions {
                visibility: false,
                ..one_pass(o)
            },
            surface: None,
        },
        Step {
            name: "+ the bake's visible sets",
            short: "+ visible sets",
            options: one_pass,
            surface: None,
        },
        Step {
            name: "+ two passes (interior: own patch only)",
            short: "+ two passes",
            options: |o| RenderOptions {
                layout: VertexLayout::TwoPass,
                ..one_pass(o)
            },
            surface: None,
        },
        Step {
            name: "+ one tissue off the Z-line, no film where none",
            short: "+ one tissue, no film",
            options: |o| RenderOptions {
                layout: VertexLayout::TwoPass,
                redout: RedoutSource::WholeBuffer,
                ..o
            },
            surface: None,
        },
        Step {
            name: "+ red-out from contact (no collision target)",
            short: "+ no collision target",
            options: from_contact,
            surface: None,
        },
        Step {
            name: "+ no colour read-back (onto the surface)",
            short: "+ no read-back",
            options: from_contact,
            surface: Some(1.0),
        },
        Step {
            name: "+ rendered at half size, blit scales up",
            short: "+ half size",
            options: from_contact,
            surface: Some(0.5),
        },
        // tried, not taken: a depth pre-pass on the full-size window's path (not plotted)
        Step {
            name: "(tried) the row before last with a depth pre-pass",
            short: "",
            options: |o| RenderOptions {
                layout: VertexLayout::TwoPass,
                redout: RedoutSource::Cpu,
                depth_prepass: true,
                ..o
            },
            surface: Some(1.0),
        },
    ]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// (over 8 levels, any) pixels of `img` that differ from `reference`, in percent.
fn differ(img: &image::RgbaImage, reference: &image::RgbaImage) -> (f64, f64) {
    let n = (img.width() * img.height()).max(1) as f64;
    let (mut big, mut any) = (0usize, 0usize);
    for (p, q) in img.pixels().zip(reference.pixels()) {
        let d = (0..3)
            .map(|c| (p[c] as i32 - q[c] as i32).abs())
            .max()
            .unwrap();
        big += (d > 8) as usize;
        any += (d > 0) as usize;
    }
    (100.0 * big as f64 / n, 100.0 * any as f64 / n)
}

struct Row {
    ms: f64,
    triangles: u64,
    big: f64,
    any: f64,
}

/// One step: a renderer of its options, each pose's frame once (to compare) and `frames`
/// times (timed, after a warm-up frame).
fn run(
    b: &BakedScene,
    step: &Step,
    (w, h): (u32, u32),
    views: &[(DAffine3, TubeCurve)],
    reference: &mut Vec<image::RgbaImage>,
    frames: usize,
) -> (Row, String) {
    let scale = step.surface.unwrap_or(1.0);
    let options = (step.options)(RenderOptions::sized(
        ((w as f32 * scale).round() as u32).max(1),
        ((h as f32 * scale).round() as u32).max(1),
    ));
    let mut r = Renderer::new(b, options).expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
    let format = wgpu::TextureFormat::Bgra8UnormSrgb;
    let blit = r.blit_to(format);
    let surface = r.surface_stand_in(w, h, format);
    let mut times = Vec::new();
    let (mut triangles, mut big, mut any) = (0u64, 0.0, 0.0);
    for (k, (pose, tube)) in views.iter().enumerate() {
        let frame = |r: &mut Renderer| -> Option<image::RgbaImage> {
            match step.surface {
                None => Some(r.render_view(pose, Some(tube), false).unwrap().image),
                Some(_) => {
                    r.draw_to(&surface, &blit, pose, Some(tube), false).unwrap();
                    r.wait().unwrap();
                    None
                }
            }
        };
        let img = frame(&mut r).unwrap_or_else(|| r.read_texture(&surface).unwrap());
        triangles += r.last_drawn_triangles;
        if reference.len() <= k {
            reference.push(img.clone());
        }
        let (b8, b0) = differ(&img, &reference[k]);
        big += b8 / views.len() as f64;
        any += b0 / views.len() as f64;
        for _ in 0..frames {
            let t = Instant::now();
            frame(&mut r);
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    (
        Row {
            ms: median(times),
            triangles: triangles / views.len() as u64,
            big,
            any,
        },
        r.adapter.clone(),
    )
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let only_1m = std::env::args().any(|a| a == "1m");
    let sizes: &[usize] = match (quick, only_1m) {
        (true, _) => &[100_000],
        (_, true) => &[1_000_000],
        _ => &[100_000, 1_000_000],
    };
    let mut adapter = String::new();
    let mut plotted: Vec<(String, Vec<f64>)> = Vec::new();
    for &n in sizes {
        let b = bake(n);
        let views = phantom::poses(&b);
        for (w, h) in outputs::outputs(&[(640, 512), (1280, 1024)]) {
            println!(
                "\n| {} triangles, {w}×{h}, every effect | triangles drawn | median ms | FPS | pixels off by > 8 | pixels off at all |\n|---|---:|---:|---:|---:|---:|",
                b.triangles.len()
            );
            let mut reference = Vec::new();
            let mut line = Vec::new();
            for step in steps() {
                let frames = if n >= 1_000_000 { 4 } else { 8 };
                let (row, a) = run(&b, &step, (w, h), &views, &mut reference, frames);
                adapter = a;
                println!(
                    "| {} | {} | {:.1} | {:.1} | {:.2}% | {:.2}% |",
                    step.name,
                    row.triangles,
                    row.ms,
                    1e3 / row.ms,
                    row.big,
                    row.any
                );
                line.push(row.ms);
            }
            plotted.push((format!("{}k, {w}×{h}", b.triangles.len() / 1000), line));
        }
    }
    println!("\nadapter: {adapter}");
    plot(&plotted, &adapter);
}

fn plot(lines: &[(String, Vec<f64>)], adapter: &str) {
    use plotters::prelude::*;
    plot::register_sans_serif();
    let path = &plot::plot_path("frame_steps.png");
    let root = plot::canvas(path, (1000, 560));
    let names: Vec<&str> = steps()
        .iter()
        .map(|s| s.short)
        .filter(|s| !s.is_empty())
        .collect();
    let max = lines
        .iter()
        .flat_map(|l| l.1.iter().copied())
        .fold(1.0, f64::max)
        * 1.1;
    let mut chart = plot::chart(
        &root,
        format!(
            "Frame time, every effect, step by step ({})",
            plot::card(adapter)
        ),
        20,
        30,
        (40, 60),
    )
    .build_cartesian_2d(-0.3..names.len() as f64 - 0.7, (10.0..max).log_scale())
    .unwrap();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(names.len() * 2)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).copied().unwrap_or("").to_string()
            } else {
                String::new()
            }
        })
        .y_desc("median ms per frame (log)")
        .label_style(("sans-serif", 13))
        .draw()
        .unwrap();
    // the goal: 40 frames a second
    chart
        .draw_series(LineSeries::new(
            [(-0.3, 25.0), (names.len() as f64 - 0.7, 25.0)],
            BLACK.stroke_width(1),
        ))
        .unwrap()
        .label("25 ms: 40 FPS")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    for (k, (name, ms)) in lines.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(
                ms.iter()
                    .take(names.len())
                    .enumerate()
                    .map(|(i, v)| (i as f64, *v)),
                colour.stroke_width(2),
            ))
            .unwrap()
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        chart
            .draw_series(
                ms.iter()
                    .take(names.len())
                    .enumerate()
                    .map(|(i, v)| Circle::new((i as f64, *v), 4, colour.filled())),
            )
            .unwrap();
    }
    plot::legend(&mut chart, SeriesLabelPosition::LowerLeft);
    root.present().unwrap();
    println!("(plot: docs/frame_steps.png)");
}
