//! What the bake's potentially visible sets save and what they lose
//! (`cargo run --release --example visibility_sweep [-- TRIANGLES [RAYS GAP_MM CELL_MM]]`):
//! the built-in phantom (100k triangles unless given), the sets sampled as the bake does or
//! with the given density (`scene::visibility::VisibilityParams`), the time that takes, then
//! a sweep of poses
//! along the whole insertion (every 15 mm, each straight, bent up 60°, retroflexed 180° and
//! bent left 90° with a roll), each rendered at 640×512 with every effect, once drawing every
//! chunk in the frustum and once only the chunks of the camera's cell: triangles drawn, frame
//! time and pixels that differ. The figures of docs/PERFORMANCE.md ("Draw only what the scope
//! can see").
use endobridge::render::{RenderOptions, Renderer};
use endobridge::scope::ScopeInput;

fn main() {
    use endobridge::scene::visibility::{VisibilityParams, compute};
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("numbers: TRIANGLES [RAYS GAP_MM CELL_MM]"))
        .collect();
    let n = args.first().map(|n| *n as usize).unwrap_or(100_000);
    let mut s = endobridge::config::Scene::builtin();
    s.file
        .phantom
        .get_or_insert_with(Default::default)
        .triangles = n;
    let mut b = endobridge::scene::bake(&s, &endobridge::scene::Silent).unwrap();
    let mut params = VisibilityParams::default();
    if let [_, rays, gap, cell] = args[..] {
        (params.rays, params.gap_mm, params.cell_mm) = (rays as usize, gap, cell);
    }
    let positions: Vec<[f32; 3]> = b.vertices.iter().map(|v| v.position).collect();
    // `VISIBILITY_RUNS=N`: the stage alone, N times (its median), and no sweep
    let runs: usize = std::env::var("VISIBILITY_RUNS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(1)
        .max(1);
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let t0 = std::time::Instant::now();
            b.visibility = compute(&positions, &b.triangles, &b.meta.centerline, &params);
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    let stage = times[times.len() / 2];
    let vis = b
        .visibility
        .as_ref()
        .expect("the phantom has a centre line");
    let mean: f64 = (0..vis.cells()).map(|c| vis.count(c) as f64).sum::<f64>()
        / vis.cells() as f64
        / b.triangles.len() as f64;
    println!(
        "{} triangles; {} rays, {} mm gap: {} cells of {} mm in {:.0} ms (the whole bake {:.0} ms); a cell sees {:.0}% of the triangles on average",
        b.triangles.len(),
        params.rays,
        params.gap_mm,
        vis.cells(),
        vis.cell_mm,
        stage,
        b.meta.stats.total_ms,
        mean * 100.0
    );
    if runs > 1 {
        println!("stage ms, each run: {times:.0?}");
        return;
    }
    let mut scope = endobridge::scope::Endoscope::new(
        Default::default(),
        &b.meta.centerline,
        b.meta.stats.zline_position_mm,
    );
    let make = |visibility| {
        Renderer::new(
            &b,
            RenderOptions {
                visibility,
                ..Default::default()
            },
        )
        .expect("a GPU adapter (lavapipe: WGPU_BACKEND=vulkan)")
    };
    let (mut all, mut pvs) = (make(false), make(true));
    let deg = std::f64::consts::PI / 180.0;
    let bends = [
        (0.0, 0.0, 0.0),
        (60.0, 0.0, 0.0),
        (180.0, 0.0, 40.0),
        (0.0, 90.0, -70.0),
    ];
    let length = b.meta.centerline.length_mm();
    println!(
        "\n| insertion mm | bend | triangles drawn, all | with the sets | ms all | ms sets | pixels differing |\n|---:|---|---:|---:|---:|---:|---:|"
    );
    let (mut sum_all, mut sum_pvs, mut t_all, mut t_pvs, mut frames, mut differing) =
        (0u64, 0u64, 0.0, 0.0, 0, 0usize);
    let mut ins = 20.0;
    while ins < length + 30.0 {
        for (ud, lr, roll) in bends {
            let p = scope.pose(&ScopeInput {
                insertion_mm: ins,
                bend_ud_rad: ud * deg,
                bend_lr_rad: lr * deg,
                roll_rad: roll * deg,
                ..Default::default()
            });
            let tube = scope.tube(&p, 2.0);
            let mut ms = [0.0; 2];
            let mut frames_of = Vec::new();
            for (k, r) in [&mut all, &mut pvs].into_iter().enumerate() {
                let _ = r
                    .render_view(&p.world_from_tip, Some(&tube), false)
                    .unwrap();
                let f = r
                    .render_view(&p.world_from_tip, Some(&tube), false)
                    .unwrap();
                ms[k] = f.ms;
                frames_of.push((f, r.last_drawn_triangles));
            }
            let diff = frames_of[0]
                .0
                .image
                .pixels()
                .zip(frames_of[1].0.image.pixels())
                .filter(|(a, b)| a != b)
                .count();
            differing += diff;

            sum_all += frames_of[0].1;
            sum_pvs += frames_of[1].1;
            t_all += ms[0];
            t_pvs += ms[1];
            frames += 1;
            println!(
                "| {ins:.0} | {ud:.0}° up, {lr:.0}° left | {} | {} | {:.1} | {:.1} | {diff} |",
                frames_of[0].1, frames_of[1].1, ms[0], ms[1]
            );
        }
        ins += 15.0;
    }
    println!(
        "\n{frames} poses: triangles drawn per frame {} → {} ({:.0}%), frame {:.1} → {:.1} ms, {differing} pixels differ in all\nadapter: {}",
        sum_all / frames as u64,
        sum_pvs / frames as u64,
        100.0 * sum_pvs as f64 / sum_all.max(1) as f64,
        t_all / frames as f64,
        t_pvs / frames as f64,
        all.adapter
    );
}
