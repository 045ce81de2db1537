//! The plots' house style, shared by the benches and examples that draw
//! (`#[path = "common/plot.rs"] mod plot;`, from examples `"../benches/common/plot.rs"`): the
//! font, a white canvas, a captioned chart and its legend. Each includer uses what it draws.
#![allow(dead_code)]

use plotters::coord::Shift;
use plotters::prelude::*;

const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Register DejaVu Sans as plotters' "sans-serif" (the plots' text); panics, saying what to
/// install, where it is missing.
pub fn register_sans_serif() {
    let font: &'static [u8] = Box::leak(
        std::fs::read(FONT)
            .unwrap_or_else(|e| {
                panic!(
                    "{FONT}: {e}: the plots need DejaVu Sans (apt-get install fonts-dejavu-core)"
                )
            })
            .into_boxed_slice(),
    );
    plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, font)
        .unwrap_or_else(|_| panic!("{FONT}: not a usable font"));
}

/// The GPU's name in an adapter's description, without its driver's details.
pub fn card(adapter: &str) -> &str {
    adapter.split(" (").next().unwrap_or("")
}

/// A white PNG canvas of `size` pixels, written to `path` when presented.
pub fn canvas(path: &str, size: (u32, u32)) -> DrawingArea<BitMapBackend<'_>, Shift> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).expect("a white canvas");
    root
}

/// A chart on `area` captioned `caption` at `caption_px`, `margin` pixels in, with `labels`
/// pixels for the x and the y axis's labels: build its coordinates next.
pub fn chart<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: impl AsRef<str>,
    caption_px: u32,
    margin: u32,
    labels: (u32, u32),
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.caption(caption, ("sans-serif", caption_px))
        .margin(margin)
        .x_label_area_size(labels.0)
        .y_label_area_size(labels.1);
    b
}

/// The chart's legend at `at`: a white, black-edged box.
pub fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    at: SeriesLabelPosition,
) {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .expect("the legend drawn");
}

/// A line's key in the legend, in its colour or style: `.legend(plot::key(BLUE))`.
#[allow(dead_code)]
pub fn key<S: Into<ShapeStyle> + Copy>(style: S) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style)
}

/// Where a bench's plot `name` goes: `ENDOBRIDGE_PLOTS_DIR` when it is set (benches/gpu.sh:
/// its output folder, on a machine where this checkout's path does not exist), else docs/.
#[allow(dead_code)]
pub fn plot_path(name: &str) -> String {
    match std::env::var("ENDOBRIDGE_PLOTS_DIR") {
        Ok(dir) => format!("{dir}/{name}"),
        Err(_) => format!("{}/docs/{name}", env!("CARGO_MANIFEST_DIR")),
    }
}
