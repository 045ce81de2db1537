//! The subcommands of the `endobridge` binary, one module each; `main.rs` parses the command
//! line and dispatches here. What is shared between them (the bake's progress bars, the
//! summary of a bake) lives in this file.

mod bake;
mod daemon;
#[cfg(feature = "demo")]
mod demo;
mod gallery;
mod look;
mod render;
mod replay;
mod report;
mod rig;

pub(crate) use anyhow::{Context, Result, bail};
pub(crate) use endobridge::config::Scene;
pub(crate) use endobridge::preview::{self, Colouring};
pub(crate) use endobridge::scene::{self, BakedScene, Progress, cache};
pub(crate) use std::path::{Path, PathBuf};

pub(crate) use bake::bake;
pub(crate) use daemon::{check_config, run_daemon};
#[cfg(feature = "demo")]
pub(crate) use demo::demo;
pub(crate) use gallery::gallery;
pub(crate) use look::{LookArgs, look};
pub(crate) use render::render_one;
pub(crate) use replay::{ExportArgs, replay};
pub(crate) use report::{ReportArgs, report};
pub(crate) use rig::{RigArgs, serve_rig};

/// indicatif bar over the bake stages (hidden when stderr is not a terminal).
pub(crate) struct Bars {
    bar: indicatif::ProgressBar,
}

impl Bars {
    fn new() -> Self {
        let bar = indicatif::ProgressBar::new(scene::STAGES.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} bake [{bar:30.cyan/blue}] {pos}/{len} {msg:12} {elapsed}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        Self { bar }
    }
}

impl Progress for Bars {
    fn stage(&self, _i: usize, name: &'static str) {
        self.bar.set_message(name);
    }
    fn done(&self, _i: usize, name: &'static str, ms: f64) {
        self.bar.println(format!("  {name:<12} {ms:9.1} ms"));
        self.bar.inc(1);
    }
}

pub(crate) fn scene_for(input: &str, triangles: Option<usize>) -> Result<Scene> {
    Ok(Scene::from_source(input, triangles, Path::new("."))?)
}

pub(crate) fn run_bake(scene: &Scene) -> Result<BakedScene> {
    let bars = Bars::new();
    let baked = scene::bake(scene, &bars);
    bars.bar.finish_and_clear();
    Ok(baked?)
}

pub(crate) fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    cache::write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// "at 84 mm (followed 16 mm across, left 10 mm), at …" for the bake summary.
fn branch_list(branches: &[scene::centerline::Branch]) -> String {
    branches
        .iter()
        .map(|b| {
            let left: Vec<String> = b.left_mm.iter().map(|w| format!("{w:.0} mm")).collect();
            format!(
                "at {:.0} mm (followed {:.0} mm across, left {})",
                b.arc_mm,
                b.followed_mm,
                left.join(", ")
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// The arc length of the centre line's point nearest `p`.
fn b_arc(line: &endobridge::scene::centerline::Centerline, p: [f64; 3]) -> f64 {
    let origin = line.points.first().copied().unwrap_or_default();
    line.arc_of(&[glam::DVec3::from_array(p)], origin)[0]
}

pub(crate) fn print_summary(b: &BakedScene) {
    let s = &b.meta.stats;
    println!("source            {}", s.source);
    println!("triangles         {}", s.triangles);
    println!(
        "vertices          {} ({} duplicated at patch borders)",
        s.vertices, s.duplicated_vertices
    );
    println!(
        "patches           {} ({} single-triangle patches merged, {} along the centre line)",
        s.patches, s.single_patches_merged, s.patches_along
    );
    println!("border triangles  {}", s.border_triangles);
    println!(
        "edges             {} boundary, {} non-manifold; {} triangles flipped",
        s.boundary_edges, s.nonmanifold_edges, s.flipped_triangles
    );
    if s.smoothed_triangles_added > 0 {
        println!(
            "coarse edges      split: {} triangles added ([mesh] max_edge_mm; 0 keeps the mesh)",
            s.smoothed_triangles_added
        );
    }
    match s.open_turned_over {
        Some(0) => {
            println!("orientation       open mesh kept as wound (its normals face the lumen)")
        }
        Some(n) => println!(
            "orientation       open mesh turned over ({n} triangles): its normals pointed out of the lumen (orientation = \"auto\"; \"keep\" keeps the file's winding)"
        ),
        None => {}
    }
    println!(
        "uv stretch        mean {:.3}, max {:.3}",
        s.mean_uv_stretch, s.max_uv_stretch
    );
    println!(
        "centre line       {} points, {:.1} mm, {:.1}% inside the lumen, wall/radius {:.2}",
        s.centerline_points,
        s.centerline_length_mm,
        100.0 * s.centerline_inside_fraction,
        s.centerline_wall_ratio_mean
    );
    if !s.centerline_branches.is_empty() {
        println!(
            "branches          {}: {}",
            s.centerline_branches.len(),
            branch_list(&s.centerline_branches)
        );
    }
    if let Some(z) = s.zline_position_mm {
        println!("z-line            at {z:.1} mm");
    } else if s.zline_left_out {
        println!(
            "z-line            none: the mesh's junction is not known (give [zline] position_mm to draw one)"
        );
    }
    if s.rugae_max_mm > 0.0 {
        println!("gastric folds     up to {:.1} mm", s.rugae_max_mm);
    }
    if let Some(p) = b.meta.pylorus_mm {
        println!("pylorus           at {p:.1} mm");
    }
    if !b.meta.lesions.is_empty() {
        let kinds: Vec<String> = b
            .meta
            .lesions
            .iter()
            .map(|l| format!("{:?} at {:.0} mm", l.kind, l.at_mm).to_lowercase())
            .collect();
        println!(
            "lesions           {} ({}); {} triangles added, relief up to {:.1} mm",
            kinds.len(),
            kinds.join(", "),
            s.lesion_triangles_added,
            s.lesion_relief_mm
        );
    }
    let c = &b.meta.case;
    let mut moving = Vec::new();
    if let Some(i) = &c.insufflation {
        moving.push(format!("insufflation (starts at {:.2})", i.start));
    }
    if let Some(p) = &c.peristalsis {
        moving.push(format!(
            "peristalsis ({:.0} to {:.0} mm every {:.0} s)",
            p.from_mm.unwrap_or(f64::NAN),
            p.to_mm.unwrap_or(f64::NAN),
            p.period_s
        ));
    }
    if c.lens.is_some() {
        moving.push("the lens's smear and wash".into());
    }
    if let (Some(l), Some(bottom)) = (&c.lake, b.meta.lake_bottom) {
        let arc = b_arc(&b.meta.centerline, bottom);
        moving.push(format!(
            "a gastric lake {:.0} mm deep (its lowest point beside {arc:.0} mm)",
            l.level_mm
        ));
    }
    let k = &b.meta.stiffness;
    if *k != Default::default() {
        let show = |v: Option<f64>| v.map(|v| format!("{v:.2}")).unwrap_or("[force]'s".into());
        println!(
            "stiffness         oesophagus {}, stomach {}, lesion {} N/mm",
            show(k.oesophagus_n_per_mm),
            show(k.stomach_n_per_mm),
            show(k.lesion_n_per_mm)
        );
    }
    if !moving.is_empty() {
        println!("case              {}", moving.join(", "));
    }
    println!("mucous patches    {}", s.mucous_patches);
    println!("non-finite values {}", s.nonfinite_values);
    println!("bake time         {:.0} ms", s.total_ms);
    for w in scene::warnings(s) {
        eprintln!("warning: {w}");
    }
}
