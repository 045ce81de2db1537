//! The tube's mesh (§4.7), swept on the CPU along the scope model's [`TubeCurve`] with its
//! rotation-minimising frames (pure: tested without a GPU). The last few millimetres, which
//! surround the lens, are left out: the camera sits inside them.

use crate::scope::TubeCurve;
use glam::DVec3;

/// Segments around the tube (64: its silhouette stays a curve at 1280×1024 with the tube at the lens).
pub const SEGMENTS: usize = 64;
/// Most rings the renderer's buffer holds (a 1.5 m tube at 1 ring per mm).
pub const MAX_RINGS: usize = 2048;

/// A vertex of the tube: position (relative to `origin`), outward normal, and its distance
/// back from the tip along the tube, mm (where the shaft's printed bands lie).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TubeVertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub from_tip_mm: f32,
}

/// Rings of [`SEGMENTS`] vertices along the curve, up to `skip_tip_mm` before its end; at most
/// [`MAX_RINGS`] (the curve is subsampled evenly when longer). A curve without length gives
/// no rings.
pub fn sweep(tube: &TubeCurve, origin: DVec3, skip_tip_mm: f64) -> Vec<TubeVertex> {
    let n = tube
        .points
        .len()
        .min(tube.tangents.len())
        .min(tube.normals.len());
    if n < 2 {
        return Vec::new();
    }
    // arc length from the tip back
    let mut from_tip = vec![0.0; n];
    for i in (0..n - 1).rev() {
        from_tip[i] = from_tip[i + 1] + (tube.points[i + 1] - tube.points[i]).length();
    }
    let keep: Vec<usize> = (0..n).filter(|&i| from_tip[i] >= skip_tip_mm).collect();
    if keep.len() < 2 {
        return Vec::new();
    }
    let step = keep.len().div_ceil(MAX_RINGS).max(1);
    let mut out = Vec::with_capacity(keep.len() / step * SEGMENTS + SEGMENTS);
    let r = tube.radius_mm;
    for (k, &i) in keep.iter().enumerate() {
        if k % step != 0 && k != keep.len() - 1 {
            continue;
        }
        let (p, t, nrm) = (tube.points[i], tube.tangents[i], tube.normals[i]);
        let b = t.cross(nrm);
        for s in 0..SEGMENTS {
            let a = std::f64::consts::TAU * s as f64 / SEGMENTS as f64;
            let dir = nrm * a.cos() + b * a.sin();
            out.push(TubeVertex {
                position: (p + dir * r - origin).as_vec3().to_array(),
                normal: dir.as_vec3().to_array(),
                from_tip_mm: from_tip[i] as f32,
            });
        }
    }
    out.truncate(MAX_RINGS * SEGMENTS);
    out
}

/// How many indices [`indices`] gives for `rings` rings (what a frame draws, without making
/// the list).
pub fn index_count(rings: usize) -> u32 {
    (rings.saturating_sub(1) * SEGMENTS * 6) as u32
}

/// Triangle indices joining consecutive rings, for `rings` rings (a prefix of the list for
/// `MAX_RINGS` serves any smaller count).
pub fn indices(rings: usize) -> Vec<u32> {
    let mut out = Vec::with_capacity(index_count(rings) as usize);
    for k in 0..rings.saturating_sub(1) {
        for s in 0..SEGMENTS {
            let a = (k * SEGMENTS + s) as u32;
            let b = (k * SEGMENTS + (s + 1) % SEGMENTS) as u32;
            let c = a + SEGMENTS as u32;
            let d = b + SEGMENTS as u32;
            out.extend([a, c, b, b, c, d]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_silhouette_stays_round_to_half_a_pixel_at_1280_wide() {
        // a ring of SEGMENTS chords, radius 4.5 mm, 10 mm from the lens: the chords' largest
        // gap from the circle (r(1 − cos π/N)) projected at 1280 px over 120°
        let (r, d) = (4.5f64, 10.0f64);
        let focal_px = 640.0 / 60f64.to_radians().tan();
        let sagitta = r * (1.0 - (std::f64::consts::PI / SEGMENTS as f64).cos());
        let px = sagitta / d * focal_px;
        assert!(px < 0.5, "{px:.2} px");
    }

    fn straight(len: f64, n: usize) -> TubeCurve {
        TubeCurve {
            points: (0..n)
                .map(|i| DVec3::new(0.0, 0.0, len * i as f64 / (n - 1) as f64))
                .collect(),
            tangents: vec![DVec3::Z; n],
            normals: vec![DVec3::X; n],
            tail_points: n,
            radius_mm: 4.5,
        }
    }

    #[test]
    fn rings_sit_on_the_radius_and_stop_short_of_the_lens() {
        let t = straight(100.0, 101);
        let v = sweep(&t, DVec3::ZERO, 8.0);
        assert_eq!(v.len() % SEGMENTS, 0);
        for p in &v {
            let q = glam::Vec3::from(p.position);
            assert!((q.truncate().length() - 4.5).abs() < 1e-5);
            assert!(q.z <= 92.0 + 1e-4, "within 8 mm of the tip: {q}");
            assert!((glam::Vec3::from(p.normal).length() - 1.0).abs() < 1e-6);
            // the distance back from the tip: 100 mm less the ring's z
            assert!((p.from_tip_mm - (100.0 - q.z)).abs() < 1e-3, "{p:?}");
        }
        assert_eq!(v.len() / SEGMENTS, 93);
        assert_eq!(indices(93).len(), 92 * SEGMENTS * 6);
        assert_eq!(index_count(93) as usize, indices(93).len());
        assert!(indices(93).iter().all(|i| (*i as usize) < v.len()));
    }

    #[test]
    fn a_degenerate_curve_gives_no_tube_and_a_long_one_is_capped() {
        assert!(sweep(&TubeCurve::default(), DVec3::ZERO, 8.0).is_empty());
        let mut one = straight(1.0, 2);
        one.points[1] = one.points[0];
        assert!(sweep(&one, DVec3::ZERO, 8.0).is_empty(), "zero length");
        let long = straight(5000.0, 10_001);
        assert!(sweep(&long, DVec3::ZERO, 8.0).len() <= MAX_RINGS * SEGMENTS);
        assert!(indices(0).is_empty() && indices(1).is_empty());
    }
}
