//! The report a trainer reads (issue 14 §2): one page as a PNG (the unwrapped maps of seen and
//! missed mucosa, the numbers, the timeline) and as HTML (the same picture, the numbers as a
//! table with their definitions, what was missing), the JSON for tools, and the summary CSV
//! over many sessions.

use super::{Anatomy, Assessment, Part};
use crate::render::sheet::caption;
use anyhow::{Context, Result};
use image::{Rgba, RgbaImage};
use std::path::{Path, PathBuf};

/// Each part's colour where seen (missed: the same, dark).
pub fn part_colour(p: Part) -> [u8; 3] {
    match p {
        Part::Oesophagus => [214, 178, 130],
        Part::Cardia => [240, 120, 170],
        Part::Fundus => [110, 170, 240],
        Part::Body => [120, 205, 120],
        Part::Antrum => [240, 200, 80],
        Part::Duodenum => [190, 140, 230],
    }
}

fn missed(c: [u8; 3]) -> [u8; 3] {
    c.map(|v| (v as u32 * 22 / 100) as u8)
}

const BACKGROUND: [u8; 4] = [24, 24, 28, 255];
const INK: [u8; 4] = [230, 230, 230, 255];
const DIM: [u8; 4] = [150, 150, 160, 255];

/// The unwrapped map of the triangles `keep` picks: angle around the centre line across,
/// arc along it down (the mouth side at the top), each triangle drawn seen or missed in its
/// part's colour; where triangles overlap on the map their colours are averaged.
pub fn unwrapped_map(
    anatomy: &Anatomy,
    seen: &[u8],
    keep: impl Fn(Part) -> bool,
    width: u32,
    height: u32,
) -> RgbaImage {
    let (w, h) = (width as usize, height as usize);
    let mut acc = vec![[0f32; 4]; w * h];
    let picked: Vec<usize> = (0..anatomy.part.len())
        .filter(|t| keep(anatomy.part[*t]))
        .collect();
    let (lo, hi) = picked.iter().fold((f32::MAX, f32::MIN), |(lo, hi), t| {
        anatomy.unwrap[*t]
            .iter()
            .fold((lo, hi), |(lo, hi), c| (lo.min(c[1]), hi.max(c[1])))
    });
    let span = (hi - lo).max(1e-3);
    let tau = std::f32::consts::TAU;
    for &t in &picked {
        let c = anatomy.unwrap[t];
        let rgb = if seen.get(t).is_some_and(|f| f & 1 != 0) {
            part_colour(anatomy.part[t])
        } else {
            missed(part_colour(anatomy.part[t]))
        };
        let mut xy = c.map(|[a, s]| {
            [
                (a + std::f32::consts::PI) / tau * width as f32,
                (s - lo) / span * (height as f32 - 1.0),
            ]
        });
        // a triangle across the seam: its corners on one side, drawn on both edges
        let (xmin, xmax) = xy
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p[0]), b.max(p[0])));
        if xmax - xmin > width as f32 / 2.0 {
            for p in xy.iter_mut() {
                if p[0] < width as f32 / 2.0 {
                    p[0] += width as f32;
                }
            }
        }
        let mut any = false;
        for shift in [0.0, -(width as f32)] {
            let q = xy.map(|p| [p[0] + shift, p[1]]);
            any |= fill(&q, w, h, |i| {
                let a = &mut acc[i];
                a[0] += rgb[0] as f32;
                a[1] += rgb[1] as f32;
                a[2] += rgb[2] as f32;
                a[3] += 1.0;
            });
        }
        if !any {
            // smaller than a pixel: its centre's pixel
            let cx = ((xy[0][0] + xy[1][0] + xy[2][0]) / 3.0).rem_euclid(width as f32) as usize;
            let cy = ((xy[0][1] + xy[1][1] + xy[2][1]) / 3.0) as usize;
            if cx < w && cy < h {
                let a = &mut acc[cy * w + cx];
                a[0] += rgb[0] as f32;
                a[1] += rgb[1] as f32;
                a[2] += rgb[2] as f32;
                a[3] += 1.0;
            }
        }
    }
    RgbaImage::from_fn(width, height, |x, y| {
        let a = acc[y as usize * w + x as usize];
        if a[3] == 0.0 {
            Rgba(BACKGROUND)
        } else {
            Rgba([
                (a[0] / a[3]) as u8,
                (a[1] / a[3]) as u8,
                (a[2] / a[3]) as u8,
                255,
            ])
        }
    })
}

