//! `endobridge gallery`: fixed views of the scope camera, captioned, in one picture
//! (docs/gallery.png): what a trainee sees, on the built-in phantom and on real meshes.

use super::*;
use endobridge::render::sheet::captioned_grid;
use endobridge::render::{RenderOptions, Renderer};
use endobridge::rig::calibration::ScopeInput;

/// A view: caption, insertion (mm), up/down and left/right knobs (°).
type View = (&'static str, f64, f64, f64);

/// A case with one lesion of each kind on the phantom (issue 13).
pub const LESIONS_CASE: &str = include_str!("../../assets/scenes/lesions.toml");

/// A case whose stomach moves: insufflation, peristalsis, the lens's smear (issue 13).
pub const MOVING_CASE: &str = include_str!("../../assets/scenes/insufflation.toml");

/// The moving case's views: caption, insertion, up/down knob, distension, time (s), smear.
const MOVING: [(&str, f64, f64, f64, f64, f64); 5] = [
    ("body collapsed (distension 0)", 420.0, 120.0, 0.0, 0.0, 0.0),
    (
        "body insufflated (distension 1)",
        420.0,
        120.0,
        1.0,
        0.0,
        0.0,
    ),
    ("antrum at rest", 600.0, 0.0, 0.5, 0.0, 0.0),
    ("antrum: a peristaltic ring", 600.0, 0.0, 0.5, 5.0, 0.0),
    ("lens smeared after a touch", 420.0, 120.0, 0.5, 0.0, 0.7),
];

pub(crate) fn gallery(out: &Path, meshes: &[PathBuf], (width, height): (u32, u32)) -> Result<()> {
    super::render::check_png(out)?;
    if let Some(dir) = out
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.is_dir())
    {
        bail!(
            "{}: no such directory to write {} in",
            dir.display(),
            out.display()
        );
    }
    let mut scenes: Vec<(String, BakedScene, Vec<View>)> = Vec::new();
    eprintln!("baking the phantom");
    scenes.push((
        "phantom".into(),
        run_bake(&Scene::builtin())?,
        endobridge::look::PHANTOM_VIEWS
            .iter()
            .map(|v| (v.caption, v.insertion_mm, v.ud_deg, v.lr_deg))
            .collect(),
    ));
    // the case: each lesion as the scope finds it, by insertion and knobs
    let case = bake_case("lesions", LESIONS_CASE)?;
    let mut case_views = Vec::new();
    {
        let haptic = super::render::builtin_haptic_path(&case)?;
        let mut scope = haptic.scope;
        for l in &case.meta.lesions {
            let found = endobridge::contact::aim::aim_at_lesion(&mut scope, &haptic.probe.wall, l);
            match found {
                Some(a) => case_views.push((
                    lesion_caption(l.kind),
                    a.input.insertion_mm,
                    a.input.bend_ud_rad.to_degrees(),
                    a.input.bend_lr_rad.to_degrees(),
                )),
                None => eprintln!(
                    "warning: no scope pose sees the {:?} at {} mm",
                    l.kind, l.at_mm
                ),
            }
        }
    }
    scenes.push(("case".into(), case, case_views));
    for m in meshes {
        let name = m
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| m.display().to_string());
        eprintln!("baking {}", m.display());
        // with gastric folds, which a bare mesh does not have (`rugae`, src/scene/rugae.rs)
        let mut scene = scene_for(&m.to_string_lossy(), None)?;
        scene
            .file
            .effects
            .enabled
            .push(endobridge::config::Effect::Rugae);
        let baked = run_bake(&scene)?;
        for w in scene::warnings(&baked.meta.stats) {
            eprintln!("warning: {}: {w}", m.display());
        }
        let len = baked.meta.centerline.length_mm();
        let views = endobridge::look::mesh_views(len, endobridge::look::Region::Stomach)
            .iter()
            .map(|v| (v.caption, v.insertion_mm, v.ud_deg, v.lr_deg))
            .collect();
        scenes.push((name, baked, views));
    }
    let total: u64 = scenes.iter().map(|s| s.2.len() as u64).sum();
    let bar = indicatif::ProgressBar::new(total).with_style(
        indicatif::ProgressStyle::with_template("{msg:24} [{bar:30}] {pos}/{len} views")
            .expect("a valid template"),
    );
    let mut pictures = Vec::new();
    for (name, baked, views) in &scenes {
        let mut haptic = super::render::builtin_haptic_path(baked)?;
        let mut r = Renderer::sharing_wall(
            baked,
            RenderOptions::sized(width, height),
            haptic.probe.wall.clone(),
        )?;
        for &(caption, insertion_mm, ud, lr) in views {
            bar.set_message(format!("{name}: {caption}"));
            let input = ScopeInput {
                insertion_mm,
                bend_ud_rad: ud.to_radians(),
                bend_lr_rad: lr.to_radians(),
                ..Default::default()
            };
            let (f, _, _) = super::render::frame_at(&mut haptic, &mut r, &input)?;
            let knobs = knobs(ud, lr);
            pictures.push((
                format!("{name}: {caption} ({insertion_mm:.0} mm{knobs})"),
                f.image,
            ));
            bar.inc(1);
        }
    }
    // the moving case: each view at a state of the case set by hand
    {
        let baked = bake_case("insufflation", MOVING_CASE)?;
        let mut haptic = super::render::builtin_haptic_path(&baked)?;
        let mut r = Renderer::sharing_wall(
            &baked,
            RenderOptions::sized(width, height),
            haptic.probe.wall.clone(),
        )?;
        let len = baked.meta.centerline.length_mm();
        let level = baked.meta.case.lake.map(|l| l.level_mm).unwrap_or(0.0);
        let mut views: Vec<(String, ScopeInput, endobridge::case::CaseState)> = MOVING
            .iter()
            .map(|&(caption, insertion_mm, ud, distension, time_s, smear)| {
                (
                    caption.to_string(),
                    ScopeInput {
                        insertion_mm,
                        bend_ud_rad: ud.to_radians(),
                        ..Default::default()
                    },
                    endobridge::case::CaseState {
                        distension,
                        soil: smear,
                        time_s,
                        lake_mm: level,
                        ..Default::default()
                    },
                )
            })
            .collect();
        // the gastric lake: looked down on from above its surface, and from inside it
        if let Some(bottom) = baked.meta.lake_bottom {
            let up = -baked.meta.patient.down();
            let surface = glam::DVec3::from_array(bottom) + up * level;
            let arc = {
                let line = &baked.meta.centerline;
                line.arc_of(&[surface], line.points[0])[0]
            };
            let state = endobridge::case::CaseState {
                distension: 0.5,
                lake_mm: level,
                ..Default::default()
            };
            let clearance = haptic.scope.profile.radius_mm + 0.5;
            if let Some(a) = endobridge::contact::aim::aim_at(
                &mut haptic.scope,
                &haptic.probe.wall,
                surface,
                up,
                arc,
                35.0,
                clearance,
            ) {
                views.push(("the gastric lake".into(), a.input, state));
            }
            // a pose whose tip is under the surface, clear of the wall
            let under = (0..40).find_map(|k| {
                let ins = arc - 60.0 + 5.0 * k as f64;
                (-9..=21)
                    .flat_map(|u| (-5..=5).map(move |l| (u, l)))
                    .find_map(|(u, l)| {
                        let input = ScopeInput {
                            insertion_mm: ins,
                            bend_ud_rad: (10.0 * u as f64).to_radians(),
                            bend_lr_rad: (20.0 * l as f64).to_radians(),
                            ..Default::default()
                        };
                        let pose = haptic.scope.pose(&input);
                        let depth =
                            level - (pose.tip_mm() - glam::DVec3::from_array(bottom)).dot(up);
                        let clear = haptic
                            .probe
                            .wall
                            .nearest(pose.tip_mm(), endobridge::contact::Method::Exact, 1e9)
                            .is_some_and(|h| h.distance_mm > clearance);
                        (depth > 2.0 && clear).then_some(input)
                    })
            });
            if let Some(input) = under {
                views.push(("under the lake's surface".into(), input, state));
            }
        }
        let _ = len;
        // the moving case's views on the bar too (it counted the fixed scenes' alone)
        bar.inc_length(views.len() as u64);
        for (caption, input, state) in views {
            bar.set_message(format!("moving case: {caption}"));
            haptic.case.state = state;
            let (insertion_mm, ud, lr) = (
                input.insertion_mm,
                input.bend_ud_rad.to_degrees(),
                input.bend_lr_rad.to_degrees(),
            );
            let (f, _, _) = super::render::frame_at(&mut haptic, &mut r, &input)?;
            let knobs = knobs(ud, lr);
            pictures.push((
                format!("moving case: {caption} ({insertion_mm:.0} mm{knobs})"),
                f.image,
            ));
        }
    }
    bar.finish_and_clear();
    let grid = captioned_grid(&pictures, 4);
    super::render::write_png(out, &grid)?;
    println!(
        "wrote {} ({} views, {}×{})",
        out.display(),
        pictures.len(),
        grid.width(),
        grid.height()
    );
    Ok(())
}

/// The knobs of a view for its caption (nothing for a straight tip).
fn knobs(ud: f64, lr: f64) -> String {
    match (ud.abs() > 0.5, lr.abs() > 0.5) {
        (true, true) => format!(", up {ud:.0}, right {lr:.0} deg"),
        (true, false) => format!(", up {ud:.0} deg"),
        (false, true) => format!(", right {lr:.0} deg"),
        (false, false) => String::new(),
    }
}

fn lesion_caption(k: endobridge::scene::lesions::LesionKind) -> &'static str {
    use endobridge::scene::lesions::LesionKind::*;
    match k {
        Polyp => "polyp",
        Ulcer => "ulcer",
        Erosion => "erosions",
        Erythema => "erythema",
        Bleeding => "bleeding point",
    }
}

/// One of the built-in case scenes (`assets/scenes/{name}.toml`, its text `toml`), baked.
fn bake_case(name: &str, toml: &str) -> Result<BakedScene> {
    eprintln!("baking the {name} case");
    run_bake(&Scene::parse(
        &format!("builtin:assets/scenes/{name}.toml"),
        toml,
        Path::new("."),
    )?)
}
