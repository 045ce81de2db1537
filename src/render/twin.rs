//! CPU twins of the shader maths (shaders/scene.wgsl), so tests can hold the GPU to them.
//! The Z-line weight's twin is `scene::zline::zline_weight`.

/// The light at the tip: inverse square, clamped at `near_mm` so the wall at the lens does
/// not blow up; 1 at `ref_mm`.
pub fn falloff(d_mm: f32, near_mm: f32, ref_mm: f32) -> f32 {
    let d = d_mm.max(near_mm);
    (ref_mm * ref_mm) / (d * d)
}

/// Barrel distortion (shaders/post.wgsl): the source point an output point takes its colour
/// from, both centred and in half-heights; the corners move outward by `k` of their radius.
pub fn distort_source(p: [f32; 2], k: f32, aspect: f32) -> [f32; 2] {
    let d2 = aspect * aspect + 1.0;
    let s = 1.0 + k * (p[0] * p[0] + p[1] * p[1]) / d2;
    [p[0] * s, p[1] * s]
}

/// The lens's circular vignette: 1 inside, 0 beyond `radius`, smooth over `edge`.
pub fn vignette(r: f32, radius: f32, edge: f32) -> f32 {
    let t = ((r - (radius - edge)) / edge).clamp(0.0, 1.0);
    1.0 - t * t * (3.0 - 2.0 * t)
}

/// The output pixel (x, y) of a `w`×`h` target, as the centred point the post pass sees.
pub fn pixel_to_point(x: u32, y: u32, w: u32, h: u32) -> [f32; 2] {
    let aspect = w as f32 / h as f32;
    [
        ((x as f32 + 0.5) / w as f32 * 2.0 - 1.0) * aspect,
        (y as f32 + 0.5) / h as f32 * 2.0 - 1.0,
    ]
}

/// The centred point back to a pixel position (fractional) of the same target.
pub fn point_to_pixel(p: [f32; 2], w: u32, h: u32) -> [f32; 2] {
    let aspect = w as f32 / h as f32;
    [
        (p[0] / aspect * 0.5 + 0.5) * w as f32 - 0.5,
        (p[1] * 0.5 + 0.5) * h as f32 - 0.5,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_fixes_the_centre_and_pushes_the_corners_by_k() {
        assert_eq!(distort_source([0.0, 0.0], 0.3, 1.25), [0.0, 0.0]);
        let corner = [1.25, 1.0];
        let s = distort_source(corner, 0.3, 1.25);
        assert!((s[0] / corner[0] - 1.3).abs() < 1e-6 && (s[1] / corner[1] - 1.3).abs() < 1e-6);
        assert_eq!(distort_source([0.5, 0.5], 0.0, 1.0), [0.5, 0.5]);
        let p = pixel_to_point(10, 20, 64, 32);
        let back = point_to_pixel(p, 64, 32);
        assert!((back[0] - 10.0).abs() < 1e-4 && (back[1] - 20.0).abs() < 1e-4);
    }

    #[test]
    fn vignette_is_one_inside_and_zero_outside() {
        assert_eq!(vignette(0.0, 1.0, 0.1), 1.0);
        assert_eq!(vignette(0.9, 1.0, 0.1), 1.0);
        assert_eq!(vignette(1.0, 1.0, 0.1), 0.0);
        assert!((vignette(0.95, 1.0, 0.1) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn falloff_is_inverse_square_and_clamped_at_the_lens() {
        assert_eq!(falloff(20.0, 2.0, 20.0), 1.0);
        assert!((falloff(40.0, 2.0, 20.0) - 0.25).abs() < 1e-7);
        assert_eq!(falloff(0.0, 2.0, 20.0), falloff(2.0, 2.0, 20.0));
        assert!(falloff(0.0, 2.0, 20.0).is_finite());
    }
}