/// Every pixel whose centre lies in the triangle `p` (pixel coordinates), to `put`; false
/// when there was none.
fn fill(p: &[[f32; 2]; 3], w: usize, h: usize, mut put: impl FnMut(usize)) -> bool {
    let edge = |a: [f32; 2], b: [f32; 2], c: [f32; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let area = edge(p[0], p[1], p[2]);
    if area.abs() < 1e-9 {
        return false;
    }
    // the pixel columns (k = 0) or rows (k = 1) the triangle spans, within 0..n
    let span = |k: usize, n: usize| {
        let lo = p.iter().map(|q| q[k]).fold(f32::MAX, f32::min).floor();
        let hi = p.iter().map(|q| q[k]).fold(f32::MIN, f32::max).ceil();
        lo.max(0.0) as usize..(hi as isize).clamp(0, n as isize) as usize
    };
    let (xs, ys) = (span(0, w), span(1, h));
    let mut any = false;
    for y in ys {
        for x in xs.clone() {
            let c = [x as f32 + 0.5, y as f32 + 0.5];
            let (a, b, d) = (
                edge(p[1], p[2], c),
                edge(p[2], p[0], c),
                edge(p[0], p[1], c),
            );
            let inside = if area > 0.0 {
                a >= 0.0 && b >= 0.0 && d >= 0.0
            } else {
                a <= 0.0 && b <= 0.0 && d <= 0.0
            };
            if inside {
                put(y * w + x);
                any = true;
            }
        }
    }
    any
}

fn line(img: &mut RgbaImage, a: (f32, f32), b: (f32, f32), c: [u8; 4]) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let f = k as f32 / n as f32;
        let (x, y) = (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f);
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, Rgba(c));
        }
    }
}

fn rect(img: &mut RgbaImage, x: u32, y: u32, w: u32, h: u32, c: [u8; 4]) {
    for yy in y..(y + h).min(img.height()) {
        for xx in x..(x + w).min(img.width()) {
            img.put_pixel(xx, yy, Rgba(c));
        }
    }
}

fn secs(v: Option<f64>) -> String {
    v.map_or("not reached".into(), |s| format!("{s:.1} s"))
}

/// A part's seen share as the report prints it ("-" where it was not measured).
pub fn pct(a: &Assessment, k: &str) -> String {
    a.coverage
        .get(k)
        .map_or("-".into(), |s| format!("{:.1} %", s.fraction * 100.0))
}

/// The numbers, as (label, value) lines: the page's right column and the HTML's table.
pub fn number_lines(a: &Assessment) -> Vec<(String, String)> {
    let mut out = vec![
        ("session".to_string(), format!("{:.1} s", a.time.total_s)),
        (
            "recording".into(),
            if a.complete {
                "complete".into()
            } else {
                format!("INCOMPLETE ({} findings)", a.missing.len())
            },
        ),
    ];
    if a.coverage.is_empty() {
        out.push(("seen".into(), "not measured".into()));
    }
    for k in [
        "oesophagus",
        "stomach",
        "cardia",
        "fundus",
        "body",
        "antrum",
        "duodenum",
    ] {
        if a.coverage.contains_key(k) {
            out.push((format!("seen: {k}"), pct(a, k)));
        }
    }
    let l = &a.landmarks;
    for (k, v) in [
        ("zline", l.zline_s),
        ("stomach", l.stomach_s),
        ("pylorus", l.pylorus_s),
        ("duodenum", l.duodenum_s),
    ] {
        if l.in_scene.iter().any(|s| s == k) {
            out.push((format!("reached: {k}"), secs(v)));
        }
    }
    let r = &a.retroflexion;
    out.push((
        "retroflexion".into(),
        if r.done {
            format!(
                "at {:.1} s, {:.1} s long (max bend {:.0} deg)",
                r.first_s.unwrap_or(0.0),
                r.time_s,
                r.max_bend_deg
            )
        } else {
            format!("not done (max bend {:.0} deg)", r.max_bend_deg)
        },
    ));
    out.push((
        "cardia in retroflexion".into(),
        if a.coverage.is_empty() {
            "not measured".into()
        } else {
            format!(
                "{:.0} % seen: {}",
                r.cardia_seen * 100.0,
                if r.cardia_inspected {
                    "inspected"
                } else {
                    "not inspected"
                }
            )
        },
    ));
    let t = &a.time;
    out.push(("to the pylorus".into(), secs(t.to_pylorus_s)));
    out.push((
        "red-out".into(),
        t.redout_s
            .map_or("not measured".into(), |r| format!("{r:.1} s")),
    ));
    out.push(("contact".into(), format!("{:.1} s", t.contact_s)));
    out.push(("tip path".into(), format!("{:.0} mm", t.path_mm)));
    let f = &a.forces;
    out.push(("force: max".into(), format!("{:.2} N", f.max_n)));
    out.push((
        "force: mean in contact".into(),
        format!("{:.2} N", f.mean_in_contact_n),
    ));
    out.push((
        format!("force above {:.1} N", f.comfort_n),
        format!("{:.1} s", f.above_comfort_s),
    ));
    out
}

