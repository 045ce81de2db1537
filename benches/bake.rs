//! Each bake stage on the phantom at ~10k, ~100k and ~1M triangles (`cargo bench --bench
//! bake`). The report with exponents, sweeps and plots is `cargo run --release --example
//! perf_report`, which writes docs/PERFORMANCE.md.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use endobridge::config::Scene;
use endobridge::scene::lapped::LappedParams;
use endobridge::scene::mesh::Incidence;
use endobridge::scene::{self, Silent, centerline, lapped, normals, phantom, textures, topology};
use std::hint::black_box;
use std::time::Duration;

fn stages(c: &mut Criterion) {
    let mut g = c.benchmark_group("bake");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for n in [10_000usize, 100_000, 1_000_000] {
        let params = phantom::PhantomParams {
            triangles: n,
            ..Default::default()
        };
        g.bench_with_input(BenchmarkId::new("phantom", n), &params, |b, p| {
            b.iter(|| phantom::build(p))
        });
        let mesh = phantom::build(&params).mesh;
        g.bench_with_input(BenchmarkId::new("dual_graph", n), &mesh, |b, m| {
            b.iter(|| topology::dual_graph(m))
        });
        let topo = topology::dual_graph(&mesh);
        g.bench_with_input(BenchmarkId::new("normals", n), &mesh, |b, m| {
            b.iter(|| {
                let f = normals::face_normals(m);
                normals::vertex_normals(m, &f)
            })
        });
        let faces = normals::face_normals(&mesh);
        let vn = normals::vertex_normals(&mesh, &faces);
        let lp = LappedParams::default();
        g.bench_function(BenchmarkId::new("patches", n), |b| {
            b.iter(|| lapped::grow_patches(&mesh, &topo.dual, &faces, &vn, &lp, 512, 1))
        });
        let cover = lapped::grow_patches(&mesh, &topo.dual, &faces, &vn, &lp, 512, 1);
        let inc = Incidence::new(&mesh);
        g.bench_function(BenchmarkId::new("borders", n), |b| {
            b.iter(|| lapped::assign_borders(&mesh, &inc, &cover.triangle_patch, 1))
        });
        let borders = lapped::assign_borders(&mesh, &inc, &cover.triangle_patch, 1);
        g.bench_function(BenchmarkId::new("split", n), |b| {
            b.iter(|| lapped::split_vertices(&mesh, &inc, &cover.triangle_patch, &borders, 1))
        });
        let cp = centerline::CenterlineParams::default();
        g.bench_function(BenchmarkId::new("centerline", n), |b| {
            b.iter(|| centerline::compute(&mesh, &topo.boundary, &cp))
        });
        let line = centerline::compute(&mesh, &topo.boundary, &cp);
        g.bench_function(BenchmarkId::new("centerline_quality", n), |b| {
            b.iter(|| centerline::quality(&mesh, &line))
        });
        let origin = mesh.bounds().unwrap().center();
        g.bench_function(BenchmarkId::new("zline_arc", n), |b| {
            b.iter(|| line.arc_of(&mesh.positions, origin))
        });
        let mut s = Scene::builtin();
        s.file.phantom.as_mut().unwrap().triangles = n;
        g.bench_function(BenchmarkId::new("total", n), |b| {
            b.iter(|| black_box(scene::bake(&s, &Silent).unwrap()))
        });
    }
    g.bench_function("textures_512", |b| {
        b.iter(|| {
            (
                textures::normal_map(512, 3.0, 1),
                textures::tissue_stomach(512, 1),
                textures::tissue_oesophagus(512, 1),
                textures::mucous(512, 1),
                textures::gloss_spots(512, 0.02, 1),
                textures::gloss_sheens(512, 1),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
