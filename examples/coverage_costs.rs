//! What coverage costs (issue 14 §1): the assessment of simulated sessions with the ID buffer
//! at several sizes and rates, each against the finest sampling (640×512 at 120 views a
//! second), with the time it took. Prints a Markdown table; with `--plot FILE` also draws the
//! error against the time.
//!
//!     cargo run --release --example coverage_costs -- [--config CFG] [--plot docs/coverage.png]

#[path = "../benches/common/plot.rs"]
mod plot;
use endobridge::assess::run::{Assessing, Options};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
    };
    let cfg = match arg("--config") {
        Some(p) => endobridge::service::config::DaemonConfig::load(std::path::Path::new(p))
            .expect("the configuration"),
        None => endobridge::service::config::DaemonConfig::builtin(),
    };
    let (baked, how) =
        endobridge::load::load_scene(&cfg, &Default::default(), endobridge::load::Drawn::No)
            .expect("the scene");
    eprintln!("{how}");
    let dir = tempfile::tempdir().unwrap();
    let info = endobridge::session::SessionInfo {
        calibration_toml: toml::to_string(&endobridge::rig::calibration::Calibration::example())
            .unwrap(),
        scene_hash: String::new(),
    };
    let sessions: Vec<(String, std::path::PathBuf)> = ["tour", "retroflexion", "intubation"]
        .iter()
        .map(|n| {
            let sc = endobridge_sim::builtin(n).unwrap();
            let p = dir.path().join(format!("{n}.mcap"));
            endobridge::session::write_rx(&p, &info, &sc.chunks(usize::MAX)).unwrap();
            (n.to_string(), p)
        })
        .collect();
    let sizes = [(40, 32), (80, 64), (160, 128), (320, 256), (640, 512)];
    let rates = [5.0, 10.0, 20.0, 40.0, 60.0];
    let run = |o: Options| {
        let mut s = Assessing::with_scene(cfg.clone(), baked.clone(), how.clone(), o);
        let t = std::time::Instant::now();
        let out: Vec<_> = sessions
            .iter()
            .map(|(_, p)| s.recording(p, None).expect("assessed"))
            .collect();
        (
            out,
            t.elapsed().as_secs_f64(),
            s.adapter().unwrap_or("none").to_string(),
        )
    };
    let (reference, _, adapter) = run(Options {
        fps: 120.0,
        width: 640,
        height: 512,
    });
    let (none, base_s, _) = run(Options {
        fps: 0.0,
        ..Default::default()
    });
    drop(none);
    println!(
        "on {adapter}; {} triangles; sessions {}; reference 640×512 at 120/s; without coverage {:.2} s",
        baked.triangles.len(),
        sessions
            .iter()
            .map(|s| s.0.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        base_s
    );
    println!();
    println!(
        "| ID buffer | views/s | time (3 sessions) | worst error, oesophagus | worst error, stomach | stomach seen (tour) |"
    );
    println!("|---|---|---|---|---|---|");
    let mut points = Vec::new();
    for &(w, h) in &sizes {
        for &fps in &rates {
            let (got, took, _) = run(Options {
                fps,
                width: w,
                height: h,
            });
            let worst = |k: &str| {
                got.iter()
                    .zip(&reference)
                    .map(|(a, r)| (a.coverage[k].fraction - r.coverage[k].fraction).abs())
                    .fold(0.0, f64::max)
            };
            let (eo, es) = (worst("oesophagus"), worst("stomach"));
            println!(
                "| {w}×{h} | {fps} | {took:.2} s | {:.2} pp | {:.2} pp | {:.1} % |",
                eo * 100.0,
                es * 100.0,
                got[0].coverage["stomach"].fraction * 100.0
            );
            points.push(((w, h), fps, took, eo.max(es) * 100.0));
        }
    }
    println!(
        "\nreference: tour stomach {:.1} %, oesophagus {:.1} %",
        reference[0].coverage["stomach"].fraction * 100.0,
        reference[0].coverage["oesophagus"].fraction * 100.0
    );
    if let Some(path) = arg("--plot") {
        plot(path, &points, &adapter);
        eprintln!("plot {path}");
    }
}

/// The worst error against the time, one line per size, a point per rate.
fn plot(path: &str, points: &[((u32, u32), f64, f64, f64)], adapter: &str) {
    use plotters::prelude::*;
    plot::register_sans_serif();
    let root = plot::canvas(path, (900, 560));
    let tmax = points.iter().map(|p| p.2).fold(1.0, f64::max) * 1.3;
    let tmin = points.iter().map(|p| p.2).fold(f64::MAX, f64::min) * 0.7;
    let emax = points.iter().map(|p| p.3).fold(1.0, f64::max) * 1.5;
    let mut chart = plot::chart(
        &root,
        format!("Coverage: error against time (3 simulated sessions, {adapter})"),
        18,
        12,
        (45, 60),
    )
    .build_cartesian_2d((tmin..tmax).log_scale(), (0.005f64..emax).log_scale())
    .unwrap();
    chart
        .configure_mesh()
        .x_desc("seconds to assess the 3 sessions (35 s of session time)")
        .y_desc("worst error against 640×512 at 120/s, percentage points")
        .draw()
        .unwrap();
    let mut sizes: Vec<(u32, u32)> = points.iter().map(|p| p.0).collect();
    sizes.dedup();
    for (i, size) in sizes.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        let line: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.0 == *size)
            .map(|p| (p.2, p.3.max(0.005)))
            .collect();
        chart
            .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))
            .unwrap()
            .label(format!("{}×{}", size.0, size.1))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(points.iter().filter(|p| p.0 == *size).map(|p| {
                EmptyElement::at((p.2, p.3.max(0.005)))
                    + Circle::new((0, 0), 3, colour.filled())
                    + Text::new(format!("{}/s", p.1), (4, -12), ("sans-serif", 11))
            }))
            .unwrap();
    }
    plot::legend(&mut chart, SeriesLabelPosition::UpperRight);
    root.present().unwrap();
}