/// The page as a picture.
pub fn page_png(a: &Assessment, anatomy: &Anatomy, seen: &[u8]) -> RgbaImage {
    let (w, h) = (1280u32, 960u32);
    let mut img = RgbaImage::from_pixel(w, h, Rgba(BACKGROUND));
    let name = Path::new(&a.file)
        .file_name()
        .map_or(a.file.clone(), |n| n.to_string_lossy().into_owned());
    caption(
        &mut img,
        &format!("endobridge report: {name}"),
        16,
        12,
        2,
        INK,
    );
    // the maps: the oesophagus, and the stomach with what lies past it
    let map_h = 560;
    let top = 64;
    // a mesh without an oesophagus (a stomach alone) gives the stomach's map its room
    let has_oesophagus = anatomy.total_mm2[Part::Oesophagus as usize] > 0.0;
    let (ow, sw) = if has_oesophagus {
        (240u32, 420u32)
    } else {
        (0, 684)
    };
    if has_oesophagus {
        let oes = unwrapped_map(anatomy, seen, |p| p == Part::Oesophagus, ow, map_h);
        caption(&mut img, "oesophagus", 16, top - 16, 1, DIM);
        image::imageops::overlay(&mut img, &oes, 16, top as i64);
    }
    let sx = if has_oesophagus { 16 + ow + 24 } else { 16 };
    let sto = unwrapped_map(anatomy, seen, |p| p != Part::Oesophagus, sw, map_h);
    caption(
        &mut img,
        if has_oesophagus {
            "stomach"
        } else {
            "stomach (the mesh has no oesophagus)"
        },
        sx,
        top - 16,
        1,
        DIM,
    );
    image::imageops::overlay(&mut img, &sto, sx as i64, top as i64);
    let below = top + map_h + 6;
    caption(
        &mut img,
        "angle around the centre line ->; arc along it (mouth at top) down",
        16,
        below,
        1,
        DIM,
    );
    // the legend: seen and missed in each part's colour
    let mut lx = 16;
    for p in anatomy.present() {
        let c = part_colour(p);
        rect(&mut img, lx, below + 16, 12, 12, [c[0], c[1], c[2], 255]);
        let m = missed(c);
        rect(
            &mut img,
            lx + 12,
            below + 16,
            12,
            12,
            [m[0], m[1], m[2], 255],
        );
        caption(&mut img, p.name(), lx + 28, below + 18, 1, INK);
        lx += 28 + 8 * p.name().len() as u32 + 14;
    }
    caption(
        &mut img,
        "(bright: seen, dark: missed)",
        lx,
        below + 18,
        1,
        DIM,
    );
    // the numbers
    let nx = sx + sw + 32;
    let mut y = top;
    for (k, v) in number_lines(a) {
        caption(&mut img, &k, nx, y, 1, DIM);
        caption(&mut img, &v, nx + 200, y, 1, INK);
        y += 16;
    }
    if !a.missing.is_empty() {
        y += 8;
        caption(
            &mut img,
            "missing or damaged:",
            nx,
            y,
            1,
            [255, 140, 120, 255],
        );
        y += 14;
        for m in a.missing.iter().take(8) {
            for l in crate::render::sheet::wrap(m, 64).iter().take(4) {
                caption(&mut img, l, nx, y, 1, DIM);
                y += 11;
            }
        }
    }
    timeline(&mut img, a, 16, below + 44, w - 32, h - below - 56);
    img
}

