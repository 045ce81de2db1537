//! The renderer: every WGSL file validated by naga on the CPU, and frames against golden
//! images (256×256, tests/golden/) with a tolerance, on whatever adapter there is (lavapipe
//! in CI, which installs it and sets ENDOBRIDGE_REQUIRE_GPU=1 so that these cannot be
//! skipped there). A failing comparison writes the frame and a difference image to
//! target/golden-diff/. `UPDATE_GOLDEN=1` rewrites the goldens.

use endobridge::config::{Effect, Scene};
use endobridge::render::{
    DebugView, REDOUT_RGBA, RedoutSource, RenderError, RenderOptions, Renderer,
};
use endobridge::rig::calibration::ScopeInput;
use endobridge::scene::{self, BakedScene};
use endobridge::scope::{Endoscope, ScopeProfile};
use glam::{DAffine3, DMat3, DVec3};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn validate(name: &str, src: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}:\n{}", e.emit_to_string(src)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    module
}

#[test]
fn every_wgsl_composition_validates_with_naga() {
    use endobridge::render::shaders;
    // every subset of the texture effects composes into a valid tissue shader, and a disabled
    // effect's texture is not a global of the module (so nothing is bound for it)
    let pieces = &shaders::TEXTURE_PIECES;
    for mask in 0..1u32 << pieces.len() {
        let enabled: Vec<Effect> = (0..pieces.len())
            .filter(|k| mask & (1 << k) != 0)
            .map(|k| pieces[k].effect)
            .collect();
        let effects = endobridge::config::Effects {
            defaulted: false,
            enabled: enabled.clone(),
        };
        // with and without the case's lesions (their uniform only where placed)
        for lesions in [false, true] {
            let module = validate(
                &format!("scene {enabled:?}, lesions {lesions}"),
                &shaders::scene(&effects, lesions),
            );
            let bindings: Vec<u32> = module
                .global_variables
                .iter()
                .filter_map(|(_, g)| g.binding.as_ref().map(|b| b.binding))
                .collect();
            for p in pieces {
                assert_eq!(
                    bindings.contains(&p.binding),
                    effects.has(p.effect),
                    "{enabled:?}: binding {} of {:?}",
                    p.binding,
                    p.effect
                );
            }
            assert_eq!(bindings.contains(&shaders::LESIONS_BINDING), lesions);
        }
    }
    validate("tube", &shaders::tube());
    validate("lake", &shaders::lake());
    validate("post", shaders::POST);
    validate("idbuffer", endobridge::render::idbuffer::SHADER);
    // no WGSL file in shaders/ is left out of the compositions above
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let mut found = Vec::new();
    for sub in ["", "effect"] {
        for e in std::fs::read_dir(dir.join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "wgsl") {
                let name = p.file_name().unwrap().to_string_lossy().to_string();
                found.push(if sub.is_empty() {
                    name
                } else {
                    format!("{sub}/{name}")
                });
            }
        }
    }
    found.sort();
    let mut listed: Vec<String> = shaders::FILES.iter().map(|s| s.to_string()).collect();
    listed.sort();
    assert_eq!(found, listed);
    // and the check is real: a broken shader is refused
    assert!(naga::front::wgsl::parse_str("fn f() -> f32 { return 1; ").is_err());
}

fn baked(effects: Option<Vec<Effect>>) -> BakedScene {
    let mut s = Scene::builtin();
    s.file
        .phantom
        .get_or_insert_with(Default::default)
        .triangles = 20_000;
    if let Some(e) = effects {
        s.file.effects.enabled = e;
    }
    scene::bake(&s, &scene::Silent).unwrap()
}

fn phantom() -> &'static BakedScene {
    static B: OnceLock<BakedScene> = OnceLock::new();
    B.get_or_init(|| baked(None))
}

/// The built-in phantom at its own size (100k triangles), for what the 20k one is too coarse
/// to show: the wet sheen's area and spots.
fn full_phantom() -> &'static BakedScene {
    static B: OnceLock<BakedScene> = OnceLock::new();
    B.get_or_init(|| scene::bake(&Scene::builtin(), &scene::Silent).unwrap())
}

/// `b` without the video processor's noise, sharpening and colour fringes: for the tests that
/// measure the shading itself pixel against pixel (the processor's grain is no edge).
fn without_processor(b: &BakedScene) -> BakedScene {
    let mut b = b.clone();
    b.meta.effects.enabled.retain(|e| {
        !matches!(
            e,
            Effect::SensorNoise | Effect::Sharpen | Effect::ChromaticAberration
        )
    });
    b
}

/// A renderer, or None (with a note) where this machine has no adapter and none is required.
fn renderer(scene: &BakedScene, options: RenderOptions) -> Option<Renderer> {
    match Renderer::new(scene, options) {
        Ok(r) => Some(r),
        Err(RenderError::NoAdapter(e)) if std::env::var_os("ENDOBRIDGE_REQUIRE_GPU").is_none() => {
            eprintln!("no GPU adapter ({e}): render test skipped");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

fn opts(w: u32, h: u32) -> RenderOptions {
    RenderOptions::sized(w, h)
}

/// Red-out as the lens pass draws it for a scene with the distortion and the vignette
/// (render::twin): the glow in the field's mask, REDOUT_RGBA in the middle, black outside.
fn red_out_twin(o: &RenderOptions) -> image::RgbaImage {
    use endobridge::render::twin;
    let (w, h) = (o.width, o.height);
    image::RgbaImage::from_fn(w, h, |x, y| {
        let field = Some((o.vignette_radius, o.vignette_edge));
        let distort = Some((o.distortion_k, w as f32 / h as f32));
        let p = twin::pixel_to_point(x, y, w, h);
        image::Rgba(twin::redout_pixel(p, distort, field, o.octagon))
    })
}

/// The mean absolute difference of two images of one size, in levels of a colour channel.
fn mean_difference(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let sum: f64 = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| {
            (0..3)
                .map(|k| (p[k] as f64 - q[k] as f64).abs())
                .sum::<f64>()
                / 3.0
        })
        .sum();
    sum / (a.width() * a.height()) as f64
}

/// A red-out frame's shape: the middle REDOUT_RGBA, the corners black, between half and nine
/// tenths of the frame red (the field), and nothing but red and black.
fn assert_red_in_the_field(image: &image::RgbaImage, tolerance: i32, what: &str) {
    let (w, h) = image.dimensions();
    let mid = image.get_pixel(w / 2, h / 2).0;
    for k in 0..3 {
        assert!(
            (mid[k] as i32 - REDOUT_RGBA[k] as i32).abs() <= tolerance,
            "{what}: middle {mid:?}"
        );
    }
    for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w - 1, h - 1)] {
        assert!(
            image.get_pixel(x, y).0[..3]
                .iter()
                .all(|&v| v as i32 <= tolerance),
            "{what}: corner"
        );
    }
    let red = image.pixels().filter(|p| p[0] > 60).count() as f64 / (w * h) as f64;
    assert!(
        (0.5..0.9).contains(&red),
        "{what}: {red:.3} of the frame red"
    );
    assert!(
        image
            .pixels()
            .all(|p| p[1] as i32 <= p[0] as i32 / 6 + tolerance
                && p[2] as i32 <= p[0] as i32 / 6 + tolerance),
        "{what}: not red"
    );
}

fn pose(scene: &BakedScene, insertion_mm: f64, ud_deg: f64, lr_deg: f64) -> DAffine3 {
    view(scene, insertion_mm, ud_deg, lr_deg).0
}

fn view(
    scene: &BakedScene,
    insertion_mm: f64,
    ud_deg: f64,
    lr_deg: f64,
) -> (DAffine3, endobridge::scope::TubeCurve) {
    let mut s = Endoscope::new(
        ScopeProfile::default(),
        &scene.meta.centerline,
        scene.meta.stats.zline_position_mm,
    );
    let p = s.pose(&ScopeInput {
        insertion_mm,
        bend_ud_rad: ud_deg.to_radians(),
        bend_lr_rad: lr_deg.to_radians(),
        ..Default::default()
    });
    (p.world_from_tip, s.tube(&p, 2.0))
}

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// Compare with tests/golden/NAME.png: mean absolute difference under 3 levels and under 2%
/// of the pixels off by more than 24 (software and hardware rasterisers differ in the last
/// bits of filtering, not in what is drawn).
fn check_golden(name: &str, img: &image::RgbaImage) {
    let path = golden_dir().join(format!("{name}.png"));
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(golden_dir()).unwrap();
        img.save(&path).unwrap();
    }
    let want = image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (UPDATE_GOLDEN=1 writes it)", path.display()))
        .to_rgba8();
    assert_eq!(want.dimensions(), img.dimensions(), "{name}: size");
    let mut diff = image::RgbaImage::new(img.width(), img.height());
    let (mut sum, mut bad) = (0u64, 0u64);
    for (x, y, p) in img.enumerate_pixels() {
        let q = want.get_pixel(x, y);
        let d = (0..3)
            .map(|c| (p[c] as i32 - q[c] as i32).unsigned_abs())
            .max()
            .unwrap();
        sum += d as u64;
        bad += (d > 24) as u64;
        let v = (d * 4).min(255) as u8;
        diff.put_pixel(x, y, image::Rgba([v, v, v, 255]));
    }
    let n = (img.width() * img.height()) as f64;
    let (mean, frac) = (sum as f64 / n, bad as f64 / n);
    if mean > 3.0 || frac > 0.02 {
        let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/golden-diff");
        std::fs::create_dir_all(&out).unwrap();
        img.save(out.join(format!("{name}-actual.png"))).unwrap();
        diff.save(out.join(format!("{name}-diff.png"))).unwrap();
        panic!(
            "{name}: mean difference {mean:.2}, {:.2}% of pixels off by > 24; see {}",
            frac * 100.0,
            out.display()
        );
    }
}

fn mean_rgb(img: &image::RgbaImage) -> [f64; 3] {
    let mut s = [0.0; 3];
    for p in img.pixels() {
        for c in 0..3 {
            s[c] += p[c] as f64;
        }
    }
    s.map(|v| v / (img.width() * img.height()) as f64)
}

#[test]
fn golden_views_of_the_phantom() {
    let b = phantom();
    let Some(mut r) = renderer(b, opts(256, 256)) else {
        return;
    };
    // straight down the oesophagus: pale tissue, dark far lumen in the middle
    let f = r.render(&pose(b, 100.0, 0.0, 0.0), false).unwrap();
    assert!(!f.redout);
    check_golden("oesophagus", &f.image);
    let centre = f.image.get_pixel(128, 128);
    let edge = f.image.get_pixel(40, 128); // inside the vignette
    let lum = |p: &image::Rgba<u8>| p[0] as u32 + p[1] as u32 + p[2] as u32;
    assert!(
        lum(centre) < lum(edge),
        "the far lumen is darker than the wall near the lens"
    );
    // at the Z-line: the red stomach ahead of the pale oesophagus
    let z = b.meta.stats.zline_position_mm.unwrap();
    let f = r.render(&pose(b, z - 5.0, 0.0, 0.0), false).unwrap();
    check_golden("zline", &f.image);
    let oes = mean_rgb(&r.render(&pose(b, 100.0, 0.0, 0.0), false).unwrap().image);
    let sto = mean_rgb(&r.render(&pose(b, z + 40.0, 0.0, 0.0), false).unwrap().image);
    // (real photographs, issue 21: the stomach's tissue R/G 1.75 against the oesophagus's
    // 1.59 at the median, 1.10 times; ours is held to that)
    assert!(
        sto[0] / sto[1].max(1.0) > oes[0] / oes[1].max(1.0) * 1.1,
        "the stomach is redder: {sto:?} vs {oes:?}"
    );
    // retroflexed in the stomach, looking back at the cardia: the scope's own tube comes in
    let (at, tube) = view(b, 380.0, 210.0, 0.0);
    let without = r.render(&at, false).unwrap();
    let f = r.render_view(&at, Some(&tube), false).unwrap();
    check_golden("retroflexion", &f.image);
    let changed = f
        .image
        .pixels()
        .zip(without.image.pixels())
        .filter(|(p, q)| (0..3).any(|c| (p[c] as i32 - q[c] as i32).abs() > 30))
        .count();
    // part of the view, never all of it (a camera inside its own tube saw nothing else)
    assert!(
        changed > 256 * 256 / 50 && changed < 256 * 256 / 2,
        "the tube covers part of the view: {changed} pixels"
    );
    // a tube that is only a point: nothing drawn, nothing broken
    let point = endobridge::scope::TubeCurve {
        points: vec![at.translation; 3],
        tangents: vec![DVec3::Z; 3],
        normals: vec![DVec3::X; 3],
        tail_points: 3,
        radius_mm: 4.5,
    };
    let f2 = r.render_view(&at, Some(&point), false).unwrap();
    assert_eq!(f2.image, without.image);
}

