//! Pictures of a baked scene for people, drawn on the CPU (no GPU needed): the mesh seen from
//! outside, orthographic, flat-shaded, coloured by patch or by tissue, with the centre line on
//! top. `endobridge demo` and `endobridge bake --preview` write them.

use crate::scene::BakedScene;
use crate::scene::zline::zline_weight;
use glam::{Vec2, Vec3};

/// What colours a triangle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Colouring {
    /// A distinct colour per lapped-texture patch; border triangles lighter.
    Patches,
    /// Oesophagus pale, stomach red, blended across the Z-line; mucous yellowish.
    Tissue,
}

fn patch_colour(p: u32) -> Vec3 {
    let h = p.wrapping_mul(2_654_435_761);
    Vec3::new(
        0.35 + 0.65 * ((h & 0xff) as f32 / 255.0),
        0.35 + 0.65 * (((h >> 8) & 0xff) as f32 / 255.0),
        0.35 + 0.65 * (((h >> 16) & 0xff) as f32 / 255.0),
    )
}

/// Render `scene` seen along `view` (from outside), `width` × `height` pixels.
/// A curve drawn over the picture, through the wall (the scope's tube, contact points).
pub struct Overlay {
    pub points: Vec<glam::DVec3>,
    pub rgb: [u8; 3],
    /// Half-width of the stroke in pixels.
    pub radius_px: i64,
}

pub fn render(
    scene: &BakedScene,
    colouring: Colouring,
    view: Vec3,
    width: u32,
    height: u32,
) -> image::RgbImage {
    render_with(scene, colouring, view, width, height, &[])
}

