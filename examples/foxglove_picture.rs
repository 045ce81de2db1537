//! A picture of a recording as the shipped Foxglove layout (docs/foxglove-layout.json) shows
//! it, drawn by the project from the recording's own Foxglove messages (issue 24 §4): not a
//! screenshot of Foxglove, a render of the same scene at one moment. The 3D panel as the
//! layout sets it (following the tip, from the layout's distance and angles): the translucent lumen
//! wall (`/scene/wall`), the tube and its bending head (`/scope/tube`), the tip's axes
//! (`/scope/world_from_tip`, x red, y green, z blue) and the force arrow (`/contact/force`); the
//! camera (`/scope/camera`); the link's counters (`/rig/link`); and the three plots of
//! `/scope/state` with the moment marked.
//!   cargo run --release --example foxglove_picture -- REC.mcap OUT.png [--at SECONDS] [--orbit DEG]
//! Without --at: the moment of the strongest force.

#[path = "../benches/common/plot.rs"]
mod plot;

use foxglove::schemas::{CompressedImage, FrameTransform, SceneUpdate};
use glam::{DQuat, DVec3};
use plotters::prelude::*;
use prost::Message;

const W: u32 = 1600;
const H: u32 = 900;
const BG: [u8; 3] = [21, 24, 28];

struct Session {
    t0: u64,
    wall: Option<SceneUpdate>,
    tips: Vec<(u64, FrameTransform)>,
    tubes: Vec<(u64, SceneUpdate)>,
    forces: Vec<(u64, SceneUpdate)>,
    cameras: Vec<(u64, Vec<u8>)>,
    states: Vec<(u64, serde_json::Value)>,
    links: Vec<(u64, serde_json::Value)>,
}

fn read(path: &str) -> Session {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut s = Session {
        t0: u64::MAX,
        wall: None,
        tips: vec![],
        tubes: vec![],
        forces: vec![],
        cameras: vec![],
        states: vec![],
        links: vec![],
    };
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a readable message");
        let t = m.log_time;
        let d = &m.data[..];
        s.t0 = s.t0.min(t);
        match m.channel.topic.as_str() {
            "/scene/wall" => s.wall = SceneUpdate::decode(d).ok(),
            "/scope/world_from_tip" => s
                .tips
                .extend(FrameTransform::decode(d).ok().map(|f| (t, f))),
            "/scope/tube" => s.tubes.extend(SceneUpdate::decode(d).ok().map(|u| (t, u))),
            "/contact/force" => s.forces.extend(SceneUpdate::decode(d).ok().map(|u| (t, u))),
            "/scope/camera" => s.cameras.extend(
                CompressedImage::decode(d)
                    .ok()
                    .map(|c| (t, c.data.to_vec())),
            ),
            "/scope/state" => s
                .states
                .extend(serde_json::from_slice(d).ok().map(|v| (t, v))),
            "/rig/link" => s
                .links
                .extend(serde_json::from_slice(d).ok().map(|v| (t, v))),
            _ => {}
        }
    }
    s
}

/// The last of `v` at or before `t`.
fn at<T>(v: &[(u64, T)], t: u64) -> Option<&T> {
    v.iter().rev().find(|(s, _)| *s <= t).map(|(_, x)| x)
}

/// The layout's orbit camera: `distance` m from `target`, `phi` from overhead (+z), `theta`
/// round it; 45° vertical field of view.
struct View {
    eye: DVec3,
    r: DVec3,
    u: DVec3,
    f: DVec3,
    focal: f64,
    centre: (f64, f64),
}

impl View {
    fn new(target: DVec3, distance: f64, phi: f64, theta: f64, size: (u32, u32)) -> Self {
        let (p, t) = (phi.to_radians(), theta.to_radians());
        let eye = target + distance * DVec3::new(p.sin() * t.cos(), p.sin() * t.sin(), p.cos());
        let f = (target - eye).normalize();
        let r = f.cross(DVec3::Z).normalize();
        let u = r.cross(f);
        Self {
            eye,
            r,
            u,
            f,
            focal: size.1 as f64 / 2.0 / (22.5f64).to_radians().tan(),
            centre: (size.0 as f64 / 2.0, size.1 as f64 / 2.0),
        }
    }
    /// Screen x, y and depth (m), or None behind the near plane.
    fn project(&self, p: DVec3) -> Option<(f64, f64, f64)> {
        let d = p - self.eye;
        let z = d.dot(self.f);
        // nearer than 2 cm is left out: a triangle that close would cover the panel
        (z > 0.02).then(|| {
            (
                self.centre.0 + self.focal * d.dot(self.r) / z,
                self.centre.1 - self.focal * d.dot(self.u) / z,
                z,
            )
        })
    }
}