#[test]
fn redout_by_whole_buffer_2x2_and_cpu() {
    let b = phantom();
    let mut target_bytes = Vec::new();
    for (src, want) in [
        (RedoutSource::WholeBuffer, true),
        (RedoutSource::Centre2x2, true),
        (RedoutSource::Cpu, true),
    ] {
        let Some(mut r) = renderer(
            b,
            RenderOptions {
                redout: src,
                ..opts(128, 128)
            },
        ) else {
            return;
        };
        target_bytes.push(r.bytes.targets);
        // the lens 2 mm from the wall, looking at it
        let (tip, n) = wall_point(b);
        let at = look(tip + n * 2.0, -n);
        let f = r.render(&at, true).unwrap();
        assert_eq!(f.redout, want, "{src:?}");
        // §4.6's red in the processor's field (issue 21: the mask stays, black outside),
        // as the twin draws it
        assert_red_in_the_field(&f.image, 0, &format!("{src:?}"));
        assert_eq!(f.image, red_out_twin(&opts(128, 128)), "{src:?}");
        // the same lens looking along the wall: the 2×2 read misses it, the whole buffer not
        let side = endobridge::scope::frames::any_normal(n);
        let f = r.render(&look(tip + n * 2.0, side), false).unwrap();
        match src {
            RedoutSource::WholeBuffer => assert!(f.redout, "whole buffer sees the wall beside"),
            RedoutSource::Centre2x2 => assert!(!f.redout, "the 2×2 centre misses the wall beside"),
            RedoutSource::Cpu => assert!(!f.redout, "the CPU said no contact"),
        }
    }
    // red-out from the contact model reads no collision pixel: it has no collision target
    // (128×128, one byte a pixel) and no collision read-back
    assert_eq!(target_bytes[0], target_bytes[1]);
    assert!(
        target_bytes[2] + 128 * 128 <= target_bytes[0],
        "{target_bytes:?}"
    );
}

/// A wall point of the oesophagus and its inward normal.
fn wall_point(b: &BakedScene) -> (DVec3, DVec3) {
    let line = &b.meta.centerline;
    let c = line.point_at(120.0);
    let t = line.tangent_at(120.0);
    let side = endobridge::scope::frames::any_normal(t);
    let wall = endobridge::contact::Wall::from_baked(b).unwrap();
    // walk out from the centre line until the wall
    let mut p = c;
    for _ in 0..400 {
        p += side * 0.1;
        if let Some(h) = wall.nearest(p, endobridge::contact::Method::Exact, 100.0)
            && h.distance_mm < 0.05
        {
            return (h.point, h.normal);
        }
    }
    panic!("no wall found");
}

fn look(from: DVec3, dir: DVec3) -> DAffine3 {
    let z = dir.normalize();
    let x = endobridge::scope::frames::any_normal(z);
    DAffine3 {
        matrix3: DMat3::from_cols(x, z.cross(x), z),
        translation: from,
    }
}

#[test]
fn every_effect_off_renders_plain_lit_tissue() {
    let b = baked(Some(vec![]));
    let Some(mut r) = renderer(&b, opts(256, 256)) else {
        return;
    };
    // no effect, no texture: the tissue is the material's colour, lit; no tube, so the frame
    // loop builds no tube curve
    assert!(r.bytes.textures.len() <= 1, "{:?}", r.bytes.textures);
    assert!(!r.draws_tube());
    assert!(renderer(phantom(), opts(64, 64)).unwrap().draws_tube());
    let f = r.render(&pose(&b, 100.0, 0.0, 0.0), true).unwrap();
    assert!(!f.redout, "red-out is off");
    assert_eq!(
        f.collision_pixels, None,
        "no collision target, no read-back"
    );
    check_golden("effects_off", &f.image);
}

#[test]
fn hard_cases_one_pixel_wide_targets_and_the_camera_on_the_wall() {
    let b = phantom();
    let Some(mut r) = renderer(b, opts(1, 1)) else {
        return;
    };
    let f = r.render(&pose(b, 100.0, 0.0, 0.0), false).unwrap();
    assert_eq!(f.image.dimensions(), (1, 1));
    let Some(mut r) = renderer(b, opts(4096, 8)) else {
        return;
    };
    let f = r.render(&pose(b, 100.0, 0.0, 0.0), false).unwrap();
    assert_eq!(f.image.dimensions(), (4096, 8));
    assert!(f.image.pixels().any(|p| p[0] > 0), "something was drawn");
    // the lens exactly on the wall, looking out through it: the wall itself is inside the
    // near plane, so the §4.6 test sees nothing near (a miss the contact report counts);
    // the CPU contact does see it
    let (p, n) = wall_point(b);
    let Some(mut r) = renderer(b, opts(64, 64)) else {
        return;
    };
    let f = r.render(&look(p, -n), false).unwrap();
    assert!(
        !f.redout,
        "the GPU test misses the lens on the wall looking out"
    );
    let Some(mut r) = renderer(
        b,
        RenderOptions {
            redout: RedoutSource::Cpu,
            ..opts(64, 64)
        },
    ) else {
        return;
    };
    assert!(r.render(&look(p, -n), true).unwrap().redout);
    // looking in from the wall: the wall near the lens lies at 90° to the view, outside a
    // 120° field: the §4.6 test misses this one too, which is why force never rests on it
    let Some(mut r) = renderer(b, opts(64, 64)) else {
        return;
    };
    let f = r.render(&look(p, n), false).unwrap();
    assert_eq!(f.collision_pixels, Some(0));
    assert!(
        f.image.pixels().any(|q| q[0] > 0),
        "the lumen ahead is drawn"
    );
    assert!(matches!(
        Renderer::new(b, opts(0, 10)),
        Err(RenderError::Target { .. })
    ));
}

/// The same baked scene with another effect list (the lens effects change nothing baked).
fn with_effects(b: &BakedScene, keep: impl Fn(Effect) -> bool) -> BakedScene {
    let mut c = b.clone();
    c.meta.effects.enabled.retain(|e| keep(*e));
    c
}

#[test]
fn lens_distortion_matches_its_cpu_twin_and_the_field_is_an_octagon() {
    use endobridge::render::twin::{
        distort_source, field_radius, pixel_to_point, point_to_pixel, vignette,
    };
    let b = phantom();
    // (one fixed exposure: metering follows what the lens shows, which the vignette changes)
    let fixed = |e: Effect| e != Effect::AutoExposure;
    let plain = with_effects(b, |e| {
        e != Effect::LensDistortion && e != Effect::Vignette && fixed(e)
    });
    let distorted = with_effects(b, |e| e != Effect::Vignette && fixed(e));
    let (w, h) = (256u32, 192u32);
    let Some(mut ra) = renderer(&plain, opts(w, h)) else {
        return;
    };
    let Some(mut rb) = renderer(&distorted, opts(w, h)) else {
        return;
    };
    let at = pose(b, 100.0, 0.0, 0.0);
    let a = ra.render(&at, false).unwrap().image;
    let d = rb.render(&at, false).unwrap().image;
    check_golden("lens_off", &a);
    check_golden("lens_on", &d);
    let o = RenderOptions::default();
    let bilinear = |img: &image::RgbaImage, x: f32, y: f32| -> [f32; 3] {
        let (x0, y0) = (x.floor().max(0.0) as u32, y.floor().max(0.0) as u32);
        let (x1, y1) = (
            (x0 + 1).min(img.width() - 1),
            (y0 + 1).min(img.height() - 1),
        );
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let p = |x, y, c| img.get_pixel(x, y)[c] as f32;
        [0, 1, 2].map(|c| {
            let top = p(x0, y0, c) * (1.0 - fx) + p(x1, y0, c) * fx;
            let bot = p(x0, y1, c) * (1.0 - fx) + p(x1, y1, c) * fx;
            top * (1.0 - fy) + bot * fy
        })
    };
    let (mut n, mut worst, mut sum) = (0, 0.0f32, 0.0f32);
    for y in (8..h - 8).step_by(13) {
        for x in (8..w - 8).step_by(17) {
            let src = point_to_pixel(
                distort_source(
                    pixel_to_point(x, y, w, h),
                    o.distortion_k,
                    w as f32 / h as f32,
                ),
                w,
                h,
            );
            if src[0] < 1.0 || src[1] < 1.0 || src[0] > (w - 2) as f32 || src[1] > (h - 2) as f32 {
                continue;
            }
            let want = bilinear(&a, src[0], src[1]);
            let got = d.get_pixel(x, y);
            let e = (0..3)
                .map(|c| (got[c] as f32 - want[c]).abs())
                .fold(0.0, f32::max);
            worst = worst.max(e);
            sum += e;
            n += 1;
        }
    }
    assert!(n > 100, "{n} samples");
    assert!(
        sum / n as f32 <= 4.0,
        "the GPU's distortion follows its CPU twin: mean error {}",
        sum / n as f32
    );
    assert!(worst <= 40.0, "worst sampled error {worst}");
    // and distortion moved the picture: the same pixels differ from the undistorted view
    let moved = a
        .pixels()
        .zip(d.pixels())
        .filter(|(p, q)| (0..3).any(|c| (p[c] as i32 - q[c] as i32).abs() > 20))
        .count();
    assert!(moved > (w * h / 10) as usize, "{moved}");
    // the vignette: black corners, the centre untouched, its edge where its twin says
    let vig = with_effects(b, |e| e != Effect::LensDistortion && fixed(e));
    let Some(mut rv) = renderer(&vig, opts(w, h)) else {
        return;
    };
    let v = rv.render(&at, false).unwrap().image;
    assert_eq!(&v.get_pixel(0, 0).0[..3], &[0, 0, 0]);
    assert_eq!(v.get_pixel(w / 2, h / 2), a.get_pixel(w / 2, h / 2));
    // (across the middle, down it, and along a diagonal through the octagon's cut corner)
    assert!(o.octagon, "the default field is the processor's octagon");
    let across = (0..w).step_by(7).map(|x| (x, h / 2));
    let down = (0..h).step_by(5).map(|y| (w / 2, y));
    let diagonal = (0..h).step_by(3).map(|y| (y * w / h, y));
    let mut cut = 0;
    for (x, y) in across.chain(down).chain(diagonal) {
        let p = pixel_to_point(x, y, w, h);
        let f = vignette(field_radius(p, true), o.vignette_radius, o.vignette_edge);
        // a corner the octagon cuts off, which a circle of 1.2 half-heights (about the
        // octagon's width) keeps
        cut += (f == 0.0 && vignette(field_radius(p, false), 1.2, o.vignette_edge) == 1.0) as usize;
        for c in 0..3 {
            let want = a.get_pixel(x, y)[c] as f32 * f;
            // the GPU multiplies in linear light, the twin here in sRGB bytes: equal at 0 and 1
            if f == 0.0 || f == 1.0 {
                assert!(
                    (v.get_pixel(x, y)[c] as f32 - want).abs() <= 1.0,
                    "x {x}: {} vs {want}",
                    v.get_pixel(x, y)[c]
                );
            }
        }
    }
    assert!(cut > 0, "no sample in a cut corner");
}

