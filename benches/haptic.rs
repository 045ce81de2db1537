//! The haptic path's figures (`cargo bench --bench haptic`), printed as the Markdown tables
//! of docs/PERFORMANCE.md, with plots written to docs/:
//!
//! 1. the whole haptic path (decode, calibration, kinematics, contact, force, encode) per
//!    sample on the 1M-triangle phantom, p50/p99/max, for each contact method and scenario;
//! 2. contact accuracy against time: each method and parry3d's own `project_point` (the
//!    peer) on a set of known contacts in front of, beside and behind the camera, with the
//!    CPU twin of the thesis's GPU test (§4.6 whole buffer, §5.2 2×2 centre) for its misses;
//! 3. the One-Euro filter: jitter removed against lag added;
//! 4. the force against time during a ramp at a deep push (clamp, then ramp; against the old
//!    law that ramped the raw spring force before clamping), plotted to docs/ramp.png;
//! 5. heap allocations per sample on the daemon's frame path (`LinkCore::on_bytes` with the
//!    haptic callback, encode into the reused queue), after warm-up, counted by a counting
//!    global allocator.
//!
//! `cargo bench --bench haptic -- quick` runs on a 100k phantom (seconds, for a smoke test);
//! `-- safety` runs only sections 4 and 5 (with the ramp's plot).

use endobridge::contact::gpu_twin::{TwinCamera, centre_2x2_sees, whole_buffer_sees};
use endobridge::contact::{Method, Probe, Wall};
use endobridge::service::config::DaemonConfig;
use endobridge_protocol::{Decoder, Frame, MAX_FRAME, encode};
use glam::{DAffine3, DMat3, DVec3};
use rand::{RngExt, SeedableRng};
use std::time::Instant;

#[path = "common/plot.rs"]
mod plot;

/// Counts the allocations of each thread (the figure of section 5 is the rig path's own
/// thread, not the recorder's writer thread).
struct Counting;
thread_local! {
    static ALLOCATIONS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}
fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}
fn count_one() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}
// SAFETY: forwards to the system allocator; the counter has no effect on memory
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: std::alloc::Layout) -> *mut u8 {
        count_one();
        unsafe { std::alloc::System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: std::alloc::Layout, n: usize) -> *mut u8 {
        count_one();
        unsafe { std::alloc::System.realloc(p, l, n) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

fn quantiles(mut v: Vec<f64>) -> (f64, f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (q(0.5), q(0.99), *v.last().unwrap(), mean)
}

/// The scenario's sample frames (its chunks without the leading Hello).
fn frames_of(scenario: &str, max: usize) -> Vec<Vec<u8>> {
    let s = endobridge_sim::builtin(scenario).expect("shipped scenario");
    s.chunks(max).into_iter().skip(1).map(|c| c.1).collect()
}

fn haptic_section(cfg: &DaemonConfig, baked: &endobridge::scene::BakedScene) {
    println!(
        "\n### Haptic path per sample ({} triangles)\n",
        baked.triangles.len()
    );
    println!("| contact method | scenario | samples | in contact | p50 µs | p99 µs | max µs |");
    println!("|---|---|---:|---:|---:|---:|---:|");
    for method in [Method::MaxDistance, Method::Candidates, Method::Exact] {
        let mut c = cfg.clone();
        c.file.contact.method = method;
        let mut h = endobridge::service::haptic::haptic_path(
            &c,
            baked,
            endobridge::rig::calibration::Calibration::example(),
        )
        .unwrap();
        for sc in ["intubation", "wall-push", "retroflexion"] {
            let frames = frames_of(sc, 20_000);
            let mut dec = Decoder::new();
            let mut out = [0u8; MAX_FRAME];
            let mut times = Vec::with_capacity(frames.len());
            let before = h.stats.in_contact;
            for f in &frames {
                let t0 = Instant::now();
                let mut got: Option<Frame> = None;
                dec.push_slice(f, |r| got = r.ok());
                let frame = got.expect("valid frame");
                let ctx = endobridge::rig::transport::FrameContext {
                    frame: &frame,
                    now_us: 0,
                    force_allowed: true,
                    epoch: 0,
                };
                let reply = h.answer(&ctx).unwrap();
                let k = encode(frame.header.seq, 0, &reply, &mut out).unwrap();
                std::hint::black_box(&out[..k]);
                times.push(t0.elapsed().as_nanos() as f64 / 1e3);
            }
            let (p50, p99, max, _) = quantiles(times);
            println!(
                "| {method:?} | {sc} | {} | {} | {p50:.2} | {p99:.2} | {max:.1} |",
                frames.len(),
                h.stats.in_contact - before
            );
        }
    }
}

/// A known contact: a tip centre `r − δ` inside the wall at a wall point, and a camera
/// looking toward the wall (front), along it (beside) or away from it (behind).
struct Known {
    tip: DAffine3,
    class: usize,
}

fn known_contacts(
    baked: &endobridge::scene::BakedScene,
    wall: &Wall,
    n: usize,
    r: f64,
) -> Vec<Known> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut out = Vec::new();
    while out.len() < n * 4 {
        let t = baked.triangles[rng.random_range(0..baked.triangles.len())];
        let p = t.map(|i| glam::Vec3::from(baked.vertices[i as usize].position).as_dvec3());
        let (u, v): (f64, f64) = (rng.random(), rng.random());
        let (u, v) = if u + v > 1.0 {
            (1.0 - u, 1.0 - v)
        } else {
            (u, v)
        };
        let q = p[0] + (p[1] - p[0]) * u + (p[2] - p[0]) * v;
        let nrm = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        if nrm == DVec3::ZERO {
            continue;
        }
        let class = out.len() % 4;
        let delta: f64 = rng.random_range(0.2..2.0);
        // "no contact" samples stand 0.5..3 mm beyond the radius
        let centre = if class == 3 {
            q + nrm * (r + 0.5 + 2.5 * delta / 2.0)
        } else {
            q + nrm * (r - delta)
        };
        // skip places where another wall is nearer than this one (narrow folds)
        let Some(h) = wall.nearest(centre, Method::Exact, 100.0) else {
            continue;
        };
        if class < 3 && (h.distance_mm - (r - delta)).abs() > 0.05 {
            continue;
        }
        if class == 3 && h.distance_mm < r + 0.3 {
            continue;
        }
        let side = endobridge::scope::frames::any_normal(nrm);
        let view = match class {
            0 | 3 => -nrm,
            1 => side,
            _ => nrm,
        };
        let x = endobridge::scope::frames::any_normal(view);
        out.push(Known {
            tip: DAffine3 {
                matrix3: DMat3::from_cols(x, view.cross(x), view),
                translation: centre,
            },
            class,
        });
    }
    out
}

fn contact_section(baked: &endobridge::scene::BakedScene, per_class: usize, plot: bool) {
    let r = 4.5;
    let wall = Wall::from_baked(baked).unwrap();
    let known = known_contacts(baked, &wall, per_class, r);
    println!(
        "\n### Contact accuracy against time ({} triangles, {} known contacts in each of front/beside/behind, {} places without contact; radius {r} mm)\n",
        baked.triangles.len(),
        per_class,
        per_class
    );
    println!("| method | µs/query p50 | p99 | misses front | beside | behind | false contacts |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    use parry3d::query::PointQuery;
    let mut rows: Vec<(String, f64, usize)> = Vec::new();
    let mut run = |name: &str, f: &dyn Fn(DVec3, &DAffine3) -> bool| {
        let mut times = Vec::new();
        let mut miss = [0usize; 4];
        for k in &known {
            let t0 = Instant::now();
            let hit = f(k.tip.translation, &k.tip);
            times.push(t0.elapsed().as_nanos() as f64 / 1e3);
            if hit != (k.class < 3) {
                miss[k.class] += 1;
            }
        }
        let (p50, p99, _, _) = quantiles(times);
        println!(
            "| {name} | {p50:.2} | {p99:.2} | {} | {} | {} | {} |",
            miss[0], miss[1], miss[2], miss[3]
        );
        rows.push((name.into(), p50, miss[0] + miss[1] + miss[2] + miss[3]));
    };
    for m in [Method::Exact, Method::MaxDistance, Method::Candidates] {
        run(&format!("ours: {m:?}"), &|p, _| {
            wall.nearest(p, m, r + 1.0)
                .is_some_and(|h| h.distance_mm < r)
        });
    }
    let o = wall.origin();
    run("peer: parry3d project_point", &|p, _| {
        let proj =
            wall.mesh()
                .project_point(&parry3d::math::Pose::IDENTITY, (p - o).as_vec3(), false);
        (proj.point - (p - o).as_vec3()).length() < r as f32
    });
    let cam = TwinCamera::default();
    run(
        "§4.6 whole buffer (CPU twin; GPU time pending the renderer)",
        &|_, tip| whole_buffer_sees(&wall, &cam, tip, r, 16),
    );
    run(
        "§5.2 2×2 centre (CPU twin; GPU time pending the renderer)",
        &|_, tip| centre_2x2_sees(&wall, &cam, tip, r),
    );
    if plot {
        plot_contact(&rows, known.len());
    }
    // the probe as the daemon uses it: four probes a sample
    let probe = Probe::new(wall, r, Method::Candidates);
    std::hint::black_box(&probe);
}

fn plot_contact(rows: &[(String, f64, usize)], total: usize) {
    use plotters::prelude::*;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/contact.png");
    let root = plot::canvas(path, (900, 560));
    let xmax = rows.iter().map(|r| r.1).fold(1.0, f64::max) * 3.0;
    let mut chart = plot::chart(
        &root,
        "Contact: time per query against contacts missed (1M phantom)",
        20,
        20,
        (45, 60),
    )
    .build_cartesian_2d((0.05f64..xmax).log_scale(), 0.0f64..100.0)
    .unwrap();
    chart
        .configure_mesh()
        .x_desc("µs per query (CPU; log)")
        .y_desc("% of known cases wrong")
        .label_style(("sans-serif", 14))
        .draw()
        .unwrap();
    let colours = [BLUE, GREEN, CYAN, BLACK, RED, MAGENTA];
    for (i, (name, t, miss)) in rows.iter().enumerate() {
        let y = 100.0 * *miss as f64 / total as f64;
        let c = colours[i % colours.len()];
        chart
            .draw_series([Circle::new((t.max(0.06), y), 7, c.filled())])
            .unwrap()
            .label(name.clone())
            .legend(move |(x, y)| Circle::new((x + 8, y), 5, c.filled()));
    }
    plot::legend(&mut chart, SeriesLabelPosition::UpperLeft);
    root.present().unwrap();
    println!("\n(plot: docs/contact.png)");
}

fn filter_section(plot: bool) {
    use endobridge::scope::filter::{OneEuro, OneEuroParams};
    // knob signal: 0.002 rad (2 counts) of Gaussian-ish encoder jitter at rest, then a 1 rad/s
    // turn, at 1 kHz
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let n = 4000usize;
    let truth: Vec<f64> = (0..n)
        .map(|i| {
            if i < 2000 {
                0.0
            } else {
                (i - 2000) as f64 * 1e-3
            }
        })
        .collect();
    let noisy: Vec<f64> = truth
        .iter()
        .map(|x| {
            let g: f64 = (0..4).map(|_| rng.random::<f64>() - 0.5).sum::<f64>() * 0.002 * 1.7;
            x + g
        })
        .collect();
    let rms = |a: &[f64], b: &[f64]| {
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
    };
    let raw_jitter = rms(&noisy[500..2000], &truth[500..2000]);
    println!(
        "\n### One-Euro filter: jitter removed against lag added (knob at rest, then turning at 1 rad/s; 1 kHz)\n"
    );
    println!(
        "| min_cutoff_hz | beta | jitter at rest (mrad RMS) | removed | lag while turning (ms) | µs/sample |"
    );
    println!("|---:|---:|---:|---:|---:|---:|");
    println!("| off | – | {:.3} | 0% | 0.0 | – |", raw_jitter * 1e3);
    let mut pts = Vec::new();
    for (mc, beta) in [
        (20.0, 0.0),
        (10.0, 0.0),
        (5.0, 0.0),
        (1.0, 0.0),
        (5.0, 0.05),
        (1.0, 0.05),
        (1.0, 0.5),
        (0.5, 1.0),
    ] {
        let p = OneEuroParams {
            enabled: true,
            min_cutoff_hz: mc,
            beta,
            d_cutoff_hz: 1.0,
        };
        let mut f = OneEuro::default();
        let t0 = Instant::now();
        let out: Vec<f64> = noisy
            .iter()
            .enumerate()
            .map(|(i, x)| f.filter(&p, i as u64 * 1000, *x))
            .collect();
        let us = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
        let jitter = rms(&out[500..2000], &truth[500..2000]);
        // lag: how far behind the ramp the output runs, in time (the ramp moves 1 mrad/ms)
        let lag_ms = (3000..n).map(|i| truth[i] - out[i]).sum::<f64>() / (n - 3000) as f64 / 1e-3;
        println!(
            "| {mc} | {beta} | {:.3} | {:.0}% | {lag_ms:.1} | {us:.3} |",
            jitter * 1e3,
            100.0 * (1.0 - jitter / raw_jitter)
        );
        pts.push((
            format!("{mc} Hz, β {beta}"),
            lag_ms,
            100.0 * (1.0 - jitter / raw_jitter),
        ));
    }
    if plot {
        use plotters::prelude::*;
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/filter.png");
        let root = plot::canvas(path, (900, 560));
        let xmax = pts.iter().map(|p| p.1).fold(1.0, f64::max) * 1.15;
        let mut chart = plot::chart(
            &root,
            "One-Euro filter: jitter removed against lag added",
            20,
            20,
            (45, 60),
        )
        .build_cartesian_2d(0.0f64..xmax, 0.0f64..100.0)
        .unwrap();
        chart
            .configure_mesh()
            .x_desc("lag while turning (ms)")
            .y_desc("jitter removed at rest (%)")
            .label_style(("sans-serif", 14))
            .draw()
            .unwrap();
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Circle::new((p.1, p.2), 6, BLUE.filled())),
            )
            .unwrap();
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Text::new(p.0.clone(), (p.1, p.2 - 4.0), ("sans-serif", 13))),
            )
            .unwrap();
        root.present().unwrap();
        println!("\n(plot: docs/filter.png)");
    }
}