/// A triangle on the screen: x, y and depth of each corner.
type Projected = [(f64, f64, f64); 3];

/// A panel's pixels with a depth buffer for the opaque things.
struct Panel {
    w: u32,
    h: u32,
    rgb: Vec<[f64; 3]>,
    depth: Vec<f64>,
}

impl Panel {
    fn new(w: u32, h: u32) -> Self {
        let bg = [BG[0] as f64, BG[1] as f64, BG[2] as f64];
        Self {
            w,
            h,
            rgb: vec![bg; (w * h) as usize],
            depth: vec![f64::INFINITY; (w * h) as usize],
        }
    }
    fn disc(&mut self, x: f64, y: f64, z: f64, r: f64, c: [f64; 3]) {
        let r = r.max(0.8);
        for py in (y - r).floor() as i64..=(y + r).ceil() as i64 {
            for px in (x - r).floor() as i64..=(x + r).ceil() as i64 {
                if px < 0 || py < 0 || px >= self.w as i64 || py >= self.h as i64 {
                    continue;
                }
                let (dx, dy) = (px as f64 - x, py as f64 - y);
                let k = (py as u32 * self.w + px as u32) as usize;
                if dx * dx + dy * dy <= r * r && z < self.depth[k] {
                    self.depth[k] = z;
                    self.rgb[k] = c;
                }
            }
        }
    }
    /// A line of `width_m` (or of `width_px` when that is larger), opaque.
    fn line(&mut self, v: &View, a: DVec3, b: DVec3, width_m: f64, width_px: f64, c: [f64; 3]) {
        let (Some(pa), Some(pb)) = (v.project(a), v.project(b)) else {
            return;
        };
        let n = ((pb.0 - pa.0).hypot(pb.1 - pa.1).ceil() as usize).max(1);
        for i in 0..=n {
            let s = i as f64 / n as f64;
            let z = pa.2 + (pb.2 - pa.2) * s;
            let r = (v.focal * width_m / 2.0 / z).max(width_px / 2.0);
            self.disc(pa.0 + (pb.0 - pa.0) * s, pa.1 + (pb.1 - pa.1) * s, z, r, c);
        }
    }
    /// A translucent triangle, in front of what is opaque only.
    fn triangle(&mut self, p: Projected, c: [f64; 3], alpha: f64) {
        let (x0, x1) = (
            p.iter().map(|q| q.0).fold(f64::MAX, f64::min).max(0.0),
            p.iter()
                .map(|q| q.0)
                .fold(f64::MIN, f64::max)
                .min(self.w as f64 - 1.0),
        );
        let (y0, y1) = (
            p.iter().map(|q| q.1).fold(f64::MAX, f64::min).max(0.0),
            p.iter()
                .map(|q| q.1)
                .fold(f64::MIN, f64::max)
                .min(self.h as f64 - 1.0),
        );
        let area = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
        if area.abs() < 1e-9 || x0 > x1 || y0 > y1 {
            return;
        }
        for py in y0 as u32..=y1 as u32 {
            for px in x0 as u32..=x1 as u32 {
                let (x, y) = (px as f64 + 0.5, py as f64 + 0.5);
                let w0 = ((p[1].0 - x) * (p[2].1 - y) - (p[2].0 - x) * (p[1].1 - y)) / area;
                let w1 = ((p[2].0 - x) * (p[0].1 - y) - (p[0].0 - x) * (p[2].1 - y)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * p[0].2 + w1 * p[1].2 + w2 * p[2].2;
                let k = (py * self.w + px) as usize;
                if z < self.depth[k] {
                    let o = &mut self.rgb[k];
                    for i in 0..3 {
                        o[i] = o[i] * (1.0 - alpha) + c[i] * alpha;
                    }
                }
            }
        }
    }
}

fn point(p: &foxglove::schemas::Point3) -> DVec3 {
    DVec3::new(p.x, p.y, p.z)
}

/// The 3D panel's camera as the shipped layout sets it: distance (m), phi and theta (deg).
fn layout_camera() -> (f64, f64, f64) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/foxglove-layout.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let l: serde_json::Value = serde_json::from_str(&text).expect("the layout is JSON");
    let c = &l["configById"]["3D!scope"]["cameraState"];
    let f = |k: &str| {
        c[k].as_f64()
            .unwrap_or_else(|| panic!("{path}: cameraState.{k}"))
    };
    (f("distance"), f("phi"), f("thetaOffset"))
}