#[test]
fn replay_renders_a_session_to_frames_and_a_contact_sheet_without_changing_its_contacts() {
    if renderer(phantom(), opts(8, 8)).is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/wall_push.bin");
    let run = |extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .arg("replay")
            .arg(&fixture)
            .args(extra)
            .output()
            .unwrap();
        // (what it says of the scene is on stderr)
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(o.status.success(), "{text}");
        text
    };
    let frames = dir.path().join("frames");
    let with = run(&[
        "--frames",
        frames.to_str().unwrap(),
        "--frame-every-ms",
        "500",
        "--width",
        "64",
        "--height",
        "48",
    ]);
    let without = run(&[]);
    let digest = |t: &str| {
        t.lines()
            .find(|l| l.contains("contact digest"))
            .unwrap()
            .to_string()
    };
    assert_eq!(
        digest(&with),
        digest(&without),
        "rendering changes no contact"
    );
    // only the replay that draws waits for the visible sets
    let sets = "without the visible sets: nothing is drawn";
    assert!(
        without.contains(sets) && !with.contains(sets),
        "{without}\n{with}"
    );
    let pngs: Vec<_> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    // 2.5 s at one frame per 0.5 s: frames at 0, 0.5, 1, 1.5, 2 s (and 2.5 when the last sample lands on it)
    let n = pngs.iter().filter(|p| p.starts_with("frame_")).count();
    assert!((5..=6).contains(&n), "{pngs:?}");
    assert!(pngs.iter().any(|p| p == "contact_sheet.png"));
    let sheet = image::open(frames.join("contact_sheet.png")).unwrap();
    assert!(sheet.width() > 200 && sheet.height() > 100);
}

#[test]
fn gloss_highlights_and_mucous_patches_are_where_their_effects_put_them() {
    // the shading alone (the processor's sharpening would brighten a pixel beside a darkened one)
    let plain = without_processor(phantom());
    let b = &plain;
    let z = b.meta.stats.zline_position_mm.unwrap();
    // near the wall in the stomach, bent toward it: the gloss map's white spots catch the light
    let at = pose(b, z + 60.0, 80.0, 0.0);
    let Some(mut on) = renderer(b, opts(256, 256)) else {
        return;
    };
    let Some(mut off) = renderer(&with_effects(b, |e| e != Effect::Gloss), opts(256, 256)) else {
        return;
    };
    let (g1, g0) = (
        on.render(&at, false).unwrap().image,
        off.render(&at, false).unwrap().image,
    );
    check_golden("gloss", &g1);
    // the mask takes specular light away where the map is black (without it the whole wall
    // shines), and where it is white its droplets glint (issue 21: a droplet is a dome, some of
    // it faces the lamp): brighter only in a few pixels, and those are highlights
    let (mut darker, mut brighter, mut glints) = (0, 0, 0);
    for (p, q) in g1.pixels().zip(g0.pixels()) {
        if (0..3).any(|c| p[c] as i32 > q[c] as i32 + 8) {
            brighter += 1;
            glints += (p[1] > 150 && p[2] > 120) as usize;
        }
        darker += (0..3).any(|c| (q[c] as i32 - p[c] as i32) > 8) as usize;
    }
    assert!(
        brighter < darker / 4,
        "{brighter} pixels brighter, {darker} darker"
    );
    // (a glint's soft rim is brighter too, not white: the droplets are small, 1.5 to 5 texels
    // in radius, so their rims are much of them, and the tone curve keeps a rim's colour)
    assert!(
        3 * glints >= brighter,
        "{glints} of the {brighter} brighter pixels are glints"
    );
    assert!(
        darker > 500,
        "{darker} pixels lost their highlight to the mask"
    );
    let kept = g1
        .pixels()
        .zip(g0.pixels())
        .filter(|(p, q)| p[0] > 60 && (0..3).all(|c| (p[c] as i32 - q[c] as i32).abs() <= 2))
        .count();
    assert!(
        kept > 20,
        "{kept} highlight pixels kept where the map is white"
    );
    // mucous: the same view down the stomach with and without it differs only where patches are
    let at = pose(b, z + 5.0, 0.0, 0.0);
    let Some(mut off) = renderer(&with_effects(b, |e| e != Effect::Mucous), opts(256, 256)) else {
        return;
    };
    let (m1, m0) = (
        on.render(&at, false).unwrap().image,
        off.render(&at, false).unwrap().image,
    );
    check_golden("mucous", &m1);
    let changed = m1
        .pixels()
        .zip(m0.pixels())
        .filter(|(p, q)| (0..3).any(|c| (p[c] as i32 - q[c] as i32).abs() > 12))
        .count();
    let n = (256 * 256) as usize;
    assert!(
        changed > n / 200 && changed < n / 2,
        "mucous changes some of the view, not all: {changed}"
    );
}

