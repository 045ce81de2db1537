//! Where a frame's time goes on this adapter: frame time at a few sizes and how many
//! triangles survive culling (`cargo run --release --example render_probe`).
use endobridge::render::{RenderOptions, Renderer};
fn main() {
    let mut s = endobridge::config::Scene::builtin();
    s.file
        .phantom
        .get_or_insert_with(Default::default)
        .triangles = 100_000;
    let mut b = endobridge::scene::bake(&s, &endobridge::scene::Silent).unwrap();
    b.meta.effects.enabled.clear();
    let mut scope = endobridge::scope::Endoscope::new(Default::default(), &b.meta.centerline, None);
    for ins in [120.0, 300.0] {
        let p = scope.pose(&endobridge::rig::calibration::ScopeInput {
            insertion_mm: ins,
            ..Default::default()
        });
        for (w, h) in [(16, 16), (160, 128), (640, 512)] {
            let mut r = Renderer::new(
                &b,
                RenderOptions {
                    width: w,
                    height: h,
                    ..Default::default()
                },
            )
            .unwrap();
            let _ = r.render(&p.world_from_tip, false).unwrap();
            let t = std::time::Instant::now();
            for _ in 0..10 {
                let _ = r.render(&p.world_from_tip, false).unwrap();
            }
            println!(
                "insertion {ins} mm, {w}×{h}: {:.1} ms, {} of {} triangles drawn",
                t.elapsed().as_secs_f64() * 100.0,
                r.last_drawn_triangles,
                r.index_count / 3
            );
        }
    }
}
