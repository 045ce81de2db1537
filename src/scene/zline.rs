//! The Z-line (thesis §4.8): where the pale squamous lining of the oesophagus meets the red
//! glandular lining of the stomach. The bake stores one coordinate per vertex, signed mm past
//! the line (positive on the stomach side), so the shader only evaluates [`zline_weight`].
//!
//! The thesis places the line at a z value ([`ZlineMode::Z`]); a curved tract needs a position
//! by arc length along the centre line ([`ZlineMode::Arc`], the default).

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZlineMode {
    #[default]
    Arc,
    Z,
}

/// Which side of a z-plane Z-line is the stomach.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StomachSide {
    #[default]
    Below,
    Above,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZlineParams {
    pub mode: ZlineMode,
    /// Arc length from the start of the centre line (mode `arc`) or the z value (mode `z`).
    /// For the built-in phantom it defaults to its gastro-oesophageal junction.
    pub position_mm: Option<f64>,
    /// Width of the blend between the two tissues.
    pub blend_mm: f64,
    /// Mode `z` only.
    pub stomach_side: StomachSide,
    /// How far the stomach's tongues reach up into the oesophagus (mode `arc`): the real
    /// squamocolumnar junction is serrated, not a circle. 0: a smooth band.
    pub serration_mm: f64,
}

impl Default for ZlineParams {
    fn default() -> Self {
        Self {
            mode: ZlineMode::Arc,
            position_mm: None,
            blend_mm: 6.0,
            stomach_side: StomachSide::Below,
            serration_mm: 7.0,
        }
    }
}

/// The serration at wall point `p` for a junction at `position_mm` along `line` (in `mode =
/// "arc"`): its angle around the line at the junction, in the frame the bake uses.
pub fn serration_at(
    line: &crate::scene::centerline::Centerline,
    position_mm: f64,
    amplitude_mm: f64,
    seed: u64,
    p: glam::DVec3,
) -> f64 {
    let (c0, t0) = (line.point_at(position_mm), line.tangent_at(position_mm));
    let e1 = t0.any_orthonormal_vector();
    let e2 = t0.cross(e1);
    let q = p - c0;
    serration(q.dot(e2).atan2(q.dot(e1)), amplitude_mm, seed)
}

/// How far the junction is shifted toward the oesophagus at angle `theta` around the tract
/// (0 to `amplitude_mm`): a few irregular tongues of the stomach's lining, sharp-tipped, from
/// a sum of harmonics with phases drawn from `seed`. Periodic in `theta` (no seam).
pub fn serration(theta: f64, amplitude_mm: f64, seed: u64) -> f64 {
    if amplitude_mm <= 0.0 || !theta.is_finite() {
        return 0.0;
    }
    let mut rng = seed ^ 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        // splitmix64
        rng = rng.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut f = 0.0;
    let mut norm = 0.0;
    for k in [3.0, 5.0, 7.0, 11.0] {
        let a = 1.0 / k;
        f += a * (k * theta + std::f64::consts::TAU * next()).sin();
        norm += a;
    }
    // -1..1 to 0..1, then sharpened: narrow tongues between wide bays
    let x = (f / norm * 0.5 + 0.5).clamp(0.0, 1.0);
    amplitude_mm * x.powf(2.5)
}

/// Z-line coordinate of a vertex in z mode.
pub fn z_coordinate(z: f64, line_z: f64, side: StomachSide) -> f64 {
    match side {
        StomachSide::Below => line_z - z,
        StomachSide::Above => z - line_z,
    }
}

/// Weight of the stomach texture at Z-line coordinate `coord_mm` (the shader's twin):
/// smoothstep over `blend_mm` centred on the line; a hard step when the width is zero (or
/// not a number), 1 exactly on the line.
pub fn zline_weight(coord_mm: f32, blend_mm: f32) -> f32 {
    if !coord_mm.is_finite() {
        return if coord_mm > 0.0 { 1.0 } else { 0.0 };
    }
    if !(blend_mm > 0.0) {
        return if coord_mm >= 0.0 { 1.0 } else { 0.0 };
    }
    let t = (coord_mm / blend_mm + 0.5).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_junction_is_serrated_periodic_and_bounded() {
        let n = 720;
        let v: Vec<f64> = (0..n)
            .map(|k| serration(std::f64::consts::TAU * k as f64 / n as f64, 7.0, 2015))
            .collect();
        assert!(v.iter().all(|x| (0.0..=7.0).contains(x)));
        // periodic: no seam where the angle wraps
        assert!(
            (serration(-std::f64::consts::PI, 7.0, 2015)
                - serration(std::f64::consts::PI, 7.0, 2015))
            .abs()
                < 1e-9
        );
        // a few tongues reaching well up, between wide bays
        let tongues = (0..n)
            .filter(|&k| v[k] > 2.5 && v[(k + n - 1) % n] <= 2.5)
            .count();
        assert!((2..=8).contains(&tongues), "{tongues} tongues");
        let bays = v.iter().filter(|x| **x < 1.0).count();
        assert!(bays * 3 > n, "{bays} of {n} in the bays");
        // off: a smooth band; NaN never moves the line
        assert_eq!(serration(1.0, 0.0, 1), 0.0);
        assert_eq!(serration(f64::NAN, 7.0, 1), 0.0);
    }

    #[test]
    fn weight_edges() {
        assert_eq!(zline_weight(0.0, 6.0), 0.5);
        assert_eq!(zline_weight(-3.0, 6.0), 0.0);
        assert_eq!(zline_weight(3.0, 6.0), 1.0);
        assert_eq!(zline_weight(100.0, 6.0), 1.0);
        assert_eq!(zline_weight(0.0, 0.0), 1.0);
        assert_eq!(zline_weight(-1e-6, 0.0), 0.0);
        assert_eq!(zline_weight(1.0, f32::NAN), 1.0);
        assert_eq!(zline_weight(f32::INFINITY, 6.0), 1.0);
        assert_eq!(zline_weight(f32::NAN, 6.0), 0.0);
        let mut last = 0.0;
        for i in -40..=40 {
            let w = zline_weight(i as f32 * 0.1, 6.0);
            assert!((0.0..=1.0).contains(&w) && w >= last);
            last = w;
        }
    }

    #[test]
    fn z_mode_sides() {
        assert_eq!(z_coordinate(90.0, 100.0, StomachSide::Below), 10.0);
        assert_eq!(z_coordinate(90.0, 100.0, StomachSide::Above), -10.0);
    }
}
