//! The picture on meshes built to be hard (scene::test_meshes, about 1140 mm from the origin
//! and tilted): a Y-branching tube, a curved open tube, a narrowing, a wall with holes. A view
//! at any insertion along the centre line looks down the lumen: wall all round, darker
//! towards the middle, no red-out. (Here and not in tests/render.rs: the meshes are the lib's
//! test code.) The camera sits on the centre line: the scope model's bending section is
//! straight when the knobs are, so where the lumen turns sharply (the Y's 40° branch) its tip
//! leaves the line and meets the wall, which is red-out, as it is for a real scope that is not
//! steered.

use super::*;
use crate::scene::file::{Effect, Scene};
use crate::scene::{self, test_meshes as tm, topology::Orientation};

fn bake(lumen: tm::Lumen) -> BakedScene {
    let mut s = Scene::builtin();
    s.file.effects.enabled.retain(|e| *e != Effect::Zline);
    s.file.textures.size = 64;
    scene::bake_mesh(&s, lumen.mesh, Orientation::Auto, &scene::Silent).unwrap()
}

#[test]
fn every_view_along_a_hard_mesh_looks_down_its_lumen() {
    for (name, lumen) in [
        ("Y branch", tm::y_branch().far()),
        ("curved open tube", tm::curved_tube().far()),
        ("narrowing", tm::narrowing().far()),
        ("holed tube", tm::holed_tube().far()),
    ] {
        let b = bake(lumen);
        let (w, h) = (96, 96);
        let mut r = match Renderer::new(&b, RenderOptions::sized(w, h)) {
            Ok(r) => r,
            Err(RenderError::NoAdapter(e)) => {
                eprintln!("no GPU adapter ({e}): skipped");
                return;
            }
            Err(e) => panic!("{e}"),
        };
        let line = &b.meta.centerline;
        let len = line.length_mm();
        for f in [0.2, 0.4, 0.6, 0.8] {
            // the camera on the centre line, looking along it (the scope model's straight
            // 30 mm bending section leaves the line where it turns: see above)
            let z = line.tangent_at(f * len);
            let x = z.any_orthonormal_vector();
            let at = DAffine3 {
                matrix3: glam::DMat3::from_cols(x, z.cross(x), z),
                translation: line.point_at(f * len),
            };
            let frame = r.render(&at, false).unwrap();
            let lum = |x: u32, y: u32| {
                let q = frame.image.get_pixel(x, y);
                twin::luminance([0, 1, 2].map(|k| twin::srgb_to_linear(q[k] as f64 / 255.0)))
            };
            // inside the lens's circle: the rim (near wall) and the middle (down the lumen)
            let (mut rim, mut rim_n, mut mid, mut mid_n, mut lit, mut n) = (0.0, 0, 0.0, 0, 0, 0);
            for y in 0..h {
                for x in 0..w {
                    let px = (x as f64 + 0.5) / (h as f64 / 2.0) - 1.0;
                    let py = (y as f64 + 0.5) / (h as f64 / 2.0) - 1.0;
                    let rr = px.hypot(py);
                    if rr > 0.78 {
                        continue;
                    }
                    let l = lum(x, y);
                    n += 1;
                    lit += (l > 0.002) as u32;
                    if rr > 0.55 {
                        rim += l;
                        rim_n += 1;
                    } else if rr < 0.15 {
                        mid += l;
                        mid_n += 1;
                    }
                }
            }
            let (rim, mid) = (rim / rim_n as f64, mid / mid_n as f64);
            assert!(!frame.redout, "{name} at {f} of {len:.0} mm: red-out");
            assert!(
                lit as f64 > 0.6 * n as f64,
                "{name} at {f} of {len:.0} mm: only {lit} of {n} lens pixels show wall"
            );
            assert!(
                mid < rim,
                "{name} at {f} of {len:.0} mm: the middle ({mid:.4}) is not darker than the rim ({rim:.4})"
            );
        }
    }
}
