//! Where a frame's time goes on this adapter (`cargo run --release --example render_probe`):
//! frame time at a few sizes with no effect and with all, how many triangles survive culling,
//! and what drawing the visible chunks nearest first saves.
use endobridge::config::Effect;
use endobridge::render::{RenderOptions, Renderer};
fn main() {
    let mut s = endobridge::config::Scene::builtin();
    s.file
        .phantom
        .get_or_insert_with(Default::default)
        .triangles = 100_000;
    let all = endobridge::scene::bake(&s, &endobridge::scene::Silent).unwrap();
    let mut none = all.clone();
    none.meta.effects.enabled.clear();
    let mut scope =
        endobridge::scope::Endoscope::new(Default::default(), &all.meta.centerline, None);
    for ins in [120.0, 300.0] {
        let p = scope.pose(&endobridge::rig::calibration::ScopeInput {
            insertion_mm: ins,
            ..Default::default()
        });
        for (name, b) in [("none", &none), ("all", &all)] {
            for (w, h) in [(16, 16), (640, 512), (1280, 1024)] {
                for front_to_back in [false, true] {
                    let mut r = Renderer::new(
                        b,
                        RenderOptions {
                            width: w,
                            height: h,
                            front_to_back,
                            ..Default::default()
                        },
                    )
                    .unwrap();
                    let _ = r.render(&p.world_from_tip, false).unwrap();
                    let mut t: Vec<f64> = (0..9)
                        .map(|_| r.render(&p.world_from_tip, false).unwrap().ms)
                        .collect();
                    t.sort_by(|a, b| a.total_cmp(b));
                    println!(
                        "insertion {ins} mm, effects {name}, {w}×{h}, {}: {:.1} ms, {} of {} triangles drawn",
                        if front_to_back {
                            "nearest first"
                        } else {
                            "Morton order"
                        },
                        t[4],
                        r.last_drawn_triangles,
                        r.index_count / 3
                    );
                }
            }
        }
    }
    let _ = Effect::ALL;
}