/// Insertion, the knobs, force (with contact and red-out shaded), and the landmarks.
fn timeline(img: &mut RgbaImage, a: &Assessment, x: u32, y: u32, w: u32, h: u32) {
    let rows = &a.timeline;
    let total = a.time.total_s.max(1e-3);
    let lanes = 3u32;
    let lane_h = (h - 8) / lanes;
    let px = |t: f64| x as f32 + (t / total) as f32 * w as f32;
    for k in 0..lanes {
        rect(img, x, y + k * lane_h, w, lane_h - 6, [34, 34, 40, 255]);
    }
    // contact (grey) and red-out (red) behind the force
    let fy = y + 2 * lane_h;
    for r in rows {
        let x0 = px(r.t_s) as u32;
        let x1 = px(r.t_s + 0.1).max(x0 as f32 + 1.0) as u32;
        if r.contact {
            rect(img, x0, fy, x1 - x0, (lane_h - 6) / 2, [80, 80, 90, 255]);
        }
        if r.redout {
            rect(
                img,
                x0,
                fy + (lane_h - 6) / 2,
                x1 - x0,
                (lane_h - 6) / 2,
                [130, 30, 30, 255],
            );
        }
    }
    let plot =
        |img: &mut RgbaImage, lane: u32, lo: f64, hi: f64, v: &dyn Fn(&super::Row) -> f64, c| {
            let (top, ht) = ((y + lane * lane_h) as f32, (lane_h - 8) as f32);
            let py = |val: f64| top + 1.0 + ht * (1.0 - ((val - lo) / (hi - lo).max(1e-9)) as f32);
            for pair in rows.windows(2) {
                line(
                    img,
                    (px(pair[0].t_s), py(v(&pair[0]))),
                    (px(pair[1].t_s), py(v(&pair[1]))),
                    c,
                );
            }
        };
    let ins_max = rows.iter().map(|r| r.insertion_mm).fold(10.0, f64::max);
    plot(
        img,
        0,
        0.0,
        ins_max,
        &|r| r.insertion_mm,
        [120, 180, 255, 255],
    );
    caption(
        img,
        &format!("insertion (0..{ins_max:.0} mm)"),
        x + 4,
        y + 2,
        1,
        DIM,
    );
    plot(img, 1, -220.0, 220.0, &|r| r.ud_deg, [120, 220, 120, 255]);
    plot(img, 1, -220.0, 220.0, &|r| r.lr_deg, [250, 170, 80, 255]);
    caption(
        img,
        "knobs: up/down (green), left/right (orange), -220..220 deg",
        x + 4,
        y + lane_h + 2,
        1,
        DIM,
    );
    let f_max = rows
        .iter()
        .map(|r| r.force_n)
        .fold((a.forces.comfort_n * 1.25).max(0.1), f64::max);
    plot(img, 2, 0.0, f_max, &|r| r.force_n, [255, 255, 255, 255]);
    let cy = (fy as f32 + 1.0 + (lane_h - 8) as f32 * (1.0 - (a.forces.comfort_n / f_max) as f32))
        as u32;
    for xx in (x..x + w).step_by(6) {
        rect(img, xx, cy, 3, 1, [255, 90, 90, 255]);
    }
    caption(
        img,
        &format!(
            "force (0..{f_max:.1} N; dashed: comfort {:.1} N), contact grey, red-out red",
            a.forces.comfort_n
        ),
        x + 4,
        fy + 2,
        1,
        DIM,
    );
    // the landmarks and the retroflexion
    let l = &a.landmarks;
    for (k, (name, t)) in [
        ("Z-line", l.zline_s),
        ("stomach", l.stomach_s),
        ("pylorus", l.pylorus_s),
        ("duodenum", l.duodenum_s),
        ("retroflexion", a.retroflexion.first_s),
    ]
    .into_iter()
    .enumerate()
    {
        if let Some(t) = t {
            // each its own height, so that close landmarks do not overwrite each other
            let lx = px(t) as u32;
            rect(img, lx, y, 1, lanes * lane_h - 6, [255, 255, 160, 255]);
            caption(
                img,
                name,
                lx + 3,
                y + 14 + 11 * k as u32,
                1,
                [255, 255, 160, 255],
            );
        }
    }
    caption(
        img,
        &format!("0 s .. {total:.1} s"),
        x + w - 120,
        y + lanes * lane_h - 4,
        1,
        DIM,
    );
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The page as HTML: the picture, the numbers with their definitions, what was missing.
pub fn page_html(a: &Assessment, png_name: &str) -> String {
    let mut s = String::new();
    s.push_str("<!doctype html>\n<html><head><meta charset=\"utf-8\">");
    s.push_str(&format!(
        "<title>endobridge report: {}</title>",
        esc(&a.file)
    ));
    s.push_str("<style>body{font-family:sans-serif;background:#18181c;color:#e6e6e6;margin:2em}table{border-collapse:collapse}td,th{padding:2px 10px;border-bottom:1px solid #333;text-align:left;vertical-align:top}.bad{color:#ff8c78}img{max-width:100%}</style></head><body>\n");
    s.push_str(&format!("<h1>Session {}</h1>\n", esc(&a.file)));
    if !a.missing.is_empty() {
        s.push_str("<h2 class=\"bad\">Missing or damaged</h2><ul>\n");
        for m in &a.missing {
            s.push_str(&format!("<li class=\"bad\">{}</li>\n", esc(m)));
        }
        s.push_str("</ul>\n");
    }
    s.push_str(&format!(
        "<p><img src=\"{}\" alt=\"the unwrapped maps of seen and missed mucosa, the numbers and the timeline\"></p>\n",
        esc(png_name)
    ));
    s.push_str("<h2>Numbers</h2><table>\n");
    for (k, v) in number_lines(a) {
        s.push_str(&format!(
            "<tr><td>{}</td><td>{}</td></tr>\n",
            esc(&k),
            esc(&v)
        ));
    }
    s.push_str("</table>\n<h2>Definitions</h2><table>\n");
    for (k, v) in &a.definitions {
        s.push_str(&format!(
            "<tr><th>{}</th><td>{}</td></tr>\n",
            esc(k),
            esc(v)
        ));
    }
    let p = &a.params;
    s.push_str(&format!(
        "</table>\n<p>Thresholds (the scene's <code>[assessment]</code>): legible nearer than {} mm and within {} deg of face-on; comfort {} N; retroflexion from {} deg; cardia inspected from {:.0} % seen while retroflexed. Coverage sampled at {} views a second of session time, {}x{} pixels ({} views, {} samples).</p>\n",
        p.legible_mm,
        p.legible_deg,
        p.comfort_n,
        p.retroflexion_deg,
        p.cardia_inspected * 100.0,
        a.sampling.fps,
        a.sampling.width,
        a.sampling.height,
        a.sampling.frames,
        a.sampling.samples
    ));
    s.push_str("</body></html>\n");
    s
}

/// Where the report of `recording` goes in `dir`: `<stem>.json`, `.png`, `.html`.
pub fn report_paths(recording: &Path, dir: &Path) -> [PathBuf; 3] {
    let stem = recording
        .file_stem()
        .map_or("session".into(), |s| s.to_string_lossy().into_owned());
    ["json", "png", "html"].map(|e| dir.join(format!("{stem}.{e}")))
}

/// Write the three files of a report; they appear whole or not at all (each written to a
/// temporary file beside it and renamed), the JSON last (it marks the report done).
pub fn write_report(
    a: &Assessment,
    anatomy: &Anatomy,
    seen: &[u8],
    recording: &Path,
    dir: &Path,
) -> Result<[PathBuf; 3]> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let [json, png, html] = report_paths(recording, dir);
    // a temporary name beside it (with the process's umask, as any file it writes), renamed
    let put = |path: &Path, bytes: &[u8]| -> Result<()> {
        let name = path
            .file_name()
            .map_or("report".into(), |n| n.to_string_lossy());
        let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
        let r = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r.with_context(|| format!("{}: cannot write", path.display()))
    };
    let mut png_bytes = Vec::new();
    page_png(a, anatomy, seen)
        .write_to(
            &mut std::io::Cursor::new(&mut png_bytes),
            image::ImageFormat::Png,
        )
        .context("encoding the page")?;
    put(&png, &png_bytes)?;
    let png_name = png.file_name().unwrap().to_string_lossy().into_owned();
    put(&html, page_html(a, &png_name).as_bytes())?;
    put(&json, &serde_json::to_vec_pretty(a)?)?;
    Ok([json, png, html])
}