/// §4: a scope already 15 mm into the wall when the link comes up (the spring asks 9 N of a
/// 3 N maximum), 1 kHz, 500 ms ramp: the force now and under the old law.
fn ramp_section(plot: bool) {
    use endobridge::contact::{ForceModel, ForceParams};
    let p = ForceParams::default();
    let mut m = ForceModel::new(p);
    let depth = 15.0;
    let mut rows = Vec::new();
    for k in 0..=800u64 {
        let t_us = k * 1000;
        let f = m.force_n(t_us, depth, true);
        let frac = (t_us as f64 / (p.ramp_ms * 1e3)).min(1.0);
        let old = (p.stiffness_n_per_mm * depth * frac).clamp(0.0, p.max_force_n);
        rows.push((t_us as f64 / 1e3, f, old, frac * p.max_force_n));
    }
    let reach = |col: fn(&(f64, f64, f64, f64)) -> f64, v: f64| {
        rows.iter()
            .find(|r| col(r) >= v - 1e-9)
            .map(|r| r.0)
            .unwrap_or(f64::NAN)
    };
    let over = rows.iter().filter(|r| r.1 > r.3 + 1e-9).count();
    println!(
        "\n### Force against time during a ramp: 15 mm deep when the link comes up (spring 9 N, max {} N, ramp {} ms, 1 kHz)\n",
        p.max_force_n, p.ramp_ms
    );
    println!("| law | 1 N reached at | 3 N reached at | samples above ramp_fraction × max |");
    println!("|---|---:|---:|---:|");
    println!(
        "| clamp, then ramp (now) | {:.0} ms | {:.0} ms | {over} |",
        reach(|r| r.1, 1.0),
        reach(|r| r.1, 3.0)
    );
    let over_old = rows.iter().filter(|r| r.2 > r.3 + 1e-9).count();
    println!(
        "| ramp, then clamp (before) | {:.0} ms | {:.0} ms | {over_old} |",
        reach(|r| r.2, 1.0),
        reach(|r| r.2, 3.0)
    );
    if plot {
        use plotters::prelude::*;
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/ramp.png");
        let root = plot::canvas(path, (900, 520));
        let mut chart = plot::chart(
            &root,
            "Force after the link comes up, scope 15 mm into the wall",
            20,
            20,
            (45, 60),
        )
        .build_cartesian_2d(0.0f64..800.0, 0.0f64..3.4)
        .unwrap();
        chart
            .configure_mesh()
            .x_desc("time since the link came up (ms)")
            .y_desc("commanded force (N)")
            .label_style(("sans-serif", 14))
            .draw()
            .unwrap();
        let red = RGBColor(200, 40, 40);
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(LineSeries::new(
                rows.iter().map(|r| (r.0, r.2)),
                red.stroke_width(2),
            ))
            .unwrap()
            .label("before: ramp × spring, then clamp (3 N at 167 ms)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
        chart
            .draw_series(LineSeries::new(
                rows.iter().map(|r| (r.0, r.1)),
                BLUE.stroke_width(3),
            ))
            .unwrap()
            .label("now: clamp, then ramp (3 N at 500 ms)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(3)));
        chart
            .draw_series(LineSeries::new(
                rows.iter().map(|r| (r.0, r.3)),
                grey.stroke_width(1),
            ))
            .unwrap()
            .label("envelope: ramp_fraction × max_force_n")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1))
            });
        plot::legend(&mut chart, SeriesLabelPosition::LowerRight);
        root.present().unwrap();
        println!("\n(plot: docs/ramp.png)");
    }
}

