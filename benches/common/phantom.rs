//! The built-in phantom baked at a size, for the render benches
//! (`#[path = "common/phantom.rs"] mod phantom;`).

/// The built-in scene's phantom with `n` triangles, baked silently.
pub fn bake(n: usize) -> endobridge::scene::BakedScene {
    let mut s = endobridge::config::Scene::builtin();
    s.file
        .phantom
        .get_or_insert_with(Default::default)
        .triangles = n;
    endobridge::scene::bake(&s, &endobridge::scene::Silent).unwrap()
}

/// The four views of the frame benches, with the scope's tube: the oesophagus at 150 mm, the
/// stomach at 300 mm bent up 60°, the body at 420 mm bent up 120° (facing the wall), and
/// retroflexion at 520 mm, 190°.
#[allow(dead_code)]
pub fn poses(
    b: &endobridge::scene::BakedScene,
) -> Vec<(glam::DAffine3, endobridge::scope::TubeCurve)> {
    let mut scope = endobridge::scope::Endoscope::new(
        Default::default(),
        &b.meta.centerline,
        b.meta.stats.zline_position_mm,
    );
    [(150.0, 0.0), (300.0, 60.0), (420.0, 120.0), (520.0, 190.0)]
        .into_iter()
        .map(|(insertion_mm, ud)| {
            let p = scope.pose(&endobridge::scope::ScopeInput {
                insertion_mm,
                bend_ud_rad: f64::to_radians(ud),
                ..Default::default()
            });
            let tube = scope.tube(&p, 2.0);
            (p.world_from_tip, tube)
        })
        .collect()
}