/// A texture of the scene sampled as the GPU samples level 0: bilinear, repeating, texel
/// centres at (i + ½)/size; RGBA 0 to 1 (a linear format: no sRGB decoding).
fn sample_bilinear(t: &endobridge::scene::textures::Texture, uv: [f32; 2]) -> [f32; 4] {
    let (w, h) = (t.width as i64, t.height as i64);
    let (x, y) = (uv[0] * w as f32 - 0.5, uv[1] * h as f32 - 0.5);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let texel = |i: i64, j: i64| {
        let k = ((j.rem_euclid(h) * w + i.rem_euclid(w)) * 4) as usize;
        std::array::from_fn::<f32, 4, _>(|c| t.rgba[k + c] as f32 / 255.0)
    };
    let (i, j) = (x0 as i64, y0 as i64);
    let (a, b, c, d) = (
        texel(i, j),
        texel(i + 1, j),
        texel(i, j + 1),
        texel(i + 1, j + 1),
    );
    std::array::from_fn(|k| {
        (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
    })
}

#[test]
fn shader_maths_match_their_cpu_twins_at_sampled_pixels() {
    use endobridge::contact::Wall;
    use endobridge::render::twin;
    use endobridge::scene::zline::zline_weight;
    use parry3d::query::{Ray, RayCast};
    // no lens (the post pass would move the pixels): lapped blending and the Z-line on; and
    // the normal and gloss maps on (their views sample the own patch's texture only)
    let scenes = [
        baked(Some(vec![Effect::LappedBlending, Effect::Zline])),
        baked(Some(vec![Effect::NormalMap, Effect::Gloss])),
    ];
    let walls = scenes.each_ref().map(|b| Wall::from_baked(b).unwrap());
    let z = scenes[0].meta.stats.zline_position_mm.unwrap();
    let blend_mm = scenes[0].meta.zline.blend_mm as f32;
    let normal_map = scenes[1].texture("normal_map").unwrap();
    let gloss_map = scenes[1]
        .texture(&format!("gloss_{}", scenes[1].meta.material.gloss_map))
        .unwrap();
    // (name, view, insertion, up/down, scene, size and pixel step, farthest wall compared): the
    // maps' views are drawn large and compared near the lens, where the GPU samples the
    // textures' full-size level as the twin does
    let cases = [
        (
            "blend factor",
            DebugView::Blend,
            100.0,
            0.0,
            0,
            (96, 3),
            240.0,
        ),
        (
            "Z-line weight",
            DebugView::ZlineWeight,
            z - 8.0,
            0.0,
            0,
            (96, 3),
            240.0,
        ),
        // bent towards the wall, so the view spans the near clamp to the far lumen
        (
            "falloff",
            DebugView::Falloff,
            100.0,
            35.0,
            0,
            (96, 3),
            240.0,
        ),
        (
            "lighting",
            DebugView::Lighting,
            100.0,
            35.0,
            0,
            (96, 3),
            240.0,
        ),
        (
            "bumped normal",
            DebugView::BumpedNormal,
            100.0,
            35.0,
            1,
            (640, 13),
            9.0,
        ),
        (
            "gloss map",
            DebugView::Gloss,
            100.0,
            35.0,
            1,
            (640, 13),
            9.0,
        ),
    ];
    for (name, view, insertion, ud, k, (size, step), reach) in cases {
        let (b, wall) = (&scenes[k], &walls[k]);
        let (w, h) = (size as u32, size as u32);
        // (a gain other than 1: the lighting view passes through the exposure)
        let o = RenderOptions {
            exposure_gain: 2.5,
            ..opts(w, h)
        };
        let Some(mut r) = renderer(
            b,
            RenderOptions {
                debug_view: view,
                ..o
            },
        ) else {
            return;
        };
        let at = pose(b, insertion, ud, 0.0);
        let f = r.render(&at, false).unwrap();
        let clip = r.clip_from_world(&at);
        let inv = clip.inverse();
        let cam = at.translation;
        let (mut compared, mut agree, mut lo, mut hi) = (0, 0, f32::MAX, f32::MIN);
        let mut worst = (0i32, 0, 0);
        for y in (1..h).step_by(step) {
            for x in (1..w).step_by(step) {
                // the ray through the pixel's centre, unprojected with the GPU's own matrix
                let ndc = |z: f64| {
                    let p = inv
                        * glam::DVec4::new(
                            (x as f64 + 0.5) / w as f64 * 2.0 - 1.0,
                            1.0 - (y as f64 + 0.5) / h as f64 * 2.0,
                            z,
                            1.0,
                        );
                    p.truncate() / p.w + r.origin()
                };
                // (reversed depth: 1 at the near plane, 0 at infinity)
                let dir = (ndc(0.5) - ndc(1.0)).normalize();
                let ray = Ray::new((cam - wall.origin()).as_vec3(), dir.as_vec3());
                let Some(toi) = wall.mesh().cast_local_ray(&ray, reach as f32, false) else {
                    continue;
                };
                let p = cam + dir * toi as f64;
                // the triangle hit (the ray's feature id is the triangle's own face, not its
                // index in the mesh): the nearest one to the hit point
                let Some(on) = wall.nearest(p, endobridge::contact::Method::Exact, 1.0) else {
                    continue;
                };
                let tri = b.triangles[on.triangle as usize];
                let v = tri.map(|i| &b.vertices[i as usize]);
                let q = v.map(|v| glam::Vec3::from(v.position).as_dvec3());
                // barycentric coordinates of the hit (perspective-correct interpolation)
                let (e0, e1, ep) = (q[1] - q[0], q[2] - q[0], p - q[0]);
                let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
                let (d20, d21) = (ep.dot(e0), ep.dot(e1));
                let den = d00 * d11 - d01 * d01;
                let bv = (d11 * d20 - d01 * d21) / den;
                let bw = (d00 * d21 - d01 * d20) / den;
                let bary = [1.0 - bv - bw, bv, bw];
                let lerp = |f: &dyn Fn(&endobridge::scene::BakedVertex) -> f32| {
                    (0..3).map(|k| bary[k] * f(v[k]) as f64).sum::<f64>() as f32
                };
                let lerp3 = |f: &dyn Fn(&endobridge::scene::BakedVertex) -> [f32; 3]| {
                    glam::Vec3::from_array(std::array::from_fn(|k| lerp(&|v| f(v)[k])))
                };
                let uv0 = [lerp(&|v| v.uv0[0]), lerp(&|v| v.uv0[1])];
                let want = match view {
                    DebugView::Blend => lerp(&|v| v.blend),
                    DebugView::ZlineWeight => zline_weight(lerp(&|v| v.zline_mm), blend_mm),
                    DebugView::Lighting => {
                        let m = &b.meta.material;
                        let n = lerp3(&|v| v.normal).normalize().as_dvec3();
                        let c = n.dot(-dir).max(0.0) as f32;
                        let atten =
                            o.light_intensity * twin::falloff(toi, o.light_near_mm, o.light_ref_mm);
                        let spec =
                            twin::wet_specular(c, c, 1.0, m.shininess, m.sheen, m.sheen_shininess);
                        let radiance =
                            m.ambient[0] + atten * (m.diffuse[0] * c + m.specular[0] * spec);
                        twin::expose(radiance, o.exposure_gain)
                    }
                    DebugView::BumpedNormal => {
                        // §4.9 3(c)iii: T re-orthogonalised against N, B = N × T × handedness
                        let n = lerp3(&|v| v.normal).normalize();
                        let t4 = lerp3(&|v| [v.tangent[0], v.tangent[1], v.tangent[2]]);
                        let t = (t4 - n * n.dot(t4)).normalize();
                        let handed = v[0].tangent[3];
                        let bt = n.cross(t) * handed;
                        let m = sample_bilinear(&normal_map, uv0).map(|c| c * 2.0 - 1.0);
                        let bumped = (t * m[0] + bt * m[1] + n * m[2]).normalize();
                        bumped.dot(-dir.as_vec3()).max(0.0)
                    }
                    DebugView::Gloss => sample_bilinear(&gloss_map, uv0)[0],
                    _ => {
                        twin::falloff(toi, o.light_near_mm, o.light_ref_mm)
                            / twin::falloff(o.light_near_mm, o.light_near_mm, o.light_ref_mm)
                    }
                };
                let got = f.image.get_pixel(x, y)[0];
                let off = got as i32 - twin::srgb_byte(want as f64) as i32;
                compared += 1;
                agree += (off.abs() <= 3) as u32;
                if off.abs() > worst.0.abs() {
                    worst = (off, x, y);
                }
                lo = lo.min(want);
                hi = hi.max(want);
            }
        }
        eprintln!(
            "{name}: {agree}/{compared} sampled pixels within 3 sRGB steps of the CPU twin, \
             twin values {lo:.3}..{hi:.3}, worst {worst:?}"
        );
        assert!(compared > 500, "{name}: {compared} pixels hit the wall");
        // a pixel whose centre sits on a triangle edge may take the neighbour's values (the
        // blend factor jumps across patch borders): a few are allowed to differ
        assert!(
            agree as f64 >= 0.97 * compared as f64,
            "{name}: only {agree} of {compared} pixels agree with the CPU twin"
        );
        // and the views are not trivial: each spans a real range of its value
        assert!(hi - lo > 0.3, "{name}: twin values only {lo}..{hi}");
    }
}

#[test]
fn the_two_pass_layout_draws_the_same_frame_from_fewer_vertex_bytes() {
    use endobridge::render::VertexLayout;
    let b = phantom();
    let border = b.triangle_ring.iter().filter(|r| **r > 0).count();
    assert!(
        border > 0 && border < b.triangles.len(),
        "{border} border triangles"
    );
    let Some(mut one) = renderer(
        b,
        RenderOptions {
            layout: VertexLayout::OnePass,
            ..opts(256, 256)
        },
    ) else {
        return;
    };
    let Some(mut two) = renderer(
        b,
        RenderOptions {
            layout: VertexLayout::TwoPass,
            ..opts(256, 256)
        },
    ) else {
        return;
    };
    // §5.1: the interior's vertices lose the second UV set and the blend factor
    assert!(
        two.bytes.vertices < one.bytes.vertices,
        "two-pass {} B vs one-pass {} B",
        two.bytes.vertices,
        one.bytes.vertices
    );
    assert_eq!(one.index_count, two.index_count);
    for (insertion, ud) in [(100.0, 0.0), (250.0, 20.0), (380.0, 210.0)] {
        let at = pose(b, insertion, ud, 0.0);
        let a = one.render(&at, false).unwrap();
        let c = two.render(&at, false).unwrap();
        // the same shading: only where two triangles tie in depth may the other win
        let off = a
            .image
            .pixels()
            .zip(c.image.pixels())
            .filter(|(p, q)| (0..3).any(|k| (p[k] as i32 - q[k] as i32).abs() > 2))
            .count();
        assert!(
            off * 1000 < 256 * 256,
            "at {insertion} mm, {ud}°: {off} pixels differ between the layouts"
        );
    }
}

#[test]
fn drawing_onto_a_surface_format_gives_the_headless_frame_and_the_red_of_redout() {
    let b = phantom();
    let mut o = opts(200, 160);
    o.redout = RedoutSource::Cpu;
    let Some(mut r) = renderer(b, o) else {
        return;
    };
    // what a window's surface usually is: BGRA, sRGB
    let format = wgpu::TextureFormat::Bgra8UnormSrgb;
    let blit = r.blit_to(format);
    let target = r.surface_stand_in(200, 160, format);
    let (at, tube) = view(b, 120.0, 0.0, 0.0);
    let headless = r.render_view(&at, Some(&tube), false).unwrap().image;
    let (red, ms) = r.draw_to(&target, &blit, &at, Some(&tube), false).unwrap();
    assert!(!red && ms > 0.0);
    let shown = r.read_texture(&target).unwrap();
    let worst = shown
        .pixels()
        .zip(headless.pixels())
        .map(|(p, q)| {
            (0..3)
                .map(|k| (p[k] as i32 - q[k] as i32).abs())
                .max()
                .unwrap()
        })
        .max()
        .unwrap();
    assert!(worst <= 2, "the blit changed a pixel by {worst}");
    // a renderer at half the target's size (a window's render_scale 0.5): the blit scales up
    let Some(mut half) = renderer(b, opts(100, 80)) else {
        return;
    };
    let small = half.render_view(&at, Some(&tube), false).unwrap().image;
    let half_blit = half.blit_to(format);
    let big = half.surface_stand_in(200, 160, format);
    half.draw_to(&big, &half_blit, &at, Some(&tube), false)
        .unwrap();
    let up = half.read_texture(&big).unwrap();
    let down = image::imageops::resize(&up, 100, 80, image::imageops::FilterType::Triangle);
    let mean = mean_difference(&down, &small);
    assert!(
        mean < 6.0,
        "scaled up and down again, mean difference {mean:.2}"
    );
    let (red, _) = r.draw_to(&target, &blit, &at, Some(&tube), true).unwrap();
    assert!(red, "CPU contact: red-out");
    let shown = r.read_texture(&target).unwrap();
    // the window's red-out is the lens pass's (with the sensor's noise on it), the headless
    // frame's the twin's
    assert_red_in_the_field(&shown, 8, "the window's red-out");
    let twin = red_out_twin(&opts(200, 160));
    let mean = mean_difference(&shown, &twin);
    assert!(
        mean < 2.0,
        "the window's red-out against the twin: mean difference {mean:.2}"
    );
}

#[test]
fn level_of_detail_draws_fewer_triangles_and_opens_no_crack() {
    let b = phantom();
    let Some(mut full) = renderer(b, opts(256, 256)) else {
        return;
    };
    // nearly every chunk coarse (beyond 5 mm), simplified within 1 mm (the 20k test phantom's
    // triangles are large: within the default 0.25 mm few collapse)
    let Some(mut lod) = renderer(
        b,
        RenderOptions {
            lod_beyond_mm: Some(5.0),
            lod_error_mm: 1.0,
            ..opts(256, 256)
        },
    ) else {
        return;
    };
    for (insertion, ud) in [(100.0, 0.0), (300.0, 60.0)] {
        let at = pose(b, insertion, ud, 0.0);
        let a = full.render(&at, false).unwrap().image;
        let c = lod.render(&at, false).unwrap().image;
        assert!(
            lod.last_drawn_triangles < full.last_drawn_triangles,
            "{} against {}",
            lod.last_drawn_triangles,
            full.last_drawn_triangles
        );
        // (few on the 20k phantom: its chunks are small and the patch seams, split vertices,
        // are borders that stay; the bench measures the 100k and 1M ones)
        // a crack would show the black clear colour through the wall (black give or take the
        // sensor noise's few levels: the dark far lumen, a few levels darker where the copy is
        // simplified, is no crack)
        let sum = |p: &image::Rgba<u8>| p[0] as u32 + p[1] as u32 + p[2] as u32;
        let cracks = a
            .pixels()
            .zip(c.pixels())
            .filter(|(p, q)| sum(p) > 30 && sum(q) <= 12)
            .count();
        let off = a
            .pixels()
            .zip(c.pixels())
            .filter(|(p, q)| (0..3).any(|k| (p[k] as i32 - q[k] as i32).abs() > 24))
            .count();
        assert!(
            cracks <= 3,
            "at {insertion} mm: {cracks} pixels see through the wall"
        );
        assert!(
            off * 100 < 256 * 256,
            "at {insertion} mm: {off} pixels changed"
        );
    }
}

/// Issue 12 §2: the depth pre-pass (tried: on lavapipe it does not win) and the parts split
/// by tissue and film change no pixel.
#[test]
fn the_depth_pre_pass_and_the_parts_by_tissue_and_film_draw_the_same_frame() {
    let b = phantom();
    let make = |depth_prepass, tissue_parts| {
        renderer(
            b,
            RenderOptions {
                depth_prepass,
                tissue_parts,
                ..opts(192, 160)
            },
        )
    };
    let Some(mut plain) = make(false, false) else {
        return;
    };
    let mut split = make(false, true).unwrap();
    let mut prepass = make(true, true).unwrap();
    for (insertion, ud) in [(120.0, 0.0), (280.0, 40.0), (420.0, 120.0), (520.0, 190.0)] {
        let (at, tube) = view(b, insertion, ud, 0.0);
        let a = plain.render_view(&at, Some(&tube), false).unwrap().image;
        let c = split.render_view(&at, Some(&tube), false).unwrap().image;
        let d = prepass.render_view(&at, Some(&tube), false).unwrap().image;
        let differ =
            |x: &image::RgbaImage| x.pixels().zip(a.pixels()).filter(|(p, q)| p != q).count();
        assert_eq!(differ(&c), 0, "parts by tissue and film at {insertion} mm");
        assert_eq!(differ(&d), 0, "depth pre-pass at {insertion} mm");
    }
}

/// Issue 12 §1: the bake's potentially visible sets lose nothing. On a sweep of poses along
/// the whole insertion, every 11 mm (so between the 30 mm cells' samples), straight, bent up,
/// retroflexed, bent left and bent both ways with a roll, a frame drawn with only the chunks
/// of the camera's cell equals, pixel for pixel, the frame drawn with every chunk in the
/// frustum, and far fewer triangles are drawn.
#[test]
fn the_visible_sets_lose_no_pixel_on_a_sweep_of_poses() {
    let plain = without_processor(phantom());
    let b = &plain;
    let vis = b.visibility.as_ref().expect("the phantom has sets");
    assert!(vis.cells() >= 20, "{} cells", vis.cells());
    // the field the sets were measured for (issue 12: a round vignette of 0.85 half-heights);
    // issue 21 widened the field (to the frame's height, then to the processor's octagon,
    // 1.0 half-heights across), and at 740 mm, past the centre line's end, 260 pixels at the
    // round field's rim then differed by up to 14 levels (noted in the README)
    let field = |o: RenderOptions| RenderOptions {
        vignette_radius: 0.85,
        vignette_edge: 0.06,
        octagon: false,
        ..o
    };
    let Some(mut all) = renderer(
        b,
        field(RenderOptions {
            visibility: false,
            ..opts(320, 256)
        }),
    ) else {
        return;
    };
    let mut sets = renderer(b, field(opts(320, 256))).unwrap();
    let mut scope = Endoscope::new(
        ScopeProfile::default(),
        &b.meta.centerline,
        b.meta.stats.zline_position_mm,
    );
    let (mut drawn_all, mut drawn_sets, mut poses, mut in_cell) = (0u64, 0u64, 0, 0);
    let mut ins = 3.0;
    while ins < b.meta.centerline.length_mm() + 20.0 {
        for (ud, lr, roll) in [
            (0.0, 0.0, 0.0),
            (70.0, 0.0, 0.0),
            (190.0, 0.0, 30.0),
            (0.0, -100.0, 0.0),
            (120.0, 60.0, -80.0),
        ] {
            let p = scope.pose(&ScopeInput {
                insertion_mm: ins,
                bend_ud_rad: f64::to_radians(ud),
                bend_lr_rad: f64::to_radians(lr),
                roll_rad: f64::to_radians(roll),
                ..Default::default()
            });
            let tube = scope.tube(&p, 2.0);
            let a = all
                .render_view(&p.world_from_tip, Some(&tube), false)
                .unwrap();
            let c = sets
                .render_view(&p.world_from_tip, Some(&tube), false)
                .unwrap();
            let differ = a
                .image
                .pixels()
                .zip(c.image.pixels())
                .filter(|(x, y)| x != y)
                .count();
            if differ > 0 {
                let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/golden-diff");
                std::fs::create_dir_all(&out).unwrap();
                a.image.save(out.join("visibility-all.png")).unwrap();
                c.image.save(out.join("visibility-sets.png")).unwrap();
            }
            assert_eq!(
                differ, 0,
                "at {ins} mm, up {ud}°, left {lr}°, roll {roll}°: {differ} pixels lost"
            );
            assert!(sets.last_drawn_triangles <= all.last_drawn_triangles);
            drawn_all += all.last_drawn_triangles;
            drawn_sets += sets.last_drawn_triangles;
            in_cell += sets.last_cell.is_some() as usize;
            poses += 1;
        }
        ins += 11.0;
    }
    // nearly every pose is inside some cell's reach, and the sets draw less (on this 20k
    // phantom, whose 256-triangle chunks are coarse, about a fifth less; on the 100k one
    // about 40% less: benches/frame_steps.rs)
    assert!(in_cell * 10 >= poses * 9, "{in_cell} of {poses} in a cell");
    assert!(
        drawn_sets * 10 < drawn_all * 9,
        "{drawn_sets} against {drawn_all} triangles"
    );
    // a camera beyond every cell's reach draws every chunk in its frustum
    let far = DAffine3::from_translation(b.meta.centerline.points[0] + DVec3::splat(1e4));
    sets.render(&far, false).unwrap();
    all.render(&far, false).unwrap();
    assert_eq!(sets.last_cell, None);
    assert_eq!(sets.last_drawn_triangles, all.last_drawn_triangles);
}

// ---- issue 11: a credible picture on any mesh -------------------------------------------

fn luminance(p: &image::Rgba<u8>) -> f64 {
    use endobridge::render::twin;
    twin::luminance([0, 1, 2].map(|k| twin::srgb_to_linear(p[k] as f64 / 255.0)))
}

/// The pixels at centred radius (in half-heights) within [r0, r1).
fn ring(img: &image::RgbaImage, r0: f64, r1: f64) -> Vec<image::Rgba<u8>> {
    let (w, h) = img.dimensions();
    img.enumerate_pixels()
        .filter(|(x, y, _)| {
            let px = (*x as f64 + 0.5 - w as f64 / 2.0) / (h as f64 / 2.0);
            let py = (*y as f64 + 0.5 - h as f64 / 2.0) / (h as f64 / 2.0);
            let r = (px * px + py * py).sqrt();
            r >= r0 && r < r1
        })
        .map(|(_, _, p)| *p)
        .collect()
}

/// What a person would say of a picture, in numbers (inside the lens's circle).
#[derive(Debug)]
struct Look {
    /// Mean red over mean green (tissue is red; plaster is about 1.1).
    red_over_green: f64,
    /// Share of pixels exactly black.
    black: f64,
    /// Share of pixels blown out to white (every channel above 250).
    blown: f64,
    /// Share of pixels that are highlights (bright and nearly colourless).
    highlight: f64,
}

fn judge(img: &image::RgbaImage) -> Look {
    let px = ring(img, 0.0, 0.78);
    let n = px.len().max(1) as f64;
    let mean = |k: usize| px.iter().map(|p| p[k] as f64).sum::<f64>() / n;
    let share =
        |f: &dyn Fn(&image::Rgba<u8>) -> bool| px.iter().filter(|p| f(p)).count() as f64 / n;
    Look {
        red_over_green: mean(0) / mean(1).max(1e-9),
        black: share(&|p| p[0] == 0 && p[1] == 0 && p[2] == 0),
        blown: share(&|p| p[0] > 250 && p[1] > 250 && p[2] > 250),
        highlight: share(&|p| p[1] > 215 && p[2] > 200 && p[0] as i32 - p[2] as i32 <= 40),
    }
}

fn render_at(
    r: &mut Renderer,
    b: &BakedScene,
    insertion: f64,
    ud: f64,
) -> endobridge::render::Frame {
    let (at, tube) = view(b, insertion, ud, 0.0);
    r.render_view(&at, Some(&tube), false).unwrap()
}

/// The shared BodyParts3D stomach baked with the built-in scene's parameters and `extra`
/// effects, or None (with a note) where the shared data is not beside the repository.
/// Baked once for this test binary, plain and with folds (several tests look at both, and
/// each bake of the folded stomach takes a while in the tests' build).
fn shared_stomach_with(extra: &[Effect]) -> Option<&'static BakedScene> {
    static PLAIN: OnceLock<Option<BakedScene>> = OnceLock::new();
    static FOLDED: OnceLock<Option<BakedScene>> = OnceLock::new();
    let once = match extra {
        [] => &PLAIN,
        [Effect::Rugae] => &FOLDED,
        _ => panic!("the shared stomach is baked plain or with rugae, not {extra:?}"),
    };
    once.get_or_init(|| {
        let mut s = shared_stomach_scene()?;
        s.file.effects.enabled.extend_from_slice(extra);
        Some(scene::bake(&s, &scene::Silent).unwrap())
    })
    .as_ref()
}

