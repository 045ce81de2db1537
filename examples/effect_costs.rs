//! What each bit of realism costs (`cargo run --release --example effect_costs`): the frame
//! time on this adapter at 640×512 and 1280×1024, the 100k phantom in the stomach (420 mm, up
//! 120°, the wall facing the lens), with no effect, each effect alone on top of the plain
//! tissue, and all of them; median of 15 frames after 3 warm-up frames. The figures of
//! docs/PERFORMANCE.md ("What realism costs").
use endobridge::config::Effect;
use endobridge::render::{RenderOptions, Renderer};
use endobridge::rig::calibration::ScopeInput;

fn main() {
    let s = endobridge::config::Scene::builtin();
    let all = endobridge::scene::bake(&s, &endobridge::scene::Silent).unwrap();
    let mut scope = endobridge::scope::Endoscope::new(
        Default::default(),
        &all.meta.centerline,
        all.meta.stats.zline_position_mm,
    );
    let p = scope.pose(&ScopeInput {
        insertion_mm: 420.0,
        bend_ud_rad: 120f64.to_radians(),
        ..Default::default()
    });
    let tube = scope.tube(&p, 2.0);
    let mut rows: Vec<(String, Vec<Effect>)> = vec![("none".into(), vec![])];
    // (the folds, `rugae`, are baked into the mesh: they cost at bake time, not per frame)
    for e in Effect::ALL.into_iter().filter(|e| *e != Effect::Rugae) {
        rows.push((format!("{e:?} alone"), vec![e]));
    }
    rows.push(("all".into(), Effect::ALL.to_vec()));
    // the duodenum's lining is no effect: it is drawn past a known pylorus (issue 21), and
    // the stomach's own draw part reaches there; this row is all without it
    rows.push(("all, no duodenum's lining".into(), Effect::ALL.to_vec()));
    println!("| effects | 640×512 ms | 1280×1024 ms |\n|---|---:|---:|");
    let mut adapter = String::new();
    for (name, effects) in rows {
        let mut b = all.clone();
        b.meta.effects.enabled = effects;
        if name.contains("duodenum") {
            b.meta.pylorus_mm = None;
        }
        let mut cells = Vec::new();
        for (w, h) in [(640, 512), (1280, 1024)] {
            let mut r = Renderer::new(&b, RenderOptions::sized(w, h))
                .expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)");
            adapter = r.adapter.clone();
            let mut ms: Vec<f64> = (0..18)
                .map(|_| {
                    r.render_view(&p.world_from_tip, Some(&tube), false)
                        .unwrap()
                        .ms
                })
                .skip(3)
                .collect();
            ms.sort_by(f64::total_cmp);
            cells.push(format!("{:.1}", ms[ms.len() / 2]));
        }
        println!("| {name} | {} | {} |", cells[0], cells[1]);
    }
    println!("\nadapter: {adapter}");
}