/// [`render`] with curves drawn on top, after the centre line.
pub fn render_with(
    scene: &BakedScene,
    colouring: Colouring,
    view: Vec3,
    width: u32,
    height: u32,
    overlays: &[Overlay],
) -> image::RgbImage {
    let view = view.try_normalize().unwrap_or(Vec3::NEG_Y);
    let (right, up) = {
        let r = view.cross(Vec3::Z).try_normalize().unwrap_or(Vec3::X);
        (r, r.cross(view))
    };
    let mut img = image::RgbImage::from_pixel(width, height, image::Rgb([18, 18, 24]));
    if scene.vertices.is_empty() {
        return img;
    }
    let pos: Vec<Vec3> = scene
        .vertices
        .iter()
        .map(|v| Vec3::from_array(v.position))
        .collect();
    let centre = pos.iter().copied().sum::<Vec3>() / pos.len() as f32;
    let proj = |p: Vec3| Vec2::new((p - centre).dot(right), (p - centre).dot(up));
    let (mut lo, mut hi) = (Vec2::splat(f32::MAX), Vec2::splat(f32::MIN));
    for p in &pos {
        let q = proj(*p);
        lo = lo.min(q);
        hi = hi.max(q);
    }
    let margin = 8.0;
    let scale = ((width as f32 - 2.0 * margin) / (hi.x - lo.x).max(1e-6))
        .min((height as f32 - 2.0 * margin) / (hi.y - lo.y).max(1e-6));
    let mid = (lo + hi) * 0.5;
    let to_px = |p: Vec3| {
        let q = (proj(p) - mid) * scale;
        Vec2::new(width as f32 * 0.5 + q.x, height as f32 * 0.5 - q.y)
    };
    let mut depth = vec![f32::INFINITY; (width * height) as usize];
    let blend_mm = scene.meta.zline.blend_mm as f32;
    for (t, tri) in scene.triangles.iter().enumerate() {
        let v = tri.map(|i| &scene.vertices[i as usize]);
        let p = tri.map(|i| pos[i as usize]);
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        let shade = 0.3 + 0.7 * n.dot(view).abs();
        let colour = match colouring {
            Colouring::Patches => {
                let c = patch_colour(scene.triangle_patch[t]);
                if scene.triangle_ring[t] > 0 {
                    c * 0.8 + Vec3::splat(0.2)
                } else {
                    c
                }
            }
            Colouring::Tissue => {
                let z = (v[0].zline_mm + v[1].zline_mm + v[2].zline_mm) / 3.0;
                let w = zline_weight(z, blend_mm);
                let c = Vec3::new(0.91, 0.73, 0.69).lerp(Vec3::new(0.80, 0.30, 0.25), w);
                if v[0].mucous > 0.5 {
                    c.lerp(Vec3::new(0.95, 0.92, 0.70), 0.5)
                } else {
                    c
                }
            }
        } * shade;
        let rgb = image::Rgb(colour.to_array().map(|c| (c.clamp(0.0, 1.0) * 255.0) as u8));
        let s = p.map(to_px);
        let d = p.map(|q| (q - centre).dot(view));
        let (bx0, by0) = (
            s.iter()
                .map(|q| q.x)
                .fold(f32::MAX, f32::min)
                .floor()
                .max(0.0) as u32,
            s.iter()
                .map(|q| q.y)
                .fold(f32::MAX, f32::min)
                .floor()
                .max(0.0) as u32,
        );
        let (bx1, by1) = (
            (s.iter().map(|q| q.x).fold(f32::MIN, f32::max).ceil() as u32).min(width - 1),
            (s.iter().map(|q| q.y).fold(f32::MIN, f32::max).ceil() as u32).min(height - 1),
        );
        let area = (s[1] - s[0]).perp_dot(s[2] - s[0]);
        if area.abs() < 1e-9 {
            continue;
        }
        for y in by0..=by1 {
            for x in bx0..=bx1 {
                let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let w0 = (s[1] - c).perp_dot(s[2] - c) / area;
                let w1 = (s[2] - c).perp_dot(s[0] - c) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * d[0] + w1 * d[1] + w2 * d[2];
                let k = (y * width + x) as usize;
                if z < depth[k] {
                    depth[k] = z;
                    img.put_pixel(x, y, rgb);
                }
            }
        }
    }
    // the centre line, drawn through the wall so it can be seen
    let mut dot = |q: Vec2, r: i64, rgb: [u8; 3]| {
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (q.x as i64 + dx, q.y as i64 + dy);
                if x >= 0 && y >= 0 && (x as u32) < width && (y as u32) < height {
                    img.put_pixel(x as u32, y as u32, image::Rgb(rgb));
                }
            }
        }
    };
    for p in &scene.meta.centerline.points {
        dot(to_px(p.as_vec3()), 1, [40, 220, 255]);
    }
    for o in overlays {
        let px: Vec<Vec2> = o.points.iter().map(|p| to_px(p.as_vec3())).collect();
        if px.len() == 1 {
            dot(px[0], o.radius_px, o.rgb);
        }
        for w in px.windows(2) {
            let n = (w[1] - w[0]).length().ceil().max(1.0) as usize;
            for k in 0..=n {
                dot(w[0].lerp(w[1], k as f32 / n as f32), o.radius_px, o.rgb);
            }
        }
    }
    img
}

/// The textures side by side, each scaled to `thumb` × `thumb` (nearest texel), in one row.
pub fn texture_sheet(textures: &[crate::scene::textures::Texture], thumb: u32) -> image::RgbImage {
    let gap = 6;
    let n = textures.len().max(1) as u32;
    let mut img = image::RgbImage::from_pixel(
        n * (thumb + gap) + gap,
        thumb + 2 * gap,
        image::Rgb([18, 18, 24]),
    );
    for (i, t) in textures.iter().enumerate() {
        let x0 = gap + i as u32 * (thumb + gap);
        for y in 0..thumb {
            for x in 0..thumb {
                let p = t.pixel(x * t.width / thumb, y * t.height / thumb);
                // show alpha over a mid grey so the mucous reads as a layer
                let a = p[3] as u32;
                let c = |v: u8| ((v as u32 * a + 96 * (255 - a)) / 255) as u8;
                img.put_pixel(x0 + x, gap + y, image::Rgb([c(p[0]), c(p[1]), c(p[2])]));
            }
        }
    }
    img
}