/// The shared BodyParts3D stomach's scene as the built-in parameters make it (a bare mesh),
/// or None (with a note) where the shared data is not beside the repository.
fn shared_stomach_scene() -> Option<Scene> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/bodyparts3d/FMA7148_Stomach.obj");
    if !p.exists() {
        eprintln!(
            "{}: not here, the real-mesh half of the test is skipped",
            p.display()
        );
        return None;
    }
    Some(Scene::from_source(&p.to_string_lossy(), None, Path::new(".")).unwrap())
}

fn shared_stomach() -> Option<&'static BakedScene> {
    shared_stomach_with(&[])
}

#[test]
fn a_bare_mesh_and_a_scene_without_the_zline_are_stomach_tissue_not_plaster() {
    // the phantom without its Z-line: the scene's own tissue (stomach) everywhere
    let mut effects = Effect::ALL.to_vec();
    effects.retain(|e| *e != Effect::Zline);
    let b = baked(Some(effects));
    let Some(mut r) = renderer(&b, opts(256, 256)) else {
        return;
    };
    let l = judge(&render_at(&mut r, &b, 110.0, 0.0).image);
    assert!(l.red_over_green > 1.5, "phantom without the Z-line: {l:?}");
    if let Some(s) = shared_stomach() {
        assert!(s.meta.stats.textures.iter().any(|t| t == "tissue_stomach"));
        let mut r = renderer(s, opts(256, 256)).unwrap();
        let l = judge(&render_at(&mut r, s, 110.0, 0.0).image);
        assert!(l.red_over_green > 1.5, "shared stomach at 110 mm: {l:?}");
    }
}

#[test]
fn nothing_visible_is_cut_no_exact_black_where_the_wall_is() {
    // the far stomach, where a 250 mm draw distance cut visible wall (0.4 to 0.7 % black);
    // without the video processor, whose grain and sharpening may take a pixel of the far
    // lumen, now near black, to exact black
    let b = &without_processor(phantom());
    let Some(mut r) = renderer(b, opts(320, 256)) else {
        return;
    };
    for insertion in [230.0, 245.0, 260.0] {
        let l = judge(&render_at(&mut r, b, insertion, 0.0).image);
        assert_eq!(l.black, 0.0, "at {insertion} mm: {l:?}");
    }
}

#[test]
fn the_far_lumen_is_dark_and_the_near_wall_is_not_blown_out() {
    // depth from the light at the tip: looking down the oesophagus, the far lumen (the
    // centre) under half the near wall's luminance (the rim of the view); the exposure
    // keeps the near wall from burning out
    let b = phantom();
    let Some(mut r) = renderer(b, opts(320, 256)) else {
        return;
    };
    for insertion in [60.0, 100.0, 150.0] {
        let img = render_at(&mut r, b, insertion, 0.0).image;
        let mean = |v: Vec<image::Rgba<u8>>| v.iter().map(luminance).sum::<f64>() / v.len() as f64;
        let (far, near) = (mean(ring(&img, 0.0, 0.08)), mean(ring(&img, 0.6, 0.75)));
        assert!(
            far / near < 0.5,
            "at {insertion} mm: far {far:.3} near {near:.3}"
        );
        let l = judge(&img);
        assert!(l.blown < 0.03, "at {insertion} mm: {l:?}");
    }
    if let Some(s) = shared_stomach() {
        let mut r = renderer(s, opts(320, 256)).unwrap();
        for f in [0.3, 0.55, 0.8] {
            let l = judge(&render_at(&mut r, s, f * s.meta.centerline.length_mm(), 0.0).image);
            assert!(
                l.blown < 0.03 && l.black == 0.0,
                "shared stomach at {f} of its line: {l:?}"
            );
        }
    }
}

#[test]
fn wet_mucosa_shows_a_sheen_of_a_few_percent_not_salt() {
    // a stomach view with the wall facing the lens: highlights cover some tenths of a percent
    // to a few percent of the lens (real stomach frames: up to 1.3 % of the field, issue 21;
    // not a sprinkle of single pixels, nor a near wall washed out to white), and with gloss and
    // sheen off, none
    let b = full_phantom();
    let Some(mut r) = renderer(b, opts(320, 256)) else {
        return;
    };
    // the stomach views, the one where the wall faces the lens most
    let (at, l) = [
        (420.0, 120.0),
        (300.0, 0.0),
        (380.0, 0.0),
        (350.0, 90.0),
        (400.0, 150.0),
    ]
    .into_iter()
    .map(|(i, ud)| ((i, ud), judge(&render_at(&mut r, b, i, ud).image)))
    .max_by(|a, b| a.1.highlight.total_cmp(&b.1.highlight))
    .unwrap();
    assert!(
        l.highlight > 0.003 && l.highlight < 0.05,
        "stomach at {at:?}: {:.2} % highlights",
        l.highlight * 100.0
    );
    let mut dry = b.clone();
    dry.meta.material.sheen = 0.0;
    dry.meta.material.specular = [0.0; 3];
    let mut r = renderer(&dry, opts(320, 256)).unwrap();
    let d = judge(&render_at(&mut r, &dry, at.0, at.1).image);
    assert!(
        d.highlight < l.highlight / 3.0,
        "dry {d:?} against wet {l:?}"
    );
}

#[test]
fn a_lens_through_the_wall_is_redout_for_every_source() {
    // pushed through the oesophagus's wall, the lens sees no wall at all, or its outer side
    let b = phantom();
    for source in [
        RedoutSource::WholeBuffer,
        RedoutSource::Centre2x2,
        RedoutSource::Cpu,
    ] {
        let Some(mut r) = renderer(
            b,
            RenderOptions {
                redout: source,
                ..opts(128, 128)
            },
        ) else {
            return;
        };
        let (at, tube) = view(b, 120.0, 60.0, 0.0);
        let wall = endobridge::contact::Wall::from_baked(b).unwrap();
        let outside = wall
            .nearest(at.translation, endobridge::contact::Method::Exact, f64::MAX)
            .unwrap()
            .distance_mm
            < 0.0;
        assert!(outside, "the pose must put the lens through the wall");
        let f = r.render_view(&at, Some(&tube), outside).unwrap();
        assert!(
            f.redout,
            "{source:?}: no red-out with the lens through the wall"
        );
        // and inside the lumen, at the centre of the oesophagus, none
        let f = render_at(&mut r, b, 100.0, 0.0);
        assert!(!f.redout, "{source:?}: red-out in the open lumen");
    }
}

