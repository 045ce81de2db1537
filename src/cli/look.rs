//! `endobridge look`: the gallery's views of a scene measured as one measures gastroscopy
//! photographs (src/look/), beside the real photographs' ranges and, given folders of
//! photographs, beside their own statistics: the picture against real ones, in numbers.

use super::*;
use endobridge::look::{self, LookStats, PHANTOM_VIEWS, Region, View};
use endobridge::render::{RenderOptions, Renderer};
use endobridge::rig::calibration::ScopeInput;

pub(crate) struct LookArgs<'a> {
    pub scene: &'a str,
    pub size: (u32, u32),
    pub frames: Option<&'a Path>,
    pub photos: &'a [PathBuf],
    pub json: Option<&'a Path>,
}

#[derive(serde::Serialize)]
struct Measured {
    caption: String,
    region: Region,
    along: bool,
    /// None for a view on the wall (red-out) or of nothing lit: not held to the photographs.
    stats: Option<LookStats>,
    /// Why a view was not measured (its `stats` are then none).
    #[serde(skip_serializing_if = "Option::is_none")]
    not_measured: Option<String>,
    outside: Vec<String>,
}

pub(crate) fn look(a: LookArgs) -> Result<()> {
    if let Some(d) = a.frames.filter(|d| !d.is_dir()) {
        bail!("{}: no such directory to write the frames in", d.display());
    }
    if let Some(dir) = a
        .json
        .and_then(|j| j.parent())
        .filter(|d| !d.as_os_str().is_empty() && !d.is_dir())
    {
        bail!("{}: no such directory to write the JSON in", dir.display());
    }
    // the photographs first, read and measured whole: a folder that holds none, or a file
    // that is no picture, is said before any bake or render
    let mut folders = Vec::new();
    for dir in a.photos {
        folders.push((dir.clone(), measure_folder(dir)?));
    }
    let scene = if a.scene.ends_with(".ebscene") {
        cache::load(Path::new(a.scene), None)?
    } else {
        run_bake(&scene_for(a.scene, None)?)?
    };
    let mut haptic = super::render::builtin_haptic_path(&scene)?;
    let mut r = Renderer::sharing_wall(
        &scene,
        RenderOptions::sized(a.size.0, a.size.1),
        haptic.probe.wall.clone(),
    )?;
    let views = views_of(&scene);
    let mut rows = Vec::new();
    let mut written = 0;
    // (every view, the red-out one too: it is listed as not measured)
    for (k, v) in views.iter().enumerate() {
        let input = ScopeInput {
            insertion_mm: v.insertion_mm,
            bend_ud_rad: v.ud_deg.to_radians(),
            bend_lr_rad: v.lr_deg.to_radians(),
            ..Default::default()
        };
        let (f, _, _) = super::render::frame_at(&mut haptic, &mut r, &input)?;
        if let Some(d) = a.frames {
            let name = format!("{k}-{}.png", slug(v.caption));
            super::render::write_png(&d.join(name), &f.image)?;
            written += 1;
        }
        let stats = look::stats(&f.image);
        // a view on the wall (red-out) or of nothing lit is no picture of the mucosa
        if f.redout || stats.field_px == 0 {
            rows.push(Measured {
                caption: v.caption.to_string(),
                region: v.region,
                along: v.along,
                stats: None,
                not_measured: Some(if f.redout {
                    "red-out (the tip is on the wall)".into()
                } else {
                    "nothing lit in view".into()
                }),
                outside: Vec::new(),
            });
            continue;
        }
        let mut outside = v
            .region
            .ranges()
            .map(|r| r.outside(&stats))
            .unwrap_or_default();
        if v.region == Region::Oesophagus && stats.clipped_share >= 0.01 {
            outside.push(format!(
                "blown out: {:.1} % of the field at 250+",
                100.0 * stats.clipped_share
            ));
        }
        if v.along && v.region == Region::Stomach && stats.depth_ratio >= 0.5 {
            outside.push(format!(
                "far lumen {:.3} of the near wall (real: under 0.5)",
                stats.depth_ratio
            ));
        }
        // (a handful of pixels, under a ten-thousandth of the field, is no salt of specks)
        if stats.highlight_share >= 1e-4 && stats.speck_fraction > 0.5 {
            outside.push(format!(
                "{:.0} % of the highlights are specks of 1-3 px",
                100.0 * stats.speck_fraction
            ));
        }
        rows.push(Measured {
            caption: v.caption.to_string(),
            region: v.region,
            along: v.along,
            stats: Some(stats),
            not_measured: None,
            outside,
        });
    }
    println!(
        "{:<22} {:>5} {:>5} {:>5} {:>7} {:>6} {:>6} {:>6} {:>5} {:>6} {:>5}  outside the real ranges",
        "view",
        "R/G",
        "B/R",
        "sat",
        "hilite%",
        "speck",
        "fine",
        "clip%",
        "depth",
        "bright",
        "clust"
    );
    for m in &rows {
        let mut notes = m.outside.clone();
        if m.region.ranges().is_none() {
            notes.insert(0, "(no real ranges to hold it to)".to_string());
        }
        let note = if notes.is_empty() {
            "-".to_string()
        } else {
            notes.join("; ")
        };
        let Some(s) = &m.stats else {
            let why = m.not_measured.as_deref().unwrap_or("");
            println!("{:<22} {:>65}  not measured: {why}", m.caption, "");
            continue;
        };
        let clust = s.clustering.map_or("-".to_string(), |c| format!("{c:.2}"));
        println!(
            "{:<22} {:>5.2} {:>5.2} {:>5.2} {:>7.2} {:>6.2} {:>6.3} {:>6.2} {:>5.2} {:>6.2} {clust:>5}  {note}",
            m.caption,
            s.r_over_g,
            s.b_over_r,
            s.saturation,
            100.0 * s.highlight_share,
            s.speck_fraction,
            s.fine_contrast,
            100.0 * s.clipped_share,
            s.depth_ratio,
            s.bright_saturation,
        );
    }
    if let Some(d) = a.frames {
        println!("wrote {written} frames to {}", d.display());
    }
    for (dir, all) in &folders {
        let p = |g: fn(&LookStats) -> f64| {
            look::percentiles(&all.iter().map(|(_, s)| g(s)).collect::<Vec<_>>())
        };
        println!(
            "\n{} ({} photograph{}): 5th-95th percentile (median)",
            dir.display(),
            all.len(),
            if all.len() == 1 { "" } else { "s" }
        );
        let line = |name: &str, q: [f64; 3], scale: f64| {
            println!(
                "  {name:<16} {:.3}-{:.3} ({:.3})",
                q[0] * scale,
                q[2] * scale,
                q[1] * scale
            )
        };
        line("R/G", p(|s| s.r_over_g), 1.0);
        line("B/R", p(|s| s.b_over_r), 1.0);
        line("saturation", p(|s| s.saturation), 1.0);
        line("highlight %", p(|s| s.highlight_share), 100.0);
        line("speck fraction", p(|s| s.speck_fraction), 1.0);
        line("fine contrast", p(|s| s.fine_contrast), 1.0);
        line("clipped %", p(|s| s.clipped_share), 100.0);
        line("depth ratio", p(|s| s.depth_ratio), 1.0);
        line("bright", p(|s| s.bright_saturation), 1.0);
        let clust: Vec<f64> = all.iter().filter_map(|(_, s)| s.clustering).collect();
        if clust.is_empty() {
            println!(
                "  {:<16} - (no photograph with 5 highlight spots or more)",
                "clust"
            );
        } else {
            line("clust", look::percentiles(&clust), 1.0);
        }
    }
    if let Some(path) = a.json {
        let photos: Vec<_> = folders
            .iter()
            .map(|(d, all)| {
                let files: Vec<_> = all
                    .iter()
                    .map(
                        |(f, s)| serde_json::json!({ "file": f.display().to_string(), "stats": s }),
                    )
                    .collect();
                serde_json::json!({ "folder": d.display().to_string(), "photographs": files })
            })
            .collect();
        write_json(
            path,
            &serde_json::json!({ "views": rows, "photographs": photos }),
        )?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// The views of the scene to measure: the phantom's own (`PHANTOM_VIEWS`), or for any other
/// mesh the gallery's mesh views along its centre line (its own tissue, none along a lumen).
fn views_of(scene: &BakedScene) -> Vec<View> {
    // the phantom: it has its junction and pylorus of its own
    if scene.meta.stats.source.starts_with("builtin:phantom") {
        return PHANTOM_VIEWS.to_vec();
    }
    let len = scene.meta.centerline.length_mm();
    let region = match scene.meta.material.tissue {
        endobridge::config::Tissue::Oesophagus => Region::Oesophagus,
        endobridge::config::Tissue::Stomach => Region::Stomach,
    };
    look::mesh_views(len, region)
        .into_iter()
        .map(|v| View {
            // (the gallery bakes a bare mesh with folds; `look` measures the scene as it is)
            caption: v.caption.trim_end_matches(", folds"),
            ..v
        })
        .collect()
}

/// Every picture of a folder, read and measured (a file that is no picture is an error
/// naming it), with a progress bar.
fn measure_folder(dir: &Path) -> Result<Vec<(PathBuf, LookStats)>> {
    let files = photographs(dir)?;
    let bar = indicatif::ProgressBar::new(files.len() as u64);
    let mut out = Vec::new();
    for f in files {
        bar.set_message(f.display().to_string());
        let img = image::open(&f)
            .with_context(|| format!("{}: cannot read as a picture", f.display()))?
            .to_rgba8();
        let stats = look::stats(&img);
        bar.inc(1);
        // a black picture (a frame between two, a blank) has no field to measure: said, and
        // left out of the folder's percentiles
        if stats.field_px == 0 {
            bar.suspend(|| eprintln!("{}: nothing lit in it, left out", f.display()));
            continue;
        }
        out.push((f, stats));
    }
    bar.finish_and_clear();
    if out.is_empty() {
        bail!(
            "{}: none of its pictures has anything lit to measure",
            dir.display()
        );
    }
    Ok(out)
}

/// The pictures of a folder (JPEG and PNG, by extension, sorted), none of its subfolders.
fn photographs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the folder of photographs", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| ["jpg", "jpeg", "png"].contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    out.sort();
    if out.is_empty() {
        bail!("{}: no .jpg, .jpeg or .png pictures in it", dir.display());
    }
    Ok(out)
}

fn slug(caption: &str) -> String {
    let s: String = caption
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    s.split('-')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("-")
}