fn draw_3d(s: &Session, t: u64, orbit: f64, w: u32, h: u32) -> Panel {
    let mut panel = Panel::new(w, h);
    let Some(tip) = at(&s.tips, t) else {
        return panel;
    };
    let tr = tip.translation.unwrap_or_default();
    let q = tip.rotation.unwrap_or_default();
    let at_tip = DVec3::new(tr.x, tr.y, tr.z);
    let rot = DQuat::from_xyzw(q.x, q.y, q.z, q.w);
    // the layout's camera, following the tip's position
    let (distance, phi, theta) = layout_camera();
    let v = View::new(at_tip, distance, phi, theta + orbit, (w, h));
    // opaque first: the tube, the tip's axes, the force arrow
    if let Some(u) = at(&s.tubes, t) {
        for e in &u.entities {
            for l in &e.lines {
                let c = l.color.unwrap_or_default();
                let c = [c.r * 255.0, c.g * 255.0, c.b * 255.0];
                for seg in l.points.windows(2) {
                    panel.line(&v, point(&seg[0]), point(&seg[1]), l.thickness, 2.0, c);
                }
            }
        }
    }
    for (axis, c) in [
        (DVec3::X, [230.0, 60.0, 60.0]),
        (DVec3::Y, [60.0, 200.0, 80.0]),
        (DVec3::Z, [70.0, 110.0, 240.0]),
    ] {
        panel.line(&v, at_tip, at_tip + rot * axis * 0.015, 0.0, 3.0, c);
    }
    if let Some(u) = at(&s.forces, t) {
        for e in &u.entities {
            for a in &e.arrows {
                let p = a.pose.unwrap_or_default();
                let o = p.position.unwrap_or_default();
                let q = p.orientation.unwrap_or_default();
                let (o, q) = (
                    DVec3::new(o.x, o.y, o.z),
                    DQuat::from_xyzw(q.x, q.y, q.z, q.w),
                );
                let dir = q * DVec3::X;
                let shaft = o + dir * a.shaft_length;
                let c = [235.0, 40.0, 40.0];
                panel.line(&v, o, shaft, a.shaft_diameter, 3.0, c);
                panel.line(
                    &v,
                    shaft,
                    shaft + dir * a.head_length,
                    a.head_diameter,
                    7.0,
                    c,
                );
            }
        }
    }
    // then the translucent wall, far to near, lit from the camera
    if let Some(wall) = &s.wall {
        for e in &wall.entities {
            for tl in &e.triangles {
                let c = tl.color.unwrap_or_default();
                let mut tris: Vec<(Projected, f64)> = Vec::new();
                for ix in tl.indices.chunks_exact(3) {
                    let p = [0, 1, 2].map(|k| point(&tl.points[ix[k] as usize]));
                    let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
                    let lit = 0.35 + 0.65 * n.dot(v.f).abs();
                    if let (Some(a), Some(b), Some(cc)) =
                        (v.project(p[0]), v.project(p[1]), v.project(p[2]))
                    {
                        tris.push(([a, b, cc], lit));
                    }
                }
                tris.sort_by(|a, b| {
                    let za = a.0.iter().map(|q| q.2).sum::<f64>();
                    let zb = b.0.iter().map(|q| q.2).sum::<f64>();
                    zb.total_cmp(&za)
                });
                for (p, lit) in tris {
                    let col = [c.r * 255.0 * lit, c.g * 255.0 * lit, c.b * 255.0 * lit];
                    panel.triangle(p, col, c.a);
                }
            }
        }
    }
    panel
}