#[test]
fn mucous_has_soft_edges_and_the_tube_is_black() {
    // mucous: no straight, hard, high-contrast border; a soft edge means few neighbouring
    // pixels differ by much (the wet highlights are crisp by design, issue 21: a pair with a
    // clipped highlight in it is no mucous edge; the processor's grain is left off)
    let plain = without_processor(phantom());
    let b = &plain;
    let Some(mut r) = renderer(b, opts(320, 256)) else {
        return;
    };
    let lit = |p: &image::Rgba<u8>| p[0] > 235 && p[1] > 215 && p[2] > 200;
    for (insertion, ud) in [(300.0, 0.0), (380.0, 0.0), (420.0, 120.0)] {
        let img = render_at(&mut r, b, insertion, ud).image;
        let (w, h) = img.dimensions();
        let (mut hard, mut n) = (0, 0);
        for y in h / 8..h * 7 / 8 {
            for x in w / 4..w * 3 / 4 {
                let (p, q, s) = (
                    img.get_pixel(x, y),
                    img.get_pixel(x + 1, y),
                    img.get_pixel(x, y + 1),
                );
                if lit(p) || lit(q) || lit(s) {
                    continue;
                }
                let a = luminance(p);
                let c = luminance(q).max(luminance(s));
                n += 1;
                hard += ((a - c).abs() > 0.25) as u32;
            }
        }
        assert!(
            (hard as f64) < n as f64 * 0.002,
            "at {insertion} mm {ud}°: {hard} of {n} pixel pairs jump by over 0.25"
        );
    }
    // the tube in retroflexion: its pixels (where the frame with and without it differ) dark
    let mut no_tube = b.clone();
    no_tube.meta.effects.enabled.retain(|e| *e != Effect::Tube);
    let mut r0 = renderer(&no_tube, opts(320, 256)).unwrap();
    let with = render_at(&mut r, b, 450.0, 180.0).image;
    let without = render_at(&mut r0, &no_tube, 450.0, 180.0).image;
    let tube: Vec<f64> = with
        .pixels()
        .zip(without.pixels())
        .filter(|(p, q)| (0..3).any(|k| (p[k] as i32 - q[k] as i32).abs() > 30))
        .map(|(p, _)| luminance(p))
        .collect();
    assert!(
        tube.len() > 500,
        "the tube is in view: {} pixels",
        tube.len()
    );
    let median = {
        let mut t = tube.clone();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    assert!(
        median < 0.12,
        "the tube's median luminance {median:.3}: black plastic"
    );
}

#[test]
fn the_exposure_follows_the_view_with_its_time_constant() {
    let b = phantom();
    let Some(mut r) = renderer(b, opts(128, 128)) else {
        return;
    };
    // open view, then the wall close: the gain falls, not at once but with τ
    let far = pose(b, 100.0, 0.0, 0.0);
    let near = pose(b, 100.0, 20.0, 0.0);
    r.set_frame_time(0.0);
    r.render(&far, false).unwrap();
    let g_far = r.exposure.as_ref().unwrap().gain();
    r.set_frame_time(10.0);
    r.render(&near, false).unwrap();
    let g_near = r.exposure.as_ref().unwrap().gain();
    assert!(g_near < g_far * 0.8, "near {g_near} far {g_far}");
    // back to the open view: after one τ, 63 % of the way (in the log of the gain)
    let tau = r.options.exposure_tau_s as f64;
    r.set_frame_time(10.0 + tau);
    r.render(&far, false).unwrap();
    let g = r.exposure.as_ref().unwrap().gain();
    let done = (g / g_near).ln() / (g_far / g_near).ln();
    assert!(
        (done - 0.632).abs() < 0.02,
        "after one τ: {done:.3} of the way"
    );
}

#[test]
fn gastric_folds_on_a_real_mesh_are_shaded_ridges() {
    // the shared stomach, smooth as segmented, and with the `rugae` effect: the folds show
    // as shading across them (the luminance changes more from pixel to pixel)
    let (Some(plain), Some(folded)) = (shared_stomach(), shared_stomach_with(&[Effect::Rugae]))
    else {
        return;
    };
    // the shading alone: the processor's grain would add detail to both
    let (plain, folded) = (without_processor(plain), without_processor(folded));
    let detail = |b: &BakedScene| {
        let mut r = renderer(b, opts(320, 256)).unwrap();
        let img = render_at(&mut r, b, 0.55 * b.meta.centerline.length_mm(), 0.0).image;
        let (w, h) = img.dimensions();
        let mut sum = 0.0;
        for y in h / 4..h * 3 / 4 {
            for x in w / 4..w * 3 / 4 {
                let a = luminance(img.get_pixel(x, y));
                sum += (a - luminance(img.get_pixel(x + 1, y))).abs()
                    + (a - luminance(img.get_pixel(x, y + 1))).abs();
            }
        }
        sum / (w * h / 4) as f64
    };
    if renderer(&plain, opts(8, 8)).is_none() {
        return;
    }
    let (smooth, ridged) = (detail(&plain), detail(&folded));
    assert!(
        ridged > smooth * 1.2,
        "folds {ridged:.5} against smooth {smooth:.5}"
    );
}

#[test]
fn a_renderer_sharing_the_haptic_paths_wall_draws_what_one_with_its_own_draws() {
    // the daemon, replay, render and the gallery give the renderer the contact model's BVH
    // instead of building a second one
    let b = phantom();
    let Some(mut own) = renderer(b, opts(128, 128)) else {
        return;
    };
    let wall = std::sync::Arc::new(endobridge::contact::Wall::from_baked(b).unwrap());
    let mut shared = Renderer::sharing_wall(b, opts(128, 128), wall).unwrap();
    for (insertion, ud) in [(100.0, 0.0), (120.0, 60.0), (420.0, 120.0)] {
        let a = render_at(&mut own, b, insertion, ud);
        let c = render_at(&mut shared, b, insertion, ud);
        assert_eq!(a.redout, c.redout, "at {insertion} mm, {ud}°");
        assert!(
            a.image == c.image,
            "at {insertion} mm, {ud}°: the frames differ"
        );
    }
}

#[test]
fn golden_views_of_the_gallery() {
    // the gallery's views (`endobridge gallery`) at 256×256 on the test phantom, and on the
    // shared stomach with its folds where the data is here
    let b = phantom();
    let Some(mut r) = renderer(b, opts(256, 256)) else {
        return;
    };
    for (name, insertion, ud) in [
        ("stomach_folds", 420.0, 120.0),
        ("antrum_pylorus", 470.0, 0.0),
        ("mucous_closeup", 380.0, 0.0),
    ] {
        let f = render_at(&mut r, b, insertion, ud);
        assert!(!f.redout, "{name}");
        check_golden(name, &f.image);
    }
    let f = render_at(&mut r, b, 120.0, 60.0);
    assert!(f.redout, "the lens through the wall");
    check_golden("redout", &f.image);
    let (Some(plain), Some(folded)) = (shared_stomach(), shared_stomach_with(&[Effect::Rugae]))
    else {
        return;
    };
    // the shading alone: the processor's grain would add detail to both
    let (plain, folded) = (without_processor(plain), without_processor(folded));
    let len = plain.meta.centerline.length_mm();
    let mut r = renderer(&folded, opts(256, 256)).unwrap();
    check_golden(
        "bodyparts3d_folds",
        &render_at(&mut r, &folded, 0.55 * len, 0.0).image,
    );
    check_golden(
        "bodyparts3d_retroflexion",
        &render_at(&mut r, &folded, 0.6 * len, 180.0).image,
    );
}

/// Sizes (pixels) of the 4-connected spots of a mask.
/// The pixels of each 4-connected piece of a mask.
fn pieces(mask: &[bool], w: usize) -> Vec<Vec<usize>> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        let (mut stack, mut piece) = (vec![start], Vec::new());
        seen[start] = true;
        while let Some(i) = stack.pop() {
            piece.push(i);
            let (x, y) = (i % w, i / w);
            let around = [
                (x > 0).then(|| i - 1),
                (x + 1 < w).then(|| i + 1),
                (y > 0).then(|| i - w),
                (i + w < mask.len()).then(|| i + w),
            ];
            for j in around.into_iter().flatten() {
                if mask[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        out.push(piece);
    }
    out
}

fn spots(mask: &[bool], w: usize) -> Vec<usize> {
    pieces(mask, w).iter().map(Vec::len).collect()
}

fn biggest_piece(mask: &[bool], w: usize) -> Vec<usize> {
    pieces(mask, w)
        .into_iter()
        .max_by_key(Vec::len)
        .unwrap_or_default()
}

#[test]
fn highlights_are_sheets_not_salt() {
    // the wet sheen where the wall faces the lens: most highlight pixels lie in spots of more
    // than 20 pixels at 640×512 (the "tiny white specks, like salt" were single ones)
    let b = full_phantom();
    let Some(mut r) = renderer(b, opts(640, 512)) else {
        return;
    };
    let img = render_at(&mut r, b, 420.0, 120.0).image;
    let mask: Vec<bool> = img
        .pixels()
        .map(|p| p[1] > 215 && p[2] > 200 && p[0] as i32 - p[2] as i32 <= 40)
        .collect();
    let sizes = spots(&mask, 640);
    let total: usize = sizes.iter().sum();
    let in_sheets: usize = sizes.iter().filter(|s| **s > 20).sum();
    assert!(total > 0, "no highlight at all");
    assert!(
        in_sheets * 2 > total,
        "{in_sheets} of {total} highlight pixels in spots over 20 pixels ({} spots)",
        sizes.len()
    );
}

#[test]
fn the_normal_map_draws_no_seam_along_patch_borders() {
    // at 1280×1024, where the issues saw saw-tooth seams and straight seam runs (issue 21:
    // 13 runs, 752 px, in the oesophagus): the shading normal (its view, N·L)
    // changes from pixel to pixel no more across the patch borders (the blend factor's view
    // tells where they are) than inside the patches: the maps of both UV sets are blended
    // (measured: 1.20× at 150 mm and 0.71× at 300 mm; with the own patch's map alone, the
    // issue's seams, 1.50× at 150 mm)
    let b = baked(Some(vec![
        Effect::LappedBlending,
        Effect::NormalMap,
        Effect::Gloss,
        Effect::Zline,
        Effect::AutoExposure,
    ]));
    let (w, h) = (1280u32, 1024u32);
    let Some(mut blend) = renderer(
        &b,
        RenderOptions {
            debug_view: DebugView::Blend,
            ..opts(w, h)
        },
    ) else {
        return;
    };
    let mut shade = renderer(
        &b,
        RenderOptions {
            debug_view: DebugView::ShadingNormal,
            ..opts(w, h)
        },
    )
    .unwrap();
    for (insertion, ud) in [(150.0, 30.0), (300.0, 0.0)] {
        let at = pose(&b, insertion, ud, 0.0);
        let weights = blend.render(&at, false).unwrap().image;
        let img = shade.render(&at, false).unwrap().image;
        let (mut border, mut nb, mut inside, mut ni) = (0.0, 0, 0.0, 0);
        // the blend factor, sRGB-encoded in red: 1 inside a patch, 0.5 on the patch border
        // itself, where the own patch's maps alone would jump: pairs of neighbouring pixels
        // both on it straddle the border's line
        let on_border = |x: u32, y: u32| {
            weights.get_pixel(x, y)[0] <= endobridge::render::twin::srgb_byte(0.53)
        };
        let in_patch = |x: u32, y: u32| weights.get_pixel(x, y)[0] == 255;
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let a = img.get_pixel(x, y)[0] as f64 / 255.0;
                for (u, v) in [(x + 1, y), (x, y + 1)] {
                    let jump = (a - img.get_pixel(u, v)[0] as f64 / 255.0).abs();
                    if on_border(x, y) && on_border(u, v) {
                        border += jump;
                        nb += 1;
                    } else if in_patch(x, y) && in_patch(u, v) {
                        inside += jump;
                        ni += 1;
                    }
                }
            }
        }
        let (border, inside) = (border / nb as f64, inside / ni as f64);
        // issue 21 §8: the seams as a person sees them, straight runs of the shading's
        // edges (`look::runs`: 3 levels a pixel, straight to 0.75 px, from 40 px long)
        let runs = endobridge::look::runs::straight_runs(&img, 3.0, 40.0);
        eprintln!(
            "at {insertion} mm {ud}°: border {border:.5} ({nb} px), inside {inside:.5} ({ni} px); {runs:?}"
        );
        assert!(
            runs.count <= 2 && runs.total_px <= 100.0,
            "at {insertion} mm {ud}°: straight seams {runs:?}"
        );
        assert!(nb > 1000 && ni > 1000, "{nb} border and {ni} inside pixels");
        assert!(
            border < inside * 1.35,
            "at {insertion} mm {ud}°: the picture jumps {border:.5} a pixel on patch borders, {inside:.5} inside"
        );
    }
}

/// The gallery's views of the built-in phantom at its size (640×512), each measured as the
/// real photographs are (src/look/), with the frame: issue 21's comparison.
fn gallery_looks() -> Option<
    Vec<(
        endobridge::look::View,
        endobridge::look::LookStats,
        image::RgbaImage,
    )>,
> {
    let b = full_phantom();
    let mut r = renderer(b, opts(640, 512))?;
    let mut out = Vec::new();
    for v in endobridge::look::PHANTOM_VIEWS {
        if v.region == endobridge::look::Region::None {
            continue;
        }
        let (at, tube) = view(b, v.insertion_mm, v.ud_deg, v.lr_deg);
        let f = r.render_view(&at, Some(&tube), false).unwrap();
        out.push((v, endobridge::look::stats(&f.image), f.image));
    }
    Some(out)
}

