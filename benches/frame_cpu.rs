//! Issue 23 §3: what a frame costs the thread that renders it, outside the rasteriser
//! (`cargo bench --bench frame_cpu [-- quick]`), step by step (`render::CpuSteps`): the tube's
//! sweep, the exposure's metering rays, the uniforms, culling (the camera's cell of the
//! visible sets and the frustum), recording the passes, the submit, red-out's pixel count and
//! the copy of the read-back into the image; and, apart, the wait for the GPU. On a GPU the
//! thread's own time is the limit of the frame rate; on lavapipe the wait is the rasteriser.
//! The built-in phantom at 100k and 1M triangles (`quick`: 100k only), every effect, the four
//! poses of `frame_steps` (the oesophagus, the stomach bent up, the body facing the wall,
//! retroflexion), 640×512 and 1280×1024, headless with read-back as the daemon draws, with
//! red-out from the contact model (the shipped `[service] redout = "cpu"`) and from the whole
//! collision target (§4.6, `whole-buffer`).
//! Prints the Markdown table of docs/PERFORMANCE.md ("The CPU budget of a frame").

use endobridge::render::{CpuSteps, RedoutSource, RenderOptions, Renderer};

#[path = "common/outputs.rs"]
mod outputs;
#[path = "common/phantom.rs"]
mod phantom;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    let sizes: &[usize] = if quick {
        &[100_000]
    } else {
        &[100_000, 1_000_000]
    };
    let frames_per_pose = 8;
    println!(
        "| triangles | output | red-out from | tube µs | exposure µs | uniforms µs | culling µs | encode µs | submit µs | red-out µs | copy out µs | **CPU total µs** (p95) | wait for the GPU ms |"
    );
    println!("|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut adapter = String::new();
    for &n in sizes {
        let b = phantom::bake(n);
        let poses = phantom::poses(&b);
        let runs = outputs::outputs(&[(640, 512), (1280, 1024)])
            .into_iter()
            .flat_map(|s| [(s, RedoutSource::Cpu), (s, RedoutSource::WholeBuffer)]);
        for ((w, h), redout) in runs {
            let options = RenderOptions {
                redout,
                ..RenderOptions::sized(w, h)
            };
            let Ok(mut r) = Renderer::new(&b, options) else {
                println!("no adapter: skipped");
                return;
            };
            adapter = r.adapter.clone();
            let mut steps: Vec<CpuSteps> = Vec::new();
            for (pose, tube) in &poses {
                // the first frames of a pose settle the exposure and warm the caches
                for k in 0..frames_per_pose + 2 {
                    r.render_view(pose, Some(tube), false).unwrap();
                    if k >= 2 {
                        steps.push(r.last_cpu);
                    }
                }
            }
            let m = |f: fn(&CpuSteps) -> f64| median(steps.iter().map(f).collect());
            let mut totals: Vec<f64> = steps.iter().map(CpuSteps::total).collect();
            totals.sort_by(f64::total_cmp);
            let p95 = totals[(totals.len() * 95).div_ceil(100).min(totals.len()) - 1];
            println!(
                "| {} | {w}×{h} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | **{:.0}** ({:.0}) | {:.1} |",
                b.triangles.len(),
                match redout {
                    RedoutSource::Cpu => "the contact model",
                    _ => "the whole target",
                },
                m(|s| s.tube),
                m(|s| s.exposure),
                m(|s| s.uniforms),
                m(|s| s.culling),
                m(|s| s.encode),
                m(|s| s.submit),
                m(|s| s.redout),
                m(|s| s.copy_out),
                m(CpuSteps::total),
                p95,
                m(|s| s.wait) / 1e3,
            );
        }
    }
    println!("\n(medians of {frames_per_pose} frames at each of 4 poses; adapter: {adapter})");
}
