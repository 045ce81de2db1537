//! CPU twins of the shader maths (shaders/scene.wgsl), so tests can hold the GPU to them.
//! The Z-line weight's twin is `scene::zline::zline_weight`.

/// The light at the tip: inverse square, clamped at `near_mm` so the wall at the lens does
/// not blow up; 1 at `ref_mm`.
pub fn falloff(d_mm: f32, near_mm: f32, ref_mm: f32) -> f32 {
    let d = d_mm.max(near_mm);
    (ref_mm * ref_mm) / (d * d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn falloff_is_inverse_square_and_clamped_at_the_lens() {
        assert_eq!(falloff(20.0, 2.0, 20.0), 1.0);
        assert!((falloff(40.0, 2.0, 20.0) - 0.25).abs() < 1e-7);
        assert_eq!(falloff(0.0, 2.0, 20.0), falloff(2.0, 2.0, 20.0));
        assert!(falloff(0.0, 2.0, 20.0).is_finite());
    }
}