#[test]
fn the_gallery_measures_like_real_gastroscopy_photographs() {
    use endobridge::look::Region;
    let Some(looks) = gallery_looks() else {
        return;
    };
    let mut stomach_lit = 0;
    for (v, s, _) in &looks {
        eprintln!("{:<22} {s:?}", v.caption);
        // (the duodenum's view has no photographs to be held to: its own test)
        let Some(ranges) = v.region.ranges() else {
            continue;
        };
        // colour, saturation, the near wall's saturation (not washed out to a milky white)
        // and fine contrast inside the real photographs' 5th-95th percentiles, at every view
        // (the highlights' share and clustering are held below)
        let outside: Vec<String> = ranges
            .outside(s)
            .into_iter()
            .filter(|o| !o.starts_with("highlight"))
            .collect();
        assert!(outside.is_empty(), "{}: {outside:?}", v.caption);
        // no salt: at most half of the highlight pixels in specks of 1 to 3 pixels
        assert!(
            s.highlight_share * s.field_px as f64 <= 20.0 || s.speck_fraction <= 0.5,
            "{}: {:.0} % specks",
            v.caption,
            100.0 * s.speck_fraction
        );
        match v.region {
            Region::Oesophagus => {
                // pale pink, not blown out: under 1 % of the field at 250+ in every channel
                assert!(s.clipped_share < 0.01, "{}: {s:?}", v.caption);
                assert!(s.highlight_share <= 0.006, "{}: {s:?}", v.caption);
            }
            Region::Stomach => {
                assert!(s.highlight_share <= 0.013, "{}: {s:?}", v.caption);
                stomach_lit += (s.highlight_share >= 0.001) as usize;
                // §4: looking along the stomach, the far lumen under half the near wall's
                // luminance (the field's middle against its outer ring)
                if v.along {
                    assert!(
                        s.depth_ratio < 0.5,
                        "{}: depth {:.2}",
                        v.caption,
                        s.depth_ratio
                    );
                }
            }
            Region::Duodenum | Region::None => {}
        }
    }
    // the wet highlights lie in clusters and trails, as in real frames (Clark and Evans's
    // index of their spots: real stomach frames 0.38-0.70, median 0.53), not strewn evenly
    // like snow (the droplets placed at random gave 0.56-0.97 over the gallery, median 0.75):
    // under 0.75 at every stomach view with spots enough, and their median inside the real range
    let mut clustering: Vec<f64> = looks
        .iter()
        .filter(|(v, _, _)| v.region == Region::Stomach)
        .filter_map(|(v, s, _)| s.clustering.map(|c| (v, c)))
        .map(|(v, c)| {
            assert!(c < 0.75, "{}: highlights strewn evenly ({c:.2})", v.caption);
            c
        })
        .collect();
    assert!(clustering.len() >= 4, "{clustering:?}");
    clustering.sort_by(f64::total_cmp);
    let median = clustering[clustering.len() / 2];
    assert!((0.38..=0.70).contains(&median), "{clustering:?}");
    // two views look along the stomach (down the body, into the antrum)
    let along = looks
        .iter()
        .filter(|(v, _, _)| v.along && v.region == Region::Stomach)
        .count();
    assert_eq!(along, 2);
    // crisp wet highlights of 0.1 % or more of the field at every stomach view (the droplets
    // glint on oblique walls too: the retroflexion's)
    assert!(
        stomach_lit == 5,
        "{stomach_lit} of 5 stomach views show highlights"
    );
}

#[test]
fn the_shaft_is_black_beside_the_mucosa() {
    // issue 21 §5: in retroflexion the shaft is under 0.6 of the surrounding mucosa's
    // luminance; its pixels are those the tube changes
    // (at the gallery's retroflexion), shaded as a cylinder: one narrow bright line where
    // its side faces the lamp, dark sides; and it comes out of the cardia: one piece from
    // the field's edge whose far end the mucosa surrounds
    let b = full_phantom();
    let Some(mut r) = renderer(b, opts(640, 512)) else {
        return;
    };
    let retro = endobridge::look::PHANTOM_VIEWS
        .iter()
        .find(|v| v.caption.starts_with("retroflexion"))
        .unwrap();
    let (at, tube) = view(b, retro.insertion_mm, retro.ud_deg, retro.lr_deg);
    let with = r.render_view(&at, Some(&tube), false).unwrap().image;
    let without = r.render_view(&at, None, false).unwrap().image;
    let luma =
        |p: &image::Rgba<u8>| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
    let (w, h) = (with.width() as usize, with.height() as usize);
    let mut is_shaft = vec![false; w * h];
    let mut shaft_y = Vec::new();
    let (mut wall, mut nw) = (0.0, 0usize);
    for (i, (a, b)) in with.pixels().zip(without.pixels()).enumerate() {
        if (luma(a) - luma(b)).abs() > 30.0 {
            is_shaft[i] = true;
            shaft_y.push(luma(a));
        } else if luma(b) > 20.0 {
            wall += luma(b);
            nw += 1;
        }
    }
    let ns = shaft_y.len();
    assert!(ns > 2000, "the shaft covers {ns} px");
    let mean = shaft_y.iter().sum::<f64>() / ns as f64;
    let ratio = mean / (wall / nw.max(1) as f64);
    assert!(ratio < 0.6, "shaft / mucosa luminance {ratio:.2}");
    // the line: a few percent of the shaft's pixels over three times its median, and they
    // lie in one narrow band (at most a tenth of the shaft's pixels)
    shaft_y.sort_by(f64::total_cmp);
    let median = shaft_y[ns / 2];
    let bright = shaft_y
        .iter()
        .filter(|&&y| y > 3.0 * median.max(10.0))
        .count();
    let share = bright as f64 / ns as f64;
    assert!(
        (0.01..0.10).contains(&share),
        "{:.1} % of the shaft bright (median luma {median:.0})",
        100.0 * share
    );
    // out of the cardia: the shaft's biggest piece reaches the picture's edge and holds most
    // of its pixels, and round its far end (the piece's pixel farthest from that edge) the
    // picture is lit mucosa, not the black of nothing
    let piece = biggest_piece(&is_shaft, w);
    let biggest = piece.len();
    assert!(
        biggest as f64 > 0.8 * ns as f64,
        "the shaft in pieces: {biggest} of {ns} px"
    );
    let top = piece.iter().map(|&i| i / w).min().unwrap();
    assert!(
        top <= 40,
        "the shaft does not come from the field's edge (top row {top})"
    );
    let &end = piece.iter().max_by_key(|&&i| i / w).unwrap();
    let (ex, ey) = ((end % w) as i64, (end / w) as i64);
    let (mut lit, mut around) = (0, 0);
    for dy in -14i64..=14 {
        for dx in -14i64..=14 {
            let (x, y) = (ex + dx, ey + dy);
            let d2 = dx * dx + dy * dy;
            if !(64..=196).contains(&d2) || x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                continue;
            }
            let j = y as usize * w + x as usize;
            if is_shaft[j] {
                continue;
            }
            around += 1;
            lit += (luma(with.get_pixel(x as u32, y as u32)) > 40.0) as usize;
        }
    }
    eprintln!(
        "shaft {ns} px, {ratio:.2} of the mucosa's luminance, {:.1} % bright line; one \
         piece from row {top}; round its end {lit} of {around} px mucosa",
        100.0 * share
    );
    assert!(
        around > 50 && lit as f64 > 0.9 * around as f64,
        "round the shaft's end {lit} of {around} px are mucosa"
    );
}

/// A baked mesh welded back (its vertices are split at patch borders) with its edges and
/// the two triangles of each, for [`Silhouettes::edges_px`].
struct Silhouettes {
    wall: endobridge::contact::Wall,
    pos: Vec<DVec3>,
    /// Welded corners of each triangle.
    tris: Vec<[u32; 3]>,
    /// Each edge shared by two triangles: its ends and the two.
    edges: Vec<(u32, u32, usize, usize)>,
}

impl Silhouettes {
    fn of(b: &BakedScene) -> Self {
        use std::collections::HashMap;
        let mut id: HashMap<[i64; 3], u32> = HashMap::new();
        let mut pos = Vec::new();
        let weld: Vec<u32> = b
            .vertices
            .iter()
            .map(|v| {
                let p = glam::Vec3::from(v.position).as_dvec3();
                let key = (p * 1e3).round().to_array().map(|c| c as i64);
                *id.entry(key).or_insert_with(|| {
                    pos.push(p);
                    (pos.len() - 1) as u32
                })
            })
            .collect();
        let tris: Vec<[u32; 3]> = b
            .triangles
            .iter()
            .map(|t| t.map(|i| weld[i as usize]))
            .collect();
        let mut by_edge: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
        for (k, w) in tris.iter().enumerate() {
            for (p, q) in [(w[0], w[1]), (w[1], w[2]), (w[2], w[0])] {
                by_edge.entry((p.min(q), p.max(q))).or_default().push(k);
            }
        }
        let edges = by_edge
            .into_iter()
            .filter(|(_, t)| t.len() == 2)
            .map(|((p, q), t)| (p, q, t[0], t[1]))
            .collect();
        Self {
            wall: endobridge::contact::Wall::from_baked(b).unwrap(),
            pos,
            tris,
            edges,
        }
    }

    /// The silhouette edges seen from `world_from_tip` at 1280×1024 (120° across, no lens
    /// distortion): each mesh edge between a triangle that faces the lens and one that does
    /// not, both ends in front of the lens and in the picture, its middle not hidden by the
    /// wall; their lengths in pixels. A polygon's straight edge on a silhouette is a straight
    /// run of the picture as long as its projection.
    fn edges_px(&self, world_from_tip: &DAffine3) -> Vec<f64> {
        let cam = world_from_tip.translation;
        let pos = &self.pos;
        let faces: Vec<bool> = self
            .tris
            .iter()
            .map(|t| {
                let [a, b2, c] = t.map(|i| pos[i as usize]);
                (b2 - a).cross(c - a).dot(cam - (a + b2 + c) / 3.0) > 0.0
            })
            .collect();
        let tip_from_world = world_from_tip.inverse();
        let f = 640.0 / 60f64.to_radians().tan();
        let project = |p: DVec3| {
            let q = tip_from_world.transform_point3(p);
            (q.z > 1.0).then(|| (f * q.x / q.z + 640.0, f * q.y / q.z + 512.0))
        };
        let inside = |(u, v): (f64, f64)| (0.0..1280.0).contains(&u) && (0.0..1024.0).contains(&v);
        let mut out = Vec::new();
        for &(p, q, t0, t1) in &self.edges {
            if faces[t0] == faces[t1] {
                continue;
            }
            let (a, c) = (pos[p as usize], pos[q as usize]);
            let (Some(pa), Some(pc)) = (project(a), project(c)) else {
                continue;
            };
            if !inside(pa) || !inside(pc) {
                continue;
            }
            let mid = (a + c) / 2.0;
            let d = mid.distance(cam);
            let hidden = self
                .wall
                .cast(cam, (mid - cam) / d, d)
                .is_some_and(|(t, _)| t < d - 0.3);
            if !hidden {
                out.push((pa.0 - pc.0).hypot(pa.1 - pc.1));
            }
        }
        out
    }
}