/// The summary table's columns.
pub const CSV_COLUMNS: [&str; 25] = [
    "file",
    "complete",
    "missing",
    "duration_s",
    "seen_oesophagus",
    "seen_stomach",
    "seen_cardia",
    "seen_fundus",
    "seen_body",
    "seen_antrum",
    "seen_duodenum",
    "zline_s",
    "stomach_s",
    "pylorus_s",
    "duodenum_s",
    "retroflexion",
    "retroflexion_s",
    "cardia_inspected",
    "redout_s",
    "contact_s",
    "path_mm",
    "max_force_n",
    "mean_force_n",
    "above_comfort_s",
    "error",
];

/// One row of the summary: an assessment, or the error that kept a recording from one.
pub fn csv_row(file: &str, a: Result<&Assessment, &str>) -> Vec<String> {
    let o = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.3}"));
    match a {
        Err(e) => {
            let mut r = vec![file.to_string()];
            r.resize(CSV_COLUMNS.len() - 1, String::new());
            r.push(e.to_string());
            r
        }
        Ok(a) => {
            let f = |k: &str| o(a.coverage.get(k).map(|s| s.fraction));
            vec![
                file.to_string(),
                a.complete.to_string(),
                a.missing.len().to_string(),
                format!("{:.3}", a.time.total_s),
                f("oesophagus"),
                f("stomach"),
                f("cardia"),
                f("fundus"),
                f("body"),
                f("antrum"),
                f("duodenum"),
                o(a.landmarks.zline_s),
                o(a.landmarks.stomach_s),
                o(a.landmarks.pylorus_s),
                o(a.landmarks.duodenum_s),
                a.retroflexion.done.to_string(),
                format!("{:.3}", a.retroflexion.time_s),
                a.retroflexion.cardia_inspected.to_string(),
                o(a.time.redout_s),
                format!("{:.3}", a.time.contact_s),
                format!("{:.1}", a.time.path_mm),
                format!("{:.3}", a.forces.max_n),
                format!("{:.3}", a.forces.mean_in_contact_n),
                format!("{:.3}", a.forces.above_comfort_s),
                String::new(),
            ]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// A triangle fills as many pixel centres as its area, give or take its perimeter,
        /// whichever way it is wound; one outside the picture fills none.
        #[test]
        fn a_triangle_fills_its_area_in_pixels(
            p in prop::array::uniform3(prop::array::uniform2(-20f32..120.0)),
            flip in any::<bool>(),
        ) {
            let mut p = p;
            if flip {
                p.swap(1, 2);
            }
            let (w, h) = (100usize, 100usize);
            let mut n = 0usize;
            fill(&p, w, h, |i| {
                assert!(i < w * h);
                n += 1;
            });
            // the part inside the picture: clip by sampling a fine grid
            let inside = |x: f32, y: f32| {
                let e = |a: [f32; 2], b: [f32; 2]| (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]);
                let (d0, d1, d2) = (e(p[0], p[1]), e(p[1], p[2]), e(p[2], p[0]));
                (d0 >= 0.0 && d1 >= 0.0 && d2 >= 0.0) || (d0 <= 0.0 && d1 <= 0.0 && d2 <= 0.0)
            };
            let mut area = 0.0f64;
            for yy in 0..200 {
                for xx in 0..200 {
                    if inside(xx as f32 * 0.5 + 0.25, yy as f32 * 0.5 + 0.25) {
                        area += 0.25;
                    }
                }
            }
            let per: f32 = (0..3).map(|k| {
                let (a, b) = (p[k], p[(k + 1) % 3]);
                ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt()
            }).sum();
            prop_assert!((n as f64 - area).abs() <= per as f64 * 1.5 + 4.0,
                "{n} pixels for an area of {area} (perimeter {per})");
        }
    }

    #[test]
    fn a_csv_row_has_every_column_and_an_error_row_says_why() {
        let a = Assessment::default();
        assert_eq!(csv_row("x.mcap", Ok(&a)).len(), CSV_COLUMNS.len());
        let e = csv_row("y.mcap", Err("y.mcap: not an MCAP recording"));
        assert_eq!(e.len(), CSV_COLUMNS.len());
        assert_eq!(e[0], "y.mcap");
        assert_eq!(e.last().unwrap(), "y.mcap: not an MCAP recording");
        assert!(e[1..e.len() - 1].iter().all(String::is_empty));
    }

    #[test]
    fn the_html_escapes_what_it_is_given() {
        let a = Assessment {
            file: "<b>&.mcap".into(),
            missing: vec!["bytes <1..2> & more".into()],
            ..Default::default()
        };
        let h = page_html(&a, "p\".png");
        assert!(h.contains("&lt;b&gt;&amp;.mcap") && !h.contains("<b>&"));
        assert!(h.contains("bytes &lt;1..2&gt; &amp; more"));
        assert!(h.contains("p&quot;.png"));
    }
}
