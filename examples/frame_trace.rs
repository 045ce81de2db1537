//! A recorded session's frames (issue 23 §2): the `/render/frame` channel the daemon writes
//! for every frame it renders, as a CSV and a plot of the internal size (dynamic resolution)
//! and the frame's own time and motion to photon over the session.
//!
//!     cargo run --release --example frame_trace -- SESSION.mcap OUT_PREFIX [CAPTION]
//!
//! writes OUT_PREFIX.csv and OUT_PREFIX.png and prints, last, the internal sizes' range
//! ("W×H to W×H", or one size). benches/frame_pacing.sh runs it on its dynamic sessions.

#[path = "../benches/common/plot.rs"]
mod plot;

use plotters::prelude::*;

struct Row {
    t_s: f64,
    width: u32,
    height: u32,
    ms: f64,
    photon_ms: f64,
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(file), Some(prefix)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: frame_trace SESSION.mcap OUT_PREFIX [CAPTION]");
        std::process::exit(2);
    };
    let caption = args.get(3).cloned().unwrap_or_default();
    let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("{file}: {e}"));
    let mut rows = Vec::new();
    let mut t0 = None;
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let Ok(m) = m else { break };
        if m.channel.topic != "/render/frame" {
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&m.data).expect("a frame's JSON");
        let t = m.log_time as f64 / 1e9;
        let t0 = *t0.get_or_insert(t);
        rows.push(Row {
            t_s: t - t0,
            width: v["width"].as_u64().unwrap_or(0) as u32,
            height: v["height"].as_u64().unwrap_or(0) as u32,
            ms: v["ms"].as_f64().unwrap_or(0.0),
            photon_ms: v["motion_to_photon_us"].as_f64().unwrap_or(0.0) / 1e3,
        });
    }
    if rows.is_empty() {
        eprintln!("{file}: no /render/frame messages (a recording of a daemon that rendered)");
        std::process::exit(1);
    }
    let mut csv = String::from("t_s,width,height,frame_ms,motion_to_photon_ms\n");
    for r in &rows {
        csv += &format!(
            "{:.4},{},{},{:.3},{:.3}\n",
            r.t_s, r.width, r.height, r.ms, r.photon_ms
        );
    }
    std::fs::write(format!("{prefix}.csv"), csv).expect("the CSV written");

    plot::register_sans_serif();
    let path = format!("{prefix}.png");
    let root = plot::canvas(&path, (900, 560));
    let (top, bottom) = root.split_vertically(260);
    let t_max = rows.last().map_or(1.0, |r| r.t_s).max(1.0);
    let h_max = rows.iter().map(|r| r.height).max().unwrap_or(1) as f64;
    let mut c = plot::chart(
        &top,
        format!("Internal height (px): {caption}"),
        16,
        8,
        (30, 55),
    )
    .build_cartesian_2d(0.0..t_max, 0.0..h_max * 1.05)
    .expect("the size chart");
    c.configure_mesh()
        .x_desc("session time (s)")
        .y_desc("px")
        .draw()
        .expect("the mesh");
    c.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.t_s, r.height as f64)),
        BLUE.stroke_width(2),
    ))
    .expect("the size");
    let ms_max = rows
        .iter()
        .map(|r| r.photon_ms.max(r.ms))
        .fold(0.0, f64::max)
        .min(400.0);
    let mut c = plot::chart(
        &bottom,
        "Frame time and motion to photon (ms)",
        16,
        8,
        (30, 55),
    )
    .build_cartesian_2d(0.0..t_max, 0.0..ms_max * 1.05)
    .expect("the time chart");
    c.configure_mesh()
        .x_desc("session time (s)")
        .y_desc("ms")
        .draw()
        .expect("the mesh");
    c.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.t_s, r.ms)),
        RGBColor(230, 120, 0),
    ))
    .expect("the frame time")
    .label("frame time")
    .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], RGBColor(230, 120, 0)));
    c.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.t_s, r.photon_ms)),
        BLACK,
    ))
    .expect("motion to photon")
    .label("motion to photon")
    .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK));
    plot::legend(&mut c, SeriesLabelPosition::UpperRight);
    root.present().expect("the plot written");
    let lo = rows.iter().min_by_key(|r| r.width * r.height).unwrap();
    let hi = rows.iter().max_by_key(|r| r.width * r.height).unwrap();
    println!("{} frames; wrote {prefix}.csv and {path}", rows.len());
    if lo.width == hi.width {
        println!("{}×{}", lo.width, lo.height);
    } else {
        println!("{}×{} to {}×{}", lo.width, lo.height, hi.width, hi.height);
    }
}