#[test]
fn a_coarse_meshs_silhouette_edges_are_cut_short_once_it_is_split_and_rounded() {
    // issue 21 §8: the shared BodyParts3D stomach (edges up to 26 mm) drew its silhouettes
    // as straight runs of 40-64 px at 1280×1024. Split at bake to 2 mm (the default `[mesh]
    // max_edge_mm`) and its crests rounded where the wall turns by more than 12° in a
    // triangle (`lesions::round_turns`, down to 0.5 mm), the silhouette edges in the
    // gallery's views of a mesh from 40 px are a handful, under 40 % of the longest as
    // segmented (measured: as segmented 9, the longest 137 px; split to 2 mm alone 8, 66 px;
    // split and rounded none, 38 px, but 4, 49 px, with the views 3 mm along: near the lens
    // and on walls turning by less than 12°). Not yet the none from 40 px anywhere. The mesh as segmented and as split, with the folds
    let Some(stomach) = shared_stomach_scene() else {
        return;
    };
    let bake_with = |max_edge_mm: f64| {
        let mut s = stomach.clone();
        s.file.mesh.as_mut().unwrap().max_edge_mm = max_edge_mm;
        s.file.effects.enabled.push(Effect::Rugae);
        scene::bake(&s, &scene::Silent).unwrap()
    };
    // split to the default 2 mm: the folded stomach the other tests share
    let (coarse, split) = (
        bake_with(0.0),
        shared_stomach_with(&[Effect::Rugae]).unwrap(),
    );
    let longest = |b: &BakedScene| -> (usize, f64) {
        let sil = Silhouettes::of(b);
        let mut all = Vec::new();
        let len = b.meta.centerline.length_mm();
        for v in endobridge::look::mesh_views(len, endobridge::look::Region::Stomach) {
            let (at, _) = view(b, v.insertion_mm, v.ud_deg, v.lr_deg);
            all.extend(sil.edges_px(&at));
        }
        (
            all.iter().filter(|&&l| l >= 40.0).count(),
            all.iter().copied().fold(0.0, f64::max),
        )
    };
    let (before, after) = (longest(&coarse), longest(split));
    // and a sweep of the lumen, every 15 mm with the knobs at rest and 90° each way (180°
    // up), the tip inside the lumen and not on the wall: what is left, near the lens and on
    // walls that turn by less than 12° (measured: 257 of 1,066 edges from 40 px, the longest
    // 318 px, as segmented; 157 of 39,045, the longest 123 px, split and rounded)
    let sweep = |b: &BakedScene| -> (usize, usize, f64) {
        let sil = Silhouettes::of(b);
        let wall = &sil.wall;
        let len = b.meta.centerline.length_mm();
        let mut all = Vec::new();
        let mut ins = 20.0;
        while ins < len - 10.0 {
            for (ud, lr) in [
                (0.0, 0.0),
                (90.0, 0.0),
                (0.0, 90.0),
                (-90.0, 0.0),
                (0.0, -90.0),
                (180.0, 0.0),
            ] {
                let (at, _) = view(b, ins, ud, lr);
                let (cam, m) = (at.translation, at.matrix3);
                let dirs = [
                    m.x_axis, -m.x_axis, m.y_axis, -m.y_axis, m.z_axis, -m.z_axis,
                ];
                let enclosed = dirs.iter().all(|d| wall.cast(cam, *d, 1000.0).is_some());
                let ahead = wall.cast(cam, m.z_axis, 1000.0).map_or(0.0, |h| h.0);
                if enclosed && ahead >= 3.0 {
                    all.extend(sil.edges_px(&at));
                }
            }
            ins += 15.0;
        }
        let long = all.iter().filter(|&&l| l >= 40.0).count();
        (long, all.len(), all.iter().copied().fold(0.0, f64::max))
    };
    let (sweep_before, sweep_after) = (sweep(&coarse), sweep(split));
    eprintln!(
        "sweep (from 40 px, of, longest px): as segmented {sweep_before:?}, split and rounded {sweep_after:?}"
    );
    let share = |s: (usize, usize, f64)| s.0 as f64 / s.1.max(1) as f64;
    assert!(
        share(sweep_after) < 0.02 && share(sweep_before) > 0.1,
        "{sweep_after:?} against {sweep_before:?}"
    );
    assert!(
        sweep_after.2 < 0.5 * sweep_before.2,
        "{sweep_after:?} against {sweep_before:?}"
    );
    eprintln!(
        "silhouette edges from 40 px (count, longest px): as segmented {before:?}, split {after:?}"
    );
    assert!(before.0 > 0 && before.1 >= 100.0, "as segmented {before:?}");
    assert!(
        after.0 <= 5 && after.1 < 0.4 * before.1,
        "split {after:?} against {before:?}"
    );
}

#[test]
fn past_the_pylorus_the_lining_is_the_duodenums() {
    // issue 21 §1: the phantom's centre line runs through the pylorus into the duodenum (it
    // ended at 706 mm, 1 mm past the pylorus: the march doubled back where the antrum rises),
    // so the scope reaches the bulb; past the pylorus its lining is the duodenum's: paler and
    // greyer-pink than the stomach's, as a real bulb is beside a real stomach, matte (villi, no
    // wet sheen) but for its drops, and without the mosaic. The same view with the stomach's
    // lining everywhere (no pylorus known) is the yardstick
    let b = full_phantom();
    let pylorus = b.meta.pylorus_mm.unwrap();
    let len = b.meta.centerline.length_mm();
    assert!(
        len > pylorus + 40.0,
        "line {len:.1} mm, pylorus {pylorus:.1}"
    );
    let mut stomach_only = b.clone();
    stomach_only.meta.pylorus_mm = None;
    let at = |s: &BakedScene| -> Option<endobridge::look::LookStats> {
        let mut r = renderer(s, opts(640, 512))?;
        let (pose, tube) = view(s, 725.0, 0.0, 0.0);
        let f = r.render_view(&pose, Some(&tube), false).unwrap();
        assert!(!f.redout);
        Some(endobridge::look::stats(&f.image))
    };
    let (Some(duo), Some(st)) = (at(b), at(&stomach_only)) else {
        return;
    };
    eprintln!("duodenum {duo:?}\nstomach's lining {st:?}");
    assert!(duo.field_px > 100_000, "{duo:?}");
    // less red over green and more blue over red than the stomach's lining
    assert!(duo.r_over_g < st.r_over_g - 0.1, "R/G {duo:?} vs {st:?}");
    assert!(duo.b_over_r > st.b_over_r + 0.05, "B/R {duo:?} vs {st:?}");
    // and near the one real bulb on hand (GastroVision's overview figure, measured by `look
    // --photos`: R/G 1.47, B/R 0.62, saturation 0.40), within what tells two frames apart
    assert!((duo.r_over_g - 1.47).abs() < 0.1, "{duo:?}");
    assert!((duo.b_over_r - 0.62).abs() < 0.08, "{duo:?}");
    assert!((duo.saturation - 0.40).abs() < 0.08, "{duo:?}");
    // and paler: less saturated
    assert!(duo.saturation < st.saturation - 0.1, "{duo:?} vs {st:?}");
    // matte between the drops, and smooth; the drops still glint (the real bulb: 0.77 % of
    // its field), none as salt
    assert!(
        (0.0002..=0.013).contains(&duo.highlight_share) && duo.speck_fraction <= 0.5,
        "{duo:?}"
    );
    // (under 0.9 of the stomach lining's: that lining's own relief is fainter since issue
    // 21 lowered the mosaic's relief: 0.038 here where it was 0.053), so the margin is less
    assert!(
        duo.fine_contrast < 0.9 * st.fine_contrast,
        "{duo:?} vs {st:?}"
    );
    // the bulb's far end darkens as a lumen going on does: the phantom's cap is a deep cone,
    // not a flat disc facing the lamp (that shone as a plate in the middle: 0.43-0.48)
    assert!(duo.depth_ratio < 0.41, "{duo:?}");
}

/// Issue 23 §3: a frame says what it cost the thread that drew it, step by step. The tube is
/// swept and the exposure metered each frame; red-out from the contact model counts no
/// pixels, so it costs far less than counting the whole collision target; the wait for the
/// GPU is apart from the CPU's total.
#[test]
fn a_frame_reports_its_cpu_steps() {
    let b = phantom();
    let (at, tube) = view(b, 300.0, 60.0, 0.0);
    let mut redout_us = Vec::new();
    for redout in [RedoutSource::Cpu, RedoutSource::WholeBuffer] {
        let Some(mut r) = renderer(
            b,
            RenderOptions {
                redout,
                ..opts(640, 512)
            },
        ) else {
            return;
        };
        // (the least of three frames: a frame may find the thread off its CPU)
        let mut least = f64::INFINITY;
        for _ in 0..3 {
            r.render_view(&at, Some(&tube), false).unwrap();
            least = least.min(r.last_cpu.redout);
        }
        let c = r.last_cpu;
        let steps = [
            c.tube, c.exposure, c.uniforms, c.culling, c.encode, c.submit, c.redout, c.copy_out,
        ];
        assert!(steps.iter().all(|s| s.is_finite() && *s >= 0.0), "{c:?}");
        assert!(
            c.tube > 0.0 && c.exposure > 0.0 && c.encode > 0.0 && c.copy_out > 0.0,
            "{c:?}"
        );
        assert_eq!(c.total(), steps.iter().sum::<f64>());
        assert!(c.wait > 0.0, "{c:?}");
        redout_us.push(least);
    }
    // (counting 640×512 pixels takes hundreds of µs; the contact model's answer, one)
    assert!(redout_us[0] * 4.0 < redout_us[1], "{redout_us:?}");
}

/// Mean luminance of each quarter of a frame (top left, top right, bottom left, bottom right).
fn quarters(img: &image::RgbaImage) -> [f64; 4] {
    let (w, h) = img.dimensions();
    let mut sum = [0.0; 4];
    let mut n = [0.0; 4];
    for (x, y, p) in img.enumerate_pixels() {
        let q = (x >= w / 2) as usize + 2 * (y >= h / 2) as usize;
        sum[q] += luminance(p);
        n[q] += 1.0;
    }
    std::array::from_fn(|k| sum[k] / n[k])
}

#[test]
fn dynamic_resolution_draws_the_tissue_smaller_and_scales_it_up_to_the_output() {
    // issue 23 §2: a scalable renderer draws its tissue at a fraction of the output's size
    // into the top left of its targets; the lens pass (the field, the mask, the processor's
    // effects) runs at that size too, and one bilinear pass scales it up to the whole output
    let b = phantom();
    let at = pose(b, 120.0, 0.0, 0.0);
    let scalable = RenderOptions {
        scalable: true,
        ..opts(320, 256)
    };
    let (Some(mut r), Some(mut plain)) = (renderer(b, scalable), renderer(b, opts(320, 256)))
    else {
        return;
    };
    // at its full size it is the renderer it always was
    let (full, same) = (
        r.render(&at, false).unwrap(),
        plain.render(&at, false).unwrap(),
    );
    assert_eq!(full.internal, (320, 256));
    assert_eq!(
        full.image.as_raw(),
        same.image.as_raw(),
        "scale 1 draws the same frame"
    );
    for (scale, size) in [(0.5, (160, 128)), (0.3, (96, 76))] {
        let mut r = renderer(b, scalable).unwrap();
        assert_eq!(r.set_render_scale(scale), size);
        let f = r.render(&at, false).unwrap();
        assert_eq!((f.internal, f.image.dimensions()), (size, (320, 256)));
        // the whole field is drawn, not a corner of it: each quarter as bright as at full
        // size (a frame drawn into a corner and not scaled is black in three quarters)
        let (q, q_full) = (quarters(&f.image), quarters(&full.image));
        for k in 0..4 {
            assert!(
                (q[k] - q_full[k]).abs() < 0.12 * q_full[k] + 2.0,
                "{scale}: quarter {k} {:.1} against {:.1}",
                q[k],
                q_full[k]
            );
        }
        // and close to the full frame pixel by pixel: softer, not moved
        let diff: f64 = f
            .image
            .pixels()
            .zip(full.image.pixels())
            .map(|(a, c)| (luminance(a) - luminance(c)).abs())
            .sum::<f64>()
            / (320.0 * 256.0);
        assert!(diff < 12.0, "{scale}: mean |ΔY| {diff:.1}");
        // the mask stays sharp at the output's size: the corners are black
        assert_eq!(f.image.get_pixel(0, 0).0[..3], [0, 0, 0]);
        assert_eq!(f.image.get_pixel(319, 255).0[..3], [0, 0, 0]);
    }
    // red-out from the whole collision target counts the part drawn
    let (tip, n) = wall_point(b);
    let mut r = renderer(b, scalable).unwrap();
    r.set_render_scale(0.5);
    let near = r.render(&look(tip + n * 2.0, -n), false).unwrap();
    assert!(near.redout && near.collision_pixels.unwrap() > 0);
    assert!(near.collision_pixels.unwrap() <= 160 * 128);
    let clear = r.render(&at, false).unwrap();
    assert!(!clear.redout, "{:?}", clear.collision_pixels);
    // a scene without the lens: scaled by the lens pass with its effects off, only when made
    // scalable; a renderer that is not stays at its size (it has no pass to scale with)
    let bare = with_effects(b, |e| {
        !matches!(
            e,
            Effect::LensDistortion
                | Effect::Vignette
                | Effect::SensorNoise
                | Effect::Sharpen
                | Effect::ChromaticAberration
        )
    });
    let mut fixed = renderer(&bare, opts(320, 256)).unwrap();
    assert_eq!(fixed.set_render_scale(0.5), (320, 256));
    let mut bare_r = renderer(&bare, scalable).unwrap();
    let bare_full = bare_r.render(&at, false).unwrap();
    assert_eq!(bare_r.set_render_scale(0.5), (160, 128));
    let f = bare_r.render(&at, false).unwrap();
    let (q, q_full) = (quarters(&f.image), quarters(&bare_full.image));
    for k in 0..4 {
        assert!(
            (q[k] - q_full[k]).abs() < 0.12 * q_full[k] + 2.0,
            "bare, quarter {k}"
        );
    }
}