fn blit(buf: &mut [u8], x0: u32, y0: u32, w: u32, h: u32, px: impl Fn(u32, u32) -> [u8; 3]) {
    for y in 0..h {
        for x in 0..w {
            let k = (((y0 + y) * W + x0 + x) * 3) as usize;
            buf[k..k + 3].copy_from_slice(&px(x, y));
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (input, output) = match (args.first(), args.get(1)) {
        (Some(i), Some(o)) => (i.clone(), o.clone()),
        _ => panic!("usage: foxglove_picture REC.mcap OUT.png [--at SECONDS]"),
    };
    let s = read(&input);
    assert!(
        !s.tips.is_empty(),
        "{input}: no /scope/world_from_tip: record with [service] foxglove_hz > 0, or export \
         with `endobridge replay {input} --export OUT.mcap`"
    );
    let t = match args.iter().position(|a| a == "--at") {
        Some(k) => s.t0 + (args[k + 1].parse::<f64>().expect("seconds") * 1e9) as u64,
        None => s
            .states
            .iter()
            .max_by(|a, b| {
                let f = |v: &serde_json::Value| v["force_n"].as_f64().unwrap_or(0.0);
                f(&a.1).total_cmp(&f(&b.1))
            })
            .map_or(s.tips[s.tips.len() / 2].0, |(t, _)| *t),
    };
    let secs = |x: u64| x.saturating_sub(s.t0) as f64 / 1e9;
    plot::register_sans_serif();
    let mut buf = vec![0u8; (W * H * 3) as usize];
    for px in buf.chunks_exact_mut(3) {
        px.copy_from_slice(&BG);
    }
    // the layout's splits: the 3D panel 48 % of the width; on the right the camera and the
    // counters on the top 40 %, the three plots below
    let bar = 26;
    let left = W * 48 / 100;
    let top = H * 40 / 100;
    let cam_w = (W - left) * 62 / 100;
    // the 3D panel's camera turned round the tip by this much from the layout's (what a drag
    // in Foxglove does)
    let orbit = args
        .iter()
        .position(|a| a == "--orbit")
        .map_or(0.0, |k| args[k + 1].parse::<f64>().expect("degrees"));
    let p3 = draw_3d(&s, t, orbit, left - 4, H - bar - 4);
    blit(&mut buf, 2, bar + 2, p3.w, p3.h, |x, y| {
        p3.rgb[(y * p3.w + x) as usize].map(|v| v.clamp(0.0, 255.0) as u8)
    });
    if let Some(jpeg) = at(&s.cameras, t) {
        let img = image::load_from_memory(jpeg).expect("a JPEG").to_rgb8();
        let (pw, ph) = (cam_w - 4, top - bar - 4);
        let k = (pw as f64 / img.width() as f64).min(ph as f64 / img.height() as f64);
        let (iw, ih) = (
            (img.width() as f64 * k) as u32,
            (img.height() as f64 * k) as u32,
        );
        let img = image::imageops::resize(&img, iw, ih, image::imageops::FilterType::Triangle);
        blit(
            &mut buf,
            left + 2 + (pw - iw) / 2,
            bar + 2 + (ph - ih) / 2,
            iw,
            ih,
            |x, y| img.get_pixel(x, y).0,
        );
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        let fg = RGBColor(220, 224, 228);
        let dim = RGBColor(120, 126, 134);
        let title = |x: i32, y: i32, text: &str| {
            root.draw(&Text::new(
                text.to_string(),
                (x + 8, y + 5),
                ("sans-serif", 15).into_font().color(&fg),
            ))
            .unwrap();
        };
        // panel edges and title bars
        for (x, y, w, h) in [
            (0, 0, left, H),
            (left, 0, cam_w, top),
            (left + cam_w, 0, W - left - cam_w, top),
        ] {
            root.draw(&Rectangle::new(
                [
                    (x as i32, y as i32),
                    ((x + w) as i32 - 1, (y + h) as i32 - 1),
                ],
                ShapeStyle::from(&RGBColor(60, 66, 74)).stroke_width(2),
            ))
            .unwrap();
        }
        title(
            0,
            0,
            &format!(
                "3D: the wall, the tube, the tip and the force at {:.2} s{}",
                secs(t),
                if orbit != 0.0 {
                    format!(" (view turned {orbit:.0} deg round the tip)")
                } else {
                    String::new()
                }
            ),
        );
        title(
            left as i32,
            0,
            if s.cameras.is_empty() {
                "the scope camera (none recorded: --camera-hz)"
            } else {
                "/scope/camera"
            },
        );
        title((left + cam_w) as i32, 0, "/rig/link: the link's counters");
        if let Some(l) = at(&s.links, t) {
            let keys = [
                "samples",
                "frames",
                "decode_errors",
                "crc_errors",
                "sequence_gaps",
                "duplicates",
                "stale_events",
                "reconnects",
                "auth_failures",
                "version_errors",
            ];
            for (k, key) in keys.iter().enumerate() {
                let y = (bar + 12 + k as u32 * 22) as i32;
                let v = l[key].as_u64().unwrap_or(0);
                let c = if v > 0 && !matches!(*key, "samples" | "frames") {
                    RGBColor(240, 180, 60)
                } else {
                    fg
                };
                root.draw(&Text::new(
                    key.to_string(),
                    ((left + cam_w + 12) as i32, y),
                    ("sans-serif", 14).into_font().color(&dim),
                ))
                .unwrap();
                root.draw(&Text::new(
                    format!("{v}"),
                    ((W - 80) as i32, y),
                    ("sans-serif", 14).into_font().color(&c),
                ))
                .unwrap();
            }
        }
        // the three plots of /scope/state
        // each plot's caption and its series: the state's field, its label, its colour
        type Series<'a> = [(&'a str, &'a str, RGBColor); 3];
        let plots: [(&str, Series); 3] = [
            (
                "insertion (mm) and roll (deg)",
                [
                    ("insertion_mm", "insertion mm", RGBColor(90, 170, 255)),
                    ("roll_deg", "roll deg", RGBColor(160, 220, 120)),
                    ("", "", fg),
                ],
            ),
            (
                "knobs and bend (deg)",
                [
                    ("knob_ud_deg", "up/down knob", RGBColor(90, 170, 255)),
                    ("knob_lr_deg", "left/right knob", RGBColor(160, 220, 120)),
                    ("bend_deg", "bend", RGBColor(230, 130, 220)),
                ],
            ),
            (
                "force (N), the comfort line and the maximum",
                [
                    ("force_n", "force N", RGBColor(224, 65, 58)),
                    ("comfort_n", "comfort", RGBColor(232, 184, 48)),
                    ("max_force_n", "max", RGBColor(136, 136, 136)),
                ],
            ),
        ];
        let (px0, py0) = (left as i32, top as i32);
        let ph = (H - top) / 3;
        let (x0, x1) = (
            secs(s.states.first().map_or(s.t0, |v| v.0)),
            secs(s.states.last().map_or(s.t0, |v| v.0)).max(1e-3),
        );
        for (k, (caption, series)) in plots.iter().enumerate() {
            let area = root.clone().shrink(
                (px0 as u32 + 2, (py0 as u32) + k as u32 * ph + 2),
                (W - left - 4, ph - 4),
            );
            area.draw(&Rectangle::new(
                [(0, 0), ((W - left - 5) as i32, ph as i32 - 5)],
                ShapeStyle::from(&RGBColor(60, 66, 74)).stroke_width(1),
            ))
            .unwrap();
            let vals = |f: &str| -> Vec<(f64, f64)> {
                s.states
                    .iter()
                    .filter_map(|(t, v)| v[f].as_f64().map(|y| (secs(*t), y)))
                    .collect()
            };
            let all: Vec<f64> = series
                .iter()
                .filter(|x| !x.0.is_empty())
                .flat_map(|x| vals(x.0))
                .map(|p| p.1)
                .collect();
            let (lo, hi) = all
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &y| (a.min(y), b.max(y)));
            let pad = ((hi - lo) * 0.1).max(0.1);
            let mut chart = ChartBuilder::on(&area)
                .caption(*caption, ("sans-serif", 14).into_font().color(&fg))
                .margin(8)
                .x_label_area_size(22)
                .y_label_area_size(48)
                .build_cartesian_2d(x0..x1, (lo - pad)..(hi + pad))
                .unwrap();
            chart
                .configure_mesh()
                .axis_style(dim)
                .light_line_style(RGBColor(34, 38, 44))
                .bold_line_style(RGBColor(44, 49, 56))
                .label_style(("sans-serif", 12).into_font().color(&dim))
                .x_labels(8)
                .y_labels(4)
                .draw()
                .unwrap();
            // the last series first and widest: a bend that is one knob's angle lies under it
            for (k, (field, label, c)) in series
                .iter()
                .enumerate()
                .rev()
                .filter(|x| !x.1.0.is_empty())
            {
                let width = if k == 2 { 5 } else { 2 };
                chart
                    .draw_series(LineSeries::new(vals(field), c.stroke_width(width)))
                    .unwrap()
                    .label(*label)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                    });
            }
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(secs(t), lo - pad), (secs(t), hi + pad)],
                    dim,
                )))
                .unwrap();
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(RGBColor(28, 32, 37))
                .border_style(RGBColor(60, 66, 74))
                .label_font(("sans-serif", 12).into_font().color(&fg))
                .draw()
                .unwrap();
        }
        root.present().unwrap();
    }
    image::RgbImage::from_raw(W, H, buf)
        .unwrap()
        .save(&output)
        .unwrap_or_else(|e| panic!("{output}: {e}"));
    println!(
        "{output}: {input} at {:.2} s ({} wall triangles, {} tips, {} camera frames)",
        secs(t),
        s.wall.as_ref().map_or(0, |w| w
            .entities
            .iter()
            .flat_map(|e| &e.triangles)
            .map(|t| t.indices.len() / 3)
            .sum::<usize>()),
        s.tips.len(),
        s.cameras.len()
    );
}