/// §5: allocations per sample on the frame path, after a warm-up of 2000 samples, without
/// and with a recorder (its writer thread's own allocations are not the rig thread's).
fn allocation_section(cfg: &DaemonConfig, baked: &endobridge::scene::BakedScene) {
    use endobridge::rig::link::LinkConfig;
    use endobridge::rig::transport::LinkCore;
    use endobridge::session::{Recorder, SessionInfo};
    let mut h = endobridge::service::haptic::haptic_path(
        cfg,
        baked,
        endobridge::rig::calibration::Calibration::example(),
    )
    .unwrap();
    println!(
        "\n### Heap allocations per sample on the rig thread (after 2000 samples of warm-up)\n"
    );
    println!("| scenario | recorder | samples | allocations | per sample |");
    println!("|---|---|---:|---:|---:|");
    for sc in ["wall-push", "retroflexion"] {
        for record in [false, true] {
            let chunks = endobridge_sim::builtin(sc).unwrap().chunks(12_000);
            let recorder = record.then(|| {
                Recorder::start_with_writer(
                    std::io::Cursor::new(Vec::new()),
                    "memory",
                    &SessionInfo::default(),
                    1 << 16,
                )
            });
            let mut core = LinkCore::new(
                LinkConfig::default(),
                recorder.as_ref().map(|r| r.handle.clone()),
            );
            let mut queue: Vec<u8> = Vec::with_capacity(4096);
            let mut answer = |ctx: endobridge::rig::transport::FrameContext| h.answer(&ctx);
            let mut run = |core: &mut LinkCore, queue: &mut Vec<u8>, part: &[(u64, Vec<u8>)]| {
                for (t, bytes) in part {
                    queue.clear();
                    core.on_bytes(*t, bytes, &mut answer, &|| *t, |w| {
                        queue.extend_from_slice(w);
                        true
                    });
                    std::hint::black_box(&queue);
                }
            };
            run(&mut core, &mut queue, &chunks[..2000]);
            let before = allocations();
            run(&mut core, &mut queue, &chunks[2000..]);
            let n = allocations() - before;
            let samples = chunks.len() - 2000;
            drop(core);
            if let Some(r) = recorder {
                let _ = r.finish();
            }
            println!(
                "| {sc} | {} | {samples} | {n} | {:.3} |",
                if record { "on" } else { "off" },
                n as f64 / samples as f64
            );
        }
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "quick");
    // `-- safety`: only the ramp and the allocations (100k phantom), with the ramp's plot
    let safety = std::env::args().any(|a| a == "safety");
    if !quick {
        plot::register_sans_serif();
    }
    let triangles = if quick || safety { 100_000 } else { 1_000_000 };
    let mut cfg = DaemonConfig::builtin();
    cfg.file.scene.triangles = Some(triangles);
    let t = Instant::now();
    let scene = endobridge::load::scene_of(&cfg).unwrap();
    let baked = endobridge::scene::bake(&scene, &endobridge::scene::Silent).unwrap();
    eprintln!(
        "baked {} triangles in {:.1} s",
        baked.triangles.len(),
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    let _ = Wall::from_baked(&baked).unwrap();
    println!(
        "collision BVH over {} triangles built in {:.0} ms",
        baked.triangles.len(),
        t.elapsed().as_secs_f64() * 1e3
    );
    ramp_section(!quick);
    allocation_section(&cfg, &baked);
    if safety {
        return;
    }
    haptic_section(&cfg, &baked);
    contact_section(&baked, if quick { 50 } else { 300 }, !quick);
    filter_section(!quick);
}
